"""``pa10-gym study``: run a study's trials as Ray Tune trials, then write its statistics, figures and document.

1. The trials (:func:`~agents.study.trials.study_trials`) whose result file is not yet under
   ``<docs>/study/trials`` run as the trials of one Ray Tune experiment, on a local Ray
   (``num_cpus=2``, no dashboard) or on the cluster at ``address``. ``out`` is Tune's storage path
   and the trials' work folder: the state of each invocation's experiment
   (``<out>/study-<UTC time>-<hash>``), the training runs (``<out>/runs``), the wall-time ledgers
   of the trainings (``<out>/attempts``) and every score set already scored (``<out>/scores``).
   Finished trials are skipped by their result files, so a study killed at any point and started
   again with the same ``out`` loses no finished trial, retrains nothing that finished, resumes an
   interrupted training from its last checkpoint, keeps the wall time that training had spent, and
   rescores no score set that was done.
2. The results give ``<docs>/study.json`` (:func:`~agents.study.analysis.study_json`), the
   figures (``<docs>/study/*.png``) and ``<docs>/comparison.md``.

Each step only reads the files of the step before, so the document regenerates on a fresh clone
from the committed result files alone. A ``docs`` folder holding another study's document is
refused before anything runs (:func:`check_docs_folder`), and so is a study whose budgets are
provisional (``[study] budgets = "provisional"``) while it has trials to run.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import time
from pathlib import Path
from typing import Any

import pa10_gym.files
from agents.study.config import StudyConfig
from agents.study.trainers import TRAINERS
from agents.study.trials import Trial, load_result, run_trial, study_trials
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import OutputError, check_output_folder, write_json

__all__ = [
    "EXPERIMENT_PREFIX",
    "check_docs_folder",
    "check_git_folder",
    "commit_result",
    "plan",
    "run_study",
    "run_trials",
    "write_outputs",
]

#: Name prefix of the Tune experiments under ``out``.
EXPERIMENT_PREFIX = "study-"
#: CPUs of the local Ray.
LOCAL_CPUS = 2


def _ray_context() -> dict[str, Any]:
    """The Ray cluster a trial runs on: its session, temp folder and node."""
    import ray

    context = ray.get_runtime_context()
    return {"ray": {"session": context.get_session_name(), "temp_dir": context.get_temp_dir(),
                    "node_id": context.get_node_id()}}  # fmt: skip


def _tune_trial(config: dict[str, Any], results: str, work: str) -> None:
    """The Tune trainable: run one trial (cached, trained or resumed) and report its wall times."""
    from ray import tune

    trial = Trial.from_dict(config["trial"])
    log = lambda text: print(text, flush=True)  # noqa: E731
    result = run_trial(trial, Path(results), Path(work), log=log, context=_ray_context())
    training = result["training"] or {}
    tune.report(
        {"score_wall_time_s": result["score_wall_time_s"], "train_wall_time_s": training.get("wall_time_s", 0.0)}
    )


def _git(folder: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True, timeout=120)


def check_git_folder(folder: Path) -> None:
    """Refuse ``--commit`` where ``folder`` is not inside a git work tree.

    Raises:
        OutputError: naming the folder.
    """
    try:
        done = _git(folder, "rev-parse", "--is-inside-work-tree")
    except (OSError, subprocess.SubprocessError) as error:
        raise OutputError(f"--commit needs git, which cannot be run here ({error})") from error
    if done.returncode != 0 or done.stdout.strip() != "true":
        raise OutputError(f"--commit needs --docs inside a git work tree, got {folder}")


def commit_result(path: Path, message: str) -> None:
    """``git add`` and ``git commit`` the one file ``path`` (other staged changes stay staged, uncommitted).

    Raises:
        OutputError: with git's message, where either command fails.
    """
    path = Path(path).resolve()
    for args in (("add", "--", str(path)), ("commit", "--quiet", "-m", message, "--", str(path))):
        done = _git(path.parent, *args)
        if done.returncode != 0:
            raise OutputError(f"git {args[0]} of {path} failed: {(done.stderr or done.stdout).strip()}")


def _commit_callback(results: Path, study: str):
    """A Tune callback that commits each finished trial's result file as soon as the trial completes."""
    from ray import tune

    from agents.study.trials import result_path

    class CommitResults(tune.Callback):
        def on_trial_complete(self, iteration, trials, trial, **info) -> None:
            finished = Trial.from_dict(trial.config["trial"])
            path = result_path(finished, results)
            if path.is_file():
                commit_result(path, f"study {study}: trial {finished.label}")

    return CommitResults()


