"""Steps per second of the simulated envs with random actions.

    acslam bench-env --out DIR [--steps 5000] [--map case1] [--repeats 5]
        [--warmup 300] [--slow-steps N] [--seed 0] [--cases A,B] [--components]

Five cases, each run ``--repeats`` times, round robin, each run on a fresh env (seed
``--seed`` plus the round) after ``--warmup`` untimed steps; the median of the runs is the
figure (best and worst are kept too):

* ``sensors``: ``gym.make("ACSLAMSensors-v0")`` (the env itself, no Gymnasium wrapper:
  it truncates at its own ``max_steps``), ``env.action_space.sample()`` every step, no
  rendering;
* ``sensors_unwrapped``: the same env's ``env.unwrapped`` (the same object; a wrapped env
  made with ``max_episode_steps`` would be truncated by hand at the same length);
* ``sensors_render``: ``render_mode="rgb_array"``, ``env.render()`` after every step;
* ``explore``: ``gym.make("ACSLAMExplore-v0")`` (the sensor env plus the SLAM layer).

* ``cartpole``: ``gym.make("CartPole-v1")``, the machine gauge printed beside the figures.

The ratio of ``explore`` to ``sensors`` steps per second is printed (both run the same
steps in the same rounds). A run steps ``--steps`` times (``--slow-steps`` for the render
case, a tenth of ``--steps`` by default), resetting when an episode ends (resets are part
of the time; with the default 5000 steps plus warm-up, each run crosses one episode end).
``--components`` also prints the anatomy of a raw-env step (microseconds per call, median
of the repeats, share of the step, operations per call) on a recorded random-action
trajectory of ``--steps`` steps from a fresh episode: ``World.step`` (physics and odometry),
the ray cast, the landmark extraction, the coverage update, the whole
``ACSLAMSensorsEnv.step`` replaying the same actions, and the rest of it (observation and
info build).
Wall-clock and CPU-time rates are both reported: on a shared machine the CPU-time rate is
the steadier one. The load average before and after the runs is recorded with the machine,
the command, and the numpy / pymunk / gymnasium versions. Prints a table and writes
``bench_env.json`` to ``--out``.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pymunk
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, machine_info, write_json
from acslam_gym.scripts._run import command
from tqdm import tqdm

import acslam_gym  # noqa: F401  (registers the env ids)

#: Progress-bar refresh interval (steps): rarely enough not to show in the timings.
PROGRESS_EVERY = 250


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("bench_env")


def _check_args(args: argparse.Namespace) -> None:
    for name in ("steps", "repeats"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.slow_steps is not None and args.slow_steps < 1:
        raise ValueError(f"--slow-steps must be >= 1, got {args.slow_steps}")
    if args.warmup < 0:
        raise ValueError(f"--warmup must be >= 0, got {args.warmup}")


def _cases(args: argparse.Namespace) -> dict[str, tuple[Callable[[], gym.Env], bool, int]]:
    """name -> (env factory, render every step, steps per run)."""
    slow = args.slow_steps if args.slow_steps is not None else max(1, args.steps // 10)
    m = args.map
    cases = {
        "sensors": (lambda: gym.make("ACSLAMSensors-v0", map=m), False, args.steps),
        "sensors_unwrapped": (
            lambda: gym.make("ACSLAMSensors-v0", map=m).unwrapped,
            False,
            args.steps,
        ),
        "sensors_render": (
            lambda: gym.make("ACSLAMSensors-v0", map=m, render_mode="rgb_array"),
            True,
            slow,
        ),
        "explore": (lambda: gym.make("ACSLAMExplore-v0", map=m), False, args.steps),
        "cartpole": (lambda: gym.make("CartPole-v1"), False, args.steps),
    }
    if args.cases is None:
        return cases
    unknown = sorted(set(args.cases) - set(cases))
    if unknown:
        raise ValueError(f"unknown case(s) {unknown}; expected some of {sorted(cases)}")
    return {k: v for k, v in cases.items() if k in args.cases}


class _Runner:
    """Steps one env with random actions, resetting at episode ends.

    An ``env.unwrapped`` under a registered ``max_episode_steps`` is truncated by hand at
    that length, so raw and wrapped envs run the same episodes (a long episode covers more
    of the map, which makes the coverage update cheaper); the envs of this package
    truncate themselves (``max_steps``).
    """

    def __init__(self, env: gym.Env) -> None:
        self.env = env
        wrapped = isinstance(env, gym.Wrapper)
        spec = env.unwrapped.spec
        self.limit = None if wrapped or spec is None else spec.max_episode_steps
        self.elapsed = 0

    def run(self, steps: int, render: bool, bar: tqdm) -> tuple[float, float, int]:
        """``steps`` steps: (wall s, CPU s, resets)."""
        env = self.env
        sample = env.action_space.sample
        step = env.step
        resets = 0
        wall0, cpu0 = time.perf_counter(), time.process_time()
        for i in range(steps):
            _, _, terminated, truncated, _ = step(sample())
            if render:
                env.render()
            self.elapsed += 1
            if terminated or truncated or self.elapsed == self.limit:
                env.reset()
                self.elapsed = 0
                resets += 1
            if i % PROGRESS_EVERY == PROGRESS_EVERY - 1:
                bar.update(PROGRESS_EVERY)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        bar.update(steps % PROGRESS_EVERY)
        return wall, cpu, resets


def bench_cases(
    cases: dict[str, tuple[Callable[[], gym.Env], bool, int]], args: argparse.Namespace
) -> dict[str, dict[str, Any]]:
    """``args.repeats`` rounds; a round runs each case once (round robin, so a change in the
    machine's load affects every case alike) on a fresh env: made, reset with seed
    ``args.seed + round``, warmed up, timed, closed. Only one env lives at a time: another
    env's objects would slow the garbage collector down for this one."""
    walls: dict[str, list[float]] = {name: [] for name in cases}
    cpus: dict[str, list[float]] = {name: [] for name in cases}
    resets = dict.fromkeys(cases, 0)
    total = args.repeats * sum(args.warmup + steps for _, _, steps in cases.values())
    with tqdm(total=total, desc="envs", unit="step", leave=False, file=sys.stderr) as bar:
        for k in range(args.repeats):
            for name, (make, render, steps) in cases.items():
                env = make()
                env.reset(seed=args.seed + k)
                env.action_space.seed(args.seed + k)
                runner = _Runner(env)
                if args.warmup:
                    runner.run(args.warmup, render, bar)
                wall, cpu, r = runner.run(steps, render, bar)
                walls[name].append(steps / wall)
                cpus[name].append(steps / cpu if cpu > 0 else float("nan"))
                resets[name] += r
                env.close()
                del env, runner
                gc.collect()
    results = {}
    for name, (_, render, steps) in cases.items():
        w = walls[name]
        results[name] = {
            "steps_per_run": steps,
            "repeats": args.repeats,
            "render_every_step": render,
            "steps_per_s_median": statistics.median(w),
            "steps_per_s_best": max(w),
            "steps_per_s_worst": min(w),
            "steps_per_s_runs": w,
            "cpu_steps_per_s_median": statistics.median(cpus[name]),
            "us_per_step_median": 1e6 / statistics.median(w),
            "resets": resets[name],
        }
    return results


def bench_components(args: argparse.Namespace) -> dict[str, dict[str, float]]:
    """The anatomy of a raw-env step: per-call CPU time (us, median of ``args.repeats``; the
    steadier clock on a shared machine) of each part on a recorded random-action trajectory,
    with the operations it does per call.

    ``ACSLAMSensorsEnv.step`` replays the trajectory's actions through the whole step; the
    ``obs / info build`` row is that time minus the four parts (the observation and info
    dicts, the action check, the landmark truncation, the generator draws)."""
    env = gym.make("ACSLAMSensors-v0", map=args.map).unwrapped
    env.reset(seed=args.seed)
    env.action_space.seed(args.seed)
    world = env.world
    rp = world.config.robot
    actions, commands, poses, scans = [], [], [], []
    for _ in range(args.steps):  # the trajectory: commands, then the pose and scan after each
        a = env.action_space.sample()
        actions.append(a)
        commands.append((float(a[0]) * rp.v_max, float(a[1]) * rp.omega_max))
        env.step(a)
        poses.append(world.pose)
        scans.append(env.sensor_step.scan.copy())
    lidar, scene, extractor = world.lidar, world.lidar_scene, world.landmark_extractor
    rng = np.random.default_rng(args.seed)
    buffers = (np.empty(len(lidar.angles)), np.empty(len(lidar.angles), dtype=np.int64),
               np.empty(len(lidar.angles), dtype=np.int64))
    # operations per call: (beam, shape) intersection tests of a cast, cells tested by a
    # coverage update, circle fits of an extraction (clusters that pass the chord bound)
    pairs = [len(lidar.angles) * sum(map(len, scene.candidates(p[0], p[1]))) for p in poses]
    found = [extractor.extract_into(r) for r in scans]
    cov = world.coverage
    cells = []
    cov.reset()
    for p, r in zip(poses, scans, strict=True):
        cov.update(p, r)
        cells.append(cov.last_tested)

    def physics() -> None:
        world.reset()
        for v, w in commands:
            world.step(v, w, rng)

    def scan() -> None:
        for pose in poses:
            lidar.scan_scene_into(pose, scene, rng, buffers)

    def extract() -> None:
        for ranges in scans:
            extractor.extract_into(ranges)

    def coverage() -> None:
        world.coverage.reset()
        for pose, ranges in zip(poses, scans, strict=True):
            world.coverage.update(pose, ranges)

    def whole_step() -> None:
        env.reset(seed=args.seed)
        for a in actions:
            env.step(a)

    parts = {
        "physics (World.step)": (physics, "substeps", float(world.config.substeps)),
        "cast (Lidar.scan_scene_into)": (scan, "beam-shape tests", statistics.mean(pairs)),
        "extraction (LandmarkExtractor.extract_into)": (
            extract, "landmarks found", statistics.mean(found)),
        "coverage (CoverageGrid.update)": (coverage, "cells tested", statistics.mean(cells)),
        "ACSLAMSensorsEnv.step": (whole_step, "", float("nan")),
    }
    out: dict[str, dict[str, float]] = {}
    for name, (fn, op, count) in tqdm(parts.items(), desc="components", leave=False,
                                      file=sys.stderr):
        fn()  # warm-up
        runs = []
        for _ in range(args.repeats):
            t0 = time.process_time()
            fn()
            runs.append((time.process_time() - t0) / args.steps * 1e6)
        out[name] = {"us_per_call": statistics.median(runs), "operation": op,
                     "operations_per_call": count}
    step_us = out["ACSLAMSensorsEnv.step"]["us_per_call"]
    parts_us = sum(v["us_per_call"] for k, v in out.items() if k != "ACSLAMSensorsEnv.step")
    out["obs / info build (the rest of the step)"] = {
        "us_per_call": step_us - parts_us, "operation": "", "operations_per_call": float("nan")}
    env.close()
    return out


def _table(results: dict[str, dict[str, Any]]) -> str:
    head = (
        f"{'case':20s} {'steps/s':>9s} {'best':>9s} {'worst':>9s} "
        f"{'CPU steps/s':>12s} {'us/step':>8s}"
    )
    rows = [head, "-" * len(head)]
    for name, r in results.items():
        rows.append(
            f"{name:20s} {r['steps_per_s_median']:9.0f} {r['steps_per_s_best']:9.0f} "
            f"{r['steps_per_s_worst']:9.0f} {r['cpu_steps_per_s_median']:12.0f} "
            f"{r['us_per_step_median']:8.1f}"
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("bench_env", argv)
    return command("bench-env", lambda: run(args), args.out)


#: The speed targets the figures are printed against (a quiet machine is assumed).
SENSORS_TARGET_STEPS_PER_S = 12_000
EXPLORE_TARGET_RATIO = 0.60


def target_lines(results: dict[str, Any]) -> list[str]:
    """Each target figure of the run beside its target: ``ACSLAMSensors-v0`` steps/s
    (median, wall and CPU time) and ``ACSLAMExplore-v0`` / ``ACSLAMSensors-v0``."""
    lines = []
    if "sensors" in results:
        s = results["sensors"]
        for label, key in (("wall", "steps_per_s_median"), ("CPU", "cpu_steps_per_s_median")):
            if key in s:
                lines.append(f"target: ACSLAMSensors-v0 {s[key]:.0f} steps/s ({label} time) >= "
                             f"{SENSORS_TARGET_STEPS_PER_S} on a quiet machine: "
                             f"{s[key] / SENSORS_TARGET_STEPS_PER_S:.2f} of it")
    if "sensors" in results and "explore" in results:
        for label, key in (("wall", "steps_per_s_median"), ("CPU", "cpu_steps_per_s_median")):
            if key in results["sensors"] and key in results["explore"]:
                ratio = results["explore"][key] / results["sensors"][key]
                lines.append(f"target: ACSLAMExplore-v0 / ACSLAMSensors-v0 steps/s ({label} "
                             f"time) {ratio:.3f} >= {EXPLORE_TARGET_RATIO:.2f}: "
                             f"{'met' if ratio >= EXPLORE_TARGET_RATIO else 'not met'}")
    return lines


def run(args: argparse.Namespace) -> int:
    """Time the cases; print the table and write ``bench_env.json`` to ``--out``."""
    _check_args(args)
    cases = _cases(args)
    command = command_line()
    machine = machine_info(pymunk=pymunk.version, gymnasium=gym.__version__,
                           loadavg_before=list(os.getloadavg()))
    print(f"command: {command}")
    print(", ".join(f"{k}: {v}" for k, v in machine.items()))
    results = bench_cases(cases, args)
    components = bench_components(args) if args.components else None
    machine["loadavg_after"] = list(os.getloadavg())
    print(f"map {args.map}, median of {args.repeats} runs after {args.warmup} warm-up steps")
    print(_table(results))
    gauge = results.get("cartpole")
    if gauge and "sensors" in results:
        print(f"machine gauge: CartPole-v1 {gauge['steps_per_s_median']:.0f} steps/s; "
              f"ACSLAMSensors-v0 {results['sensors']['steps_per_s_median']:.0f} steps/s")
    for line in target_lines(results):
        print(line)
    if components:
        print("anatomy of an ACSLAMSensors-v0 step (CPU us per call, median):")
        step_us = components["ACSLAMSensorsEnv.step"]["us_per_call"]
        for k, v in components.items():
            ops = (f"  {v['operations_per_call']:.1f} {v['operation']}" if v["operation"]
                   else "")
            print(f"  {k:45s} {v['us_per_call']:8.1f}  {100 * v['us_per_call'] / step_us:5.1f} %"
                  f"{ops}")
    path = write_json(
        Path(args.out) / "bench_env.json",
        {
            "command": command,
            "machine": machine,
            "map": str(args.map),
            "seed": args.seed,
            "warmup_steps": args.warmup,
            "results": results,
            "components_us_per_call": components,
        },
    )
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
