"""Tuning at parity: every learned agent and the DANN searched with the same budget on the same scenarios.

    python scripts/tune_at_parity.py [--agents ppo sac ... dann] [--trials 8] [--steps-per-trial 300000] \
        [--evaluations 3] [--eval-episodes 32] [--out runs/parity] [--publish-dir configs/tuned] \
        [--overwrite] [--docs docs] [--no-doc]

Every agent of :data:`AGENTS` gets one search (:func:`agents.tuning.tune`) with the same settings:
``trials`` trials of ``steps_per_trial`` env steps each (the DANN: ``trials`` trials scored on the same
scenarios, nothing trained), Optuna's TPE sampler, the ASHA pruner (rungs at ``eval_every * 3**k``),
``startup_trials`` random trials, run seed 0 and so the same ``eval_episodes`` validation scenarios of
the study's training distribution (``PA10AvoidRandom-v2`` with the ``mixed`` task: static and moving
obstacles). Each agent trains with the trainer the study trains it with (:data:`STUDY_TRAINERS`:
the parallel trainer for its agents, ``pa10-gym train``'s for the others).

Searches live in ``<out>/<agent>/`` and resume exactly after a kill (:mod:`agents.tuning`). With
``--publish-dir`` each search's chosen configuration goes to
``<publish-dir>/<agent>-PA10AvoidRandom-v2-mixed.json`` (its trials table beside it); a published file
is never replaced without ``--overwrite`` (every destination is checked before any search runs; a file
already published from the same search is left as it is). Searches of different agents can run in
separate processes (``--agents`` and ``--no-doc``); a last call with every agent, whose searches are
then done, writes ``<docs>/tuning-at-parity.md``: per agent its trials, the env steps they trained,
the best validation return and its normalised score ``(R - R_zero) / (R_dann - R_zero)`` against the
zero-velocity policy and the untuned DANN on the same validation scenarios, and the chosen values.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError, write_text

ENV_ID = "PA10AvoidRandom-v2"
TASK = "mixed"
#: The searched agents, in the study's order, and the DANN.
AGENTS = ("ppo", "ppo-residual", "sac-residual", "ppo-lagrangian", "sac", "td3", "bc", "dagger", "ppo-bc", "dann")
#: The trainer the study trains each learned agent with (``configs/study.toml``).
STUDY_TRAINERS = {"ppo": "parallel", "ppo-residual": "parallel", "sac-residual": "parallel", "sac": "parallel",
                  "td3": "parallel"}  # fmt: skip


def search_config(agent: str, args: argparse.Namespace):
    """The :class:`agents.tuning.TuneConfig` of ``agent``'s search (the same for every agent but its trainer)."""
    from agents.tuning import TuneConfig

    return TuneConfig(
        agent=agent,
        env_id=ENV_ID,
        trials=args.trials,
        steps_per_trial=args.steps_per_trial,
        out=str(Path(args.out) / agent),
        seed=0,
        evaluations=args.evaluations,
        eval_episodes=args.eval_episodes,
        startup_trials=args.startup_trials,
        training_task=TASK,
        trainer=STUDY_TRAINERS.get(agent, "sb3"),
        pruner="asha",
    )


def published_path(agent: str, publish_dir: str | Path) -> Path:
    """Where ``agent``'s chosen configuration is published."""
    return Path(publish_dir) / f"{agent}-{ENV_ID}-{TASK}.json"


def _already_published(config, path: Path) -> bool:
    """Whether ``path`` holds what ``config``'s finished search chose (then it is left as it is)."""
    chosen = Path(config.out) / "chosen.json"
    return path.is_file() and chosen.is_file() and chosen.read_bytes() == path.read_bytes()


def run_searches(args: argparse.Namespace) -> dict[str, Any]:
    """Run (or resume) the searches of ``args.agents``; publish where asked. Returns agent -> TuneResult or None."""
    from agents.tuning import check_publish, tune

    configs = {agent: search_config(agent, args) for agent in args.agents}
    publish: dict[str, Path | None] = {}
    for agent, config in configs.items():  # every destination checked before any search runs
        if args.publish_dir is None:
            publish[agent] = None
            continue
        path = published_path(agent, args.publish_dir)
        if not args.overwrite and _already_published(config, path):
            publish[agent] = None
            continue
        check_publish(path, args.overwrite)
        publish[agent] = path
    results = {}
    for agent, config in configs.items():
        result = tune(config, publish=publish[agent], overwrite=args.overwrite)
        results[agent] = result
        where = "" if result.published is None else f", published {result.published}"
        print(f"{agent}: trials {result.trials}, best validation return {result.best_value:.2f}{where}", flush=True)
    return results


def anchors(args: argparse.Namespace) -> dict[str, float]:
    """Mean returns of ``zero`` and the untuned ``dann`` on the searches' validation scenarios."""
    import gymnasium as gym

    from agents.config import TrainConfig
    from agents.envs.training_env import training_env_kwargs
    from agents.training.curves import evaluate_agent
    from baselines.policy import make_policy

    validation = TrainConfig(env_id=ENV_ID, seed=0, eval_episodes=args.eval_episodes, training_task=TASK)
    seeds, kwargs = validation.validation_seeds(), training_env_kwargs(validation)
    env = gym.make(ENV_ID)
    returns = {name: evaluate_agent(make_policy(name, env), ENV_ID, seeds, **kwargs)["return_mean"]
               for name in ("zero", "dann")}  # fmt: skip
    env.close()
    return returns


