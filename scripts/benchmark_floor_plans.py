"""Benchmark the scripted explorer on building-scale floor plans, per map family.

    python -m acslam_gym.scripts.benchmark_floor_plans --seeds 3 --out runs/floor_plans
    python -m acslam_gym.scripts.benchmark_floor_plans --maps office:0 sparse --out runs/cost
    python -m acslam_gym.scripts.benchmark_floor_plans --maps plan.yaml --laser-range 20
    python -m acslam_gym.scripts.benchmark_floor_plans --maps sparse,compressed \
        --laser-range 1.1 --noise paper --runs 10 --explore turn_cost=0 --out runs/ablation

Each run: ``ACSLAMExplore-v0`` with ``--noise`` (default ``none``) and ``laser_range``
(default the LMS100's 20 m), driven by ``FrontierExplorer.for_env`` (its parameters from
the robot and the laser, with any ``--explore FIELD=VALUE`` overrides of
``ExploreParams``) until it reports that no frontier is left or ``--max-steps``. Maps:
every family of ``acslam_gym.maps.buildings.FAMILIES`` with seeds ``0..--seeds-1``
(default), or ``--maps`` (names as ``get_map`` takes them, e.g. ``office:3``,
``sparse``, a ROS yaml). Each map runs ``--runs`` times, with env seeds ``0..--runs-1``
from the map's start pose.

Per map (means over its runs): the CPU time per control step and its ratio to the
first map of the run (the per-step cost of a large map against a small one, measured in
one process on the same load), printed at the end against the target of at most 2x.

Per run: coverage, collisions, frontiers given up, whether exploration finished, control
steps, path length, heading change per metre (``acslam_gym.paths``), CPU time per control
step (explorer + env + SLAM; the env's reset, which sets the coverage grid up, is timed
apart), the CPU time of loading the map alone, and the process's
peak resident memory so far. Per family:
means and the target check (>= 95 % coverage, no collision, nothing given up, finished).
Written as the runs go to ``--out``: ``floor_plans.json`` and ``floor_plans.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path
from typing import Any

import numpy as np
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line
from acslam_gym.scripts._run import command

TARGET_COVERAGE = 0.95
#: Per-step cost of a building-scale map against the first map of the run (issue: a 25 m
#: map at most twice the 5 m sparse map's).
TARGET_COST_RATIO = 2.0


def build_parser() -> argparse.ArgumentParser:
    """The command's parser (:mod:`acslam_gym.scripts._parsers`)."""
    return _parsers.build_parser("benchmark_floor_plans")


def run_one(map_name: str, args: argparse.Namespace, seed: int = 0) -> dict[str, Any]:
    """One exploration of ``map_name`` from env seed ``seed``; the run's record."""
    import dataclasses

    import gymnasium as gym
    from acslam_gym.agents.explorer import FrontierExplorer, run_episode

    import acslam_gym  # noqa: F401
    from acslam_gym.maps import get_map

    t0 = time.process_time()
    get_map(map_name)  # the map's load (or build) time, on its own
    load_cpu = time.process_time() - t0
    env = gym.make("ACSLAMExplore-v0", map=map_name, noise=args.noise,
                   coverage_threshold=1.0, laser_range=args.laser_range, filter=args.filter,
                   max_steps=args.max_steps)  # the env's own step limit would cut earlier
    explorer = FrontierExplorer.for_env(env)
    overrides = dict(getattr(args, "explore", None) or [])
    if overrides:
        explorer = FrontierExplorer.for_env(
            env, params=dataclasses.replace(explorer.params, **overrides))
    spec = env.unwrapped.map_spec
    c0 = time.process_time()
    result = run_episode(env, explorer, seed=seed, max_steps=args.max_steps)
    cpu = time.process_time() - c0
    env.close()
    sm = result.smoothness
    rec = {
        "map": map_name,
        "seed": seed,
        "family": spec.meta.get("family", map_name),
        "size_m": list(spec.size),
        "landmarks": spec.n_landmarks,
        "coverage": result.coverage,
        "collisions": result.collisions,
        "given_up": result.n_given_up,
        "finished": result.done,
        "steps": result.steps,
        "path_length_m": result.path_length_m,
        "heading_change_per_m": sm.heading_change_per_m,
        "cpu_s": result.cpu_time_s,  # the control steps (explorer + env), reset excluded
        "episode_cpu_s": cpu,  # with the env's reset (the coverage grid's set-up)
        "load_cpu_s": load_cpu,
        "cpu_ms_per_step": 1000.0 * result.cpu_time_s / max(result.steps, 1),
        "policy_share": result.policy_time_s / max(result.wall_time_s, 1e-12),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }
    rec["target_met"] = bool(rec["coverage"] >= TARGET_COVERAGE and rec["collisions"] == 0
                             and rec["given_up"] == 0 and rec["finished"])
    return rec


