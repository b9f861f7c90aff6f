"""acslam_gym.scripts.reproduce_table2 end to end on tiny settings, and its helpers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from acslam_gym.scripts import reproduce_table2 as t2

RUN_KEYS = ("wall_time_s", "sim_time_s", "steps", "coverage_final", "steps_to_90",
            "steps_to_99", "path_length_m", "collisions", "frontiers_left")


def test_table2_writes_json_md_and_pngs(tmp_path, capsys):
    out = tmp_path / "t2"
    assert t2.main(["--seeds", "1", "--out", str(out), "--max-steps", "60",
                    "--snapshot-coverage", "0.05"]) == 0
    report = json.loads((out / "table2.json").read_text())
    assert report["maps"] == ["sparse", "compressed"]
    for m in ("sparse", "compressed"):
        (run,) = report[m]["runs"]
        for key in RUN_KEYS:
            assert key in run, key
        assert run["steps"] == 60 and run["steps_to_99"] is None
        summary = report[m]["summary"]
        assert summary["steps"]["mean"] == 60 and summary["steps"]["n"] == 1
        assert summary["steps_to_99"]["n"] == 0 and summary["never_reached_99"] == 1
        assert summary["successes"] == 0  # 6 s of exploration is not enough
    assert report["settings"]["noise"] == "none" and "machine" in report
    assert report["paper_s"] == {"sparse": 854.0, "compressed": 1577.0}
    md = (out / "table2.md").read_text()
    assert "| sparse | 854 |" in md and "| compressed | 1577 |" in md and "NOT met" in md
    for png in ("table2_coverage.png", "table2_snapshots.png"):
        assert (out / png).stat().st_size > 10_000
    assert "written to" in capsys.readouterr().out


def test_start_pose_jitter_is_seeded_and_small():
    a, b = t2.start_pose("sparse", 3), t2.start_pose("sparse", 3)
    np.testing.assert_array_equal(a, b)
    base = np.array([0.6, 0.6, 0.0])
    assert np.all(np.abs(a[:2] - base[:2]) <= t2.START_JITTER_M)
    assert abs(a[2]) <= t2.START_JITTER_RAD
    assert not np.array_equal(t2.start_pose("sparse", 4), a)


def test_ci95():
    s = t2.ci95([1.0, 2.0, 3.0, None])
    assert s["n"] == 3 and s["mean"] == pytest.approx(2.0)
    half = 4.302652729911275 * 1.0 / math.sqrt(3)  # t(0.975, 2) * sd / sqrt(n)
    assert s["ci95_low"] == pytest.approx(max(0.0, 2.0 - half))
    assert s["ci95_high"] == pytest.approx(2.0 + half)
    assert t2.ci95([0.99, 1.0], 0.0, 1.0)["ci95_high"] == 1.0  # clipped to the range
    assert t2.ci95([]) ["mean"] is None and t2.ci95([5.0])["ci95_low"] is None


def test_frontier_directions_option(tmp_path, monkeypatch):
    from acslam_gym.explore.params import PAPER_FRONTIER_ANGLES

    used = []
    original = t2.run_episode

    def spy(env, explorer, **kwargs):
        used.append(explorer.params.frontier_angles)
        return original(env, explorer, **kwargs)

    monkeypatch.setattr(t2, "run_episode", spy)

    assert t2.frontier_angles(5) == PAPER_FRONTIER_ANGLES  # the paper's five
    np.testing.assert_allclose(np.degrees(t2.frontier_angles(9)), np.arange(-90, 91, 22.5))
    with pytest.raises(ValueError, match="--frontier-directions must be an integer >= 2, got 1"):
        t2.frontier_angles(1)
    out = tmp_path / "t2"
    assert t2.main(["--seeds", "1", "--maps", "sparse", "--max-steps", "40",
                    "--frontier-directions", "9", "--out", str(out)]) == 0
    report = json.loads((out / "table2.json").read_text())
    assert report["settings"]["frontier_directions_deg"] == pytest.approx(
        list(np.arange(-90, 91, 22.5)))
    assert used == [t2.frontier_angles(9)]  # the explorer that ran had the nine directions
