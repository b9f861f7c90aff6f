"""The batch least-squares smoother (acslam_gym.slam.smoother) and its place in the replay."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from acslam_gym.scripts.replay import main as replay_main

from acslam_gym.angles import wrap_angle
from acslam_gym.slam import SLAMParams, load_mrclam_log
from acslam_gym.slam.evaluation import compose_poses, dead_reckoning
from acslam_gym.slam.mrclam_sim import MRCLAMSimConfig, simulate_mrclam
from acslam_gym.slam.smoother import (
    HYPOTHESIS_TURN_RATE,
    MATCH_D2,
    _apply_copy,
    _association_score,
    _close_loops,
    _gauss_newton,
    _Graph,
    _interpolate,
    _landmark_steps,
    _rigid_copies,
    _robust_weights,
    _rotate_points,
    _State,
    alternative_motion_model,
    frame_alignments,
    landmark_penalty,
    odometry_factor,
    smooth_log,
    smooth_logs,
    smooth_recording,
    turn_rate_jacobian,
)

SIM = MRCLAMSimConfig(duration_s=150.0, n_robots=1, measurement_rate=4.0)


@pytest.fixture(scope="module")
def log():
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        return load_mrclam_log(simulate_mrclam(tmp, SIM, seed=3), 1)


@pytest.fixture(scope="module")
def params():
    return SLAMParams.mrclam()


@pytest.fixture(scope="module")
def own(log, params):
    """The smoother with its own association and the preset (two hypotheses), run once."""
    return smooth_log(log, params)


def _rmse(poses, truth):
    d = np.hypot(*(poses[:, :2] - truth[:, :2]).T)
    return float(np.sqrt(np.mean(d * d)))


def test_odometry_factor_composes_the_increments_and_matches_sampled_covariance(params):
    rng = np.random.default_rng(0)
    inc = np.column_stack([np.full(40, 0.05), np.zeros(40), np.full(40, 0.02)])
    # With the turn-rate process the heading keeps only its per-step variance (0 here).
    assert params.turn_rate_noise_sd == 0.0 and params.var_dtheta == 0.0
    with_process = replace(params, turn_rate_noise_sd=0.03, turn_rate_noise_time_constant_s=2.0)
    assert odometry_factor(inc, with_process)[1][2, 2] == pytest.approx(1e-6)
    rel, cov = odometry_factor(inc, params)
    pose = np.zeros((1, 3))
    for d in inc:
        pose = compose_poses(pose, d[None])
    np.testing.assert_allclose(rel, pose[0], atol=1e-12)
    # Sample the motion model's noise on each increment and compose (Eq. 3).
    dist = np.hypot(inc[:, 0], inc[:, 1])
    sd = np.sqrt(np.column_stack([params.var_dx_per_m * dist, params.var_dy_per_m * dist,
                                  params.var_dtheta_per_m * dist
                                  + params.var_dtheta_per_rad * np.abs(inc[:, 2])]))
    n = 20000
    poses = np.zeros((n, 3))
    for k in range(inc.shape[0]):
        poses = compose_poses(poses, inc[k] + sd[k] * rng.standard_normal((n, 3)))
    sampled = np.cov(poses.T)
    # First-order propagation against the sampled spread: within 10 % on the diagonal.
    np.testing.assert_allclose(np.diag(cov), np.diag(sampled), rtol=0.1)


def test_turn_rate_jacobian_matches_finite_differences():
    inc = np.column_stack([np.full(30, 0.01), np.full(30, 0.001), np.linspace(-0.03, 0.03, 30)])
    inc[10:14] = 0.0  # standing still: no turn from the error
    dt, beta = 0.02, 1e-6

    def rel(b):
        pose = np.zeros((1, 3))
        for d in inc:
            moving = bool(np.any(d != 0.0))
            pose = compose_poses(pose, (d + [0.0, 0.0, b * dt if moving else 0.0])[None])
        return pose[0]

    jac = turn_rate_jacobian(inc, dt)
    np.testing.assert_allclose(jac, (rel(beta) - rel(-beta)) / (2 * beta), rtol=1e-5, atol=1e-9)
    assert jac[2] == pytest.approx(26 * dt)


def test_the_smoother_estimates_the_turn_rate_error_it_models(log, params, own):
    # The recording's turn rate is off by a Gauss-Markov error (sd 0.03 rad/s, 2 s): what
    # the smoother estimates at its nodes follows what the ground truth shows.
    process = replace(params, turn_rate_noise_sd=0.03, turn_rate_noise_time_constant_s=2.0)
    for known in (True, False):
        res = smooth_log(log, replace(process, known_correspondence=known))
        steps = np.searchsorted(log.times, res.node_times)
        est, truth = [], []
        for a, b, beta in zip(steps[:-1], steps[1:], res.turn_rate_error[:-1], strict=True):
            odo = log.odometry[a:b]
            if not np.all(np.abs(odo).sum(axis=1) > 0.0):
                continue  # a node gap with a stop
            err = wrap_angle(log.true_poses[b, 2] - log.true_poses[a, 2]
                             - res.odometry_scale[1] * odo[:, 2].sum())
            est.append(beta)
            truth.append(err / ((b - a) * log.dt))
        assert len(est) > 500
        assert np.corrcoef(est, truth)[0, 1] > 0.6
        assert 0.5 < np.std(est) / np.std(truth) < 1.2
    assert not own.turn_rate_error.any()


def test_robust_weights_keep_inliers_and_cap_outliers():
    d2 = np.array([0.0, 1.0, MATCH_D2, 4 * MATCH_D2, 100 * MATCH_D2])
    w = _robust_weights(d2, MATCH_D2)
    np.testing.assert_allclose(w[:3], 1.0)
    np.testing.assert_allclose(w[3:] * d2[3:], MATCH_D2)


def test_smoother_with_ids_is_far_better_than_odometry_and_deterministic(log, params):
    p = replace(params, known_correspondence=True)
    a = smooth_log(log, p)
    assert a.poses.shape == (log.n_steps + 1, 3)
    np.testing.assert_allclose(a.poses[0], log.true_poses[0], atol=1e-3)
    odo = _rmse(dead_reckoning(log), log.true_poses)
    rmse = _rmse(a.poses, log.true_poses)
    assert rmse < 0.3 * odo, (rmse, odo)
    # Every landmark it reports is one the log saw at least three times, under its id.
    ids, counts = np.unique(log.obs_id, return_counts=True)
    np.testing.assert_array_equal(a.landmark_ids, ids[counts >= 3])
    truth = log.true_landmarks[np.searchsorted(log.true_landmark_ids, a.landmark_ids)]
    assert np.hypot(*(a.landmarks - truth).T).max() < 0.5
    # The turn calibration it estimates removes most of the error the ground truth shows:
    # the least-squares factor between the odometry's turns and the true turns (the
    # simulated robot's angular-velocity scale error, sd 4 %, blurred by the turn noise).
    d_true = np.diff(np.unwrap(log.true_poses[:, 2]))
    d_odo = log.odometry[:, 2]
    turn = float(d_true @ d_odo / (d_odo @ d_odo))
    assert abs(turn - 1.0) > 0.03  # this log's odometry is off in turn
    assert abs(a.odometry_scale[1] - turn) < 0.5 * abs(turn - 1.0)
    b = smooth_log(log, p)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.landmarks, b.landmarks)


def test_own_association_finds_the_landmarks_and_keeps_them_apart(log, params, own):
    res = own
    assert params.known_correspondence is False
    odo = _rmse(dead_reckoning(log), log.true_poses)
    assert _rmse(res.poses, log.true_poses) < 0.3 * odo
    used = res.association >= 0
    assert used.mean() > 0.95
    # Each estimated landmark collects the observations of one true landmark.
    true_ids = np.asarray(log.obs_id)
    for k in range(res.landmarks.shape[0]):
        ids = true_ids[res.association == k]
        purity = np.bincount(ids).max() / ids.size
        assert purity > 0.95, (k, np.unique(ids, return_counts=True))
    # Every post the log sees ten times or more is in the map; a post may be mapped twice
    # (docs/results.md: the smoother's duplicates), never three times.
    ids, seen = np.unique(true_ids, return_counts=True)
    owner = [int(np.bincount(true_ids[res.association == k]).argmax())
             for k in range(res.landmarks.shape[0])]
    assert set(ids[seen >= 10].tolist()) <= set(owner)
    assert max(owner.count(i) for i in owner) <= 2


def test_two_association_hypotheses_keep_the_likelier(log, params, own):
    one = smooth_log(log, params, hypotheses=False, loop_closure=False)
    both = own
    assert one.hypothesis_scores.shape == (1,) and one.hypothesis == 0
    assert one.loop_closures == 0 and one.score == one.hypothesis_scores[0]
    assert both.hypothesis_scores.shape == (2,)
    # The first hypothesis is the single run; the kept one is the lower score, and a loop
    # closure is only made when it lowers it further.
    assert both.hypothesis_scores[0] == one.hypothesis_scores[0]
    assert both.hypothesis == int(np.argmin(both.hypothesis_scores))
    if both.loop_closures:
        assert both.score < both.hypothesis_scores.min()
    else:
        assert both.score == both.hypothesis_scores.min()
    odo = _rmse(dead_reckoning(log), log.true_poses)
    assert _rmse(both.poses, log.true_poses) < 0.3 * odo
    assert both.iterations > one.iterations  # it counts both runs
    # With ids there is nothing to choose.
    ids = smooth_log(log, replace(params, known_correspondence=True))
    assert ids.hypothesis_scores.size == 0 and ids.hypothesis == 0
    assert ids.loop_closures == 0 and math.isnan(ids.score)


def test_the_second_hypothesis_toggles_the_turn_rate_process(params):
    assert params.turn_rate_noise_sd == 0.0
    on = alternative_motion_model(params)
    assert (on.turn_rate_noise_sd, on.turn_rate_noise_time_constant_s) == HYPOTHESIS_TURN_RATE
    off = alternative_motion_model(replace(params, turn_rate_noise_sd=0.05,
                                           turn_rate_noise_time_constant_s=3.0))
    assert off.turn_rate_noise_sd == 0.0
    assert off.var_range == params.var_range and off.max_range == params.max_range


def test_the_score_prefers_the_true_association_to_a_split_a_wrong_merge_and_gaps(log, params):
    # The true association (the log's ids), solved: mapping one post twice, merging two
    # posts or leaving observations out each score worse (higher).
    res = smooth_log(log, replace(params, known_correspondence=True))
    graph = _Graph(log, params, 10)

    def solved(assoc, lms):
        st = _State(res.poses[graph.nodes].copy(), np.zeros(graph.n), res.odometry_scale - 1.0,
                    lms.copy(), assoc.copy(), np.ones(assoc.size))
        _gauss_newton(graph, st, 1, graph.n, 50, MATCH_D2, 1e-9)
        return _association_score(graph, st, params)

    truth = solved(res.association, res.landmarks)
    counts = np.bincount(res.association[res.association >= 0])
    big, second = np.argsort(counts)[::-1][:2]
    split = res.association.copy()
    rows = np.flatnonzero(split == big)
    split[rows[rows.size // 2:]] = res.landmarks.shape[0]
    assert solved(split, np.vstack([res.landmarks, res.landmarks[big]])) > truth
    merged = np.where(res.association == second, big, res.association)
    assert solved(merged, res.landmarks) > truth + 100.0
    gaps = res.association.copy()
    gaps[rows[::10]] = -1
    assert solved(gaps, res.landmarks) > truth
    # A landmark costs what its first observation's density says: about the gate here.
    assert landmark_penalty(params) == pytest.approx(13.74, abs=0.01)


def _rotate(points, phi, t):
    c, s = math.cos(phi), math.sin(phi)
    return points @ np.array([[c, s], [-s, c]]) + np.asarray(t)


def test_rigid_copies_find_a_map_mapped_twice_in_a_turned_frame():
    # Twelve posts on a 3 m grid, mapped first and seen together; six of them mapped again
    # later in a frame turned by 30 deg and shifted, with 5 cm errors; one step observed a
    # seventh together with its original (two landmarks, never a copy).
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(4.0), np.arange(3.0)), axis=-1).reshape(-1, 2)
    original = 3.0 * grid + rng.uniform(-0.5, 0.5, (12, 2))
    phi, t = math.radians(30.0), (1.5, -0.8)
    copies = _rotate(original[:6], -phi, (0.0, 0.0))
    copies = _rotate(copies, 0.0, -_rotate(np.array([t]), -phi, (0.0, 0.0))[0])
    copies += rng.normal(0.0, 0.05, copies.shape)
    lms = np.vstack([original, copies, original[6:7] + 0.02])
    first = np.r_[np.arange(12), 100 + np.arange(7)]
    together = np.eye(19, dtype=bool)
    together[:12, :12] = together[12:, 12:] = True
    together[6, 18] = together[18, 6] = True
    proposals = _rigid_copies(lms, first, together)
    transform, pairs = proposals[0]
    # the others are other copies (a grid fits itself turned), none as well supported
    assert all(len(other) < len(pairs) for _, other in proposals[1:])
    assert all(2 * len(set(other) & set(pairs)) < len(other) for _, other in proposals[1:])
    assert sorted(pairs) == [(k, 12 + k) for k in range(6)]
    assert transform[0] == pytest.approx(phi, abs=math.radians(2.0))
    moved = _rotate(copies, transform[0], transform[1:])
    assert np.abs(moved - original[:6]).max() < 0.2
    # Nothing to propose when the copies were seen beside their originals.
    together[:12, 12:18] = True
    assert _rigid_copies(lms, first, together) == []


def test_apply_copy_moves_the_path_after_the_ramp_and_merges_the_copies(log, params):
    graph = _Graph(log, params, 10)
    rng = np.random.default_rng(1)
    lms = rng.uniform(0.0, 10.0, (5, 2))
    assoc = np.resize(np.arange(5), graph.obs_r.size)
    poses = rng.normal(size=(graph.n, 3))
    poses[:, 2] = wrap_angle(poses[:, 2])
    st = _State(poses, np.zeros(graph.n), np.zeros(2), lms, assoc, np.ones(assoc.size))
    first = np.array([0, 0, 0, graph.n // 2, graph.n // 2])
    transform = np.array([0.4, 1.0, -2.0])
    lo, hi = graph.n // 3, graph.n // 2
    out = _apply_copy(graph, st, transform, [(1, 3)], first, (lo, hi))
    np.testing.assert_array_equal(out.poses[:lo + 1], st.poses[:lo + 1])
    np.testing.assert_allclose(out.poses[hi:, :2], _rotate(st.poses[hi:, :2], 0.4, (1.0, -2.0)),
                               atol=1e-9)
    np.testing.assert_allclose(wrap_angle(out.poses[hi:, 2] - st.poses[hi:, 2] - 0.4), 0.0,
                               atol=1e-12)
    # along the ramp, the part of the turn the odometry's heading variance has built up
    cum = np.r_[0.0, np.cumsum(graph.covs[:, 2, 2])]
    for mid in (lo + 1, (lo + hi) // 2, hi - 1):
        frac = (cum[mid] - cum[lo]) / (cum[hi] - cum[lo])
        assert wrap_angle(out.poses[mid, 2] - st.poses[mid, 2]) == pytest.approx(0.4 * frac)
    # landmark 3 is merged into 1, landmark 4 (first seen after the ramp) moved, the rest
    # kept; rows renumbered
    assert out.lms.shape == (4, 2)
    np.testing.assert_array_equal(out.lms[:3], lms[:3])
    np.testing.assert_allclose(out.lms[3], _rotate(lms[4:], 0.4, (1.0, -2.0))[0])
    np.testing.assert_array_equal(out.assoc, np.array([0, 1, 2, 1, 3])[assoc])


def test_a_missed_loop_closure_is_made_and_lowers_the_score(log, params):
    # The true association (the log's ids), solved; then every post seen again in the
    # second half is given a second landmark there, and the result solved: a map split at
    # a missed loop closure. Closing it merges the copies back and scores lower.
    res = smooth_log(log, replace(params, known_correspondence=True))
    graph = _Graph(log, params, 10)
    half = graph.n // 2
    n_true = res.landmarks.shape[0]
    assoc = res.association.copy()
    late = graph.obs_node >= half
    copy_of = {}
    for k in range(n_true):
        if (late & (assoc == k)).sum() >= 3 and (~late & (assoc == k)).sum() >= 3:
            copy_of[k] = n_true + len(copy_of)
    for k, c in copy_of.items():
        assoc[late & (res.association == k)] = c
    lms = np.vstack([res.landmarks, res.landmarks[list(copy_of)]])
    assert len(copy_of) >= 3
    split = _State(res.poses[graph.nodes].copy(), np.zeros(graph.n), res.odometry_scale - 1.0,
                   lms, assoc, np.ones(assoc.size))
    _gauss_newton(graph, split, 1, graph.n, 50, MATCH_D2, 1e-9)
    first, together = _landmark_steps(graph, split)
    assert (first[n_true:] >= half).all() and not together[:n_true, n_true:].any()
    score = _association_score(graph, split, params)
    closed, closed_score, closures = _close_loops(graph, split, params, MATCH_D2, 50, score)
    assert closures >= 1 and closed_score < score
    assert closed.lms.shape[0] < lms.shape[0] - len(copy_of) // 2
    odo = _rmse(dead_reckoning(log), log.true_poses)
    assert _rmse(_interpolate(log, graph, closed.poses), log.true_poses) < 0.3 * odo


def test_outliers_barely_move_the_estimate(params):
    import tempfile

    p = replace(params, known_correspondence=True)
    cfg = replace(SIM, duration_s=100.0)
    with tempfile.TemporaryDirectory() as tmp:
        clean = load_mrclam_log(simulate_mrclam(tmp, replace(cfg, outlier_fraction=0.0), 5), 1)
    with tempfile.TemporaryDirectory() as tmp:
        dirty = load_mrclam_log(simulate_mrclam(tmp, replace(cfg, outlier_fraction=0.1), 5), 1)
    # Same seed: the same drive and draws; the second has one measurement in ten off by
    # 0.5-2 m in range (about 5-18 sigma).
    assert dirty.n_observations == clean.n_observations
    e_clean = _rmse(smooth_log(clean, p).poses, clean.true_poses)
    e_dirty = _rmse(smooth_log(dirty, p).poses, dirty.true_poses)
    assert e_dirty < 1.5 * e_clean + 0.02, (e_clean, e_dirty)


def test_bad_arguments_are_named(log, params):
    no_ids = replace(log, obs_id=None)
    with pytest.raises(ValueError, match="obs_id"):
        smooth_log(no_ids, replace(params, known_correspondence=True))
    with pytest.raises(ValueError, match="node_every must be >= 1 step, got 0"):
        smooth_log(log, params, node_every=0)
    with pytest.raises(ValueError, match="window_s"):
        smooth_log(log, params, window_s=-1.0)


def test_replay_runs_the_smoother_once_per_log(tmp_path, capsys):
    data = simulate_mrclam(tmp_path / "rec", replace(SIM, duration_s=40.0), seed=1)
    out = tmp_path / "out"
    rc = replay_main(["--format", "mrclam", "--dataset-dir", str(data), "--filters",
                      "fastslam2,smoother", "--seeds", "2", "--out", str(out),
                      "--known-correspondence"])
    assert rc == 0
    doc = json.loads((out / "results.json").read_text())
    names = [r["filter"] for r in doc["runs"]]
    assert names == ["fastslam2", "fastslam2", "smoother"]
    sm = doc["runs"][-1]
    assert sm["mean_particles"] is None and sm["seed"] == 0
    assert sm["rmse_over_odometry"] is not None and math.isfinite(sm["rmse_m"])
    assert sm["smoother_nodes"] > 0 and sm["observations_left_out"] == 0
    row = [r for r in doc["summary"] if r["filter"] == "smoother"][0]
    assert row["runs"] == 1
    assert "| smoother |" in (out / "results.md").read_text()
    assert (out / "tum" / f"{data.name}_robot1_smoother_seed0.tum").exists()
    assert "smoother seed 0" in capsys.readouterr().out


@pytest.fixture(scope="module")
def two_robots():
    """Two robots of one simulated recording, robot 1's odometry given a false 6 deg turn
    on its first step: every later pose of its dead reckoning, and so its own map, is
    turned by it, and nothing in its own log says so (its first sighting comes later)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        root = simulate_mrclam(tmp, replace(SIM, duration_s=90.0, n_robots=2), seed=5)
        a, b = load_mrclam_log(root, 1), load_mrclam_log(root, 2)
    odometry = a.odometry.copy()
    odometry[0, 2] += math.radians(6.0)
    assert a.obs_step.min() > 0
    return replace(a, odometry=odometry), b