def markdown(report: dict[str, Any]) -> str:
    lines = [
        "# Floor-plan exploration benchmark", "",
        f"Command: `{report['command']}`", "",
        f"Laser range {report['laser_range']} m, noise {report.get('noise', 'none')}, "
        f"FrontierExplorer.for_env{_overrides(report)}; load average at the start "
        f"{report['load_start']}, at the end {report.get('load_end')}.", "",
        "| map | seed | family | size (m) | coverage (%) | collisions | given up | finished "
        "| steps | path (m) | heading change (rad/m) | CPU ms/step | peak RSS (MB) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["runs"]:
        lines.append(
            f"| {r['map']} | {r.get('seed', 0)} | {r['family']} "
            f"| {r['size_m'][0]:.1f} x {r['size_m'][1]:.1f} "
            f"| {100 * r['coverage']:.1f} | {r['collisions']} | {r['given_up']} "
            f"| {r['finished']} | {r['steps']} | {r['path_length_m']:.1f} "
            f"| {r['heading_change_per_m']:.2f} | {r['cpu_ms_per_step']:.1f} "
            f"| {r['peak_rss_mb']:.0f} |")
    lines += ["", "Per family (mean over its maps):", "",
              "| family | maps | coverage (%) | targets met | heading change (rad/m) "
              "| CPU ms/step |", "|---|---|---|---|---|---|"]
    for fam, rows in report["families"].items():
        lines.append(f"| {fam} | {rows['maps']} | {100 * rows['coverage']:.1f} "
                     f"| {rows['targets_met']}/{rows['maps']} "
                     f"| {rows['heading_change_per_m']:.2f} | {rows['cpu_ms_per_step']:.1f} |")
    if report.get("maps"):
        lines += ["", "Per map (mean over its runs; cost ratio: CPU per step against the "
                  "first map's):", "",
                  "| map | runs | coverage (%) | collisions | given up | steps | path (m) "
                  "| heading change (rad/m) | CPU ms/step | cost ratio |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for m, r in report["maps"].items():
            lines.append(f"| {m} | {r['runs']} | {100 * r['coverage']:.2f} "
                         f"| {r['collisions']} | {r['given_up']} | {r['steps']:.0f} "
                         f"| {r['path_length_m']:.1f} | {r['heading_change_per_m']:.2f} "
                         f"| {r['cpu_ms_per_step']:.2f} | {r['cost_ratio']:.2f} |")
    return "\n".join(lines) + "\n"


def _overrides(report: dict[str, Any]) -> str:
    ov = report.get("explore_overrides") or {}
    return "" if not ov else " with " + ", ".join(f"{k}={v!r}" for k, v in ov.items())


def summarise_maps(runs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per map: means over its runs, and the CPU per step against the first map's."""
    by: dict[str, list[dict[str, Any]]] = {}
    for r in runs:
        by.setdefault(r["map"], []).append(r)
    out: dict[str, dict[str, Any]] = {}
    ref = None
    for m, rows in by.items():
        cpu_step = 1000.0 * sum(r["cpu_s"] for r in rows) / max(sum(r["steps"] for r in rows), 1)
        ref = cpu_step if ref is None else ref
        out[m] = {
            "runs": len(rows),
            "coverage": float(np.mean([r["coverage"] for r in rows])),
            "coverage_min": float(np.min([r["coverage"] for r in rows])),
            "collisions": int(sum(r["collisions"] for r in rows)),
            "given_up": int(sum(r["given_up"] for r in rows)),
            "finished": int(sum(r["finished"] for r in rows)),
            "steps": float(np.mean([r["steps"] for r in rows])),
            "path_length_m": float(np.mean([r["path_length_m"] for r in rows])),
            "heading_change_per_m": float(np.mean([r["heading_change_per_m"] for r in rows])),
            "cpu_ms_per_step": cpu_step,
            "cost_ratio": cpu_step / ref if ref > 0 else float("nan"),
        }
    return out


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("benchmark_floor_plans", argv)
    args.out = Path(args.out)
    if args.maps is None:
        from acslam_gym.maps.buildings import FAMILIES

        maps = [f"{f}:{s}" for f in FAMILIES for s in range(args.seeds)]
    else:
        maps = list(args.maps)
    args.out.mkdir(parents=True, exist_ok=True)
    report: dict[str, Any] = {
        "command": command_line(),
        "laser_range": args.laser_range,
        "noise": args.noise,
        "explore_overrides": dict(args.explore),
        "load_start": [round(x, 2) for x in os.getloadavg()],
        "runs": [],
        "families": {},
        "interrupted": None,
    }
    return command("benchmark-floor-plans", lambda: _run_maps(maps, args, report), args.out)


def _run_maps(maps: list[str], args: argparse.Namespace, report: dict[str, Any]) -> int:
    """Run the maps one after the other, writing the report after each (an interrupt keeps
    the finished ones and marks the report ``interrupted``)."""
    try:
        for m, seed in [(m, s) for m in maps for s in range(args.runs)]:
            rec = run_one(m, args, seed)
            report["runs"].append(rec)
            report["maps"] = summarise_maps(report["runs"])
            fams: dict[str, list[dict[str, Any]]] = {}
            for r in report["runs"]:
                fams.setdefault(r["family"], []).append(r)
            report["families"] = {
                f: {
                    "maps": len(rows),
                    "coverage": float(np.mean([r["coverage"] for r in rows])),
                    "targets_met": int(sum(r["target_met"] for r in rows)),
                    "heading_change_per_m": float(np.mean([r["heading_change_per_m"]
                                                           for r in rows])),
                    "cpu_ms_per_step": float(np.mean([r["cpu_ms_per_step"] for r in rows])),
                }
                for f, rows in fams.items()
            }
            report["load_end"] = [round(x, 2) for x in os.getloadavg()]
            (args.out / "floor_plans.json").write_text(json.dumps(report, indent=2))
            (args.out / "floor_plans.md").write_text(markdown(report))
            print(f"{m} (seed {seed}): coverage {100 * rec['coverage']:.1f} %, collisions "
                  f"{rec['collisions']}, given up {rec['given_up']}, heading change "
                  f"{rec['heading_change_per_m']:.2f} rad/m, {rec['cpu_ms_per_step']:.1f} "
                  "ms/step", flush=True)
    except KeyboardInterrupt as exc:
        report["interrupted"] = str(exc.args[0]) if exc.args else "SIGINT"
        (args.out / "floor_plans.json").write_text(json.dumps(report, indent=2))
        raise  # command(): one line, exit 130
    maps_done = report.get("maps") or {}
    if len(maps_done) > 1:
        first = next(iter(maps_done))
        for m, r in list(maps_done.items())[1:]:
            verdict = "met" if r["cost_ratio"] <= TARGET_COST_RATIO else "not met"
            print(f"per-step cost {m} / {first}: {r['cost_ratio']:.2f} "
                  f"({r['cpu_ms_per_step']:.2f} / {maps_done[first]['cpu_ms_per_step']:.2f} "
                  f"ms of CPU; target <= {TARGET_COST_RATIO:g}x: {verdict})")
    print(f"written to {args.out}: floor_plans.json, floor_plans.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
