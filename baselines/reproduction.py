"""The paper's simulation study (Liu & Wang 2005, Sec. 4), and what the paper did not measure.

:func:`run_reproduction` writes into one folder:

- ``fig2_motion.png`` .. ``fig7_link2_obstacle2.png``: the equivalents of the paper's Figs. 2-7;
  ``controllers.png``: every controller on the same scenario;
- ``metrics.json``: per run, tracking error (max, RMS), minimum clearance of every link-obstacle
  pair, time inside the danger zone, solver time per call and wall time; and the measurements
  beyond the paper (DANN against the exact optimum, eq. 7 vs eq. 8 feasible sets, neurons and
  time per solve);
- ``trajectories_<run>.npz``: ``t, q, u, ee, desired, clearance`` of every run;
- optionally ``paper-reproduction.md`` (with the figures beside it) for ``docs/``.

The faithful runs integrate the coupled network ``(theta, u)`` with a stiff integrator (ODE
mode, the paper's ``epsilon = 1e-6, alpha = 1, gamma = 10, K = 0``). The other controllers are
stepped every 1 ms with the discrete feedback gain (they have no continuous-time form).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from baselines.annealing import AnnealingNetwork
from baselines.exact import solve_velocity_qp
from baselines.formulations import DISCRETE_FEEDBACK_GAIN, Formulation, FormulationOptions
from baselines.policy import EnvSettings, make_controller
from baselines.results import SolveStatus
from baselines.simulation import ScenarioRun, run_controller, run_network_ode, sample_states, scenario_state
from pa10_gym.files import write_bytes, write_figure, write_npz, write_text
from pa10_gym.plotting import new_figure
from pa10_gym.robot import PA10_7C
from pa10_gym.tasks import PaperTask, RandomTask

__all__ = ["PAPER_CLAIMS", "RunSummary", "run_reproduction", "summarize_run"]

#: The paper's reported tracking error bound [m] (Fig. 3).
PAPER_ERROR_BOUND = 6e-4
PAPER_CLAIMS = {
    "tracking": "end-effector position error below 0.6 mm over the task (Fig. 3)",
    "escape": "links move away from an obstacle once inside the danger zone (Figs. 4-6)",
    "without": "without the scheme, link 2 comes much closer to obstacle 2 (Fig. 7)",
}
DANGER_DISTANCE = 0.05
STEP_PERIOD = 1e-3
#: Stiff integrator of the faithful runs and its tolerances: 8e-4 mm from an LSODA run at
#: rtol 1e-11 on the paper scenario, at about half the cost of rtol 1e-8 (BENCHMARKS.md).
ODE_METHOD = "BDF"
ODE_RTOL = 1e-6
ODE_ATOL = 1e-8
#: Stepped controllers of the comparison and their labels.
STEPPED = {
    "dann-step": "DANN eq. (11), step mode, 1 ms",
    "qp": "exact QP eq. (9), quadprog",
    "jn": "eq. (8) octant rows, quadprog",
    "dual-net": "eq. (8) by the dual network",
    "eq4": "eq. (4) escape velocity",
    "pinv": "pseudo-inverse + null space",
}


@dataclass(frozen=True)
class RunSummary:
    """Scores of one run (see :func:`summarize_run`)."""

    label: str
    mode: str
    max_tracking_error: float
    rms_tracking_error: float
    min_clearance: list[list[float]]
    danger_time: float
    seconds_per_call: float
    wall_time: float
    calls: int
    success: bool


def summarize_run(label: str, mode: str, run: ScenarioRun, danger_distance: float = DANGER_DISTANCE) -> RunSummary:
    """Tracking error, clearances and timing of a run; danger time integrates the samples' spacing."""
    err = run.tracking_error
    inside = np.any(run.clearance < danger_distance, axis=(1, 2))
    spacing = np.diff(run.t, append=run.t[-1])
    return RunSummary(
        label=label,
        mode=mode,
        max_tracking_error=float(err.max()),
        rms_tracking_error=float(np.sqrt(np.mean(err**2))),
        min_clearance=run.min_clearance.tolist(),
        danger_time=float(np.sum(spacing * inside)),
        seconds_per_call=run.wall_time / max(run.evaluations, 1),
        wall_time=run.wall_time,
        calls=run.evaluations,
        success=run.success,
    )


