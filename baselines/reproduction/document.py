"""The reproduction's Markdown document, every number taken from the study's metrics.

:func:`render_document` turns the ``metrics.json`` of :func:`baselines.reproduction.experiments.run_reproduction`
into ``docs/paper-reproduction.md``. Verdicts on the paper's claims follow stated rules
(:func:`claim_rows`), so that a change of the numbers changes the verdicts.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pa10_gym.scoring import METRICS

__all__ = ["PAPER_CLAIMS", "PAPER_ERROR_BOUND", "claim_rows", "floor_verdict", "render_document"]

#: The paper's reported tracking error bound [m] (Fig. 3).
PAPER_ERROR_BOUND = 6e-4
#: The paper's claims, quoted from Sec. 4 and 3.
PAPER_CLAIMS = {
    "tracking": "tracking error less than 0.6 mm (Fig. 3)",
    "escape": "the links always tend to move away from the obstacle once they enter the danger zone (Figs. 4-7)",
    "without": "without obstacle avoidance, the link will collide with an obstacle (Fig. 7)",
    "infinity": "the weight on obstacle avoidance can be increased until infinity to ensure no collision (Sec. 3)",
    "smooth": "eq. (11) takes effect continuously, so the control signal changes smoothly (Sec. 3)",
    "neurons": "n neurons, against m + n + p for the dual network (Sec. 3)",
    "solves": "the network solves the time-varying QP (9) online (Secs. 4, 5)",
}
#: A link "moves away once inside" if its clearance stops falling within this time of entry [s].
PROMPT_ESCAPE = 0.05
#: Contact: clearance at or below this [m] (the env's contact tolerance).
CONTACT = 1e-9
#: The floor variant's cost per step may exceed eq. (11)'s by this factor and still count as equal.
COST_MARGIN = 1.25


#: Column heads of the env's metrics, from the one metric table (:data:`pa10_gym.scoring.METRICS`).
_MAX_ERROR = METRICS["max_tracking_error"].label()
_RMS_ERROR = METRICS["rms_tracking_error"].label()
_MIN_CLEARANCE = METRICS["min_clearance"].label()
_LIMIT_HITS = METRICS["joint_limit_hits"].label()


def _cell(name: str, value: float, digits: int) -> str:
    """``value`` of the env's metric ``name`` in the unit of its column (:data:`pa10_gym.scoring.METRICS`)."""
    return f"{METRICS[name].shown(value):.{digits}f}"


def _mm(x: float, digits: int = 3) -> str:
    return f"{1e3 * x:.{digits}f} mm"


def _deg(x: float) -> str:
    return f"{np.degrees(x):+.0f} deg"


def _fmt(x: float | None, spec: str = ".3f") -> str:
    return "n/a" if x is None else format(x, spec)


def _escape_row(metrics: dict[str, Any]) -> tuple[str, str]:
    events = metrics["zone_events"]["dann"]
    if not events:
        return "no link enters the danger zone", "not tested"
    parts, verdicts = [], []
    for e in events:
        left = "never leaves" if e["t_leave"] is None else f"leaves at {e['t_leave']:.2f} s"
        parts.append(
            f"link {e['link']} enters obstacle {e['obstacle']}'s zone at {e['t_enter']:.2f} s approaching at "
            f"{1e3 * e['approach_speed']:.0f} mm/s, keeps approaching for {e['approach_after_entry']:.2f} s to "
            f"{_mm(e['depth'], 1)} deep, {left}"
        )
        if e["t_leave"] is None:
            verdicts.append("not reproduced")
        elif e["approach_after_entry"] > PROMPT_ESCAPE:
            verdicts.append("partly")
        else:
            verdicts.append("reproduced")
    order = ("not reproduced", "partly", "reproduced")
    return "; ".join(parts), min(verdicts, key=order.index)


