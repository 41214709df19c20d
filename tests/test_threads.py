"""The threaded twins of the batched kernels give the serial results, and the thread mode is validated."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import pa10_gym  # noqa: F401  (registers the ids)
from baselines.policy import make_policy
from pa10_gym import threads
from pa10_gym.errors import ConfigurationError

N = threads.MIN_THREADED_BATCH


@pytest.fixture
def restore_mode():
    before = threads.thread_mode()
    yield
    threads.set_thread_mode(before)


def test_the_thread_mode_is_one_of_the_modes(restore_mode):
    assert threads.thread_mode() in threads.THREAD_MODES
    with pytest.raises(ConfigurationError, match="thread mode must be one of"):
        threads.set_thread_mode("many")


@pytest.mark.parametrize("mode", ["threads", "auto"])
@pytest.mark.parametrize("kwargs", [{}, {"action_mode": "ee_velocity", "sensor_noise": 0.01}])
def test_threaded_env_steps_and_dann_equal_the_serial_ones(mode, kwargs, restore_mode):
    envs = [
        gym.make_vec("PA10AvoidMoving-v2", num_envs=N, vectorization_mode="vector_entry_point", **kwargs)
        for _ in range(2)
    ]
    policies = [make_policy("dann", env) for env in envs]
    outputs = [env.reset(seed=7)[0] for env in envs]
    for _ in range(2 * threads.PROBE_CALLS + 4):
        results = []
        for env, policy, obs, run_mode in zip(envs, policies, outputs, (mode, "serial"), strict=True):
            threads.set_thread_mode(run_mode)
            action, _ = policy.predict(obs)
            results.append((action, *env.step(action)))
        (a_t, o_t, r_t, te_t, tr_t, i_t), (a_s, o_s, r_s, te_s, tr_s, i_s) = results
        np.testing.assert_array_equal(a_t, a_s)
        np.testing.assert_array_equal(o_t, o_s)
        np.testing.assert_array_equal(r_t, r_s)
        np.testing.assert_array_equal(te_t | tr_t, te_s | tr_s)
        for key in ("q", "clearance", "cost", "reward_tracking"):
            np.testing.assert_array_equal(i_t[key], i_s[key])
        outputs = [o_t, o_s]
    choice = envs[0].unwrapped._buffers.kernel_choice
    threads.set_thread_mode(mode)
    if mode == "auto":  # both kernels were timed on their own calls and the faster kept
        assert choice.choice in ("serial", "threads")
        assert len(choice.timings["serial"]) == len(choice.timings["threads"]) == threads.PROBE_CALLS
    else:
        assert choice.threads()


def test_small_batches_stay_on_one_thread(restore_mode):
    threads.set_thread_mode("threads")
    vec = gym.make_vec("PA10Avoid-v1", num_envs=N - 1, vectorization_mode="vector_entry_point")
    assert vec.unwrapped._buffers.kernel_choice is None
    assert gym.make("PA10Avoid-v1").unwrapped._buffers.kernel_choice is None
