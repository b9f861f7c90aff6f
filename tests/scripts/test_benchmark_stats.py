"""The robust aggregates of acslam_gym.scripts.benchmark_exploration on synthetic runs."""

from __future__ import annotations

import numpy as np
import pytest
from acslam_gym.scripts import benchmark_exploration as be

from acslam_gym import stats


def _runs(policy: str, cov: list[list[float]], steps: list[list[int | None]]) -> list[dict]:
    maps = ["a", "b"]
    return [{"policy": policy, "map": maps[k], "seed": s, "coverage_final": cov[s][k],
             "steps_to_90": steps[s][k]} for s in range(len(cov)) for k in range(2)]


def test_robust_aggregates_follow_the_definitions():
    runs = (_runs("ref", [[0.5, 0.6], [0.7, 0.8], [0.9, 1.0]], [[None, 50], [40, 30], [20, 10]])
            + _runs("new", [[0.9, 0.9], [0.9, 0.9], [0.9, 0.9]], [[5, 5], [5, 5], [5, 5]]))
    rob = be.robust(runs, ["ref", "new"], ["a", "b"], "ref", budget=100)
    ref_cov = np.array([[0.5, 0.6], [0.7, 0.8], [0.9, 1.0]])
    assert rob["iqm_coverage_final"]["ref"]["estimate"] == pytest.approx(stats.iqm(ref_cov))
    assert rob["iqm_steps_to_90_censored"]["ref"]["estimate"] == pytest.approx(
        stats.iqm([[100, 50], [40, 30], [20, 10]]))  # never reached: the budget
    poi = rob["probability_of_improvement"]["new"]
    # coverage: task a beats 0.5, 0.7, ties 0.9 -> (1 + 1 + 0.5) / 3; task b: 0.6, 0.8 win,
    # 1.0 loses -> 2 / 3
    assert poi["coverage_final"]["estimate"] == pytest.approx((2.5 / 3 + 2 / 3) / 2)
    assert poi["steps_to_90_censored"]["estimate"] == pytest.approx(1.0)  # always sooner
    prof = rob["performance_profile"]["policies"]["new"]["fraction"]
    assert prof[0] == 1.0 and prof[89] == 1.0 and prof[90] == 0.0  # all runs at 0.9
    assert "new" in be.markdown({**_results(runs, rob)})


def test_robust_needs_a_seed_every_policy_finished():
    runs = _runs("ref", [[0.5, 0.6]], [[None, 5]])
    assert be.robust(runs, ["ref", "other"], ["a", "b"], "ref", budget=10) is None


def _results(runs, rob):
    base = {"n_runs": 3, "per_map": {}}
    for m in ("coverage_final", "steps_to_90", "steps_to_99", "path_to_90_m", "path_length_m",
              "heading_change_per_m",
              "collisions", "wall_time_s"):
        base[m] = {"mean": None, "ci95": None, "n_reached": 0, "censored": {"mean": None}}
    return {"command": "acslam benchmark-exploration", "machine": {"cpu": "x", "cores": 2,
            "python": "3"}, "config": {"test_map_seeds": [], "workers": 1, "maps": [],
            "seeds": 3, "noise": "paper", "max_control_steps": 100},
            "policies": {"ref": base, "new": base}, "robust": rob}
