"""Each compiled kernel of acslam_gym.slam.kernels against the per-particle matrix-form
reference (acslam_gym.slam.reference), on random inputs; and whole filter runs of the two."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from slam_scenario import make_scenario

from acslam_gym.slam import SLAMLog, SLAMParams, kernels, make_filter, run_filter_on_log
from acslam_gym.slam import reference as ref

NAMES = ["fastslam1", "fastslam2", "ceslam", "acslam"]
R00, R11 = 1e-4, math.radians(1.0) ** 2
NOISE = np.diag([R00, R11])
FAST = settings(max_examples=60, deadline=None)

seeds = st.integers(0, 2**32 - 1)


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    a = rng.standard_normal((n, n)) * scale
    return a @ a.T + scale**2 * 0.1 * np.eye(n)


def _pose(rng: np.random.Generator) -> np.ndarray:
    return np.array([*rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)])


# -- Eq. 3 -----------------------------------------------------------------------------


@FAST
@given(seeds, st.integers(1, 1000), st.booleans())
def test_predict_eq3_equals_the_reference(seed, n, noise):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    odo, sd = rng.normal(0, 0.05, 3), np.sqrt([1e-5, 2e-5, 1.2e-5])
    eps = rng.standard_normal((n, 3)) if noise else np.zeros((0, 3))
    got = poses.copy()
    kernels.predict_eq3(got, n, odo, sd, eps)
    want = ref.compose(poses, odo + (sd * eps if noise else 0.0))
    np.testing.assert_allclose(got, want, atol=1e-12)
    assert (np.abs(got[:, 2]) <= np.pi).all()


@FAST
@given(seeds, st.booleans())
def test_motion_covariance_equals_the_reference(seed, isotropic):
    rng = np.random.default_rng(seed)
    var = np.array([1e-5, 1e-5 if isotropic else 3e-5, 1.2e-5])
    th = rng.uniform(-np.pi, np.pi)
    out = np.empty((3, 3))
    kernels.motion_covariance_eq3(th, var, out)
    np.testing.assert_allclose(out, ref.motion_covariance(th, var), atol=1e-18)


# -- Eq. 4-7, 10, 5 and the gate -------------------------------------------------------


@FAST
@given(seeds)
def test_measurement_eq4_7_and_eq5_equal_the_matrix_forms(seed):
    rng = np.random.default_rng(seed)
    pose, lm = _pose(rng), rng.uniform(-3, 3, 2)
    sigma, p = _spd(rng, 2, 0.05), _spd(rng, 3, 0.01)
    zr, zb, h00, h01, h10, h11, v00, v01, v11 = kernels.measurement_eq4_7(
        *pose, *lm, sigma[0, 0], sigma[0, 1], sigma[1, 1], R00, R11)
    z_hat = ref.predict_measurement(pose, lm)
    h_lm, h_s = ref.jacobians(pose, lm)
    v = h_lm @ sigma @ h_lm.T + NOISE
    assert zr == pytest.approx(z_hat[0], abs=1e-12)
    assert kernels.wrap(zb) == pytest.approx(z_hat[1], abs=1e-12)
    np.testing.assert_allclose([[h00, h01], [h10, h11]], h_lm, rtol=1e-12)
    np.testing.assert_allclose([[v00, v01], [v01, v11]], v, rtol=1e-10, atol=1e-18)
    e = kernels.pose_term_eq10(h00, h01, h10, h11, p)
    hph = h_s @ p @ h_s.T
    np.testing.assert_allclose([e[0], e[1], e[2]], [hph[0, 0], hph[0, 1], hph[1, 1]],
                               rtol=1e-10, atol=1e-18)
    nu = rng.normal(0, 0.05, 2)
    want = ref.log_likelihood(nu, v)
    assert kernels.log_likelihood_eq5(nu[0], nu[1], v00, v01, v11) == pytest.approx(want)
    parts = kernels.gaussian_eq5(v00, v01, v11)
    assert kernels.log_likelihood_from_eq5(nu[0], nu[1], *parts) == pytest.approx(want)


@settings(max_examples=200, deadline=None)
@given(seeds, st.floats(0.3, 3.0), st.floats(0.1, 3.2))
def test_in_gate_equals_eq4_inside_range_and_fov(seed, max_range, half_fov):
    rng = np.random.default_rng(seed)
    pose, lm = _pose(rng), rng.uniform(-3, 3, 2)
    z_hat = ref.predict_measurement(pose, lm)
    # away from the boundary, where round-off could decide either way
    assume_clear = (abs(z_hat[0] - max_range) > 1e-9 and abs(abs(z_hat[1]) - half_fov) > 1e-9)
    if assume_clear:
        got = kernels.in_gate(pose[0], pose[1], math.cos(pose[2]), math.sin(pose[2]), *lm,
                              max_range, min(half_fov, math.pi))
        assert got == ref.in_gate(pose, lm, max_range, min(half_fov, math.pi))


GATE_D2, NEW_D2, LOG_P0 = 13.8, 50.0, -20.0


def _association_inputs(rng: np.random.Generator, n_obs: int, n_cand: int, crowded: bool):
    """log Eq. 5 and d^2 of a random step: candidates with random V, observations near
    some of them (inside the gate), outliers beyond it, far ones (new landmarks); with
    ``crowded`` several observations land near one candidate."""
    log_norm = rng.uniform(-2.0, 6.0, n_cand)
    d2 = rng.choice([1.0, 10.0, 30.0, 200.0], (n_obs, n_cand)) * rng.uniform(0.05, 1.0,
                                                                            (n_obs, n_cand))
    if crowded and n_cand:
        d2[:, 0] = rng.uniform(0.0, GATE_D2, n_obs)  # every observation wants candidate 0
    ll = log_norm[None, :] - 0.5 * d2
    return np.ascontiguousarray(ll), np.ascontiguousarray(d2)


def _joint_value(ll, match, log_p0):
    return sum(ll[j, c] if c >= 0 else log_p0 for j, c in enumerate(match))


@settings(max_examples=300, deadline=None)
@given(seeds, st.integers(0, 6), st.integers(0, 6), st.booleans())
def test_associate_eq5_equals_the_reference(seed, n_obs, n_cand, crowded):
    """The joint association against trying every assignment: gated pairs, observations
    competing for one landmark, outliers beyond the chi-square gate, new landmarks, empty
    scans. The assignment is one-to-one, inside the gate, and as likely as the best."""
    rng = np.random.default_rng(seed)
    ll, d2 = _association_inputs(rng, n_obs, n_cand, crowded)
    match, best = np.empty(n_obs, np.int64), np.empty(n_obs)
    kernels.associate_eq5(ll, d2, n_obs, n_cand, LOG_P0, GATE_D2, NEW_D2,
                          np.empty(n_cand, np.int64), match, best,
                          kernels.assignment_scratch(n_obs, n_cand))
    want = ref.associate(ll, d2, LOG_P0, GATE_D2, NEW_D2)
    got = match.tolist()
    assert got == want
    matched = [c for c in got if c >= 0]
    assert len(matched) == len(set(matched))  # no landmark gets two observations
    for j, c in enumerate(got):
        if c >= 0:
            assert d2[j, c] <= GATE_D2 and best[j] == ll[j, c]
        else:
            assert best[j] == LOG_P0
            nearest = d2[j].min(initial=np.inf)
            assert c == (kernels.NEW_LANDMARK if nearest > NEW_D2 else kernels.REJECTED)
    assert _joint_value(ll, got, LOG_P0) == pytest.approx(_joint_value(ll, want, LOG_P0))


@settings(max_examples=200, deadline=None)
@given(seeds, st.integers(1, 7), st.integers(1, 7))
def test_joint_assignment_is_the_best_of_all_assignments(seed, n_obs, n_cand):
    """The Hungarian solution of a crowded step (every pair gated, integer gains with many
    ties) is one-to-one and reaches the largest joint likelihood of any assignment."""
    rng = np.random.default_rng(seed)
    d2 = np.ascontiguousarray(rng.integers(0, 14, (n_obs, n_cand)).astype(float))
    ll = np.ascontiguousarray(rng.integers(-3, 4, n_cand)[None, :] - 0.5 * d2)
    match = np.empty(n_obs, np.int64)
    kernels.joint_assignment(ll, d2, n_obs, n_cand, LOG_P0, GATE_D2, match,
                             kernels.assignment_scratch(n_obs, n_cand))
    got = match.tolist()
    matched = [c for c in got if c >= 0]
    assert len(matched) == len(set(matched))
    want = ref.associate(ll, d2, LOG_P0, GATE_D2, NEW_D2)
    assert _joint_value(ll, got, LOG_P0) == pytest.approx(_joint_value(ll, want, LOG_P0))


def test_two_observations_of_one_landmark_get_one_match():
    """Both observations are nearest to landmark 0; the joint assignment gives it to the
    one that makes the step most likely and the other one takes landmark 1 (greedy order
    would have given landmark 0 to observation 0 and rejected observation 1)."""
    d2 = np.array([[1.0, 12.0], [2.0, 40.0]])
    ll = -0.5 * d2
    match, best = np.empty(2, np.int64), np.empty(2)
    kernels.associate_eq5(ll, d2, 2, 2, LOG_P0, GATE_D2, NEW_D2, np.empty(2, np.int64),
                          match, best, kernels.assignment_scratch(2, 2))
    assert match.tolist() == [1, 0]
    # an outlier 20 d^2 from the landmark: outside the gate, too close to be new
    d2 = np.array([[1.0], [20.0], [60.0]])
    kernels.associate_eq5(-0.5 * d2, d2, 3, 1, LOG_P0, GATE_D2, NEW_D2,
                          np.empty(1, np.int64), match := np.empty(3, np.int64), np.empty(3),
                          kernels.assignment_scratch(3, 1))
    assert match.tolist() == [0, kernels.REJECTED, kernels.NEW_LANDMARK]


# -- Eq. 8-9, Eq. 11-13, new landmarks ------------------------------------------------


@FAST
@given(seeds, st.booleans(), st.booleans())
def test_proposal_eq8_9_equals_the_reference_and_the_information_form(seed, moved, zero):
    rng = np.random.default_rng(seed)
    s0, lm = _pose(rng), rng.uniform(-3, 3, 2)
    cov = np.zeros((3, 3)) if zero else _spd(rng, 3, 0.02)
    mean = s0 + (rng.normal(0, 0.01, 3) if moved else 0.0)
    sigma = _spd(rng, 2, 0.05)
    zr, zb, h00, h01, h10, h11, v00, v01, v11 = kernels.measurement_eq4_7(
        *s0, *lm, sigma[0, 0], sigma[0, 1], sigma[1, 1], R00, R11)
    nu = rng.normal(0, 0.02, 2)
    got_mean, got_cov = mean.copy(), cov.copy()
    lik = kernels.proposal_eq8_9(got_mean, got_cov, s0, h00, h01, h10, h11, nu[0], nu[1],
                                 v00, v01, v11)
    _, h_s = ref.jacobians(s0, lm)
    v = np.array([[v00, v01], [v01, v11]])
    want_mean, want_cov, want_lik = ref.proposal(mean, cov, s0, h_s, nu, v)
    np.testing.assert_allclose(got_mean, want_mean, atol=1e-12)
    np.testing.assert_allclose(got_cov, want_cov, atol=1e-15)
    assert lik == pytest.approx(want_lik, rel=1e-9)
    if zero:
        np.testing.assert_allclose(ref.wrap(got_mean - mean), 0.0, atol=1e-15)  # nothing moves
    elif not moved:  # the paper's information form, where the prior is invertible
        info_mean, info_cov = ref.proposal_information_form(mean, cov, h_s, nu, v)
        np.testing.assert_allclose(got_cov, info_cov, rtol=1e-6, atol=1e-14)
        np.testing.assert_allclose(ref.wrap(got_mean - info_mean), 0.0, atol=1e-9)


@FAST
@given(seeds, st.booleans())
def test_sample_pose_equals_mean_plus_cholesky(seed, singular):
    rng = np.random.default_rng(seed)
    mean = _pose(rng)
    cov = _spd(rng, 3, 0.05)
    if singular:
        cov[2, :] = cov[:, 2] = 0.0
    eps = rng.standard_normal(3)
    out = np.empty(3)
    kernels.sample_pose_eq8_9(mean, cov, eps, np.empty((3, 3)), out)
    want = mean + ref.cholesky_psd(cov) @ eps
    want[2] = ref.wrap(want[2])
    np.testing.assert_allclose(out, want, atol=1e-12)


@FAST
@given(seeds)
def test_landmark_update_and_init_equal_the_reference(seed):
    rng = np.random.default_rng(seed)
    pose, z = _pose(rng), np.array([rng.uniform(0.2, 1.1), rng.uniform(-1.5, 1.5)])
    mu, sigma = np.zeros((1, 1, 2)), np.zeros((1, 1, 2, 2))
    kernels.init_landmark(mu, sigma, 0, 0, *pose, z[0], z[1], R00, R11)
    want_mu, want_sigma = ref.init_landmark(pose, z, NOISE)
    np.testing.assert_allclose(mu[0, 0], want_mu, atol=1e-12)
    np.testing.assert_allclose(sigma[0, 0], want_sigma, atol=1e-16)
    # seen again from a slightly different pose
    pose2 = pose + rng.normal(0, 0.02, 3)
    z2 = ref.predict_measurement(pose2, mu[0, 0]) + rng.normal(0, 0.01, 2)
    zr, zb, h00, h01, h10, h11, v00, v01, v11 = kernels.measurement_eq4_7(
        *pose2, *mu[0, 0], sigma[0, 0, 0, 0], sigma[0, 0, 0, 1], sigma[0, 0, 1, 1], R00, R11)
    nu = np.array([z2[0] - zr, kernels.wrap(z2[1] - zb)])
    h_lm, _ = ref.jacobians(pose2, mu[0, 0])
    want_mu, want_sigma = ref.ekf_update(mu[0, 0].copy(), sigma[0, 0].copy(), nu, h_lm, NOISE)
    kernels.landmark_update_eq11_13(mu, sigma, 0, 0, nu[0], nu[1], h00, h01, h10, h11, v00,
                                    v01, v11, R00, R11)
    np.testing.assert_allclose(mu[0, 0], want_mu, atol=1e-12)
    np.testing.assert_allclose(sigma[0, 0], want_sigma, rtol=1e-9, atol=1e-18)


# -- weights, Eq. 14-16, resampling -------------------------------------------------


@FAST
@given(seeds, st.integers(1, 1000), st.booleans())
def test_weights_ess_population_and_resampling_equal_the_reference(seed, n, degenerate):
    rng = np.random.default_rng(seed)
    log_w = rng.normal(0, 30, n)
    if degenerate:
        log_w[:] = -np.inf
    lw, w = np.empty(n), np.empty(n)
    ess = kernels.weigh(log_w, n, lw, w)
    want_lw, want_w = ref.normalise(log_w)
    np.testing.assert_allclose(w, want_w, atol=1e-12)
    np.testing.assert_allclose(lw[np.isfinite(want_lw)], want_lw[np.isfinite(want_lw)],
                               atol=1e-9)
    assert ess == pytest.approx(ref.ess(want_w), rel=1e-9)
    assert kernels.population_eq16(ess, n, 10, 20) == ref.population(ref.ess(want_w), n,
                                                                       10, 20)
    n_out = int(rng.integers(1, 2 * n + 1))
    u = rng.random()
    idx = np.empty(n_out, np.int64)
    kernels.low_variance_resample(w, n, n_out, u, idx)
    want = ref.low_variance_resample(want_w, n_out, u)
    # equal except where a pointer falls within round-off of a slice boundary
    assert (idx != want).mean() <= 0.01
    assert (np.diff(idx) >= 0).all() and (w[idx] > 0).all()


# -- whole filter steps against the reference filters ---------------------------------


def _compare(name: str, params: SLAMParams, steps, seed: int, initial_pose=(0.0, 0.0, 0.0),
             preload=None) -> tuple[dict, dict]:
    f = make_filter(name, params, rng=np.random.default_rng(seed), initial_pose=initial_pose)
    r = ref.ReferenceFilter(name, params, np.random.default_rng(seed), initial_pose)
    if preload is not None:
        f.preload_map(preload)
        r.preload_map(preload)
    for args in steps:
        f.step(*args)
        r.step(*args)
        ps = f.particles
        assert ps.n == len(r.particles)
        np.testing.assert_allclose(ps.poses, [q.pose for q in r.particles], atol=1e-9)
        for i, q in enumerate(r.particles):
            assert ps.counts[i] == len(q.lm)
            if q.lm:
                np.testing.assert_allclose(ps.means[i, : len(q.lm)], q.lm, atol=1e-9)
                np.testing.assert_allclose(ps.covariances[i, : len(q.lm)], q.lm_cov,
                                           rtol=1e-6, atol=1e-15)
                np.testing.assert_allclose(ps.existence[i, : len(q.lm)], q.exist, atol=1e-12)
        # the scores that pick best_pose() (ties among them may break either way)
        np.testing.assert_allclose(f._score[: ps.n], [q.score for q in r.particles], atol=1e-8)
        assert f.ess == pytest.approx(r.ess, rel=1e-6)
    return f.operation_counts, r.counts


@st.composite
def _runs(draw):
    """Random short runs: landmarks around the robot, observations of some of them
    (sometimes none, sometimes an unknown one, sometimes an id twice), 1..40 particles."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n_lm = draw(st.integers(1, 12))
    landmarks = rng.uniform(-1.5, 1.5, (n_lm, 2))
    steps = []
    pose = np.zeros(3)
    for _ in range(draw(st.integers(1, 8))):
        odo = np.array([rng.uniform(0, 0.1), rng.normal(0, 0.01), rng.normal(0, 0.1)])
        pose = ref.compose(pose, odo)
        z = ref.predict_measurement(pose, landmarks)
        ids = np.flatnonzero((z[:, 0] <= 1.1) & (np.abs(z[:, 1]) <= np.pi / 2)
                             & (z[:, 0] > 0.05))
        ids = ids[rng.random(ids.size) < 0.8]
        if ids.size and rng.random() < 0.3:
            ids = np.append(ids, ids[0])  # an id seen twice in one step
        obs = z[ids] + rng.normal(0, 0.01, (ids.size, 2))
        if ids.size and rng.random() < 0.3:
            obs[-1, 0] += rng.uniform(0.05, 0.5)  # an outlier: rejected, or a new landmark
        steps.append((odo + rng.normal(0, 0.003, 3), np.abs(obs[:, 0]), obs[:, 1], ids))
    return seed, steps, draw(st.integers(1, 20)), draw(st.sampled_from(NAMES)), draw(
        st.booleans())


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_runs())
def test_filter_steps_equal_the_reference_filters(run):
    seed, steps, n, name, known = run
    params = SLAMParams(n_particles=n, m_min=max(1, n // 2), m_max=max(n, 2),
                        known_correspondence=known)
    got, want = _compare(name, params, steps, seed)
    for key in want:
        assert got[key] == want[key], key


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("known", [False, True])
def test_whole_seeded_run_equals_the_reference(name, known):
    """A seeded log (one lap of the synthetic scenario): particles, maps, weights and
    operation counts of the compiled filter equal those of the per-particle reference."""
    scn = make_scenario(loops=1, seed=1)
    steps = [(scn.odometry[t], scn.ranges[t], scn.bearings[t], scn.ids[t])
             for t in range(0, scn.n_steps, 3)]
    params = SLAMParams(n_particles=6, m_min=4, m_max=8, known_correspondence=known)
    got, want = _compare(name, params, steps, 3, initial_pose=scn.true_poses[0])
    for key in want:
        assert got[key] == want[key], key


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("known", [False, True])
def test_motion_noise_growing_with_the_motion_equals_the_reference(name, known):
    """The odometry motion model (var_*_per_m, var_dtheta_per_rad): a seeded lap of the
    synthetic scenario gives the same particles, maps and counts as the reference, and
    the whole-log call the same as stepping."""
    scn = make_scenario(loops=1, seed=1)
    steps = [(scn.odometry[t], scn.ranges[t], scn.bearings[t], scn.ids[t])
             for t in range(0, scn.n_steps, 3)]
    params = SLAMParams(n_particles=6, m_min=4, m_max=8, known_correspondence=known,
                        var_dx=1e-7, var_dy=0.0, var_dtheta=0.0, var_dx_per_m=2e-4,
                        var_dy_per_m=1e-4, var_dtheta_per_m=3e-3, var_dtheta_per_rad=2e-3)
    got, want = _compare(name, params, steps, 3, initial_pose=scn.true_poses[0])
    for key in want:
        assert got[key] == want[key], key


@pytest.mark.parametrize("scaled", [False, True])
def test_acslam_association_pose_term_equals_the_reference(scaled):
    """SLAMParams.acslam_association_pose_term: ACSLAM associating and weighing with V +
    H_s Sigma_s H_s^T gives, on a seeded lap of the synthetic scenario (constant or
    motion-scaled noise), the same particles, maps, weights and counts as the reference,
    and stepping the log the same as the whole-log call."""
    scn = make_scenario(loops=1, seed=1)
    steps = [(scn.odometry[t], scn.ranges[t], scn.bearings[t], scn.ids[t])
             for t in range(0, scn.n_steps, 3)]
    motion = ({"var_dx": 1e-7, "var_dy": 0.0, "var_dtheta": 0.0, "var_dx_per_m": 2e-4,
               "var_dy_per_m": 1e-4, "var_dtheta_per_m": 3e-3, "var_dtheta_per_rad": 2e-3}
              if scaled else {"var_dtheta": 2e-4})
    params = SLAMParams(n_particles=6, m_min=4, m_max=8, acslam_association_pose_term=True,
                        **motion)
    got, want = _compare("acslam", params, steps, 3, initial_pose=scn.true_poses[0])
    for key in want:
        assert got[key] == want[key], key
    log = _scenario_log(4)
    runs = [run_filter_on_log(make_filter("acslam", params, initial_pose=log.initial_pose()),
                              log, rng=np.random.default_rng(5), stepwise=stepwise)
            for stepwise in (True, False)]
    np.testing.assert_array_equal(runs[0].best, runs[1].best)
    np.testing.assert_array_equal(runs[0].landmarks, runs[1].landmarks)


@pytest.mark.parametrize("fixed", ["fastslam1", "fastslam2", "ceslam"])
def test_acslam_association_pose_term_changes_acslam_only(fixed):
    """The field changes no other filter: FastSLAM 2.0 / CESLAM always weigh with the pose
    term and FastSLAM 1.0 has no pose prior, so their seeded runs are bit-identical."""
    log = _scenario_log(4)
    runs = []
    for on in (False, True):
        params = SLAMParams(n_particles=5, acslam_association_pose_term=on)
        f = make_filter(fixed, params, initial_pose=log.initial_pose())
        runs.append(run_filter_on_log(f, log, rng=np.random.default_rng(2)))
    np.testing.assert_array_equal(runs[0].best, runs[1].best)
    np.testing.assert_array_equal(runs[0].landmarks, runs[1].landmarks)


def test_acslam_association_pose_term_matches_a_reobservation_after_a_heading_spread():
    """The effect: 200 ACSLAM particles re-observe a mapped post after a step whose heading
    noise (5 deg sd) is large against R's bearing (1 deg sd). With Eq. 6's V alone the
    particles whose sampled heading lies more than ~8 deg off (beyond the d^2 = 50.7 gate:
    about 1 in 10) reject the observation and leave the post alone; with the pose term
    every particle matches it and updates the post (Eq. 11-13)."""
    updates = {}
    for on in (False, True):
        params = SLAMParams(n_particles=200, m_min=200, m_max=200, var_dx=1e-10,
                            var_dy=1e-10, var_dtheta=math.radians(5.0) ** 2,
                            acslam_association_pose_term=on)
        f = make_filter("acslam", params, rng=np.random.default_rng(0))
        f.preload_map([[1.0, 0.0]])
        f.step((0.0, 0.0, 0.0), (1.0,), (0.0,))
        updates[on] = f.operation_counts["landmark_updates"]
    assert updates[True] == 200
    assert 150 <= updates[False] <= 195


def test_motion_noise_growing_with_the_motion_is_zero_when_still():
    """kernels.motion_variances_eq3: base + per metre driven + per radian turned; a robot
    that does not move gets only the base variance (here none: the particles stay put)."""
    var, sd = np.empty(3), np.empty(3)
    base, per_m, per_rad = np.array([1e-6, 0.0, 0.0]), np.array([1e-3, 2e-3, 3e-3]), \
        np.array([0.0, 0.0, 4e-3])
    kernels.motion_variances_eq3(np.array([0.03, 0.04, -0.5]), base, per_m, per_rad, var, sd)
    np.testing.assert_allclose(var, [1e-6 + 5e-5, 1e-4, 1.5e-4 + 2e-3])
    np.testing.assert_allclose(sd, np.sqrt(var))
    params = SLAMParams(n_particles=5, m_min=5, m_max=5, var_dx=0.0, var_dy=0.0,
                        var_dtheta=0.0, var_dtheta_per_m=1e-2)
    f = make_filter("fastslam1", params, rng=np.random.default_rng(0))
    for _ in range(20):
        f.step((0.0, 0.0, 0.0))
    np.testing.assert_array_equal(f.poses, 0.0)
    for _ in range(20):
        f.step((0.05, 0.0, 0.0))
    assert np.ptp(f.poses[:, 2]) > 0.05


@pytest.mark.parametrize("name", ["ceslam", "acslam"])
def test_gated_filters_evaluate_eq_4_7_only_inside_the_gate(name):
    """The counter of Eq. 4-7 evaluations equals the number of (particle, landmark) pairs
    the reference finds inside the gate, on a map much larger than the footprint, so no
    pair outside it was evaluated; the gate tests cover the candidates only."""
    rng = np.random.default_rng(0)
    landmarks = rng.uniform(-6, 6, (400, 2))
    pose = np.zeros(3)
    steps = []
    for _ in range(10):
        odo = np.array([0.05, 0.0, 0.05])
        pose = ref.compose(pose, odo)
        z = ref.predict_measurement(pose, landmarks)
        seen = np.flatnonzero((z[:, 0] <= 1.1) & (np.abs(z[:, 1]) <= np.pi / 2))
        steps.append((odo, z[seen, 0], z[seen, 1], seen))
    got, want = _compare(name, SLAMParams(n_particles=8, m_min=8, m_max=12), steps, 1,
                         preload=landmarks)
    assert got["pair_evaluations"] == want["pair_evaluations"]
    particle_steps = got["particle_steps"]
    assert got["pair_evaluations"] < got["gate_tests"] < 0.2 * particle_steps * 400


def _spurious_landmark_steps():
    """Two posts in view, and on the second step an outlier 0.4 m behind the first; then
    the posts again for six steps (the outlier's landmark is in view and never seen)."""
    posts = np.array([[0.6, 0.2], [0.5, -0.3]])
    steps = []
    pose = np.zeros(3)
    for t in range(8):
        odo = np.array([0.01, 0.0, 0.0])
        pose = ref.compose(pose, odo)
        z = ref.predict_measurement(pose, posts)
        r, b, ids = z[:, 0], z[:, 1], np.array([0, 1])
        if t == 1:
            r, b, ids = np.append(r, r[0] + 0.4), np.append(b, b[0]), np.array([0, 1, 2])
        steps.append((odo, r, b, ids))
    return steps


@pytest.mark.parametrize("name", NAMES)
def test_existence_removes_a_spurious_landmark_like_the_reference(name):
    """The outlier makes a provisional landmark; predicted in view and not seen, its log
    odds fall by existence_miss per step until it is removed, in the kernel as in the
    reference. The re-observed posts gain existence_hit per step up to existence_max."""
    params = SLAMParams(n_particles=3, m_min=2, m_max=4, var_dx=1e-8, var_dy=1e-8,
                        var_dtheta=1e-8)
    f = make_filter(name, params, rng=np.random.default_rng(0))
    steps = _spurious_landmark_steps()
    for t, args in enumerate(steps):
        f.step(*args[:3])
        if t == 1:  # provisional: 0, less the decay of the step it was made in
            assert (f.particles.counts == 3).all()
            np.testing.assert_allclose(f.particles.existence[:, 2], -params.existence_decay)
    assert (f.particles.counts == 2).all()
    np.testing.assert_allclose(f.particles.existence[:, :2], params.existence_max)
    _compare(name, params, [a[:3] for a in steps], 0)
    # without existence management the outlier's landmark stays
    g = make_filter(name, dataclasses.replace(params, landmark_existence=False),
                    rng=np.random.default_rng(0))
    for args in steps:
        g.step(*args[:3])
    assert (g.particles.counts == 3).all()


def _out_of_view_outlier_steps(n_steps: int):
    """A post in view at every step; on the first step also an outlier 0.6 m behind the
    robot's side (a provisional landmark that is never in view again: the robot drives
    away from it with the post ahead)."""
    post = np.array([[0.8, 0.0]])
    steps = []
    pose = np.zeros(3)
    for t in range(n_steps):
        odo = np.array([0.005, 0.0, 0.0])
        pose = ref.compose(pose, odo)
        z = ref.predict_measurement(pose, post)
        r, b = z[:, 0], z[:, 1]
        if t == 0:
            r, b = np.append(r, 0.6), np.append(b, 1.56)  # beyond view_half_fov
        steps.append((odo, r, b))
    return steps


@pytest.mark.parametrize("name", NAMES)
def test_provisional_landmark_never_seen_again_is_removed_after_the_decay(name):
    """A provisional landmark never re-observed and never predicted in view again loses
    existence_decay per step with observations and is removed when it falls below
    existence_remove (at the first step past -existence_remove / existence_decay steps), in
    the kernel as in the reference; with existence_decay = 0 it stays."""
    params = SLAMParams(n_particles=3, m_min=2, m_max=4, var_dx=1e-8, var_dy=1e-8,
                        var_dtheta=1e-8, existence_decay=0.25)
    lifetime = math.floor(-params.existence_remove / params.existence_decay) + 1  # 7 steps
    steps = _out_of_view_outlier_steps(lifetime + 3)
    f = make_filter(name, params, rng=np.random.default_rng(0))
    for t, args in enumerate(steps):
        f.step(*args)
        assert (f.particles.counts == (2 if t < lifetime - 1 else 1)).all(), t
    _compare(name, params, steps, 0)
    g = make_filter(name, dataclasses.replace(params, existence_decay=0.0),
                    rng=np.random.default_rng(0))
    for args in steps:
        g.step(*args)
    assert (g.particles.counts == 2).all()
    np.testing.assert_array_equal(g.particles.existence[:, 1], 0.0)


def test_a_copy_whose_observation_went_to_its_twin_is_missed():
    """The miss rule (kernels.existence_misses): an unmatched landmark in view is explained
    only by an observation the step rejected within new_landmark_d2 of it, not by one the
    assignment gave to another landmark (its twin loses existence, so duplicates die)."""
    mu = np.array([[[1.0, 0.0], [1.05, 0.0]]])
    d2 = np.array([[1.0, 20.0]])  # the one observation: near both copies
    slot_of = np.array([0, 1])
    for code, missed in ((0, True), (kernels.REJECTED, False)):
        exist = np.zeros((1, 2))
        kernels.existence_misses(mu, exist, 0, 0.0, 0.0, 0.0, slot_of, 2, d2,
                                 np.array([code]), 1, 100.0, 1.0, 5.0, 1.0)
        assert exist[0, 1] == (-1.0 if missed else 0.0)
        assert exist[0, 0] == 0.0  # matched, or explained by the rejected observation


@pytest.mark.parametrize("name", NAMES)
def test_known_correspondence_gate_rejects_a_range_outlier_like_the_reference(name):
    """Known ids: an observation of a mapped post 0.4 m off in range (an outlier) lies
    beyond the chi-square gate: weighed with p0, it updates no landmark (the post's
    observation count stays and its estimate does not move), in the kernel and the
    reference alike; without the gate it drags the post."""
    post = np.array([[0.6, 0.1]])
    z = ref.predict_measurement(np.zeros(3), post)[0]
    steps = [((0.0, 0.0, 0.0), [z[0]], [z[1]], [7]),
             ((0.0, 0.0, 0.0), [z[0] + 0.4], [z[1]], [7]),
             ((0.0, 0.0, 0.0), [z[0]], [z[1]], [7])]
    params = SLAMParams(n_particles=3, m_min=2, m_max=4, known_correspondence=True,
                        var_dx=1e-8, var_dy=1e-8, var_dtheta=1e-8)
    for gate, moved in ((True, False), (False, True)):
        p = dataclasses.replace(params, gate_known_correspondence=gate)
        f = make_filter(name, p, rng=np.random.default_rng(0))
        for args in steps[:2]:
            f.step(*args)
        off = np.hypot(*(f.particles.means[:, 0] - post[0]).T)
        assert (off > 0.1).all() == moved and (off < 0.01).all() != moved
        assert (f.particles.observation_counts[:, 0] == (2 if moved else 1)).all()
        _compare(name, p, steps, 0)


@pytest.mark.parametrize("name", NAMES)
def test_two_observations_of_one_landmark_in_one_step_update_it_once(name):
    """Mutual exclusion in a filter step: two observations 2 cm apart of the one landmark
    of a one-particle filter; one updates it (observation count 2), the other is rejected
    (too close to be a new landmark), in the kernel and the reference alike."""
    params = SLAMParams(n_particles=1, m_min=1, m_max=1)
    f = make_filter(name, params, rng=np.random.default_rng(0))
    f.preload_map([[0.5, 0.0]])
    f.step((0.0, 0.0, 0.0), [0.5, 0.52], [0.0, 0.0])
    assert f.particles.counts.tolist() == [1]
    assert f.particles.observation_counts[0, 0] == 2
    _compare(name, params, [((0.0, 0.0, 0.0), [0.5, 0.52], [0.0, 0.0])], 0,
             preload=np.array([[0.5, 0.0]]))


def test_empty_scan_and_one_particle():
    params = SLAMParams(n_particles=1, m_min=1, m_max=1)
    steps = [((0.05, 0.0, 0.01), [], []), ((0.05, 0.0, 0.01), [0.5], [0.1]),
             ((0.0, 0.0, 0.0), [], []), ((0.02, 0.0, 0.0), [0.48], [0.1])]
    for name in NAMES:
        _compare(name, params, steps, 0)


# -- seeded runs are bit-identical across processes ---------------------------------

_RUN = """
import hashlib, sys
import numpy as np
sys.path.insert(0, {tests!r})
from slam_scenario import make_scenario
from acslam_gym.slam import SLAMParams, make_filter
scn = make_scenario(loops=1, seed=2)
h = hashlib.sha256()
for name in ("fastslam1", "fastslam2", "ceslam", "acslam"):
    f = make_filter(name, SLAMParams(), rng=np.random.default_rng(9),
                    initial_pose=scn.true_poses[0])
    for t in range(scn.n_steps):
        f.step(scn.odometry[t], scn.ranges[t], scn.bearings[t])
        h.update(f.poses.tobytes())
    h.update(f.landmark_map()[0].tobytes())
print(h.hexdigest())
"""


def test_seeded_runs_are_bit_identical_across_processes():
    code = _RUN.format(tests=str(Path(__file__).parent))
    digests = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True).stdout.strip() for _ in range(2)]
    assert digests[0] == digests[1] and len(digests[0]) == 64
    assert hashlib.sha256(b"").hexdigest() not in digests


