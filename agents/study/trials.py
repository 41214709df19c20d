"""The trials of a study: train a policy for one seed (if learned), score it, cache the result.

Three kinds of trial (:func:`study_trials`):

- ``learned``: one learned agent on one training distribution with one training seed, trained by its
  trainer (:mod:`agents.study.trainers`), then scored on its distribution's suites;
- ``controller``: a controller (or ``random``) scored on every suite; the reference and the anchor
  also score the learned agents' validation scenarios (the levels of the learning curves);
- ``sweep``: a controller under every size of one handicap (:data:`pa10_gym.suites.HANDICAP_SWEEPS`).

A trial's result is a small JSON file under the results folder (:meth:`Trial.result_name`, with
``key`` the hash of everything that determines it, :mod:`agents.study.results` for its checks):
the per-episode metrics of every score set, and for a learned trial its training record (steps,
wall times, the learning curve). It is written atomically and last, so a trial whose file exists
is finished. Nothing is lost when a study is killed at any point:

- training runs live in ``<work>/runs/<agent>/<distribution>/seed-<seed>-<train_key>/`` and resume
  from their last checkpoint (``train_key`` covers only what determines the trained model, so a
  change of the suites retrains nothing);
- the wall time spent training is kept in ``<work>/attempts/...json``, updated every
  :data:`HEARTBEAT_S` seconds while a training runs, so the time of an attempt that was killed is
  counted (``wall_time_s`` of the training record: every attempt; ``trainer_wall_time_s``: what the
  trainer's own ``training.json`` says);
- every scored set is cached in ``<work>/scores/<policy_key>/<set key>.json`` as soon as it is done.

Scoring: episode ``k`` of a suite uses scenario seed ``test_seed + k`` for every policy, run in
batches of ``score_batch`` envs of the suite's native vector env
(:func:`~pa10_gym.scoring.run_vector_episodes`, which gives the records of single envs; so
``score_batch`` is part of no key, except for ``random``, whose actions are drawn for the whole batch).
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
import subprocess
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from agents.agent_names import AGENTS
from agents.study.config import StudyConfig, StudyPolicy, check_name, inside
from agents.study.results import (
    RESULT_FORMAT,
    CachedResultError,
    ScoreSet,
    check_scores,
    check_training,
    read_result,
    stored_metrics,
    write_result,
)
from agents.study.trainers import TRAINERS, finished_steps
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import package_versions, write_json
from pa10_gym.scoring import METRICS, episode_metrics, run_vector_episodes
from pa10_gym.suites import HANDICAP_SWEEPS, Suite

__all__ = [
    "HEARTBEAT_S",
    "KINDS",
    "PROVENANCE_PACKAGES",
    "Trial",
    "WallLedger",
    "code_hash",
    "load_result",
    "provenance",
    "result_path",
    "run_trial",
    "score_on_seeds",
    "score_policy",
    "score_set",
    "study_trials",
    "sweep_name",
    "sweep_sets",
    "validation_name",
]

#: Kinds of trial.
KINDS: tuple[str, ...] = ("learned", "controller", "sweep")
#: Seconds between two updates of a training attempt's wall time.
HEARTBEAT_S = 2.0
#: Columns of a run's ``evaluations.csv`` a result keeps.
CURVE_COLUMNS = ("timesteps", "wall_time_s", "return_mean", "collision_rate", "danger_time_mean")


def _hash(data: Any, length: int = 12) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:length]


#: Source files that read results or draw them but never make one: left out of :func:`code_hash`.
PRESENTATION = (
    "agents/cli.py",
    "agents/tuning.py",  # searches write tuned files; a study reads their values, which enter the trials' keys
    *(f"agents/study/{name}.py" for name in ("__init__", "analysis", "config", "document", "figures", "runner",
                                             "statistics")),
    *(f"pa10_gym/{name}.py" for name in ("plotting", "rendering", "replay")),
    *(f"baselines/reproduction/{name}.py" for name in ("document", "escape", "figures")),
)  # fmt: skip


@functools.cache
def code_hash() -> str:
    """Hash of the source files that train and score a policy, part of every trial's key.

    Every ``.py`` file of ``pa10_gym``, ``baselines`` and ``agents`` but those that only read results
    (:data:`PRESENTATION`: the command line, the study's file reader, statistics, document and figures,
    the env's drawings and replays, the reproduction's document and figures),
    so that a change of the env, a controller, a training method, a trainer, the scoring or the
    result files invalidates the cached results, and a change of the document does not. (A study
    file's values enter the keys through the trials themselves.)
    """
    root = Path(__file__).resolve().parents[2]
    digest = hashlib.sha256()
    for package in ("pa10_gym", "baselines", "agents"):
        for path in sorted((root / package).rglob("*.py")):
            relative = path.relative_to(root).as_posix()
            if relative in PRESENTATION:
                continue
            digest.update(relative.encode() + b"\0" + path.read_bytes().replace(b"\r\n", b"\n") + b"\0")
    return digest.hexdigest()[:12]


@dataclass(frozen=True)
class Trial:
    """One unit of work (see the module docstring).

    Attributes:
        policy: the policy's name in the study's tables.
        kind: one of :data:`KINDS`.
        seed: training seed (0 for a controller).
        scores: the score sets it is scored on (suites, or a sweep's sizes).
        score_batch: envs of the scoring vector env.
        code: hash of the source code that trains and scores (:func:`code_hash`).
        parts: the folders of its files under the results and work folders (validated names).
        agent, distribution, trainer, train_config: a learned trial's agent, training distribution,
            trainer and the trainer's resolved configuration (without the run folder).
        controller: a tuned controller's configuration (``None``: the controller called ``policy``).
        validation: score sets of the learned agents' validation scenarios (reference and anchor).
        sweep: the handicap of a sweep trial.
        cpus: CPUs the trial holds.
    """

    policy: str
    kind: str
    seed: int
    scores: tuple[ScoreSet, ...]
    score_batch: int
    code: str
    parts: tuple[str, ...]
    agent: str = ""
    distribution: str = ""
    trainer: str = ""
    train_config: dict[str, Any] | None = None
    controller: dict[str, Any] | None = None
    validation: tuple[ScoreSet, ...] = ()
    sweep: str = ""
    cpus: int = 1

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ConfigurationError(f"trial kind must be one of {KINDS}, got {self.kind!r}")
        if not self.parts:
            raise ConfigurationError(f"trial {self.policy!r} needs its result folders, got none")
        for part in self.parts:
            check_name(part, "a trial's result folder")
        if self.sweep:
            check_name(self.sweep, "a sweep's handicap")
        if (self.kind == "learned") != (self.train_config is not None):
            need = "needs" if self.kind == "learned" else "takes no"
            raise ConfigurationError(f"a {self.kind} trial {need} train_config, got {self.train_config!r}")

    @property
    def random_actions(self) -> bool:
        """Whether the policy is ``random`` (its scores depend on ``score_batch``)."""
        return self.kind != "learned" and self.controller is None and self.policy == "random"

    @property
    def train_key(self) -> str:
        """Hash of what determines the trained model (a learned trial; ``""`` otherwise)."""
        if self.kind != "learned":
            return ""
        return _hash(
            {
                "agent": self.agent,
                "seed": self.seed,
                "trainer": self.trainer,
                "config": self.train_config,
                "code": self.code,
            }
        )

    @property
    def policy_key(self) -> str:
        """Hash of what determines the acting policy: its scores on a set are cached under it."""
        if self.kind == "learned":
            return self.train_key
        identity: dict[str, Any] = {"controller": self.controller or self.policy, "code": self.code}
        if self.random_actions:
            identity["score_batch"] = self.score_batch
        return _hash(identity)

    @property
    def key(self) -> str:
        """Hash of everything that determines the trial's result (``score_batch`` only for ``random``)."""
        data = self.to_dict()
        data["format"] = RESULT_FORMAT
        if not self.random_actions:
            data.pop("score_batch")
        data.pop("cpus")
        return _hash(data)

    @property
    def label(self) -> str:
        """``<policy>/seed-<seed>``, or ``<policy>/sweep-<handicap>``."""
        return f"{self.policy}/sweep-{self.sweep}" if self.kind == "sweep" else f"{self.policy}/seed-{self.seed}"

    def result_name(self) -> tuple[str, ...]:
        """The result file's path parts under a results folder."""
        stem = f"sweep-{self.sweep}" if self.kind == "sweep" else f"seed-{self.seed}"
        return (*self.parts, f"{stem}-{self.key}.json")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (:meth:`from_dict` reads it back)."""
        data = asdict(self)
        data["scores"] = [s.to_dict() for s in self.scores]
        data["validation"] = [s.to_dict() for s in self.validation]
        data["parts"] = list(self.parts)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trial:
        """The trial of :meth:`to_dict`'s output."""
        values = dict(data)
        values["scores"] = tuple(ScoreSet.from_dict(s) for s in data["scores"])
        values["validation"] = tuple(ScoreSet.from_dict(s) for s in data["validation"])
        values["parts"] = tuple(data["parts"])
        return cls(**values)


# ---------------------------------------------------------------------------------------------- the trials
def _suite_set(suite: Suite, first: int, episodes: int, name: str | None = None) -> ScoreSet:
    return ScoreSet(name or suite.name, suite.env_id, dict(suite.settings), "env", range(first, first + episodes))


def sweep_name(argument: str, size: Any) -> str:
    """The name of a sweep's score set: ``<argument>=<size as JSON>``."""
    return f"{argument}={json.dumps(size)}"


def sweep_sets(study: StudyConfig, handicap: str) -> tuple[ScoreSet, ...]:
    """The score sets of one handicap's sweep: its base suite at every size."""
    sweep = HANDICAP_SWEEPS[handicap]
    base = study.suite(sweep.base)
    return tuple(
        ScoreSet(
            sweep_name(sweep.argument, size),
            base.env_id,
            {**base.settings, sweep.argument: size},
            "env",
            range(study.test_seed, study.test_seed + study.sweeps.episodes),
        )
        for size in sweep.sizes
    )


def _learned_config(study: StudyConfig, policy: StudyPolicy, seed: int) -> dict[str, Any]:
    trainer = TRAINERS[policy.trainer]
    try:
        return trainer.resolve(
            policy.agent,
            policy.distribution,
            seed,
            policy.total_steps,
            study.eval_every,
            study.eval_episodes,
            dict(policy.config),
        )
    except ConfigurationError as error:
        raise ConfigurationError(f"policy {policy.name!r} (seed {seed}): {error}") from error


def validation_name(policy: StudyPolicy) -> str:
    """The name of the validation score set of a learned policy's runs."""
    return f"validation:{policy.distribution.name}:{policy.trainer}"


def study_trials(study: StudyConfig) -> list[Trial]:
    """Every trial of ``study``: learned ones (longest budget first), then controllers, then sweeps.

    The reference's and the anchor's controller trials also score every learned agent's validation
    seeds, on the env its trainer validates on, so that the learning curves show both levels on the
    same scenarios.

    Raises:
        ConfigurationError: for a training configuration a trainer refuses.
    """
    code = code_hash()
    suites = {name: _suite_set(study.suite(name), study.test_seed, n) for name, n in study.suites}
    learned: list[Trial] = []
    validation: dict[str, tuple[str, dict[str, Any], str, set[int]]] = {}
    for policy in (p for p in study.policies if p.learned):
        for seed in policy.seeds:
            config = _learned_config(study, policy, seed)
            env_id, settings, task, seeds = TRAINERS[policy.trainer].validation(config)
            name = validation_name(policy)
            entry = validation.setdefault(name, (env_id, settings, task, set()))
            entry[3].update(seeds)
            learned.append(
                Trial(
                    policy.name,
                    "learned",
                    seed,
                    tuple(suites[s] for s in study.scored_on(policy)),
                    study.score_batch,
                    code,
                    policy.path_parts,
                    agent=policy.agent,
                    distribution=policy.distribution.name,
                    trainer=policy.trainer,
                    train_config=config,
                    cpus=policy.cpus,
                )
            )
    learned.sort(key=lambda t: -TRAINERS[t.trainer].total_steps(t.train_config))
    validation_sets = tuple(
        ScoreSet(name, env_id, settings, task, sorted(seeds))
        for name, (env_id, settings, task, seeds) in validation.items()
    )
    controllers = [
        Trial(
            policy.name,
            "controller",
            0,
            tuple(suites.values()),
            study.score_batch,
            code,
            policy.path_parts,
            controller=policy.controller,
            validation=validation_sets if policy.name in (study.reference, study.anchor) else (),
        )
        for policy in study.policies
        if not policy.learned
    ]
    sweeps = []
    if study.sweeps is not None:
        for handicap in study.sweeps.handicaps:
            sets = sweep_sets(study, handicap)
            for name in study.sweeps.controllers:
                policy = study.policy(name)
                trial = Trial(name, "sweep", 0, sets, study.score_batch, code, policy.path_parts,
                              controller=policy.controller, sweep=handicap)  # fmt: skip
                sweeps.append(trial)
    return [*learned, *controllers, *sweeps]


# ---------------------------------------------------------------------------------------------- scoring
def score_on_seeds(policy: str | dict[str, Any], env_id: str, seeds: list[int], batch: int, **env_kwargs: Any) -> list:
    """The :class:`~pa10_gym.scoring.EpisodeMetrics` of ``policy`` on the scenarios ``seeds`` of ``env_id``.

    Args:
        policy: a policy name of :mod:`agents.registry` (a controller, ``random``, a saved model
            ``.zip``, a controller configuration file), or a controller configuration itself.
        env_id: a registered env id.
        seeds: one scenario seed per episode.
        batch: envs per vector env, >= 1.
        env_kwargs: further keyword arguments of ``gym.make_vec`` (handicaps, a task).
    """
    import gymnasium as gym

    from agents.registry import make_configured_controller, make_named_policy

    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ConfigurationError(f"batch must be an integer >= 1, got {batch!r}")
    metrics = []
    for start in range(0, len(seeds), batch):
        chunk = list(seeds[start : start + batch])
        venv = gym.make_vec(env_id, num_envs=len(chunk), vectorization_mode="vector_entry_point", **env_kwargs)
        if isinstance(policy, dict):
            acting = make_configured_controller(policy, venv)
        else:
            acting = make_named_policy(policy, venv, seed=0)
        metrics += [episode_metrics(record) for record in run_vector_episodes(venv, acting, chunk)]
        venv.close()
    return metrics


def score_policy(
    policy: str | dict[str, Any], suite: str | Suite, episodes: int, test_seed: int, batch: int
) -> dict[str, Any]:
    """Per-episode metrics of ``policy`` on scenarios ``test_seed .. test_seed + episodes - 1`` of ``suite``.

    Args:
        policy: as :func:`score_on_seeds`.
        suite: a key of :data:`agents.evaluation.SUITES` (the v2 suites, the v1 ones as ``<name>-v1``)
            or a :class:`~pa10_gym.suites.Suite`.
        episodes: number of scenarios, >= 1.
        test_seed: first scenario seed.
        batch: envs per vector env, >= 1.

    Returns:
        ``{"env_id", "seeds": [episodes], "metrics": {metric: [episodes]}}`` (every metric of
        :data:`~pa10_gym.scoring.METRICS`).
    """
    from agents.evaluation import SUITES

    if not isinstance(suite, Suite):
        if suite not in SUITES:
            raise ConfigurationError(f"suite must be one of {tuple(SUITES)}, got {suite!r}")
        suite = SUITES[suite]
    seeds = [test_seed + k for k in range(episodes)]
    rows = [asdict(m) for m in score_on_seeds(policy, suite.env_id, seeds, batch, **suite.settings)]
    return {"env_id": suite.env_id, "seeds": seeds, "metrics": {m: [row[m] for row in rows] for m in METRICS}}


def score_set(policy: str | dict[str, Any], scores: ScoreSet, batch: int) -> dict[str, Any]:
    """The stored entry of ``policy`` on ``scores``.

    Returns:
        ``{"env_id", "settings", "task", "seeds", "metrics", "wall_time_s"}``, the metrics of
        :func:`~agents.study.results.stored_metrics`.
    """
    start = time.perf_counter()
    metrics = score_on_seeds(policy, scores.env_id, list(scores.seeds), batch, **scores.env_kwargs())
    entry = scores.to_dict()
    entry.pop("name")
    return {**entry, "metrics": stored_metrics(metrics), "wall_time_s": time.perf_counter() - start}


# ---------------------------------------------------------------------------------------------- result files
def result_path(trial: Trial, results: Path) -> Path:
    """Where ``trial``'s result file lives under ``results`` (refused if it would leave it)."""
    return inside(results, *trial.result_name())


def _check_entries(path: Path, stored: Any, expected: tuple[ScoreSet, ...], what: str) -> None:
    if not isinstance(stored, dict) or sorted(stored) != sorted(s.name for s in expected):
        raise CachedResultError(f"cached result {path} is refused: its {what} are not the trial's")
    for scores in expected:
        check_scores(path, stored[scores.name], scores)


def load_result(trial: Trial, results: Path) -> dict[str, Any] | None:
    """The cached result of ``trial``, or ``None`` if there is none.

    Raises:
        CachedResultError: naming the file, for a file whose digest does not match, which is not the
            trial's, or which holds a value the env cannot produce (:mod:`agents.study.results`).
    """
    path = result_path(trial, results)
    if not path.is_file():
        return None
    data = read_result(path)
    if data.get("format") != RESULT_FORMAT or data.get("key") != trial.key:
        raise CachedResultError(f"cached result {path} is refused: it is not the result of trial {trial.label}")
    try:
        same = Trial.from_dict(data["trial"]) == trial
    except (KeyError, TypeError, ValueError, ConfigurationError):
        same = False
    if not same:
        raise CachedResultError(f"cached result {path} is refused: its trial is not {trial.label}'s")
    _check_entries(path, data.get("suites"), trial.scores, "score sets")
    _check_entries(path, data.get("validation") or {}, trial.validation, "validation sets")
    if trial.kind == "learned":
        check_training(path, data.get("training"), _validation_of(trial))
    elif data.get("training") is not None:
        raise CachedResultError(f"cached result {path} is refused: a {trial.kind} trial has no training")
    return data


def _validation_of(trial: Trial) -> ScoreSet:
    env_id, settings, task, seeds = TRAINERS[trial.trainer].validation(trial.train_config)
    return ScoreSet("validation", env_id, settings, task, seeds)


# ---------------------------------------------------------------------------------------------- wall time
class WallLedger:
    """The wall time of every attempt at a training, kept in a small JSON file while the training runs.

    On entry an attempt is appended (``{"started_utc", "wall_time_s": 0, "finished": false}``); a
    thread updates its ``wall_time_s`` every ``heartbeat_s`` seconds; on exit it is updated a last
    time, ``finished`` true when the block ended without an exception. A process killed during the
    block leaves its attempt with the time up to its last update.

    Args:
        path: the ledger file.
        heartbeat_s: seconds between updates, > 0.
    """

    def __init__(self, path: Path, heartbeat_s: float = HEARTBEAT_S) -> None:
        self.path = Path(path)
        self.heartbeat_s = heartbeat_s
        self.attempts = read_ledger(self.path)
        self._start = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _write(self, finished: bool = False) -> None:
        self.attempts[-1]["wall_time_s"] = time.perf_counter() - self._start
        self.attempts[-1]["finished"] = finished
        write_json(self.path, {"attempts": self.attempts})

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            self._write()

    def __enter__(self) -> WallLedger:
        self._start = time.perf_counter()
        self.attempts.append(
            {"started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "wall_time_s": 0.0, "finished": False}
        )
        self._write()
        self._thread = threading.Thread(target=self._beat, name="study-wall-ledger", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, kind, value, traceback) -> None:
        self._stop.set()
        self._thread.join()
        self._write(finished=kind is None)


def read_ledger(path: Path) -> list[dict[str, Any]]:
    """The attempts of a ledger file (none where there is no file).

    Raises:
        CachedResultError: naming the file, for one that is not a ledger.
    """
    path = Path(path)
    if not path.is_file():
        return []
    try:
        attempts = json.loads(path.read_text())["attempts"]
        ok = isinstance(attempts, list) and all(
            isinstance(a, dict) and isinstance(a.get("wall_time_s"), (int, float)) and a["wall_time_s"] >= 0
            for a in attempts
        )
    except (OSError, ValueError, KeyError, TypeError):
        ok = False
    if not ok:
        raise CachedResultError(f"training wall-time ledger {path} is refused: it is not a list of attempts")
    return attempts


# ---------------------------------------------------------------------------------------------- provenance
@functools.cache
def _source_commit() -> str:
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=20)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "pa10_gym", "baselines", "agents"],
            cwd=root, capture_output=True, text=True, timeout=20,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return ""
    if head.returncode != 0:
        return ""
    return head.stdout.strip()[:12] + ("+changes" if dirty.stdout.strip() else "")


#: The packages whose versions a trial's provenance records.
PROVENANCE_PACKAGES = ("numpy", "gymnasium", "stable-baselines3", "torch", "ray")


def provenance() -> dict[str, Any]:
    """Where and when a trial ran: host, CPUs, load average, source commit, package versions."""
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "host": platform.node(),
        "machine": f"{platform.machine()}, {platform.system()}, {os.cpu_count()} logical CPUs",
        "load_1min": round(float(load[0]), 2),
        "utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "commit": _source_commit(),
        "versions": package_versions(PROVENANCE_PACKAGES),
    }


