"""The ``pa10-gym`` command line.

Subcommands:
    rollout: run one policy on one env id; write a rendered frame, a time-series figure and metrics.
    reproduce: the paper's simulation study and the measurements beyond it (figures, metrics, data).
    train: train a stable-baselines3 agent, from scratch or as a residual on the DANN.
    evaluate: score a controller or a saved agent on a suite; per-episode CSV and a summary.
    study: the study of a config file as Ray Tune trials; statistics, figures and the document.
    tune: search an agent's hyper-parameters (or the DANN's gains) on the validation seeds with Optuna.

``compare`` is retired (:data:`RETIRED`): the comparison is a study (``configs/study-quick.toml``).
"""

from __future__ import annotations

import argparse
import contextlib
import shlex
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym

import pa10_gym
from agents.progress import activity, print_summary, written_since
from agents.registry import POLICY_NAMES, check_policy_name
from pa10_gym import files
from pa10_gym.errors import ConfigurationError, NonFiniteError, ShapeError
from pa10_gym.scoring import METRICS

__all__ = ["RETIRED", "USER_ERRORS", "build_parser", "main"]

#: Exceptions that are the user's mistake (bad option, bad or missing file, unusable destination):
#: ``main`` prints them as one line ``pa10-gym: error: ...`` and exits with status 2.
USER_ERRORS: tuple[type[BaseException], ...] = (
    ConfigurationError,
    ShapeError,
    NonFiniteError,
    OSError,
    gym.error.Error,
)


def _policy_name(text: str) -> str:
    """``--policy`` / ``--controllers``: a name of :mod:`agents.registry` (checked while parsing)."""
    try:
        return check_policy_name(text)
    except ConfigurationError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _command(args: argparse.Namespace) -> str:
    return "pa10-gym " + " ".join(shlex.quote(a) for a in (args.argv or []))


@contextlib.contextmanager
def _output(args: argparse.Namespace) -> Iterator[Path]:
    """Check and lock ``--out`` before computing, and mark it ``running`` (an earlier manifest no longer vouches
    for it); the lock (:func:`pa10_gym.files.output_lock`) is held until the block ends."""
    with files.output_lock(args.out, "--out", _command(args)) as out:
        files.write_manifest(out, status="running", command=_command(args), files=[])
        yield out


