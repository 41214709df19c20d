"""Figures of the paper reproduction, drawn from the runs and metrics of
:func:`baselines.reproduction.experiments.run_study`.

Figures that mirror the paper's are titled "Fig. N" (Figs. 2-7); the others show what the paper
did not: every controller on the scenario, joint angles and velocities against their limits, the
distance to the exact optimum, the network's slow mode and the gamma sweep.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from baselines.reproduction.scenario_runs import ScenarioRun
from pa10_gym.files import write_figure
from pa10_gym.plotting import marks_along, new_figure, run_styles
from pa10_gym.robot import PA10_7C
from pa10_gym.tasks import PaperTask

__all__ = [
    "controllers_figure",
    "distance_figure",
    "error_figure",
    "run_styles",
    "without_figure",
    "write_figures",
]

Runs = dict[str, tuple[str, str, ScenarioRun, float]]
#: Runs compared in the joint-space figures.
JOINT_RUNS = (("dann", "eq. (11)"), ("dann-floor", "eq. (11) + floor"))


def _save(fig, out: Path, name: str, names: list[str]) -> None:
    write_figure(out / name, fig)
    names.append(name)


def _sphere(ax, centre: np.ndarray, radius: float) -> None:
    a, b = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
    x = centre[0] + radius * np.cos(a) * np.sin(b)
    y = centre[1] + radius * np.sin(a) * np.sin(b)
    z = centre[2] + radius * np.cos(b)
    ax.plot_wireframe(x, y, z, color="tab:red", linewidth=0.3, alpha=0.5)


def _motion(out: Path, run: ScenarioRun, d_t: float, names: list[str]) -> None:
    scenario = PaperTask().sample(np.random.default_rng(0))
    fig = new_figure(6.0, 6.0)
    ax = fig.add_subplot(projection="3d")
    kin = PA10_7C.forward(run.q[:: max(1, len(run.t) // 20)])
    for origins in kin.origins:
        pts = origins[[0, 1, 3, 5, 7]]
        ax.plot(*pts.T, color="tab:blue", alpha=0.35, linewidth=1.2)
    ax.plot(*run.desired.T, color="0.4", linestyle="--", linewidth=1, label="desired path")
    ax.plot(*run.end_effector.T, color="tab:green", linewidth=1.5, label="end effector")
    centres = scenario.obstacles.centers
    ax.scatter(*centres.T, color="tab:red", s=30, label=f"obstacles, danger spheres d_T = {d_t} m", depthshade=False)
    for centre in centres:
        _sphere(ax, centre, d_t)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 1.4))
    ax.view_init(20, 40)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Fig. 2: motion of the PA10 tracking the circle (DANN eq. 11, ODE)")
    _save(fig, out, "fig2_motion.png", names)


def _styled(ax, n: int, count: int, t: np.ndarray, values: np.ndarray, label: str) -> None:
    """Plot the ``n``-th of ``count`` lines of ``ax`` in its own colour, marker and line style."""
    style = run_styles(count)[n]
    ax.plot(t, values, label=label, markersize=4, linewidth=1.2, markevery=marks_along(n, len(t)), **style)


def _legend_beside(fig, ax) -> None:
    """The legend of ``ax`` to the right of the axes (outside the data), level with their middle, below the title."""
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right center", fontsize=8)


def _danger_line(ax, d_t: float) -> None:
    ax.axhline(d_t, color="black", linestyle="--", linewidth=1, label=f"$d_T$ = {d_t:g} m (danger distance)")


def error_figure(run: ScenarioRun):
    """Fig. 3: every coordinate of the end-effector position error ``x_d - x_E`` [mm] over time."""
    fig = new_figure(7.6, 3.6)
    ax = fig.subplots()
    err = run.desired - run.end_effector
    for j, axis in enumerate("xyz"):
        _styled(ax, j, 3, run.t, 1e3 * err[:, j], f"{axis}$_d$ - {axis}$_E$")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("error (mm)")
    fig.suptitle("Fig. 3: end-effector position error, desired minus actual, per coordinate\n(DANN eq. 11, ODE)")
    ax.grid(alpha=0.3)
    _legend_beside(fig, ax)
    return fig


def distance_figure(run: ScenarioRun, link: int, number: int, d_t: float):
    """Figs. 4-6: the clearance [m] of link ``link`` (0-based) to every obstacle over time."""
    fig = new_figure(7.6, 3.6)
    ax = fig.subplots()
    count = run.clearance.shape[2]
    for k in range(count):
        _styled(ax, k, count, run.t, run.clearance[:, link, k], f"obstacle {k + 1}")
    _danger_line(ax, d_t)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("d (m)")
    fig.suptitle(
        f"Fig. {number}: distance d from link {link + 1} (a segment) to each obstacle (a point)\n(DANN eq. 11, ODE)"
    )
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    _legend_beside(fig, ax)
    return fig


def without_figure(runs: Runs, d_t: float):
    """Fig. 7: the clearance [m] of link 2 to obstacle 2 with and without the avoidance term."""
    fig = new_figure(7.6, 3.6)
    ax = fig.subplots()
    run, free = runs["dann"][2], runs["dann-no-avoidance"][2]
    _styled(ax, 0, 2, run.t, run.clearance[:, 1, 1], "with obstacle avoidance")
    _styled(ax, 1, 2, free.t, free.clearance[:, 1, 1], "without obstacle avoidance")
    _danger_line(ax, d_t)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("d (m)")
    ax.set_ylim(bottom=0)
    fig.suptitle(
        "Fig. 7: distance d from link 2 to obstacle 2, with and without obstacle avoidance\n(DANN eq. 11, ODE)"
    )
    ax.grid(alpha=0.3)
    _legend_beside(fig, ax)
    return fig


def _error(out: Path, run: ScenarioRun, names: list[str]) -> None:
    _save(error_figure(run), out, "fig3_position_error.png", names)


def _distances(out: Path, run: ScenarioRun, d_t: float, names: list[str]) -> None:
    for link, number in ((0, 4), (1, 5), (2, 6)):
        _save(distance_figure(run, link, number, d_t), out, f"fig{number}_link{link + 1}.png", names)


def _without(out: Path, runs: Runs, d_t: float, names: list[str]) -> None:
    _save(without_figure(runs, d_t), out, "fig7_link2_obstacle2.png", names)


def controllers_figure(runs: Runs, d_t: float):
    """Every run's link 2 / obstacle 2 clearance and tracking error over time, one style per run.

    Args:
        runs: ``{key: (label, mode, run, feedback_gain)}``.
        d_t: the danger distance [m], drawn as a line.

    Returns:
        The matplotlib ``Figure`` (its legend to the right of the axes, outside the data).
    """
    fig = new_figure(11.0, 6.0)
    ax_d, ax_e = fig.subplots(2, 1, sharex=True)
    for n, ((label, _mode, r, _gain), style) in enumerate(zip(runs.values(), run_styles(len(runs)), strict=True)):
        marks = {**style, "markersize": 4, "linewidth": 1, "markevery": marks_along(n, len(r.t))}
        ax_d.plot(r.t, r.clearance[:, 1, 1], label=label, **marks)
        ax_e.semilogy(r.t[1:], np.maximum(r.tracking_error[1:], 1e-9), **marks)
    ax_d.axhline(d_t, color="tab:red", linestyle="--", linewidth=1, label="$d_T$")
    ax_d.set_ylabel("link 2 / obstacle 2 (m)")
    ax_e.set_ylabel("tracking error (m)")
    ax_e.set_xlabel("t (s)")
    ax_d.set_title("Every controller on the paper's scenario")
    for a in (ax_d, ax_e):
        a.grid(alpha=0.3)
    fig.legend(*ax_d.get_legend_handles_labels(), loc="outside right upper", fontsize=7)
    return fig


def _controllers(out: Path, runs: Runs, d_t: float, names: list[str]) -> None:
    _save(controllers_figure(runs, d_t), out, "controllers.png", names)


def _joint_series(out: Path, runs: Runs, name: str, velocity: bool, names: list[str]) -> None:
    fig = new_figure(10.0, 7.0)
    axes = fig.subplots(4, 2, sharex=True).ravel()
    limits = PA10_7C.velocity_limits if velocity else np.degrees(PA10_7C.position_limits)
    for j in range(PA10_7C.n_joints):
        ax = axes[j]
        for key, label in JOINT_RUNS:
            r = runs[key][2]
            values = r.joint_velocity[:, j] if velocity else np.degrees(r.q[:, j])
            ax.plot(r.t, values, linewidth=1, label=label)
        for sign in (-1, 1):
            ax.axhline(sign * limits[j], color="tab:red", linestyle="--", linewidth=0.8)
        ax.set_ylabel(f"joint {j + 1} ({'rad/s' if velocity else 'deg'})", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[-1].axis("off")
    for ax in axes[-3:-1]:
        ax.set_xlabel("t (s)")
        ax.tick_params(labelbottom=True)
    what = "velocities" if velocity else "angles"
    fig.suptitle(f"Joint {what} with their limits (dashed), ODE, no position limits enforced")
    _save(fig, out, name, names)


def _optimality(out: Path, metrics: dict[str, Any], names: list[str]) -> None:
    fig = new_figure(8.0, 5.0)
    axes = fig.subplots(2, 1, sharex=True)
    window = metrics["encounter"]
    for ax, (key, label) in zip(axes, JOINT_RUNS, strict=True):
        s = metrics["runs"][key]["optimum"]["series"]
        ax.plot(s["t"], s["distance"], label=r"$\|u - x^*\|$")
        ax.plot(s["t"], s["u_norm"], label=r"$\|u\|$", linestyle="--")
        ax.plot(s["t"], s["optimum_norm"], label=r"$\|x^*\|$", linestyle=":")
        ax.axvspan(*window, color="tab:red", alpha=0.1, label="encounter (eq. 11 run)")
        ax.set_ylabel("rad/s")
        ax.set_title(f"{label}, ODE: distance to the exact optimum of eq. (9)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[-1].set_xlabel("t (s)")
    _save(fig, out, "optimality.png", names)


def _slow_mode(out: Path, metrics: dict[str, Any], names: list[str]) -> None:
    fig = new_figure(8.0, 5.5)
    ax_l, ax_t = fig.subplots(2, 1, sharex=True)
    labels = {"dann": "eq. (11)", "dann-eq10": "eq. (10)", "dann-floor": "eq. (11) + floor"}
    for key, label in labels.items():
        s = metrics["slow_mode"][key]["series"]
        if s["t"]:
            ax_l.semilogy(s["t"], s["lambda"], ".", markersize=3, label=rf"{label}: smallest nonzero $\lambda(H)$")
            ax_t.semilogy(s["t"], s["tau"], ".", markersize=3, label=label)
    floor = metrics["slow_mode"]["dann-floor"]["series"]
    ax_l.semilogy(floor["t_all"], np.maximum(floor["null_rate"], 1e-12), linewidth=0.8,
                  label=r"eq. (11) + floor: null-space rate $\alpha (p + f)$")  # fmt: skip
    ax_l.set_ylabel("eigenvalue (1)")
    ax_t.set_ylabel(r"time constant $\epsilon / \lambda$ (s)")
    ax_t.set_xlabel("t (s)")
    ax_l.set_title("Slowest modes of the network's linearisation along the run (ODE)")
    for ax in (ax_l, ax_t):
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    _save(fig, out, "slow_mode.png", names)


def _gamma_sweep(out: Path, metrics: dict[str, Any], names: list[str]) -> None:
    sweep = metrics["gamma_sweep"]
    gammas = [e["gamma"] for e in sweep]
    fig = new_figure(8.0, 4.0)
    ax_p, ax_s = fig.subplots(1, 2)
    ax_p.semilogx(gammas, [1e3 * e["max_penetration"] for e in sweep], "o-", label="eq. (11)")
    ax_s.semilogx(gammas, [e["final_joint_speed"] for e in sweep], "o-", label=r"$\|u(T)\|$ (rad/s)")
    ax_s.semilogx(
        gammas, [abs(e["joint_travel"][0]) / np.pi for e in sweep], "s--", label=r"$|q_1(T) - q_1(0)|$ / $\pi$"
    )
    limit = (
        PA10_7C.position_limits[0] - abs(PaperTask().sample(np.random.default_rng(0)).initial_configuration[0])
    ) / np.pi
    ax_s.axhline(limit, color="tab:red", linestyle="--", linewidth=0.8, label="joint 1 limit")
    floors = [e for e in metrics["floor_sweep"] if e["floor"] == metrics["network"]["floor_variant"]["floor"]]
    if floors:
        ax_p.semilogx([e["gamma"] for e in floors], [1e3 * e["max_penetration"] for e in floors], "^", label="+ floor")
        ax_s.semilogx([e["gamma"] for e in floors], [e["final_joint_speed"] for e in floors], "^", label="+ floor")
    ax_p.set_xlabel(r"$\gamma$")
    ax_p.set_ylabel("max penetration of the danger zone (mm)")
    ax_s.set_xlabel(r"$\gamma$")
    ax_s.set_ylabel("self-motion at t = T")
    fig.suptitle("Gamma sweep (eq. 11, ODE): penetration against self-motion")
    for ax in (ax_p, ax_s):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    _save(fig, out, "gamma_sweep.png", names)


def write_figures(out: Path, runs: Runs, metrics: dict[str, Any]) -> list[str]:
    """Write every figure into ``out``; returns the file names.

    Args:
        out: output folder.
        runs: ``{key: (label, mode, run, feedback_gain)}`` with at least ``dann``,
            ``dann-no-avoidance`` and ``dann-floor``.
        metrics: the study's metrics (``encounter``, ``runs[..]["optimum"]``, ``slow_mode``,
            ``gamma_sweep``, ``floor_sweep``, ``danger_distance``).
    """
    d_t = metrics["danger_distance"]
    names: list[str] = []
    run = runs["dann"][2]
    _motion(out, run, d_t, names)
    _error(out, run, names)
    _distances(out, run, d_t, names)
    _without(out, runs, d_t, names)
    _controllers(out, runs, d_t, names)
    _joint_series(out, runs, "joint_angles.png", False, names)
    _joint_series(out, runs, "joint_velocities.png", True, names)
    _optimality(out, metrics, names)
    _slow_mode(out, metrics, names)
    _gamma_sweep(out, metrics, names)
    return names
