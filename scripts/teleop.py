"""Drive the simulated robot from the keyboard in a window, with the SLAM filter running.

    acslam teleop [--map case1] [--seed 0] [--filter acslam] [--noise paper|none]
        [--speed 0.6] [--render-size 960x640] [--fps 10]

Keys: arrow keys or WASD drive (forward / back, turn left / right), Shift for full speed;
Space pauses and resumes, N (or ``.``) advances one step while paused; Esc or Q quits. The
window shows the map, the robot and its scan, the filter's particles, estimate and landmark
ellipses, and a status line (step, coverage, pose error, particles, ESS).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
from acslam_gym.envs.sensors_env import NOISE_PRESETS
from acslam_gym.envs.slam_wrapper import FILTER_NAMES
from acslam_gym.envs.teleop import KeyboardTeleop, run_viewer

import acslam_gym  # noqa: F401  (registers the env ids)
from acslam_gym.maps import DEFAULT_MAP


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WxH in pixels, e.g. 960x640, got {text!r}") from None
    if w < 200 or h < 200:
        raise argparse.ArgumentTypeError(f"width and height must be >= 200 px, got {text!r}")
    return w, h


def _speed(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}") from None
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1], got {text!r}")
    return v


def _fps(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="acslam teleop",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--map", default=DEFAULT_MAP, help="preset name, 'procedural', .png or .yaml")
    p.add_argument("--seed", type=int, default=0, help="env seed (sensor noise, filter RNG)")
    p.add_argument("--filter", choices=FILTER_NAMES, default="acslam", help="SLAM filter")
    p.add_argument("--noise", choices=NOISE_PRESETS, default="paper",
                   help="'paper': variance 1e-5 m^2 on ranges and odometry; 'none': exact")
    p.add_argument("--speed", type=_speed, default=0.6,
                   help="share of the robot's speed limits without Shift (default 0.6)")
    p.add_argument("--render-size", type=_size, default=None, metavar="WxH",
                   help="window size in pixels (default: from the map)")
    p.add_argument("--fps", type=_fps, default=10,
                   help="frames (= 0.1 s steps) per second; 10 is real time")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    env = gym.make("ACSLAMExplore-v0", map=args.map, noise=args.noise, filter=args.filter,
                   render_mode="human", render_size=args.render_size)
    env.unwrapped.metadata = {**env.unwrapped.metadata, "render_fps": args.fps}
    teleop = KeyboardTeleop(speed=args.speed)
    try:
        steps = run_viewer(env, teleop, seed=args.seed)
    except KeyboardInterrupt:
        print("\ninterrupted")
        env.close()
        return 130
    env.close()
    print(f"teleop: {steps} steps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
