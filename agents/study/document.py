"""The study's document (``comparison.md``), written from a :class:`~agents.study.analysis.StudyAnalysis`.

Every number and every sentence that compares two policies comes from the analysis: a policy is
called better or worse than the reference only where :func:`~agents.study.statistics.separation`
found the 95 % intervals apart; otherwise the text says that the data cannot tell.
"""

from __future__ import annotations

import platform
import re
from pathlib import Path

import numpy as np

from agents.evaluation import SUITES
from agents.study.analysis import StudyAnalysis, SuiteRow
from agents.study.statistics import Interval
from pa10_gym.scoring import METRICS

__all__ = ["TITLE", "document", "documented_study", "suite_paragraph", "write_document"]

#: The document's first line, with the study's name: what :func:`documented_study` reads back.
TITLE = "# The study: classical against learned avoidance ({name})"
_TITLE = re.compile(r"# The study: classical against learned avoidance \((?P<name>.+)\)")


def _ci(interval: Interval, fmt: str = "{:.1f}") -> str:
    return f"{fmt.format(interval.value)} [{fmt.format(interval.low)}, {fmt.format(interval.high)}]"


def _rate(count: int, n: int, interval: Interval) -> str:
    return f"{count}/{n} = {interval.value:.2f} [{interval.low:.2f}, {interval.high:.2f}]"


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds >= 60 else f"{seconds:.0f} s"


def _learned(analysis: StudyAnalysis) -> list[str]:
    return [a.name for a in analysis.config.agents if a.learned]


#: The metrics of the tables and paragraphs (:data:`pa10_gym.scoring.METRICS`): names, units, better directions.
_RETURN, _COST, _COLLISION, _SUCCESS = (METRICS[k] for k in ("episode_return", "danger_time", "collision", "success"))