def claim_rows(metrics: dict[str, Any]) -> list[tuple[str, str, str]]:
    """``(claim, measured, verdict)`` for each of :data:`PAPER_CLAIMS`.

    Rules: tracking is reproduced if the faithful run's maximum error is below 0.6 mm; the escape
    claim if every link that enters the zone stops approaching within :data:`PROMPT_ESCAPE` of entry
    and leaves (partly if it leaves later); the collision claim if some reading of the scenario
    without avoidance reaches contact; "until infinity" if the largest gamma of the sweep keeps the
    zone with no joint past its limit (partly if only the limits fail); smoothness if eq. (11)'s
    largest joint acceleration is below eq. (10)'s; the neuron count if the DANN has fewer; solving the
    QP if the mean ``||u - x*||`` after the encounter is below 0.05 rad/s (partly if only before it).
    """
    runs = metrics["runs"]
    dann, eq10 = runs["dann"], runs["dann-eq10"]
    env = metrics["env_rate"]
    rows = []
    tracking = f"max {_mm(dann['max_tracking_error'])} in continuous time (K = 0)"
    if env:
        tracking += "; at the env's 10 ms: " + ", ".join(f"{k} {_mm(v['max_tracking_error'])}" for k, v in env.items())
    rows.append(
        (
            PAPER_CLAIMS["tracking"],
            tracking,
            "reproduced" if dann["max_tracking_error"] < PAPER_ERROR_BOUND else "not reproduced",
        )
    )
    rows.append((PAPER_CLAIMS["escape"], *_escape_row(metrics)))
    readings = metrics["scenario_readings"]
    free = runs["dann-no-avoidance"]["min_clearance_pairs"][1][1]
    with_ = dann["min_clearance_pairs"][1][1]
    if readings:
        closest = min(r["min_clearance_without"] for r in readings)
        text = (
            f"no collision: without avoidance the links come no closer than {_mm(closest, 1)} under any of the "
            f"{len(readings)} readings (tilt +-pi/6 x smooth/constant timing); link 2 / obstacle 2 "
            f"{_mm(free, 1)} without against {_mm(with_, 1)} with the scheme"
        )
        rows.append((PAPER_CLAIMS["without"], text, "reproduced" if closest <= CONTACT else "not reproduced"))
    sweep = metrics["gamma_sweep"]
    if sweep:
        top = max(sweep, key=lambda e: e["gamma"])
        ok_zone = top["max_penetration"] < 1e-3
        verdict = (
            "reproduced" if ok_zone and not top["joint_limit_exceeded"] else "partly" if ok_zone else "not reproduced"
        )
        rows.append(
            (
                PAPER_CLAIMS["infinity"],
                f"gamma = {top['gamma']:g}: penetration {_mm(top['max_penetration'], 2)}, but joint 1 travels "
                f"{_deg(top['joint_travel'][0])} and {'passes' if top['joint_limit_exceeded'] else 'stays within'} "
                f"its limits; ||u(T)|| = {top['final_joint_speed']:.2f} rad/s",
                verdict,
            )
        )
    rows.append(
        (
            PAPER_CLAIMS["smooth"],
            f"largest joint acceleration ||du/dt|| between samples: eq. (11) {dann['max_joint_acceleration']:.2f}, "
            f"eq. (10) {eq10['max_joint_acceleration']:.2f} rad/s^2 (mean change of the normalised action per "
            f"sample {dann['action_smoothness']:.2e} against {eq10['action_smoothness']:.2e})",
            "reproduced" if dann["max_joint_acceleration"] < eq10["max_joint_acceleration"] else "not reproduced",
        )
    )
    nt = metrics["neurons_and_time"]
    rows.append(
        (
            PAPER_CLAIMS["neurons"],
            f"{nt['dann']['neurons']} against a mean {nt['dual-net']['neurons_mean']:.1f} (max "
            f"{nt['dual-net']['neurons_max']}) on {nt['states']} random states; p counts eq. (8)'s octant rows, "
            f"three per critical point in the zone",
            "reproduced" if nt["dann"]["neurons"] < nt["dual-net"]["neurons_mean"] else "not reproduced",
        )
    )
    opt = dann["optimum"]
    verdict = (
        "reproduced" if opt["post"]["mean"] < 0.05 else "partly" if opt["pre"]["mean"] < 0.05 else "not reproduced"
    )
    rows.append(
        (
            PAPER_CLAIMS["solves"],
            f"||u - x*|| mean {opt['pre']['mean']:.3f} rad/s (max {opt['pre']['max']:.3f}) before the encounter, "
            f"{opt['post']['mean']:.3f} rad/s after it (||x*(T)|| = {opt['final_optimum_norm']:.3f} rad/s)",
            verdict,
        )
    )
    return rows


