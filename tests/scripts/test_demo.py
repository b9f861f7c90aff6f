"""acslam_gym.scripts.demo end to end on tiny settings."""

from __future__ import annotations

import json

import pytest
from acslam_gym.scripts import demo
from PIL import Image


def test_demo_writes_summary_png_and_gif(tmp_path, capsys):
    out = tmp_path / "demo"
    assert demo.main(["--out", str(out), "--max-steps", "40", "--gif-every", "10",
                      "--map", "small_room", "--seed", "3"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for key in ("steps", "sim_time_s", "wall_time_s", "coverage", "path_length_m",
                "collisions", "mean_pose_error_m", "mean_particles", "frontiers_left",
                "exploration_done", "command", "machine"):
        assert key in s, key
    assert s["steps"] == 40 and s["map"] == "small_room" and s["filter"] == "acslam"
    assert s["sim_time_s"] == pytest.approx(4.0)
    assert 0.0 < s["coverage"] <= 1.0 and s["mean_particles"] >= 1
    img = Image.open(out / "final.png")
    assert img.size[0] > 100
    gif = Image.open(out / "run.gif")
    assert gif.n_frames == 4  # steps 10, 20, 30, 40 (the last one is the final frame)
    assert gif.size[0] < img.size[0]
    text = capsys.readouterr().out
    assert "mean localisation error" in text and "summary.json" in text


def test_demo_without_gif_other_filter_and_noise(tmp_path):
    out = tmp_path / "d2"
    demo.main(["--out", str(out), "--max-steps", "15", "--gif-every", "0", "--map",
               "empty_room", "--filter", "fastslam1", "--noise", "none"])
    s = json.loads((out / "summary.json").read_text())
    assert s["files"] == ["summary.json", "final.png"] and not (out / "run.gif").exists()
    assert s["filter"] == "fastslam1" and s["noise"] == "none"
    assert s["mean_pose_error_m"] == pytest.approx(0.0, abs=1e-6)