def _paper_formulation(scheme: str) -> Formulation:
    return Formulation(scheme, FormulationOptions(danger_distance=DANGER_DISTANCE, feedback_gain=0.0), PA10_7C)


def paper_runs() -> dict[str, tuple[str, str, ScenarioRun]]:
    """The runs of the study: ``{key: (label, mode, run)}``."""
    scenario = PaperTask().sample(np.random.default_rng(0))
    runs: dict[str, tuple[str, str, ScenarioRun]] = {}
    eq11, eq10 = AnnealingNetwork(weighting="eq11"), AnnealingNetwork(weighting="eq10")
    runs["dann"] = (
        "DANN eq. (11), ODE",
        "ode",
        run_network_ode(
            scenario, eq11, _paper_formulation("halfspace"), method=ODE_METHOD, rtol=ODE_RTOL, atol=ODE_ATOL
        ),
    )
    runs["dann-no-avoidance"] = (
        "DANN eq. (11) without obstacle terms, ODE",
        "ode",
        run_network_ode(
            scenario, eq11, _paper_formulation("tracking"), method=ODE_METHOD, rtol=ODE_RTOL, atol=ODE_ATOL
        ),
    )
    runs["dann-eq10"] = (
        "DANN eq. (10), ODE",
        "ode",
        run_network_ode(
            scenario, eq10, _paper_formulation("halfspace"), method=ODE_METHOD, rtol=ODE_RTOL, atol=ODE_ATOL
        ),
    )
    settings = EnvSettings(dt=STEP_PERIOD, danger_distance=DANGER_DISTANCE)
    for key, label in STEPPED.items():
        controller = make_controller("dann" if key == "dann-step" else key, settings)
        runs[key] = (label, "stepped", run_controller(controller, scenario, STEP_PERIOD))
    return runs


# ----------------------------------------------------------------------------------------------
# Beyond the paper
# ----------------------------------------------------------------------------------------------
def optimality_along_run(run: ScenarioRun, stride: int = 5) -> dict[str, Any]:
    """The network's ``u(t)`` against the exact optimum of eq. (9) at the same states.

    Returns the distance ``||u - x*||`` [rad/s], the objective ratio ``||u||^2 / ||x*||^2`` (over
    the states with ``||x*|| >= 0.01 rad/s``, where the ratio is well conditioned) and the
    constraint violation of ``u`` (largest residual of the eq. 9 rows and bounds).
    """
    scenario = PaperTask().sample(np.random.default_rng(0))
    formulation = _paper_formulation("halfspace")
    idx = np.arange(1, len(run.t), stride)  # t = 0 is u(0) = 0 by construction
    distance, ratio, violation, active = [], [], [], []
    for i in idx:
        problem = formulation(scenario_state(scenario, run.q[i], run.t[i]))
        sol = solve_velocity_qp(problem)
        u = run.joint_velocity[i]
        distance.append(np.linalg.norm(u - sol.x))
        best = float(sol.x @ sol.x)
        ratio.append(float(u @ u) / best if best >= 1e-4 else np.nan)
        res = problem.residuals(u)
        violation.append(max(float(res.equality), float(res.inequality), float(res.bounds)))
        active.append(int(np.sum(problem.inequality_active)))
    distance, ratio, violation, active = map(np.asarray, (distance, ratio, violation, active))
    zone = active > 0
    return {
        "samples": len(idx),
        "samples_with_obstacle_rows": int(zone.sum()),
        "distance_max": float(distance.max()),
        "distance_mean": float(distance.mean()),
        "distance_max_with_obstacle_rows": float(distance[zone].max()) if zone.any() else None,
        "objective_ratio_states": int(np.sum(np.isfinite(ratio))),
        "objective_ratio_median": float(np.nanmedian(ratio)),
        "objective_ratio_max": float(np.nanmax(ratio)),
        "constraint_violation_max": float(violation.max()),
        "series": {"t": run.t[idx].tolist(), "distance": distance.tolist(), "objective_ratio": ratio.tolist()},
    }


