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
    n_out = int(rng.integers(1, rows + 1))  # particles after (rows past it copy idx[0])
    idx = np.sort(rng.integers(0, n, n_out)).astype(np.int64)
    a = _state(rng, rows, cap)
    before = [x.copy() for x in a]
    b = [x.copy() for x in a]
    kernels.resample_particles(idx.copy(), n_out, *a)
    kernels.resample_sorted(idx.copy(), n_out, *b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    # row r is a copy of idx[r] (rows past n_out of idx[0]): pose, count, dirty slots
    src = np.array([idx[r] if r < n_out else idx[0] for r in range(rows)])
    np.testing.assert_array_equal(b[0], before[0][src])
    np.testing.assert_array_equal(b[1], before[1][src])
    dirty = before[7][: int(before[8][0])]
    np.testing.assert_array_equal(b[2][:, dirty], before[2][src][:, dirty])


@pytest.mark.parametrize("seed", range(20))
def test_sort_slots_sorts_in_place(seed):
    rng = np.random.default_rng(seed)
    a = rng.integers(0, 50, int(rng.integers(0, 60))).astype(np.int64)
    n = int(rng.integers(0, a.size + 1))
    got = a.copy()
    kernels.sort_slots(got, n)
    np.testing.assert_array_equal(got[:n], np.sort(a[:n]))
    np.testing.assert_array_equal(got[n:], a[n:])