def floor_verdict(metrics: dict[str, Any]) -> tuple[bool, list[str]]:
    """Whether the floor variant beats eq. (11) at the env's rate on tracking, clearance, self-motion and cost.

    Returns ``(better, reasons)``: ``better`` if its maximum tracking error and final joint speed are
    lower, its minimum clearance higher, and its Newton iterations per call at most :data:`COST_MARGIN`
    times eq. (11)'s (iterations, not seconds: the two networks cost the same per iteration, and
    iterations do not depend on the machine's load).
    """
    runs = metrics["runs"]
    if "dann-step" not in runs or "dann-floor-step" not in runs:
        return False, ["the step-mode runs were not part of this study"]
    a, b = runs["dann-step"], runs["dann-floor-step"]
    checks = {
        "tracking": b["max_tracking_error"] < a["max_tracking_error"],
        "clearance": b["min_clearance"] > a["min_clearance"],
        "self-motion": b["final_joint_speed"] < a["final_joint_speed"],
        "cost per step": b["iterations_per_call"] <= COST_MARGIN * a["iterations_per_call"],
    }
    return all(checks.values()), [name for name, ok in checks.items() if not ok]


def _run_table(runs: dict[str, Any], pair: tuple[int, int] = (1, 1)) -> list[str]:
    lines = [
        f"| run | mode | K [1/s] | {_MAX_ERROR} | {_RMS_ERROR} | link 2 / obstacle 2 [mm] | {_MIN_CLEARANCE} | "
        "time in zone [s] | ||u(T)|| [rad/s] | joint 1 travel | limits | s per call |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: |",
    ]
    for s in runs.values():
        limits = (
            "passed" if s["joint_limit_exceeded"] else f"{s['joint_limit_hits']} hits" if s["joint_limit_hits"] else "-"
        )
        lines.append(
            f"| {s['label']} | {s['mode']} | {s['feedback_gain']:g} | "
            f"{_cell('max_tracking_error', s['max_tracking_error'], 3)} | "
            f"{_cell('rms_tracking_error', s['rms_tracking_error'], 3)} | "
            f"{_cell('min_clearance', s['min_clearance_pairs'][pair[0]][pair[1]], 2)} | "
            f"{_cell('min_clearance', s['min_clearance'], 2)} | {s['zone_time']:.2f} | {s['final_joint_speed']:.3f} | "
            f"{_deg(s['joint_travel'][0])} | {limits} | {s['seconds_per_call']:.2e} |"
        )
    return lines


def _header(metrics: dict[str, Any], quick: bool) -> list[str]:
    command = "pa10-gym reproduce --out outputs/reproduction --docs docs" + (" --quick" if quick else "")
    net, stepped = metrics["network"], metrics["stepped"]
    return [
        "# Reproducing Liu & Wang (2005), Sec. 4",
        "",
        f"Produced by `{command}` (wall time {metrics['wall_time_total']:.0f} s, CPU time "
        f"{metrics['cpu_time_total']:.0f} s on the machine that ran it);",
        "every number and figure below comes from that command. Scenario: " + metrics["scenario"] + "; obstacles",
        f"O1, O2 as points; d_T = {metrics['danger_distance']} m. Lengths in mm or m, joint speeds in rad/s.",
        "",
        f"- **Faithful runs (ODE)**: the coupled network (theta, u) of eq. (10)/(11) integrated by scipy's "
        f"{net['ode_method']} (analytic Jacobian, rtol {net['ode_rtol']:g}), epsilon = {net['epsilon']:g}, "
        f"alpha = {net['alpha']:g}, gamma = {net['gamma']:g}, no task-space feedback (K = 0), sampled every "
        f"{1e3 * net['ode_sample_period']:.0f} ms. As in the paper, no joint position limits are enforced.",
        f"- **Stepped runs**: every controller at the env's period of {1e3 * stepped['period']:.0f} ms through the "
        f"env's own simulation (`pa10_gym.simulation.Simulation`: zero-order hold, velocity box, position limits), "
        f"feedback gain K = {stepped['feedback_gain']:g} 1/s unless noted, scored by "
        "`pa10_gym.scoring.episode_metrics` like any env suite. Controllers see the exact float64 state.",
        f"- **Time in the zone** counts samples with a clearance below d_T - {_mm(metrics['zone_tolerance'], 1)} "
        "(a hard constraint rides the zone's edge within round-off of d_T; that is not inside).",
        "",
    ]


