"""The benchmark scripts run end to end on tiny settings and write their JSON.

They print figures; no test asserts a speed (timing asserts are flaky on shared machines).
"""

import json

from acslam_gym.scripts import bench_env, bench_lms_decode, bench_slam, cli


def test_bench_env_writes_every_case(tmp_path, capsys):
    assert bench_env.main(["--out", str(tmp_path), "--steps", "40", "--slow-steps", "5",
                           "--repeats", "1", "--warmup", "5", "--components"]) == 0
    data = json.loads((tmp_path / "bench_env.json").read_text())
    assert set(data["results"]) == {"sensors", "sensors_unwrapped", "sensors_render", "explore",
                                    "cartpole"}
    assert all(r["steps_per_s_median"] > 0 for r in data["results"].values())
    assert "cpu" in data["machine"] and data["command"]
    parts = data["components_us_per_call"]
    assert parts["cast (Lidar.scan_scene_into)"]["operations_per_call"] > 0
    assert parts["ACSLAMSensorsEnv.step"]["us_per_call"] > 0
    out_text = capsys.readouterr().out
    assert "steps/s" in out_text and "machine gauge: CartPole-v1" in out_text
    assert "ACSLAMExplore-v0 / ACSLAMSensors-v0" in out_text


def test_bench_slam_writes_per_filter_figures(tmp_path):
    assert bench_slam.main(["--out", str(tmp_path), "--steps", "10", "--steps-large", "3",
                            "--repeats", "1", "--map-sizes", "100,1000",
                            "--reference-steps", "3", "--reference-block", "2",
                            "--gap-curve"]) == 0
    data = json.loads((tmp_path / "bench_slam.json").read_text())
    assert data["complete"] is True
    for name in ("fastslam1", "fastslam2", "ceslam", "acslam"):
        entry = data["filters"][name]
        assert entry["ms_per_step"] > 0
        assert set(entry["ms_per_step_by_map_size"]) == {"100", "1000"}
        assert entry["ops_per_step_by_map_size"]["1000"]["particle_steps"] > 0
    versus = data["versus_reference"]
    assert set(versus) == {"fastslam2_known", "fastslam2_unknown", "fastslam1_known",
                           "fastslam1_unknown"}
    for v in versus.values():  # the same inputs and draws give the same particles
        assert v["speedup"] > 0 and v["max_pose_difference_m"] < 1e-9
        assert v["whole_log_equals_stepped"] is True
        assert v["blocks"] == 2 and v["block_speedup"] > 0
    curves = data["gap_curve"]
    assert [c["filter"] for c in curves] == ["fastslam2", "fastslam1"]
    assert all(len(c["median_ms"]) == len(c["gaps_ms"]) and min(c["min_ms"]) > 0
               for c in curves)


def test_bench_lms_decode_writes_figures(tmp_path):
    assert bench_lms_decode.main(["--out", str(tmp_path), "--number", "5", "--repeat", "1"]) == 0
    data = json.loads((tmp_path / "bench_lms_decode.json").read_text())
    assert data["results"] and data["command"].startswith("acslam bench-lms-decode")


def test_acslam_cli_dispatches_and_rejects_unknown_commands(capsys):
    assert cli.main(["--help"]) == 0
    assert "demo" in capsys.readouterr().out
    assert cli.main(["no-such-command"]) == 2


def test_docs_figures_are_made_by_a_script(tmp_path):
    from scripts import make_docs_figures

    assert make_docs_figures.main(["--out", str(tmp_path)]) == 0
    for name in ("tutorial_frontiers.png", "tutorial_field.png", "tutorial_slam.png"):
        assert (tmp_path / name).stat().st_size > 1000
