"""Every simulated env id runs in Gymnasium's AsyncVectorEnv and SB3's SubprocVecEnv (spawn)."""

import gymnasium as gym
import numpy as np
import pytest

import acslam_gym

SIM_IDS = [i for i in acslam_gym.ENV_IDS if "Real" not in i]
N_ENVS = 2


def _actions(env_id, obs, action_space, n):
    """Valid batched actions: the first valid slot for frontier choice, samples otherwise."""
    if "frontier_mask" in obs:
        return np.argmax(np.asarray(obs["frontier_mask"]), axis=1)
    action_space.seed(0)
    return np.stack([action_space.sample() for _ in range(n)])


@pytest.mark.parametrize("env_id", SIM_IDS)
def test_gymnasium_async_vector_env_with_spawn(env_id):
    envs = gym.make_vec(env_id, num_envs=N_ENVS, vectorization_mode="async",
                        vector_kwargs={"context": "spawn"})
    try:
        obs, info = envs.reset(seed=[1, 2])
        for _ in range(2):
            actions = _actions(env_id, obs, envs.single_action_space, N_ENVS)
            obs, reward, term, trunc, info = envs.step(actions)
            assert reward.shape == (N_ENVS,) and np.all(np.isfinite(reward))
        assert envs.single_observation_space.contains({k: v[0] for k, v in obs.items()})
        if "action_mask" in info:
            assert np.array_equal(info["action_mask"], obs["frontier_mask"])
    finally:
        envs.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", SIM_IDS)
def test_sb3_subproc_vec_env_with_spawn(env_id):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # a spawned worker starts a fresh interpreter: the module-prefixed id imports
    # acslam_gym (and so registers the ids) there
    # two workers for the masked env (masks gathered across processes), one for the others
    n = N_ENVS if "FrontierChoice" in env_id else 1
    venv = make_vec_env(f"acslam_gym:{env_id}", n_envs=n, seed=0, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": "spawn"})
    try:
        obs = venv.reset()
        if "frontier_mask" in obs:
            from sb3_contrib.common.maskable.utils import get_action_masks

            masks = get_action_masks(venv)  # MaskablePPO's lookup of action_masks()
            assert masks.shape == obs["frontier_mask"].shape
            assert np.array_equal(masks, obs["frontier_mask"].astype(bool))
        for _ in range(2):
            actions = _actions(env_id, obs, venv.action_space, n)
            obs, reward, done, infos = venv.step(actions)
            assert reward.shape == (n,) and len(infos) == n
    finally:
        venv.close()