def _digest(pending: list[Trial]) -> str:
    return hashlib.sha256("\n".join(sorted(t.key for t in pending)).encode()).hexdigest()[:8]


def run_trials(pending: list[Trial], out: Path, results: Path, address: str | None, log=print,
               commit: str = "") -> None:  # fmt: skip
    """Run ``pending`` as the trials of one Ray Tune experiment stored under ``out`` (see the module docstring).

    With ``commit`` (the study's name), each trial's result file is committed to git as soon as it is written.

    Raises:
        ConfigurationError: naming the trials that failed.
    """
    import ray
    from ray import tune

    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=True)
        else:
            # The local Ray's workers inherit the environment of its start: put this checkout on their path.
            root = str(Path(__file__).resolve().parents[2])
            previous = os.environ.get("PYTHONPATH")
            os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (root, previous) if p)
            try:
                ray.init(num_cpus=LOCAL_CPUS, include_dashboard=False, log_to_driver=True)
            finally:
                if previous is None:
                    del os.environ["PYTHONPATH"]
                else:
                    os.environ["PYTHONPATH"] = previous
    try:
        cpus = {t.cpus for t in pending}
        if len(cpus) == 1:
            resources: Any = {"cpu": cpus.pop()}
        else:

            def resources(config: dict[str, Any]):
                return tune.PlacementGroupFactory([{"CPU": int(config["trial"]["cpus"])}])

        trainable = tune.with_resources(
            tune.with_parameters(_tune_trial, results=str(results.resolve()), work=str(out.resolve())), resources
        )
        name = f"{EXPERIMENT_PREFIX}{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}-{_digest(pending)}"
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search([t.to_dict() for t in pending])},
            tune_config=tune.TuneConfig(reuse_actors=True),  # one process per CPU: imports and compiled code once
            run_config=tune.RunConfig(
                storage_path=str(out.resolve()),
                name=name,
                verbose=1,
                callbacks=[_commit_callback(results, commit)] if commit else None,
            ),
        )
        grid = tuner.fit()
        failed = [r for r in grid if r.error is not None]
        if failed:
            labels = [Trial.from_dict(r.config["trial"]).label for r in failed]
            raise ConfigurationError(f"study trials failed: {labels}; first error: {failed[0].error}")
    finally:
        if started:
            ray.shutdown()


def write_outputs(config: StudyConfig, results: dict[str, list[dict[str, Any]]], docs: Path, command: str,
                  wall_time_s: float) -> Path:  # fmt: skip
    """Compute the statistics, then write ``study.json``, the figures and ``comparison.md`` into ``docs``; its path."""
    from agents.study.analysis import analyse, study_json
    from agents.study.document import document, write_document
    from agents.study.figures import write_figures

    analysis = analyse(config, results)
    write_json(docs / "study.json", study_json(analysis))
    paths = write_figures(analysis, docs / "study")
    figures = {p.name: p.relative_to(docs).as_posix() for p in paths}
    return write_document(docs / "comparison.md", document(analysis, command, figures, wall_time_s))


def check_docs_folder(config: StudyConfig, docs: Path) -> None:
    """Refuse a ``docs`` folder that holds another study's document (or a ``comparison.md`` no study wrote).

    A study writes ``comparison.md``, ``study.json`` and the figures of ``docs`` afresh; where they
    are another command's published results (the published study's ``docs/results`` for a smoke
    or quick study), nothing may replace them.

    Raises:
        OutputError: naming the folder, the study it holds and the study that would replace it.
    """
    from agents.study.document import documented_study

    holder = documented_study(Path(docs) / "comparison.md")
    if holder is not None and holder != config.name:
        what = f"the document of study {holder!r}" if holder else "a comparison.md that no study wrote"
        raise OutputError(f"--docs {docs} holds {what}; study {config.name!r} must not replace it: give another --docs")


