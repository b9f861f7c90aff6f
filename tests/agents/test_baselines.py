"""Scripted frontier-choice baselines: nearest, seeded random, greedy gain per distance."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.baselines import (
    BASELINES,
    GreedyGainPolicy,
    NearestFrontierPolicy,
    RandomFrontierPolicy,
    make_baseline,
)
from acslam_gym.envs.frontier_choice import FRONTIER_FEATURES

import acslam_gym  # noqa: F401

K, F = 4, len(FRONTIER_FEATURES)
DIST, GAIN = FRONTIER_FEATURES.index("distance"), FRONTIER_FEATURES.index("gain")
PATH = FRONTIER_FEATURES.index("path_distance")


def _obs(mask, dist=None, gain=None):
    feats = np.zeros((K, F), dtype=np.float32)
    if dist is not None:
        feats[:, DIST] = dist
        feats[:, PATH] = dist
    if gain is not None:
        feats[:, GAIN] = gain
    return {"frontier_mask": np.asarray(mask, dtype=np.int8), "frontiers": feats}


def test_nearest_is_the_first_valid_slot_single_and_batched():
    p = NearestFrontierPolicy()
    assert int(p.act(_obs([1, 1, 0, 0]))) == 0
    batch = {"frontier_mask": np.array([[1, 1, 0, 0], [0, 1, 1, 0]], dtype=np.int8),
             "frontiers": np.zeros((2, K, F), dtype=np.float32)}
    action, state = p.predict(batch, state="s")
    assert action.tolist() == [0, 1] and state == "s"


def test_random_is_seeded_and_valid():
    obs = _obs([1, 0, 1, 1])
    a = [int(RandomFrontierPolicy(seed=7).act(obs)) for _ in range(3)]
    assert len(set(a)) == 1  # same seed, same first draw
    p = RandomFrontierPolicy(seed=0)
    draws = [int(p.act(obs)) for _ in range(200)]
    assert set(draws) == {0, 2, 3}
    p.reset(seed=0)
    assert [int(p.act(obs)) for _ in range(200)] == draws


def test_greedy_gain_maximises_gain_per_distance():
    p = GreedyGainPolicy()
    obs = _obs([1, 1, 1, 0], dist=[0.5, 1.0, 2.0, 0.1], gain=[0.2, 0.5, 0.9, 1.0])
    # utilities 0.4, 0.5, 0.45 (times the disc area); slot 3 is masked
    assert int(p.act(obs)) == 1
    # a frontier next to the robot does not get an infinite utility
    obs = _obs([1, 1, 0, 0], dist=[0.0, 0.3, 0.0, 0.0], gain=[0.05, 0.5, 0.0, 0.0])
    assert int(p.act(obs)) == 1
    with pytest.raises(ValueError, match="min_distance"):
        GreedyGainPolicy(min_distance=0.0)


def test_bad_observations_raise_value_errors():
    for policy in (NearestFrontierPolicy(), RandomFrontierPolicy(), GreedyGainPolicy()):
        with pytest.raises(ValueError, match="all zero"):
            policy.act(_obs([0, 0, 0, 0]))
        with pytest.raises(ValueError, match="frontier_mask"):
            policy.act({"scan": np.zeros(3)})
    with pytest.raises(ValueError, match="unknown baseline"):
        make_baseline("oracle")


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_every_baseline_explores_small_room(name):
    env = gym.make("ACSLAMFrontierChoice-v0", map="small_room")
    obs, info = env.reset(seed=0)
    policy = make_baseline(name)
    policy.reset()
    for _ in range(100):
        obs, _r, term, trunc, info = env.step(policy.predict(obs)[0])
        if term or trunc:
            break
    assert term and info["coverage"] > 0.8
    env.close()


def test_importing_envs_and_baselines_does_not_import_torch():
    code = (
        "import sys, acslam_gym, acslam_gym.envs.frontier_choice, acslam_gym.agents.baselines, "
        "acslam_gym.agents.reactive; "
        "bad = [m for m in ('torch', 'stable_baselines3', 'sb3_contrib') if m in sys.modules]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
