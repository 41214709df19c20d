"""``agents.methods.imitation``: behaviour cloning and DAgger with the DANN as the expert."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

import pa10_gym  # noqa: F401
from agents.envs.normalization import floored_moments
from agents.methods.imitation import (
    Demonstrations,
    beta_schedule,
    collect,
    fit_bc,
    make_learner,
    make_vector_env,
    train_dagger,
)
from agents.methods.imitation_config import BCConfig, DAggerConfig
from agents.models.normalizer import ObservationNormalizer
from baselines.policy import make_policy
from pa10_gym.errors import ConfigurationError
from pa10_gym.scoring import episode_metrics, run_episode

torch.set_num_threads(1)


def dann(venv):
    return make_policy("dann", venv)


class ResultPolicy:
    """A fitted imitation result as a ``predict``-style policy of one env."""

    def __init__(self, result) -> None:
        self.result = result

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return self.result.act(np.asarray(observation)[None])[0], state


def test_bc_loss_drops_on_dann_data():
    venv = make_vector_env("PA10AvoidRandom-v1", 2)
    data = collect(venv, dann(venv), None, 100, 1.0, np.random.default_rng(0), seeds=[0, 1])
    assert len(data) == 200 and data.expert_acted.all()
    normalizer = ObservationNormalizer(*floored_moments(data.observations), float(len(data)))
    learner = make_learner(venv.single_observation_space, venv.single_action_space, (16,), -2.0, 1e-3, 0)
    obs, act = torch.as_tensor(normalizer(data.observations)), torch.as_tensor(data.actions)

    def nll() -> float:
        with torch.no_grad():
            return float(-learner.evaluate_actions(obs, act)[1].mean())

    def mse() -> float:
        with torch.no_grad():
            return float(((learner.get_distribution(obs).distribution.mean - act) ** 2).mean())

    before, before_mse = nll(), mse()
    losses = fit_bc(learner, data, normalizer, BCConfig(epochs=30, batch_size=64, ent_weight=0.0))
    after = nll()
    assert len(losses) == 30 and losses[-1] < losses[0]
    assert after < before - 0.5
    assert mse() < 0.5 * before_mse
    assert after == pytest.approx(losses[-1], abs=1.0)


class Spy:
    """A learner that stands still and records the observations it is asked about."""

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        self.seen.append(obs.copy())
        return np.zeros((len(obs), 7), dtype=np.float32)


def test_dagger_labels_the_states_the_learner_visited():
    venv = make_vector_env("PA10Avoid-v1", 2, max_episode_steps=12)
    spy = Spy()
    data = collect(venv, dann(venv), spy, steps=30, beta=0.0, rng=np.random.default_rng(0), seeds=[0, 1])
    seen = np.concatenate(spy.seen).reshape(30, 2, -1)
    # Steps 12 and 25 of each env are the autoreset steps (their action is ignored): not stored.
    kept = np.ones((30, 2), dtype=bool)
    kept[[12, 25]] = False
    np.testing.assert_array_equal(data.observations, seen[kept].astype(np.float32))
    assert not data.expert_acted.any()
    layout = venv.unwrapped.layout
    q = layout.decode(data.observations).q
    np.testing.assert_allclose(q, np.broadcast_to(q[0], q.shape))  # the standing learner's states, not the expert's
    # The labels are what a fresh expert says on that sequence of states.
    replay = dann(venv)
    labels = []
    for t in range(30):
        start = np.full(2, t in (0, 13, 26))
        action, _ = replay.predict(seen[t], episode_start=start)
        labels.append(action)
    np.testing.assert_allclose(data.actions, np.array(labels)[kept], atol=1e-6)
    assert np.abs(data.actions).max() > 1e-3


def test_dagger_rounds_aggregate_with_the_beta_schedule():
    result = train_dagger(
        "PA10AvoidRandom-v1",
        dann,
        BCConfig(steps=20, n_envs=2, epochs=1, batch_size=32),
        DAggerConfig(rounds=3, rampdown_rounds=2),
        net_arch=(8,),
    )
    assert result.betas == [1.0, 0.5, 0.0]
    assert len(result.data) == 3 * 40 and len(result.losses) == 3
    assert result.data.expert_acted[:40].all() and not result.data.expert_acted[80:].any()
    assert 0 < result.data.expert_acted[40:80].sum() < 40
    # The statistics are those of all the aggregated data, not only of the expert's round.
    np.testing.assert_allclose(result.normalizer.mean, result.data.observations.astype(np.float64).mean(axis=0))
    assert result.normalizer.count == 120


def test_bc_with_noise_injection_tracks_the_paper_task_like_the_dann():
    """DART-style BC from 8 noisy DANN rollouts of the paper task: sub-millimetre tracking, no collision."""
    bc = BCConfig(steps=1000, n_envs=8, epochs=40, expert_noise=0.05)
    result = train_dagger("PA10Avoid-v1", dann, bc, DAggerConfig(rounds=1), net_arch=(64, 64))  # one round: BC
    env = gym.make("PA10Avoid-v1")
    learned = episode_metrics(run_episode(env, ResultPolicy(result), seed=0)[0])
    expert = episode_metrics(run_episode(env, make_policy("dann", env), seed=0)[0])
    standing = episode_metrics(run_episode(env, ResultPolicy(type("R", (), {"act": lambda s, o: 0 * o[:, :7]})()))[0])
    assert standing.rms_tracking_error > 0.1
    assert learned.rms_tracking_error < 2e-3 and learned.max_tracking_error < 5e-3
    assert not learned.collision and learned.joint_limit_hits == 0
    assert learned.danger_time < expert.danger_time + 0.5


def test_configuration_errors():
    assert beta_schedule(0, 2) == 1.0 and beta_schedule(1, 2) == 0.5 and beta_schedule(5, 2) == 0.0
    with pytest.raises(ConfigurationError, match="epochs"):
        BCConfig(epochs=0)
    with pytest.raises(ConfigurationError, match="expert_noise"):
        BCConfig(expert_noise=-0.1)
    with pytest.raises(ConfigurationError, match="rounds"):
        DAggerConfig(rounds=0)
    venv = make_vector_env("PA10Avoid-v1", 1)
    with pytest.raises(ConfigurationError, match="learner"):
        collect(venv, dann(venv), None, 1, 0.5, np.random.default_rng(0))
    with pytest.raises(ValueError, match="share M"):
        Demonstrations(np.zeros((3, 4)), np.zeros((2, 7)), np.zeros(3, bool))
