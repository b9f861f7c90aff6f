"""The main job: an autonomous exploration run on the default map, with a report and pictures.

    python -m acslam_gym.scripts.demo --out runs/demo [--map case1] [--seed 0] [--filter acslam]
        [--noise paper|none] [--max-steps 5000] [--gif-every 10] [--render none|human]
        [--video FILE.mp4]

The paper's explorer (:class:`acslam_gym.agents.explorer.FrontierExplorer`: frontiers of Section 4,
potential field of Section 5, with the planner and grid-finish extensions) drives
``ACSLAMExplore-v0`` (simulated robot + SLAM filter) on what the SLAM filter estimates,
until no frontier is left or the step cap. Writes to ``--out``:

* ``summary.json``: steps, simulated and wall time, coverage, path length, collisions,
  localisation error, particles, the explorer's counters, the command and the machine;
* ``final.png``: the last frame (true map and path in black / pink, the estimate in grey,
  estimated landmarks as red rings, particles green, frontiers red, goal green, the
  potential field as arrows around the robot, unseen space shaded);
* ``run.gif``: every ``--gif-every``-th frame at half size (``--gif-every 0``: none);
* with ``--video FILE.mp4``: every step's frame as an H.264 video at 30 frames/s (three
  times real time), written as the run goes (needs the ``video`` extra: imageio and
  imageio-ffmpeg, whose wheel carries the ffmpeg binary).

The run ends when the explorer reports that no frontier is left; reaching the env's
coverage threshold does not end it (the env is built with ``coverage_threshold=1.0``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from acslam_gym.agents.explorer import EpisodeResult, FrontierExplorer, run_episode
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, fmt_value, machine_info, out_dir, write_json
from acslam_gym.scripts._run import check_interrupt, command
from tqdm import tqdm

import acslam_gym  # noqa: F401  (registers the env ids)

#: Frames of run.gif are shrunk by this factor.
GIF_SCALE = 0.6
#: Display time of one GIF frame (ms).
GIF_FRAME_MS = 80
#: Frames per second of --video (one frame per 0.1 s step: three times real time).
VIDEO_FPS = 30


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("demo")


class VideoWriter:
    """Frames to a video file through imageio-ffmpeg, appended as they come (an
    interrupted run leaves a playable file once :meth:`close` runs)."""

    def __init__(self, path: Path, fps: int = VIDEO_FPS) -> None:
        try:
            import imageio.v2 as imageio
        except ImportError as exc:
            raise RuntimeError(
                'writing a video needs imageio and imageio-ffmpeg: pip install "acslam-gym[video]"'
            ) from exc
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.frames = 0
        self._writer = imageio.get_writer(path, fps=fps, macro_block_size=16,
                                          ffmpeg_log_level="error")

    def append(self, frame: np.ndarray) -> None:
        self._writer.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def gif_palette():
    """A fixed GIF palette: the renderer's colours, their blends with white and black
    (the edges of a shrunk frame) and a grey ramp; small goals and frontiers keep their
    colour (an adaptive palette merges them into the greys)."""
    from PIL import Image

    from acslam_gym import render

    base = [v for k, v in vars(render).items()
            if k.isupper() and isinstance(v, tuple) and len(v) == 3]
    cols: list[tuple[int, int, int]] = []
    for c in dict.fromkeys(base):
        for t in (0.0, 0.35, 0.7):  # towards white
            cols.append(tuple(int(round(x + t * (255 - x))) for x in c))
        cols.append(tuple(int(round(0.6 * x)) for x in c))  # towards black
    cols += [(g, g, g) for g in np.linspace(0, 255, 24).astype(int)]
    cols = list(dict.fromkeys(cols))[:256]
    flat = [v for c in cols for v in c]
    flat += flat[-3:] * (256 - len(cols))
    img = Image.new("P", (1, 1))
    img.putpalette(flat)
    return img


def _check_args(args: argparse.Namespace) -> None:
    if args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if args.gif_every < 0:
        raise ValueError(f"--gif-every must be >= 0, got {args.gif_every}")


def summarise(
    result: EpisodeResult, args: argparse.Namespace, info: dict[str, Any], n_true: int
) -> dict[str, Any]:
    """The summary.json content of a run."""
    perr = result.trace["pose_error_m"]
    return {
        "map": str(args.map),
        "seed": args.seed,
        "filter": args.filter,
        "noise": args.noise,
        "policy": "FrontierExplorer",
        "steps": result.steps,
        "sim_time_s": result.sim_time_s,
        "wall_time_s": result.wall_time_s,
        "cpu_time_s": result.cpu_time_s,
        "policy_time_s": result.policy_time_s,
        "coverage": result.coverage,
        "steps_to_90": result.steps_to(0.90),
        "steps_to_99": result.steps_to(0.99),
        "path_length_m": result.path_length_m,
        "collisions": result.collisions,
        "exploration_done": result.done,
        "frontiers_left": result.frontiers_left,
        "truncated": result.truncated,
        "frontiers_given_up": result.n_given_up,
        "frontier_updates": result.n_updates,
        "mean_pose_error_m": result.mean_of("pose_error_m"),
        "mean_pose_error_px": 100.0 * result.mean_of("pose_error_m"),
        "max_pose_error_m": float(np.nanmax(perr)) if perr.size else None,
        "mean_particles": result.mean_of("n_particles"),
        "estimated_landmarks": info.get("n_est_landmarks"),
        "true_landmarks": n_true,
        "map_error_m": info.get("map_error_m"),
        "command": command_line(),
        "machine": machine_info(),
    }


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run the demo; returns the summary (also written to ``summary.json``)."""
    _check_args(args)
    out = out_dir(args.out)
    env = gym.make(
        "ACSLAMExplore-v0",
        map=args.map,
        noise=args.noise,
        filter=args.filter,
        coverage_threshold=1.0,
        render_mode="rgb_array",
        max_steps=args.max_steps,
    )
    shown = gym.wrappers.HumanRendering(env) if args.render == "human" else env
    explorer = FrontierExplorer.for_env(env)
    explorer.attach_overlay(env)
    base = env.unwrapped
    frames: list[np.ndarray] = []
    video = VideoWriter(args.video) if args.video is not None else None

    def frame(step: int, info: dict[str, Any]) -> np.ndarray:
        # the status line (step, coverage, pose error, particles, ESS, frontiers) comes
        # from the env's, the SLAM layer's and the explorer's overlays
        return env.render()

    with tqdm(total=args.max_steps, desc="exploring", unit="step", mininterval=0.5) as bar:

        def on_step(step: int, obs: Any, info: dict[str, Any]) -> None:
            check_interrupt()  # a signal that came inside pymunk's callback or a finaliser
            bar.update(1)
            st = explorer.state
            bar.set_postfix(
                coverage=f"{info['coverage']:.1%}",
                frontiers=0 if st is None else len(st.frontiers),
                refresh=False,
            )
            gif = bool(args.gif_every) and step % args.gif_every == 0
            if gif or video is not None:
                img = frame(step, info)
                if gif:
                    frames.append(img)
                if video is not None:
                    video.append(img)

        try:
            result = run_episode(shown, explorer, seed=args.seed, max_steps=args.max_steps,
                                 callback=on_step, catch_interrupt=True)
        finally:
            if video is not None:
                video.close()
    info = result.info
    summary = summarise(result, args, info, base.map_spec.n_landmarks)
    summary["interrupted"] = result.interrupted
    from PIL import Image

    final = frame(result.steps, info)
    Image.fromarray(final).save(out / "final.png")
    files = ["summary.json", "final.png"]
    if video is not None:
        summary["video"] = {"path": str(video.path), "frames": video.frames, "fps": VIDEO_FPS}
        files.append(str(video.path))
    if frames:
        if result.steps % args.gif_every:
            frames.append(final)  # the end, unless the last recorded frame is the end
        size = (int(final.shape[1] * GIF_SCALE), int(final.shape[0] * GIF_SCALE))
        pal = gif_palette()
        imgs = [
            Image.fromarray(f).resize(size, Image.Resampling.LANCZOS).quantize(
                palette=pal, dither=Image.Dither.NONE
            )
            for f in frames
        ]
        imgs[0].save(out / "run.gif", save_all=True, append_images=imgs[1:],
                     duration=GIF_FRAME_MS, loop=0, optimize=True)
        files.append("run.gif")
    summary["files"] = files
    write_json(out / "summary.json", summary)
    shown.close()
    if result.interrupted:  # the files above hold the run so far
        raise KeyboardInterrupt(result.interrupted)
    return summary


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("demo", argv)
    return command("demo", lambda: report(args), args.out)


