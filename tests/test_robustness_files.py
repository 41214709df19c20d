"""Untrusted model and configuration files, atomic outputs, and the command line's user errors.

Every case of the list in ``docs/robustness.md`` (section "Untrusted files and lost results")
is reproduced here: model files are read as data only, with caps that the errors name; outputs
are written under temporary names and a manifest is written last; run folders are not
overwritten; user errors are one line on stderr with exit status 2.
"""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the env ids)
from agents.cli import main
from agents.config import MAX_LAYER_WIDTH, MAX_TORCH_THREADS, TrainConfig
from agents.models.archive import MAX_DATA_BYTES, ModelLoadError, load_model
from agents.models.policy import load_policy
from agents.training.loop import train
from baselines.policy import CONTROLLER_NAMES, make_policy
from baselines.results import SolveStatus
from pa10_gym.errors import ConfigurationError
from pa10_gym.files import (
    OutputError,
    atomic_write,
    check_output_folder,
    read_manifest,
    write_json,
    write_manifest,
)

ROOT = Path(__file__).resolve().parents[1]


def _config(tmp_path: Path, algo: str = "ppo", name: str | None = None, **changes) -> TrainConfig:
    hyper = {"n_steps": 32, "batch_size": 64, "n_epochs": 1} if algo == "ppo" else {"learning_starts": 32}
    values = {
        "algo": algo,
        "total_steps": 64,
        "n_envs": 2,
        "out": str(tmp_path / (name or algo)),
        "net_arch": (8,),
        "eval_every": 0,
        "eval_episodes": 1,
        "checkpoint_every": 0,
        "progress_bar": False,
        "hyperparameters": hyper,
    }
    return TrainConfig(**{**values, **changes})


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> dict[str, TrainConfig]:
    """Two tiny finished runs, PPO and SAC."""
    root = tmp_path_factory.mktemp("runs")
    configs = {algo: _config(root, algo) for algo in ("ppo", "sac")}
    for config in configs.values():
        train(config)
    return configs


def _tampered(source: Path, target: Path, change_data=None, extra: dict[str, bytes] | None = None) -> Path:
    """A copy of the model zip ``source`` with its ``data`` changed by ``change_data`` and entries added or replaced."""
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.namelist():
            if item in (extra or {}):
                continue
            payload = src.read(item)
            if item == "data" and change_data is not None:
                payload = change_data(payload)
            dst.writestr(item, payload)
        for name, payload in (extra or {}).items():
            dst.writestr(name, payload)
    return target


def _with(key: str, value):
    def change(payload: bytes) -> bytes:
        data = json.loads(payload)
        data[key] = value
        return json.dumps(data).encode()

    return change