def _claims(metrics: dict[str, Any]) -> list[str]:
    lines = [
        "## The paper's claims",
        "",
        "Verdicts follow the rules of `baselines.reproduction.document.claim_rows`.",
        "",
        "| claim (paper) | measured here | verdict |",
        "| --- | --- | --- |",
    ]
    lines += [f"| {c} | {m} | **{v}** |" for c, m, v in claim_rows(metrics)]
    lines += [
        "",
        "![Fig. 2](figures/reproduction/fig2_motion.png)",
        "![Fig. 3](figures/reproduction/fig3_position_error.png)",
        "",
        "![Fig. 4](figures/reproduction/fig4_link1.png)",
        "![Fig. 5](figures/reproduction/fig5_link2.png)",
        "![Fig. 6](figures/reproduction/fig6_link3.png)",
        "![Fig. 7](figures/reproduction/fig7_link2_obstacle2.png)",
        "",
        "The figures' shapes depend on readings the extracted text leaves open (the circle's tilt sign and",
        "timing law, `docs/paper-notes.md`), so the curves are not expected to overlay the paper's; the",
        "claims above, and the four readings below, are what can be checked.",
        "",
    ]
    return lines


def _self_motion(metrics: dict[str, Any]) -> list[str]:
    runs = metrics["runs"]
    d, e = runs["dann"], runs["dann-eq10"]
    o, oe = d["optimum"], e["optimum"]
    window = metrics["encounter"]
    return [
        "## After the encounter: persistent self-motion",
        "",
        "In eq. (10)/(11) the objective's gradient u is weighted by alpha p(u), which vanishes on the feasible",
        "set: every feasible u is an equilibrium. Once the encounter has pushed u into the null space of the",
        "tracking rows, nothing pulls it back. At t = T under eq. (11), "
        f"||u(T)|| = {d['final_joint_speed']:.3f} rad/s while the minimum-norm optimum has "
        f"||x*(T)|| = {o['final_optimum_norm']:.3f} rad/s;",
        f"joint 1 has turned {_deg(d['joint_travel'][0])}, joint 6 {_deg(d['joint_travel'][5])}, and the arm is still",
        f"moving when the task ends (eq. 10: ||u(T)|| = {e['final_joint_speed']:.3f} rad/s, joint 1 "
        f"{_deg(e['joint_travel'][0])}).",
        "",
        f"| ||u - x*|| (rad/s), encounter {window[0]:.2f}-{window[1]:.2f} s | before: mean | before: max | during: max "
        "| after: mean | after: max |",
        "| --- | ---: | ---: | ---: | ---: | ---: |",
        *(
            f"| {label} | {x['pre']['mean']:.3f} | {x['pre']['max']:.3f} | {_fmt(x['during']['max'])} | "
            f"{x['post']['mean']:.3f} | {x['post']['max']:.3f} |"
            for label, x in (("eq. (11)", o), ("eq. (10)", oe))
        ),
        "",
        f"The median objective ratio ||u||^2 / ||x*||^2 over the whole run is {o['objective_ratio_median']:.3f} "
        f"({o['objective_ratio_states']} states with ||x*|| >= 0.01 rad/s): it is dominated by the states "
        f"before the encounter and hides the self-motion; after the encounter the median ratio is "
        f"{_fmt(o['objective_ratio_median_post'])}.",
        "",
        "![joint angles](figures/reproduction/joint_angles.png)",
        "![joint velocities](figures/reproduction/joint_velocities.png)",
        "![optimality](figures/reproduction/optimality.png)",
        "",
    ]