# -- a whole log in one compiled call equals stepping it ------------------------------


def _scenario_log(seed: int, every: int = 2) -> SLAMLog:
    scn = make_scenario(loops=1, seed=seed)
    steps = range(0, scn.n_steps, every)
    odo = np.array([scn.odometry[t] for t in steps])
    obs_step = np.concatenate([np.full(scn.ranges[t].size, i) for i, t in enumerate(steps)])
    cat = [np.concatenate([getattr(scn, key)[t] for t in steps])
           for key in ("ranges", "bearings", "ids")]
    return SLAMLog(odo, obs_step, cat[0], cat[1], cat[2], true_poses=np.array(
        [scn.true_poses[0]] + [scn.true_poses[t + 1] for t in steps]))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("known", [False, True])
@pytest.mark.parametrize(("ratio", "scaled"), [(1.0, False), (0.5, False), (1.0, True)])
def test_whole_log_call_equals_step_by_step(name, known, ratio, scaled):
    """``run_filter_on_log`` (one compiled call, :func:`kernels.filter_log`) and stepping
    the same log give the same particles, maps, weights, estimates and operation counts,
    bit for bit (the mean pose within round-off); a small initial capacity makes the call
    hand steps back to :meth:`step` to grow the buffers. ``scaled``: motion noise that
    grows with the motion."""
    log = _scenario_log(4)
    motion = ({"var_dx_per_m": 1e-4, "var_dtheta_per_m": 2e-3, "var_dtheta_per_rad": 1e-3}
              if scaled else {})
    params = SLAMParams(n_particles=7, m_min=3, m_max=9, known_correspondence=known,
                        resample_ess_ratio=ratio, initial_capacity=2, **motion)
    runs = []
    for stepwise in (True, False):
        f = make_filter(name, params, initial_pose=log.initial_pose())
        res = run_filter_on_log(f, log, rng=np.random.default_rng(11), stepwise=stepwise)
        runs.append((f, res))
    (fa, a), (fb, b) = runs
    np.testing.assert_array_equal(a.best, b.best)
    np.testing.assert_allclose(a.mean, b.mean, atol=1e-12)
    np.testing.assert_array_equal(a.n_particles, b.n_particles)
    np.testing.assert_array_equal(a.ess, b.ess)
    np.testing.assert_array_equal(a.landmarks, b.landmarks)
    np.testing.assert_array_equal(fa.poses, fb.poses)
    np.testing.assert_array_equal(fa.particles.counts, fb.particles.counts)
    k = int(fa.particles.counts.max())
    np.testing.assert_array_equal(fa.particles.means[:, :k], fb.particles.means[:, :k])
    np.testing.assert_array_equal(fa.particles.covariances[:, :k],
                                  fb.particles.covariances[:, :k])
    np.testing.assert_array_equal(fa.particles.log_weights, fb.particles.log_weights)
    np.testing.assert_array_equal(fa.landmark_ids(), fb.landmark_ids())
    assert fa.operation_counts == fb.operation_counts
    assert fa.particles.capacity > 2  # the buffers grew during the call
    assert b.runtime_s > 0.0


