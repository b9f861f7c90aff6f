"""The simulated MRCLAM-like recording, the noise fit, the standard metrics and the replay
options built on them."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from acslam_gym.scripts.replay import main as replay_main

from acslam_gym.angles import wrap_angle
from acslam_gym.slam import SLAMLog, SLAMParams, load_mrclam_log
from acslam_gym.slam.evaluation import (
    compose_poses,
    dead_reckoning,
    map_errors,
    se2_alignment,
    trajectory_errors,
    tum_rows,
    write_tum,
)
from acslam_gym.slam.mrclam_sim import MRCLAMSimConfig, simulate_mrclam, simulate_robots
from acslam_gym.slam.noise import (
    estimate_noise,
    particles_for_heading_coverage,
    turn_rate_noise_fit,
    with_noise,
)
from acslam_gym.slam.params import DEFAULT_GATE_D2, p0_from_mahalanobis
from acslam_gym.stats import detectable_difference

try:
    from evo.tools import file_interface
except ImportError:  # the eval extra needs Python >= 3.11
    file_interface = None
HAVE_EVO = file_interface is not None

SIM = MRCLAMSimConfig(duration_s=240.0, n_robots=2, measurement_rate=6.0,
                      outlier_fraction=0.02)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory):
    return simulate_mrclam(tmp_path_factory.mktemp("mrsim"), SIM, seed=4)


def test_simulated_recording_has_the_mrclam_shape(sim_dir):
    log = load_mrclam_log(sim_dir, 1)
    assert log.true_landmarks.shape == (15, 2)
    np.testing.assert_array_equal(log.true_landmark_ids, np.arange(6, 21))
    assert log.metadata["dropped_robot_measurements"] > 0  # robots see each other
    duration = log.times[-1] - log.times[0]
    assert log.n_observations / duration == pytest.approx(SIM.measurement_rate, rel=0.15)
    assert log.obs_range.min() >= 0.1 and np.percentile(log.obs_range, 99) < 9.0
    assert np.abs(log.obs_bearing).max() < SIM.camera_fov / 2 + 0.1
    # Odometry drifts: dead reckoning ends metres or decimetres away from the truth.
    odo = dead_reckoning(log)
    assert np.hypot(*(odo[-1, :2] - log.true_poses[-1, :2])) > 0.05
    # Same seed, same files.
    again = simulate_mrclam(sim_dir.parent / "again", SIM, seed=4)
    for name in ("Robot1_Measurement.dat", "Robot2_Groundtruth.dat"):
        assert (again / name).read_text() == (sim_dir / name).read_text()


def test_estimate_noise_recovers_the_simulated_measurement_noise(sim_dir):
    for robot in (1, 2):
        est = estimate_noise(load_mrclam_log(sim_dir, robot))
        assert est.n_observations > 1000
        a, b = est.range_sd_fit
        for r in (1.0, 4.0, 7.0):
            assert a + b * r == pytest.approx(float(SIM.range_sd_at(r)), rel=0.2)
        c, d = est.bearing_sd_fit
        for r in (1.0, 4.0, 7.0):
            # The log's time quantisation adds a little bearing noise while turning.
            assert c + d * r == pytest.approx(float(SIM.bearing_sd_at(r)), rel=0.2)
        assert abs(est.range_bias) < 0.01 and abs(est.bearing_bias) < math.radians(0.1)
        # Outliers are 0.5-2 m off in range; those beyond 5 sd are counted.
        assert 0.3 * SIM.outlier_fraction < est.outlier_fraction < 1.5 * SIM.outlier_fraction
        assert est.far_range_fraction == pytest.approx(SIM.outlier_fraction, abs=0.01)
        params = est.apply(SLAMParams.mrclam())
        assert params.var_range == pytest.approx(est.range_sd**2)
        assert "--measurement-noise" in est.command_line() and "range sd" in est.summary()


def _white_noise_log(var: tuple[float, float, float], n: int = 6000, seed: int = 0) -> SLAMLog:
    rng = np.random.default_rng(seed)
    true_inc = np.column_stack([rng.uniform(0.0, 0.01, n), np.zeros(n),
                                rng.uniform(-0.02, 0.02, n)])
    odo = true_inc + rng.standard_normal((n, 3)) * np.sqrt(var)
    poses = np.zeros((n + 1, 3))
    for t in range(n):
        poses[t + 1] = compose_poses(poses[t : t + 1], true_inc[t : t + 1])[0]
    lm = np.array([[1.0, 0.5], [-0.5, 2.0]])
    return SLAMLog(odo, np.array([3, 9]), np.array([1.0, 2.0]), np.array([0.1, 0.2]),
                   np.array([0, 1]), dt=0.05, true_poses=poses, true_landmarks=lm,
                   true_landmark_ids=np.array([0, 1]))


def test_estimate_noise_recovers_white_motion_noise():
    var = (4e-6, 1e-6, 9e-6)
    log = _white_noise_log(var)
    for horizon in (0.05, 0.5):
        est = estimate_noise(log, horizon_s=horizon)
        assert est.var_dx == pytest.approx(var[0], rel=0.15)
        assert est.var_dtheta == pytest.approx(var[2], rel=0.15)
        # Heading noise leaks into the lateral error over longer windows.
        assert est.var_dy == pytest.approx(var[1], rel=0.15 if horizon < 0.1 else 1.0)


def test_estimate_noise_recovers_motion_noise_that_grows_with_the_motion():
    """A log whose heading noise is var per metre driven plus var per radian turned (and
    none when still): the odometry motion model fit recovers both at any window length, and
    apply(motion_model=True) puts them in the parameters with no per-step part."""
    rng = np.random.default_rng(3)
    n = 40000
    # 400-step stretches of driving straight, turning in place, both, and standing still
    kind = (np.arange(n) // 400) % 4
    dist = np.where((kind == 0) | (kind == 2), rng.uniform(0.0, 0.01, n), 0.0)
    turn = np.where((kind == 1) | (kind == 2), rng.uniform(-0.02, 0.02, n), 0.0)
    per_m, per_rad = 2e-2, 8e-3
    odo = np.column_stack([dist, np.zeros(n), turn])  # the commands, as MRCLAM logs them
    true_inc = odo.copy()
    true_inc[:, 2] += rng.standard_normal(n) * np.sqrt(per_m * dist + per_rad * np.abs(turn))
    poses = np.zeros((n + 1, 3))
    for t in range(n):
        poses[t + 1] = compose_poses(poses[t : t + 1], true_inc[t : t + 1])[0]
    log = SLAMLog(odo, np.array([3, 9]), np.array([1.0, 2.0]), np.array([0.1, 0.2]),
                  np.array([0, 1]), dt=0.05, true_poses=poses,
                  true_landmarks=np.array([[1.0, 0.5], [-0.5, 2.0]]),
                  true_landmark_ids=np.array([0, 1]))
    for horizon in (1.0, 10.0):
        est = estimate_noise(log, model_horizon_s=horizon)
        assert est.model_horizon_s == pytest.approx(horizon)
        # 200 windows of 10 s: a chi-square(1) mean of that many is good to ~30 %
        assert est.var_dtheta_per_m == pytest.approx(per_m, rel=0.3)
        assert est.var_dtheta_per_rad == pytest.approx(per_rad, rel=0.3)
    params = est.apply(SLAMParams.mrclam(), motion_model=True)
    assert params.scaled_motion_noise and params.var_dtheta == 0.0
    assert params.var_dtheta_per_m == est.var_dtheta_per_m
    assert "var_dtheta_per_m" in est.summary()
    with pytest.raises(ValueError, match="model_horizon_s"):
        estimate_noise(log, model_horizon_s=-1.0)


def _turn_rate_log(sd: float, tau: float, white_var: float, scale: float,
                   truth_heading_sd: float = 0.0, n: int = 30000, dt: float = 0.02,
                   seed: int = 0) -> SLAMLog:
    """A log whose true turns are the odometry's times ``1 + scale`` plus a Gauss-Markov
    turn-rate error (sd, tau) and white noise, its true headings optionally noisy."""
    rng = np.random.default_rng(seed)
    odo = np.column_stack([np.full(n, 0.004), np.zeros(n), rng.uniform(-0.01, 0.01, n)])
    odo[5000:5500] = 0.0  # a pause: no motion, no error
    a = math.exp(-dt / tau)
    beta = np.zeros(n)
    for t in range(1, n):
        beta[t] = a * beta[t - 1] + sd * math.sqrt(1.0 - a * a) * rng.standard_normal()
    moving = np.abs(odo).sum(axis=1) > 0.0
    true_inc = odo.copy()
    true_inc[:, 2] = odo[:, 2] * (1.0 + scale) + np.where(
        moving, beta * dt + math.sqrt(white_var) * rng.standard_normal(n), 0.0)
    poses = np.zeros((n + 1, 3))
    for t in range(n):
        poses[t + 1] = compose_poses(poses[t : t + 1], true_inc[t : t + 1])[0]
    poses[:, 2] = wrap_angle(poses[:, 2] + truth_heading_sd * rng.standard_normal(n + 1))
    return SLAMLog(odo, np.array([3]), np.array([1.0]), np.array([0.1]), np.array([0]), dt=dt,
                   true_poses=poses, true_landmarks=np.array([[1.0, 0.5]]),
                   true_landmark_ids=np.array([0]))


def test_turn_rate_noise_fit_recovers_a_gauss_markov_process():
    log = _turn_rate_log(0.03, 2.0, 1e-5, -0.04)
    fit = turn_rate_noise_fit(log)
    assert fit.sd == pytest.approx(0.03, rel=0.2)
    assert fit.time_constant_s == pytest.approx(2.0, rel=0.35)
    assert fit.white_var == pytest.approx(1e-5, rel=0.2)
    assert fit.scale_error == pytest.approx(-0.04, abs=0.01)
    assert fit.autocovariance[0] > fit.autocovariance[5] > fit.autocovariance[20] > 0.0
    # White noise in the ground truth's headings (motion capture) reaches lag 1 only: the
    # process is fitted as before, the white remainder takes the rest.
    noisy = turn_rate_noise_fit(_turn_rate_log(0.03, 2.0, 1e-5, -0.04, truth_heading_sd=0.003))
    assert noisy.sd == pytest.approx(fit.sd, rel=0.1)
    assert noisy.time_constant_s == pytest.approx(fit.time_constant_s, rel=0.2)
    # the truth's noise at both ends of a 10-step window, per step
    assert noisy.white_var - fit.white_var == pytest.approx(2 * 0.003**2 / 10, rel=0.5)
    # estimate_noise reports it and apply(motion_model=True) hands it to the smoother.
    est = estimate_noise(log)
    assert est.turn_rate_noise_sd == fit.sd
    assert "turn-rate error" in est.summary() and "--turn-rate-noise" in est.command_line()
    # (the log has one measurement: R set by hand)
    p = replace(est, range_sd=0.1, bearing_sd=0.01).apply(SLAMParams.paper(), motion_model=True)
    assert p.turn_rate_noise_sd == fit.sd
    assert p.turn_rate_noise_time_constant_s == fit.time_constant_s
    assert with_noise(p, motion_sd=(0.001, 0.001, 0.001)).turn_rate_noise_sd == 0.0


def test_turn_rate_noise_fit_needs_truth_and_a_long_enough_log():
    short = _turn_rate_log(0.03, 2.0, 0.0, 0.0, n=1000)
    with pytest.raises(ValueError, match="windows of 0.2 s, too few for lags up to 6 s"):
        turn_rate_noise_fit(short)
    with pytest.raises(ValueError, match="max_lag_s must be > 0, got -1"):
        turn_rate_noise_fit(short, max_lag_s=-1.0)
    short.true_poses = None
    with pytest.raises(ValueError, match="needs a log with true poses"):
        turn_rate_noise_fit(short)
    # estimate_noise still fits the rest of a short log
    est = estimate_noise(_white_noise_log((1e-6, 1e-6, 1e-6), n=200))
    assert est.turn_rate_noise_sd == 0.0 and est.var_dtheta > 0.0


def test_estimate_noise_needs_ground_truth():
    log = _white_noise_log((1e-6, 1e-6, 1e-6), n=50)
    log.true_landmarks = None
    with pytest.raises(ValueError, match="true landmarks"):
        estimate_noise(log)
    with pytest.raises(ValueError, match="horizon_s"):
        estimate_noise(_white_noise_log((1e-6, 1e-6, 1e-6), n=50), horizon_s=0.0)


def test_with_noise_sets_r_and_keeps_the_gate():
    p = with_noise(SLAMParams.paper(), 0.1, 0.02, (0.001, 0.002, 0.003))
    assert (p.var_range, p.var_bearing) == pytest.approx((0.01, 4e-4))
    assert p.p0 == pytest.approx(p0_from_mahalanobis(DEFAULT_GATE_D2, 0.01, 4e-4))
    assert p.motion_variances == pytest.approx([1e-6, 4e-6, 9e-6])
    with pytest.raises(ValueError, match="both"):
        with_noise(SLAMParams.paper(), 0.1)
    with pytest.raises(ValueError, match="range_sd"):
        with_noise(SLAMParams.paper(), -0.1, 0.1)


def test_tum_rows_and_file():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2], [0.5, -1.0, -math.pi]])
    rows = tum_rows([0.0, 0.5, 1.0], poses)
    np.testing.assert_allclose(rows[1], [0.5, 1.0, 2.0, 0.0, 0.0, 0.0, math.sqrt(0.5),
                                         math.sqrt(0.5)])
    np.testing.assert_allclose(np.linalg.norm(rows[:, 4:], axis=1), 1.0)
    np.testing.assert_allclose(2 * np.arctan2(rows[:, 6], rows[:, 7]), poses[:, 2])


def test_trajectory_errors_match_hand_computation(tmp_path):
    pytest.importorskip("evo", reason="the eval extra (evo) is not installed")
    t = np.linspace(0.0, 20.0, 201)
    truth = np.column_stack([0.1 * t, np.sin(0.2 * t), np.full_like(t, 0.3)])
    est = truth.copy()
    est[:, 0] += 0.05
    est[100:, 1] += 0.2
    err = trajectory_errors(t, est, truth, rpe_delta_m=0.5)
    d = np.hypot(est[:, 0] - truth[:, 0], est[:, 1] - truth[:, 1])
    assert err["mean_position_error_m"] == pytest.approx(d.mean())
    assert err["ape_rmse_m"] == pytest.approx(np.sqrt(np.mean(d * d)))
    assert err["position_rmse_m"] == pytest.approx(err["ape_rmse_m"])
    assert err["ape_max_m"] == pytest.approx(d.max())
    # Only the pairs that straddle the jump at pose 100 have a relative error.
    assert 0.0 < err["rpe_trans_rmse_m"] < 0.2 and err["rpe_rot_rmse_deg"] < 1e-6
    same = trajectory_errors(t, truth, truth)
    assert same["ape_rmse_m"] < 1e-12 and same["rpe_trans_rmse_m"] < 1e-9
    write_tum(tmp_path / "a.tum", t, est)

    traj = file_interface.read_tum_trajectory_file(str(tmp_path / "a.tum"))
    np.testing.assert_allclose(traj.positions_xyz[:, :2], est[:, :2], atol=1e-6)


def test_se2_alignment_undoes_a_turned_frame():
    t = np.linspace(0.0, 30.0, 301)
    truth = np.column_stack([2.0 + 0.2 * t, np.sin(0.3 * t), 0.1 * t])
    phi = np.radians(16.0)
    c, s = np.cos(phi), np.sin(phi)
    est = truth.copy()  # the same path in a frame turned by 16 deg about (1, -2), shifted
    est[:, 0] = c * (truth[:, 0] - 1.0) - s * (truth[:, 1] + 2.0) + 1.3
    est[:, 1] = s * (truth[:, 0] - 1.0) + c * (truth[:, 1] + 2.0) - 2.0
    al = se2_alignment(est, truth)
    assert al["ape_aligned_rmse_m"] < 1e-9
    assert al["alignment_rotation_deg"] == pytest.approx(16.0)
    # the unaligned error is large; aligning a path onto itself changes nothing
    assert np.hypot(*(est[:, :2] - truth[:, :2]).T).mean() > 0.5
    same = se2_alignment(truth, truth)
    assert same["ape_aligned_rmse_m"] < 1e-12 and same["alignment_rotation_deg"] < 1e-9
    assert same["alignment_translation_m"] < 1e-12


def test_se2_alignment_is_the_least_squares_fit():
    rng = np.random.default_rng(3)
    truth = np.column_stack([rng.uniform(-5, 5, (50, 2)), np.zeros(50)])
    est = truth + np.column_stack([rng.normal(0.0, 0.1, (50, 2)), np.zeros(50)])
    best = se2_alignment(est, truth)["ape_aligned_rmse_m"]
    for dphi in (-0.01, 0.01):  # a nearby rotation (with its best translation) fits worse
        c, s = np.cos(dphi), np.sin(dphi)
        turned = est.copy()
        turned[:, 0], turned[:, 1] = c * est[:, 0] - s * est[:, 1], s * est[:, 0] + c * est[:, 1]
        shifted = turned[:, :2] + (truth[:, :2].mean(0) - turned[:, :2].mean(0))
        assert np.sqrt(np.mean(np.sum((shifted - truth[:, :2]) ** 2, axis=1))) > best
    with pytest.raises(ValueError, match=r"estimate \(50, 3\) and truth \(49, 3\)"):
        se2_alignment(est, truth[:49])


def test_se2_alignment_agrees_with_evo():
    pytest.importorskip("evo", reason="the eval extra (evo) is not installed")
    import copy

    from acslam_gym.slam.evaluation import _evo_trajectory

    t = np.linspace(0.0, 20.0, 201)
    truth = np.column_stack([0.1 * t, np.sin(0.2 * t), 0.05 * t])
    est = truth.copy()
    est[:, 0] += 0.03 * t
    est[:, 1] += 0.2 * np.cos(0.1 * t)
    ref_traj, est_traj = _evo_trajectory(t, truth), _evo_trajectory(t, est)
    aligned = copy.deepcopy(est_traj)
    aligned.align(ref_traj, correct_scale=False)
    d = np.linalg.norm(aligned.positions_xyz - ref_traj.positions_xyz, axis=1)
    assert se2_alignment(est, truth)["ape_aligned_rmse_m"] == pytest.approx(
        float(np.sqrt(np.mean(d * d))), rel=1e-6)


def test_map_errors_one_to_one():
    true = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 5.0]])
    est = np.array([[0.1, 0.0], [0.0, 0.2], [5.0, 0.3]])  # a duplicate of landmark 0
    m = map_errors(est, true)
    assert m["estimated_landmarks"] == 3 and m["true_landmarks"] == 3
    assert m["nearest_match_m"] == pytest.approx((0.1 + 0.2 + 0.3) / 3)
    # One-to-one: one of the two copies must take the far landmark (0, 5).
    assert m["hungarian_mean_m"] == pytest.approx((0.1 + np.hypot(0.0, 4.8) + 0.3) / 3)
    m = map_errors(est[:2], true)
    assert m["unmatched_true"] == 1 and m["unmatched_estimated"] == 0
    assert m["landmark_ratio"] == pytest.approx(2 / 3)
    assert map_errors(est, None)["true_landmarks"] is None


def test_replay_all_robots_seeds_noise_options_and_table(sim_dir, tmp_path):
    out = tmp_path / "out"
    assert replay_main(["--format", "mrclam", "--dataset-dir", str(sim_dir), "--all-robots",
                        "--filters", "fastslam2,acslam", "--seeds", "2", "--max-steps",
                        "1500", "--measurement-noise", "0.1", "0.015", "--motion-noise",
                        "0.001", "0.0003", "0.004", "--out", str(out)]) == 0
    doc = json.loads((out / "results.json").read_text())
    assert len(doc["runs"]) == 2 * 2 * 2
    assert {(r["robot"], r["filter"]) for r in doc["summary"]} == {
        (1, "fastslam2"), (1, "acslam"), (2, "fastslam2"), (2, "acslam"), ("all", "fastslam2"),
        ("all", "acslam")}
    # mean and 95 % CI over the seeds per log; over the robots' means in the "all" rows
    rows = {(r["robot"], r["filter"]): r for r in doc["summary"]}
    per_seed = [r["rmse_over_odometry"] for r in doc["runs"]
                if r["robot"] == 1 and r["filter"] == "acslam"]
    row = rows[(1, "acslam")]
    assert row["rmse_over_odometry"] == pytest.approx(np.mean(per_seed))
    low, high = row["rmse_over_odometry_ci95"]
    assert low < row["rmse_over_odometry"] < high
    pooled = rows[("all", "acslam")]
    assert pooled["runs"] == 4 and pooled["rmse_over_odometry"] == pytest.approx(
        np.mean([rows[(k, "acslam")]["rmse_over_odometry"] for k in (1, 2)]))
    run = doc["runs"][0]
    assert run["params"]["var_range"] == pytest.approx(0.01)
    assert run["params"]["var_dtheta"] == pytest.approx(1.6e-5)
    keys = ["mean_position_error_m", "odometry_rmse_m", "rmse_over_odometry",
            "hungarian_mean_m"] + (["ape_rmse_m", "rpe_trans_rmse_m"] if HAVE_EVO else [])
    for key in keys:
        assert run[key] is not None and np.isfinite(run[key])
    assert run["true_landmarks"] == 15
    # Two seeds differ; each one is reproducible.
    seeds = [r for r in doc["runs"] if r["robot"] == 1 and r["filter"] == "acslam"]
    assert seeds[0]["rmse_m"] != seeds[1]["rmse_m"]
    assert pooled["logs"] == 2 and pooled["rmse_over_odometry_detectable"] == pytest.approx(
        detectable_difference(pooled["rmse_over_odometry_sd"], 2))
    table = (out / "results.md").read_text()
    assert table.count("\n") == 2 + 6 + 2 and "acslam" in table and "| all |" in table
    assert "smallest shift" in table and "acslam" in table.splitlines()[-1]
    assert (out / "tum" / f"{sim_dir.name}_robot2_groundtruth.tum").is_file()
    assert len(list((out / "runs").glob("*.json"))) == 8 and not (out / "replay.json").exists()


def test_replay_estimate_noise_prints_and_writes(sim_dir, tmp_path, capsys):
    assert replay_main(["--format", "mrclam", "--dataset-dir", str(sim_dir), "--robot", "2",
                        "--estimate-noise", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert "range sd" in text and "--motion-noise" in text
    doc = json.loads((tmp_path / "noise.json").read_text())
    est = doc["estimates"][0]
    assert est["robot"] == 2 and est["range_sd"] == pytest.approx(0.1, abs=0.03)


def test_sim_config_validation():
    with pytest.raises(ValueError, match="n_robots"):
        MRCLAMSimConfig(n_robots=6)
    cfg = replace(SIM, duration_s=20.0, n_robots=1)
    landmarks, robots = simulate_robots(cfg, seed=1)
    pairwise = np.hypot(*(landmarks[:, None] - landmarks[None]).transpose(2, 0, 1))
    assert pairwise[np.triu_indices(15, 1)].min() >= cfg.landmark_spacing
    assert robots[0].odometry.shape[0] == 2000 and robots[0].groundtruth.shape[0] == 2001


def test_paired_ratio():
    from scipy import stats

    from acslam_gym.slam.evaluation import paired_ratio

    rng = np.random.default_rng(3)
    ref = rng.uniform(0.05, 0.2, 30)
    err = ref * np.exp(rng.normal(np.log(0.6), 0.2, 30))
    out = paired_ratio(err, ref)
    lr = np.log(err / ref)
    half = stats.t.ppf(0.975, 29) * lr.std(ddof=1) / np.sqrt(30)
    assert out["ratio"] == pytest.approx(np.exp(lr.mean()))
    assert out["ci_low"] == pytest.approx(np.exp(lr.mean() - half))
    assert out["ci_low"] < 0.6 < out["ci_high"] and out["ci_high"] < 1.0
    assert out["ratio_of_means"] == pytest.approx(err.mean() / ref.mean())
    # The detectable effect: about 2.8 standard errors of the mean log ratio.
    se = lr.std(ddof=1) / np.sqrt(30)
    assert np.log(out["detectable_ratio"]) == pytest.approx(
        -(stats.t.ppf(0.975, 29) + stats.t.ppf(0.8, 29)) * se)
    with pytest.raises(ValueError, match="paired"):
        paired_ratio([0.1], [0.2])
    with pytest.raises(ValueError, match="> 0"):
        paired_ratio([0.1, 0.0], [0.2, 0.1])


def test_particles_for_heading_coverage_follows_the_motion_model(sim_dir):
    logs = [load_mrclam_log(sim_dir, r) for r in (1, 2)]
    params = SLAMParams.mrclam()
    c = particles_for_heading_coverage(logs, params, quantile=0.99)
    # by default all but about one stretch per log are covered
    d = particles_for_heading_coverage(logs, params)
    assert d["quantile"] == pytest.approx(1.0 - 2 / d["stretches"])
    p = math.erf(math.sqrt(params.var_bearing) / (math.sqrt(2.0) * c["heading_sd_rad"]))
    assert c["p"] == pytest.approx(p) and c["gap_s"] > 0.0
    assert c["particles"] == pytest.approx(math.log(0.05) / math.log(1.0 - p))
    # a longer stretch, a noisier motion model or more confidence ask for more particles
    assert d["particles"] >= c["particles"]
    noisier = replace(params, var_dtheta_per_m=4 * params.var_dtheta_per_m)
    assert particles_for_heading_coverage(logs, noisier, 0.99)["particles"] > c["particles"]
    assert particles_for_heading_coverage(logs, params, 0.99, confidence=0.99)["particles"] > \
        c["particles"]
    with pytest.raises(ValueError, match="quantile and confidence"):
        particles_for_heading_coverage(logs, params, quantile=1.0)


def test_replay_summary_only_and_population(sim_dir, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert replay_main(["--format", "mrclam", "--dataset-dir", str(sim_dir), "--robot", "1",
                        "--filter", "acslam", "--particles", "6", "--population", "5", "8",
                        "--max-steps", "300", "--summary-only", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["results.json", "results.md"]
    run = json.loads((out / "results.json").read_text())["runs"][0]
    assert (run["params"]["m_min"], run["params"]["m_max"], run["particles"]) == (5, 8, 6)
    assert run["ape_rmse_m"] is None and run["rmse_over_odometry"] > 0.0
    assert replay_main(["--format", "mrclam", "--dataset-dir", str(sim_dir), "--filter",
                        "acslam", "--population", "9", "3", "--out", str(tmp_path / "x")]) == 2
    assert "m_min must be <= m_max" in capsys.readouterr().err
    # the smoother's turn-rate error process: set after --motion-noise, checked
    out = tmp_path / "tr"
    assert replay_main(["--format", "mrclam", "--dataset-dir", str(sim_dir), "--robot", "1",
                        "--filter", "smoother", "--max-steps", "1500", "--motion-noise",
                        "0.001", "0.0003", "0.004", "--turn-rate-noise", "0.03", "2",
                        "--summary-only", "--out", str(out)]) == 0
    run = json.loads((out / "results.json").read_text())["runs"][0]
    assert run["params"]["turn_rate_noise_sd"] == 0.03
    assert run["params"]["turn_rate_noise_time_constant_s"] == 2.0
    assert replay_main(["--format", "mrclam", "--dataset-dir", str(sim_dir), "--filter",
                        "smoother", "--turn-rate-noise", "0.03", "0",
                        "--out", str(tmp_path / "y")]) == 2
    assert "turn_rate_noise_time_constant_s must be > 0 s" in capsys.readouterr().err


def _turn_rate_errors(robot, dt: float) -> np.ndarray:
    """True minus commanded turn rate (rad/s) at every odometry step of a simulated robot."""
    true_w = wrap_angle(np.diff(robot.groundtruth[:, 3])) / dt
    return true_w - robot.odometry[:, 2]


def test_noise_time_constant_keeps_the_long_run_drift():
    base = MRCLAMSimConfig()
    dt = 1.0 / base.odometry_rate_hz
    rng = np.random.default_rng(0)
    drifts = {}
    for tau in (base.noise_time_constant_s, 0.5, 0.0):
        cfg = base.with_noise_time_constant(tau)
        assert cfg.noise_time_constant_s == tau
        a = math.exp(-dt / tau) if tau > 0 else 0.0
        b = math.sqrt(1.0 - a * a)
        # the recurrence of _drive, 600 sequences of 60 s: the integrated turn-rate error
        eps = rng.standard_normal((600, 6000))
        n = np.zeros(600)
        total = np.zeros(600)
        for k in range(eps.shape[1]):
            n = a * n + b * eps[:, k]
            total += cfg.w_noise_sd * n * dt
        drifts[tau] = total.var()
    assert base.with_noise_time_constant(2.0).w_noise_sd == pytest.approx(base.w_noise_sd)
    assert drifts[0.5] == pytest.approx(drifts[2.0], rel=0.15)
    assert drifts[0.0] == pytest.approx(drifts[2.0], rel=0.15)
    with pytest.raises(ValueError, match="got -1"):
        base.with_noise_time_constant(-1.0)
    with pytest.raises(ValueError, match="noise_time_constant_s"):
        MRCLAMSimConfig(noise_time_constant_s=-0.1)
    with pytest.raises(ValueError, match="scale error"):
        MRCLAMSimConfig(w_scale_sd=-0.01)


def test_white_odometry_noise_and_exact_scales_reach_the_recording(tmp_path):
    from acslam_gym.scripts.mrclam_sim import main as sim_main

    dt = 1.0 / SIM.odometry_rate_hz
    cfg = replace(SIM, duration_s=60.0, n_robots=1)
    _, (correlated,) = simulate_robots(cfg, seed=2)
    white_cfg = replace(cfg, v_scale_sd=0.0, w_scale_sd=0.0).with_noise_time_constant(0.0)
    _, (white,) = simulate_robots(white_cfg, seed=2)

    def lag1(e: np.ndarray) -> float:
        e = e[np.abs(e) > 1e-12]  # moving: the noise is added only then
        e = e - e.mean()
        return float(e[1:] @ e[:-1] / (e @ e))

    assert lag1(_turn_rate_errors(correlated, dt)) > 0.9  # time constant 2 s at 100 Hz
    assert abs(lag1(_turn_rate_errors(white, dt))) < 0.1
    out = tmp_path / "white"
    assert sim_main(["--out", str(out), "--duration", "20", "--robots", "1", "--seed", "2",
                     "--odometry-noise-time-constant", "0", "--odometry-scale-sd", "0", "0"]) == 0
    assert load_mrclam_log(out, 1).n_steps > 0
    with pytest.raises(SystemExit) as err:
        sim_main(["--out", str(out), "--odometry-scale-sd", "-0.1", "0"])
    assert err.value.code == 2
