"""Minari datasets of a policy (``pa10-gym dataset``) and the offline agent trained from one (``pa10-gym offline``)."""

from __future__ import annotations

import json
import os
import zipfile

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the ids)
from agents.cli import main
from agents.dataset import DatasetConfig, minari_root, write_dataset
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import run_episode

minari = pytest.importorskip("minari")

ENV = "PA10AvoidRandom-v1"  # the MDP version pa10-gym evaluate's suites score
ID = "pa10/random-dann-v0"


@pytest.fixture(scope="module")
def dann_dataset(tmp_path_factory):
    """Two DANN episodes on the random suite from seed 5, written one episode per chunk (create, then update)."""
    import agents.dataset as module

    root = tmp_path_factory.mktemp("datasets")
    chunk, module._CHUNK_EPISODES = module._CHUNK_EPISODES, 1
    try:
        result = write_dataset(
            DatasetConfig(policy="dann", env_id=ENV, episodes=2, dataset_id=ID, out=str(root), seed=5)
        )
    finally:
        module._CHUNK_EPISODES = chunk
    with minari_root(root):
        dataset = minari.load_dataset(ID)
    return root, result, dataset


def test_the_dataset_holds_the_episodes_the_env_gives_the_policy(dann_dataset):
    _, result, dataset = dann_dataset
    assert (dataset.total_episodes, dataset.total_steps) == (2, result.steps) and result.steps > 0
    assert [m["seed"] for m in dataset.storage.get_episode_metadata([0, 1])] == [5, 6]
    env = gym.make(ENV)
    for seed, episode in zip((5, 6), dataset.iterate_episodes(), strict=True):
        record, _ = run_episode(env, make_policy("dann", env), seed=seed)
        steps = len(record.rewards)
        assert episode.actions.shape == (steps, 7) and episode.observations.shape == (steps + 1, 107)
        np.testing.assert_array_equal(episode.rewards, record.rewards)
        np.testing.assert_array_equal(episode.actions, np.clip(record.actions, -1, 1).astype(np.float32))
        assert bool(episode.terminations[-1]) == record.terminated and bool(episode.truncations[-1]) == record.truncated
        assert not episode.terminations[:-1].any() and not episode.truncations[:-1].any()
        np.testing.assert_array_equal(episode.infos["cost"], record.cost)
        np.testing.assert_array_equal(episode.infos["collision"], record.collision)
        np.testing.assert_array_equal(episode.infos["clearance"], record.clearance)
        np.testing.assert_array_equal(episode.infos["tracking_error"], record.tracking_error)
        np.testing.assert_array_equal(episode.infos["q"], record.q)
        for name, term in record.reward_terms.items():
            np.testing.assert_array_equal(episode.infos[f"reward_{name}"][1:], term)
        # the stored (applied) actions step a fresh env through the same episode
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs, episode.observations[0])
        for k, action in enumerate(episode.actions):
            obs, reward, *_ = env.step(action)
            np.testing.assert_array_equal(obs, episode.observations[k + 1])
            assert reward == episode.rewards[k]
    assert result.mean_return == pytest.approx(float(np.mean([e.rewards.sum() for e in dataset.iterate_episodes()])))


def test_the_env_spec_recreates_the_env(dann_dataset):
    _root, _result, dataset = dann_dataset
    assert dataset.spec.env_spec == gym.spec(ENV)
    env = dataset.recover_environment()
    assert env.spec.id == ENV and env.unwrapped.spec.kwargs == gym.spec(ENV).kwargs
    obs, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, next(dataset.iterate_episodes()).observations[0])
    assert dataset.recover_environment(eval_env=True).spec.id == ENV


def test_an_existing_dataset_is_kept_unless_overwritten_and_bad_settings_are_refused(dann_dataset, tmp_path):
    root, _result, _dataset = dann_dataset
    with pytest.raises(ConfigurationError, match=r"already exists .* pass --overwrite"):
        write_dataset(DatasetConfig(policy="zero", env_id=ENV, episodes=1, dataset_id=ID, out=str(root)))
    for bad, match in (
        ({"dataset_id": "../../escape-v0"}, "dataset_id must be"),
        ({"dataset_id": "no-version"}, "dataset_id must be"),
        ({"dataset_id": "p/short-namespace-v0"}, "dataset_id must be"),
        ({"dataset_id": "dotted.name-v0"}, "dataset_id must be"),
        ({"episodes": 10**6}, r"episodes must be in \[1, 10000\] \(cap\), got 1000000"),
        ({"episodes": 0}, "episodes must be in"),
        ({"env_id": "CartPole-v1"}, "env_id must be one of"),
        ({"policy": "telepathy"}, "policy must be one of"),
        ({"seed": -1}, "seed must be"),
    ):
        settings = {"policy": "zero", "env_id": ENV, "episodes": 1, "dataset_id": "pa10/y-v0", **bad}
        with pytest.raises(ConfigurationError, match=match):
            DatasetConfig(out=str(tmp_path), **settings)
    assert not list(tmp_path.iterdir())


