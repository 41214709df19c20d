"""The ``pa10-gym`` command line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.cli import main


def test_rollout_writes_a_picture_and_metrics(tmp_path):
    assert (
        main(
            [
                "rollout",
                "--env",
                "PA10AvoidRandom-v1",
                "--policy",
                "random",
                "--max-steps",
                "40",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    import matplotlib.image

    frame = matplotlib.image.imread(tmp_path / "rollout.png")
    assert frame.shape[0] > 480 and frame.shape[1] >= 480 and np.std(frame) > 0.01  # the 480 px frame and its title
    assert (tmp_path / "timeseries.png").stat().st_size > 10_000
    data = json.loads((tmp_path / "metrics.json").read_text())
    assert data["env"] == "PA10AvoidRandom-v1" and data["metrics"]["length"] == 40
    assert data["metrics"]["max_tracking_error"] > 0.0
    assert len(data["min_clearance_per_pair"]) == 4


def test_unknown_policy_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["rollout", "--policy", "telepathy", "--out", str(tmp_path)])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("pa10-gym: error: argument --policy: policy must be one of ('dann',")
    assert err.strip().endswith("or a controller configuration (.json), got 'telepathy'")


def _short_episode():
    import gymnasium as gym

    from agents.registry import make_named_policy
    from pa10_gym.scoring import episode_metrics, run_episode

    env = gym.make("PA10AvoidRandom-v1")
    record, _ = run_episode(env, make_named_policy("random", env, seed=1), seed=1, max_steps=30)
    env.close()
    return record, episode_metrics(record), env.unwrapped.danger_distance


def test_the_rollout_frame_title_says_which_frame_and_what_its_numbers_are():
    from agents.rollout import frame_title

    record, metrics, _ = _short_episode()
    title = frame_title(record, metrics)
    assert f"last frame, t = {record.time[-1]:.2f} s" in title and "at this frame" in title
    assert f"max error {1e3 * metrics.max_tracking_error:.2f} mm" in title
    assert f"min clearance {metrics.min_clearance:.3f} m" in title


def test_the_timeseries_legend_covers_no_data():
    from pa10_gym.plotting import timeseries_figure

    record, _, danger = _short_episode()
    fig = timeseries_figure(record, danger, title="t")
    fig.canvas.draw()
    (legend,) = fig.legends
    assert len(legend.get_texts()) > 4 and all(ax.get_legend() is None for ax in fig.axes)
    for ax in fig.axes:
        assert not legend.get_window_extent().overlaps(ax.get_window_extent())


def test_the_timeseries_gives_every_link_obstacle_pair_its_own_style_and_says_what_it_shows():
    from matplotlib.colors import to_rgba

    from pa10_gym.plotting import timeseries_figure

    record, _, danger = _short_episode()
    fig = timeseries_figure(record, danger, title="t")
    ax_err, ax_clear = fig.axes
    pairs = [line for line in ax_clear.lines if line.get_label().startswith("link ")]
    assert len(pairs) == record.clearance.shape[1] * int(np.isfinite(record.clearance).any(axis=(0, 1)).sum()) > 10
    styles = {(to_rgba(line.get_color()), line.get_marker(), line.get_linestyle()) for line in pairs}
    assert len(styles) == len(pairs) and len({colour for colour, _, _ in styles}) == min(len(pairs), 20)
    assert all(line.get_markevery() is not None for line in pairs)
    assert "distance from the end effector to the desired point" in ax_err.get_title()
    assert "gap between each link's surface and each obstacle's" in ax_clear.get_title()
    assert f"danger distance {danger:g} m" in [t.get_text() for t in fig.legends[0].get_texts()]
