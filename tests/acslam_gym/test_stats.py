"""acslam_gym.stats against hand-computed values and, where installed, against rliable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from acslam_gym import stats


def test_mean_ci_student_t_and_clipping():
    s = stats.mean_ci([1.0, 2.0, 3.0, None, float("nan")])
    half = 4.302652729911275 * 1.0 / math.sqrt(3)  # t(0.975, 2) * sd / sqrt(n)
    assert s["n"] == 3 and s["mean"] == 2.0 and s["std"] == 1.0
    assert s["ci95_low"] == pytest.approx(2.0 - half) and s["ci95"][1] == pytest.approx(2 + half)
    assert stats.mean_ci([0.99, 1.0], 0.0, 1.0)["ci95_high"] == 1.0
    assert stats.mean_ci([])["mean"] is None
    one = stats.mean_ci([5.0])
    assert one["mean"] == 5.0 and one["ci95"] is None and one["std"] is None


def test_paired_difference_drops_incomplete_pairs():
    d = stats.paired_difference([1.0, 2.0, None, 4.0], [0.5, 1.0, 3.0, 3.0])
    assert d["n"] == 3 and d["mean"] == pytest.approx((0.5 + 1.0 + 1.0) / 3)
    with pytest.raises(ValueError, match="same length"):
        stats.paired_difference([1.0], [1.0, 2.0])


def test_mean_curve_pads_with_the_last_value():
    c = stats.mean_curve([[0.0, 1.0], [0.0, 0.5, 0.75]])
    assert c["mean"] == [0.0, 0.75, 0.875]


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 scores over 2 tasks: sorted 1..8, the middle half is 3, 4, 5, 6
    scores = np.array([[1.0, 8.0], [2.0, 7.0], [3.0, 6.0], [4.0, 5.0]])
    assert stats.iqm(scores) == pytest.approx(4.5)
    assert stats.iqm([10.0, 0.0, 1.0, 2.0]) == pytest.approx(1.5)  # middle of 0, 1, 2, 10


def test_probability_of_improvement_by_hand():
    x = np.array([[3.0], [1.0]])
    y = np.array([[2.0], [1.0]])
    # pairs (3,2) win, (3,1) win, (1,2) loss, (1,1) tie: (1 + 1 + 0 + 0.5) / 4
    assert stats.probability_of_improvement(x, y) == pytest.approx(0.625)
    assert stats.probability_of_improvement(y, x) == pytest.approx(0.375)
    two = stats.probability_of_improvement(np.array([[1.0, 5.0]]), np.array([[0.0, 9.0]]))
    assert two == pytest.approx(0.5)  # task 1: 1, task 2: 0
    with pytest.raises(ValueError, match="same tasks"):
        stats.probability_of_improvement(np.ones((2, 2)), np.ones((2, 3)))


def test_performance_profile_by_hand():
    scores = np.array([[0.2, 0.9], [0.6, 1.0]])
    prof = stats.performance_profile(scores, [0.0, 0.5, 0.95, 1.0])
    np.testing.assert_allclose(prof, [1.0, 0.75, 0.25, 0.0])


def test_stratified_bootstrap_resamples_within_tasks():
    scores = np.array([[0.0, 10.0], [1.0, 11.0], [2.0, 12.0]])
    boot = stats.stratified_bootstrap(scores, lambda s: s, np.random.default_rng(0), reps=50)
    assert boot.shape == (50, 3, 2)
    assert np.isin(boot[:, :, 0], scores[:, 0]).all() and np.isin(boot[:, :, 1], scores[:, 1]).all()
    est = stats.interval_estimates({"a": scores}, stats.iqm, np.random.default_rng(0), reps=200)
    lo, hi = est["a"]["ci95"]
    assert lo <= est["a"]["estimate"] <= hi
    again = stats.interval_estimates({"a": scores}, stats.iqm, np.random.default_rng(0), reps=200)
    assert again == est  # seeded: identical


def test_poi_interval_brackets_the_estimate():
    rng = np.random.default_rng(1)
    x, y = rng.normal(1.0, 1.0, (10, 3)), rng.normal(0.0, 1.0, (10, 3))
    r = stats.poi_interval(x, y, np.random.default_rng(2), reps=300)
    assert 0.5 < r["estimate"] <= 1.0 and r["ci95"][0] <= r["estimate"] <= r["ci95"][1]


def test_bad_scores_are_rejected():
    with pytest.raises(ValueError, match="finite"):
        stats.iqm([[1.0, float("nan")]])
    with pytest.raises(ValueError, match="shape"):
        stats.iqm(np.ones((2, 2, 2)))


def test_the_definitions_match_rliable():
    metrics = pytest.importorskip("rliable.metrics")
    library = pytest.importorskip("rliable.library")
    rng = np.random.default_rng(3)
    x = np.round(rng.uniform(0, 1, (7, 3)), 2)  # rounded: ties happen
    y = np.round(rng.uniform(0, 1, (7, 3)), 2)
    assert stats.iqm(x) == pytest.approx(metrics.aggregate_iqm(x))
    assert stats.probability_of_improvement(x, y) == pytest.approx(
        metrics.probability_of_improvement(x, y))
    taus = np.linspace(0, 1, 11)
    profiles, _ = library.create_performance_profile({"x": x}, taus, reps=20)
    np.testing.assert_allclose(stats.performance_profile(x, taus), profiles["x"])
    point, ci = library.get_interval_estimates(
        {"x": x}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=4000)
    ours = stats.interval_estimates({"x": x}, stats.iqm, np.random.default_rng(4), reps=4000)
    assert ours["x"]["estimate"] == pytest.approx(point["x"][0])
    np.testing.assert_allclose(ours["x"]["ci95"], ci["x"][:, 0], atol=0.03)


def test_paired_change_detectable_difference_and_verdict():
    new = [1.0, 2.0, 3.0, 4.0]
    c = stats.paired_change(new, [0.5, 1.0, 3.0, 3.0])
    diffs = np.array([0.5, 1.0, 0.0, 1.0])
    t = 3.182446305284263 + 0.9784723123633045  # t(0.975, 3) + t(0.8, 3)
    assert c["detectable"] == pytest.approx(t * diffs.std(ddof=1) / 2.0)
    assert c["verdict"] == "undecidable" and c["ci95_low"] < 0.0 < c["ci95_high"]
    assert stats.paired_change([2.0, 3.1, 4.0], [1.0, 2.0, 3.05])["verdict"] == "worse"
    assert stats.paired_change([1.0, 2.0, 3.05], [2.0, 3.1, 4.0])["verdict"] == "better"
    assert stats.paired_change([1.0], [2.0])["detectable"] is None
