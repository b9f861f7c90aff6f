import gymnasium as gym
import numpy as np
import pytest

import acslam_gym  # noqa: F401
from acslam_gym.maps import get_map


def test_observation_content_and_info():
    env = gym.make("ACSLAMSensors-v0", noise="none")
    obs, info = env.reset(seed=0, options={"start_pose": [2.5, 1.0, np.pi / 2]})
    assert np.allclose(info["true_pose"], [2.5, 1.0, np.pi / 2])
    spec = env.unwrapped.map_spec
    assert obs["landmark_mask"].sum() == len(info["landmark_ids"])
    for (r, _b), lid in zip(info["landmark_obs"], info["landmark_ids"], strict=True):
        assert lid >= 0
        d = spec.landmarks[lid, :2] - info["true_pose"][:2]
        assert abs(r - np.hypot(*d)) < 0.01
    obs, reward, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    # a command takes effect one physics substep (25 ms) later: 0.4 m/s for 75 ms
    assert np.isclose(obs["odometry"][0], 0.03, atol=1e-6)
    obs, reward, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    assert np.isclose(obs["odometry"][0], 0.04, atol=1e-6)  # 0.4 m/s for 0.1 s
    assert reward == pytest.approx(info["new_area_m2"])
    assert 0 < info["coverage"] < 1
    env.close()


def test_collision_penalty_and_counter():
    env = gym.make("ACSLAMSensors-v0", noise="none", collision_penalty=2.0)
    env.reset(seed=0, options={"start_pose": [0.9, 0.9, np.pi]})
    rewards = []
    for _ in range(40):
        _, reward, _, _, info = env.step(np.array([1.0, 0.0]))
        rewards.append(reward)
    assert info["collisions"] == 1 and info["in_contact"]
    assert min(rewards) < -1.0


def test_terminates_at_coverage_threshold():
    env = gym.make("ACSLAMSensors-v0", map="empty_room", coverage_threshold=0.2)
    _, info = env.reset(seed=0)
    term = False
    for _ in range(100):
        _, _, term, _, info = env.step(np.array([0.0, 1.0]))
        if term:
            break
    assert term and info["coverage"] >= 0.2


def test_procedural_maps_per_reset_and_map_seed():
    env = gym.make("ACSLAMSensors-v0", map="procedural")
    env.reset(seed=1)
    a = env.unwrapped.map_spec
    env.reset()
    b = env.unwrapped.map_spec
    env.reset(options={"map_seed": 7})
    c = env.unwrapped.map_spec
    assert not np.array_equal(a.landmarks, b.landmarks)
    assert np.array_equal(c.landmarks, get_map("procedural", seed=7).landmarks)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"noise": "loud"}, "noise"),
        ({"max_landmarks": 0}, "max_landmarks"),
        ({"coverage_threshold": 1.5}, "coverage_threshold"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"map": "atlantis"}, "unknown map"),
    ],
)
def test_constructor_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("ACSLAMSensors-v0", **kwargs)


def test_reset_option_validation():
    env = gym.make("ACSLAMSensors-v0")
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"start": 1})
    with pytest.raises(ValueError, match="map_seed"):
        env.reset(options={"map_seed": 3})
    with pytest.raises(ValueError, match="obstacle"):
        env.reset(options={"start_pose": [1.7, 1.7, 0.0]})
