"""Videos: the demo's --video and gymnasium's RecordVideo with what the ``video`` extra
installs (imageio + imageio-ffmpeg, moviepy)."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.scripts import demo
from PIL import Image

import acslam_gym  # noqa: F401  (registers the env ids)

iio = pytest.importorskip("imageio.v3")


def test_demo_writes_a_readable_video_with_every_step(tmp_path):
    out = tmp_path / "demo"
    video = tmp_path / "clips" / "run.mp4"
    assert demo.main(["--out", str(out), "--max-steps", "12", "--gif-every", "0",
                      "--map", "small_room", "--video", str(video)]) == 0
    frames = iio.imread(video)  # (T, H, W, 3)
    final = np.asarray(Image.open(out / "final.png"))
    assert frames.shape == (12, *final.shape)
    assert frames.dtype == np.uint8 and frames.std() > 10  # a picture, not a blank
    meta = iio.immeta(video)
    assert meta["fps"] == pytest.approx(demo.VIDEO_FPS)
    s = json.loads((out / "summary.json").read_text())
    assert s["video"]["frames"] == 12 and str(video) in s["files"]


def test_demo_rejects_a_video_name_it_cannot_write(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        demo.main(["--out", str(tmp_path), "--video", str(tmp_path / "run.gif")])
    assert exc.value.code == 2 and "--video" in capsys.readouterr().err


def test_record_video_wrapper_writes_episodes(tmp_path):
    pytest.importorskip("moviepy")
    env = gym.make("ACSLAMExplore-v0", render_mode="rgb_array", max_episode_steps=20,
                   render_size=(480, 320))
    env = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"), episode_trigger=lambda e: True,
                                   name_prefix="explore")
    env.reset(seed=0)
    done = False
    while not done:
        _, _, term, trunc, _ = env.step(np.array([0.5, 0.3], np.float32))
        done = term or trunc
    env.close()
    files = sorted((tmp_path / "videos").glob("explore-episode-0.mp4"))
    assert len(files) == 1
    frames = iio.imread(files[0])
    assert frames.shape == (21, 320, 480, 3)  # the reset frame and 20 steps
