"""ACSLAMExplore-v0 is its own env class (the sensor step and the SLAM layer, composed)."""

from __future__ import annotations

import hashlib
import pydoc
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.envs import ACSLAMExploreEnv, ACSLAMSensorsEnv, SLAMObservation
from gymnasium.utils.env_checker import check_env

import acslam_gym  # noqa: F401
from acslam_gym.sensing import SensorStep


def test_unwrapped_is_the_explore_env_and_help_shows_its_card():
    env = gym.make("ACSLAMExplore-v0")
    base = env.unwrapped
    assert isinstance(base, ACSLAMExploreEnv)
    assert isinstance(base.sensors, ACSLAMSensorsEnv)
    text = pydoc.render_doc(base, renderer=pydoc.plaintext)
    for part in ("## Observation Space", "est_landmarks_mask", "## Arguments",
                 "env.unwrapped.sensors", 'gym.make("ACSLAMSensors-v0")'):
        assert part in text
    # the registered entry point is the class whose card that is
    assert gym.spec("ACSLAMExplore-v0").entry_point.endswith(":ACSLAMExploreEnv")
    env.close()


def test_check_env_on_the_wrapped_and_the_unwrapped_env():
    env = gym.make("ACSLAMExplore-v0", map="small_room")
    check_env(env, skip_render_check=True)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def _rollout(env: gym.Env, seed: int, n: int) -> list:
    obs, info = env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, (n, 2)).astype(np.float32)
    frames = [(obs, info["est_pose"])]
    for a in actions:
        obs, reward, _, _, info = env.step(a)
        frames.append((obs, reward, info["est_pose"], info["true_pose"]))
    return frames


def _digest(frames: list) -> str:
    h = hashlib.sha256()
    for frame in frames:
        for part in frame:
            if isinstance(part, dict):
                for key in sorted(part):
                    h.update(key.encode())
                    h.update(np.ascontiguousarray(part[key]).tobytes())
            else:
                h.update(np.asarray(part, dtype=np.float64).tobytes())
    return h.hexdigest()


def test_same_observations_and_spaces_as_the_wrapper_over_the_sensor_env():
    env = ACSLAMExploreEnv(map="case1")
    wrapped = SLAMObservation(ACSLAMSensorsEnv(map="case1"))
    assert env.observation_space == wrapped.observation_space
    assert env.action_space == wrapped.action_space
    assert _digest(_rollout(env, 3, 120)) == _digest(_rollout(wrapped, 3, 120))
    assert env.slam is not None and env.slam.n_particles >= 1


_CHILD = """
import sys
import gymnasium as gym
import acslam_gym
sys.path.insert(0, {path!r})
from test_explore_env import _digest, _rollout
print(_digest(_rollout(gym.make("ACSLAMExplore-v0", map="case1"), 11, 150)))
"""


def test_seeded_rollouts_are_bit_identical_across_processes():
    here = _digest(_rollout(gym.make("ACSLAMExplore-v0", map="case1"), 11, 150))
    code = _CHILD.format(path=str(__import__("pathlib").Path(__file__).parent))
    out = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True).stdout.strip() for _ in range(2)]
    assert out == [here, here]
    other = _digest(_rollout(gym.make("ACSLAMExplore-v0", map="case1"), 12, 150))
    assert other != here


def test_sensor_step_is_what_the_observation_and_info_show():
    env = gym.make("ACSLAMSensors-v0", map="case1")
    obs, info = env.reset(seed=0)
    for _ in range(30):
        obs, _, _, _, info = env.step(np.array([0.5, 0.4], dtype=np.float32))
    step = env.unwrapped.sensor_step
    assert isinstance(step, SensorStep)
    np.testing.assert_array_equal(obs["scan"], step.scan.astype(np.float32))
    np.testing.assert_array_equal(obs["odometry"], step.odometry.astype(np.float32))
    n = len(step)
    assert obs["landmark_mask"].tolist() == [1] * n + [0] * (16 - n)
    np.testing.assert_array_equal(obs["landmarks"][:n], step.landmarks.astype(np.float32))
    assert info["landmark_obs"] is step.landmarks and info["landmark_ids"] is step.landmark_ids
    np.testing.assert_array_equal(info["true_pose"], step.true_pose)
    # a step owns its arrays: the next step does not overwrite them
    kept = step.scan.copy()
    env.step(np.array([0.5, 0.4], dtype=np.float32))
    np.testing.assert_array_equal(step.scan, kept)


def test_nearest_keeps_the_nearest_observations_and_counts_the_rest():
    step = SensorStep(odometry=np.zeros(3), landmarks=np.array([[0.9, 0.1], [0.3, -0.2],
                                                                [0.5, 0.0]]),
                      landmark_ids=np.array([4, 7, 2]), scan=np.ones(5))
    near = step.nearest(2)
    assert near.landmarks[:, 0].tolist() == [0.3, 0.5] and near.landmark_ids.tolist() == [7, 2]
    assert near.landmarks_dropped == 1 and step.nearest(3) is step


class _NoStepEnv(gym.Env):
    observation_space = ACSLAMSensorsEnv().observation_space
    action_space = ACSLAMSensorsEnv().action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}


def test_slam_layer_needs_a_sensor_step_and_ids_for_known_correspondence():
    with pytest.raises(TypeError, match="sensor_step"):
        SLAMObservation(_NoStepEnv()).reset(seed=0)
    env = SLAMObservation(ACSLAMSensorsEnv(map="case1"), known_correspondence=True)
    env.reset(seed=0)
    base = env.unwrapped
    step = base.sensor_step
    base.step = lambda action: (base.observation_space.sample(), 0.0, False, False, {})
    base.sensor_step = SensorStep(step.odometry, step.landmarks, None, step.scan, None)
    with pytest.raises(ValueError, match="known_correspondence"):
        env.step(np.zeros(2, dtype=np.float32))