def _slow_mode(metrics: dict[str, Any]) -> list[str]:
    sm = metrics["slow_mode"]
    ev = {k: metrics["zone_events"][k] for k in ("dann", "dann-eq10")}
    depth = {k: max((e["depth"] for e in v), default=0.0) for k, v in ev.items()}
    speed = max((e["approach_speed"] for e in ev["dann"]), default=0.0)
    lines = [
        "## Why the link enters the zone: a slow mode",
        "",
        "The zero weight of eq. (11) at the zone's edge is not the cause: eq. (10), with a constant weight of 1, "
        f"penetrates {_mm(depth['dann-eq10'], 1)} (eq. 11: {_mm(depth['dann'], 1)}). The cause is the size of the "
        "obstacle rows. Near u the network is linear with",
        "dF/du = -alpha ((p + f) I + u grad p^T) - H, H = J^T J + sum_i w_i L_i^T L_i, so a violated obstacle row is",
        "corrected at the rate of H's smallest nonzero eigenvalue lambda, with time constant epsilon / lambda:",
        "",
        "| network | samples in zone | ||L_i|| [m^2/rad] | part of L_i outside the rows of J [m^2/rad] | "
        "lambda | epsilon / lambda [s] |",
        "| --- | ---: | --- | --- | --- | --- |",
    ]
    for key, label in (("dann", "eq. (11)"), ("dann-eq10", "eq. (10)")):
        s = sm[key]
        if "lambda_min" not in s:
            continue
        lines.append(
            f"| {label} | {s['samples_in_zone']} | {s['row_norm_min']:.4f} - {s['row_norm_max']:.4f} | "
            f"{s['row_perp_min']:.4f} - {s['row_perp_max']:.4f} | {s['lambda_min']:.1e} - {s['lambda_max']:.1e} | "
            f"{s['tau_min']:.3f} - {s['tau_max']:.3f} |"
        )
    tau = sm["dann-eq10"].get("tau_max", 0.0)
    lines += [
        "",
        f"With epsilon = {sm['dann']['epsilon']:g} the constraint acts over tens to hundreds of milliseconds, not "
        f"microseconds: link 2 enters at {1e3 * speed:.0f} mm/s, and {1e3 * speed:.0f} mm/s over "
        f"{tau:.2f} s is {_mm(speed * tau, 1)}, the order of the penetration. The null space of H "
        "(self-motion) has the rate alpha (p(u) + f), zero on the feasible set for the paper's f = 0. Under eq. (11) "
        "lambda also falls to zero at the zone's edge, where the weight gamma ln(d_T / d) vanishes.",
        "",
        "![slow mode](figures/reproduction/slow_mode.png)",
        "",
        "### The gamma sweep",
        "",
        "Larger gamma shortens the slow mode and cuts the penetration, but the self-motion grows:",
        "",
        f"| gamma | {_MIN_CLEARANCE} | max penetration [mm] | ||u(T)|| [rad/s] | joint 1 travel | joint 6 travel "
        f"| joint limit passed | {_MAX_ERROR} | RHS evaluations |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: |",
    ]
    for g in metrics["gamma_sweep"]:
        lines.append(
            f"| {g['gamma']:g} | {_cell('min_clearance', g['min_clearance'], 2)} | "
            f"{1e3 * g['max_penetration']:.2f} | "
            f"{g['final_joint_speed']:.3f} | {_deg(g['joint_travel'][0])} | {_deg(g['joint_travel'][5])} | "
            f"{'yes' if g['joint_limit_exceeded'] else 'no'} | "
            f"{_cell('max_tracking_error', g['max_tracking_error'], 3)} | "
            f"{g['rhs_evaluations']} |"
        )
    passed = [g for g in metrics["gamma_sweep"] if g["joint_limit_exceeded"]]
    if passed:
        first = min(passed, key=lambda g: g["gamma"])
        lines += [
            "",
            f"From gamma = {first['gamma']:g} a joint passes its position limit (joint 1 travels "
            f"{_deg(first['joint_travel'][0])} from 0, against its +-177 deg); the ODE runs do not enforce position "
            "limits, the env would stop the joint there.",
        ]
    lines += ["", "![gamma sweep](figures/reproduction/gamma_sweep.png)", ""]
    return lines


def _readings(metrics: dict[str, Any]) -> list[str]:
    readings = metrics["scenario_readings"]
    if not readings:
        return []
    lines = [
        "## The four readings of the scenario",
        "",
        "The extracted text fixes neither the sign of the circle's tilt nor its timing law. Minimum clearances",
        "[mm] of every link and obstacle, eq. (11) ODE runs, without and with the obstacle terms:",
        "",
        "| tilt | timing | without: link 2 / obs. 2 | without: min | with: link 2 / obs. 2 | with: min "
        f"| with: {_MAX_ERROR} |",
        "| ---: | --- | ---: | ---: | ---: | ---: | ---: |",
    ]
    clearances = ("min_distance_without", "min_clearance_without", "min_distance_with", "min_clearance_with")
    for r in readings:
        values = [r[key][1][1] if key.startswith("min_distance") else r[key] for key in clearances]  # link 2 / obs. 2
        cells = [_cell("min_clearance", v, 2) for v in values] + [
            _cell("max_tracking_error", r["max_tracking_error_with"], 3)
        ]
        lines.append(f"| {np.degrees(r['tilt']):+.0f} deg | {r['timing']} | " + " | ".join(cells) + " |")
    return [*lines, ""]


