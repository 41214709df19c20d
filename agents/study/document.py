"""The study's document (``comparison.md``), written from a :class:`~agents.study.analysis.StudyAnalysis`.

Every number and every sentence that compares two policies comes from the analysis: a policy is
said to beat or trail the reference only where the paired 95 % interval of the difference lies
above or below zero; otherwise the text says that the data cannot tell. Every string of the study
file (description, budget notes, file paths, the command) is escaped (:func:`text`, :func:`code`,
:func:`code_block`), so that no Markdown or HTML in it reaches the reader's renderer.
"""

from __future__ import annotations

import html
import re
from pathlib import Path
from typing import Any

import numpy as np

from agents.agent_names import AGENTS
from agents.study.analysis import FLAT_CHANGE, StudyAnalysis, SuiteRow, curve_flatness
from agents.study.statistics import Interval
from pa10_gym.scoring import METRICS
from pa10_gym.suites import HANDICAP_SWEEPS

__all__ = ["TITLE", "code", "code_block", "document", "documented_study", "suite_paragraph", "text", "write_document"]

#: The document's first line, with the study's name: what :func:`documented_study` reads back.
TITLE = "# The study: classical against learned avoidance ({name})"
_TITLE = re.compile(r"# The study: classical against learned avoidance \((?P<name>.+)\)")
#: Characters Markdown gives a meaning to (``<``, ``>`` and ``&`` become HTML entities instead).
_PUNCTUATION = re.compile(r"([\\`*_{}\[\]()#+!|~])")
_RETURN, _COST, _COLLISION, _SUCCESS, _RMS = (
    METRICS[k] for k in ("episode_return", "danger_time", "collision", "success", "rms_tracking_error")
)


def text(value: Any) -> str:
    """``value`` as plain Markdown text: one line, Markdown punctuation backslash-escaped, ``<>&`` as entities."""
    flat = " ".join(str(value).split())
    return html.escape(_PUNCTUATION.sub(r"\\\1", flat), quote=False)


def _fence(value: str, char: str = "`") -> str:
    runs = [len(m) for m in re.findall(f"{re.escape(char)}+", value)]
    return char * (max(runs, default=0) + 1)


def code(value: Any) -> str:
    """``value`` as an inline code span (one line; a fence longer than any backtick run in it)."""
    flat = " ".join(str(value).split())
    fence = _fence(flat)
    pad = " " if flat.startswith("`") or flat.endswith("`") or not flat else ""
    return f"{fence}{pad}{flat}{pad}{fence}"


def code_block(value: Any) -> str:
    """``value`` as a fenced code block (a fence longer than any backtick run in it, at least three)."""
    body = str(value)
    fence = "`" * max(3, len(_fence(body)))
    return f"{fence}\n{body}\n{fence}\n"


def _ci(interval: Interval | None, fmt: str = "{:.1f}", scale: float = 1.0) -> str:
    if interval is None:
        return "undefined"
    v, lo, hi = (scale * x for x in (interval.value, interval.low, interval.high))
    return f"{fmt.format(v)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def _signed(interval: Interval | None, fmt: str = "{:+.1f}", scale: float = 1.0) -> str:
    if interval is None:
        return "-"
    v, lo, hi = (scale * x for x in (interval.value, interval.low, interval.high))
    return f"{fmt.format(v)} [{fmt.format(lo)}, {fmt.format(hi)}]"


def _minutes(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.2f} h"
    return f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.0f} s"


def _steps(value: float) -> str:
    return f"{round(float(value)):,}"


def _names(items: list[str]) -> str:
    return ", ".join(code(n) for n in items) if items else "none"


def _settings(settings: Any) -> str:
    items = dict(settings)
    return ", ".join(code(f"{k}={v!r}") for k, v in items.items()) if items else "defaults"


def _learned(analysis: StudyAnalysis, suite: str) -> list[str]:
    return [p.name for p in analysis.config.policies if p.learned and p.name in analysis.rows[suite]]


def _cost(analysis: StudyAnalysis, name: str) -> str:
    """A learned policy's training cost: env steps and wall time per seed, the tuning behind it."""
    b = analysis.budgets[name]
    tuning = (
        f", tuned by {b.tuning_trials} trials x {_steps(b.tuning_steps)} steps" if b.tuning_trials else ", not tuned"
    )
    return (
        f"{_steps(np.mean(b.timesteps))} env steps and {_minutes(float(np.mean(b.wall_s)))} of training per seed "
        f"on {code(b.distribution)}{tuning}"
    )


