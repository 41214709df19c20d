"""The paper reproduction's scoring, measurements and document."""

from __future__ import annotations

import numpy as np

from baselines.reproduction import feasible_sets, penetration_sentence, render_document, summarize_run
from baselines.simulation import ScenarioRun


def _run(clearance: np.ndarray, error: float = 1e-4) -> ScenarioRun:
    t = np.linspace(0.0, 1.0, len(clearance))
    desired = np.zeros((len(t), 3))
    ee = desired + [error, 0.0, 0.0]
    return ScenarioRun(t, np.zeros((len(t), 7)), np.zeros((len(t), 7)), ee, desired, clearance, 2.0, 100, True, "")


def test_summary_integrates_time_inside_the_danger_zone():
    clearance = np.full((11, 4, 2), 0.2)
    clearance[3:6, 1, 1] = 0.03  # samples 3, 4, 5 inside: 0.3 s at a 0.1 s spacing
    s = summarize_run("x", "ode", _run(clearance))
    assert abs(s.danger_time - 0.3) < 1e-12
    assert s.min_clearance[1][1] == 0.03 and s.min_clearance[0][0] == 0.2
    assert abs(s.max_tracking_error - 1e-4) < 1e-15 and abs(s.rms_tracking_error - 1e-4) < 1e-15
    assert s.seconds_per_call == 0.02


def _runs(d11: float, d10: float, dqp: float) -> dict:
    def one(d):
        clearance = np.full((11, 4, 2), 0.2)
        clearance[5, 1, 1] = d
        return summarize_run("x", "ode", _run(clearance)).__dict__

    return {"dann": one(d11), "dann-eq10": one(d10), "qp": one(dqp), "dann-no-avoidance": one(0.01)}


def test_penetration_sentence_only_claims_what_the_numbers_show():
    assert "hard constraint stops" in penetration_sentence(_runs(0.041, 0.043, 0.05))
    assert "hard constraint stops" not in penetration_sentence(_runs(0.041, 0.043, 0.045))
    assert "hard constraint stops" not in penetration_sentence(_runs(0.05, 0.05, 0.05))


def test_octant_rows_never_beat_the_half_space_rows():
    result = feasible_sets(12, seed=3)
    assert result["states_with_obstacle_rows"] <= result["states"] == 12
    assert result["eq8_infeasible_eq7_feasible"] + result["both_infeasible"] <= result["states_with_obstacle_rows"]
    ratio = result["objective_ratio_eq8_over_eq7"]
    if ratio["count"]:
        assert ratio["min"] >= 1.0 - 1e-6  # eq. (8)'s feasible set lies inside eq. (7)'s


def test_document_reports_agreement_from_the_numbers():
    runs = _runs(0.041, 0.043, 0.05)
    metrics = {
        "scenario": "s",
        "network": {"ode_method": "BDF", "ode_rtol": 1e-6},
        "runs": runs,
        "wall_time_total": 1.0,
        "optimality_along_run": {
            "samples": 3,
            "samples_with_obstacle_rows": 1,
            "distance_max": 1.0,
            "distance_mean": 0.5,
            "distance_max_with_obstacle_rows": None,
            "objective_ratio_states": 2,
            "objective_ratio_median": 1.5,
            "objective_ratio_max": 2.0,
            "constraint_violation_max": 1e-6,
        },
        "feasible_sets": {
            "states": 4,
            "states_with_obstacle_rows": 3,
            "eq8_infeasible_eq7_feasible": 1,
            "both_infeasible": 0,
            "objective_ratio_eq8_over_eq7": {"count": 0, "median": None, "max": None, "min": None},
        },
        "neurons_and_time": {
            "states": 2,
            "dann": {"neurons": 7, "seconds_per_solve_median": 1e-4},
            "dual-net": {"neurons_mean": 13.0, "neurons_max": 16, "seconds_per_solve_median": 1e-4},
            "qp": {"seconds_per_solve_median": 1e-4},
        },
    }
    doc = render_document(metrics, quick=True)
    assert "| max 0.100 mm, RMS 0.100 mm | yes |" in doc  # 0.1 mm < 0.6 mm
    assert "0.0410 m with the scheme, 0.0100 m without | yes |" in doc
    runs["dann"]["max_tracking_error"] = 1e-3
    assert "| max 1.000 mm, RMS 0.100 mm | no |" in render_document(metrics, quick=True)
