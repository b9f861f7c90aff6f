"""In-place resampling of sorted ancestors: the same bits as the resampling through scratch."""

from __future__ import annotations

import numpy as np
import pytest

from acslam_gym.slam import kernels


def _state(rng: np.random.Generator, rows: int, cap: int) -> list[np.ndarray]:
    """A particle set's arrays with random contents and a random set of dirty slots."""
    poses = rng.standard_normal((rows, 3))
    count = rng.integers(0, cap + 1, rows)
    mu = rng.standard_normal((rows, cap, 2))
    sigma = rng.standard_normal((rows, cap, 2, 2))
    n_obs = rng.integers(0, 9, (rows, cap))
    exist = rng.standard_normal((rows, cap))
    dirty = rng.random(cap) < 0.6
    dirty_list = np.zeros(cap, dtype=np.int64)
    slots = np.flatnonzero(dirty)
    dirty_list[: slots.size] = rng.permutation(slots)
    n_dirty = np.array([slots.size], dtype=np.int64)
    written = dirty & (rng.random(cap) < 0.5)
    resamples = np.array([rng.integers(0, 8)], dtype=np.int64)
    return [poses, count, mu, sigma, n_obs, dirty, written, dirty_list, n_dirty, resamples,
            exist]


@pytest.mark.parametrize("seed", range(40))
def test_resample_sorted_equals_resample_particles(seed):
    rng = np.random.default_rng(seed)
    rows, cap = int(rng.integers(1, 12)), int(rng.integers(1, 7))
    n = int(rng.integers(1, rows + 1))  # particles now
    n_out = int(rng.integers(1, rows + 1))  # particles after
    idx = np.sort(rng.integers(0, n, n_out)).astype(np.int64)
    a = _state(rng, rows, cap)
    before = [x.copy() for x in a]
    b = [x.copy() for x in a]
    kernels.resample_particles(idx.copy(), n_out, *a)
    kernels.resample_sorted(idx.copy(), n_out, *b)
    # the particles (rows 0..n_out-1) and the bookkeeping are the same bits
    for i in (0, 1, 2, 3, 4, 10):
        np.testing.assert_array_equal(a[i][:n_out], b[i][:n_out])
    for i in range(5, 10):
        np.testing.assert_array_equal(a[i], b[i])
    # row r is a copy of idx[r]: pose, count, dirty slots
    np.testing.assert_array_equal(b[0][:n_out], before[0][idx])
    np.testing.assert_array_equal(b[1][:n_out], before[1][idx])
    dirty = before[7][: int(before[8][0])]
    np.testing.assert_array_equal(b[2][:n_out][:, dirty], before[2][idx][:, dirty])
    # the rows past n_out are not copied, except for the slots the check made clean
    made_clean = np.array([k for k in dirty if not b[5][k]], dtype=np.int64)
    kept = np.setdiff1d(np.arange(cap), made_clean)
    np.testing.assert_array_equal(b[0][n_out:], before[0][n_out:])
    np.testing.assert_array_equal(b[2][n_out:][:, kept], before[2][n_out:][:, kept])
    for i in (2, 3, 4, 10):  # a clean slot holds the same bits in every row
        np.testing.assert_array_equal(b[i][:, made_clean], np.repeat(
            b[i][:1, made_clean], rows, axis=0))


def _whole_map_generation(ref: list[np.ndarray], idx: np.ndarray) -> list[np.ndarray]:
    """The next generation by copying every ancestor's whole map (poses, counts, means,
    covariances, observation counts, existence)."""
    return [x[idx].copy() for x in ref]


@pytest.mark.parametrize("seed", range(30))
def test_population_changes_equal_copying_whole_maps(seed):
    """Low-variance resampling to changing populations (ACSLAM's Eq. 16), with the rows past
    the population left uncopied, gives every particle exactly its ancestor's whole map,
    also for rows that become particles again after steps outside the population."""
    rng = np.random.default_rng(seed)
    rows, cap = 9, 6
    poses = rng.standard_normal((rows, 3))
    count = np.full(rows, cap, dtype=np.int64)
    mu = np.zeros((rows, cap, 2))
    sigma = np.tile(np.eye(2), (rows, cap, 1, 1))
    n_obs = np.zeros((rows, cap), dtype=np.int64)
    exist = np.zeros((rows, cap))
    dirty = np.zeros(cap, dtype=np.bool_)
    written = np.zeros(cap, dtype=np.bool_)
    dirty_list = np.zeros(cap, dtype=np.int64)
    n_dirty = np.zeros(1, dtype=np.int64)
    resamples = np.zeros(1, dtype=np.int64)
    n = int(rng.integers(1, rows + 1))
    ref = [poses[:n].copy(), count[:n].copy(), mu[:n].copy(), sigma[:n].copy(),
           n_obs[:n].copy(), exist[:n].copy()]
    idx = np.zeros(rows, dtype=np.int64)
    for _ in range(60):
        # a step: some particles write some slots (as the step kernels do)
        for m in range(n):
            for k in rng.choice(cap, int(rng.integers(0, 3)), replace=False).tolist():
                if rng.random() < 0.5:
                    continue
                v = rng.standard_normal(4)
                mu[m, k] = ref[2][m, k] = v[:2]
                sigma[m, k, 0, 0] = ref[3][m, k, 0, 0] = v[2]
                exist[m, k] = ref[5][m, k] = v[3]
                n_obs[m, k] += 1
                ref[4][m, k] += 1
                kernels.mark_dirty(dirty, written, dirty_list, n_dirty, k)
        w = rng.random(n)
        n_out = int(rng.integers(1, rows + 1))
        kernels.next_generation(w / w.sum(), n, n_out, float(rng.random()), idx, poses, count,
                                mu, sigma, n_obs, dirty, written, dirty_list, n_dirty,
                                resamples, exist)
        ref = _whole_map_generation(ref, idx[:n_out])
        n = n_out
        for got, want in zip((poses, count, mu, sigma, n_obs, exist), ref, strict=True):
            np.testing.assert_array_equal(got[:n], want)
        for k in range(cap):  # a clean slot holds the same bits in every row
            if not dirty[k]:
                for a in (mu, sigma, n_obs, exist):
                    np.testing.assert_array_equal(a[:, k], np.repeat(a[:1, k], rows, axis=0))


@pytest.mark.parametrize("seed", range(20))
def test_sort_slots_sorts_in_place(seed):
    rng = np.random.default_rng(seed)
    a = rng.integers(0, 50, int(rng.integers(0, 60))).astype(np.int64)
    n = int(rng.integers(0, a.size + 1))
    got = a.copy()
    kernels.sort_slots(got, n)
    np.testing.assert_array_equal(got[:n], np.sort(a[:n]))
    np.testing.assert_array_equal(got[n:], a[n:])