def test_the_command_writes_a_dataset_minari_lists(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "elsewhere"))
    args = ["dataset", "--policy", "zero", "--env", "PA10Avoid-v1", "--episodes", "1", "--dataset-id", "pa10/zero-v1"]
    assert main([*args, "--out", str(tmp_path / "root")]) == 0
    assert "MINARI_DATASETS_PATH=" in capsys.readouterr().out
    assert os.environ["MINARI_DATASETS_PATH"] == str(tmp_path / "elsewhere")  # restored
    with minari_root(tmp_path / "root"):
        assert list(minari.list_local_datasets()) == ["pa10/zero-v1"]
    assert main([*args, "--out", str(tmp_path / "root")]) == 2  # exists: one line, exit 2
    err = capsys.readouterr().err
    assert err.startswith("pa10-gym: error: dataset pa10/zero-v1 already exists") and err.count("\n") == 1
    assert main([*args, "--out", str(tmp_path / "root"), "--overwrite"]) == 0


def test_td3_bc_trains_from_the_dataset_and_evaluate_scores_it(dann_dataset, tmp_path, capsys):
    pytest.importorskip("torchrl")
    from agents.offline.policy import load_offline_policy

    root, _result, dataset = dann_dataset
    out = tmp_path / "td3bc"
    args = ["offline", "--dataset-id", ID, "--datasets", str(root), "--steps", "300", "--batch-size", "64"]
    assert main([*args, "--out", str(out)]) == 0
    record = json.loads((out / "training.json").read_text())
    losses = record["losses"]
    assert record["transitions"] == dataset.total_steps and losses[-1]["step"] == 300
    # the critics fit the TD targets (a few hundred updates are no trained actor: TD3+BC's Q term leads early on)
    assert losses[-1]["critic"] < 0.1 * losses[0]["critic"]
    env = gym.make(ENV)
    policy = load_offline_policy(out / "policy.npz", env)
    episode = next(dataset.iterate_episodes())
    action, _ = policy.predict(episode.observations[:-1])
    assert action.shape == episode.actions.shape and action.dtype == np.float32 and np.all(np.abs(action) <= 1)
    batched, single = policy.predict(episode.observations[:3])[0], policy.predict(episode.observations[1])[0]
    np.testing.assert_allclose(batched[1], single, rtol=1e-6)
    ev = tmp_path / "ev"
    assert main(["evaluate", "--policy", str(out / "policy.npz"), "--suite", "random-v1", "--episodes", "1",
                 "--out", str(ev)]) == 0  # fmt: skip
    summary = json.loads((ev / "summary.json").read_text())
    assert summary["episodes"] == 1 and np.isfinite(summary["summary"]["episode_return"]["mean"])


def _agent_file(tmp_path, **changes):
    """A small valid offline agent file, with entries replaced or added by ``changes``."""
    from agents.offline.policy import save_offline_policy

    path = tmp_path / "agent.npz"
    rng = np.random.default_rng(0)
    weights = [rng.normal(size=(8, 107)).astype(np.float32), rng.normal(size=(7, 8)).astype(np.float32)]
    biases = [np.zeros(8, np.float32), np.zeros(7, np.float32)]
    meta = {"env_id": ENV, "observation_size": 107, "action_size": 7, "layers": 2}
    save_offline_policy(path, weights, biases, np.zeros(107), np.ones(107), meta)
    if changes:
        with np.load(path) as data:
            entries = {k: data[k] for k in data.files}
        entries.update(changes)
        np.savez(path, **entries)
    return path


def test_offline_agent_files_are_read_as_untrusted_data(tmp_path):
    from agents.offline.policy import MAX_LAYERS, load_offline_policy

    env = gym.make(ENV)
    policy = load_offline_policy(_agent_file(tmp_path), env)
    assert policy.predict(env.reset(seed=0)[0])[0].shape == (7,)
    with pytest.raises(ConfigurationError, match=r"trained on PA10AvoidRandom-v1 \(MDP version v1\); the env is"):
        load_offline_policy(_agent_file(tmp_path), gym.make("PA10AvoidRandom-v2"))
    bad = {
        "weight_1": (np.zeros((6, 8), np.float32), r"entry 'weight_1' must be float32 of shape \(7, 8\)"),
        "bias_0": (np.zeros(8, np.float64), r"entry 'bias_0' must be float32"),
        "obs_scale": (np.zeros(107, np.float32), r"'obs_scale' must be > 0"),
        "obs_mean": (np.full(107, np.nan, np.float32), r"'obs_mean' holds non-finite values"),
        "meta": (np.frombuffer(b'{"format": "x"}', np.uint8), r"must name format"),
        "weight_0": (np.array([object()], dtype=object), r"not a plain array"),
        "extra": (np.zeros(1), r"must hold exactly"),
    }
    for name, (value, match) in bad.items():
        with pytest.raises(ConfigurationError, match=match):
            load_offline_policy(_agent_file(tmp_path, **{name: value}), env)
    many = {f"weight_{i}": np.zeros((1, 1), np.float32) for i in range(MAX_LAYERS + 1)}
    with pytest.raises(ConfigurationError, match=rf"1 to {MAX_LAYERS} layers \(cap\), got {MAX_LAYERS + 1}"):
        load_offline_policy(_agent_file(tmp_path, **many), env)
    big = tmp_path / "big.npz"  # an entry declaring more than its cap is refused from the listing
    with zipfile.ZipFile(big, "w") as archive:
        archive.writestr("meta.npy", b"")
        archive.writestr("weight_0.npy", b"\0" * (1 << 20))
    with pytest.raises(ConfigurationError, match=r"offline agent .* (must hold|decompresses)"):
        load_offline_policy(big, env)
    with pytest.raises(ConfigurationError, match="does not exist"):
        load_offline_policy(tmp_path / "none.npz", env)
