"""The ``pa10-gym`` command line.

Subcommands:
    rollout: run one policy on one env id; write a rendered frame, a time-series figure and metrics.
    reproduce: the paper's simulation study and the measurements beyond it (figures, metrics, data).
    train: train a stable-baselines3 agent, from scratch or as a residual on the DANN.
    evaluate: score a controller or a saved agent on a suite; per-episode CSV and a summary.
    study: the study of a config file as Ray Tune trials; statistics, figures and the document.
    tune: search an agent's hyper-parameters (or the DANN's gains) on the validation seeds with Optuna.
    dataset: write a policy's episodes as a Minari dataset (offline RL, imitation).
    offline: train TD3+BC (torchrl) on a Minari dataset; the agent file is a policy of ``evaluate``.

``compare`` is retired (:data:`RETIRED`): the comparison is a study (``configs/study-quick.toml``).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import shlex
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym

import pa10_gym
from agents.progress import eta, phases, print_summary, written_since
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


def _config_of(config_class: type, args: argparse.Namespace):
    """The configuration dataclass ``config_class`` of a subcommand whose options are named as its fields
    (an option's ``dest`` is the field; a field without an option keeps its default)."""
    given = vars(args)
    return config_class(
        **{f.name: given[f.name] for f in dataclasses.fields(config_class) if f.init and f.name in given}
    )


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
    from baselines.reproduction.experiments import ReproductionConfig, phase_count, run_reproduction

    with contextlib.ExitStack() as held:
        docs = None
        if args.docs:
            same = Path(args.docs).resolve() == Path(args.out).resolve()  # then the lock of --out covers it
            docs = (
                Path(args.docs) if same else held.enter_context(files.output_lock(args.docs, "--docs", _command(args)))
            )
        out = held.enter_context(_output(args))
        start = time.time()
        config = ReproductionConfig.quick() if args.quick else ReproductionConfig()
        with phases(phase_count(config), "paper reproduction") as done:
            metrics = run_reproduction(out, docs=docs, quick=args.quick, config=config, on_phase=done)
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


def _train_options() -> dict[str, tuple[str, dict[str, Any], str]]:
    """The options of ``train`` that are :class:`agents.config.TrainConfig` fields: ``{field: (flag,
    argparse keywords, help)}``. Each defaults to ``None`` (not given: from ``--config``, the named agent or
    the default its help names)."""
    from agents.config import ALGORITHMS, MODES, NORMALIZATIONS, TRAINING_TASKS, TrainConfig

    d = TrainConfig()  # the defaults of an option neither given nor in --config (a named agent may set its own)
    return {
        "algo": ("--algo", {"choices": ALGORITHMS}, f"algorithm (default: {d.algo})"),
        "mode": ("--mode", {"choices": MODES}, f"scratch, or residual on --base (default: {d.mode})"),
        "env_id": ("--env", {"choices": pa10_gym.ENV_IDS}, f"training env id (default: {d.env_id})"),
        "total_steps": ("--total-steps", {"type": int}, f"env steps to train for (default: {d.total_steps})"),
        "seed": ("--seed", {"type": int}, f"run seed in [0, 100) (default: {d.seed})"),
        "n_envs": ("--n-envs", {"type": int}, "parallel envs (default: 64 for ppo, 4 otherwise; --trainer "
                   "parallel: 1024 for ppo, 256 off-policy)"),
        "out": ("--out", {}, "run folder: model, config, checkpoints, logs (default: runs/AGENT; runs/ppo-scratch "
                "without --agent; runs/AGENT-parallel with --trainer parallel)"),
        "base_policy": ("--base", {}, f"residual base controller (default: {d.base_policy})"),
        "residual_scale": ("--residual-scale", {"type": float},
                           f"applied = clip(base + scale * residual) (default: {d.residual_scale})"),
        "eval_every": ("--eval-every", {"type": int},
                       f"env steps between evaluations, 0: at the end (default: {d.eval_every})"),
        "eval_episodes": ("--eval-episodes", {"type": int},
                          f"validation episodes per evaluation (default: {d.eval_episodes})"),
        "checkpoint_every": ("--checkpoint-every", {"type": int},
                             "env steps between checkpoints (default: a tenth of the run)"),
        "torch_threads": ("--torch-threads", {"type": int}, f"torch threads, at most 256 (default: {d.torch_threads})"),
        "normalization": ("--normalization", {"choices": NORMALIZATIONS},
                          f"observation normalisation (default: {d.normalization}; named agents: floor)"),
        "training_task": ("--training-task", {"choices": TRAINING_TASKS},
                          f"env: the env's task; mixed: static + moving (default: {d.training_task})"),
    }  # fmt: skip


#: The options of ``train`` that ``--trainer parallel`` takes (:class:`agents.parallel.config.ParallelConfig` fields).
_PARALLEL_OPTIONS = ("env_id", "total_steps", "seed", "n_envs", "base_policy", "residual_scale", "eval_every",
                     "eval_episodes", "checkpoint_every", "torch_threads", "training_task")  # fmt: skip


def _evaluation_printer(label: str, env_id: str, total_steps: int, out: Path):
    """A callback for every evaluation row: a line with the steps, the validation return and the time left
    (from the steps so far); the first one after a line naming the run (not before: a refused resume stays a
    one-line error)."""
    start = time.perf_counter()
    announced = []

    def evaluated(row: dict[str, float]) -> None:
        if not announced:
            announced.append(True)
            print(f"training {label} on {env_id} for {total_steps} steps into {out}", file=sys.stderr, flush=True)
        steps, elapsed = int(row["timesteps"]), time.perf_counter() - start
        left = eta(elapsed, steps, total_steps)
        shown = row.get("return_mean", float("nan"))
        print(f"train: {steps}/{total_steps} steps, validation return {shown:.1f}, {elapsed:.0f} s{left}",
              file=sys.stderr, flush=True)  # fmt: skip

    return evaluated


def cmd_train(args: argparse.Namespace) -> int:
    """Train an agent (see :mod:`agents.training`); options given on the command line override ``--config``."""
    if args.resume and args.overwrite:
        raise ConfigurationError("--resume and --overwrite exclude each other; give one")
    given = {name: getattr(args, name) for name in _train_options()}
    if args.trainer == "parallel":
        return _train_parallel(args, given)
    if args.device is not None:
        raise ConfigurationError(f"--device is an option of --trainer parallel, got --device {args.device} with sb3")
    from agents.config import TrainConfig
    from agents.training.loop import train

    if args.no_progress_bar:
        given["progress_bar"] = False
    config = TrainConfig.from_options(given, agent=args.agent, config_file=args.config, resume=args.resume)
    evaluated = _evaluation_printer(config.agent or config.algo, config.env_id, config.total_steps, Path(config.out))
    result = train(config, resume=args.resume, overwrite=args.overwrite, on_evaluation=evaluated)
    label = f"{config.algo} ({config.mode})" + ("" if config.agent is None else f" as agent {config.agent}")
    print(
        f"trained {label} on {config.env_id}: {result.timesteps} steps in "
        f"{result.wall_time_s:.0f} s; wrote {result.model_path}, {Path(config.out) / 'config.json'}"
    )
    return 0


def _train_parallel(args: argparse.Namespace, given: dict[str, Any]) -> int:
    """``train --trainer parallel``: the massively parallel trainer (:func:`agents.parallel.train_parallel`)."""
    from agents.parallel.config import PARALLEL_AGENTS, ParallelConfig
    from agents.parallel.train import train_parallel

    options = _train_options()
    refused = [options[name][0] for name, value in given.items() if value is not None and name not in
               (*_PARALLEL_OPTIONS, "out")]  # fmt: skip
    if refused:
        raise ConfigurationError(
            f"--trainer parallel takes --agent for the algorithm and mode and always normalises with the floor; "
            f"it does not take {', '.join(refused)}"
        )
    if args.agent is not None and args.agent not in PARALLEL_AGENTS:
        raise ConfigurationError(
            f"--agent must be one of {tuple(PARALLEL_AGENTS)} with --trainer parallel, got {args.agent!r}"
        )
    values = {name: given[name] for name in _PARALLEL_OPTIONS if given[name] is not None}
    if args.device is not None:
        values["device"] = args.device
    base = ParallelConfig.load(Path(args.config)) if args.config else None
    agent = args.agent or (base.agent if base is not None else "ppo")
    out = Path(given["out"] or f"runs/{agent}-parallel")  # the default folder names the run's own agent
    saved = out / "parallel.json"
    if base is None and args.resume and saved.is_file():
        base = ParallelConfig.load(saved)
    config = ParallelConfig(agent=agent, **values) if base is None else base.with_overrides(**values, agent=args.agent)
    evaluated = _evaluation_printer(f"{config.agent} (parallel, {config.n_envs} envs)", config.env_id,
                                    config.total_steps, out)  # fmt: skip
    result = train_parallel(config, out, resume=args.resume, overwrite=args.overwrite, on_evaluation=evaluated)
    print(
        f"trained {config.agent} with the parallel trainer ({config.n_envs} envs) on {config.env_id}: "
        f"{result.timesteps} steps in {result.wall_time_s:.0f} s; wrote {result.model_path}, {saved}"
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


class _Help(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """``--help``: each option's default appended (``(default: X)``) where it has one; ``None`` (the value comes
    from elsewhere, which the help says) and flags' ``False`` are not shown; descriptions keep their lines."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default is None or action.default is False or "default" in (action.help or ""):
            return action.help or ""
        return super()._get_help_string(action)


def _subcommand(sub, name: str, summary: str, description: str) -> argparse.ArgumentParser:
    """A subcommand with its one-line ``summary`` (in ``pa10-gym --help``) and ``description`` (its own ``--help``)."""
    return sub.add_parser(name, help=summary, description=f"{summary[0].upper()}{summary[1:]}.\n\n{description}",
                          formatter_class=_Help)  # fmt: skip


def _positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text[:40]!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {value}")
    return value


def _scenario_seed(text: str) -> int:
    """An argparse type: a reset seed, an integer in ``[0, 2**63)`` (checked before anything is loaded)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text[:40]!r}") from None
    if not 0 <= value < 2**63:
        shown = value if abs(value) < 10**30 else f"an integer of {len(str(value))} digits"
        raise argparse.ArgumentTypeError(f"Seed must be greater or equal to zero and below 2**63, got {shown}")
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
    policy_help = (
        f"one of {POLICY_NAMES}, a saved model (.zip), an offline agent (.npz) or a controller configuration (.json)"
    )
    p = _subcommand(
        sub,
        "rollout",
        "run one policy on one env id for one episode; write a picture, a time series and metrics",
        "Writes OUT/rollout.png (the last frame), OUT/timeseries.png (tracking error and clearances over time)\n"
        "and OUT/metrics.json; with --html also an interactive replay (one self-contained HTML file).",
    )
    p.add_argument("--env", default="PA10Avoid-v1", choices=pa10_gym.ENV_IDS, help="registered env id")
    p.add_argument("--policy", default="zero", type=_policy_name, help=policy_help)
    p.add_argument("--seed", type=_scenario_seed, default=0, help="reset seed (the scenario)")
    p.add_argument(
        "--max-steps", type=_positive_int, default=None, help="stop after this many steps (default: the whole episode)"
    )
    p.add_argument("--out", default="outputs/rollout", help="output folder (relative to the working folder)")
    p.add_argument(
        "--html", default=None, help="also write the interactive replay to this file (needs the replay extra)"
    )
    p.set_defaults(func=cmd_rollout)
    p = _subcommand(
        sub,
        "reproduce",
        "reproduce the paper's simulation study; write figures, metrics and trajectories",
        "Runs the paper's scenario with the annealing network (ODE and stepped), every classical controller\n"
        "and the measurements beyond the paper; writes OUT/metrics.json, the figures and trajectories_<run>.npz.",
    )
    p.add_argument("--out", default="outputs/reproduction", help="output folder")
    p.add_argument(
        "--docs", default=None, help="also write paper-reproduction.md and its figures into this folder (e.g. docs)"
    )
    p.add_argument("--quick", action="store_true", help="fewer random instances in the measurements beyond the paper")
    p.set_defaults(func=cmd_reproduce)
    _add_train(sub)
    _add_evaluate(sub)
    _add_retired(sub)
    _add_study(sub)
    _add_tune(sub)
    _add_dataset(sub)
    _add_offline(sub)
    return parser


def _add_train(sub) -> None:
    from agents.agent_names import AGENT_NAMES

    p = _subcommand(
        sub,
        "train",
        "train a named agent (RL, residual RL on the DANN, imitation, safe RL)",
        "An option not given comes from --config, else from the named agent (agents/agent_names.py), else from\n"
        "the defaults shown. The run folder gets the model, config.json, observation statistics, checkpoints,\n"
        "evaluations.csv (validation returns), training.json and tensorboard logs.",
    )
    p.add_argument(
        "--trainer",
        choices=("sb3", "parallel"),
        default="sb3",
        help="sb3: stable-baselines3 on gymnasium vector envs, every agent; parallel: thousands of batched envs, "
        "ppo, ppo-residual, sac, td3 and sac-residual (agents.parallel; default: sb3)",
    )
    p.add_argument(
        "--config",
        default=None,
        help="a config.json (sb3) or parallel.json (parallel) of an earlier run; other options override it",
    )
    p.add_argument(
        "--agent", choices=AGENT_NAMES, default=None, help="agent name (default: the one --algo/--mode spell, ppo)"
    )
    p.add_argument(
        "--device",
        choices=("auto", "cpu", "cuda"),
        default=None,
        help="torch device of --trainer parallel (default: auto, CUDA when present)",
    )
    for name, (flag, keywords, text) in _train_options().items():
        p.add_argument(flag, dest=name, default=None, help=text, **keywords)
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument(
        "--overwrite", action="store_true", help="replace an earlier run in --out (a non-empty --out is refused)"
    )
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar (the evaluation lines stay)")
    p.set_defaults(func=cmd_train)


def _add_evaluate(sub) -> None:
    from agents.config import TEST_SEED
    from agents.evaluation import MAX_EPISODES, SUITES

    p = _subcommand(
        sub,
        "evaluate",
        "score a controller or a saved agent on a suite",
        "Writes OUT/episodes.csv (one row per episode) and OUT/summary.json (mean, std, worst); the same seeds\n"
        f"give the same scenarios for every policy. Suites: {', '.join(f'{k} ({v})' for k, v in SUITES.items())}.",
    )
    p.add_argument(
        "--policy",
        required=True,
        type=_policy_name,
        help=f"one of {POLICY_NAMES}, a saved model (.zip), an offline agent (.npz) or a controller configuration "
        "(.json)",
    )
    p.add_argument("--suite", choices=tuple(SUITES), default="random", help="the scenarios")
    p.add_argument(
        "--episodes",
        type=_count(MAX_EPISODES),
        default=20,
        help=f"episodes, at most {MAX_EPISODES} (scenario seeds seed .. seed + N - 1)",
    )
    p.add_argument(
        "--seed", type=_scenario_seed, default=TEST_SEED, help="first scenario seed (the default is held out)"
    )
    p.add_argument("--out", default="outputs/evaluate", help="output folder")
    p.set_defaults(func=cmd_evaluate)


def _add_retired(sub) -> None:
    for name, message in RETIRED.items():
        sub.add_parser(name, help=f"retired: {message}", add_help=False).set_defaults(func=cmd_retired)


def cmd_study(args: argparse.Namespace) -> int:
    """Run a study (see :mod:`agents.study`): its missing trials, then its statistics, figures and document."""
    from agents.study.config import load_study_config
    from agents.study.runner import plan, run_study

    config = load_study_config(args.config)
    if args.plan:
        print("\n".join(plan(config, Path(args.docs))))
        return 0
    run_study(config, Path(args.out), Path(args.docs), args.address, _command(args), log=lambda t: print(t, flush=True),
              commit=args.commit)  # fmt: skip
    return 0


def _add_study(sub) -> None:
    p = _subcommand(
        sub,
        "study",
        "run a study (configs/study.toml) as Ray Tune trials; write its document",
        "Trains and scores every trial the study file names that is not cached yet (each trial's progress is\n"
        "logged as it ends), then writes the statistics, figures and comparison.md into --docs.\n"
        "configs/study-smoke.toml is the pipeline at a tiny scale (needs the study extra).",
    )
    p.add_argument("--config", required=True, help="study file (TOML), e.g. configs/study.toml")
    p.add_argument("--out", default="runs/study", help="Ray Tune storage path: experiment state and training runs")
    p.add_argument("--docs", default="docs/results", help="results, study.json, figures and comparison.md")
    p.add_argument(
        "--address",
        default=None,
        help="address of a running Ray cluster whose nodes have pa10-gym installed (default: a local Ray)",
    )
    p.add_argument(
        "--plan", action="store_true", help="list the trials, how many are cached and what the rest cost; run nothing"
    )
    p.add_argument("--commit", action="store_true", help="git-commit each trial's result file as the trial finishes")
    p.set_defaults(func=cmd_study)


def cmd_tune(args: argparse.Namespace) -> int:
    """Run or resume a hyper-parameter search (see :mod:`agents.tuning`); write the chosen configuration."""
    from agents.tuning import TuneConfig, tune

    config = _config_of(TuneConfig, args)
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
    from agents.tuning import PRUNERS, TRAINERS, TUNABLE

    p = _subcommand(
        sub,
        "tune",
        "search hyper-parameters (or the DANN's gains) on the validation seeds (Optuna)",
        "TPE sampler, median or ASHA pruner on the periodic validation returns; the study in OUT/study.db\n"
        "resumes exactly. Writes OUT/chosen.json (read by train --config, with --trainer parallel by train\n"
        "--trainer parallel --config), OUT/trials.csv and OUT/best.json; publishes only with --publish (needs\n"
        "the tune extra).",
    )
    p.add_argument("--agent", required=True, choices=TUNABLE, help="agent name, or dann for the DANN's K and gamma")
    p.add_argument("--env", dest="env_id", choices=pa10_gym.ENV_IDS, default="PA10AvoidRandom-v1", help="env id")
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
        "--trainer",
        choices=TRAINERS,
        default="sb3",
        help="sb3: pa10-gym train's trainer; parallel: the massively parallel trainer's agents, on the CPU",
    )
    p.add_argument(
        "--pruner",
        choices=PRUNERS,
        default="median",
        help="median: below the earlier trials' median at a step; asha: successive halving, rungs at "
        "eval_every x 3^k, the best third goes on",
    )
    p.add_argument(
        "--publish",
        default=None,
        help="also publish the chosen configuration to this .json (e.g. configs/tuned/AGENT-ENV.json) and its "
        "trials beside it; a search with all its trials runs none and only publishes",
    )
    p.add_argument("--overwrite", action="store_true", help="let --publish replace files already published there")
    p.set_defaults(func=cmd_tune)


def cmd_dataset(args: argparse.Namespace) -> int:
    """Write a policy's episodes as a Minari dataset (see :mod:`agents.dataset`); print what was written."""
    from agents.dataset import DatasetConfig, write_dataset
    from agents.progress import progress

    config = _config_of(DatasetConfig, args)
    shown = lambda indices: progress(indices, description=f"{args.policy} on {args.env_id}")  # noqa: E731
    result = write_dataset(config, command=_command(args), progress=shown)
    rows = [("episodes", result.episodes), ("transitions", result.steps), ("mean return", result.mean_return),
            ("collisions", result.collisions)]  # fmt: skip
    title = f"Minari dataset {args.dataset_id} ({args.policy} on {args.env_id}, seeds {args.seed}..)"
    print_summary(title, ("", "value"), rows, [result.path])
    print(f"load it with: MINARI_DATASETS_PATH={result.root.absolute()} and minari.load_dataset({args.dataset_id!r})")
    return 0


def _add_dataset(sub) -> None:
    from agents.dataset import MAX_DATASET_EPISODES

    p = _subcommand(
        sub,
        "dataset",
        "write a policy's episodes as a Minari dataset (offline RL, imitation)",
        "Episode k starts from scenario seed SEED + k (the default seeds are training seeds, never the held-out\n"
        "ones evaluate uses). The dataset holds observations, the applied actions, rewards, terminations,\n"
        "truncations, every info entry (cost, collision, clearance, tracking_error, reward terms, ...) and the\n"
        "env spec (minari's recover_environment makes the env again). Needs the dataset extra.",
    )
    p.add_argument("--policy", default="dann", type=_policy_name, help="the expert: a policy name or file")
    p.add_argument(
        "--env", dest="env_id", default="PA10AvoidRandom-v1", choices=pa10_gym.ENV_IDS, help="registered env id"
    )
    p.add_argument(
        "--episodes", type=_count(MAX_DATASET_EPISODES), default=100, help=f"episodes, at most {MAX_DATASET_EPISODES}"
    )
    p.add_argument("--seed", type=_scenario_seed, default=0, help="first scenario seed")
    p.add_argument("--dataset-id", required=True, help="Minari id (namespace/)name-vN, e.g. pa10/random-dann-v0")
    p.add_argument(
        "--out",
        default=None,
        help="the Minari datasets root (default: MINARI_DATASETS_PATH, else ~/.minari/datasets, as minari's)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace a dataset of the same id in --out")
    p.set_defaults(func=cmd_dataset)


def cmd_offline(args: argparse.Namespace) -> int:
    """Train TD3+BC on a Minari dataset (see :mod:`agents.offline.td3bc`); print where the agent is."""
    from agents.offline.td3bc import OfflineConfig, train_offline
    from agents.progress import progress

    config = _config_of(OfflineConfig, args)
    shown = lambda indices: progress(indices, description="TD3+BC", unit="update")  # noqa: E731
    result = train_offline(config, command=_command(args), progress=shown)
    rows = [("transitions", result.transitions), ("updates", result.steps), ("wall time [s]", result.wall_time_s),
            *((f"{k} loss", v) for k, v in result.final_losses.items())]  # fmt: skip
    print_summary(f"TD3+BC on {args.dataset_id}", ("", "value"), rows, [result.policy_path])
    print(f"score it with: pa10-gym evaluate --policy {result.policy_path}")
    return 0


def _add_offline(sub) -> None:
    from agents.offline.td3bc import MAX_OFFLINE_STEPS, OfflineConfig

    d = OfflineConfig(dataset_id="x")
    p = _subcommand(
        sub,
        "offline",
        "train TD3+BC (torchrl) on a Minari dataset; the agent is a policy of evaluate",
        "Writes OUT/policy.npz (the actor and its observation statistics, plain arrays: pa10-gym evaluate\n"
        "--policy OUT/policy.npz scores it), OUT/training.json (losses) and OUT/manifest.json. Needs the\n"
        "dataset extra.",
    )
    p.add_argument("--dataset-id", required=True, help="the Minari dataset id (pa10-gym dataset)")
    p.add_argument(
        "--datasets", default=None, help="its datasets root (default: MINARI_DATASETS_PATH, else ~/.minari/datasets)"
    )
    p.add_argument("--out", default=d.out, help="run folder")
    p.add_argument("--steps", type=_count(MAX_OFFLINE_STEPS), default=d.steps, help="gradient updates of the critics")
    p.add_argument("--batch-size", type=_count(65_536), default=d.batch_size, help="transitions per update")
    p.add_argument("--seed", type=int, default=d.seed, help="torch seed (weights, batches, target noise)")
    p.add_argument("--torch-threads", type=_count(256), default=d.torch_threads, help="torch threads")
    p.set_defaults(func=cmd_offline)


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
