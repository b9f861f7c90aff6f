"""acslam_gym.envs.recording: the Case I tour recorder."""

from __future__ import annotations

import numpy as np
import pytest
from acslam_gym.envs.recording import WaypointController, record_tour

from acslam_gym.maps import get_map
from acslam_gym.slam import SLAMLog, SLAMParams, make_filter, run_filter_on_log


def test_record_tour_log_replays_and_ids_match(tmp_path):
    log = record_tour("case1", "paper", seed=3, steps=150)
    assert log.n_steps == 150 and log.true_poses.shape == (151, 3)
    spec = get_map("case1")
    np.testing.assert_array_equal(log.true_landmarks, spec.landmarks[:, :2])
    assert log.n_observations > 0 and log.obs_id is not None
    ok = log.obs_id >= 0
    assert ok.mean() > 0.95
    # each id names the landmark seen: the observation points at it from the true pose
    pose = log.true_poses[log.obs_step[ok] + 1]
    ang = pose[:, 2] + log.obs_bearing[ok]
    xy = pose[:, :2] + log.obs_range[ok, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    d = np.hypot(*(xy - log.true_landmarks[log.obs_id[ok]]).T)
    assert np.median(d) < 0.02
    # the robot moves along the tour (first leg +x), and the log survives a file round trip
    assert log.true_poses[-1, 0] > log.true_poses[0, 0] + 0.5
    back = SLAMLog.load(log.save(tmp_path / "case1.npz"))
    np.testing.assert_array_equal(back.obs_id, log.obs_id)
    np.testing.assert_array_equal(back.odometry, log.odometry)
    res = run_filter_on_log(make_filter("acslam", SLAMParams.paper(),
                                        rng=np.random.default_rng(0)), back)
    assert np.hypot(*(res.best[-1, :2] - log.true_poses[-1, :2])) < 0.1
    known = run_filter_on_log(make_filter("fastslam2", SLAMParams.paper(known_correspondence=True),
                                          rng=np.random.default_rng(0)),
                              SLAMLog(back.odometry, back.obs_step[back.obs_id >= 0],
                                      back.obs_range[back.obs_id >= 0],
                                      back.obs_bearing[back.obs_id >= 0],
                                      back.obs_id[back.obs_id >= 0],
                                      true_poses=back.true_poses))
    assert len(known.landmarks) == len(np.unique(back.obs_id[back.obs_id >= 0]))


def test_record_tour_is_seeded():
    a = record_tour(steps=30, seed=1)
    b = record_tour(steps=30, seed=1)
    np.testing.assert_array_equal(a.odometry, b.odometry)
    np.testing.assert_array_equal(a.obs_range, b.obs_range)


def test_bad_arguments():
    with pytest.raises(ValueError, match="steps"):
        record_tour(steps=0)
    with pytest.raises(ValueError, match="speed"):
        WaypointController(speed=2.0)
    with pytest.raises(ValueError, match="tour"):
        record_tour("sparse", steps=5)