def _difference(row: SuiteRow, ref: SuiteRow) -> str:
    score = f"normalised score {_ci(row.score_norm, '{:.2f}')}" if row.score_norm is not None else ""
    collisions = (
        f"collision rate {row.collision.value:.3f} against {ref.collision.value:.3f}, difference "
        f"{_signed(row.diff_collision, '{:+.3f}')}"
    )
    return f"{_signed(row.diff_return)} in mean return ({', '.join(s for s in (score, collisions) if s)})"


def suite_paragraph(analysis: StudyAnalysis, suite: str) -> str:
    """The answer for ``suite``: which learned policies beat the reference, by how much and at what cost."""
    config = analysis.config
    ref_name, zero_name = config.reference, config.anchor
    rows = analysis.rows[suite]
    ref, zero = rows[ref_name], rows[zero_name]
    s = config.suite(suite)
    scenarios = ref.scenarios
    head = (
        f"**{text(suite)}** ({scenarios} held-out scenario{'s' if scenarios != 1 else ''}, {code(s.env_id)}, "
        f"{_settings(s.settings)}): {code(ref_name)} has a mean return of {_ci(ref.return_mean)} (normalised score 1), "
        f"a collision rate of {_ci(ref.collision, '{:.3f}')} and a success rate of {_ci(ref.success, '{:.3f}')}; "
        f"{code(zero_name)} (score 0) {_ci(zero.return_mean)}."
    )
    parts = [head]
    if scenarios == 1:
        parts.append(
            "With one scenario a controller's interval is a point (it is deterministic) and a learned policy's "
            "covers its training seeds only: nothing here generalises to other scenarios."
        )
    learned = _learned(analysis, suite)
    if not learned:
        parts.append("No learned policy is scored on this suite.")
    else:
        better = [n for n in learned if rows[n].verdicts["return"] == "better"]
        worse = [n for n in learned if rows[n].verdicts["return"] == "worse"]
        unclear = [n for n in learned if rows[n].verdicts["return"] == "cannot tell"]
        if better:
            details = "; ".join(
                f"{code(n)} by {_difference(rows[n], ref)}, at {_cost(analysis, n)}"
                for n in sorted(better, key=lambda n: -rows[n].diff_return.value)
            )
            parts.append(
                f"Learned policies that beat {code(ref_name)} (the paired 95 % interval of the mean-return "
                f"difference above zero): {details}."
            )
        else:
            best = max(learned, key=lambda n: rows[n].diff_return.value)
            parts.append(
                f"No learned policy beats {code(ref_name)} here (no paired interval of the mean-return difference "
                f"lies above zero); the closest, {code(best)}, is {_difference(rows[best], ref)}, at "
                f"{_cost(analysis, best)}."
            )
        if worse:
            parts.append(
                f"Below {code(ref_name)} (interval below zero): "
                + ", ".join(f"{code(n)} {_signed(rows[n].diff_return)}" for n in worse)
                + "."
            )
        if unclear:
            parts.append(f"For {_names(unclear)} the data cannot tell the mean return from {code(ref_name)}'s.")
        fewer = [n for n in learned if rows[n].verdicts["collision"] == "better"]
        more = [n for n in learned if rows[n].verdicts["collision"] == "worse"]
        parts.append(
            f"Fewer collisions than {code(ref_name)} (paired interval below zero): {_names(fewer)}; more: "
            f"{_names(more)}; the data cannot tell for the rest."
        )
        residual = [n for n in learned if AGENTS[analysis.config.policy(n).agent].mode == "residual"]
        if residual:
            won = [n for n in residual if n in better]
            lost = [n for n in residual if n not in won]
            parts.append(
                f"Of the residual policies (a correction of the DANN) scored here, {_names(won)} "
                f"beat{'s' if len(won) == 1 else ''} {code(ref_name)}"
                + (f"; {_names(lost)} {'does' if len(lost) == 1 else 'do'} not." if lost else ".")
            )
    controllers = [p.name for p in config.policies if not p.learned and p.name != ref_name]
    better_c = [n for n in controllers if rows[n].verdicts["return"] == "better"]
    worse_c = [n for n in controllers if rows[n].verdicts["return"] == "worse"]
    parts.append(
        f"Among the other controllers, a higher mean return than {code(ref_name)}: {_names(better_c)}; lower: "
        f"{_names(worse_c)}; the data cannot tell for the rest."
    )
    return " ".join(parts)


