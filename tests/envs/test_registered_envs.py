"""Checks for every registered env id (MiniGrid style)."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import acslam_gym

SIM_IDS = [i for i in acslam_gym.ENV_IDS if "Real" not in i]
FAST_KW = {"ACSLAMFrontierChoice-v0": {}}


def _make(env_id, **kw):
    return gym.make(env_id, **kw)


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_gymnasium_check_env(env_id):
    env = _make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    check_env(env, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_sb3_check_env(env_id):
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = _make(env_id)
    with pytest.warns(UserWarning) if False else _nullcontext():
        sb3_checker.check_env(env, warn=False)
    env.close()


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def _rollout(env_id, seed, n):
    env = _make(env_id)
    obs, info = env.reset(seed=seed)
    env.action_space.seed(seed)
    frames = [(obs, info)]
    for _ in range(n):
        obs, reward, term, trunc, info = env.step(env.action_space.sample())
        frames.append((obs, reward, term, trunc, info))
        if term or trunc:
            obs, info = env.reset()
            frames.append((obs, info))
    env.close()
    return frames


def _equal(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, tuple | list):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
    return a == b or (a != a and b != b)


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_seeded_rollouts_are_bit_identical(env_id):
    n = 500 if "FrontierChoice" not in env_id else 20
    assert _equal(_rollout(env_id, 123, n), _rollout(env_id, 123, n))


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_render_rgb_array_headless(env_id):
    env = _make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 0
    env.close()


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_pickle_and_module_prefixed_id(env_id):
    env = gym.make(f"acslam_gym:{env_id}")
    env.reset(seed=0)
    clone = pickle.loads(pickle.dumps(env.unwrapped.spec))
    assert clone.id == env_id
    env.close()


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_bad_actions_raise_clear_errors(env_id):
    env = _make(env_id)
    env.reset(seed=0)
    if isinstance(env.action_space, gym.spaces.Box):
        with pytest.raises(ValueError, match="finite"):
            env.step(np.array([np.nan, 0.0]))
        with pytest.raises(ValueError, match="shape"):
            env.step(np.zeros(3))
    env.close()


def test_registration_is_idempotent():
    before = set(gym.registry)
    acslam_gym.register_envs()
    acslam_gym.register_envs()
    assert set(gym.registry) == before