def _env_rate(metrics: dict[str, Any]) -> list[str]:
    env = metrics["env_rate"]
    if not env:
        return []
    rows = [
        f"| {s['feedback_gain']:g} | {_cell('max_tracking_error', s['max_tracking_error'], 3)} | "
        f"{_cell('rms_tracking_error', s['rms_tracking_error'], 3)} | "
        f"{_cell('min_clearance', s['min_clearance'], 2)} | {s['final_joint_speed']:.3f} | {s['joint_limit_hits']} | "
        f"{s['seconds_per_call']:.2e} |"
        for s in env.values()
    ]
    lines = [
        "## At the env's rate",
        "",
        "The env runs at 10 ms. The DANN in step mode there (the network advanced over each period, the joints held):",
        "",
        f"| K [1/s] | {_MAX_ERROR} | {_RMS_ERROR} | {_MIN_CLEARANCE} | ||u(T)|| [rad/s] | {_LIMIT_HITS} | s per call |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
        *rows,
    ]
    k0 = env.get("K=0")
    if k0 is not None:
        above = "above" if k0["max_tracking_error"] > PAPER_ERROR_BOUND else "below"
        lines += [
            "",
            f"With the paper's K = 0 the error at 10 ms is {_mm(k0['max_tracking_error'], 2)}, {above} the 0.6 mm "
            "bound: holding the joints over a period and integrating them explicitly drifts, and nothing corrects it.",
        ]
    lines.append("")
    return lines


def _controllers(metrics: dict[str, Any]) -> list[str]:
    runs = metrics["runs"]
    lines = [
        "## Every controller on the paper's scenario",
        "",
        *_run_table(runs),
        "",
        "'s per call' is the wall time per right-hand-side evaluation for ODE runs, and the median of the",
        "controller's own time per call for stepped runs (warm: a network keeps its neurons between periods,",
        "as in the env).",
        "'limits': 'passed' where an ODE run took a joint past its position limit, else the steps where the env",
        "stopped a joint there.",
        "",
    ]
    if "dual-net" in runs and "jn" in runs:
        d, j = runs["dual-net"], runs["jn"]
        exact = runs.get("dual-net-exact")
        failure = (
            f"at 10 ms its max error is {_mm(exact['max_tracking_error'], 1)} and its commands reach the joints' "
            f"velocity limits (largest |u_j| / limit {exact['max_velocity_ratio']:.2f}), "
            if exact
            else ""
        )
        lines += [
            "Eq. (8)'s octant rows leave no feasible velocity over part of the paper's task (quadprog takes its "
            "slack relaxation there). Ref. [4]'s dual network has no equilibrium where its QP is infeasible: "
            "its neurons grow while the problem stays so. Moving the arm at that growing command every 1 ms "
            "leaves the infeasible set within a few periods; held over the env's 10 ms it overshoots: "
            f"{failure}against quadprog's {_mm(j['max_tracking_error'], 1)}. With the slacks of its tracking "
            "and obstacle rows penalised (the relaxation of quadprog's fallback, rho = 1e4; "
            "`baselines.dual_network`) the network settles on the relaxed optimum, feasible or not: max error "
            f"{_mm(d['max_tracking_error'], 1)}, largest |u_j| / limit {d['max_velocity_ratio']:.2f}.",
            "",
        ]
    lines += ["![controllers](figures/reproduction/controllers.png)", ""]
    return lines


