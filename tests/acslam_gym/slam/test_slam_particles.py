"""The particle set: layout, capacity doubling, and resampling that copies maps."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acslam_gym.slam.grid import SlotGrid, sector_bounds
from acslam_gym.slam.particles import ParticleSet


def _landmarks(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    mean = rng.uniform(-3, 3, (n, 2))
    a = rng.standard_normal((n, 2, 2)) * 0.01
    cov = a @ np.swapaxes(a, -1, -2) + 1e-4 * np.eye(2)
    return mean, cov


def test_layout_and_capacity_doubling():
    ps = ParticleSet(4, (1.0, 2.0, 0.5), capacity=2)
    assert ps.poses.shape == (4, 3) and ps.poses.dtype == np.float64
    assert ps.means.shape == (4, 2, 2) and ps.covariances.shape == (4, 2, 2, 2)
    assert ps.log_weights.shape == (4,) and ps.counts.shape == (4,)
    np.testing.assert_allclose(np.exp(ps.log_weights).sum(), 1.0)
    rng = np.random.default_rng(0)
    seen = []
    for k in range(5):
        mean, cov = _landmarks(rng, 4)
        slots = ps.append_landmarks(np.arange(4), mean, cov)
        np.testing.assert_array_equal(slots, k)
        seen.append(mean)
    assert ps.capacity == 8  # 2 -> 4 -> 8
    np.testing.assert_array_equal(ps.counts, 5)
    for k, mean in enumerate(seen):
        np.testing.assert_allclose(ps.means[:, k], mean)
    np.testing.assert_array_equal(ps.observation_counts[:, :5], 1)


def test_views_are_read_only():
    ps = ParticleSet(3)
    for view in (ps.poses, ps.means, ps.covariances, ps.log_weights, ps.counts):
        with pytest.raises(ValueError):
            view[...] = 0


def test_resampled_particles_own_their_maps():
    rng = np.random.default_rng(1)
    ps = ParticleSet(4)
    mean, cov = _landmarks(rng, 4)
    ps.append_landmarks(np.arange(4), mean, cov)
    ps.resample([2, 2, 2, 0])
    before_mu, before_sigma = ps.means.copy(), ps.covariances.copy()
    ps.write_landmarks(np.array([1]), np.array([0]), np.array([[9.0, 9.0]]),
                       np.eye(2)[None] * 5.0)
    changed = np.any(ps.means != before_mu, axis=(1, 2))
    np.testing.assert_array_equal(changed, [False, True, False, False])
    np.testing.assert_array_equal(ps.covariances[[0, 2, 3]], before_sigma[[0, 2, 3]])


@st.composite
def _operations(draw):
    n = draw(st.integers(1, 6))
    ops = []
    for _ in range(draw(st.integers(1, 25))):
        kind = draw(st.sampled_from(["append", "write", "resample", "resample"]))
        if kind == "append":
            rows = draw(st.lists(st.integers(0, 5), min_size=1, max_size=6, unique=True))
            ops.append(("append", rows))
        elif kind == "write":
            ops.append(("write", draw(st.integers(0, 5)), draw(st.integers(0, 40))))
        else:
            size = draw(st.integers(1, 8))
            ops.append(("resample", draw(st.lists(st.integers(0, 7), min_size=size,
                                                  max_size=size))))
    return n, ops


@settings(max_examples=120, deadline=None)
@given(_operations(), st.integers(0, 2**32 - 1))
def test_resampling_equals_copying_whole_maps(spec, seed):
    """The dirty-slot shortcut gives exactly what copying every map would give, and after
    resampling a change to one particle's map changes no other particle."""
    n, ops = spec
    rng = np.random.default_rng(seed)
    ps = ParticleSet(n, capacity=2, row_capacity=8 if seed % 2 else None, grid=SlotGrid(0.5))
    ref_mu = np.zeros((n, 0, 2))
    ref_sigma = np.zeros((n, 0, 2, 2))
    ref_count = np.zeros(n, dtype=int)

    def grow(k):
        nonlocal ref_mu, ref_sigma
        if ref_mu.shape[1] < k:
            extra = k - ref_mu.shape[1]
            ref_mu = np.concatenate([ref_mu, np.zeros((ref_mu.shape[0], extra, 2))], axis=1)
            ref_sigma = np.concatenate(
                [ref_sigma, np.tile(np.eye(2), (ref_sigma.shape[0], extra, 1, 1))], axis=1)

    live_from = seed % (len(ops) + 1)  # the grid is filled on first use: at some step
    for i, op in enumerate(ops):
        if i == live_from:
            ps.grid_index()
        m = ps.n
        if op[0] == "append":
            rows = np.array([r for r in op[1] if r < m], dtype=np.int64)
            if rows.size == 0:
                continue
            mean, cov = _landmarks(rng, rows.size)
            slots = ps.append_landmarks(rows, mean, cov)
            np.testing.assert_array_equal(slots, ref_count[rows])
            grow(int(slots.max()) + 1)
            ref_mu[rows, slots] = mean
            ref_sigma[rows, slots] = cov
            ref_count[rows] += 1
        elif op[0] == "write":
            row = op[1] % m
            if ref_count[row] == 0:
                continue
            slot = op[2] % ref_count[row]
            mean, cov = _landmarks(rng, 1)
            before = ps.means.copy()
            ps.write_landmarks(np.array([row]), np.array([slot]), mean, cov)
            others = np.arange(m) != row
            np.testing.assert_array_equal(ps.means[others], before[others])
            ref_mu[row, slot] = mean[0]
            ref_sigma[row, slot] = cov[0]
        else:
            idx = np.array([i % m for i in op[1]])
            ps.resample(idx)
            ref_mu, ref_sigma, ref_count = ref_mu[idx], ref_sigma[idx], ref_count[idx]
        assert ps.n == ref_count.shape[0]
        np.testing.assert_array_equal(ps.counts, ref_count)
        for row in range(ps.n):
            k = ref_count[row]
            np.testing.assert_array_equal(ps.means[row, :k], ref_mu[row, :k])
            np.testing.assert_array_equal(ps.covariances[row, :k], ref_sigma[row, :k])
    # The spatial index finds every landmark of every particle.
    for row in range(ps.n):
        for slot in range(ref_count[row]):
            p = ref_mu[row, slot]
            assert slot in ps.grid_index().query(p - 1e-9, p + 1e-9)


