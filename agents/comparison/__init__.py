"""``pa10-gym compare``: train (or load) agents, score them with every controller, write the results document.

Three parts, each in its own module: :mod:`~agents.comparison.compute` trains or loads the agents
and scores every policy (with caches under ``runs``), :mod:`~agents.comparison.figures` draws the
bar charts and learning curves, :mod:`~agents.comparison.document` writes ``comparison.md`` from
the computed results; :mod:`~agents.comparison.config` holds what a comparison is.
"""

from __future__ import annotations

from pathlib import Path

from agents.comparison.compute import compute, episodes_text
from agents.comparison.config import AgentSpec, ComparisonConfig, parse_agent
from agents.comparison.document import render_document, table, verdicts
from agents.comparison.figures import write_figures
from agents.evaluation import SUITES
from pa10_gym.files import write_text

__all__ = ["AgentSpec", "ComparisonConfig", "parse_agent", "run_comparison"]


def run_comparison(config: ComparisonConfig, log=print) -> Path:
    """Train or load the agents, score everything on the suites, write figures and document; its path."""
    results = compute(config, log)
    docs = Path(config.docs)
    docs.mkdir(parents=True, exist_ok=True)
    figures = write_figures(config, results, docs)
    path = docs / "comparison.md"
    write_text(path, render_document(config, results, figures))
    for suite in config.suites:
        heading = f"suite {suite} ({SUITES[suite]}, {episodes_text(config.episodes_of(suite))})"
        log(f"\n{heading}\n{table(results.scores, suite)}")
    for line in verdicts(config, results):
        log(line)
    log(f"wrote {path}")
    return path
