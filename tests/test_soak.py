"""The soak script's short version: 10^4 random env-steps over every id, single and batched."""

from __future__ import annotations

from repo_scripts import load_script


def test_ten_thousand_random_steps_give_no_error_and_no_nan():
    soak = load_script("benchmarks/soak.py", "soak")
    report = soak.run_soak(steps=10_000, num_envs=16, seed=0)
    assert report.steps >= 9_900
    assert report.errors == 0, report.first_errors
    assert report.non_finite == 0
    assert report.episodes > 0  # collisions and resets happened along the way
