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