def report(args: argparse.Namespace) -> int:
    """Run the demo and print its report."""
    s = run(args)
    print(f"\nExploration of map {s['map']!r} (seed {s['seed']}, filter {s['filter']}, "
          f"noise {s['noise']}, FrontierExplorer)")
    rows = [
        ("steps", "steps"),
        ("simulated time (s)", "sim_time_s"),
        ("wall time (s)", "wall_time_s"),
        ("coverage", "coverage"),
        ("steps to 90 % / 99 %", None),
        ("path length (m)", "path_length_m"),
        ("collisions", "collisions"),
        ("no frontier left", "exploration_done"),
        ("frontiers given up", "frontiers_given_up"),
        ("mean localisation error (m)", "mean_pose_error_m"),
        ("mean particles", "mean_particles"),
        ("landmarks estimated / true", None),
    ]
    for label, key in rows:
        if key is not None:
            value = fmt_value(s[key])
        elif label.startswith("steps to"):
            value = f"{fmt_value(s['steps_to_90'])} / {fmt_value(s['steps_to_99'])}"
        else:
            value = f"{fmt_value(s['estimated_landmarks'])} / {fmt_value(s['true_landmarks'])}"
        print(f"  {label:<30} {value}")
    print(f"  written to {Path(args.out).resolve()}: {', '.join(s['files'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
