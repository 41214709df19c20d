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
    assert frame.shape[:2] == (480, 480) and np.std(frame) > 0.01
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