def _heading_error_deg(poses, truth):
    return float(np.degrees(np.abs(wrap_angle(poses[:, 2] - truth[:, 2])).mean()))


def test_the_joint_smoother_shares_one_map_and_corrects_a_turned_frame(two_robots, params):
    p = replace(params, known_correspondence=True)
    a, b = two_robots
    alone = [smooth_log(log, p) for log in (a, b)]
    joint = smooth_logs([a, b], p)
    assert len(joint) == 2
    # alone, robot 1's path and map carry the false turn; the landmarks robot 2 maps in
    # its own frame, anchored by its initial pose, pull robot 1's frame back
    before = _heading_error_deg(alone[0].poses, a.true_poses)
    after = _heading_error_deg(joint[0].poses, a.true_poses)
    assert before > 3.0 and after < 0.25 * before, (before, after)
    assert (_rmse(joint[0].poses, a.true_poses) < 0.5 * _rmse(alone[0].poses, a.true_poses))
    # robot 2 stays about as good as alone
    assert (_rmse(joint[1].poses, b.true_poses)
            < 1.5 * _rmse(alone[1].poses, b.true_poses) + 0.02)
    # one map: a landmark both robots report sits at the same place in both results
    both = np.intersect1d(joint[0].landmark_ids, joint[1].landmark_ids)
    assert both.size >= 3
    for k in both:
        i = int(np.flatnonzero(joint[0].landmark_ids == k)[0])
        j = int(np.flatnonzero(joint[1].landmark_ids == k)[0])
        np.testing.assert_array_equal(joint[0].landmarks[i], joint[1].landmarks[j])
    # each result reports the landmarks its robot saw at least three times, by id
    for log, res in zip((a, b), joint, strict=True):
        ids, counts = np.unique(log.obs_id, return_counts=True)
        np.testing.assert_array_equal(res.landmark_ids, ids[counts >= 3])
        assert res.poses.shape == (log.n_steps + 1, 3)
    again = smooth_logs([a, b], p)
    np.testing.assert_array_equal(again[0].poses, joint[0].poses)
    # one log alone: the joint solve starts at the smoother's optimum and stays there
    single = smooth_logs([b], p)[0]
    np.testing.assert_allclose(single.poses, alone[1].poses, atol=1e-6)


