"""Drive the simulated robot from the keyboard in a window, with the SLAM filter running.

    acslam teleop [--map case1] [--seed 0] [--filter acslam] [--noise paper|none]
        [--speed 0.6] [--render-size 960x640] [--fps 10] [--out runs/teleop]

Keys: arrow keys or WASD drive (forward / back, turn left / right), Shift for full speed;
Space pauses and resumes, N (or ``.``) advances one step while paused; Esc or Q quits. The
window shows the map, the robot and its scan, the filter's particles, estimate and landmark
ellipses, and a status line (step, coverage, pose error, particles, ESS).

On quit (or Ctrl-C) ``--out`` receives ``summary.json`` (steps, coverage, path length,
collisions, the last pose error and particle count, the command and the machine) and
``final.png`` (the last frame).
"""

from __future__ import annotations

import argparse

from acslam_gym.scripts import _parsers


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("teleop")


def run(args: argparse.Namespace) -> int:
    """Open the window, drive until the user quits, write the summary and the last frame."""
    import gymnasium as gym
    from acslam_gym.envs.teleop import KeyboardTeleop, run_viewer
    from acslam_gym.scripts._common import command_line, machine_info, out_dir, write_json
    from PIL import Image

    import acslam_gym  # noqa: F401  (registers the env ids)

    out = out_dir(args.out)
    env = gym.make("ACSLAMExplore-v0", map=args.map, noise=args.noise, filter=args.filter,
                   render_mode="human", render_size=args.render_size)
    base = env.unwrapped
    base.metadata = {**base.metadata, "render_fps": args.fps}
    last: dict = {}
    steps = 0
    try:
        steps = run_viewer(env, KeyboardTeleop(speed=args.speed), seed=args.seed,
                           on_step=lambda k, info: last.update(info))
    finally:
        if base._renderer is not None:
            Image.fromarray(base._renderer.to_array()).save(out / "final.png")
        summary = {
            "map": str(args.map), "seed": args.seed, "filter": args.filter,
            "noise": args.noise, "steps": steps,
            **{k: last.get(k) for k in ("coverage", "path_length", "collisions", "sim_time",
                                        "pose_error_m", "n_particles", "n_est_landmarks")},
            "command": command_line(), "machine": machine_info(),
        }
        write_json(out / "summary.json", summary)
        env.close()
    print(f"teleop: {steps} steps, written to {out.resolve()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("teleop", argv)
    from acslam_gym.scripts._run import command

    return command("teleop", lambda: run(args), args.out)


if __name__ == "__main__":
    raise SystemExit(main())