def _suite_table(analysis: StudyAnalysis, suite: str) -> str:
    ref = analysis.config.reference
    head = (
        f"| policy | runs x scenarios | normalised score | mean {_RETURN.title} | IQM | CVaR 10 % | "
        f"difference to {code(ref)} | P(better than {code(ref)}) | {_COLLISION.title} rate | "
        f"difference to {code(ref)} | {_SUCCESS.title} rate | {_COST.label()} | {_RMS.label()} |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for name, row in analysis.rows[suite].items():
        reference = name == ref
        lines.append(
            f"| {code(name)} | {row.runs} x {row.scenarios} | {_ci(row.score_norm, '{:.3f}')} | "
            f"{_ci(row.return_mean)} | {_ci(row.return_iqm)} | {_ci(row.return_cvar10)} | "
            f"{'(reference)' if reference else _signed(row.diff_return)} | "
            f"{'-' if reference else _ci(row.poi, '{:.2f}')} | {row.collisions}/{row.episodes} = "
            f"{_ci(row.collision, '{:.3f}')} | {'-' if reference else _signed(row.diff_collision, '{:+.3f}')} | "
            f"{_ci(row.success, '{:.3f}')} | {_ci(row.danger_time, '{:.2f}')} | "
            f"{_ci(row.tracking_rms, '{:.1f}', _RMS.scale)} |"
        )
    return head + "\n".join(lines) + "\n"


def _budget_table(analysis: StudyAnalysis) -> str:
    lines = [
        "| policy | agent | trained on | trainer | seeds | env steps per seed | training wall per seed (every "
        "attempt) | the trainer's account | interrupted attempts | learning curve over the last half | tuning "
        "(trials x env steps) | budget note |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, b in analysis.budgets.items():
        curve = analysis.curves.get(name)
        flat = curve_flatness(curve) if curve is not None else None
        shape = (
            f"{flat.change:+.3f} ({flat.verdict}; {_steps(flat.start_steps)} -> {_steps(flat.end_steps)})"
            if flat is not None
            else "-"
        )
        tuning = f"{b.tuning_trials} x {_steps(b.tuning_steps)}" if b.tuning_trials else "none"
        if b.tuned:
            tuning += f" ({text(b.tuned)})"
        lines.append(
            f"| {code(name)} | {code(b.agent)} | {code(b.distribution)} | {code(b.trainer)} | "
            f"{', '.join(str(s) for s in b.seeds)} | {_steps(np.mean(b.timesteps))} | "
            f"{_minutes(float(np.mean(b.wall_s)))} | {_minutes(float(np.mean(b.trainer_wall_s)))} | "
            f"{b.interrupted} | {shape} | {tuning} | {text(b.note) if b.note else '-'} |"
        )
    controllers = [p for p in analysis.config.policies if not p.learned and p.tuning_trials]
    for p in controllers:
        lines.append(
            f"| {code(p.name)} | (controller) | - | - | - | - | - | - | - | - | {p.tuning_trials} x "
            f"{_steps(p.tuning_steps)} ({text(p.tuned)}) | - |"
        )
    return "\n".join(lines) + "\n"


def _parity_section(analysis: StudyAnalysis) -> list[str]:
    parts = []
    for name, parity in analysis.parity.items():
        _, distribution, trainer = name.split(":")
        curve = next(c for c in analysis.curves.values() if c.validation == name)
        levels = (
            f"{code(analysis.config.reference)} returns {curve.reference_level:.1f} and "
            f"{code(analysis.config.anchor)} {curve.anchor_level:.1f} on these scenarios"
            if curve.reference_level is not None
            else "the reference's level on these scenarios is not known"
        )
        env = curve.env
        where = f"{code(env['env_id'])}, {_settings(env['settings'])}, task {code(env['task'])}" if env else "?"
        budgets = (
            f"at the same number of env steps ({_steps(parity.steps)}, the smallest final budget among them) and at "
            f"the same training wall time ({_minutes(parity.wall_s)}, the shortest)"
        )
        parts.append(
            f"Policies trained on {code(distribution)} by trainer {code(trainer)}, on their validation scenarios "
            f"({where}: what the trainer validates on; {levels}): {budgets}, the normalised validation score of "
            "each (mean over seeds, at its last evaluation within the budget):\n"
        )
        lines = [
            f"| policy | at {_steps(parity.steps)} env steps | at {_minutes(parity.wall_s)} of training (at env steps) "
            "| at its own budget |",
            "|---|---|---|---|",
        ]
        for policy, row in parity.rows.items():

            def cell(value, at=None) -> str:
                if value is None:
                    return "no evaluation"
                return f"{value:.3f}" + (f" ({_steps(at)})" if at is not None else "")

            lines.append(
                f"| {code(policy)} | {cell(row['at_steps'])} | {cell(row['at_wall'], row['at_wall_at'])} | "
                f"{cell(row['final'])} |"
            )
        parts.append("\n".join(lines) + "\n")
    if not parts:
        parts.append("No learned policy wrote a learning curve.\n")
    return parts


def _sweep_section(analysis: StudyAnalysis) -> list[str]:
    config = analysis.config
    parts = []
    for handicap, by_policy in analysis.sweeps.items():
        sweep = HANDICAP_SWEEPS[handicap]
        unit = f" [{sweep.unit}]" if sweep.unit else ""
        parts.append(
            f"### {text(handicap)}: {code(sweep.argument)}{text(unit)} on {code(sweep.base)} "
            f"({config.sweeps.episodes} scenarios per size)\n"
        )
        names = list(by_policy)
        head = "| size | " + " | ".join(code(n) for n in names) + " |\n|---|" + "---|" * len(names) + "\n"
        lines = []
        for k, size in enumerate(sweep.sizes):
            cells = []
            for n in names:
                r = by_policy[n][k]
                cells.append(
                    f"{_ci(r.score_norm, '{:.2f}')}; collisions {r.collision.value:.2f}, success {r.success.value:.2f}"
                )
            lines.append(f"| {code(repr(size))} | " + " | ".join(cells) + " |")
        parts.append(head + "\n".join(lines) + "\n")
    return parts


def _setup(analysis: StudyAnalysis) -> list[str]:
    config = analysis.config
    suites = [
        "| suite | env id | settings | held-out scenarios | what it tests |",
        "|---|---|---|---|---|",
    ]
    for name, n in config.suites:
        s = config.suite(name)
        suites.append(f"| {code(name)} | {code(s.env_id)} | {_settings(s.settings)} | {n} | {text(s.description)} |")
    training = [
        "| training distribution | env id | settings | task | scored on | trained on it |",
        "|---|---|---|---|---|---|",
    ]
    for name, d in config.training.items():
        on = [p.name for p in config.policies if p.learned and p.distribution.name == name]
        if not on:
            continue
        scored = ", ".join(code(s) for s in d.score_on) if d.score_on else "every suite"
        training.append(
            f"| {code(name)} | {code(d.env_id)} | {_settings(d.settings)} | {code(d.task)} | {scored} | {_names(on)} |"
        )
    return [
        "## Setup\n",
        f"Episode `k` of every suite has scenario seed `{config.test_seed} + k` for every policy (held out from "
        "training and validation). Every controller is scored on every suite, a learned policy on the suites of "
        "its training distribution.\n",
        "\n".join(suites) + "\n",
        "\n".join(training) + "\n" if len(training) > 2 else "",
        f"Statistics ({config.bootstrap_reps} bootstrap resamples): the normalised score is "
        f"{code(f'(R - R_{config.anchor}) / (R_{config.reference} - R_{config.anchor})')} of mean returns; every "
        "interval is a 95 % percentile interval "
        "of a two-way cluster bootstrap (scenarios and whole training seeds resampled; for a controller the "
        "scenarios); differences against the reference are paired (the same resampled scenarios for both); "
        "collision and success rates have Wilson intervals with the episodes divided by the cluster "
        "bootstrap's design effect. CVaR 10 % is the mean of the worst tenth of the episodes. Each "
        "comparison's interval is for that comparison alone (no correction for the number of comparisons).\n",
    ]


def document(analysis: StudyAnalysis, command: str, figures: dict[str, str], wall_time_s: float) -> str:
    """The Markdown document.

    Args:
        analysis: the study's numbers.
        command: the command line that ran the study.
        figures: figure file name -> its path relative to the document.
        wall_time_s: wall time of the invocation that wrote the document [s] (the trials' own
            times are in the budget table).
    """
    config = analysis.config
    prov = analysis.provenance
    train = sum(sum(b.wall_s) for b in analysis.budgets.values())
    score = sum(sum(v) for v in analysis.score_s.values())
    load = prov.get("load_1min")
    load_text = f"{load[0]:.2f} to {load[1]:.2f}" if load else "not known"
    commits = ", ".join(code(c) for c in prov.get("commits", [])) or "not known"
    parts = [
        TITLE.format(name=config.name) + "\n",
        f"{text(config.description)}\n" if config.description else "",
        "## How this document was made\n",
        "Command:\n",
        code_block(command),
        f"- Study file {code(config.source)} (study {code(config.name)}, MDP version {config.version}); its budgets "
        f"are **{config.budgets}**"
        + (" (placeholders: these numbers are not the study's)" if config.budgets != "final" else "")
        + ".",
        f"- Source hash {', '.join(code(c) for c in analysis.codes)} (every `.py` file of `pa10_gym`, `baselines` "
        f"and `agents` but those that only read or draw results, `agents.study.trials.PRESENTATION`; part of "
        f"every trial's key); git commit of "
        f"the trials: {commits}.",
        f"- Machine: {', '.join(text(m) for m in prov.get('machines', []))} (host "
        f"{', '.join(code(h) for h in prov.get('hosts', []))}); load average (1 min) at the trials' starts and "
        f"ends: {load_text}; the trials ran from {text(prov.get('utc', ['?', '?'])[0])} to "
        f"{text(prov.get('utc', ['?', '?'])[1])} UTC, busy for {_minutes(prov['busy_wall_s'])} of wall time in "
        f"{prov['busy_spans']} span{'s' if prov['busy_spans'] != 1 else ''} (the union of every trial's training "
        "attempts and scoring: the study's own wall time, pauses between invocations left out).",
        f"- Compute: training {_minutes(train)} and scoring {_minutes(score)}, summed over the trials; this "
        f"invocation took {_minutes(wall_time_s)}.",
        "- Rerunning the command reads every finished trial from its result file under `study/trials/` "
        "(each with a content digest, checked on reading) and reproduces every number here.\n",
        "## The answer\n",
        *(suite_paragraph(analysis, suite) + "\n" for suite, _ in config.suites),
        *_setup(analysis),
        "## Training budgets\n",
        "The learning-curve column is the change of the mean normalised validation score (over seeds, on the "
        "training distribution's validation scenarios) from the last evaluation at or before half the budget to "
        f"the last one: a curve is flat when the change is below {FLAT_CHANGE} in size, rising or falling "
        "otherwise (a falling curve is a defect to diagnose, not a result).\n",
        _budget_table(analysis),
        "## Budget parity\n",
        *_parity_section(analysis),
    ]
    for suite, _ in config.suites:
        parts += [f"## Suite {code(suite)}\n", _suite_table(analysis, suite)]
    if analysis.sweeps:
        parts += [
            "## Handicap sweeps\n",
            f"Each cell: the normalised score against {code(config.anchor)} and {code(config.reference)} at the "
            "handicap's off size (first row), with its 95 % interval; the collision and success rates.\n",
            *_sweep_section(analysis),
        ]
    parts.append("## Figures\n")
    captions = {
        "score_norm.png": "normalised score per suite with 95 % intervals",
        "paired_diff.png": "paired difference of mean return against the reference, 95 % intervals",
        "profiles.png": "performance profiles (fraction of episodes above a return) with bootstrap bands",
        "learning_curves.png": "learning curves on the training distributions: validation return against env "
        "steps and against training wall time, mean over seeds, band min-max; dashed: the reference, dotted: "
        "the anchor, on the same validation scenarios",
        "return_cost.png": "mean return against mean danger time, both with 95 % intervals",
        "sweeps.png": "normalised score of each controller against each handicap's size",
    }
    for name, path in figures.items():
        parts.append(f"![{text(captions.get(name, name))}]({path})\n")
    return "\n".join(parts)


def documented_study(path: Path) -> str | None:
    """The name of the study whose document is the file ``path`` (from its :data:`TITLE`).

    Returns:
        The name; ``""`` for a file that is not a study's document; ``None`` where there is no file.
    """
    path = Path(path)
    if not path.is_file():
        return None
    with path.open("rb") as handle:
        first = handle.read(4096).split(b"\n", 1)[0].decode("utf-8", errors="replace").rstrip("\r")
    match = _TITLE.fullmatch(first)
    return match.group("name") if match else ""


def write_document(path: Path, text_: str) -> Path:
    """Write the document atomically."""
    from pa10_gym.files import write_text

    return write_text(path, text_)
