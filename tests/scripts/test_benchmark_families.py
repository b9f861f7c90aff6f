"""benchmark-exploration reports per map family (procedural, the paper's Case II, the
building families)."""

import json

from acslam_gym.scripts import benchmark_exploration
from acslam_gym.scripts.benchmark_exploration import map_families, map_family


def test_map_family_names():
    assert map_family("procedural") == "procedural"
    assert map_family("sparse") == map_family("compressed") == "case_ii"
    assert map_family("office:3") == "office"
    assert map_family("turtlebot3_world") == "pillar_field"
    assert map_families(["sparse", "office:0", "compressed"]) == {
        "case_ii": ["sparse", "compressed"], "office": ["office:0"]}


def test_the_benchmark_reports_each_family(tmp_path):
    out = tmp_path / "fam"
    assert benchmark_exploration.main([
        "--seeds", "1", "--maps", "sparse,compressed,pillar_hall:0", "--max-steps", "40",
        "--workers", "1", "--policies", "frontier_explorer,nearest", "--out", str(out),
    ]) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["config"]["families"] == {"case_ii": ["sparse", "compressed"],
                                         "pillar_hall": ["pillar_hall:0"]}
    for p in res["policies"].values():
        fam = p["per_family"]
        assert fam["case_ii"]["n_runs"] == 2 and fam["pillar_hall"]["n_runs"] == 1
    md = (out / "results.md").read_text()
    assert "## Family `case_ii` (sparse, compressed)" in md
    assert "## Family `pillar_hall` (pillar_hall:0)" in md
