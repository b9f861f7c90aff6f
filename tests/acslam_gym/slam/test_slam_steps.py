"""Step functions of the FastSLAM family against hand-worked values and references."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import multivariate_normal

from acslam_gym.angles import wrap_angle
from acslam_gym.slam import steps

R = np.diag([1e-4, np.radians(1.0) ** 2])


def random_spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    a = rng.standard_normal((n, n))
    return scale * (a @ a.T + n * np.eye(n))


# -- motion model (Eq. 3) -------------------------------------------------------------------


def test_compose_hand_worked():
    pose = np.array([[1.0, 1.0, np.pi / 2]])
    np.testing.assert_allclose(steps.compose(pose, [1.0, 0.0, 0.0]), [[1.0, 2.0, np.pi / 2]],
                               atol=1e-12)
    np.testing.assert_allclose(steps.compose(pose, [0.0, 1.0, 0.0]), [[0.0, 1.0, np.pi / 2]],
                               atol=1e-12)
    turned = steps.compose(np.array([[0.0, 0.0, 3.0]]), [0.0, 0.0, 0.5])
    assert turned[0, 2] == pytest.approx(wrap_angle(3.5))


def test_sample_motion_without_noise_is_the_odometry():
    rng = np.random.default_rng(0)
    poses = rng.uniform(-1, 1, (5, 3))
    odo = np.array([0.1, -0.02, 0.05])
    out = steps.sample_motion(poses, odo, [0.0, 0.0, 0.0], rng)
    np.testing.assert_allclose(out, steps.compose(poses, odo))


def test_sample_motion_statistics_match_motion_covariance():
    rng = np.random.default_rng(1)
    n = 200_000
    pose = np.array([0.3, -0.2, 0.8])
    var = np.array([4e-4, 1e-4, 9e-4])
    odo = np.array([0.1, 0.0, 0.02])
    out = steps.sample_motion(np.tile(pose, (n, 1)), odo, var, rng)
    mean = steps.compose(pose[None], odo)[0]
    np.testing.assert_allclose(out.mean(axis=0), mean, atol=3e-4)
    cov = np.cov((out - mean).T)
    expected = steps.motion_covariance(pose[None], var)[0]
    np.testing.assert_allclose(cov, expected, atol=2e-5)


# -- measurement model (Eq. 4) and Jacobians (Eq. 7, 10) ---------------------------------


def test_predict_measurement_hand_worked():
    z = steps.predict_measurement([0.0, 0.0, 0.0], [3.0, 4.0])
    np.testing.assert_allclose(z, [5.0, math.atan2(4.0, 3.0)])
    z = steps.predict_measurement([1.0, 2.0, np.pi / 2], [[1.0, 3.0], [0.0, 2.0]])
    np.testing.assert_allclose(z, [[1.0, 0.0], [1.0, np.pi / 2]], atol=1e-12)


def test_jacobians_hand_worked():
    h = steps.jacobian_landmark([0.0, 0.0, 0.0], [3.0, 4.0])
    np.testing.assert_allclose(h, [[0.6, 0.8], [-0.16, 0.12]])
    hs = steps.jacobian_pose([0.0, 0.0, 0.0], [3.0, 4.0])
    np.testing.assert_allclose(hs, [[-0.6, -0.8, 0.0], [0.16, -0.12, -1.0]])


def _numeric_jacobian(fun, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(x.shape[0]):
        dx = np.zeros_like(x)
        dx[i] = eps
        diff = fun(x + dx) - fun(x - dx)
        diff[1] = wrap_angle(diff[1])
        cols.append(diff / (2 * eps))
    return np.stack(cols, axis=-1)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    pose = np.array([*rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi)])
    lm = pose[:2] + rng.uniform(0.2, 2.0) * np.array(
        [np.cos(a := rng.uniform(-np.pi, np.pi)), np.sin(a)])
    num_lm = _numeric_jacobian(lambda l: steps.predict_measurement(pose, l), lm)
    num_pose = _numeric_jacobian(lambda p: steps.predict_measurement(p, lm), pose)
    np.testing.assert_allclose(steps.jacobian_landmark(pose, lm), num_lm, atol=1e-6)
    np.testing.assert_allclose(steps.jacobian_pose(pose, lm), num_pose, atol=1e-6)


def test_linearise_matches_the_separate_functions():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-1, 1, (20, 3)) * [1, 1, np.pi]
    lms = rng.uniform(-2, 2, (20, 2))
    z = np.array([0.7, 2.9])
    nu, h_lm, h_s = steps.linearise(poses, lms, z)
    np.testing.assert_allclose(nu, steps.innovation(z, steps.predict_measurement(poses, lms)),
                               atol=1e-12)
    np.testing.assert_allclose(h_lm, steps.jacobian_landmark(poses, lms))
    np.testing.assert_allclose(h_s, steps.jacobian_pose(poses, lms))


def test_landmark_at_zero_range_gives_finite_values():
    pose = np.array([1.0, 1.0, 0.3])
    lm = np.array([1.0, 1.0])
    assert np.isfinite(steps.predict_measurement(pose, lm)).all()
    assert np.isfinite(steps.jacobian_landmark(pose, lm)).all()
    assert np.isfinite(steps.jacobian_pose(pose, lm)).all()
    ll = steps.association_log_likelihood(pose, lm, np.eye(2) * 1e-4, np.array([0.5, 0.1]), R,
                                          np.eye(3) * 1e-5)
    assert np.isfinite(ll)


def test_innovation_wraps_the_bearing():
    nu = steps.innovation([1.0, 3.1], [0.5, -3.1])
    np.testing.assert_allclose(nu, [0.5, wrap_angle(6.2)])


# -- innovation covariance (Eq. 6) and likelihood (Eq. 5) -------------------------------


def test_innovation_covariance_hand_worked():
    v = steps.innovation_covariance(np.eye(2), np.diag([1.0, 2.0]), np.diag([0.1, 0.2]))
    np.testing.assert_allclose(v, np.diag([1.1, 2.2]))
    h_s = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    v = steps.innovation_covariance(np.eye(2), np.eye(2), np.zeros((2, 2)), h_s,
                                    np.diag([3.0, 5.0, 7.0]))
    np.testing.assert_allclose(v, np.diag([4.0, 8.0]))


def test_likelihood_matches_scipy():
    rng = np.random.default_rng(4)
    for _ in range(10):
        v = random_spd(rng, 2, 0.01)
        nu = rng.standard_normal(2) * 0.1
        expected = multivariate_normal(np.zeros(2), v).logpdf(nu)
        assert steps.log_likelihood(nu, v) == pytest.approx(expected, rel=1e-10)
        assert steps.likelihood(nu, v) == pytest.approx(math.exp(expected), rel=1e-10)


def test_likelihood_hand_worked():
    # V = I, nu = 0: 1 / (2 pi).
    assert steps.likelihood([0.0, 0.0], np.eye(2)) == pytest.approx(1.0 / (2.0 * math.pi))
    assert steps.likelihood([1.0, 0.0], np.eye(2)) == pytest.approx(
        math.exp(-0.5) / (2.0 * math.pi))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_fused_association_likelihood_equals_the_composition(seed, with_pose):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-1, 1, (6, 2)), rng.uniform(-np.pi, np.pi, 6)])
    lms = poses[:, None, :2] + rng.uniform(-1.5, 1.5, (6, 5, 2))
    sig = np.stack([[random_spd(rng, 2, 1e-4) for _ in range(5)] for _ in range(6)])
    pose_cov = np.stack([random_spd(rng, 3, 1e-5) for _ in range(6)]) if with_pose else None
    z = np.array([rng.uniform(0.1, 1.5), rng.uniform(-np.pi, np.pi)])
    fused = steps.association_log_likelihood(
        poses[:, None, :], lms, sig, z, R, None if pose_cov is None else pose_cov[:, None])
    nu = steps.innovation(z, steps.predict_measurement(poses[:, None, :], lms))
    h = steps.jacobian_landmark(poses[:, None, :], lms)
    hs = steps.jacobian_pose(poses[:, None, :], lms)
    v = steps.innovation_covariance(h, sig, R, hs if with_pose else None,
                                    None if pose_cov is None else pose_cov[:, None])
    np.testing.assert_allclose(fused, steps.log_likelihood(nu, v), rtol=1e-9, atol=1e-9)


def test_sensor_footprint_matches_predicted_measurement():
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-1, 1, (50, 2)), rng.uniform(-np.pi, np.pi, 50)])
    lms = rng.uniform(-3, 3, (50, 40, 2))
    for half_fov in (np.pi / 2, np.pi / 2 + 0.05, 0.4, np.pi):
        z = steps.predict_measurement(poses[:, None, :], lms)
        expected = (z[..., 0] <= 1.1) & (np.abs(z[..., 1]) <= half_fov)
        got = steps.in_sensor_footprint(poses[:, None, :], lms, 1.1, half_fov)
        np.testing.assert_array_equal(got, expected)


# -- pose refinement (Eq. 8-9) ---------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_refine_pose_equals_literal_eq_8_9(seed):
    rng = np.random.default_rng(seed)
    m = 4
    mean = np.column_stack([rng.uniform(-1, 1, (m, 2)), rng.uniform(-1, 1, m)])
    cov = np.stack([random_spd(rng, 3, 1e-4) for _ in range(m)])
    h_s = rng.standard_normal((m, 2, 3))
    v = np.stack([random_spd(rng, 2, 1e-3) for _ in range(m)])
    nu = rng.standard_normal((m, 2)) * 0.01
    got_mean, got_cov = steps.refine_pose(mean, cov, h_s, v, nu)
    for i in range(m):
        v_inv = np.linalg.inv(v[i])
        sigma = np.linalg.inv(h_s[i].T @ v_inv @ h_s[i] + np.linalg.inv(cov[i]))  # Eq. 8
        mu = sigma @ h_s[i].T @ v_inv @ nu[i] + mean[i]  # Eq. 9
        np.testing.assert_allclose(got_cov[i], sigma, rtol=1e-6, atol=1e-14)
        np.testing.assert_allclose(got_mean[i, :2], mu[:2], rtol=1e-8, atol=1e-12)
        assert got_mean[i, 2] == pytest.approx(wrap_angle(mu[2]), abs=1e-12)


def test_refine_pose_with_zero_motion_noise_keeps_the_pose():
    mean = np.array([[1.0, 2.0, 0.5]])
    h_s = steps.jacobian_pose(mean, np.array([[1.5, 2.5]]))
    new_mean, new_cov = steps.refine_pose(mean, np.zeros((1, 3, 3)), h_s, R[None],
                                          np.array([[0.01, 0.02]]))
    np.testing.assert_allclose(new_mean, mean)
    np.testing.assert_allclose(new_cov, 0.0)


# -- landmark EKF (Eq. 11-13) and initialisation ----------------------------------------


def test_ekf_update_hand_worked():
    mean, cov = steps.ekf_update(np.array([[1.0, 2.0]]), np.eye(2)[None], np.eye(2)[None],
                                 2.0 * np.eye(2)[None], np.eye(2), np.array([[1.0, 0.0]]))
    np.testing.assert_allclose(mean, [[1.5, 2.0]])
    np.testing.assert_allclose(cov, 0.5 * np.eye(2)[None])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_ekf_update_equals_standard_and_information_forms(seed):
    rng = np.random.default_rng(seed)
    sigma = random_spd(rng, 2, 1e-3)
    h = rng.standard_normal((2, 2)) + 2 * np.eye(2)
    rn = random_spd(rng, 2, 1e-4)
    v = h @ sigma @ h.T + rn
    nu = rng.standard_normal(2) * 0.01
    mean, cov = steps.ekf_update(np.zeros((1, 2)), sigma[None], h[None], v[None], rn, nu[None])
    k = sigma @ h.T @ np.linalg.inv(v)  # Eq. 11
    np.testing.assert_allclose(mean[0], k @ nu, rtol=1e-9, atol=1e-15)  # Eq. 12
    np.testing.assert_allclose(cov[0], (np.eye(2) - k @ h) @ sigma, rtol=1e-7, atol=1e-15)
    info = np.linalg.inv(np.linalg.inv(sigma) + h.T @ np.linalg.inv(rn) @ h)
    np.testing.assert_allclose(cov[0], info, rtol=1e-7, atol=1e-15)


def test_init_landmark_is_the_inverse_of_g():
    rng = np.random.default_rng(6)
    poses = np.column_stack([rng.uniform(-1, 1, (10, 2)), rng.uniform(-np.pi, np.pi, 10)])
    z = np.column_stack([rng.uniform(0.1, 1.1, 10), rng.uniform(-1.5, 1.5, 10)])
    mean, cov = steps.init_landmark(poses, z, R)
    np.testing.assert_allclose(steps.predict_measurement(poses, mean), z, atol=1e-12)
    h_inv = np.linalg.inv(steps.jacobian_landmark(poses, mean))
    np.testing.assert_allclose(cov, h_inv @ R @ np.swapaxes(h_inv, -1, -2), rtol=1e-9,
                               atol=1e-16)
    assert (np.linalg.eigvalsh(cov) > 0).all()


def test_init_landmark_hand_worked():
    mean, cov = steps.init_landmark(np.array([1.0, 1.0, np.pi / 2]), np.array([2.0, 0.0]),
                                    np.diag([0.01, 0.04]))
    np.testing.assert_allclose(mean, [1.0, 3.0], atol=1e-12)
    # Range along +y, bearing spreads along x with r^2 * var_bearing = 0.16.
    np.testing.assert_allclose(cov, np.diag([0.16, 0.01]), atol=1e-12)


# -- weights, ESS (Eq. 14-15), population (Eq. 16), resampling ---------------------------


def test_effective_sample_size_limits():
    assert steps.effective_sample_size(np.zeros(16)) == pytest.approx(16.0)
    one_hot = np.full(16, -np.inf)
    one_hot[3] = 0.0
    assert steps.effective_sample_size(one_hot) == pytest.approx(1.0)


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=1, max_size=40))
def test_effective_sample_size_equals_eq_14_15_and_stays_in_range(log_w):
    lw = np.asarray(log_w)
    m = lw.shape[0]
    ess = steps.effective_sample_size(lw)
    w = np.exp(lw - lw.max())
    w /= w.sum()
    cv2 = np.mean((m * w - 1.0) ** 2)  # Eq. 15
    assert ess == pytest.approx(m / (1.0 + cv2), rel=1e-9)  # Eq. 14
    assert 1.0 <= ess <= m


def test_underflowing_and_broken_weights_reset_to_uniform():
    lw, w = steps.normalise_log_weights(np.full(8, -1e5))
    np.testing.assert_allclose(w, 1 / 8)
    for bad in (np.full(8, -np.inf), np.array([0.0, np.nan, 1.0]), np.array([np.inf, 0.0])):
        lw, w = steps.normalise_log_weights(bad)
        np.testing.assert_allclose(w, 1.0 / bad.shape[0])
        assert np.isfinite(lw).all()


def test_population_size_hand_worked():
    assert steps.population_size(16.0, 16, 10, 20) == 10
    assert steps.population_size(0.0, 16, 10, 20) == 20
    assert steps.population_size(8.0, 16, 10, 20) == 15
    assert steps.population_size(1.0, 16, 10, 20) == 19  # 19.375 rounds to 19


@settings(max_examples=100, deadline=None)
@given(st.floats(0, 40), st.integers(1, 40), st.integers(1, 15), st.integers(0, 15))
def test_population_size_stays_in_bounds(ess, m, m_min, extra):
    m_max = m_min + extra
    p = steps.population_size(min(ess, m), m, m_min, m_max)
    assert m_min <= p <= m_max


def test_low_variance_resample_hand_worked():
    rng = np.random.default_rng(0)
    np.testing.assert_array_equal(steps.low_variance_resample(np.ones(5), 5, rng), np.arange(5))
    np.testing.assert_array_equal(
        steps.low_variance_resample(np.array([0, 0, 1.0, 0]), 3, rng), [2, 2, 2])


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=30), st.integers(1, 40),
       st.integers(0, 2**32 - 1))
def test_low_variance_resample_counts_are_systematic(w, n_out, seed):
    w = np.asarray(w)
    if w.sum() <= 0:
        w = w + 1.0
    idx = steps.low_variance_resample(w, n_out, np.random.default_rng(seed))
    assert idx.shape == (n_out,) and (np.diff(idx) >= 0).all()
    counts = np.bincount(idx, minlength=w.shape[0])
    expected = n_out * w / w.sum()
    assert (np.abs(counts - expected) < 1.0 + 1e-9).all()
    assert (counts[w == 0] == 0).all()


def test_low_variance_resample_uses_the_generator():
    w = np.random.default_rng(1).random(10)
    a = steps.low_variance_resample(w, 10, np.random.default_rng(7))
    b = steps.low_variance_resample(w, 10, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="weights"):
        steps.low_variance_resample(np.zeros(3), 3, np.random.default_rng(0))


def test_cholesky_psd3_factorises_and_tolerates_zero_noise():
    rng = np.random.default_rng(8)
    cov = np.stack([random_spd(rng, 3) for _ in range(5)])
    chol = steps.cholesky_psd3(cov)
    np.testing.assert_allclose(chol @ np.swapaxes(chol, -1, -2), cov, rtol=1e-10)
    np.testing.assert_allclose(steps.cholesky_psd3(np.zeros((2, 3, 3))), 0.0)
    semi = np.diag([1e-4, 0.0, 2e-4])[None]
    chol = steps.cholesky_psd3(semi)
    np.testing.assert_allclose(chol @ np.swapaxes(chol, -1, -2), semi, atol=1e-18)
    mean = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(
        steps.sample_gaussian(mean, np.zeros((1, 3, 3)), np.random.default_rng(0)), mean)


# -- the component forms used by the filters equal the matrix forms ---------------------


def _random_pairs(seed: int, n: int = 12):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-1, 1, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    ang = rng.uniform(-np.pi, np.pi, n)
    lms = poses[:, :2] + rng.uniform(0.2, 1.5, (n, 1)) * np.column_stack([np.cos(ang),
                                                                             np.sin(ang)])
    sig = np.stack([random_spd(rng, 2, 1e-4) for _ in range(n)])
    pose_cov = np.stack([random_spd(rng, 3, 1e-5) for _ in range(n)])
    z = steps.predict_measurement(poses, lms) + rng.normal(0, 0.01, (n, 2))
    return poses, lms, sig, pose_cov, z


def _terms(poses, lms, sig, z, pose_cov=None):
    return steps.measurement_terms(poses[:, 0], poses[:, 1], poses[:, 2], lms[:, 0], lms[:, 1],
                                   sig[:, 0, 0], sig[:, 0, 1], sig[:, 1, 1], z.T, R, pose_cov)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_measurement_terms_equal_the_matrix_forms(seed):
    poses, lms, sig, pose_cov, z = _random_pairs(seed)
    t = _terms(poses, lms, sig, z, pose_cov)
    nu, h, hs = steps.linearise(poses, lms, z)
    np.testing.assert_allclose(np.column_stack([t.n0, t.n1]), nu, atol=1e-12)
    np.testing.assert_allclose(t.r, steps.predict_measurement(poses, lms)[:, 0], rtol=1e-12)
    v = steps.innovation_covariance(h, sig, R, hs, pose_cov)
    np.testing.assert_allclose(t.v00, v[:, 0, 0], rtol=1e-10)
    np.testing.assert_allclose(t.v01, v[:, 0, 1], rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(t.v11, v[:, 1, 1], rtol=1e-10)
    np.testing.assert_allclose(t.log_lik, steps.log_likelihood(nu, v), rtol=1e-10)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_refine_pose_terms_equals_refine_pose(seed):
    poses, lms, sig, pose_cov, z = _random_pairs(seed)
    mean, cov = steps.refine_pose_terms(poses, pose_cov, _terms(poses, lms, sig, z, pose_cov))
    nu, h, hs = steps.linearise(poses, lms, z)
    ref_mean, ref_cov = steps.refine_pose(poses, pose_cov, hs,
                                          steps.innovation_covariance(h, sig, R), nu)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-7, atol=1e-16)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_ekf_update_terms_equals_ekf_update(seed):
    poses, lms, sig, _, z = _random_pairs(seed)
    mean, cov = steps.ekf_update_terms(lms, sig, _terms(poses, lms, sig, z), R)
    nu, h, _ = steps.linearise(poses, lms, z)
    ref_mean, ref_cov = steps.ekf_update(lms, sig, h, steps.innovation_covariance(h, sig, R),
                                         R, nu)
    np.testing.assert_allclose(mean, ref_mean, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(cov, ref_cov, rtol=1e-8, atol=1e-16)
    np.testing.assert_array_equal(cov, np.swapaxes(cov, -1, -2))


# -- a step's observations at once -------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_pair_terms_innovations_and_likelihood_equal_measurement_terms(seed, with_pose):
    poses, lms, sig, pose_cov, z = _random_pairs(seed)
    pc = pose_cov if with_pose else None
    t = steps.pair_terms(poses[:, 0], poses[:, 1], poses[:, 2], lms[:, 0], lms[:, 1],
                         sig[:, 0, 0], sig[:, 0, 1], sig[:, 1, 1], R, pc)
    ref = _terms(poses, lms, sig, z, pc)
    ref_v = _terms(poses, lms, sig, z)
    np.testing.assert_allclose(t.r, ref.r, rtol=1e-14)
    np.testing.assert_allclose([t.v00, t.v01, t.v11], [ref_v.v00, ref_v.v01, ref_v.v11],
                               rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose([t.l00, t.l01, t.l11], [ref.v00, ref.v01, ref.v11],
                               rtol=1e-10, atol=1e-14)
    # every measurement against every pair: (J, N); the diagonal is measurement_terms
    n0, n1 = steps.pair_innovations(poses[:, 2], t, z)
    assert n0.shape == n1.shape == (z.shape[0], z.shape[0])
    np.testing.assert_allclose(np.diagonal(n0), ref.n0, atol=1e-12)
    np.testing.assert_allclose(np.diagonal(n1), ref.n1, atol=1e-12)
    assert np.all(np.abs(n1) <= np.pi)
    ll = steps.pair_log_likelihood(n0, n1, t)
    np.testing.assert_allclose(np.diagonal(ll), ref.log_lik, rtol=1e-10)


def test_pair_innovations_wrap_the_bearing():
    t = steps.pair_terms(0.0, 0.0, np.pi - 0.01, -1.0, 0.02, 1e-4, 0.0, 1e-4, R)
    # landmark at ~179 degrees world, seen at bearing +0.03 from a heading of ~179.4 degrees
    n0, n1 = steps.pair_innovations(np.pi - 0.01, t, np.array([[1.0, 0.03]]))
    expected = wrap_angle(0.03 - (math.atan2(0.02, -1.0) - (np.pi - 0.01)))
    assert n1[0] == pytest.approx(expected, abs=1e-12)


def test_motion_covariance_sqrt_squares_to_the_covariance():
    poses = np.random.default_rng(2).uniform(-3, 3, (6, 3))
    for var in ([1e-5, 1e-5, 2e-5], [1e-5, 4e-6, 2e-5], [0.0, 0.0, 0.0]):
        c = steps.motion_covariance_sqrt(poses, var)
        np.testing.assert_allclose(c @ np.swapaxes(c, -1, -2),
                                   steps.motion_covariance(poses, var), atol=1e-20)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 5), st.booleans())
def test_refine_pose_joint_equals_sequential_updates(seed, n_obs, zero_noise):
    """The joint update of J measurements equals J sequential Eq. 8-9 updates at the same
    linearisation, and its likelihood is the chain-rule product of theirs; measurements
    with V^-1 = 0 take no part."""
    rng = np.random.default_rng(seed)
    m = 5
    mean = np.column_stack([rng.uniform(-1, 1, (m, 2)), rng.uniform(-3, 3, m)])
    c = np.stack([np.linalg.cholesky(random_spd(rng, 3, 1e-4)) for _ in range(m)])
    if zero_noise:
        c[:] = 0.0
    h = rng.normal(size=(m, n_obs, 2, 3))
    v = np.stack([[random_spd(rng, 2, 1e-3) for _ in range(n_obs)] for _ in range(m)])
    nu = rng.normal(0, 0.05, (m, n_obs, 2))
    use = rng.random((m, n_obs)) < 0.7
    v_inv = np.where(use[..., None, None], np.linalg.inv(v), 0.0)
    log_det_v = np.where(use, np.log(np.linalg.det(v)), 0.0)
    got_mean, got_cov, got_ll = steps.refine_pose_joint(mean, c, h, v_inv, nu, log_det_v)
    seq_mean, seq_cov, seq_ll = mean.copy(), c @ np.swapaxes(c, -1, -2), np.zeros(m)
    for j in range(n_obs):
        innov = nu[:, j] - np.einsum("mki,mi->mk", h[:, j], seq_mean - mean)
        s = h[:, j] @ seq_cov @ np.swapaxes(h[:, j], -1, -2) + v[:, j]
        new_mean, new_cov = steps.refine_pose(seq_mean, seq_cov, h[:, j], v[:, j], innov)
        u = use[:, j]
        seq_ll += np.where(u, steps.log_likelihood(innov, s), 0.0)
        seq_mean = np.where(u[:, None], new_mean, seq_mean)
        seq_cov = np.where(u[:, None, None], new_cov, seq_cov)
    np.testing.assert_allclose(got_mean[:, :2], seq_mean[:, :2], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(wrap_angle(got_mean[:, 2] - seq_mean[:, 2]), 0.0, atol=1e-10)
    np.testing.assert_allclose(got_cov, seq_cov, rtol=1e-7, atol=1e-14)
    np.testing.assert_allclose(got_ll, seq_ll, rtol=1e-9, atol=1e-9)
    diag = np.array([2e-3, 2e-3, 3e-3])
    by_vector = steps.refine_pose_joint(mean, diag, h, v_inv, nu, log_det_v)
    by_matrix = steps.refine_pose_joint(mean, np.tile(np.diag(diag), (m, 1, 1)), h, v_inv, nu,
                                        log_det_v)
    for a, b in zip(by_vector, by_matrix, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-18)
    only_mean = steps.refine_pose_joint(mean, c, h, v_inv, nu, with_cov=False)
    np.testing.assert_allclose(only_mean[0], got_mean, rtol=1e-12, atol=1e-15)
    assert only_mean[1] is None and only_mean[2] is None


def test_pair_terms_isotropic_pose_variance_equals_the_diagonal_covariance():
    poses, lms, sig, _, _ = _random_pairs(5)
    args = (poses[:, 0], poses[:, 1], poses[:, 2], lms[:, 0], lms[:, 1], sig[:, 0, 0],
            sig[:, 0, 1], sig[:, 1, 1], R)
    full = steps.pair_terms(*args, pose_cov=np.diag([2e-5, 2e-5, 3e-5]))
    iso = steps.pair_terms(*args, isotropic_pose_var=(2e-5, 3e-5))
    np.testing.assert_allclose([iso.l00, iso.l01, iso.l11], [full.l00, full.l01, full.l11],
                               rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(iso.log_norm, full.log_norm, rtol=1e-12)
