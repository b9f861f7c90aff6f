"""Reproduce Table 2 (Case II): explore the ``sparse`` and ``compressed`` maps until no
frontier remains, without noise, over several seeds.

    python -m acslam_gym.scripts.reproduce_table2 --out runs/table2 [--seeds 10] [--filter acslam]
        [--max-steps 6000] [--maps sparse compressed] [--frontier-directions 5]

Each run: ``ACSLAMExplore-v0`` with ``noise="none"`` (the paper's Case II) and the SLAM
filter, driven by :class:`acslam_gym.agents.explorer.FrontierExplorer` from the SLAM estimate until
the explorer reports that no frontier is left (or ``--max-steps``).

``--frontier-directions N`` spreads the frontier beams evenly over the scan (N = 9: every
22.5 degrees) instead of the paper's five (0, 45, 90, 135, 180 degrees); everything else
stays the explorer's default (docs/results.md: more directions leave no wall-bounded
pocket on the compressed map).

Seeds: seed ``s`` seeds the env (``env.reset(seed=s)``: the filter's RNG) and perturbs the
map's start pose with ``numpy.random.default_rng(s)``: ``dx, dy ~ U(-0.05, 0.05)`` m and
``dtheta ~ U(-30, 30)`` degrees. Without noise the filter's RNG alone would give nearly
the same run every time; the start perturbation makes the seeds differ.

Writes to ``--out``:

* ``table2.json``: per map (``sparse``, ``compressed``) the runs (``wall_time_s``,
  ``sim_time_s``, ``steps``, ``coverage_final``, ``steps_to_90``, ``steps_to_99`` (null if
  never reached), ``path_length_m``, ``collisions``, ``frontiers_left``, ...) and their
  summaries (mean and 95 % confidence interval, Student t), the targets, the paper's
  values, the machine and the command;
* ``table2.md``: the table against the paper's Table 2 (854 s sparse, 1577 s compressed);
* ``table2_coverage.png``: coverage against steps and against path length, both maps;
* ``table2_snapshots.png``: Figs. 16-18 style snapshots of seed ``--snapshot-seed`` of each
  map when its coverage first reaches ``--snapshot-coverage``: the robot with the
  estimated landmarks (Fig. 16), the frontiers and the goal (Fig. 17), the potential-field
  vectors near the robot (Fig. 18).
"""

from __future__ import annotations

import argparse
import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from acslam_gym.agents.explorer import EpisodeResult, FrontierExplorer, run_episode
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, fmt, fmt_ci, machine_info, out_dir, write_json
from acslam_gym.scripts._plot import pyplot
from acslam_gym.scripts._run import (
    RunWriter,
    TasksInterrupted,
    command,
    resolve_backend,
    run_tasks,
)
from tqdm import tqdm

import acslam_gym  # noqa: F401  (registers the env ids)
from acslam_gym.maps import get_map
from acslam_gym.stats import mean_ci

MAPS = ("sparse", "compressed")
#: Table 2 of the paper: time to explore until no frontier remains, on the authors' PC (s).
PAPER_TABLE2_S = {"sparse": 854.0, "compressed": 1577.0}
#: Start-pose perturbation per seed: position (m) and heading (rad) half-widths.
START_JITTER_M = 0.05
START_JITTER_RAD = math.radians(30.0)
#: The specification a Table 2 run is checked against.
TARGET_COVERAGE = 0.95
TARGET_SPARSE_WALL_S = 10.0
METRICS = (
    "wall_time_s",
    "cpu_time_s",
    "sim_time_s",
    "steps",
    "coverage_final",
    "steps_to_90",
    "steps_to_99",
    "path_length_m",
    "heading_change_per_m",
    "collisions",
    "frontiers_left",
    "frontiers_given_up",
    "policy_time_s",
)


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("reproduce_table2")


def frontier_angles(n: int) -> tuple[float, ...]:
    """``n`` (>= 2) frontier directions evenly spread from -90 to +90 degrees (robot frame;
    n = 5 is the paper's 0, 45, 90, 135, 180 degrees of the scan)."""
    if isinstance(n, bool) or int(n) != n or n < 2:
        raise ValueError(f"--frontier-directions must be an integer >= 2, got {n!r}")
    return tuple(float(a) for a in np.deg2rad(np.linspace(-90.0, 90.0, int(n))))


