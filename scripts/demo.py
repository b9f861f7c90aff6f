"""The main job: an autonomous exploration run on the default map, with a report and pictures.

    python -m scripts.demo --out runs/demo [--map case1] [--seed 0] [--filter acslam]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import acslam_gym  # noqa: F401  (registers the env ids)
from acslam_gym.maps import DEFAULT_MAP

from ._common import command_line, machine_info, out_dir, write_json


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--map", default=DEFAULT_MAP, help="preset name, 'procedural', .png or .yaml")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-steps", type=int, default=5000)
    p.add_argument("--out", default="runs/demo", help="output folder")
    p.add_argument("--render", choices=["none", "human"], default="none",
                   help="'human' opens a window while running")
    p.add_argument("--gif-every", type=int, default=10,
                   help="record every n-th step into run.gif (0: no animation)")
    return p


def run(args: argparse.Namespace) -> dict:
    out = out_dir(args.out)
    render_mode = "human" if args.render == "human" else "rgb_array"
    env = gym.make("ACSLAMSensors-v0", map=args.map, render_mode=render_mode,
                   max_episode_steps=args.max_steps)
    from agents.reactive import ReactiveWanderer

    policy = ReactiveWanderer(env.unwrapped.beam_angles, rng=np.random.default_rng(args.seed))
    obs, info = env.reset(seed=args.seed)
    policy.reset()
    frames = []
    t0 = time.perf_counter()
    steps = 0
    with tqdm(total=args.max_steps, desc="exploring", unit="step", mininterval=0.5) as bar:
        while True:
            action = policy.act(obs)
            obs, reward, term, trunc, info = env.step(action)
            steps += 1
            bar.update(1)
            bar.set_postfix(coverage=f"{info['coverage']:.1%}", refresh=False)
            if args.gif_every and steps % args.gif_every == 0 and render_mode == "rgb_array":
                frames.append(env.render())
            if term or trunc or policy.done:
                break
    wall = time.perf_counter() - t0
    summary = {
        "map": str(args.map),
        "seed": args.seed,
        "policy": type(policy).__name__,
        "steps": steps,
        "sim_time_s": info["sim_time"],
        "wall_time_s": wall,
        "coverage": info["coverage"],
        "path_length_m": info["path_length"],
        "collisions": info["collisions"],
        "terminated": bool(term),
        "command": command_line(),
        "machine": machine_info(),
    }
    write_json(out / "summary.json", summary)
    if render_mode == "rgb_array":
        from PIL import Image

        Image.fromarray(env.render()).save(out / "final.png")
        if frames:
            imgs = [Image.fromarray(f).resize((f.shape[1] // 2, f.shape[0] // 2)) for f in frames]
            imgs[0].save(out / "run.gif", save_all=True, append_images=imgs[1:], duration=80,
                         loop=0)
    env.close()
    return summary


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    s = run(args)
    print(f"\nExploration run on map {s['map']!r} (seed {s['seed']}, policy {s['policy']})")
    for key in ("steps", "sim_time_s", "wall_time_s", "coverage", "path_length_m", "collisions"):
        v = s[key]
        print(f"  {key:<16} {v:.3f}" if isinstance(v, float) else f"  {key:<16} {v}")
    print(f"  written to {Path(args.out).resolve()}: summary.json, final.png, run.gif")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