def _table(analysis: StudyAnalysis, suite: str) -> str:
    ref = analysis.config.reference
    head = (
        f"| policy | runs x scenarios | {_RETURN.title} IQM [95 % CI] | P(better than {ref}) [95 % CI] | "
        f"{_COLLISION.title}s [Wilson 95 %] | {_SUCCESS.title}es [Wilson 95 %] | cost: {_COST.label()} [95 % CI] |\n"
        "|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for agent in analysis.config.agents:
        row = analysis.rows[suite][agent.name]
        poi = "(reference)" if row.poi is None else _ci(row.poi, "{:.2f}")
        collisions = _rate(row.collisions, row.episodes, row.collision)
        successes = _rate(row.successes, row.episodes, row.success)
        lines.append(
            f"| {agent.name} | {row.runs} x {row.scenarios} | {_ci(row.ret)} | {poi} | {collisions} | {successes} | "
            f"{_ci(row.cost, '{:.2f}')} |"
        )
    return head + "\n".join(lines) + "\n"


def _names(items: list[str]) -> str:
    return ", ".join(f"`{n}`" for n in items) if items else "none"


def suite_paragraph(analysis: StudyAnalysis, suite: str) -> str:
    """The answer for ``suite``: where, and by how much, learning beats the reference, and where not."""
    ref = analysis.config.reference
    rows: dict[str, SuiteRow] = analysis.rows[suite]
    ref_row = rows[ref]
    learned = _learned(analysis)
    scenarios = ref_row.scenarios
    text = [
        f"On the **{suite}** suite ({scenarios} held-out scenario{'s' if scenarios != 1 else ''}), `{ref}` has a "
        f"{_RETURN.title} IQM of {_ci(ref_row.ret)}, {ref_row.collisions} {_COLLISION.title}(s) in {ref_row.episodes} "
        f"episodes and a mean {_COST.title} of {_ci(ref_row.cost, '{:.2f}')} {_COST.unit}."
    ]
    if scenarios == 1:
        text.append(
            "With one scenario, a controller's interval is a point (it is deterministic) and a learned agent's "
            "covers its training seeds only, so the comparisons below say nothing about other scenarios."
        )
    if not learned:
        text.append("The study has no learned agent.")
        return " ".join(text)
    groups = {verdict: [n for n in learned if rows[n].verdicts["return"] == verdict] for verdict in ("better", "worse")}
    tell = [n for n in learned if rows[n].verdicts["return"] == "cannot tell"]
    for verdict, names in groups.items():
        if names:
            details = ", ".join(
                f"`{n}` ({rows[n].ret.value - ref_row.ret.value:+.1f}; IQM {_ci(rows[n].ret)})" for n in names
            )
            text.append(f"Return IQM {verdict} than `{ref}` (the 95 % intervals separate): {details}.")
    if tell:
        text.append(f"For {_names(tell)} the data cannot tell the return IQM from `{ref}`'s (the intervals overlap).")
    poi_better = [n for n in learned if rows[n].verdicts["poi"] == "better"]
    poi_worse = [n for n in learned if rows[n].verdicts["poi"] == "worse"]
    text.append(
        f"The probability of improvement over `{ref}` is above 1/2 with its interval for {_names(poi_better)}, "
        f"below for {_names(poi_worse)}; for the others the data cannot tell."
    )
    for verdict, metric, label in (
        ("cost", _COST, _COST.title),
        ("collision", _COLLISION, f"{_COLLISION.title} rate"),
        ("success", _SUCCESS, f"{_SUCCESS.title} rate"),
    ):
        good = [n for n in learned if rows[n].verdicts[verdict] == "better"]
        bad = [n for n in learned if rows[n].verdicts[verdict] == "worse"]
        words = ("higher", "lower") if metric.higher_is_better else ("lower", "higher")
        text.append(
            f"{words[0].capitalize()} {label} than `{ref}`: {_names(good)}; {words[1]}: {_names(bad)}; "
            "the data cannot tell for the rest."
        )
    winners = groups["better"]
    if not winners:
        best = max(learned, key=lambda n: rows[n].ret.value)
        text.append(
            f"On this suite no learned agent beats `{ref}`'s return IQM with separated intervals; the closest, "
            f"`{best}`, is {rows[best].ret.value - ref_row.ret.value:+.1f} from it after "
            f"{_minutes(float(np.mean(analysis.times[best]['train_s'])))} of training per seed."
        )
    else:
        costs = ", ".join(f"`{n}` {_minutes(float(np.mean(analysis.times[n]['train_s'])))}" for n in winners)
        text.append(f"What the better return costs in training (mean wall time per seed): {costs}.")
    controllers = [a.name for a in analysis.config.agents if not a.learned and a.name != ref]
    if controllers:
        better = [n for n in controllers if rows[n].verdicts["return"] == "better"]
        worse = [n for n in controllers if rows[n].verdicts["return"] == "worse"]
        text.append(
            f"Among the other controllers, return IQM better than `{ref}`'s: {_names(better)}; worse: "
            f"{_names(worse)}; the data cannot tell for the rest."
        )
    return " ".join(text)


def _budgets(analysis: StudyAnalysis) -> str:
    lines = [
        "| policy | kind | seeds | env steps per seed | training wall per seed (mean) | scoring wall per seed (mean) | "
        "budget |",
        "|---|---|---|---|---|---|---|",
    ]
    for agent in analysis.config.agents:
        times = analysis.times[agent.name]
        steps = "-" if not agent.learned else f"{int(np.mean(times['timesteps'])):,}"
        train = "-" if not agent.learned else _minutes(float(np.mean(times["train_s"])))
        seeds = ", ".join(str(s) for s in analysis.seeds[agent.name])
        kind = "learned" if agent.learned else "controller"
        if agent.tuned:
            kind += f", tuned values from `{agent.tuned}`"
        lines.append(
            f"| {agent.name} | {kind} | {seeds} | {steps} | {train} | {_minutes(float(np.mean(times['score_s'])))} | "
            f"{agent.budget or '-'} |"
        )
    return "\n".join(lines) + "\n"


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
    code = ", ".join(sorted(analysis.codes))
    total = sum(sum(t["train_s"]) + sum(t["score_s"]) for t in analysis.times.values())
    suites = ", ".join(f"`{s}` ({n} scenario{'s' if n != 1 else ''}, `{SUITES[s]}`)" for s, n in config.suites)
    parts = [
        TITLE.format(name=config.name) + "\n",
        f"{config.description}\n" if config.description else "",
        "Generated by\n",
        f"```\n{command}\n```\n",
        f"from `{config.source}`; rerunning it reads every finished trial from its cached result and "
        f"reproduces every number here (trials cached under `study/trials/`, source hash `{code}`).\n",
        "## Setup\n",
        f"- Suites: {suites}; episode `k` of every suite has scenario seed `{config.test_seed} + k` for every "
        "policy (held out from training and validation).",
        f"- Learned agents train on `{config.training_env}` with the `{config.training_task}` training task "
        f"(`mixed`: static and moving obstacles); their learning curves are validations every "
        f"{config.eval_every:,} env steps on {config.eval_episodes} validation scenarios"
        + (
            f"; the reference `{config.reference}` scores {analysis.reference_validation:.1f} on the same "
            "validation scenarios (mean over all of them; the dashed line of the figure)."
            if analysis.reference_validation is not None
            else "."
        ),
        f"- Intervals: stratified bootstrap ({config.bootstrap_reps} resamples; scenarios resampled, and the "
        "training seeds within each) for the IQM of the return and the mean cost; a paired bootstrap for the "
        "probability of improvement; Wilson 95 % intervals for collision and success rates, over runs x "
        "scenarios episodes as if independent.",
        "- A policy is called better or worse than the reference only where the two 95 % intervals do not "
        "overlap; otherwise the data cannot tell.",
        f"- Machine: {platform.machine()}, {platform.system()}; wall time of all trials, summed, {_minutes(total)}; "
        f"this invocation took {_minutes(wall_time_s)}.\n",
        "## Budgets and wall time\n",
        _budgets(analysis),
    ]
    for suite, _ in config.suites:
        parts += [f"## Suite `{suite}`\n", _table(analysis, suite), suite_paragraph(analysis, suite) + "\n"]
    parts.append("## Figures\n")
    captions = {
        "iqm.png": "IQM of the return with 95 % stratified-bootstrap CIs",
        "profiles.png": "performance profiles (fraction of episodes above a return) with bootstrap bands",
        "learning_curves.png": "learning curves: validation return, mean over seeds, band from min to max; "
        "dashed: the reference on the same validation scenarios",
        "return_cost.png": "IQM of the return against the mean danger time, both with 95 % CIs",
    }
    for name, path in figures.items():
        parts.append(f"![{captions.get(name, name)}]({path})\n")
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


def write_document(path: Path, text: str) -> Path:
    """Write the document atomically."""
    from pa10_gym.files import write_text

    return write_text(path, text)
