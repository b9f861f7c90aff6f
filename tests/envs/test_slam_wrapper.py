import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.reactive import ReactiveWanderer
from acslam_gym.envs.sensors_env import ACSLAMSensorsEnv
from acslam_gym.envs.slam_wrapper import FILTER_NAMES, SLAMObservation
from gymnasium.utils.env_checker import check_env

import acslam_gym  # noqa: F401


def _drive(env, n, seed=0):
    """Wander without touching anything (contacts make the encoders miss sliding motion)."""
    obs, info = env.reset(seed=seed)
    policy = ReactiveWanderer(env.unwrapped.beam_angles, rng=np.random.default_rng(seed))
    infos = [info]
    for _ in range(n):
        obs, _, term, trunc, info = env.step(policy.act(obs))
        assert info["collisions"] == 0
        infos.append(info)
        if term or trunc:
            break
    return obs, infos


def test_filter_names_cover_the_family():
    assert set(FILTER_NAMES) == {"fastslam1", "fastslam2", "ceslam", "acslam"}


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2", "ceslam", "acslam"])
def test_each_filter_runs_as_the_observation_layer(name):
    env = gym.make("ACSLAMExplore-v0", filter=name)
    obs, infos = _drive(env, 150)
    assert env.observation_space.contains(obs)
    info = infos[-1]
    assert info["pose_error_m"] < 0.2
    assert np.isfinite(info["ess"]) and 1.0 <= info["ess"] <= info["n_particles"] + 1e-9
    if name == "acslam":
        assert 10 <= info["n_particles"] <= 20
    else:
        assert info["n_particles"] == 16
    assert obs["est_landmarks_mask"].sum() == min(info["n_est_landmarks"], 64)


def test_known_correspondence_noise_off_tracks_truth():
    env = gym.make("ACSLAMExplore-v0", noise="none", known_correspondence=True)
    obs, infos = _drive(env, 300)
    errs = [i["pose_error_m"] for i in infos]
    assert max(errs) < 0.02
    assert infos[-1]["map_error_m"] < 0.02


def test_wrapper_reseeds_from_env_and_passes_checker():
    env = SLAMObservation(ACSLAMSensorsEnv(), filter="acslam")
    check_env(env, skip_render_check=True)
    a = _drive(env, 60, seed=5)[1][-1]["est_pose"]
    b = _drive(env, 60, seed=5)[1][-1]["est_pose"]
    c = _drive(env, 60, seed=6)[1][-1]["est_pose"]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_wrapper_argument_validation():
    with pytest.raises(ValueError, match="filter"):
        gym.make("ACSLAMExplore-v0", filter="ekf")
    with pytest.raises(ValueError, match="estimate"):
        gym.make("ACSLAMExplore-v0", estimate="median")
    with pytest.raises(ValueError, match="max_map_landmarks"):
        gym.make("ACSLAMExplore-v0", max_map_landmarks=0)


def test_overlay_published_when_rendering():
    env = gym.make("ACSLAMExplore-v0", render_mode="rgb_array")
    _drive(env, 20)
    ov = env.unwrapped.overlay_sources.collect()
    for key in ("particles", "est_pose", "est_path", "est_landmarks", "est_landmark_covs"):
        assert getattr(ov, key) is not None
    assert len(ov.est_landmark_covs) == len(ov.est_landmarks)
    assert {"pose error", "particles", "ESS"} <= set(ov.status)
    assert env.render().shape[2] == 3
