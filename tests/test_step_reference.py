"""The env's step, single and batched, against the reference rollouts of ``tests/data/step_reference.npz``.

The file was recorded by ``tests/step_reference.py`` from the revision it names (the Python step
of ``pa10_gym.simulation`` before the step became one compiled call); every rollout is replayed
here and must give the same observations, rewards, flags and info: float64 values to 1e-12,
float32 observations, bools and integers exactly. The annealing network's actions on the
recorded observations may differ only within its Newton tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest
import step_reference as reference

TOL = 1e-12

REVISION, CASES = reference.load_reference()
ROLLOUTS = {name: entry for name, entry in reference.all_cases().items() if not name.startswith("dann/")}
DANN = {name: entry for name, entry in reference.all_cases().items() if name.startswith("dann/")}


def test_the_reference_file_names_its_revision_and_holds_every_rollout():
    assert len(REVISION) >= 40 and "+changes" not in REVISION
    assert set(CASES) == set(reference.all_cases())


def _compare(name: str, field: str, got: np.ndarray, want: np.ndarray) -> None:
    label = f"{name}: {field}"
    assert got.shape == want.shape, f"{label}: shape {got.shape} != {want.shape}"
    assert got.dtype == want.dtype, f"{label}: dtype {got.dtype} != {want.dtype}"
    if got.dtype.kind == "f" and got.dtype.itemsize == 8:
        np.testing.assert_allclose(got, want, rtol=TOL, atol=TOL, err_msg=label)
    else:
        np.testing.assert_array_equal(got, want, err_msg=label)


def _rounding_decides_the_last_joints_count(name: str, case: dict, got: np.ndarray, want: np.ndarray) -> np.ndarray:
    """Where an end-effector-mode count of clipped entries may differ: the flange lies on the last
    joint's axis, so that joint's resolved velocity is its null-space command plus a correction
    that is zero in exact arithmetic; with that command saturated (``|a| >= 1``) the velocity sits at
    its limit and rounding decides whether it counts as beyond it. Returns the steps (and envs)
    where the action of the last joint, given at this step or within the latency before, is
    saturated."""
    steps = got.shape[0]
    vector = name.startswith("vector/")
    size = 3 + 7
    actions = reference.rollout_actions(case, size, reference.NUM_ENVS if vector else None)[:steps]
    saturated = np.abs(actions[..., size - 1]) >= 1.0
    window = saturated.copy()
    for lag in range(1, case["kwargs"].get("action_latency", 0) + 1):
        window[lag:] |= saturated[:-lag]
    return window


@pytest.mark.parametrize("name", sorted(ROLLOUTS))
def test_rollout_equals_the_reference(name):
    runner, case = ROLLOUTS[name]
    got, want = runner(case), CASES[name]
    assert set(got) == set(want)
    for field in sorted(want):
        if field == "step/info.action_clipped" and case["kwargs"].get("action_mode") == "ee_velocity":
            differ = got[field] != want[field]
            allowed = _rounding_decides_the_last_joints_count(name, case, got[field], want[field])
            assert np.all(np.abs(got[field] - want[field]) <= 1) and not np.any(differ & ~allowed), name
            continue
        _compare(name, field, got[field], want[field])


def test_the_rollouts_cover_collisions_truncations_clipping_and_every_autoreset_mode():
    collided = {
        name for name, data in CASES.items() if "step/info.collision" in data and data["step/info.collision"].any()
    }
    assert {"single/collision-v1", "single/collision-v2/frame_skip", "vector/collision-v2"} <= collided
    assert CASES["single/moving-v2/horizon"]["step/truncated"].any()
    assert CASES["single/collision-v1/no_termination"]["step/info.collision"].sum() > 1
    assert not CASES["single/collision-v1/no_termination"]["step/terminated"].any()
    assert CASES["single/PA10Avoid-v2"]["step/info.action_clipped"].max() > 0
    assert "step/info.final_obs" in CASES["vector/random-v2/SameStep"]
    assert len(CASES["vector/random-v2/Disabled"]["reset/obs"]) > 1


@pytest.mark.parametrize("name", sorted(DANN))
def test_the_annealing_networks_actions_equal_the_reference_within_its_tolerance(name):
    runner, case = DANN[name]
    want = CASES[name]
    got = runner(case, want["observations"], want["starts"])
    assert got["actions"].shape == want["actions"].shape and got["actions"].dtype == np.float32
    # Each substep's Newton solve stops at a residual of 1e-7 rad/s and the neurons carry the
    # difference from period to period: over these 40 periods the actions (joint velocities over
    # limits of 1 to 2 pi rad/s) may differ by 1e-6 (measured: 2e-9 at most).
    np.testing.assert_allclose(got["actions"], want["actions"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(got["excursion"], want["excursion"], rtol=0, atol=1e-6)