def _eq4(metrics: dict[str, Any]) -> list[str]:
    runs = metrics["runs"]
    if "eq4" not in runs:
        return []
    a = runs["eq4"]
    lines = [
        "## Eq. (4), and a fairer foil",
        "",
        "The paper rejects eq. (4) (escape velocities as equalities) because the escape speed is hard to choose",
        "and the stacked system may be over-determined. The project's eq. (4) makes two choices the paper does",
        "not: a fixed escape speed of 0.05 m/s for every critical point in the zone, and escape rows weighted",
        "like the tracking rows, with no velocity bounds. Those choices make it a strawman: "
        f"max error {_mm(a['max_tracking_error'], 1)}, minimum clearance {_mm(a['min_clearance'], 1)}.",
    ]
    if "eq4-weighted" in runs:
        b = runs["eq4-weighted"]
        lines += [
            "A fairer variant (`baselines.reproduction.escape.WeightedEscapeController`) weights each escape row",
            "by its depth in the zone, (d_T - c) / d_T (zero at the edge), keeps the joint velocity bounds and",
            "solves by bounded least squares: max error "
            f"{_mm(b['max_tracking_error'], 1)}, minimum clearance {_mm(b['min_clearance'], 1)}, time in the zone "
            f"{b['zone_time']:.2f} s (eq. 9's exact QP: {_mm(runs['qp']['max_tracking_error'], 3)}, "
            f"{_mm(runs['qp']['min_clearance'], 1)}).",
        ]
    lines.append("")
    return lines


