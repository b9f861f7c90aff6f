"""The recorded-log format and running the filters on identical inputs."""

from __future__ import annotations

import numpy as np
import pytest
from slam_scenario import dead_reckoning, make_scenario

from acslam_gym.slam import (
    SLAMLog,
    SLAMParams,
    make_filter,
    odometry_from_controls,
    run_filter_on_log,
)
from acslam_gym.slam.reference import compose


def scenario_log(loops: int = 1, seed: int = 0) -> SLAMLog:
    scn = make_scenario(loops=loops, seed=seed)
    return SLAMLog.from_steps(scn.odometry, scn.ranges, scn.bearings, scn.ids, dt=0.1,
                              true_poses=scn.true_poses, true_landmarks=scn.landmarks,
                              true_landmark_ids=np.arange(len(scn.landmarks)),
                              metadata={"source": "test", "loops": loops})


def test_save_load_round_trip(tmp_path):
    log = scenario_log()
    path = log.save(tmp_path / "run.npz")
    back = SLAMLog.load(path)
    for name in ("odometry", "obs_step", "obs_range", "obs_bearing", "obs_id", "times",
                 "true_poses", "true_landmarks", "true_landmark_ids"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))
    assert back.controls is None and back.dt == log.dt
    assert back.metadata == {"source": "test", "loops": 1}
    r, b, i = back.observations(10)
    r0, b0, i0 = log.observations(10)
    np.testing.assert_array_equal(r, r0)
    np.testing.assert_array_equal(i, i0)
    with np.load(path, allow_pickle=False) as data:  # plain arrays, no pickles
        assert str(data["format"]) == "acslam-slam-log"


def test_broken_files_raise_errors_naming_the_file(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="junk.npz"):
        SLAMLog.load(junk)
    other = tmp_path / "other.npz"
    np.savez(other, a=np.zeros(3))
    with pytest.raises(ValueError, match="other.npz"):
        SLAMLog.load(other)
    log = scenario_log()
    path = log.save(tmp_path / "cut.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["obs_range"] = arrays["obs_range"][:-1]
    np.savez(tmp_path / "cut.npz", **arrays)
    with pytest.raises(ValueError, match=r"cut\.npz.*obs_range"):
        SLAMLog.load(tmp_path / "cut.npz")
    with pytest.raises(FileNotFoundError):
        SLAMLog.load(tmp_path / "missing.npz")


def test_log_validation_names_the_field():
    with pytest.raises(ValueError, match="odometry"):
        SLAMLog(np.zeros((3, 2)), [], [], [])
    with pytest.raises(ValueError, match="obs_step"):
        SLAMLog(np.zeros((3, 3)), [0, 5], [1.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="obs_bearing"):
        SLAMLog(np.zeros((3, 3)), [0, 1], [1.0, 1.0], [0.0])
    with pytest.raises(ValueError, match="true_poses"):
        SLAMLog(np.zeros((3, 3)), [], [], [], true_poses=np.zeros((3, 3)))


def test_odometry_from_controls_is_exact_arc():
    controls = np.array([[0.5, 0.0], [0.5, 1.0], [0.0, -2.0]])
    inc = odometry_from_controls(controls, 0.2)
    np.testing.assert_allclose(inc[0], [0.1, 0.0, 0.0])
    r = 0.5 / 1.0
    np.testing.assert_allclose(inc[1], [r * np.sin(0.2), r * (1 - np.cos(0.2)), 0.2])
    np.testing.assert_allclose(inc[2], [0.0, 0.0, -0.4])
    # Many small steps of the same arc compose to the one big increment.
    fine = odometry_from_controls(np.tile([[0.5, 1.0]], (100, 1)), 0.002)
    pose = np.zeros((1, 3))
    for d in fine:
        pose = compose(pose, d)
    np.testing.assert_allclose(pose[0], inc[1], atol=1e-12)


@pytest.mark.parametrize("name", ["fastslam1", "fastslam2", "ceslam", "acslam"])
def test_run_filter_on_log(name):
    log = scenario_log(loops=1).truncated(120)
    filt = make_filter(name, SLAMParams())
    res = run_filter_on_log(filt, log, rng=np.random.default_rng(0))
    t = log.n_steps
    assert res.best.shape == (t + 1, 3) and res.mean.shape == (t + 1, 3)
    assert res.n_particles.shape == (t,) and res.ess.shape == (t,)
    assert res.step_seconds.shape == (t,) and (res.step_seconds > 0).all()
    assert np.isfinite(res.best).all() and np.isfinite(res.mean).all()
    np.testing.assert_array_equal(res.times, log.times)
    # ESS is that of the weights before resampling, i.e. of the previous population.
    before = np.concatenate([[res.n_particles[0] if name != "acslam" else 16],
                             res.n_particles[:-1]])
    assert ((res.ess >= 1) & (res.ess <= before + 1e-9)).all()
    assert res.rmse(log.true_poses) < 0.2
    assert res.rmse(log.true_poses, "mean") < 0.2
    again = run_filter_on_log(filt, log, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(again.best, res.best)


def dead_reckoning_from_log(log: SLAMLog) -> list[np.ndarray]:
    pose = log.initial_pose()[None]
    out = [pose[0]]
    for inc in log.odometry:
        pose = compose(pose, inc)
        out.append(pose[0])
    return out


def test_dead_reckoning_helper_agrees_with_the_scenario():
    scn = make_scenario(loops=1, seed=0)
    log = scenario_log(loops=1, seed=0)
    np.testing.assert_allclose(np.array(dead_reckoning_from_log(log)), dead_reckoning(scn),
                               atol=1e-12)


def test_known_correspondence_needs_ids():
    log = scenario_log()
    log.obs_id = None
    with pytest.raises(ValueError, match="obs_id"):
        run_filter_on_log(make_filter("acslam", SLAMParams(known_correspondence=True)), log)


def test_log_from_controls_only():
    controls = np.array([[0.5, 0.0], [0.5, 1.0]])
    log = SLAMLog(None, [1], [0.7], [0.1], dt=0.2, controls=controls)
    np.testing.assert_allclose(log.odometry, odometry_from_controls(controls, 0.2))
    with pytest.raises(ValueError, match="odometry"):
        SLAMLog(None, [], [], [])