def test_whole_log_call_rejects_bad_input_like_step():
    """A non-finite range in a flat log raises step()'s ValueError, after the steps before
    it, which leave the filter as stepping them would."""
    log = _scenario_log(5, every=3)
    r = log.obs_range.copy()
    bad_step = 20
    r[log.offsets[bad_step]] = np.nan
    params = SLAMParams(n_particles=5)
    f = make_filter("acslam", params, rng=np.random.default_rng(2),
                    initial_pose=log.initial_pose())
    t = log.n_steps
    out = np.empty((t + 1, 3)), np.empty((t + 1, 3)), np.empty(t, np.int64), np.empty(t)
    with pytest.raises(ValueError, match="ranges must be finite"):
        f.filter_log(log.odometry, log.offsets, r, log.obs_bearing, None, *out)
    g = make_filter("acslam", params, rng=np.random.default_rng(2),
                    initial_pose=log.initial_pose())
    for step in range(bad_step):
        g.step(log.odometry[step], *log.observations(step)[:2])
    np.testing.assert_array_equal(f.poses, g.poses)
    with pytest.raises(ValueError, match="offsets"):
        f.filter_log(log.odometry, log.offsets[:-1], r, log.obs_bearing, None, *out)


def test_existence_sweep_decays_the_newest_slots_and_dooms_missed_older_ones():
    """kernels.existence_sweep: the decay acts on the newest DECAY_WINDOW slots only (a
    step's cost does not grow with the map); a landmark below that window is doomed when a
    miss of this step (a candidate) took it below existence_remove; doomed slots ascend."""
    w = kernels.DECAY_WINDOW
    n_lm = w + 50
    exist = np.full((1, n_lm), 3.0)
    exist[0, 5] = 0.0        # provisional, below the window: no decay
    exist[0, 10] = -1.6      # missed this step (a candidate) below existence_remove
    exist[0, 20] = -1.7      # as low, but not a candidate of this step: not doomed here
    exist[0, n_lm - 1] = 0.0  # provisional in the window: decays
    exist[0, n_lm - 2] = -1.45  # in the window, decays below existence_remove
    count = np.array([n_lm])
    slot_of = np.array([10, 3, n_lm - 1], dtype=np.int64)
    doomed = np.zeros(n_lm, dtype=np.int64)
    dirty = np.zeros(n_lm, dtype=np.bool_)
    written = np.zeros(n_lm, dtype=np.bool_)
    dirty_list = np.zeros(n_lm, dtype=np.int64)
    n_dirty = np.zeros(1, dtype=np.int64)
    n_doomed = kernels.existence_sweep(exist, count, 0, 0.1, -1.5, slot_of, 3, doomed, dirty,
                                       written, dirty_list, n_dirty)
    assert doomed[:n_doomed].tolist() == [10, n_lm - 2]
    assert exist[0, 5] == 0.0 and exist[0, 20] == -1.7
    np.testing.assert_allclose(exist[0, [n_lm - 2, n_lm - 1]], [-1.55, -0.1])
    assert sorted(dirty_list[:n_dirty[0]].tolist()) == [n_lm - 2, n_lm - 1]
    assert ref.DECAY_WINDOW == w
