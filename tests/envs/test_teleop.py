"""Keyboard teleop and the interactive viewer, driven through pygame's event queue
(SDL_VIDEODRIVER=dummy, set by tests/conftest.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.envs.teleop import KeyboardTeleop, run_viewer

import acslam_gym  # noqa: F401  (registers the env ids)

pg = pytest.importorskip("pygame")


@pytest.fixture()
def queue():
    pg.display.init()
    pg.event.clear()
    yield
    if pg.display.get_init():  # env.close() shuts the display down
        pg.event.clear()


def _key(kind: int, key: int) -> None:
    pg.event.post(pg.event.Event(kind, key=key, mod=0, unicode="", scancode=0))


def test_keys_drive_v_and_omega(queue):
    t = KeyboardTeleop(speed=0.5)
    t.poll()
    assert t.action().tolist() == [0.0, 0.0]
    _key(pg.KEYDOWN, pg.K_UP)
    t.poll()
    assert t.action().tolist() == [0.5, 0.0]
    _key(pg.KEYDOWN, pg.K_a)  # turn left while going forward
    t.poll()
    assert t.action().tolist() == [0.5, 0.5]
    _key(pg.KEYUP, pg.K_UP)
    _key(pg.KEYDOWN, pg.K_s)
    _key(pg.KEYUP, pg.K_a)
    _key(pg.KEYDOWN, pg.K_RIGHT)
    t.poll()
    assert t.action().tolist() == [-0.5, -0.5]
    _key(pg.KEYDOWN, pg.K_LSHIFT)
    t.poll()
    assert t.action().tolist() == [-1.0, -1.0]
    _key(pg.KEYUP, pg.K_LSHIFT)
    _key(pg.KEYUP, pg.K_s)
    _key(pg.KEYUP, pg.K_RIGHT)
    t.poll()
    assert t.action().tolist() == [0.0, 0.0]
    assert t.action().dtype == np.float32


def test_pause_single_step_and_quit(queue):
    t = KeyboardTeleop()
    assert t.should_step()
    _key(pg.KEYDOWN, pg.K_SPACE)
    t.poll()
    assert t.paused and not t.should_step()
    _key(pg.KEYDOWN, pg.K_n)
    t.poll()
    assert t.should_step() and not t.should_step()  # one step per press
    _key(pg.KEYDOWN, pg.K_PERIOD)
    t.poll()
    assert t.should_step()
    _key(pg.KEYDOWN, pg.K_SPACE)
    t.poll()
    assert not t.paused and t.should_step()
    _key(pg.KEYDOWN, pg.K_n)  # n while running is not a request
    t.poll()
    _key(pg.KEYDOWN, pg.K_SPACE)
    t.poll()
    assert not t.should_step()
    _key(pg.KEYDOWN, pg.K_ESCAPE)
    t.poll()
    assert t.quit and not t.should_step()
    q = KeyboardTeleop()
    pg.event.post(pg.event.Event(pg.QUIT))
    q.poll()
    assert q.quit
    with pytest.raises(ValueError, match="speed"):
        KeyboardTeleop(speed=0.0)


def test_viewer_drives_the_env_pauses_steps_and_quits(queue):
    env = gym.make("ACSLAMExplore-v0", render_mode="human", render_size=(480, 320))
    env.unwrapped.metadata = {**env.unwrapped.metadata, "render_fps": 1000}
    t = KeyboardTeleop(speed=1.0)
    _key(pg.KEYDOWN, pg.K_UP)
    infos = []
    steps = run_viewer(env, t, seed=0, max_frames=5, on_step=lambda k, i: infos.append(i))
    assert steps == 5
    assert infos[-1]["path_length"] > 0.1  # 5 steps at 0.4 m/s, 0.1 s each
    # the teleop's status reached the frame's overlay while attached, and is gone after
    assert not any(s is t for s in env.unwrapped.overlay_sources)
    # paused: frames are redrawn, the env does not move, n advances one step
    _key(pg.KEYDOWN, pg.K_SPACE)
    t2 = KeyboardTeleop()
    assert run_viewer(env, t2, seed=0, max_frames=4) == 0
    assert t2.paused
    _key(pg.KEYDOWN, pg.K_n)
    assert run_viewer(env, t2, seed=0, max_frames=4) == 1
    _key(pg.KEYDOWN, pg.K_q)
    assert run_viewer(env, t2, seed=0, max_frames=100) == 0 and t2.quit
    assert pg.display.get_surface() is not None
    assert pg.display.get_surface().get_size() == (480, 320)
    env.close()
    with pytest.raises(ValueError, match="human"):
        run_viewer(gym.make("ACSLAMExplore-v0", render_mode="rgb_array"), KeyboardTeleop())


def test_teleop_overlay_shows_state():
    t = KeyboardTeleop()
    ov = t.render_overlay()
    assert ov.status["teleop"] == "running" and "space" in ov.text[0]
    t.paused = True
    assert t.render_overlay().status["teleop"].startswith("paused")


def test_teleop_command_usage_errors(capsys):
    from acslam_gym.scripts import teleop as cmd

    for argv in (["--speed", "0"], ["--speed", "x"], ["--render-size", "100x100"],
                 ["--render-size", "big"], ["--fps", "0"]):
        with pytest.raises(SystemExit) as exc:
            cmd.main(argv)
        assert exc.value.code == 2
    assert "usage" in capsys.readouterr().err


def test_teleop_command_drives_until_q_and_writes_its_files(queue, tmp_path):
    from acslam_gym.scripts import teleop as cmd

    _key(pg.KEYDOWN, pg.K_UP)
    pg.time.set_timer(pg.event.Event(pg.KEYDOWN, key=pg.K_q, mod=0, unicode="q", scancode=0),
                      600, 1)
    out = tmp_path / "teleop"
    assert cmd.main(["--out", str(out), "--fps", "50", "--render-size", "400x304",
                     "--map", "small_room"]) == 0
    import json

    from PIL import Image

    s = json.loads((out / "summary.json").read_text())
    assert s["steps"] >= 1 and s["path_length"] > 0 and s["command"].startswith("acslam teleop")
    assert Image.open(out / "final.png").size == (400, 304)
