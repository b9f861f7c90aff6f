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


# ---------------------------------------------------------------- gym.make returns the env
ALL_KW = {"ACSLAMExploreReal-v0": {"emulate": True}}  # nothing connects before reset


@pytest.mark.parametrize("env_id", list(acslam_gym.ENV_IDS))
def test_help_on_what_gym_make_returns_shows_the_ids_card(env_id):
    import pydoc

    env = gym.make(env_id, **ALL_KW.get(env_id, {}))
    text = pydoc.render_doc(env, renderer=pydoc.plaintext)
    title = type(env).__doc__.splitlines()[0]
    assert title.startswith(f"``{env_id}``: ")
    assert title in text and "## Description" in text and "## Arguments" in text
    for wrapper in ("class TimeLimit", "class OrderEnforcing", "class PassiveEnvChecker"):
        assert wrapper not in text
    env.close()


@pytest.mark.parametrize("env_id", list(acslam_gym.ENV_IDS))
def test_step_before_reset_raises_reset_needed(env_id):
    env = gym.make(env_id, **ALL_KW.get(env_id, {}))
    with pytest.raises(gym.error.ResetNeeded, match="reset"):
        env.step(env.action_space.sample())
    env.close()


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_the_env_is_unwrapped_and_its_default_step_limit_is_the_registered_one(env_id):
    env = gym.make(env_id)
    assert env.unwrapped is env
    assert env.max_steps == acslam_gym.ENV_IDS[env_id][1]
    assert env.spec.max_episode_steps is None and not env.spec.order_enforce
    env.close()


@pytest.mark.parametrize("env_id", ["ACSLAMSensors-v0", "ACSLAMExplore-v0"])
def test_the_env_truncates_itself_at_max_steps(env_id):
    env = gym.make(env_id, map="small_room", max_steps=6)
    env.reset(seed=0)
    env.action_space.seed(0)
    flags = [env.step(env.action_space.sample())[3] for _ in range(6)]
    assert flags == [False] * 5 + [True]
    env.reset(seed=1)  # the count starts again
    assert not env.step(env.action_space.sample())[3]
    env.close()
    # no limit at all
    env = gym.make(env_id, map="small_room", max_steps=None)
    env.reset(seed=0)
    assert not any(env.step(np.zeros(2))[3] for _ in range(3))
    env.close()


def test_frontier_choice_truncates_at_max_steps_macro_steps():
    env = gym.make("ACSLAMFrontierChoice-v0", max_steps=2, macro_step_budget=5)
    obs, info = env.reset(seed=0)
    flags = []
    for _ in range(2):
        obs, _r, term, trunc, info = env.step(int(np.argmax(obs["frontier_mask"])))
        assert not term
        flags.append(trunc)
    assert flags == [False, True]
    env.close()


def test_gym_make_max_episode_steps_still_truncates():
    env = gym.make("ACSLAMSensors-v0", map="small_room", max_episode_steps=3)
    assert isinstance(env, gym.wrappers.TimeLimit) and env.spec.max_episode_steps == 3
    env.reset(seed=0)
    assert [env.step(np.zeros(2))[3] for _ in range(3)] == [False, False, True]
    env.close()


@pytest.mark.parametrize("bad", [0, -5, 2.5, True, "10"])
def test_bad_max_steps_is_a_clear_error(bad):
    with pytest.raises((ValueError, TypeError), match="max_steps"):
        gym.make("ACSLAMSensors-v0", max_steps=bad)