def test_the_joint_smoother_with_own_association_merges_the_robots_maps(two_robots, params):
    a, b = two_robots
    alone = smooth_log(a, params)
    joint = smooth_logs([a, b], params)
    before = _heading_error_deg(alone.poses, a.true_poses)
    after = _heading_error_deg(joint[0].poses, a.true_poses)
    assert before > 3.0 and after < 0.25 * before, (before, after)
    # the two robots' copies of a post are one landmark: robot 2's map holds robot 1's
    # landmarks at the same places
    shared = [k for k in range(joint[0].landmarks.shape[0])
              if np.hypot(*(joint[1].landmarks - joint[0].landmarks[k]).T).min() < 1e-9]
    assert len(shared) >= 3
    assert joint[0].hypothesis_scores.size == 0 and math.isnan(joint[0].score)


def _posts(seed: int, n: int = 12) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-5.0, 5.0, size=(n, 2))


def test_frame_alignments_turn_the_map_that_disagrees_with_the_rest():
    posts = _posts(0)
    noise = np.random.default_rng(1)
    a = posts + noise.normal(0.0, 0.05, posts.shape)
    b = posts[2:] + noise.normal(0.0, 0.05, (10, 2))
    turn = np.array([math.radians(20.0), 1.0, -0.5])
    c = _rotate_points(posts[:10], turn) + noise.normal(0.0, 0.05, (10, 2))
    found = frame_alignments([a, b, c])
    assert found[0] is None and found[1] is None
    transform, rows = found[2]
    # the transform undoes the turn: the third map lands on the posts
    assert abs(math.degrees(transform[0]) + 20.0) < 1.0
    assert len(rows) >= 8 and len(set(rows)) == len(rows)
    back = _rotate_points(c, transform)
    assert np.hypot(*(back - posts[:10]).T).max() < 0.2