def _floor(metrics: dict[str, Any]) -> list[str]:
    runs = metrics["runs"]
    fv = metrics["network"]["floor_variant"]
    keys = [("ODE, K = 0", "dann", "dann-floor"), ("10 ms, K = 20", "dann-step", "dann-floor-step")]
    keys = [k for k in keys if k[1] in runs and k[2] in runs]
    f = fv["floor"]
    lines = [
        "## Beyond the paper: a floor on the annealing term",
        "",
        "The variant adds a floor f to the annealing weight: epsilon du/dt = -alpha (p(u) + f) u - grad p(u). On the",
        "feasible set u now decays at the rate alpha f / epsilon "
        f"(time constant {metrics['network']['epsilon'] / (metrics['network']['alpha'] * f):.2f} s for f = {f:g}), so "
        "the equilibrium is the minimiser of alpha f/2 ||u||^2 + p(u), a penalty approximation of the minimum-norm "
        "feasible velocity. The floor also pulls against the weak obstacle rows, so it comes with a larger gamma "
        f"(here {fv['gamma']:g}). Compared with eq. (11):",
        "",
        f"| setting | network | {_MAX_ERROR} | {_MIN_CLEARANCE} | ||u(T)|| [rad/s] | joint 1 travel | "
        "||u - x*|| after [rad/s] | s per call | calls | Newton iterations per call |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for setting, a, b in keys:
        for key, label in ((a, "eq. (11)"), (b, f"+ floor {f:g}, gamma {fv['gamma']:g}")):
            s = runs[key]
            lines.append(
                f"| {setting} | {label} | {_cell('max_tracking_error', s['max_tracking_error'], 3)} | "
                f"{_cell('min_clearance', s['min_clearance'], 2)} | "
                f"{s['final_joint_speed']:.3f} | {_deg(s['joint_travel'][0])} | {s['optimum']['post']['mean']:.3f} | "
                f"{s['seconds_per_call']:.2e} | {s['calls']} | {_fmt(s['iterations_per_call'], '.2f')} |"
            )
    better, failed = floor_verdict(metrics)
    lines.append("")
    if "dann" in runs and "dann-floor" in runs:
        ratio = runs["dann-floor"]["calls"] / runs["dann"]["calls"]
        lines.append(
            f"In continuous time the floor variant needs {ratio:.1f}x the right-hand-side evaluations of eq. (11) "
            "(the sweeps below show how the floor and gamma each add to them)."
        )
    if better:
        lines.append(
            "At the env's rate it is better on all four (tracking, clearance, self-motion, and cost per step: Newton "
            f"iterations per call within {COST_MARGIN:g}x), so it is offered as the controller `dann-floor`."
        )
    else:
        lines.append(f"It is not better on every count (worse on: {', '.join(failed)}); `dann-floor` stays an option.")
    if (
        "dann" in runs
        and "dann-floor" in runs
        and runs["dann-floor"]["max_tracking_error"] > runs["dann"]["max_tracking_error"]
    ):
        lines.append(
            "In continuous time with K = 0 its tracking error is larger "
            f"({_mm(runs['dann-floor']['max_tracking_error'])} against {_mm(runs['dann']['max_tracking_error'])}): "
            "the floor biases the equilibrium off the tracking rows by about alpha f (J J^T)^-1 r_dot, "
            "which K = 0 never corrects."
        )
    lines += [
        "",
        "Floor against gamma (ODE, K = 0): the floor alone, at the paper's gamma = 10, trades clearance for "
        "the end of self-motion.",
        "",
        f"| floor | gamma | {_MIN_CLEARANCE} | ||u(T)|| [rad/s] | joint 1 travel | {_MAX_ERROR} | RHS evaluations |",
        "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for e in metrics["floor_sweep"]:
        lines.append(
            f"| {e['floor']:g} | {e['gamma']:g} | {_cell('min_clearance', e['min_clearance'], 2)} | "
            f"{e['final_joint_speed']:.4f} | {_deg(e['joint_travel'][0])} | "
            f"{_cell('max_tracking_error', e['max_tracking_error'], 3)} | {e['rhs_evaluations']} |"
        )
    lines.append("")
    return lines


def _beyond(metrics: dict[str, Any]) -> list[str]:
    o = metrics["runs"]["dann"]["optimum"]
    fs = metrics["feasible_sets"]
    ratio = fs["objective_ratio_eq8_over_eq7"]
    nt = metrics["neurons_and_time"]
    warm = {k: metrics["runs"][k]["seconds_per_call"] for k in ("dann-step", "dual-net", "qp") if k in metrics["runs"]}
    return [
        "## Other measurements beyond the paper",
        "",
        "### Constraint violation of the network's u, per row kind (eq. 11, ODE)",
        "",
        "| rows | largest violation | unit |",
        "| --- | ---: | --- |",
        f"| tracking, ||J u - r_dot|| | {o['tracking_residual_max']:.2e} | m/s |",
        f"| obstacle rows, L_i u | {o['obstacle_row_violation_max']:.2e} | m^2/s |",
        f"| the same as an approach speed, L_i u / ||O_i C_i|| | {o['obstacle_approach_speed_max']:.3f} | m/s |",
        f"| joint velocity bounds | {o['bound_violation_max']:.2e} | rad/s |",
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
        "| solver | neurons | cold start: median ms per solve | warm, on the paper run: ms per call |",
        "| --- | --- | ---: | ---: |",
        f"| DANN eq. (11), step mode | {nt['dann']['neurons']} | {1e3 * nt['dann']['seconds_per_solve_median']:.3f} | "
        f"{_fmt(1e3 * warm['dann-step'] if 'dann-step' in warm else None)} |",
        f"| dual network, eq. (8) | m + n + p: mean {nt['dual-net']['neurons_mean']:.1f}, max "
        f"{nt['dual-net']['neurons_max']} | {1e3 * nt['dual-net']['seconds_per_solve_median']:.3f} | "
        f"{_fmt(1e3 * warm['dual-net'] if 'dual-net' in warm else None)} |",
        f"| quadprog, eq. (9) | - | {1e3 * nt['qp']['seconds_per_solve_median']:.3f} | "
        f"{_fmt(1e3 * warm['qp'] if 'qp' in warm else None)} |",
        "",
        f"Cold start: {nt['states']} random states, the network reset before each (u = 0), one 10 ms period each.",
        f"p counts eq. (8)'s octant rows, three per critical point in the zone (mean "
        f"{nt['dual-net']['critical_points_mean']:.2f} points); eq. (7) has one row per point. Warm: the stepped "
        "runs above, the network carried from period to period as in the env.",
        "",
    ]


def _markdown(text: str) -> str:
    """Norms as ``‖x‖`` (a ``|`` would split a table cell) and ``x*`` escaped (not emphasis)."""
    return text.replace("||", "\u2016").replace("x*", "x\\*")


def render_document(metrics: dict[str, Any], quick: bool = False) -> str:
    """The results document, every number taken from ``metrics`` (the study's ``metrics.json``)."""
    lines = [
        *_header(metrics, quick),
        *_claims(metrics),
        *_self_motion(metrics),
        *_slow_mode(metrics),
        *_readings(metrics),
        *_env_rate(metrics),
        *_controllers(metrics),
        *_eq4(metrics),
        *_floor(metrics),
        *_beyond(metrics),
    ]
    return _markdown("\n".join(lines))