def feasible_sets(count: int, seed: int = 0) -> dict[str, Any]:
    """Eq. (7)/(9) half-space rows against eq. (8) octant rows over random states near the links."""
    states = sample_states(np.random.default_rng(seed), count, RandomTask())
    options = FormulationOptions(danger_distance=DANGER_DISTANCE, feedback_gain=DISCRETE_FEEDBACK_GAIN)
    half, octant = Formulation("halfspace", options, PA10_7C), Formulation("octant", options, PA10_7C)
    both_rows = only_octant_infeasible = both_infeasible = 0
    ratios = []
    for i in range(count):
        p7, p8 = half(states[i]), octant(states[i])
        if not np.any(p7.inequality_active):
            continue
        both_rows += 1
        s7, s8 = solve_velocity_qp(p7), solve_velocity_qp(p8)
        ok7, ok8 = s7.status == SolveStatus.SOLVED, s8.status == SolveStatus.SOLVED
        only_octant_infeasible += int(ok7 and not ok8)
        both_infeasible += int(not ok7 and not ok8)
        if ok7 and ok8 and float(s7.x @ s7.x) > 1e-12:
            ratios.append(float(s8.x @ s8.x) / float(s7.x @ s7.x))
    ratios = np.asarray(ratios)
    return {
        "states": count,
        "states_with_obstacle_rows": both_rows,
        "eq8_infeasible_eq7_feasible": only_octant_infeasible,
        "both_infeasible": both_infeasible,
        "objective_ratio_eq8_over_eq7": {
            "count": len(ratios),
            "median": float(np.median(ratios)) if len(ratios) else None,
            "max": float(np.max(ratios)) if len(ratios) else None,
            "min": float(np.min(ratios)) if len(ratios) else None,
        },
    }