# ---------------------------------------------------------------------------------------------- running
def _curve(path: Path) -> dict[str, list[float]]:
    """The :data:`CURVE_COLUMNS` of a run's ``evaluations.csv`` as numbers (those it has)."""
    import csv

    if not path.is_file():
        return {}
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    if not rows:
        return {}
    return {key: [float(row[key]) for row in rows] for key in CURVE_COLUMNS if key in rows[0]}


def _train(trial: Trial, work: Path, log) -> tuple[Path, dict[str, Any]]:
    """Train (or resume, or find finished) the trial's run; the model's path and the training record."""
    name = f"seed-{trial.seed}-{trial.train_key}"
    run = inside(work, "runs", *trial.parts, name)
    ledger = inside(work, "attempts", *trial.parts, f"{name}.json")
    trainer = TRAINERS[trial.trainer]
    total = trainer.total_steps(trial.train_config)
    done = finished_steps(run)
    if done is None or done < total:
        log(f"{trial.label}: training {total} steps with trainer {trial.trainer} in {run}")
        run.mkdir(parents=True, exist_ok=True)
        with WallLedger(ledger):
            trainer.train(trial.train_config, run)
    else:
        log(f"{trial.label}: training found finished in {run}")
    record = json.loads((run / "training.json").read_text())
    attempts = read_ledger(ledger)
    trainer_wall = float(record["wall_time_s"])
    spent = sum(float(a["wall_time_s"]) for a in attempts) if attempts else trainer_wall
    return run / "model.zip", {
        "timesteps": int(record["timesteps"]),
        "wall_time_s": spent,
        "trainer_wall_time_s": trainer_wall,
        "attempts": attempts,
        "curve": _curve(run / "evaluations.csv"),
        "validation": _validation_of(trial).to_dict(),
    }


