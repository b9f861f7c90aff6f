"""benchmark_floor_plans: runs, writes JSON and Markdown per family, rejects bad options."""

import json

import pytest
from acslam_gym.scripts import benchmark_floor_plans


def test_one_small_map_is_benchmarked_and_written(tmp_path):
    out = tmp_path / "fp"
    code = benchmark_floor_plans.main(["--maps", "turtlebot3_world", "--laser-range", "1.1",
                                       "--max-steps", "3000", "--out", str(out)])
    assert code == 0
    report = json.loads((out / "floor_plans.json").read_text())
    (run,) = report["runs"]
    assert run["family"] == "pillar_field" and run["steps"] > 0
    assert run["coverage"] >= 0.95 and run["target_met"]
    assert run["heading_change_per_m"] > 0 and run["peak_rss_mb"] > 0
    assert report["families"]["pillar_field"]["targets_met"] == 1
    assert "| turtlebot3_world |" in (out / "floor_plans.md").read_text()


@pytest.mark.parametrize("bad", [["--seeds", "0"], ["--laser-range", "-1"],
                                 ["--max-steps", "0"]])
def test_bad_options_are_usage_errors(bad, tmp_path):
    with pytest.raises(SystemExit) as exc:
        benchmark_floor_plans.main([*bad, "--out", str(tmp_path)])
    assert exc.value.code == 2


def test_runs_noise_and_explore_overrides_with_a_per_map_cost_ratio(tmp_path):
    out = tmp_path / "ab"
    code = benchmark_floor_plans.main([
        "--maps", "turtlebot3_world,sparse", "--laser-range", "1.1", "--runs", "2",
        "--noise", "paper", "--explore", "turn_cost=0", "--explore", "path_smoothing=false",
        "--max-steps", "150", "--out", str(out)])
    assert code == 0
    report = json.loads((out / "floor_plans.json").read_text())
    assert report["noise"] == "paper"
    assert report["explore_overrides"] == {"turn_cost": 0, "path_smoothing": False}
    assert [(r["map"], r["seed"]) for r in report["runs"]] == [
        ("turtlebot3_world", 0), ("turtlebot3_world", 1), ("sparse", 0), ("sparse", 1)]
    maps = report["maps"]
    assert maps["turtlebot3_world"]["cost_ratio"] == pytest.approx(1.0)
    assert maps["sparse"]["runs"] == 2 and maps["sparse"]["cost_ratio"] > 0
    assert "cost ratio" in (out / "floor_plans.md").read_text()


@pytest.mark.parametrize("bad", [["--explore", "no_such_field=1"], ["--explore", "turn_cost"],
                                 ["--runs", "0"], ["--noise", "loud"]])
def test_bad_ablation_options_are_usage_errors(bad, tmp_path):
    with pytest.raises(SystemExit) as exc:
        benchmark_floor_plans.main([*bad, "--out", str(tmp_path)])
    assert exc.value.code == 2