def neurons_and_time(count: int, seed: int = 1) -> dict[str, Any]:
    """Network sizes and time per solve of the DANN (n neurons), the dual network (m + n + p) and quadprog."""
    states = sample_states(np.random.default_rng(seed), count, RandomTask())
    settings = EnvSettings(dt=0.01, danger_distance=DANGER_DISTANCE)
    octant = Formulation("octant", FormulationOptions(DANGER_DISTANCE, DISCRETE_FEEDBACK_GAIN), PA10_7C)
    out: dict[str, Any] = {}
    for name in ("dann", "dual-net", "qp"):
        controller = make_controller(name, settings)
        times = []
        for i in range(count):
            controller.reset()
            t0 = time.perf_counter()
            controller(states[i])
            times.append(time.perf_counter() - t0)
        out[name] = {
            "seconds_per_solve_median": float(np.median(times)),
            "seconds_per_solve_mean": float(np.mean(times)),
        }
    m = 3
    p = [int(np.sum(octant(states[i]).inequality_active)) for i in range(count)]
    out["dann"]["neurons"] = PA10_7C.n_joints
    out["dual-net"]["neurons_mean"] = float(m + PA10_7C.n_joints + np.mean(p))
    out["dual-net"]["neurons_max"] = int(m + PA10_7C.n_joints + np.max(p))
    out["states"] = count
    return out


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------
def _distance_figure(path: Path, run: ScenarioRun, link: int) -> None:
    fig = new_figure(6.0, 3.6)
    ax = fig.subplots()
    for k in range(run.clearance.shape[2]):
        ax.plot(run.t, run.clearance[:, link, k], label=f"obstacle {k + 1}")
    ax.axhline(DANGER_DISTANCE, color="tab:red", linestyle="--", linewidth=1, label="$d_T$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("d (m)")
    ax.set_title(f"Link {link + 1}: distance to the obstacles (DANN eq. 11)")
    ax.set_ylim(bottom=0)
    ax.legend()
    ax.grid(alpha=0.3)
    write_figure(path, fig)


def write_figures(out: Path, runs: dict[str, tuple[str, str, ScenarioRun]]) -> list[str]:
    """Figures 2-7 and the controller comparison; returns the file names."""
    scenario = PaperTask().sample(np.random.default_rng(0))
    run = runs["dann"][2]
    names = []
    # Fig. 2: motion in 3-D.
    fig = new_figure(6.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    kin = PA10_7C.forward(run.q[:: max(1, len(run.t) // 20)])
    for origins in kin.origins:
        pts = origins[[0, 1, 3, 5, 7]]
        ax.plot(*pts.T, color="tab:blue", alpha=0.35, linewidth=1.2)
    ax.plot(*run.desired.T, color="0.4", linestyle="--", linewidth=1, label="desired path")
    ax.plot(*run.end_effector.T, color="tab:green", linewidth=1.5, label="end effector")
    centres = scenario.obstacles.centers
    ax.scatter(*centres.T, color="tab:red", s=30, label="obstacles", depthshade=False)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 1.4))
    ax.view_init(20, 40)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Fig. 2: motion of the PA10 tracking the circle")
    write_figure(out / "fig2_motion.png", fig)
    names.append("fig2_motion.png")
    # Fig. 3: position error components.
    fig = new_figure(6.0, 3.6)
    ax = fig.subplots()
    err = run.desired - run.end_effector
    for j, axis in enumerate("xyz"):
        ax.plot(run.t, 1e3 * err[:, j], label=f"{axis}$_d$ - {axis}$_E$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("error (mm)")
    ax.set_title("Fig. 3: end-effector position error (DANN eq. 11, ODE)")
    ax.legend()
    ax.grid(alpha=0.3)
    write_figure(out / "fig3_position_error.png", fig)
    names.append("fig3_position_error.png")
    # Figs. 4-6: distances of links 1-3.
    for link, number in ((0, 4), (1, 5), (2, 6)):
        name = f"fig{number}_link{link + 1}.png"
        _distance_figure(out / name, run, link)
        names.append(name)
    # Fig. 7: link 2 / obstacle 2 with and without the scheme.
    fig = new_figure(6.0, 3.6)
    ax = fig.subplots()
    ax.plot(run.t, run.clearance[:, 1, 1], label="with obstacle avoidance")
    free = runs["dann-no-avoidance"][2]
    ax.plot(free.t, free.clearance[:, 1, 1], linestyle=":", label="without obstacle avoidance")
    ax.axhline(DANGER_DISTANCE, color="tab:red", linestyle="--", linewidth=1, label="$d_T$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("d (m)")
    ax.set_ylim(bottom=0)
    ax.set_title("Fig. 7: link 2 to obstacle 2")
    ax.legend()
    ax.grid(alpha=0.3)
    write_figure(out / "fig7_link2_obstacle2.png", fig)
    names.append("fig7_link2_obstacle2.png")
    # Every controller on the scenario.
    fig = new_figure(9.0, 6.0)
    ax_d, ax_e = fig.subplots(2, 1, sharex=True)
    for _key, (label, _mode, r) in runs.items():
        ax_d.plot(r.t, r.clearance[:, 1, 1], label=label, linewidth=1)
        ax_e.semilogy(r.t[1:], np.maximum(r.tracking_error[1:], 1e-9), linewidth=1)
    ax_d.axhline(DANGER_DISTANCE, color="tab:red", linestyle="--", linewidth=1)
    ax_d.set_ylabel("link 2 / obstacle 2 (m)")
    ax_d.legend(fontsize=7, ncol=2)
    ax_e.set_ylabel("tracking error (m)")
    ax_e.set_xlabel("t (s)")
    for a in (ax_d, ax_e):
        a.grid(alpha=0.3)
    write_figure(out / "controllers.png", fig)
    names.append("controllers.png")
    return names


# ----------------------------------------------------------------------------------------------
def _write_trajectories(out: Path, runs: dict[str, tuple[str, str, ScenarioRun]]) -> None:
    for key, (_label, _mode, r) in runs.items():
        write_npz(
            out / f"trajectories_{key}.npz",
            t=r.t,
            q=r.q,
            u=r.joint_velocity,
            ee=r.end_effector,
            desired=r.desired,
            clearance=r.clearance,
        )


def run_reproduction(out: Path, docs: Path | None = None, quick: bool = False) -> dict[str, Any]:
    """Run the study and write figures, ``metrics.json`` and trajectories to ``out``.

    Args:
        out: output folder (created).
        docs: if given, also write ``paper-reproduction.md`` there, with the figures in
            ``docs/figures/reproduction/``.
        quick: fewer random states in the measurements beyond the paper.

    Returns:
        The metrics written to ``metrics.json``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    runs = paper_runs()
    summaries = {key: summarize_run(label, mode, r) for key, (label, mode, r) in runs.items()}
    count = 40 if quick else 300
    metrics: dict[str, Any] = {
        "scenario": "PaperTask(): theta(0) = [0, -pi/4, 0, pi/2, 0, -pi/4, 0], circle r = 0.2 m tilted pi/6, T = 10 s",
        "network": {
            "epsilon": 1e-6,
            "alpha": 1.0,
            "gamma": 10.0,
            "feedback_gain_ode": 0.0,
            "ode_method": ODE_METHOD,
            "ode_rtol": ODE_RTOL,
            "ode_atol": ODE_ATOL,
        },
        "stepped": {"period": STEP_PERIOD, "feedback_gain": DISCRETE_FEEDBACK_GAIN},
        "runs": {key: s.__dict__ for key, s in summaries.items()},
        "optimality_along_run": optimality_along_run(runs["dann"][2]),
        "feasible_sets": feasible_sets(count),
        "neurons_and_time": neurons_and_time(min(count, 100)),
    }
    _write_trajectories(out, runs)
    figures = write_figures(out, runs)
    metrics["wall_time_total"] = time.perf_counter() - start
    write_text(out / "metrics.json", json.dumps(metrics, indent=2, default=float) + "\n")
    if docs is not None:
        docs = Path(docs)
        fig_dir = docs / "figures" / "reproduction"
        fig_dir.mkdir(parents=True, exist_ok=True)
        for name in figures:
            write_bytes(fig_dir / name, (out / name).read_bytes())
        write_text(docs / "paper-reproduction.md", render_document(metrics, quick))
    return metrics


def _mm(x: float) -> str:
    return f"{1e3 * x:.3f}"


def render_document(metrics: dict[str, Any], quick: bool) -> str:
    """The results document, every number taken from ``metrics``."""
    runs = metrics["runs"]
    dann, free = runs["dann"], runs["dann-no-avoidance"]
    pair = (1, 1)  # link 2, obstacle 2
    with_d, without_d = dann["min_clearance"][1][1], free["min_clearance"][1][1]
    tracking_ok = dann["max_tracking_error"] < PAPER_ERROR_BOUND
    entered = [
        (link, k)
        for link in range(len(dann["min_clearance"]))
        for k in range(len(dann["min_clearance"][0]))
        if dann["min_clearance"][link][k] < DANGER_DISTANCE
    ]
    opt = metrics["optimality_along_run"]
    fs = metrics["feasible_sets"]
    ratio = fs["objective_ratio_eq8_over_eq7"]
    nt = metrics["neurons_and_time"]
    zone_distance = _fmt(opt["distance_max_with_obstacle_rows"], ".3e")
    command = "pa10-gym reproduce --out outputs/reproduction --docs docs" + (" --quick" if quick else "")
    lines = [
        "# Reproducing Liu & Wang (2005), Sec. 4",
        "",
        f"Produced by `{command}` (total wall time {metrics['wall_time_total']:.0f} s on the machine that ran it);",
        "every number and figure below comes from that command. Scenario: "
        + metrics["scenario"]
        + "; obstacles O1, O2 as points; d_T = 0.05 m.",
        "The faithful runs integrate the coupled network (theta, u) of eq. (10)/(11) with scipy's "
        f"{metrics['network']['ode_method']} (analytic Jacobian, "
        f"rtol {metrics['network']['ode_rtol']:g}), epsilon = 1e-6, alpha = 1, gamma = 10, "
        "no task-space feedback (K = 0). "
        f"The other controllers are stepped every {1e3 * STEP_PERIOD:.0f} ms with feedback gain "
        f"K = {DISCRETE_FEEDBACK_GAIN:g} 1/s, as they would run in the env.",
        "",
        "## The paper's claims",
        "",
        "| claim | this reproduction | agrees |",
        "| --- | --- | --- |",
        f"| {PAPER_CLAIMS['tracking']} | max {_mm(dann['max_tracking_error'])} mm, RMS "
        f"{_mm(dann['rms_tracking_error'])} mm | {'yes' if tracking_ok else 'no'} |",
        f"| {PAPER_CLAIMS['escape']} | pairs entering the zone: "
        + (", ".join(f"link {link + 1}/obstacle {k + 1}" for link, k in entered) or "none")
        + f"; smallest clearance {min(min(r) for r in dann['min_clearance']):.4f} m; "
        f"time in the zone {dann['danger_time']:.2f} s | see Figs. 4-6 |",
        f"| {PAPER_CLAIMS['without']} | link 2/obstacle 2 minimum {with_d:.4f} m with the scheme, "
        f"{without_d:.4f} m without | {'yes' if without_d < with_d else 'no'} |",
        "",
        "![Fig. 2](figures/reproduction/fig2_motion.png)",
        "![Fig. 3](figures/reproduction/fig3_position_error.png)",
        "",
        "![Fig. 4](figures/reproduction/fig4_link1.png)",
        "![Fig. 5](figures/reproduction/fig5_link2.png)",
        "![Fig. 6](figures/reproduction/fig6_link3.png)",
        "![Fig. 7](figures/reproduction/fig7_link2_obstacle2.png)",
        "",
        "Where it differs from the paper: the figures' shapes depend on readings the extracted text",
        "leaves open (the circle's tilt sign and timing law, `docs/paper-notes.md`), so the curves",
        "are not expected to overlay the paper's; the claims above are what can be checked. The",
        "paper's Fig. 7 shows link 2 colliding without the scheme; here the minimum without the",
        f"scheme is {without_d:.4f} m"
        + (" (a near miss of a point obstacle, not a collision)." if without_d > 1e-9 else " (a collision)."),
        "",
        "## Every controller on the paper's scenario",
        "",
        penetration_sentence(runs),
        "",
        "| run | mode | max error (mm) | RMS error (mm) | min clearance link 2/obstacle 2 (m) | "
        "min clearance all (m) | time in zone (s) | s per call | wall (s) |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for s in runs.values():
        lines.append(
            f"| {s['label']} | {s['mode']} | {_mm(s['max_tracking_error'])} | {_mm(s['rms_tracking_error'])} | "
            f"{s['min_clearance'][pair[0]][pair[1]]:.4f} | {min(min(r) for r in s['min_clearance']):.4f} | "
            f"{s['danger_time']:.2f} | {s['seconds_per_call']:.2e} | {s['wall_time']:.2f} |"
        )
    lines += [
        "",
        "For ODE runs 's per call' is per right-hand-side evaluation; for stepped runs per controller call.",
        *escape_velocity_note(runs),
        "",
        "![controllers](figures/reproduction/controllers.png)",
        "",
        "## Beyond the paper",
        "",
        "### How optimal is the network's answer?",
        "",
        f"Along the faithful eq. (11) run, at {opt['samples']} sampled states "
        f"({opt['samples_with_obstacle_rows']} with obstacle rows), the network's u(t) against the exact",
        "optimum x*(t) of eq. (9) at the same state (quadprog):",
        "",
        "| quantity | value |",
        "| --- | --- |",
        f"| max distance ||u - x*|| (rad/s) | {opt['distance_max']:.3e} |",
        f"| mean distance ||u - x*|| (rad/s) | {opt['distance_mean']:.3e} |",
        f"| max distance where obstacle rows are active (rad/s) | {zone_distance} |",
        f"| median objective ratio ||u||^2 / ||x*||^2 ({opt['objective_ratio_states']} states with "
        f"||x*|| >= 0.01 rad/s) | {opt['objective_ratio_median']:.3f} |",
        f"| max objective ratio | {opt['objective_ratio_max']:.3f} |",
        f"| max constraint violation of u | {opt['constraint_violation_max']:.3e} |",
        "",
        "Every feasible u is an equilibrium of eq. (10)/(11): the objective term alpha p(u) u vanishes on the",
        "feasible set, so the network only moves u while u is infeasible and keeps whatever null-space",
        "component it has gathered. The ratio above measures how much joint speed that costs against the",
        "minimum-norm optimum the paper's eq. (9) asks for.",
        "",
        "### Eq. (7) against eq. (8): feasible sets",
        "",
        f"Over {fs['states']} random states (RandomTask scenarios at random times of their nominal motion,",
        f"links near obstacles), {fs['states_with_obstacle_rows']} had critical points in the danger zone.",
        f"Of those, eq. (8)'s QP was infeasible while eq. (7)'s was feasible in {fs['eq8_infeasible_eq7_feasible']},",
        f"and both were infeasible in {fs['both_infeasible']}. Where both were feasible ({ratio['count']} states),",
        f"the ratio of optimal objectives eq. (8) / eq. (7) had median {_fmt(ratio['median'])}, minimum",
        f"{_fmt(ratio['min'])} and maximum {_fmt(ratio['max'])}. Each octant row implies the half-space row",
        "(every component of the critical point's velocity points away from the obstacle, so their sum does),",
        "so the ratio cannot be below 1 beyond solver round-off.",
        "",
        "### Neurons and time per solve",
        "",
        "| solver | neurons | median time per solve (ms) |",
        "| --- | --- | ---: |",
        f"| DANN eq. (11), step mode | {nt['dann']['neurons']} | {1e3 * nt['dann']['seconds_per_solve_median']:.3f} |",
        f"| dual network, eq. (8) | m + n + p: mean {nt['dual-net']['neurons_mean']:.1f}, max "
        f"{nt['dual-net']['neurons_max']} | {1e3 * nt['dual-net']['seconds_per_solve_median']:.3f} |",
        f"| quadprog, eq. (9) | - | {1e3 * nt['qp']['seconds_per_solve_median']:.3f} |",
        "",
        f"Measured on {nt['states']} random states, one state per call (the env's 10 ms period for the networks).",
        "",
    ]
    return "\n".join(lines)


def penetration_sentence(runs: dict[str, Any]) -> str:
    """How deep link 2 goes into obstacle 2's danger zone under the penalty networks and the exact QP."""
    d11, d10, dqp = (runs[k]["min_clearance"][1][1] for k in ("dann", "dann-eq10", "qp"))
    text = (
        f"Link 2 comes to {d11:.4f} m of obstacle 2 under the network of eq. (11), {d10:.4f} m under eq. (10) "
        f"and {dqp:.4f} m under the exact optimum of eq. (9) (d_T = {DANGER_DISTANCE} m)."
    )
    if dqp >= DANGER_DISTANCE - 1e-4 and max(d11, d10) < dqp:
        text += (
            " The hard constraint stops the approach at the zone's edge; the networks' penalty "
            "(weight gamma ln(d_T / d) for eq. 11, zero at the edge) needs some depth to build up."
        )
    return text


def escape_velocity_note(runs: dict[str, Any]) -> list[str]:
    """Why eq. (4) loses the path, when it does (as its first open question in the paper anticipates)."""
    eq4 = runs.get("eq4")
    if eq4 is None or eq4["max_tracking_error"] < 0.01:
        return []
    return [
        "",
        f"Eq. (4) leaves the path (max error {_mm(eq4['max_tracking_error'])} mm): it prescribes the escape",
        "velocity of each critical point as an equality and has no velocity bounds. Link 2 moves with",
        "joints 1-2 only, so its three escape equalities cannot all hold and the least-squares compromise",
        "trades tracking away; where the stacked Jacobian is ill-conditioned it commands large joint",
        "velocities. These are the paper's own objections to eq. (4) (the escape speed's magnitude, and",
        "over-determined systems).",
    ]


def _fmt(x: float | None, spec: str = ".3f") -> str:
    return "n/a" if x is None else format(x, spec)