def start_pose(map_name: str, seed: int) -> np.ndarray:
    """The perturbed start pose of ``seed`` (see the module docstring)."""
    spec = get_map(map_name)
    rng = np.random.default_rng(seed)
    d = np.concatenate(
        [rng.uniform(-START_JITTER_M, START_JITTER_M, 2),
         rng.uniform(-START_JITTER_RAD, START_JITTER_RAD, 1)]
    )
    pose = np.asarray(spec.start_pose, dtype=np.float64) + d
    pose[2] = (pose[2] + math.pi) % (2 * math.pi) - math.pi
    return pose


def ci95(values: list[Any], lo: float | None = 0.0, hi: float | None = None) -> dict[str, Any]:
    """:func:`acslam_gym.stats.mean_ci` (Student t) with the range starting at 0: every
    Table 2 metric is >= 0."""
    return mean_ci(values, lo, hi)


def _snapshot(explorer: FrontierExplorer, obs: Any, info: dict[str, Any], step: int,
              spec: Any) -> dict[str, Any]:
    st = explorer.state
    est = np.asarray(obs["est_pose"], dtype=np.float64)
    mask = np.asarray(obs["est_landmarks_mask"]).astype(bool)
    X, Y, U, V = explorer.core.field_grid(est[:2], 0.8, 15)
    return {
        "step": step,
        "coverage": float(info["coverage"]),
        "est_pose": est,
        "true_pose": np.asarray(info["true_pose"], dtype=np.float64),
        "est_landmarks": np.asarray(obs["est_landmarks"], dtype=np.float64)[mask],
        "true_landmarks": spec.landmarks[:, :2].copy(),
        "frontiers": st.frontiers if st is not None else np.zeros((0, 2)),
        "goal": None if st is None else st.goal,
        "path": None if st is None else st.path,
        "hits": np.zeros((0, 2)) if st is None else st.hit_points,
        "field": (X, Y, U, V),
        "walls": spec.walls.copy(),
        "size": spec.size,
        "robot_radius": explorer.params.robot_radius,
    }


def run_one(map_name: str, seed: int, args: argparse.Namespace,
            snapshot: dict[str, Any] | None) -> tuple[dict[str, Any], EpisodeResult]:
    """Explore ``map_name`` from seed ``seed``; fills ``snapshot`` if given."""
    env = gym.make(
        "ACSLAMExplore-v0",
        map=map_name,
        noise="none",
        filter=args.filter,
        coverage_threshold=1.0,
        max_steps=args.max_steps,
    )
    explorer = FrontierExplorer.for_env(env)
    if args.frontier_directions != 5:
        explorer = FrontierExplorer.for_env(env, params=replace(
            explorer.params, frontier_angles=frontier_angles(args.frontier_directions)))
    spec = env.unwrapped.map_spec
    pose0 = start_pose(map_name, seed)

    def on_step(step: int, obs: Any, info: dict[str, Any]) -> None:
        if snapshot is not None and not snapshot and info["coverage"] >= args.snapshot_coverage:
            snapshot.update(_snapshot(explorer, obs, info, step, spec))

    result = run_episode(env, explorer, seed=seed, options={"start_pose": pose0},
                         max_steps=args.max_steps,
                         callback=on_step if snapshot is not None else None)
    env.close()
    record = {
        "seed": seed,
        "start_pose": pose0,
        "wall_time_s": result.wall_time_s,
        "cpu_time_s": result.cpu_time_s,
        "sim_time_s": result.sim_time_s,
        "steps": result.steps,
        "coverage_final": result.coverage,
        "steps_to_90": result.steps_to(0.90),
        "steps_to_99": result.steps_to(0.99),
        "path_to_90_m": result.path_to(0.90),
        "path_length_m": result.path_length_m,
        "heading_change_rad": result.smoothness.heading_change_rad,
        "heading_change_per_m": result.smoothness.heading_change_per_m,
        "collisions": result.collisions,
        "frontiers_left": result.frontiers_left,
        "exploration_done": result.done,
        "truncated": result.truncated,
        "frontiers_given_up": result.n_given_up,
        "frontier_updates": result.n_updates,
        "policy_time_s": result.policy_time_s,
        "mean_particles": result.mean_of("n_particles"),
        "mean_pose_error_m": result.mean_of("pose_error_m"),
        "estimated_landmarks": result.info.get("n_est_landmarks"),
        "true_landmarks": spec.n_landmarks,
        "map_error_m": result.info.get("map_error_m"),
    }
    record["success"] = bool(
        record["coverage_final"] >= TARGET_COVERAGE
        and record["frontiers_left"] == 0
        and record["exploration_done"]
        and record["collisions"] == 0
    )
    return record, result