# ---------------------------------------------------------------------------------------------
# 1. Nothing from a model file reaches gym.make or an import
def test_an_env_entry_in_a_model_file_is_refused_and_imports_nothing(trained, tmp_path):
    config = trained["ppo"]
    folder = tmp_path / "shipped"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps(config.to_dict()))
    marker = tmp_path / "imported"
    (folder / "evilmod.py").write_text(f"open({str(marker)!r}, 'w').close()\n")
    model = _tampered(Path(config.out) / "model.zip", folder / "model.zip", _with("env", "evilmod:Foo-v0"))
    (folder / "model.obs_norm.npz").write_bytes((Path(config.out) / "model.obs_norm.npz").read_bytes())
    with pytest.raises(ModelLoadError, match=r"\['env'\]"):
        load_model(model, config)
    # from the model's folder, as the issue did it: the module beside the model is not imported
    done = subprocess.run(
        [sys.executable, "-m", "agents.cli", "evaluate", "--policy", "model.zip", "--episodes", "1",
         "--out", str(tmp_path / "eval")],
        cwd=folder, capture_output=True, text=True, timeout=120, env={"PYTHONPATH": str(ROOT), "PATH": ""},
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().count("\n") == 0 and done.stderr.startswith("pa10-gym: error: ")
    assert "['env']" in done.stderr
    assert not marker.exists()


@pytest.mark.parametrize(
    ("change", "extra", "message"),
    [
        (_with("surprise", {":type:": "<class 'object'>", ":serialized:": "gAROLg=="}), None, r"\['surprise'\]"),
        (None, {"evil.pkl": b"\x80\x04N."}, r"entries \['evil.pkl'\] that are not among"),
        (_with("num_timesteps", "many"), None, r"num_timesteps.*must be an integer"),
        (_with("num_timesteps", -5), None, r"num_timesteps.*must be an integer"),
        (_with("_current_progress_remaining", float("nan")), None, "must be a finite number"),
        (lambda payload: b"\xff\xfe" + payload, None, "must be UTF-8 JSON"),
        (lambda payload: b"[1, 2]", None, "must be a JSON object, got list"),
        (lambda payload: b"{not json", None, "must be UTF-8 JSON"),
        (_with("learning_rate", 0.5), None, "learning_rate is 0.5 in the file"),
    ],
)
def test_malformed_or_foreign_model_data_is_refused_with_the_reason(trained, tmp_path, change, extra, message):
    config = trained["ppo"]
    model = _tampered(Path(config.out) / "model.zip", tmp_path / "model.zip", change, extra)
    with pytest.raises(ModelLoadError, match=message):
        load_model(model, config)


def test_a_model_of_another_algorithm_is_named_as_such(trained):
    sac, ppo = trained["sac"], trained["ppo"]
    with pytest.raises(ModelLoadError, match="is a sac model, but its configuration says algo='ppo'"):
        load_model(Path(sac.out) / "model.zip", ppo)


def test_a_model_with_other_layer_sizes_than_its_configuration_is_refused(trained, tmp_path):
    config = trained["ppo"]
    wider = config.with_overrides(net_arch=(32,))
    with pytest.raises(ModelLoadError, match="policy_kwargs"):
        load_model(Path(config.out) / "model.zip", wider)
    # the same tensors, the sizes in data forged to match: the weights themselves do not fit
    forged = _tampered(
        Path(config.out) / "model.zip",
        tmp_path / "forged.zip",
        _with("policy_kwargs", {"net_arch": {"pi": [32], "vf": [32]}, "log_std_init": 0.0}),
    )
    with pytest.raises(ModelLoadError, match="does not fit its configuration"):
        load_model(forged, wider)


# ---------------------------------------------------------------------------------------------
# 2. Caps on sizes
def test_decompressed_entries_are_capped(trained, tmp_path):
    config = trained["ppo"]
    padded = _tampered(
        Path(config.out) / "model.zip",
        tmp_path / "padded.zip",
        lambda payload: payload[:-1] + b" " * (MAX_DATA_BYTES + 1) + payload[-1:],
    )
    assert padded.stat().st_size < MAX_DATA_BYTES // 100  # a small file that decompresses past the cap
    with pytest.raises(ModelLoadError, match=f"over the cap of {MAX_DATA_BYTES}"):
        load_model(padded, config)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"net_arch": [200_000, 200_000]}, f"at most {MAX_LAYER_WIDTH} wide \\(cap\\)"),
        ({"net_arch": [4096, 4096, 4096]}, r"at most 10000000 weights \(cap\)"),
        ({"torch_threads": 100_000}, f"torch_threads must be at most {MAX_TORCH_THREADS} \\(cap\\)"),
        ({"n_envs": 10**6}, r"n_envs must be at most 1024 \(cap\)"),
        ({"algo": "sac", "hyperparameters": {"buffer_size": 10**12}}, r"buffer_size.*at most 10000000 \(cap\)"),
    ],
)
def test_configuration_sizes_are_capped_and_the_error_names_the_cap(tmp_path, changes, message):
    data = {**TrainConfig().to_dict(), "net_arch": None, "n_envs": None, **changes}
    path = tmp_path / "config.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigurationError, match=message):
        TrainConfig.load(path)