def cmd_rollout(args: argparse.Namespace) -> int:
    """Run one episode and write ``rollout.png``, ``timeseries.png`` and ``metrics.json`` (:mod:`agents.rollout`)."""
    from agents.rollout import ROLLOUT_FILES, write_rollout

    with _output(args) as out:
        m = write_rollout(args.env, args.policy, args.seed, out, max_steps=args.max_steps, html=args.html)
        files.write_manifest(out, status="complete", command=_command(args), files=ROLLOUT_FILES)
    error, clearance = METRICS["max_tracking_error"], METRICS["min_clearance"]
    print(
        f"{args.policy} on {args.env}: {m.length} steps, return {m.episode_return:.2f}, {error.title} "
        f"{error.shown(m.max_tracking_error):.3f} {error.unit}, {clearance.title} "
        f"{clearance.shown(m.min_clearance):.1f} {clearance.unit}, collision {m.collision}; wrote "
        f"{out}/{', '.join(ROLLOUT_FILES)}" + (f", {args.html}" if args.html else "")
    )
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run the paper reproduction into ``--out`` (see :mod:`baselines.reproduction.experiments`)."""
    from baselines.reproduction.experiments import run_reproduction

    with contextlib.ExitStack() as held:
        docs = None
        if args.docs:
            same = Path(args.docs).resolve() == Path(args.out).resolve()  # then the lock of --out covers it
            docs = (
                Path(args.docs) if same else held.enter_context(files.output_lock(args.docs, "--docs", _command(args)))
            )
        out = held.enter_context(_output(args))
        start = time.time()
        with activity("reproducing the paper's simulation study"):
            metrics = run_reproduction(out, docs=docs, quick=args.quick)
        files.write_manifest(out, status="complete", command=_command(args))
    shown = [METRICS[name] for name in ("max_tracking_error", "min_clearance", "danger_time")]
    columns = ("run", *(m.label() for m in shown), "final joint speed [rad/s]", "wall time [s]")
    rows = [
        (r["label"], *(m.shown(r[m.name]) for m in shown), r["final_joint_speed"], r["wall_time"])
        for r in metrics["runs"].values()
    ]
    written = written_since([out] + ([docs] if docs else []), start)
    print_summary(f"paper reproduction ({metrics['wall_time_total']:.0f} s)", columns, rows, written)
    return 0


_TRAIN_OPTIONS = (
    "algo",
    "mode",
    "env_id",
    "total_steps",
    "seed",
    "n_envs",
    "out",
    "base_policy",
    "residual_scale",
    "eval_every",
    "eval_episodes",
    "checkpoint_every",
    "torch_threads",
    "normalization",
    "training_task",
)


def cmd_train(args: argparse.Namespace) -> int:
    """Train an agent (see :mod:`agents.training`); options given on the command line override ``--config``."""
    from agents.config import TrainConfig
    from agents.training.loop import train

    if args.resume and args.overwrite:
        raise ConfigurationError("--resume and --overwrite exclude each other; give one")
    given = {name: getattr(args, name) for name in _TRAIN_OPTIONS}
    if args.no_progress_bar:
        given["progress_bar"] = False
    config = TrainConfig.from_options(given, agent=args.agent, config_file=args.config, resume=args.resume)
    result = train(config, resume=args.resume, overwrite=args.overwrite)
    label = f"{config.algo} ({config.mode})" + ("" if config.agent is None else f" as agent {config.agent}")
    print(
        f"trained {label} on {config.env_id}: {result.timesteps} steps in "
        f"{result.wall_time_s:.0f} s; wrote {result.model_path}, {Path(config.out) / 'config.json'}"
    )
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    """Score one policy on one suite; write ``episodes.csv`` and ``summary.json``; print the summary."""
    from agents.evaluation import evaluate_policy, write_suite_result

    with _output(args) as out:
        result = evaluate_policy(args.policy, args.suite, args.episodes, args.seed)
        episodes_path, summary_path = write_suite_result(result, out)
        files.write_manifest(
            out, status="complete", command=_command(args), files=[episodes_path.name, summary_path.name]
        )
    rows = [(key, s["mean"], s["std"], s["worst"]) for key, s in result.summary.items() if key != "collision"]
    title = f"{args.policy} on suite {args.suite} ({result.env_id}), {args.episodes} episodes from seed {args.seed}"
    print_summary(title, ("metric", "mean", "std", "worst"), rows, (episodes_path, summary_path))
    return 0


#: Retired subcommands and the one line each answers with (exit status 2), whatever their options.
RETIRED: dict[str, str] = {
    "compare": "compare is retired; the one comparison pipeline is the study, e.g. pa10-gym study --config "
    "configs/study-quick.toml --out runs/study-quick --docs outputs/study-quick (configs/study.toml is the "
    "published study)",
}


def cmd_retired(args: argparse.Namespace) -> int:
    """A retired subcommand: its one-line pointer to what replaces it."""
    raise ConfigurationError(RETIRED[args.command])


class _OneLineErrors(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line ``pa10-gym: error: ...`` (exit status 2)."""

    def error(self, message: str):
        self.exit(2, f"pa10-gym: error: {message}\n")