def run_task(map_name: str, seed: int, args: argparse.Namespace,
             snapshot: bool) -> tuple[dict[str, Any], EpisodeResult, dict[str, Any] | None]:
    """One run as a task of the runner: :func:`run_one` and, if ``snapshot``, the Figs.
    16-18 snapshot it took."""
    snap: dict[str, Any] | None = {} if snapshot else None
    record, result = run_one(map_name, seed, args, snap)
    return record, result, snap


def summarise_map(runs: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {
        m: ci95([r[m] for r in runs], 0.0, 1.0 if m == "coverage_final" else None)
        for m in METRICS
    }
    out["wall_ms_per_step"] = ci95([1e3 * r["wall_time_s"] / max(r["steps"], 1) for r in runs])
    out["cpu_ms_per_step"] = ci95([1e3 * r["cpu_time_s"] / max(r["steps"], 1) for r in runs])
    out["never_reached_99"] = sum(r["steps_to_99"] is None for r in runs)
    out["successes"] = sum(r["success"] for r in runs)
    out["runs"] = len(runs)
    return out


# ---------------------------------------------------------------------- pictures
def plot_coverage(curves: dict[str, list[EpisodeResult]], path: Path) -> None:
    plt = pyplot()

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = {"sparse": "tab:blue", "compressed": "tab:red"}
    for name, results in curves.items():
        for k, r in enumerate(results):
            cov = 100.0 * r.trace["coverage"]
            steps = np.arange(1, cov.size + 1)
            lab = f"{name} ({len(results)} seeds)" if k == 0 else None
            axes[0].plot(steps, cov, color=colours.get(name), alpha=0.6, lw=1, label=lab)
            axes[1].plot(r.trace["path_length"], cov, color=colours.get(name), alpha=0.6, lw=1,
                         label=lab)
    for ax, xl in zip(axes, ("control steps (0.1 s)", "path length (m)"), strict=True):
        ax.axhline(100 * TARGET_COVERAGE, color="grey", ls="--", lw=0.8)
        ax.set_xlabel(xl)
        ax.set_ylabel("coverage of the reachable free space (%)")
        ax.set_ylim(0, 101)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
    axes[0].set_title("coverage against steps")
    axes[1].set_title("coverage against path length")
    fig.suptitle("Case II exploration (noise off), FrontierExplorer on ACSLAMExplore-v0")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_snapshots(snaps: dict[str, dict[str, Any]], path: Path) -> None:
    plt = pyplot()
    from matplotlib.patches import Circle

    names = [n for n in snaps if snaps[n]]
    if not names:
        return
    fig, axes = plt.subplots(len(names), 3, figsize=(14, 4.7 * len(names)), squeeze=False)
    for row, name in zip(axes, names, strict=True):
        s = snaps[name]
        w, h = s["size"]
        est, true = s["est_pose"], s["true_pose"]
        robot_radius = s["robot_radius"]
        for ax in row:
            for x0, y0, x1, y1 in s["walls"]:
                ax.plot([x0, x1], [y0, y1], color="k", lw=1.5)
            ax.set_aspect("equal")
        # Fig. 16: robot and estimated landmarks
        ax = row[0]
        ax.scatter(*s["true_landmarks"].T, s=40, c="saddlebrown", label="true landmarks")
        if len(s["est_landmarks"]):
            ax.scatter(*s["est_landmarks"].T, s=90, facecolors="none", edgecolors="red",
                       label="estimated landmarks")
        ax.add_patch(Circle(true[:2], robot_radius, color="tab:blue", alpha=0.5, label="robot"))
        ax.add_patch(Circle(est[:2], robot_radius, fill=False, color="grey", lw=1.5,
                            label="estimated pose"))
        ax.set_xlim(0, w)
        ax.set_ylim(0, h)
        ax.set_title(f"{name}, Fig. 16: robot and estimated landmarks\n"
                     f"step {s['step']}, coverage {s['coverage']:.0%}", fontsize=10)
        ax.legend(loc="upper right", fontsize=7)
        # Fig. 17: frontiers and goal
        ax = row[1]
        ax.scatter(*s["true_landmarks"].T, s=25, c="saddlebrown")
        if len(s["hits"]):
            ax.scatter(*s["hits"].T, s=3, c="k", label="scan hits")
        if len(s["frontiers"]):
            ax.scatter(*s["frontiers"].T, s=30, c="red", label="frontiers (kept)")
        if s["path"] is not None:
            ax.plot(*s["path"].T, color="green", lw=1, label="planned path")
        if s["goal"] is not None:
            ax.scatter(*s["goal"], s=120, c="limegreen", edgecolors="k", label="goal", zorder=5)
        ax.add_patch(Circle(est[:2], robot_radius, fill=False, color="tab:blue", lw=1.5))
        ax.set_xlim(0, w)
        ax.set_ylim(0, h)
        ax.set_title(f"{name}, Fig. 17: frontiers and goal", fontsize=10)
        ax.legend(loc="upper right", fontsize=7)
        # Fig. 18: potential field around the robot
        ax = row[2]
        X, Y, U, V = s["field"]
        mag = np.hypot(U, V)
        with np.errstate(invalid="ignore", divide="ignore"):
            Un = np.where(mag > 1e-12, U / mag, 0.0)
            Vn = np.where(mag > 1e-12, V / mag, 0.0)
        q = ax.quiver(X, Y, Un, Vn, mag, cmap="viridis", scale=25, width=0.004)
        fig.colorbar(q, ax=ax, label="|field| (m/s)")
        ax.scatter(*s["true_landmarks"].T, s=25, c="saddlebrown")
        if len(s["est_landmarks"]):
            ax.scatter(*s["est_landmarks"].T, s=60, facecolors="none", edgecolors="red")
        if len(s["hits"]):
            ax.scatter(*s["hits"].T, s=3, c="k")
        if s["goal"] is not None:
            ax.scatter(*s["goal"], s=120, c="limegreen", edgecolors="k", zorder=5)
        ax.add_patch(Circle(est[:2], robot_radius, fill=False, color="tab:blue", lw=1.5))
        ax.set_xlim(X.min() - 0.1, X.max() + 0.1)
        ax.set_ylim(Y.min() - 0.1, Y.max() + 0.1)
        ax.set_title(f"{name}, Fig. 18: field near the robot\n(arrows: direction)",
                     fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------- report
def _f(x: Any, nd: int = 1) -> str:
    return fmt(x, nd)


def _ci(s: dict[str, Any], nd: int = 1) -> str:
    return fmt_ci(s, nd)


def markdown(report: dict[str, Any]) -> str:
    maps = [m for m in MAPS if m in report["maps"]]
    lines = [
        "# Table 2 (Case II) reproduction",
        "",
        *([f"**Interrupted ({report['interrupted']})**: the runs that finished before it.", ""]
          if report.get("interrupted") else []),
        f"Command: `{report['command']}`",
        "",
        f"Machine: {report['machine']['cpu']}, {report['machine']['cores']} cores, "
        f"Python {report['machine']['python']}, numpy {report['machine']['numpy']}.",
        "",
        f"Settings: `ACSLAMExplore-v0`, `noise=\"none\"`, filter `{report['settings']['filter']}`,"
        f" FrontierExplorer, {report['settings']['seeds']} seeds per map, step cap "
        f"{report['settings']['max_steps']} (0.1 s per step). "
        f"{report['settings']['seed_variation']}",
        "",
        "Mean [95 % CI] over the seeds:",
        "",
        "| map | paper (s) | wall time (s) | CPU time (s) | simulated time (s) | steps "
        "| coverage (%) | steps to 90 % | steps to 99 % | path (m) | heading change (rad/m) "
        "| collisions | frontiers left | success |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in maps:
        s = report[m]["summary"]
        cov = {k: (None if v is None else 100 * v) if k in ("mean", "ci95_low", "ci95_high")
               else v for k, v in s["coverage_final"].items()}
        miss = s["never_reached_99"]
        s99 = _ci(s["steps_to_99"], 0) + (f" ({miss} never)" if miss else "")
        lines.append(
            f"| {m} | {PAPER_TABLE2_S[m]:.0f} | {_ci(s['wall_time_s'], 2)} | "
            f"{_ci(s['cpu_time_s'], 2)} | "
            f"{_ci(s['sim_time_s'])} | {_ci(s['steps'], 0)} | {_ci(cov, 1)} | "
            f"{_ci(s['steps_to_90'], 0)} | {s99} | {_ci(s['path_length_m'])} | "
            f"{_ci(s['heading_change_per_m'], 2)} | "
            f"{_f(s['collisions']['mean'], 1)} | {_f(s['frontiers_left']['mean'], 1)} | "
            f"{s['successes']}/{s['runs']} |"
        )
    load = report.get("load_average")
    lines += ["", "Success = coverage >= 95 % of the reachable free space, no frontier left, "
              "no collision. Heading change = total absolute change of the true heading per "
              "metre driven (acslam_gym.paths.path_smoothness; turns on the spot "
              "included). Wall time = the whole loop (simulation, SLAM filter, explorer); "
              "CPU time = this process's CPU time in it."]
    if load:
        lines += ["", f"1-minute load average of the machine: {load['start']:.2f} at the start, "
                  f"{load['end']:.2f} at the end ({report['machine']['cores']} cores; other "
                  "jobs running at the same time inflate the wall time)."]
    lines += ["", "## Against the paper", ""]
    t = report["targets"]
    for m in maps:
        s = report[m]["summary"]
        wall, sim = s["wall_time_s"]["mean"], s["sim_time_s"]["mean"]
        lines.append(
            f"* **{m}**: the paper reports {PAPER_TABLE2_S[m]:.0f} s on the authors' PC; "
            f"here {_f(wall, 2)} s of wall time (explorer {_f(s['policy_time_s']['mean'], 2)} s"
            f" of it; {_f(s['wall_ms_per_step']['mean'], 2)} ms wall, "
            f"{_f(s['cpu_ms_per_step']['mean'], 2)} ms CPU per step) for {_f(sim)} s of "
            "simulated robot time."
        )
    if all(m in maps for m in MAPS):
        sp, co = report["sparse"]["summary"], report["compressed"]["summary"]
        r_paper = PAPER_TABLE2_S["compressed"] / PAPER_TABLE2_S["sparse"]
        r_wall = co["wall_time_s"]["mean"] / sp["wall_time_s"]["mean"]
        r_cpu = co["cpu_time_s"]["mean"] / sp["cpu_time_s"]["mean"]
        r_sim = co["sim_time_s"]["mean"] / sp["sim_time_s"]["mean"]
        r_step = co["cpu_ms_per_step"]["mean"] / sp["cpu_ms_per_step"]["mean"]
        lines.append(
            f"* Ratio compressed / sparse: paper {r_paper:.2f}, here {r_wall:.2f} (wall time), "
            f"{r_cpu:.2f} (CPU time) and {r_sim:.2f} (simulated time). The dense map takes "
            f"longer in both: here the robot drives {r_sim:.2f} times as long, and each step "
            f"costs {r_step:.2f} times the CPU time of a sparse-map step."
        )
    lines += [
        "* The absolute times do not compare. The paper does not say whether its times are "
        "computation or robot time, nor its robot's speed, its field gains, its step "
        "length or its hardware beyond \"PC\"; its maps are lost with its figures and are "
        "rebuilt here from the text (5 m room, 1.10 m LRF, see "
        "docs/paper-reading.md#units-and-scale). This run's "
        "robot drives at up to 0.4 m/s (Pioneer 3-DX limit of the env) and the simulation "
        "runs faster than real time.",
        "* What differs in the explorer: the paper's frontiers and field (Eq. 17-22) are "
        "used, with documented extensions (`acslam_gym.explore`): repulsion from scan hit "
        "points (walls), a memory of the scanned area, frontier clearance, merging of "
        "duplicated SLAM landmarks, deletion of frontiers on known obstacles, a grid "
        "planner over the known free space that steers the attraction around obstacles "
        "(the field alone stalls behind posts next to walls and in the dense map's "
        "passages), and a finish on the planner grid's boundary: when the paper's beam "
        "frontiers run out, the unknown pockets they cannot point into (along a wall "
        "behind a post, behind the start) are visited before exploration ends.",
        "",
        "## Targets",
        "",
        "* >= 95 % coverage, no frontier left, no collision on every seed: "
        + ", ".join(f"{m} {report[m]['summary']['successes']}/{report[m]['summary']['runs']}"
                    for m in maps)
        + (" (met)" if t["all_success"] else " (NOT met)"),
    ]
    if "sparse" in maps:
        lines.append(
            f"* sparse map in <= {TARGET_SPARSE_WALL_S:.0f} s wall time: mean "
            f"{_f(t['sparse_wall_mean_s'], 2)} s, max {_f(t['sparse_wall_max_s'], 2)} s"
            + (" (met)" if t["sparse_wall_ok"] else " (NOT met)")
        )
    lines += ["", "## The SLAM estimate", ""]
    for m in maps:
        runs = report[m]["runs"]
        est = [r["estimated_landmarks"] for r in runs if r["estimated_landmarks"] is not None]
        merr = [r["map_error_m"] for r in runs if r["map_error_m"] is not None]
        perr = [r["mean_pose_error_m"] for r in runs if r["mean_pose_error_m"] is not None]
        lines.append(
            f"* {m}: {_f(float(np.mean(est)) if est else None)} estimated landmarks at the end "
            f"for {runs[0]['true_landmarks']} true ones (mean over the seeds); mean distance "
            f"from an estimated landmark to the nearest true one "
            f"{_f(float(np.mean(merr)) if merr else None, 4)} m; mean localisation error "
            f"{_f(float(np.mean(perr)) if perr else None, 4)} m. More estimated than true "
            "landmarks at (nearly) the true positions are duplicates from the filter's data "
            "association; the explorer merges landmarks closer than "
            "`landmark_merge_distance` so that copies do not add up in Eq. 19-22."
        )
    lines += ["", "Files: `table2.json`, `table2_coverage.png`, `table2_snapshots.png`.", ""]
    return "\n".join(lines)


def _load() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):  # pragma: no cover - not on every OS
        return None


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run every map and seed; write the files; return the report."""
    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds}")
    if args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps}")
    if not 0.0 < args.snapshot_coverage <= 1.0:
        raise ValueError(f"--snapshot-coverage must be in (0, 1], got {args.snapshot_coverage}")
    angles = frontier_angles(args.frontier_directions)
    backend, workers, options = resolve_backend(args, 1)
    out = out_dir(args.out)
    maps = [m for m in MAPS if m in args.maps]
    load_start = _load()
    report: dict[str, Any] = {
        "command": command_line(),
        "machine": machine_info(),
        "settings": {
            "env": "ACSLAMExplore-v0",
            "noise": "none",
            "filter": args.filter,
            "backend": getattr(args, "backend", "local"), "workers": workers,
            "policy": "acslam_gym.agents.explorer.FrontierExplorer",
            "seeds": args.seeds,
            "max_steps": args.max_steps,
            "frontier_directions_deg": [round(math.degrees(a), 3) for a in angles],
            "seed_variation": (
                "Seed s seeds the env (filter RNG) and perturbs the start pose with "
                f"numpy.random.default_rng(s): dx, dy ~ U(-{START_JITTER_M}, "
                f"{START_JITTER_M}) m, dtheta ~ U(-30, 30) deg."
            ),
        },
        "paper_s": PAPER_TABLE2_S,
        "maps": maps,
    }
    writer = RunWriter(out)
    keys = [(m, seed) for m in maps for seed in range(args.seeds)]
    tasks = [(run_task, {"map_name": m, "seed": seed, "args": args,
                         "snapshot": seed == args.snapshot_seed}) for m, seed in keys]
    done: dict[int, tuple[dict[str, Any], EpisodeResult, dict[str, Any] | None]] = {}
    interrupted = None
    with tqdm(total=len(tasks), desc="table 2", unit="run", mininterval=1.0) as bar:

        def on_result(i: int, res: tuple) -> None:
            done[i] = res
            m, seed = keys[i]
            record = res[0]
            writer.add(f"{m}-seed{seed}", {"map": m, **record})
            bar.update(1)
            bar.set_postfix(map=m, seed=seed, coverage=f"{record['coverage_final']:.1%}",
                            wall=f"{record['wall_time_s']:.1f}s", refresh=False)

        try:
            run_tasks(tasks, workers=workers, backend=backend, options=options,
                      on_result=on_result)
        except TasksInterrupted as exc:  # summarise what finished, then stop
            interrupted = str(exc.args[0]) if exc.args else "SIGINT"
    finished: dict[str, list[dict[str, Any]]] = {m: [] for m in maps}
    curves: dict[str, list[EpisodeResult]] = {m: [] for m in maps}
    snaps: dict[str, dict[str, Any]] = {m: {} for m in maps}
    for i in sorted(done):  # task order, whatever order the runs finished in
        m = keys[i][0]
        record, result, snap = done[i]
        finished[m].append(record)
        curves[m].append(result)
        if snap:
            snaps[m] = snap
    maps = [m for m in maps if finished[m]]
    report["maps"] = maps
    report["complete"] = interrupted is None
    report["interrupted"] = interrupted
    for m in maps:
        report[m] = {"runs": finished[m], "summary": summarise_map(finished[m])}
    all_success = bool(maps) and all(
        report[m]["summary"]["successes"] == args.seeds for m in maps)
    targets: dict[str, Any] = {"coverage": TARGET_COVERAGE, "all_success": all_success}
    if "sparse" in maps:
        walls = [r["wall_time_s"] for r in report["sparse"]["runs"]]
        targets.update(
            sparse_wall_target_s=TARGET_SPARSE_WALL_S,
            sparse_wall_mean_s=float(np.mean(walls)),
            sparse_wall_max_s=float(np.max(walls)),
            sparse_wall_ok=bool(np.max(walls) <= TARGET_SPARSE_WALL_S),
        )
    report["targets"] = targets
    load_end = _load()
    if load_start is not None and load_end is not None:
        report["load_average"] = {"start": load_start, "end": load_end}
    write_json(out / "table2.json", report)
    (out / "table2.md").write_text(markdown(report))
    plot_coverage(curves, out / "table2_coverage.png")
    plot_snapshots(snaps, out / "table2_snapshots.png")
    if interrupted:
        raise KeyboardInterrupt(interrupted)
    return report


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("reproduce_table2", argv)
    return command("table2", lambda: report_table(args), args.out, plots=True)


def report_table(args: argparse.Namespace) -> int:
    """Run Table 2 and print it."""
    report = run(args)
    print()
    print(f"{'map':<11} {'paper s':>8} {'wall s':>8} {'sim s':>8} {'steps':>7} {'cov %':>6} "
          f"{'to 90%':>7} {'to 99%':>7} {'path m':>7} {'coll':>5} {'left':>5} {'ok':>6}")
    for m in report["maps"]:
        s = report[m]["summary"]
        print(
            f"{m:<11} {PAPER_TABLE2_S[m]:>8.0f} {s['wall_time_s']['mean']:>8.2f} "
            f"{s['sim_time_s']['mean']:>8.1f} {s['steps']['mean']:>7.0f} "
            f"{100 * s['coverage_final']['mean']:>6.1f} {_f(s['steps_to_90']['mean'], 0):>7} "
            f"{_f(s['steps_to_99']['mean'], 0):>7} {s['path_length_m']['mean']:>7.1f} "
            f"{s['collisions']['mean']:>5.1f} {s['frontiers_left']['mean']:>5.1f} "
            f"{s['successes']:>3}/{s['runs']:<2}"
        )
    print(f"\nwritten to {Path(args.out).resolve()}: table2.json, table2.md, "
          "table2_coverage.png, table2_snapshots.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