def test_torch_threads_from_a_downloaded_configuration_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "config.json"
    path.write_text(json.dumps({**_config(tmp_path).to_dict(), "torch_threads": 100_000}))
    assert main(["train", "--config", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == f"pa10-gym: error: torch_threads must be at most {MAX_TORCH_THREADS} (cap), got 100000\n"
    assert main(["train", "--torch-threads", "100000", "--out", str(tmp_path / "x")]) == 2


# ---------------------------------------------------------------------------------------------
# 4. Run folders are never overwritten
def test_train_refuses_a_non_empty_folder_unless_resume_or_overwrite(tmp_path):
    config = _config(tmp_path, name="run")
    train(config)
    before = (Path(config.out) / "model.zip").read_bytes()
    with pytest.raises(OutputError, match="is not empty"):
        train(config)
    assert (Path(config.out) / "model.zip").read_bytes() == before
    result = train(config.with_overrides(seed=1), overwrite=True)
    assert result.timesteps == 64 and TrainConfig.load(Path(config.out) / "config.json").seed == 1
    assert read_manifest(config.out)["status"] == "complete"
    foreign = tmp_path / "notes"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("keep me")
    with pytest.raises(OutputError, match="not a run's"):
        train(config.with_overrides(out=str(foreign)), overwrite=True)
    assert (foreign / "thesis.tex").read_text() == "keep me"


def test_a_config_file_pointing_at_an_unrelated_folder_changes_nothing_there(tmp_path, capsys):
    unrelated = tmp_path / "unrelated"
    unrelated.mkdir()
    (unrelated / "config.json").write_text('{"mine": true}')
    (unrelated / "evaluations.csv").write_text("precious\n")
    path = tmp_path / "downloaded.json"
    path.write_text(json.dumps(_config(tmp_path, out=str(unrelated)).to_dict()))
    for extra in ([], ["--resume"]):
        assert main(["train", "--config", str(path), *extra]) == 2
        assert capsys.readouterr().err.startswith("pa10-gym: error: ")
    assert (unrelated / "config.json").read_text() == '{"mine": true}'
    assert (unrelated / "evaluations.csv").read_text() == "precious\n"
    assert sorted(p.name for p in unrelated.iterdir()) == ["config.json", "evaluations.csv"]


@pytest.mark.parametrize("syntax", ["json", "toml"])
def test_every_configuration_file_is_read_by_one_reader_that_names_the_file(tmp_path, syntax):
    """Train configurations, controller configurations and study files: the same three outcomes."""
    from pa10_gym.files import read_config_file

    good = tmp_path / f"good.{syntax}"
    good.write_text('{"a": 1}' if syntax == "json" else "a = 1\n")
    assert read_config_file(good, "test file", syntax) == {"a": 1}
    missing = tmp_path / "missing"
    with pytest.raises(ConfigurationError, match=f"^test file {missing} does not exist$"):
        read_config_file(missing, "test file", syntax)
    for content in (b"{a = = ", b"\xff\xfe"):  # malformed, not UTF-8
        bad = tmp_path / "bad"
        bad.write_bytes(content)
        with pytest.raises(ConfigurationError, match=f"^test file {bad} must hold valid {syntax.upper()}: "):
            read_config_file(bad, "test file", syntax)
    with pytest.raises(ConfigurationError, match="syntax must be 'json' or 'toml', got 'yaml'"):
        read_config_file(good, "test file", "yaml")


def test_the_default_checkpoint_interval_is_a_tenth_of_the_run():
    assert TrainConfig(total_steps=6_000).checkpoint_every == 600
    assert TrainConfig(total_steps=5).checkpoint_every == 1
    assert TrainConfig(total_steps=6_000, checkpoint_every=0).checkpoint_every == 0


# ---------------------------------------------------------------------------------------------
# 5. Atomic outputs and manifests
class _Died(Exception):
    pass


def test_an_interrupted_write_leaves_the_old_file_and_no_partial_file(tmp_path):
    path = tmp_path / "trajectories_eq4.npz"
    path.write_bytes(b"old complete file")

    def dies_half_way(tmp: Path) -> None:
        tmp.write_bytes(b"half")
        raise _Died

    with pytest.raises(_Died):
        atomic_write(path, dies_half_way)
    assert path.read_bytes() == b"old complete file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectories_eq4.npz"]


def test_the_manifest_lists_every_file_with_size_and_hash(tmp_path):
    import hashlib

    write_json(tmp_path / "metrics.json", {"x": float("nan"), "y": np.float32(1.5)})
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "a.bin").write_bytes(b"\x00" * 10)
    write_manifest(tmp_path, status="complete", command="pa10-gym test")
    manifest = read_manifest(tmp_path)
    assert manifest["status"] == "complete" and manifest["command"] == "pa10-gym test"
    assert {"python", "numpy", "gymnasium"} <= set(manifest["versions"])
    entries = {e["path"]: e for e in manifest["files"]}
    assert sorted(entries) == ["metrics.json", "sub/a.bin"]
    for name, entry in entries.items():
        payload = (tmp_path / name).read_bytes()
        assert entry["bytes"] == len(payload) and entry["sha256"] == hashlib.sha256(payload).hexdigest()
    assert json.loads((tmp_path / "metrics.json").read_text()) == {"x": "nan", "y": 1.5}