def test_known_correspondence_slots_are_shared():
    rng = np.random.default_rng(2)
    ps = ParticleSet(3)
    for landmark_id in (17, 4, 9):
        mean, cov = _landmarks(rng, 3)
        ps.append_known(landmark_id, mean, cov)
    assert ps.slot_of_id == {17: 0, 4: 1, 9: 2}
    np.testing.assert_array_equal(ps.id_of_slot, [17, 4, 9])
    ps.resample([1, 1, 0])
    assert ps.slot_of_id == {17: 0, 4: 1, 9: 2}
    with pytest.raises(ValueError, match="already"):
        ps.append_known(4, *_landmarks(rng, 3))


def test_preload_gives_every_particle_the_same_clean_map():
    rng = np.random.default_rng(3)
    ps = ParticleSet(5, grid=SlotGrid(1.0))
    mean, cov = _landmarks(rng, 40)
    ps.preload(mean, cov)
    assert ps.dirty_slots == frozenset()
    np.testing.assert_array_equal(ps.counts, 40)
    for row in range(5):
        np.testing.assert_array_equal(ps.means[row, :40], mean)
    ps.write_landmarks(np.array([0]), np.array([7]), mean[7:8] + 0.01, cov[7:8])
    assert ps.dirty_slots == frozenset({7})
    ps.resample([1, 2, 3, 4, 4])  # particle 0 (the only one that differs) is dropped
    for _ in range(16):  # dirty slots are re-checked every few resamplings
        ps.resample([0, 1, 2, 3, 4])
    assert ps.dirty_slots == frozenset()
    with pytest.raises(ValueError, match="without landmarks"):
        ps.preload(mean, cov)


def test_resample_rejects_bad_indices():
    ps = ParticleSet(3)
    for bad in ([], [0, 3], [-1]):
        with pytest.raises(ValueError, match="indices"):
            ps.resample(bad)


def test_sector_bounds_cover_the_sector():
    rng = np.random.default_rng(4)
    poses = np.column_stack([rng.uniform(-1, 1, (5, 2)), rng.uniform(-np.pi, np.pi, 5)])
    lo, hi = sector_bounds(poses, 1.1, np.pi / 2)
    ang = poses[:, 2:3] + np.linspace(-np.pi / 2, np.pi / 2, 181)[None]
    rad = np.linspace(0, 1.1, 12)[:, None, None]
    px = poses[None, :, 0:1] + rad * np.cos(ang)[None]
    py = poses[None, :, 1:2] + rad * np.sin(ang)[None]
    assert px.min() >= lo[0] - 1e-12 and py.min() >= lo[1] - 1e-12
    assert px.max() <= hi[0] + 1e-12 and py.max() <= hi[1] + 1e-12
