"""Learned policies: the slot-scoring network, a short MaskablePPO run, the shipped model."""

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("sb3_contrib")

from acslam_gym.agents.baselines import RandomFrontierPolicy  # noqa: E402
from acslam_gym.agents.ppo import (  # noqa: E402
    SHIPPED_FRONTIER_MODEL,
    FrontierSlotExtractor,
    MaskablePPOFrontierPolicy,
    SlotScoringPolicy,
    load_shipped_frontier_policy,
)
from sb3_contrib import MaskablePPO  # noqa: E402
from stable_baselines3.common.monitor import Monitor  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv  # noqa: E402

import acslam_gym  # noqa: E402,F401

ID = "ACSLAMFrontierChoice-v0"


def _episode(policy, map_name, seed, **kw):
    env = gym.make(ID, map=map_name, record_trace=True, **kw)
    obs, info = env.reset(seed=seed)
    policy.reset()
    cov = list(info["trace"]["coverage"])
    ret = 0.0
    while True:
        obs, r, term, trunc, info = env.step(policy.predict(obs, deterministic=True)[0])
        cov += list(info["trace"]["coverage"])
        ret += r
        if term or trunc:
            break
    env.close()
    cov = np.asarray(cov)
    reached = np.flatnonzero(cov >= 0.9)
    return {"return": ret, "steps_to_90": int(reached[0]) if reached.size else len(cov),
            "coverage": float(cov[-1]), "path": info["path_length"]}


def test_masked_slots_do_not_change_the_valid_scores_or_the_value_features():
    torch.set_num_threads(1)
    env = gym.make(ID, map="small_room")
    ext = FrontierSlotExtractor(env.observation_space)
    obs, _ = env.reset(seed=0)
    k = env.unwrapped.n_slots
    n = int(obs["frontier_mask"].sum())
    assert 0 < n < k
    batch = {key: torch.as_tensor(v[None], dtype=torch.float32) for key, v in obs.items()}
    noisy = dict(batch)
    noisy["frontiers"] = batch["frontiers"].clone()
    noisy["frontiers"][:, n:] = torch.rand(1, k - n, batch["frontiers"].shape[2])
    with torch.no_grad():
        a, b = ext(batch), ext(noisy)
    torch.testing.assert_close(a[:, :n], b[:, :n])
    torch.testing.assert_close(a[:, k:], b[:, k:])
    assert a.shape == (1, ext.features_dim)
    env.close()


def test_short_maskable_ppo_run_saves_a_model_that_loads_and_predicts(tmp_path):
    torch.set_num_threads(1)
    venv = DummyVecEnv([lambda: Monitor(gym.make(ID, map="small_room"))])
    venv.seed(0)
    model = MaskablePPO(SlotScoringPolicy, venv, n_steps=32, batch_size=32, n_epochs=2, seed=0,
                        device="cpu")
    model.learn(total_timesteps=64)
    path = tmp_path / "m.zip"
    model.save(path)
    venv.close()
    policy = MaskablePPOFrontierPolicy(path)
    env = gym.make(ID, map="small_room")
    obs, _ = env.reset(seed=1)
    for _ in range(5):
        a = policy.act(obs)
        assert a.shape == () and obs["frontier_mask"][int(a)] == 1
        obs, _r, term, trunc, _i = env.step(a)
        if term or trunc:
            break
    env.close()
    with pytest.raises(ValueError, match="does not exist"):
        MaskablePPOFrontierPolicy(tmp_path / "missing.zip")


@pytest.mark.slow
@pytest.mark.skipif(not SHIPPED_FRONTIER_MODEL.exists(), reason="no shipped model")
def test_shipped_model_loads_and_beats_random_frontier_on_a_fixed_map():
    torch.set_num_threads(1)
    learned = load_shipped_frontier_policy()
    assert SHIPPED_FRONTIER_MODEL.stat().st_size < 400_000
    seeds = (0, 1)
    # the paper's 5 m Case I room: small, but with enough frontiers for the choice to matter
    mine = [_episode(learned, "case1", s, max_control_steps=1500) for s in seeds]
    rand = [_episode(RandomFrontierPolicy(seed=s), "case1", s, max_control_steps=1500)
            for s in seeds]
    assert sum(m["return"] for m in mine) > sum(r["return"] for r in rand)
    assert sum(m["steps_to_90"] for m in mine) < sum(r["steps_to_90"] for r in rand)


def test_the_shipped_frontier_model_loads_from_any_directory(tmp_path):
    # its pickled classes must name acslam_gym's modules, not a repo folder on sys.path
    import subprocess
    import sys

    code = ("from acslam_gym.agents.ppo import SHIPPED_FRONTIER_MODEL, "
            "MaskablePPOFrontierPolicy\n"
            "p = MaskablePPOFrontierPolicy(SHIPPED_FRONTIER_MODEL)\n"
            "print(type(p.model.policy).__module__, type(p.model.action_space).__module__)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["acslam_gym.agents.ppo", "acslam_gym.envs.frontier_choice"]
