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
from pa10_gym.plotting import legend_beside, marks_along, new_figure, run_styles
from pa10_gym.robot import PA10_7C
from pa10_gym.tasks import PaperTask

__all__ = [
    "controllers_figure",
    "distance_figure",
    "error_figure",
    "gamma_sweep_figure",
    "joint_series_figure",
    "motion_figure",
    "optimality_figure",
    "run_styles",
    "slow_mode_figure",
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


def motion_figure(run: ScenarioRun, d_t: float):
    """Fig. 2: the arm's motion (20 poses along the run), the desired path, the end effector's path and the
    obstacles with their danger spheres of radius ``d_t`` [m], in 3D; the legend below the axes."""
    scenario = PaperTask().sample(np.random.default_rng(0))
    fig = new_figure(6.0, 6.8)
    ax = fig.add_subplot(projection="3d")
    kin = PA10_7C.forward(run.q[:: max(1, len(run.t) // 20)])
    for n, origins in enumerate(kin.origins):
        pts = origins[[0, 1, 3, 5, 7]]
        ax.plot(
            *pts.T,
            color="tab:blue",
            alpha=0.35,
            linewidth=1.2,
            label="arm (20 poses along the run)" if n == 0 else None,
        )
    ax.plot(*run.desired.T, color="0.4", linestyle="--", linewidth=1, label="desired path")
    ax.plot(*run.end_effector.T, color="tab:green", linewidth=1.5, label="end-effector path")
    centres = scenario.obstacles.centers
    ax.scatter(
        *centres.T, color="tab:red", s=30, label=f"obstacles, danger spheres $d_T$ = {d_t:g} m", depthshade=False
    )
    for centre in centres:
        _sphere(ax, centre, d_t)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_box_aspect((1, 1, 1.4))
    ax.view_init(20, 40)
    fig.suptitle("Fig. 2: motion of the PA10 tracking the circle, positions in m\n(DANN eq. 11, ODE)")
    legend_beside(fig, ax, loc="outside lower center", ncol=2)
    return fig


def _motion(out: Path, run: ScenarioRun, d_t: float, names: list[str]) -> None:
    _save(motion_figure(run, d_t), out, "fig2_motion.png", names)


def _styled(ax, n: int, count: int, t: np.ndarray, values: np.ndarray, label: str) -> None:
    """Plot the ``n``-th of ``count`` lines of ``ax`` in its own colour, marker and line style."""
    style = run_styles(count)[n]
    ax.plot(t, values, label=label, markersize=4, linewidth=1.2, markevery=marks_along(n, len(t)), **style)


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
    legend_beside(fig, ax)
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
    legend_beside(fig, ax)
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
    legend_beside(fig, ax)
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
    _danger_line(ax_d, d_t)
    ax_d.set_ylabel("d, link 2 / obstacle 2 (m)")
    ax_e.set_ylabel("tracking error (m)")
    ax_e.set_xlabel("t (s)")
    fig.suptitle(
        "Every controller on the paper's scenario: distance d from link 2 to obstacle 2 (top) and\n"
        "tracking error, end effector to the desired point (bottom, log scale)"
    )
    for a in (ax_d, ax_e):
        a.grid(alpha=0.3)
    legend_beside(fig, ax_d, fontsize=7)
    return fig


def _controllers(out: Path, runs: Runs, d_t: float, names: list[str]) -> None:
    _save(controllers_figure(runs, d_t), out, "controllers.png", names)


def joint_series_figure(runs: Runs, velocity: bool):
    """The joint angles [deg] (or velocities [rad/s]) of the runs of :data:`JOINT_RUNS` over time, one
    panel per joint, with the joint's limits; one legend to the right of the panels.

    Args:
        runs: ``{key: (label, mode, run, feedback_gain)}`` with the keys of :data:`JOINT_RUNS`.
        velocity: draw the joint velocities instead of the angles.
    """
    fig = new_figure(10.0, 7.0)
    axes = fig.subplots(4, 2, sharex=True).ravel()
    limits = PA10_7C.velocity_limits if velocity else np.degrees(PA10_7C.position_limits)
    unit = "rad/s" if velocity else "deg"
    symbol = r"$\dot q_j$" if velocity else "$q_j$"
    for j in range(PA10_7C.n_joints):
        ax = axes[j]
        for n, (key, label) in enumerate(JOINT_RUNS):
            r = runs[key][2]
            values = r.joint_velocity[:, j] if velocity else np.degrees(r.q[:, j])
            _styled(ax, n, len(JOINT_RUNS), r.t, values, label)
        for sign in (-1, 1):
            ax.axhline(sign * limits[j], color="tab:red", linestyle="--", linewidth=0.8,
                       label=f"joint limit ({unit})" if sign > 0 else None)  # fmt: skip
        ax.set_ylabel(f"joint {j + 1} ({unit})", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].remove()
    for ax in axes[-3:-1]:
        ax.set_xlabel("t (s)")
        ax.tick_params(labelbottom=True)
    what = "velocities" if velocity else "angles"
    fig.suptitle(f"Joint {what} {symbol} ({unit}) with their limits, ODE, no position limits enforced")
    legend_beside(fig, axes[0])
    return fig


def _joint_series(out: Path, runs: Runs, name: str, velocity: bool, names: list[str]) -> None:
    _save(joint_series_figure(runs, velocity), out, name, names)


def optimality_figure(metrics: dict[str, Any]):
    """Per run of :data:`JOINT_RUNS`, the distance [rad/s] of the network's joint velocity ``u`` to the
    exact optimum ``x*`` of eq. (9) over time, beside the norms of both; the encounter shaded."""
    fig = new_figure(8.5, 5.0)
    axes = fig.subplots(2, 1, sharex=True)
    window = metrics["encounter"]
    for ax, (key, label) in zip(axes, JOINT_RUNS, strict=True):
        s = metrics["runs"][key]["optimum"]["series"]
        t = np.asarray(s["t"])
        for n, (name, what) in enumerate((("distance", r"$\|u - x^*\|$, distance to the optimum"),
                                          ("u_norm", r"$\|u\|$, network output"),
                                          ("optimum_norm", r"$\|x^*\|$, exact optimum"))):  # fmt: skip
            _styled(ax, n, 3, t, np.asarray(s[name]), what)
        ax.axvspan(*window, color="tab:red", alpha=0.1, label="encounter (eq. 11 run)")
        ax.set_ylabel("joint speed (rad/s)")
        ax.set_title(f"{label}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t (s)")
    fig.suptitle("Distance of the network's joint velocity u to the exact optimum x* of eq. (9), ODE")
    legend_beside(fig, *axes)
    return fig


def _optimality(out: Path, metrics: dict[str, Any], names: list[str]) -> None:
    _save(optimality_figure(metrics), out, "optimality.png", names)


def slow_mode_figure(metrics: dict[str, Any]):
    """The smallest nonzero eigenvalue of the network's linearisation (top) and its time constant [s]
    (bottom) along the runs, one colour and marker per network variant."""
    fig = new_figure(8.5, 5.5)
    ax_l, ax_t = fig.subplots(2, 1, sharex=True)
    labels = {"dann": "eq. (11)", "dann-eq10": "eq. (10)", "dann-floor": "eq. (11) + floor"}
    styles = run_styles(len(labels) + 1)
    for style, (key, label) in zip(styles, labels.items(), strict=False):
        s = metrics["slow_mode"][key]["series"]
        if s["t"]:
            dots = {**style, "linestyle": "none", "markersize": 3}
            ax_l.semilogy(s["t"], s["lambda"], label=label, **dots)
            ax_t.semilogy(s["t"], s["tau"], label=label, **dots)
    floor = metrics["slow_mode"]["dann-floor"]["series"]
    ax_l.semilogy(floor["t_all"], np.maximum(floor["null_rate"], 1e-12), linewidth=0.8, color=styles[-1]["color"],
                  label=r"eq. (11) + floor: null-space rate $\alpha (p + f)$")  # fmt: skip
    ax_l.set_ylabel(r"smallest nonzero $\lambda(H)$ (1)")
    ax_t.set_ylabel(r"time constant $\epsilon / \lambda$ (s)")
    ax_t.set_xlabel("t (s)")
    fig.suptitle(
        "Slowest mode of the network's linearisation along the run (ODE):\n"
        r"its eigenvalue $\lambda$ (top) and time constant $\epsilon / \lambda$ (bottom)"
    )
    for ax in (ax_l, ax_t):
        ax.grid(alpha=0.3, which="both")
    legend_beside(fig, ax_l, ax_t)
    return fig


def _slow_mode(out: Path, metrics: dict[str, Any], names: list[str]) -> None:
    _save(slow_mode_figure(metrics), out, "slow_mode.png", names)


def gamma_sweep_figure(metrics: dict[str, Any]):
    """Against the avoidance gain gamma: the largest penetration [mm] of the danger zone (left) and the
    self-motion left at the end of the run (right), for eq. (11) and eq. (11) with the floor."""
    sweep = metrics["gamma_sweep"]
    gammas = [e["gamma"] for e in sweep]
    fig = new_figure(10.0, 4.2)
    ax_p, ax_s = fig.subplots(1, 2)
    styles = run_styles(5)
    ax_p.semilogx(gammas, [1e3 * e["max_penetration"] for e in sweep], label="max penetration, eq. (11)", **styles[0])
    ax_s.semilogx(gammas, [e["final_joint_speed"] for e in sweep], label=r"$\|u(T)\|$ (rad/s), eq. (11)",
                  **styles[1])  # fmt: skip
    ax_s.semilogx(gammas, [abs(e["joint_travel"][0]) / np.pi for e in sweep],
                  label=r"$|q_1(T) - q_1(0)|$ / $\pi$ (1), eq. (11)", **styles[2])  # fmt: skip
    limit = (
        PA10_7C.position_limits[0] - abs(PaperTask().sample(np.random.default_rng(0)).initial_configuration[0])
    ) / np.pi
    ax_s.axhline(limit, color="tab:red", linestyle="--", linewidth=0.8, label=r"joint 1 limit / $\pi$ (1)")
    floors = [e for e in metrics["floor_sweep"] if e["floor"] == metrics["network"]["floor_variant"]["floor"]]
    if floors:
        dots = {"linestyle": "none", "markersize": 7}
        ax_p.semilogx([e["gamma"] for e in floors], [1e3 * e["max_penetration"] for e in floors],
                      label="max penetration, eq. (11) + floor", **{**styles[3], **dots})  # fmt: skip
        ax_s.semilogx([e["gamma"] for e in floors], [e["final_joint_speed"] for e in floors],
                      label=r"$\|u(T)\|$ (rad/s), eq. (11) + floor", **{**styles[4], **dots})  # fmt: skip
    ax_p.set_xlabel(r"avoidance gain $\gamma$")
    ax_p.set_ylabel("max penetration of the danger zone (mm)")
    ax_s.set_xlabel(r"avoidance gain $\gamma$")
    ax_s.set_ylabel(r"self-motion at t = T: $\|u\|$ (rad/s), $|\Delta q_1| / \pi$ (1)")
    fig.suptitle(
        r"Gamma sweep (eq. 11, ODE): largest penetration of the danger zone (left)"
        "\nagainst the self-motion left at the end of the run (right)"
    )
    for ax in (ax_p, ax_s):
        ax.grid(alpha=0.3)
    legend_beside(fig, ax_p, ax_s, loc="outside lower center", fontsize=7, ncol=3)
    return fig


def _gamma_sweep(out: Path, metrics: dict[str, Any], names: list[str]) -> None:
    _save(gamma_sweep_figure(metrics), out, "gamma_sweep.png", names)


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
