"""Statistics of repeated runs: Student-t intervals, paired differences, and the robust
aggregates of Agarwal et al. (2021, "Deep RL at the edge of the statistical precipice",
the ``rliable`` library): interquartile mean with stratified-bootstrap intervals,
probability of improvement and performance profiles.

Scores for the robust aggregates are ``(runs, tasks)`` arrays: one column per task (a map,
or a map family), one row per run (a seed). The definitions follow ``rliable``'s
(``metrics.aggregate_iqm``, ``metrics.probability_of_improvement``,
``library.create_performance_profile`` and its stratified bootstrap with percentile
intervals); ``tests/acslam_gym/test_stats.py`` checks them against hand-computed values
and, where it is installed (the ``stats`` extra), against ``rliable`` itself. Everything
here is numpy and scipy, so it costs nothing to import beside them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np

#: Default number of bootstrap resamples (rliable's default is 2000 as well).
BOOTSTRAP_REPS = 2000


# ---------------------------------------------------------------------- t intervals
def mean_ci(values: Iterable[float | None], lo: float | None = None,
            hi: float | None = None, level: float = 0.95) -> dict[str, Any]:
    """Mean and Student-t confidence interval of the finite non-null ``values``.

    Returns ``n`` (values used), ``mean``, ``std`` (sample, ``ddof=1``), ``ci95_low``,
    ``ci95_high`` and the pair ``ci95``; the interval is clipped to the metric's range
    ``[lo, hi]`` when given (coverage cannot exceed 1). With no value everything but ``n``
    is None; with one value the mean is that value and the interval and ``std`` are None.
    """
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    n = int(v.size)
    out: dict[str, Any] = {"n": n, "mean": None, "std": None, "ci95_low": None,
                           "ci95_high": None, "ci95": None}
    if n == 0:
        return out
    out["mean"] = float(v.mean())
    if n == 1:
        return out
    from scipy import stats

    sd = float(v.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1)) * sd / math.sqrt(n)
    low, high = out["mean"] - half, out["mean"] + half
    if lo is not None:
        low = max(low, lo)
    if hi is not None:
        high = min(high, hi)
    out.update(std=sd, ci95_low=low, ci95_high=high, ci95=[low, high])
    return out


def paired_difference(a: Sequence[float | None], b: Sequence[float | None]) -> dict[str, Any]:
    """:func:`mean_ci` of the per-pair differences ``a[i] - b[i]`` over the pairs where
    both values exist (``a`` and ``b`` are aligned: the same seed and map at index i)."""
    if len(a) != len(b):
        raise ValueError(f"paired samples need the same length, got {len(a)} and {len(b)}")
    return mean_ci([x - y for x, y in zip(a, b, strict=True) if x is not None and y is not None])


def detectable_difference(sd: float, n: int, power: float = 0.8) -> float:
    """The smallest shift of a mean that a two-sided t-test at the 5 % level finds with
    probability ``power`` from ``n`` values of sample sd ``sd``: ``(t_0.975 + t_power) sd /
    sqrt(n)`` with ``n - 1`` degrees of freedom (``n >= 2``)."""
    if n < 2:
        raise ValueError(f"need n >= 2 values, got {n!r}")
    from scipy import stats

    t = float(stats.t.ppf(0.975, n - 1)) + float(stats.t.ppf(power, n - 1))
    return t * sd / math.sqrt(n)


def paired_change(new: Sequence[float | None], old: Sequence[float | None],
                  power: float = 0.8) -> dict[str, Any]:
    """Whether ``new`` is worse than ``old`` (an error: lower is better) on paired runs.

    :func:`paired_difference` of ``new - old`` with ``detectable`` added: the smallest
    difference a two-sided paired t-test at the 5 % level finds with probability ``power``
    given the observed spread ``s`` of the differences, ``(t_0.975 + t_power) s /
    sqrt(n)``; and ``verdict``: ``"worse"`` when the 95 % interval lies above 0,
    ``"better"`` when it lies below, else ``"undecidable"`` (the runs tell neither;
    differences of ``detectable`` and more would have shown)."""
    out = paired_difference(new, old)
    n = out["n"]
    out.update(power=power, detectable=None, verdict="undecidable")
    if n < 2:
        return out
    out["detectable"] = detectable_difference(out["std"], n, power)
    if out["ci95_low"] > 0.0:
        out["verdict"] = "worse"
    elif out["ci95_high"] < 0.0:
        out["verdict"] = "better"
    return out


def mean_curve(curves: Sequence[Sequence[float]], level: float = 0.95) -> dict[str, list[float]]:
    """Pointwise mean and t-interval of curves of unequal length (each padded with its
    last value): ``mean``, ``lo``, ``hi`` rounded to 5 decimals."""
    if not curves:
        raise ValueError("mean_curve needs at least one curve")
    n = max(len(c) for c in curves)
    arr = np.array([np.concatenate([np.asarray(c, dtype=np.float64),
                                    np.full(n - len(c), c[-1])]) for c in curves])
    m = arr.mean(axis=0)
    if arr.shape[0] > 1:
        from scipy import stats

        half = (stats.t.ppf(0.5 + level / 2, arr.shape[0] - 1) * arr.std(axis=0, ddof=1)
                / math.sqrt(arr.shape[0]))
    else:
        half = np.zeros_like(m)
    return {"mean": np.round(m, 5).tolist(), "lo": np.round(m - half, 5).tolist(),
            "hi": np.round(m + half, 5).tolist()}


# ---------------------------------------------------------------------- robust aggregates
def _scores(scores: Any) -> np.ndarray:
    s = np.asarray(scores, dtype=np.float64)
    if s.ndim == 1:
        s = s[:, None]
    if s.ndim != 2 or s.shape[0] < 1 or s.shape[1] < 1:
        raise ValueError(f"scores must be a (runs, tasks) array, got shape {s.shape}")
    if not np.isfinite(s).all():
        raise ValueError("scores must be finite (replace a missing run's score first)")
    return s


def iqm(scores: Any) -> float:
    """Interquartile mean: the mean of the middle 50 % of all run x task scores (the 25 %
    trimmed mean over the flattened array, as ``rliable.metrics.aggregate_iqm``).

    The steps of ``scipy.stats.trim_mean(a, 0.25, axis=None)`` (partition at the cuts,
    mean of the middle) without its array-API dispatch: the same value at a fraction of
    the cost; the bootstrap of every benchmark summary calls it 2000 times per score."""
    a = _scores(scores).ravel()
    cut = int(0.25 * a.size)
    return float(np.mean(np.partition(a, (cut, a.size - cut - 1))[cut:a.size - cut]))


def probability_of_improvement(x: Any, y: Any) -> float:
    """P(X > Y): per task, the probability that a random run of X scores higher than a
    random run of Y (ties count one half: the Mann-Whitney U statistic over ``n_x n_y``),
    averaged over the tasks (``rliable.metrics.probability_of_improvement``)."""
    sx, sy = _scores(x), _scores(y)
    if sx.shape[1] != sy.shape[1]:
        raise ValueError(f"x and y need the same tasks, got {sx.shape[1]} and {sy.shape[1]}")
    per_task = []
    for k in range(sx.shape[1]):
        a, b = sx[:, k][:, None], sy[:, k][None, :]
        per_task.append(float(np.mean((a > b) + 0.5 * (a == b))))
    return float(np.mean(per_task))


def performance_profile(scores: Any, taus: Sequence[float]) -> np.ndarray:
    """Score distribution: for each threshold tau, the fraction of runs scoring above tau,
    averaged over the tasks (``rliable.library.create_performance_profile`` with
    ``use_score_distribution=True``)."""
    s = _scores(scores)
    t = np.asarray(taus, dtype=np.float64)
    return np.mean(np.mean(s[None, :, :] > t[:, None, None], axis=1), axis=1)


def stratified_bootstrap(scores: Any, statistic: Callable[[np.ndarray], Any],
                         rng: np.random.Generator, reps: int = BOOTSTRAP_REPS
                         ) -> np.ndarray:
    """``statistic`` of ``reps`` stratified resamples of ``scores``: the runs of each task
    are resampled with replacement within that task. Returns ``(reps, ...)``."""
    s = _scores(scores)
    if reps < 1:
        raise ValueError(f"reps must be >= 1, got {reps}")
    n, k = s.shape
    cols = np.arange(k)[None, :]
    out = []
    for _ in range(int(reps)):
        rows = rng.integers(0, n, size=(n, k))
        out.append(np.asarray(statistic(s[rows, cols]), dtype=np.float64))
    return np.stack(out)


def percentile_interval(samples: np.ndarray, level: float = 0.95) -> tuple[Any, Any]:
    """Percentile interval of bootstrap ``samples`` along axis 0."""
    a = 100.0 * (1.0 - level) / 2.0
    lo, hi = np.percentile(samples, [a, 100.0 - a], axis=0)
    return lo, hi


def interval_estimates(score_dict: Mapping[str, Any], statistic: Callable[[np.ndarray], Any],
                       rng: np.random.Generator, reps: int = BOOTSTRAP_REPS,
                       level: float = 0.95) -> dict[str, dict[str, Any]]:
    """Point estimate and stratified-bootstrap percentile interval of ``statistic`` for
    each entry of ``score_dict`` (``rliable.library.get_interval_estimates``)."""
    out = {}
    for name, scores in score_dict.items():
        point = statistic(_scores(scores))
        lo, hi = percentile_interval(stratified_bootstrap(scores, statistic, rng, reps), level)
        out[name] = {"estimate": np.asarray(point).tolist(), "ci95": [np.asarray(lo).tolist(),
                                                                      np.asarray(hi).tolist()]}
    return out


def poi_interval(x: Any, y: Any, rng: np.random.Generator, reps: int = BOOTSTRAP_REPS,
                 level: float = 0.95) -> dict[str, Any]:
    """:func:`probability_of_improvement` of X over Y with a percentile interval from
    resampling the runs of X and of Y within each task (rliable's pairwise estimate)."""
    sx, sy = _scores(x), _scores(y)
    point = probability_of_improvement(sx, sy)
    nx, ny, k = sx.shape[0], sy.shape[0], sx.shape[1]
    cols = np.arange(k)[None, :]
    boot = np.empty(int(reps))
    for i in range(int(reps)):
        bx = sx[rng.integers(0, nx, size=(nx, k)), cols]
        by = sy[rng.integers(0, ny, size=(ny, k)), cols]
        boot[i] = probability_of_improvement(bx, by)
    lo, hi = percentile_interval(boot, level)
    return {"estimate": point, "ci95": [float(lo), float(hi)]}
