"""acslam_gym.scripts.reproduce_table1 end to end on tiny settings."""

from __future__ import annotations

import json

import pytest
from acslam_gym.scripts import reproduce_table1 as t1

FILTER_KEYS = ("runtime_s", "mean_position_error_m", "mean_position_error_px", "mean_particles",
               "final_landmarks", "runs")


def test_table1_writes_json_md_and_pngs(tmp_path, capsys):
    out = tmp_path / "t1"
    assert t1.main(["--seeds", "2", "--steps", "60", "--out", str(out)]) == 0
    report = json.loads((out / "table1.json").read_text())
    assert set(report["filters"]) == set(t1.ALL)
    for name in t1.ALL:
        f = report["filters"][name]
        for key in FILTER_KEYS:
            assert key in f, (name, key)
        assert len(f["runs"]) == 2
        for key in ("mean", "ci95_low", "ci95_high", "n"):
            assert key in f["runtime_s"]
        assert f["mean_position_error_px"]["mean"] == pytest.approx(
            100 * f["mean_position_error_m"]["mean"])
        assert f["runtime_s"]["mean"] > 0
    assert report["filters"]["fastslam2"]["mean_particles"]["mean"] == 16
    assert 10 <= report["filters"]["acslam"]["mean_particles"]["mean"] <= 20
    # the equal-population variants take ACSLAM's mean population of the same run
    for i in range(2):
        m = report["filters"]["acslam"]["runs"][i]["mean_particles"]
        for name in ("fastslam1_equal", "fastslam2_equal", "ceslam_equal"):
            assert report["filters"][name]["runs"][i]["mean_particles"] == round(m)
        assert report["filters"]["acslam_fixed"]["runs"][i]["mean_particles"] == 16
    # operation counts beside the runtimes: the gated filters evaluate fewer pairs
    ops = {n: report["filters"][n]["runs"][0]["operations"] for n in t1.ALL}
    assert ops["fastslam1"]["gate_tests"] == 0 and ops["ceslam"]["gate_tests"] > 0
    assert ops["ceslam"]["pair_evaluations"] < ops["fastslam2"]["pair_evaluations"]
    assert ops["fastslam2"]["particle_steps"] == 16 * 60
    ratio = report["filters"]["acslam"]["runtime_ratio_to_fastslam2"]
    assert ratio["n"] == 2 and ratio["mean"] > 0
    assert report["paper"]["acslam"] == {"runtime_s": 56.64, "error_px": 1.15}
    assert report["comparison"]["runtime_ratio"]["fastslam2"] == pytest.approx(1.0)
    assert "machine" in report and "command" in report
    md = (out / "table1.md").read_text()
    assert "| ACSLAM | 56.64 |" in md and "| FastSLAM 2.0 | 99.46 |" in md
    for png in ("table1_population.png", "table1_xy_error.png", "table1_trajectories.png"):
        assert (out / png).stat().st_size > 10_000
    assert "written to" in capsys.readouterr().out


def test_table1_seeded_runs_are_identical(tmp_path):
    args = t1.build_parser().parse_args(["--seeds", "1", "--steps", "40"])
    params = t1.SLAMParams.paper()
    log_a, res_a = t1.run_one(0, args, params)
    log_b, res_b = t1.run_one(0, args, params)
    for name in t1.ALL:
        assert (res_a[name][0].best == res_b[name][0].best).all()
        assert (res_a[name][0].n_particles == res_b[name][0].n_particles).all()
        assert res_a[name][1] == res_b[name][1]


def test_table1_heading_noise_reaches_simulator_and_filters(tmp_path):
    params = t1.table1_params(1, 2e-7)
    assert params.var_dtheta == 2e-7
    assert t1.world_config(params).odometry.var_dtheta == 2e-7
    # the default is the documented 1.2e-5 in both, i.e. the plain paper configuration
    assert t1.world_config(t1.table1_params()) == t1.WorldConfig()
    out = tmp_path / "t1"
    assert t1.main(["--seeds", "1", "--steps", "30", "--heading-noise", "2e-7",
                    "--out", str(out)]) == 0
    report = json.loads((out / "table1.json").read_text())
    assert report["settings"]["heading_noise_rad2"] == 2e-7
    assert report["settings"]["params"]["var_dtheta"] == 2e-7


def test_table1_particle_scale_multiplies_the_populations(tmp_path):
    out = tmp_path / "t1"
    assert t1.main(["--seeds", "1", "--steps", "30", "--particle-scale", "3",
                    "--out", str(out)]) == 0
    report = json.loads((out / "table1.json").read_text())
    st = report["settings"]
    assert (st["particle_scale"], st["n_particles"], st["m_min"], st["m_max"]) == (3, 48, 30, 60)
    assert report["filters"]["fastslam2"]["mean_particles"]["mean"] == 48
    assert 30 <= report["filters"]["acslam"]["mean_particles"]["mean"] <= 60
    assert "48 particles (fixed filters), ACSLAM M in [30, 60]" in (out / "table1.md").read_text()


def test_kernels_are_compiled_before_the_first_timed_run(monkeypatch):
    """warm_up runs every filter once per process before run_one times anything, and only
    once: no run's runtime includes numba's compile (or cache load)."""
    params = t1.table1_params()
    monkeypatch.setattr(t1, "_WARM_PIDS", set())
    calls: list[str] = []
    real_make_filter = t1.make_filter

    def spy(name, *a, **kw):
        calls.append(name)
        return real_make_filter(name, *a, **kw)

    monkeypatch.setattr(t1, "make_filter", spy)
    t1.warm_up(params)
    assert calls == list(t1.FILTERS)
    t1.warm_up(params)  # a second call in the same process does nothing
    assert calls == list(t1.FILTERS)


def test_table1_against_an_earlier_run_pairs_the_runs(tmp_path, capsys):
    first, second = tmp_path / "a", tmp_path / "b"
    assert t1.main(["--seeds", "2", "--steps", "40", "--out", str(first)]) == 0
    old = str(first / "table1.json")
    assert t1.main(["--seeds", "2", "--steps", "40", "--out", str(second),
                    "--against", old]) == 0
    cmp = json.loads((second / "against.json").read_text())
    assert set(cmp["filters"]) == set(t1.FILTERS)
    for c in cmp["filters"].values():  # the same seeds give the same runs: no difference
        assert c["env_seeds"] == [0, 1] and c["error_px_new"] == c["error_px_old"]
        assert c["error_px"]["mean"] == 0.0 and c["error_px"]["verdict"] == "undecidable"
    assert "| FastSLAM 2.0 | 2 |" in (second / "against.md").read_text()
    assert "FastSLAM 2.0 error +0.00 px" in capsys.readouterr().out
    # other settings, or seeds the file does not hold: a usage error before anything runs
    assert t1.main(["--seeds", "2", "--steps", "30", "--out", str(tmp_path / "c"),
                    "--against", old]) == 2
    assert t1.main(["--seeds", "2", "--seed", "5", "--steps", "40", "--against", old,
                    "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "its steps is 40, this run's 30" in err and "fewer than 2 runs" in err
    assert not (tmp_path / "c").exists()