def _positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text[:40]!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def _count(cap: int):
    """An argparse type: an integer in ``[1, cap]`` (a cap sized from what the machine can hold)."""

    def parse(text: str) -> int:
        value = _positive_int(text)
        if value > cap:
            shown = value if value < 10**30 else f"an integer of {len(str(value))} digits"
            raise argparse.ArgumentTypeError(f"must be at most {cap} (cap), got {shown}")
        return value

    return parse


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``pa10-gym``."""
    parser = _OneLineErrors(
        prog="pa10-gym",
        description="Obstacle avoidance for the PA10-7C: rollouts, the paper reproduction, training, evaluation.",
    )
    parser.add_argument("--version", action="version", version=f"pa10-gym {pa10_gym.__version__}")
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error (any position)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("rollout", help="run one policy on one env id; write a picture and metrics")
    p.add_argument("--env", default="PA10Avoid-v1", choices=pa10_gym.ENV_IDS, help="registered env id")
    p.add_argument(
        "--policy",
        default="zero",
        type=_policy_name,
        help=f"one of {POLICY_NAMES}, a saved model (.zip) or a controller configuration (.json)",
    )
    p.add_argument("--seed", type=int, default=0, help="reset seed")
    p.add_argument("--max-steps", type=_positive_int, default=None, help="stop after this many steps (>= 1)")
    p.add_argument("--out", default="outputs/rollout", help="output folder")
    p.add_argument("--html", default=None, help="also write an interactive replay (one self-contained HTML file)")
    p.set_defaults(func=cmd_rollout)
    p = sub.add_parser("reproduce", help="reproduce the paper's simulation study; write figures, metrics, data")
    p.add_argument("--out", default="outputs/reproduction", help="output folder")
    p.add_argument("--docs", default=None, help="also write the results document into this folder (e.g. docs)")
    p.add_argument("--quick", action="store_true", help="fewer random instances in the measurements beyond the paper")
    p.set_defaults(func=cmd_reproduce)
    _add_train(sub)
    _add_evaluate(sub)
    _add_retired(sub)
    _add_study(sub)
    _add_tune(sub)
    return parser


def _add_train(sub) -> None:
    from agents.agent_names import AGENT_NAMES
    from agents.config import ALGORITHMS, MODES, NORMALIZATIONS, TRAINING_TASKS

    p = sub.add_parser("train", help="train a named agent (RL, residual RL on the DANN, imitation, safe RL)")
    p.add_argument("--config", default=None, help="a config.json of an earlier run; other options override it")
    p.add_argument(
        "--agent", choices=AGENT_NAMES, default=None, help="agent name (default: the one --algo/--mode spell, ppo)"
    )
    p.add_argument("--algo", choices=ALGORITHMS, default=None, help="algorithm (default ppo)")
    p.add_argument("--mode", choices=MODES, default=None, help="scratch, or residual on --base (default scratch)")
    p.add_argument("--env", dest="env_id", choices=pa10_gym.ENV_IDS, default=None, help="training env id")
    p.add_argument("--total-steps", type=int, default=None, help="env steps to train for (default 200000)")
    p.add_argument("--seed", type=int, default=None, help="run seed in [0, 100) (default 0)")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs (default 64 for ppo, 4 otherwise)")
    p.add_argument("--out", default=None, help="run folder (model, config, checkpoints, logs)")
    p.add_argument("--base", dest="base_policy", default=None, help="residual base controller (default dann)")
    p.add_argument("--residual-scale", type=float, default=None, help="applied = clip(base + scale * residual)")
    p.add_argument("--eval-every", type=int, default=None, help="env steps between evaluations (0: at the end)")
    p.add_argument("--eval-episodes", type=int, default=None, help="validation episodes per evaluation")
    p.add_argument("--checkpoint-every", type=int, default=None, help="env steps between checkpoints")
    p.add_argument("--torch-threads", type=int, default=None, help="torch threads (default 1, at most 256)")
    p.add_argument("--normalization", choices=NORMALIZATIONS, default=None, help="observation normalisation")
    p.add_argument(
        "--training-task", choices=TRAINING_TASKS, default=None, help="env: the env's task; mixed: static + moving"
    )
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument(
        "--overwrite", action="store_true", help="replace an earlier run in --out (a non-empty --out is refused)"
    )
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)


def _add_evaluate(sub) -> None:
    from agents.config import TEST_SEED
    from agents.evaluation import MAX_EPISODES, SUITES

    p = sub.add_parser("evaluate", help="score a controller or a saved agent on a suite")
    p.add_argument(
        "--policy",
        required=True,
        type=_policy_name,
        help=f"one of {POLICY_NAMES}, a saved model (.zip) or a controller configuration (.json)",
    )
    p.add_argument("--suite", choices=tuple(SUITES), default="random", help="paper, random or moving")
    p.add_argument(
        "--episodes",
        type=_count(MAX_EPISODES),
        default=20,
        help=f"episodes, at most {MAX_EPISODES} (scenario seeds seed .. seed + N - 1)",
    )
    p.add_argument("--seed", type=int, default=TEST_SEED, help=f"first scenario seed (default {TEST_SEED}, held out)")
    p.add_argument("--out", default="outputs/evaluate", help="output folder")
    p.set_defaults(func=cmd_evaluate)


def _add_retired(sub) -> None:
    for name, message in RETIRED.items():
        sub.add_parser(name, help=f"retired: {message}", add_help=False).set_defaults(func=cmd_retired)


def cmd_study(args: argparse.Namespace) -> int:
    """Run a study (see :mod:`agents.study`): its missing trials, then its statistics, figures and document."""
    from agents.study.config import load_study_config
    from agents.study.runner import run_study

    config = load_study_config(args.config)
    run_study(config, Path(args.out), Path(args.docs), args.address, _command(args), log=lambda t: print(t, flush=True))
    return 0


def _add_study(sub) -> None:
    p = sub.add_parser("study", help="run a study (configs/study.toml) as Ray Tune trials; write its document")
    p.add_argument("--config", required=True, help="study file (TOML), e.g. configs/study.toml")
    p.add_argument("--out", default="runs/study", help="Ray Tune storage path: experiment state and training runs")
    p.add_argument("--docs", default="docs/results", help="results, study.json, figures and comparison.md")
    p.add_argument(
        "--address",
        default=None,
        help="address of a running Ray cluster whose nodes have pa10-gym installed (default: a local Ray)",
    )
    p.set_defaults(func=cmd_study)


def cmd_tune(args: argparse.Namespace) -> int:
    """Run or resume a hyper-parameter search (see :mod:`agents.tuning`); write the chosen configuration."""
    from agents.tuning import TuneConfig, tune

    config = TuneConfig(
        agent=args.agent,
        env_id=args.env,
        trials=args.trials,
        steps_per_trial=args.steps_per_trial,
        out=args.out,
        seed=args.seed,
        evaluations=args.evaluations,
        eval_episodes=args.eval_episodes,
        startup_trials=args.startup_trials,
        n_envs=args.n_envs,
        training_task=args.training_task,
    )
    result = tune(config, publish=args.publish, overwrite=args.overwrite)
    published = "" if result.published is None else f"; published {result.published} and its .trials.csv"
    print(
        f"tuned {config.agent} on {config.env_id}: trials {result.trials}, best validation return "
        f"{result.best_value:.3f} with {result.best_params}; wrote {result.config_path}, "
        f"{Path(config.out) / 'trials.csv'}{published}"
    )
    return 0


def _add_tune(sub) -> None:
    from agents.envs.tasks import TRAINING_TASKS
    from agents.tuning import TUNABLE

    p = sub.add_parser("tune", help="search hyper-parameters (or the DANN's gains) on the validation seeds (Optuna)")
    p.add_argument("--agent", required=True, choices=TUNABLE, help="agent name, or dann for the DANN's K and gamma")
    p.add_argument("--env", choices=pa10_gym.ENV_IDS, default="PA10AvoidRandom-v1", help="env id")
    p.add_argument(
        "--trials", type=int, default=20, help="finished trials of the study (a resumed study runs the missing ones)"
    )
    p.add_argument("--steps-per-trial", type=int, default=100_000, help="env steps each trial trains for")
    p.add_argument("--out", default="runs/tune", help="study folder (study.db, trials.csv, chosen.json, trial runs)")
    p.add_argument("--seed", type=int, default=0, help="run seed of the trials (picks the validation seeds)")
    p.add_argument("--evaluations", type=int, default=4, help="evaluations per trial (the pruner's steps)")
    p.add_argument("--eval-episodes", type=int, default=4, help="validation episodes per evaluation")
    p.add_argument("--startup-trials", type=int, default=5, help="random trials before TPE and before pruning")
    p.add_argument("--n-envs", type=int, default=None, help="parallel envs of each trial (default: the agent's)")
    p.add_argument(
        "--training-task", choices=TRAINING_TASKS, default="env", help="env: the env's task; mixed: static + moving"
    )
    p.add_argument(
        "--publish",
        default=None,
        help="also publish the chosen configuration to this .json (e.g. configs/tuned/AGENT-ENV.json) and its "
        "trials beside it; a search with all its trials runs none and only publishes",
    )
    p.add_argument("--overwrite", action="store_true", help="let --publish replace files already published there")
    p.set_defaults(func=cmd_tune)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``pa10-gym`` console script.

    A user error (:data:`USER_ERRORS`, or a message-only ``SystemExit``) prints one line
    ``pa10-gym: error: ...`` on stderr and returns 2; ``--debug`` (anywhere) lets it propagate
    with its traceback.
    """
    argv = sys.argv[1:] if argv is None else list(argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    command = next((a for a in argv if not a.startswith("-")), None)
    if command in RETIRED:  # before parsing: a retired command's old options are not errors of their own
        print(f"pa10-gym: error: {RETIRED[command]}", file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    args.argv = argv
    # A user who names a v1 id (or a v1 model) chose that version; Gymnasium's pointer to v2 is for code.
    warnings.filterwarnings(
        "ignore", message=".*is out of date. You should consider upgrading", category=DeprecationWarning
    )
    if debug:
        return args.func(args)
    try:
        return args.func(args)
    except USER_ERRORS as error:
        message = str(error) or type(error).__name__
    except SystemExit as error:
        if not isinstance(error.code, str):
            raise
        message = error.code
    print(f"pa10-gym: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