def test_frame_alignments_turn_one_of_two_maps_that_disagree():
    posts = _posts(2)
    turned = _rotate_points(posts, np.array([math.radians(-30.0), 0.0, 0.0]))
    found = frame_alignments([posts, turned])
    # either map fits the other turned; only one of them is turned onto the other
    assert sum(f is not None for f in found) == 1


def test_frame_alignments_leave_maps_that_fit_or_are_too_small():
    posts = _posts(3)
    assert frame_alignments([posts, posts + 0.05, posts[:8] - 0.05]) == [None, None, None]
    assert frame_alignments([posts, posts[:2]]) == [None, None]
    assert frame_alignments([posts]) == [None]
    assert frame_alignments([]) == []


@pytest.fixture(scope="module")
def three_robots():
    """Three robots of one simulated recording, robot 1's odometry given a false 12 deg
    turn spread over the steps before its first sighting: its own map is turned by most of
    that, far posts by more than a merge distance."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        root = simulate_mrclam(tmp, replace(SIM, duration_s=60.0, n_robots=3), seed=5)
        logs = [load_mrclam_log(root, r) for r in (1, 2, 3)]
    first = int(logs[0].obs_step.min())
    odometry = logs[0].odometry.copy()
    odometry[:first, 2] += math.radians(12.0) / first
    logs[0] = replace(logs[0], odometry=odometry)
    return logs


def test_the_joint_smoother_turns_a_robots_map_onto_the_others(three_robots, params):
    alone, joint = smooth_recording(three_robots, params)
    before = _heading_error_deg(alone[0].poses, three_robots[0].true_poses)
    after = _heading_error_deg(joint[0].poses, three_robots[0].true_poses)
    assert before > 6.0 and after < 0.2 * before, (before, after)
    for log, a, j in zip(three_robots[1:], alone[1:], joint[1:], strict=True):
        assert _rmse(j.poses, log.true_poses) < 1.5 * _rmse(a.poses, log.true_poses) + 0.02
    # robot 1's map alone is the one turned onto the others', by less than the false turn
    found = frame_alignments([r.landmarks for r in alone])
    assert found[1] is None and found[2] is None
    assert -12.0 < math.degrees(found[0][0][0]) < -3.0
    # the joint solve started from that turn and says so; the others were not turned
    np.testing.assert_array_equal(joint[0].frame_turn, found[0][0])
    assert joint[1].frame_turn.shape == joint[2].frame_turn.shape == (0,)
    assert all(a.frame_turn.shape == (0,) for a in alone)
    # the results alone are smooth_log's
    np.testing.assert_array_equal(alone[1].poses, smooth_log(three_robots[1], params).poses)


@pytest.mark.slow
def test_the_joint_smoother_without_frame_alignment_keeps_the_turn(three_robots, params):
    turned = smooth_logs(three_robots, params)
    kept = smooth_logs(three_robots, params, align_frames=False)
    truth = three_robots[0].true_poses
    assert (_heading_error_deg(kept[0].poses, truth)
            > 3.0 * _heading_error_deg(turned[0].poses, truth))


def test_the_joint_smoother_names_bad_input(two_robots, params):
    a, b = two_robots
    with pytest.raises(ValueError, match="at least one log"):
        smooth_logs([], params)
    with pytest.raises(ValueError, match="log 1 has no obs_id"):
        smooth_logs([a, replace(b, obs_id=None)], replace(params, known_correspondence=True))
    with pytest.raises(ValueError, match="node_every must be >= 1 step, got 0"):
        smooth_logs([a], params, node_every=0)


def test_replay_runs_the_joint_smoother_once_per_dataset(tmp_path, capsys):
    data = simulate_mrclam(tmp_path / "rec", replace(SIM, duration_s=40.0, n_robots=2),
                           seed=1)
    out = tmp_path / "out"
    rc = replay_main(["--format", "mrclam", "--dataset-dir", str(data), "--all-robots",
                      "--filters", "smoother,smoother-joint", "--out", str(out),
                      "--known-correspondence"])
    assert rc == 0
    doc = json.loads((out / "results.json").read_text())
    runs = [(r["robot"], r["filter"]) for r in doc["runs"]]
    assert runs == [(1, "smoother"), (1, "smoother-joint"), (2, "smoother"),
                    (2, "smoother-joint")]
    for r in doc["runs"]:
        assert r["seed"] == 0 and math.isfinite(r["rmse_m"]) and r["smoother_nodes"] > 0
        assert r["smoother_frame_turn"] is None  # ids: no frame is turned
    assert "| smoother-joint |" in (out / "results.md").read_text()
    assert (out / "tum" / f"{data.name}_robot2_smoother-joint_seed0.tum").exists()
    assert "robot 2 smoother-joint seed 0" in capsys.readouterr().out
    # the smoother's runs are the solves alone the joint started from: as without it
    alone = tmp_path / "alone"
    assert replay_main(["--format", "mrclam", "--dataset-dir", str(data), "--all-robots",
                        "--filters", "smoother", "--out", str(alone),
                        "--known-correspondence"]) == 0
    for robot in (1, 2):
        key = f"runs/{data.name}_robot{robot}_smoother_seed0.json"
        assert (json.loads((out / key).read_text())["trajectory"]
                == json.loads((alone / key).read_text())["trajectory"])


def test_replay_rejects_an_unknown_estimator(capsys):
    with pytest.raises(SystemExit) as exc:
        replay_main(["--format", "npz", "--dataset-dir", ".", "--filter", "smoothie"])
    assert exc.value.code == 2
    assert "smoothie" in capsys.readouterr().err