def _scores(acting: str | dict[str, Any], trial: Trial, sets: tuple[ScoreSet, ...], work: Path, log) -> dict:
    """The stored entries of ``acting`` on ``sets``, each cached under ``work`` as soon as it is scored."""
    out = {}
    for scores in sets:
        cache = inside(work, "scores", trial.policy_key, f"{scores.key}.json")
        entry = None
        if cache.is_file():
            entry = read_result(cache)["entry"]
            check_scores(cache, entry, scores)
        if entry is None:
            entry = score_set(acting, scores, trial.score_batch)
            write_result(cache, {"entry": entry})
            log(f"{trial.label}: scored {len(scores.seeds)} scenarios of {scores.name}")
        out[scores.name] = entry
    return out


def _summary(trial: Trial) -> str:
    """One line on what the trial's policy is (tables of the document)."""
    if trial.agent in AGENTS:
        return AGENTS[trial.agent].summary
    if trial.controller is not None:
        options = {**trial.controller["formulation"], **trial.controller["network"]}
        values = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in options.items())
        return f"{trial.controller['policy']} with tuned options: {values}"
    return ""


def run_trial(trial: Trial, results: Path, work: Path, log=print, context: dict[str, Any] | None = None) -> dict:
    """Train and score ``trial`` unless its result is cached; the result (see the module docstring).

    Args:
        trial: the trial.
        results: the results folder (the result file goes to :func:`result_path`).
        work: the work folder (training runs, wall-time ledgers, cached scores).
        log: where progress lines go.
        context: further provenance to record (e.g. the Ray cluster it ran on).
    """
    cached = load_result(trial, results)
    if cached is not None:
        log(f"{trial.label}: cached in {result_path(trial, results)}")
        return cached
    started = provenance()
    training = None
    acting: str | dict[str, Any] = trial.policy if trial.controller is None else trial.controller
    if trial.kind == "learned":
        model, training = _train(trial, Path(work), log)
        acting = str(model)
    start = time.perf_counter()
    suites = _scores(acting, trial, trial.scores, Path(work), log)
    validation = _scores(acting, trial, trial.validation, Path(work), log) if trial.validation else None
    result = {
        "format": RESULT_FORMAT,
        "key": trial.key,
        "trial": trial.to_dict(),
        "summary": _summary(trial),
        "training": training,
        "score_wall_time_s": time.perf_counter() - start,
        "suites": suites,
        "validation": validation,
        "provenance": {"start": started, "end": provenance(), **(context or {})},
    }
    path = write_result(result_path(trial, results), result)
    log(f"{trial.label}: done, wrote {path}")
    return load_result(trial, results)