def test_a_killed_command_leaves_a_running_manifest_not_an_old_complete_one(tmp_path, monkeypatch):
    out = tmp_path / "reproduction"
    out.mkdir()
    (out / "metrics.json").write_text("{}")
    write_manifest(out, status="complete")

    def killed(*args, **kwargs):
        raise _Died

    import baselines.reproduction.experiments

    monkeypatch.setattr(baselines.reproduction.experiments, "run_reproduction", killed)
    with pytest.raises(_Died):
        main(["--debug", "reproduce", "--out", str(out)])
    assert read_manifest(out)["status"] == "running"


@pytest.mark.parametrize("command", ["evaluate", "reproduce", "rollout"])
def test_destinations_are_checked_before_anything_is_computed(tmp_path, monkeypatch, capsys, command):
    import agents.evaluation
    import baselines.reproduction.experiments

    def computed(*args, **kwargs):
        raise AssertionError("computed before checking the destination")

    monkeypatch.setattr(agents.evaluation, "evaluate_policy", computed)
    monkeypatch.setattr(baselines.reproduction.experiments, "run_reproduction", computed)
    monkeypatch.setattr(gym, "make", computed)
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    argv = {
        "evaluate": ["evaluate", "--policy", "qp", "--out", str(blocker)],
        "reproduce": ["reproduce", "--out", str(tmp_path / "ok"), "--docs", str(blocker)],
        "rollout": ["rollout", "--out", str(blocker / "sub")],
    }[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pa10-gym: error: ") and err.count("\n") == 1 and str(blocker) in err
    assert check_output_folder(tmp_path / "new" / "folder").is_dir()


# ---------------------------------------------------------------------------------------------
# 8. One line per user error, exit status 2; --debug shows the traceback
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["rollout", "--max-steps", "0"], "argument --max-steps: must be an integer >= 1, got 0"),
        (["rollout", "--seed", "-1", "--max-steps", "1"], "Seed must be greater or equal to zero"),
        (["evaluate", "--policy", "nope"], "argument --policy: policy must be one of"),
        (["evaluate", "--policy", "missing.zip", "--episodes", "1"], "model file missing.zip does not exist"),
        (["evaluate", "--policy", "qp", "--episodes", "0"], "argument --episodes: must be an integer >= 1"),
        (["train", "--config", "nowhere.json"], "configuration file nowhere.json does not exist"),
        (["train", "--algo", "dqn"], "argument --algo: invalid choice"),
        (["train", "--resume", "--overwrite"], "--resume and --overwrite exclude each other"),
    ],
)
def test_user_errors_are_one_line_with_exit_status_2(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    try:
        code = main(argv)
    except SystemExit as error:  # argparse's own usage errors
        code = error.code
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith("pa10-gym: error: ") and err.count("\n") == 1, err
    assert message in err


def test_debug_shows_the_traceback(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigurationError, match="does not exist"):
        main(["train", "--config", "nowhere.json", "--debug"])
    done = subprocess.run(
        [sys.executable, "-m", "agents.cli", "--debug", "train", "--config", "nowhere.json"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120, env={"PYTHONPATH": str(ROOT), "PATH": ""},
    )  # fmt: skip
    assert done.returncode == 1 and "Traceback" in done.stderr


def test_a_missing_model_file_is_a_model_load_error():
    with pytest.raises(ModelLoadError, match="does not exist"):
        load_policy("missing.zip", gym.make("PA10Avoid-v1"))


# ---------------------------------------------------------------------------------------------
# 7. Controllers report non-finite input as FAILED, never SOLVED
def _corrupt(obs: np.ndarray, env, field: str, value: float) -> np.ndarray:
    layout = env.unwrapped.layout
    fields = layout.decode(obs)
    bad = obs.copy()
    probe = np.arange(obs.size, dtype=float)
    index = int(np.ravel(getattr(layout.decode(probe), field))[0])
    assert np.ravel(getattr(fields, field))[0] == obs[index]
    bad[index] = value
    return bad


@pytest.mark.parametrize("name", CONTROLLER_NAMES)
@np.errstate(all="ignore")  # numpy's warnings about the NaN arithmetic are expected here
def test_every_controller_reports_non_finite_input_as_failed(name):
    env = gym.make("PA10Avoid-v1")
    obs, _ = env.reset(seed=0)
    cases = [np.full_like(obs, np.nan)]
    cases += [_corrupt(obs, env, f, v) for f in ("q", "target_position", "obstacle_position") for v in (np.nan, np.inf)]
    for bad in cases:
        policy = make_policy(name, env)
        action, _ = policy.predict(bad)
        assert np.all(action == 0.0)
        assert policy.last_result.status == SolveStatus.FAILED
        both, _ = make_policy(name, env).predict(np.stack([obs, bad]))  # a batch: only the bad row fails
        statuses = make_policy(name, env)
        statuses.predict(np.stack([obs, bad]))
        assert statuses.last_result.status[1] == SolveStatus.FAILED
        assert statuses.last_result.status[0] != SolveStatus.FAILED
        assert np.all(both[1] == 0.0) and np.all(np.isfinite(both))


# ---------------------------------------------------------------------------------------------
# Seeds and reset masks of the vector env
def test_non_integer_seeds_and_an_empty_reset_mask_name_the_parameter():
    single = gym.make("PA10Avoid-v1")
    with pytest.raises(gym.error.Error, match="Seed must be a python integer"):
        single.reset(seed=1.5)
    vector = gym.make_vec("PA10Avoid-v1", num_envs=2, vectorization_mode="vector_entry_point")
    for seed in (1.5, True, "3"):
        with pytest.raises(ConfigurationError, match=r"seed must be None, an int or a list of 2 seeds, got"):
            vector.reset(seed=seed)
    vector.reset(seed=0)
    with pytest.raises(ConfigurationError, match=r"options\['reset_mask'\] must select at least one env"):
        vector.reset(options={"reset_mask": np.zeros(2, dtype=bool)})


def test_observation_statistics_are_capped_and_checked_against_the_observation(trained, tmp_path):
    from agents.models.archive import MAX_STATS_BYTES
    from agents.models.normalizer import ObservationNormalizer

    config = trained["ppo"]
    huge = tmp_path / "huge.obs_norm.npz"
    zeros = np.zeros(MAX_STATS_BYTES // 8 + 1)
    np.savez_compressed(huge, mean=zeros, var=zeros, count=1.0, clip=10.0, epsilon=1e-8)
    assert huge.stat().st_size < MAX_STATS_BYTES // 10
    with pytest.raises(ModelLoadError, match=f"over the cap of {MAX_STATS_BYTES} bytes"):
        ObservationNormalizer.load(huge)
    extra = tmp_path / "extra.obs_norm.npz"
    np.savez(extra, mean=np.zeros(3), var=np.ones(3), count=1.0, clip=10.0, epsilon=1e-8, more=np.ones(1))
    with pytest.raises(ModelLoadError, match="must hold exactly"):
        ObservationNormalizer.load(extra)
    folder = tmp_path / "short-stats"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps(config.to_dict()))
    (folder / "model.zip").write_bytes((Path(config.out) / "model.zip").read_bytes())
    ObservationNormalizer(np.zeros(3), np.ones(3), 1.0).save(folder / "model.obs_norm.npz")
    with pytest.raises(ModelLoadError, match=r"must have shape \(\d+,\), got \(3,\)"):
        load_policy(folder / "model.zip", gym.make(config.env_id))


def _torch_bytes(value) -> bytes:
    import io

    import torch

    buffer = io.BytesIO()
    torch.save(value, buffer)
    return buffer.getvalue()


class _Boom:
    def __reduce__(self):
        return (print, ("unpickled",))


def test_tensor_entries_hold_only_allowed_tensors(trained, tmp_path, capsys):
    import torch

    config = trained["ppo"]
    source = Path(config.out) / "model.zip"
    cases = {
        "retarget": ({"policy.action_net.weight": torch.zeros(1)}, "must hold only \\[\\]"),
        "pickle": ({"x": _Boom()}, "'pytorch_variables.pth' is not a plain tensor file"),
    }
    for name, (variables, message) in cases.items():
        model = _tampered(source, tmp_path / f"{name}.zip", extra={"pytorch_variables.pth": _torch_bytes(variables)})
        with pytest.raises(ModelLoadError, match=message):
            load_model(model, config)
    model = _tampered(source, tmp_path / "policy.zip", extra={"policy.pth": _torch_bytes({"w": _Boom()})})
    with pytest.raises(ModelLoadError, match=r"'policy\.pth' is not a plain tensor file"):
        load_model(model, config)
    assert "unpickled" not in capsys.readouterr().out
