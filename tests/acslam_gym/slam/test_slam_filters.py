"""The four filters on a synthetic scenario, their invariants and their input checks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from slam_scenario import (
    dead_reckoning,
    make_scenario,
    observe,
    position_errors,
    run,
)

from acslam_gym.angles import wrap_angle
from acslam_gym.slam import ACSLAM, CESLAM, FastSLAM1, FastSLAM2, SLAMParams, kernels, make_filter
from acslam_gym.slam.reference import compose

NAMES = ["fastslam1", "fastslam2", "ceslam", "acslam"]


def test_make_filter_names():
    assert isinstance(make_filter("fastslam1"), FastSLAM1)
    assert isinstance(make_filter("FastSLAM-2.0"), FastSLAM2)
    assert isinstance(make_filter("CESLAM"), CESLAM)
    assert isinstance(make_filter("acslam"), ACSLAM)
    with pytest.raises(ValueError, match="unknown filter name 'ekf'"):
        make_filter("ekf")


@pytest.mark.parametrize("name", NAMES)
def test_public_state(name):
    f = make_filter(name, SLAMParams(n_particles=12), rng=np.random.default_rng(0),
                    initial_pose=(1.0, 2.0, 0.5))
    m = f.n_particles
    assert m == (12 if name != "acslam" else 12)
    np.testing.assert_allclose(f.best_pose(), [1.0, 2.0, 0.5])
    np.testing.assert_allclose(f.mean_pose(), [1.0, 2.0, 0.5])
    f.step([0.05, 0.0, 0.01], [0.5, 0.8], [0.2, -0.4])
    assert f.poses.shape == (f.n_particles, 3)
    assert f.weights.shape == (f.n_particles,)
    assert f.weights.sum() == pytest.approx(1.0)
    assert 1.0 <= f.ess <= m
    assert 0 <= f.best_index < f.n_particles
    means, covs = f.landmark_map()
    assert means.shape == (2, 2) and covs.shape == (2, 2, 2)


# -- convergence on the synthetic scenario ----------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_noise_free_known_correspondence_tracks_the_truth_exactly(name):
    scn = make_scenario(loops=1, seed=0, noise=False)
    f = make_filter(name, SLAMParams.noise_free(known_correspondence=True),
                    rng=np.random.default_rng(0))
    f.reset(scn.true_poses[0])
    est = run(f, scn, known=True)
    assert position_errors(est, scn.true_poses).max() < 1e-6
    means, _ = f.landmark_map()
    truth = scn.landmarks[f.landmark_ids()]
    np.testing.assert_allclose(means, truth, atol=1e-6)
    assert len(means) == len(set(np.concatenate(scn.ids).tolist()))


@pytest.mark.parametrize("name", NAMES)
def test_noise_free_data_with_default_noise_model_converges(name):
    """The filter assumes noise that the data does not have: its particles wander within the
    assumed uncertainty (centimetres), but it stays on the truth and closes the loop."""
    scn = make_scenario(loops=2, seed=1, noise=False)
    f = make_filter(name, SLAMParams(known_correspondence=True), rng=np.random.default_rng(1))
    f.reset(scn.true_poses[0])
    err = position_errors(run(f, scn, known=True), scn.true_poses)
    assert err.mean() < 0.1 and err[-10:].mean() < 0.1
    means, _ = f.landmark_map()
    lm_err = np.hypot(*(means - scn.landmarks[f.landmark_ids()]).T)
    assert np.median(lm_err) < 0.1


# The accuracy runs are shared by the tests below (one run per filter, mode and seed).
ACCURACY_LOOPS = 5
ACCURACY_SEEDS = (0, 1)
_RUNS: dict[tuple[str, bool, int], np.ndarray] = {}


def _accuracy(name: str, known: bool, seed: int) -> tuple[np.ndarray, np.ndarray]:
    scn = make_scenario(loops=ACCURACY_LOOPS, seed=seed)
    key = (name, known, seed)
    if key not in _RUNS:
        f = make_filter(name, SLAMParams(known_correspondence=known),
                        rng=np.random.default_rng(seed))
        f.reset(scn.true_poses[0])
        _RUNS[key] = position_errors(run(f, scn, known=known), scn.true_poses)
    return _RUNS[key], position_errors(dead_reckoning(scn), scn.true_poses)


@pytest.mark.parametrize("known", [True, False], ids=["known", "unknown"])
@pytest.mark.parametrize("name", NAMES)
def test_noisy_run_beats_dead_reckoning(name, known):
    """Five laps with the paper's noise: dead reckoning drifts by decimetres, every filter
    stays far below it (known and unknown correspondence): at most half of it on each run,
    about a quarter on average."""
    ratios = []
    for seed in ACCURACY_SEEDS:
        err, dr = _accuracy(name, known, seed)
        assert dr.mean() > 0.15, "dead reckoning must have drifted for a fair test"
        assert np.isfinite(err).all()
        assert err.mean() < 0.5 * dr.mean()
        ratios.append(err.mean() / dr.mean())
    assert np.mean(ratios) < 0.35
    if name == "acslam":  # the paper's best filter is also the best here
        assert np.mean(ratios) < 0.2


# -- reproducibility, input checks, degenerate input ------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_seeded_runs_are_bit_identical(name):
    scn = make_scenario(loops=1, seed=3)
    results = []
    for seed in (5, 5, 6):
        f = make_filter(name, rng=np.random.default_rng(seed))
        f.reset(scn.true_poses[0])
        traj = run(f, scn)
        results.append((traj, f.landmark_map()[0], f.poses.copy(), f.weights))
    for a, b in zip(results[0], results[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(results[0][0], results[2][0])



def _strided(a: np.ndarray) -> np.ndarray:
    """The same values in a view with a stride of two elements (not C-contiguous)."""
    out = np.zeros((a.shape[0], 2), dtype=a.dtype)
    out[:, 0] = a
    return out[:, 0]


def _read_only(a: np.ndarray) -> np.ndarray:
    """A C-contiguous copy that cannot be written to."""
    out = np.array(a)
    out.flags.writeable = False
    return out


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("known", [False, True])
def test_any_input_layout_gives_the_same_particles(name, known):
    """C-contiguous float64 / int64 arrays take the compiled step's entry point directly;
    lists, int32 ids, strided and read-only views are converted to that layout first: the
    same particles bit for bit, and the step is compiled for that one signature only."""
    scn = make_scenario(loops=1, seed=4)
    steps = min(scn.n_steps, 60)

    layouts = {
        "c arrays": np.ascontiguousarray,
        "lists": lambda a: np.asarray(a).tolist(),
        "strided": lambda a: _strided(np.asarray(a)),
        "int32 ids": lambda a: np.asarray(a).astype(
            np.int32 if np.asarray(a).dtype.kind == "i" else np.float64),
        "read-only": _read_only,
    }
    results = {}
    for label, form in layouts.items():
        f = make_filter(name, SLAMParams(n_particles=8, known_correspondence=known),
                        rng=np.random.default_rng(9), initial_pose=scn.true_poses[0])
        for t in range(steps):
            f.step(form(scn.odometry[t]), form(scn.ranges[t]), form(scn.bearings[t]),
                   form(scn.ids[t]) if known else None)
        results[label] = (f.poses.copy(), f.weights, f.landmark_map()[0])
    for label, got in results.items():
        for a, b in zip(results["c arrays"], got, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=label)
    # numba's dispatcher lists every signature compiled in this process (none without JIT)
    assert len(getattr(kernels.filter_step, "signatures", ())) <= 1

@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"odometry": [0.1, 0.0]}, r"odometry must have shape \(3,\).*got shape \(2,\)"),
        ({"odometry": [0.1, np.nan, 0.0]}, "odometry must be finite"),
        ({"odometry": [0.1, 0.0, np.inf]}, "odometry must be finite"),
        ({"odometry": "abc"}, "odometry must be a numeric array of shape"),
        ({"ranges": [1.0, np.inf], "bearings": [0.0, 0.1]}, "ranges must be finite"),
        ({"ranges": [1.0, 0.5], "bearings": [0.0, np.nan]}, "bearings must be finite"),
        ({"ranges": [1.0, 0.5], "bearings": [0.0]}, r"bearings must have the shape of "
                                                    r"ranges \(2,\), got shape \(1,\)"),
        ({"ranges": [[1.0]], "bearings": [[0.0]]}, r"ranges must have shape \(J,\)"),
        ({"ranges": [-0.5], "bearings": [0.0]}, "ranges must be >= 0"),
    ],
)
@pytest.mark.parametrize("name", NAMES)
def test_bad_input_raises_value_error_naming_it(name, kwargs, match):
    f = make_filter(name, rng=np.random.default_rng(0))
    args = {"odometry": [0.1, 0.0, 0.0], "ranges": [0.5], "bearings": [0.1], **kwargs}
    with pytest.raises(ValueError, match=match):
        f.step(**args)


def test_known_correspondence_input_checks():
    f = make_filter("ceslam", SLAMParams(known_correspondence=True))
    with pytest.raises(ValueError, match="ids of shape"):
        f.step([0.1, 0.0, 0.0], [0.5], [0.1])
    with pytest.raises(ValueError, match=r"ids must have the shape of ranges \(1,\)"):
        f.step([0.1, 0.0, 0.0], [0.5], [0.1], ids=[1, 2])
    with pytest.raises(ValueError, match="ids must be integers"):
        f.step([0.1, 0.0, 0.0], [0.5], [0.1], ids=[1.5])
    with pytest.raises(ValueError, match=r"initial_pose must have shape \(3,\)"):
        f.reset((0.0, 0.0))
    with pytest.raises(ValueError, match="initial_pose must be finite"):
        f.reset((0.0, np.nan, 0.0))


@pytest.mark.parametrize("name", NAMES)
def test_empty_scans_and_zero_range_give_no_nan(name):
    f = make_filter(name, rng=np.random.default_rng(0))
    for _ in range(30):
        f.step([0.05, 0.0, 0.02], [], [])
    assert np.isfinite(f.poses).all() and f.ess == pytest.approx(f.n_particles)
    f.step([0.0, 0.0, 0.0], [0.0, 0.4], [0.3, 0.0])  # a zero range is dropped
    assert f.landmark_map()[0].shape == (1, 2)
    # A particle sitting exactly on a landmark (zero predicted range).
    f = make_filter(name, rng=np.random.default_rng(0))
    f.preload_map([[0.0, 0.0], [0.5, 0.0]])
    for _ in range(5):
        f.step([0.0, 0.0, 0.0], [0.5, 0.3], [0.0, 1.0])
    assert np.isfinite(f.poses).all() and np.isfinite(f.weights).all()
    assert np.isfinite(f.landmark_map()[1]).all()
    assert np.isfinite(f.best_pose()).all() and np.isfinite(f.mean_pose()).all()


@pytest.mark.parametrize("name", NAMES)
def test_underflowing_likelihoods_give_no_nan(name):
    f = make_filter(name, SLAMParams(known_correspondence=True), rng=np.random.default_rng(0))
    f.step([0.0, 0.0, 0.0], [0.5], [0.0], ids=[3])
    # Seen from 300 m away: every particle's likelihood underflows to 0.
    for _ in range(3):
        f.step([0.0, 0.0, 0.0], [300.0], [2.5], ids=[3])
        assert np.isfinite(f.weights).all() and f.weights.sum() == pytest.approx(1.0)
        assert 1.0 <= f.ess <= f.n_particles
        assert np.isfinite(f.poses).all()


# -- properties over long runs with random geometry -----------------------------------


@st.composite
def _worlds(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n_lm = draw(st.integers(3, 30))
    landmarks = rng.uniform(-2.0, 2.0, (n_lm, 2))
    return seed, landmarks, draw(st.sampled_from(NAMES)), draw(st.booleans())


@settings(max_examples=24, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_worlds())
def test_invariants_over_long_random_runs(world):
    """Covariances stay symmetric positive definite, ESS in [1, M], ACSLAM's population in
    [M_min, M_max], over long runs with random geometry and noise."""
    seed, landmarks, name, known = world
    rng = np.random.default_rng(seed)
    params = SLAMParams(known_correspondence=known, n_particles=int(rng.integers(1, 25)))
    f = make_filter(name, params, rng=np.random.default_rng(seed))
    pose = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
    f.reset(pose)
    for _ in range(80):
        inc = np.array([rng.uniform(0.0, 0.08), rng.normal(0, 0.005), rng.uniform(-0.3, 0.3)])
        pose = compose(pose[None], inc)[0]
        if np.abs(pose[:2]).max() > 2.5:  # turn back towards the landmarks
            pose[2] = wrap_angle(np.arctan2(-pose[1], -pose[0]))
        r, b, ids = observe(pose, landmarks)
        r = np.abs(r + rng.normal(0, 0.01, r.shape))
        b = b + rng.normal(0, 0.02, b.shape)
        m_before = f.n_particles
        f.step(inc + rng.normal(0, 0.003, 3), r, b, ids if known else None)
        assert 1.0 - 1e-9 <= f.ess <= m_before + 1e-9
        if name == "acslam":
            assert params.m_min <= f.n_particles <= params.m_max
        else:
            assert f.n_particles == params.n_particles
    ps = f.particles
    for row in range(ps.n):
        cov = ps.covariances[row, : ps.counts[row]]
        np.testing.assert_array_equal(cov, np.swapaxes(cov, -1, -2))
        if cov.size:
            assert (np.linalg.eigvalsh(cov) > 0).all()
    assert np.isfinite(ps.poses).all()


@pytest.mark.parametrize("name", NAMES)
def test_resampled_filter_maps_are_independent(name):
    scn = make_scenario(loops=1, seed=4)
    f = make_filter(name, rng=np.random.default_rng(4))
    f.reset(scn.true_poses[0])
    for t in range(40):
        f.step(scn.odometry[t], scn.ranges[t], scn.bearings[t])
    ps = f.particles
    before = ps.means.copy()
    ps.write_landmarks(np.array([0]), np.array([0]), np.array([[50.0, 50.0]]),
                       np.eye(2)[None])
    assert (ps.means[1:] == before[1:]).all()
    assert (ps.means[0, 0] == 50.0).all()


# -- gating: CESLAM / ACSLAM only compute on landmarks in range -------------------------


@pytest.mark.parametrize("name", ["ceslam", "acslam"])
def test_gated_filters_compute_only_in_range_landmarks(name):
    """Eq. 4-7 are evaluated on the pairs inside the gate only (operation counters); the
    spatial index keeps the 3000 far landmarks from even being gate-tested."""
    rng = np.random.default_rng(0)
    far = rng.uniform(10.0, 60.0, (3000, 2))
    near = np.array([[0.6, 0.1], [0.8, -0.3], [0.5, 0.4], [-0.6, 0.0]])  # the last is behind
    f = make_filter(name, SLAMParams(n_particles=10), rng=np.random.default_rng(0))
    f.preload_map(np.vstack([near, far]))
    z = np.array([[np.hypot(*p), np.arctan2(p[1], p[0])] for p in near[:3]])
    f.step([0.0, 0.0, 0.0], z[:, 0], z[:, 1])
    counts = f.operation_counts
    m = 10
    assert counts["pair_evaluations"] == m * 3
    assert m * 3 <= counts["gate_tests"] <= m * near.shape[0]
    assert counts["particle_steps"] == m and counts["landmark_updates"] == m * 3
    assert f.landmark_map()[0].shape[0] == near.shape[0] + far.shape[0]


@pytest.mark.parametrize("name", ["ceslam", "acslam"])
def test_small_map_gate_is_tested_before_eq_4_7(name):
    """On a map of four landmarks too, a pair outside the gate costs a gate test and no
    Eq. 4-7 arithmetic."""
    f = make_filter(name, SLAMParams(n_particles=10), rng=np.random.default_rng(0))
    # two in view; one behind, one out of range but in a cell the footprint's box touches
    near = np.array([[0.6, 0.1], [0.8, -0.3], [-0.6, 0.0], [1.3, 0.9]])
    f.preload_map(near)
    z = np.array([[np.hypot(*p), np.arctan2(p[1], p[0])] for p in near[:2]])
    f.step([0.0, 0.0, 0.0], z[:, 0], z[:, 1])
    counts = f.operation_counts
    assert counts["pair_evaluations"] == 10 * 2
    assert counts["gate_tests"] >= 10 * 3


def test_fastslam_evaluates_every_landmark():
    rng = np.random.default_rng(0)
    for name in ("fastslam1", "fastslam2"):
        f = make_filter(name, SLAMParams(n_particles=10), rng=np.random.default_rng(0))
        f.preload_map(rng.uniform(-5, 5, (200, 2)))
        f.step([0.0, 0.0, 0.0], [0.5], [0.0])
        counts = f.operation_counts
        assert counts["pair_evaluations"] == 10 * 200 and counts["gate_tests"] == 0


def test_ceslam_matches_fastslam2_when_every_landmark_is_in_range():
    scn = make_scenario(loops=1, seed=2)
    params = SLAMParams(max_range=20.0, fov=2 * np.pi)
    trajs = []
    for name in ("fastslam2", "ceslam"):
        f = make_filter(name, params, rng=np.random.default_rng(2))
        f.reset(scn.true_poses[0])
        trajs.append(run(f, scn))
    np.testing.assert_allclose(trajs[0], trajs[1], atol=1e-9)


def test_acslam_population_follows_eq_16():
    scn = make_scenario(loops=1, seed=5)
    f = make_filter("acslam", rng=np.random.default_rng(5))
    f.reset(scn.true_poses[0])
    sizes = []
    for t in range(scn.n_steps):
        m = f.n_particles
        f.step(scn.odometry[t], scn.ranges[t], scn.bearings[t])
        slope = -(20 - 10) / m
        expected = int(np.clip(np.floor(20 + f.ess * slope + 0.5), 10, 20))
        assert f.n_particles == expected
        sizes.append(f.n_particles)
    assert min(sizes) < max(sizes)  # it does adapt