def _output_lock(folder: Path):
    """The lock of an output folder: :func:`pa10_gym.files.output_lock` where the package has it."""
    lock = getattr(pa10_gym.files, "output_lock", None)
    return lock(folder) if lock is not None else contextlib.nullcontext()


def plan(config: StudyConfig, docs: Path) -> list[str]:
    """Lines on what running the study would do: its trials, how many are cached, what the rest cost.

    Per learned policy the env steps to train (seeds x budget); per kind of trial the episodes to
    score; nothing is run.
    """
    trials = study_trials(config)
    results_dir = Path(docs) / "study" / "trials"
    cached = {t.key for t in trials if load_result(t, results_dir) is not None}
    pending = [t for t in trials if t.key not in cached]
    lines = [
        f"study {config.name}: {len(trials)} trials ({sum(t.kind == 'learned' for t in trials)} learned, "
        f"{sum(t.kind == 'controller' for t in trials)} controllers, {sum(t.kind == 'sweep' for t in trials)} "
        f"sweeps), {len(cached)} cached, {len(pending)} to run; budgets {config.budgets}"
    ]
    steps: dict[str, list[int]] = {}
    for t in pending:
        if t.kind == "learned":
            steps.setdefault(t.policy, []).append(TRAINERS[t.trainer].total_steps(t.train_config))
    for name, values in steps.items():
        lines.append(f"  train {name}: {len(values)} seeds x {values[0]:,} env steps = {sum(values):,}")
    for kind in ("learned", "controller", "sweep"):
        episodes = sum(len(s.seeds) for t in pending if t.kind == kind for s in (*t.scores, *t.validation))
        if episodes:
            lines.append(f"  score {kind} trials: {episodes:,} episodes")
    return lines


def run_study(config: StudyConfig, out: Path, docs: Path, address: str | None = None, command: str = "",
              log=print, commit: bool = False) -> Path:  # fmt: skip
    """Run the study's missing trials, then write its outputs; the document's path (see the module docstring).

    With ``commit``, every trial's result file is committed to git as the trial finishes (``docs`` must
    be inside a git work tree), so that a run cut off without warning has its finished trials in git.

    Raises:
        OutputError: for an unusable folder, or a ``docs`` folder holding another study's document.
        ConfigurationError: for provisional budgets with trials to run, a refused cached result, or failed trials.
    """
    start = time.time()
    out = check_output_folder(out, "--out")
    docs = check_output_folder(docs, "--docs")
    if commit:
        check_git_folder(docs)
    with _output_lock(docs):
        check_docs_folder(config, docs)
        results_dir = docs / "study" / "trials"
        trials = study_trials(config)
        pending = [t for t in trials if load_result(t, results_dir) is None]
        log(f"study {config.name}: {len(trials)} trials, {len(trials) - len(pending)} cached, {len(pending)} to run")
        if pending and config.budgets != "final":
            raise ConfigurationError(
                f"study {config.name!r} has budgets = {config.budgets!r} in {config.source}: fill in every budget "
                "marked as a placeholder, then set [study] budgets = 'final' (nothing was run)"
            )
        if pending:
            run_trials(pending, Path(out), results_dir, address, log, commit=config.name if commit else "")
        results: dict[str, list[dict[str, Any]]] = {}
        for trial in trials:
            result = load_result(trial, results_dir)
            if result is None:
                raise OutputError(f"trial {trial.label} finished without its result file in {results_dir}")
            results.setdefault(trial.policy, []).append(result)
        path = write_outputs(config, results, docs, command, time.time() - start)
    log(f"wrote {docs / 'study.json'}, {path} and the figures in {docs / 'study'}")
    return path