def _search_summary(agent: str, args: argparse.Namespace) -> dict[str, Any]:
    out = Path(args.out) / agent
    best_file = out / "best.json"
    if not best_file.is_file():
        raise ConfigurationError(f"the search of {agent!r} in {out} is not done (no best.json); run it first")
    best = json.loads(best_file.read_text())
    with open(out / "trials.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    finished = [r for r in rows if r["state"] in ("COMPLETE", "PRUNED")]
    if len(finished) < args.trials:
        raise ConfigurationError(f"the search of {agent!r} holds {len(finished)} of {args.trials} trials; run it first")
    spent = sum(int(r["last_step"]) + (1 if agent == "dann" else 0) for r in finished if r["last_step"])
    return {**best, "spent": spent}


def document(summaries: dict[str, dict[str, Any]], anchor: dict[str, float], args, command: str) -> str:
    """``tuning-at-parity.md``."""
    zero, dann = anchor["zero"], anchor["dann"]
    lines = [
        "# Tuning at parity",
        "",
        f"`{command}`",
        "",
        f"Every agent and the DANN searched with the same budget: {args.trials} trials (TPE, the first "
        f"{args.startup_trials} random) of {args.steps_per_trial:,} env steps each, the ASHA pruner (rungs at "
        f"{max(1, args.steps_per_trial // args.evaluations):,} env steps x 3^k, the best third goes on), on the same "
        f"{args.eval_episodes} validation scenarios of the study's training distribution ({ENV_ID}, task `{TASK}`: "
        "static and moving obstacles). The DANN's trials score its gains (K, gamma) on those scenarios and "
        "train nothing. Normalised score: (R - R_zero) / (R_dann - R_zero), with R_zero "
        f"{zero:.2f} (the zero-velocity policy) and R_dann {dann:.2f} (the untuned DANN) on the same scenarios.",
        "",
        "| agent | trainer | trials (complete / pruned) | env steps trained | best validation return | normalised |"
        " chosen values |",
        "|---|---|---|---|---|---|---|",
    ]
    for agent, summary in summaries.items():
        trials = summary["trials"]
        trainer = "-" if agent == "dann" else summary["settings"]["trainer"]
        spent = f"{summary['spent']} episodes" if agent == "dann" else f"{summary['spent']:,}"
        score = (summary["best_value"] - zero) / (dann - zero)
        values = ", ".join(f"{k} {_short(v)}" for k, v in sorted(summary["best_params"].items()))
        lines.append(
            f"| {agent} | {trainer} | {trials.get('COMPLETE', 0)} / {trials.get('PRUNED', 0)} | {spent} | "
            f"{summary['best_value']:.2f} | {score:+.2f} | {values} |"
        )
    lines += [
        "",
        "The best validation return is the chosen trial's last evaluation on the scenarios it was chosen on, so "
        "it is optimistic (the study scores the retrained agents on held-out test scenarios). A search of "
        f"{args.steps_per_trial:,} steps per trial is a lower fidelity than the study's longer budgets (ppo "
        "2M, ppo-residual 3M, td3 1M, bc 1M transitions).",
        "",
    ]
    return "\n".join(lines)


def _short(value: Any) -> str:
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", nargs="+", default=list(AGENTS), help=f"of {list(AGENTS)}")
    parser.add_argument("--trials", type=int, default=8, help="finished trials per search")
    parser.add_argument("--steps-per-trial", type=int, default=300_000, help="env steps each trial trains for")
    parser.add_argument("--evaluations", type=int, default=3, help="evaluations per trial (ASHA's first rung)")
    parser.add_argument("--eval-episodes", type=int, default=32, help="validation scenarios of every evaluation")
    parser.add_argument("--startup-trials", type=int, default=3, help="random trials before TPE and before pruning")
    parser.add_argument("--out", default="runs/parity", help="folder of the searches")
    parser.add_argument("--publish-dir", default=None, help="publish each chosen configuration here")
    parser.add_argument("--overwrite", action="store_true", help="let --publish-dir replace published files")
    parser.add_argument("--docs", default="docs", help="folder of tuning-at-parity.md")
    parser.add_argument("--no-doc", action="store_true", help="search only (a last call with every agent writes it)")
    args = parser.parse_args(argv)
    try:
        bad = [a for a in args.agents if a not in AGENTS]
        if bad or len(set(args.agents)) != len(args.agents):
            raise ConfigurationError(f"--agents must be distinct names of {list(AGENTS)}, got {args.agents}")
        run_searches(args)
        if args.no_doc:
            return 0
        summaries = {agent: _search_summary(agent, args) for agent in AGENTS if agent in args.agents}
        command = "python scripts/tune_at_parity.py " + " ".join(sys.argv[1:] if argv is None else argv)
        text = document(summaries, anchors(args), args, command.strip())
        print(f"wrote {write_text(Path(args.docs) / 'tuning-at-parity.md', text)}")
    except (ConfigurationError, OutputError) as error:
        print(f"tune_at_parity: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
