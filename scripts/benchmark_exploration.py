"""Benchmark scripted against learned exploration on held-out maps, with paired seeds.

    python -m acslam_gym.scripts.benchmark_exploration --seeds 10 --out runs/benchmark_exploration
    python -m acslam_gym.scripts.benchmark_exploration --speed --out runs/benchmark_exploration

Every policy runs on the same maps with the same seeds: the held-out procedural maps
(map seed ``TEST_MAP_SEEDS[0] + i``, disjoint from the training and validation maps of
``acslam_gym.scripts.train_ppo``) and the paper's Case II maps ``sparse`` and ``compressed`` (never
used in training), each with reset seed ``i`` for ``i < --seeds``. All policies get the
same budget of ``--max-steps`` control steps of 0.1 s, and every step count below
is in those control steps: a macro step of the frontier-choice env counts as the control
steps it took.

Policies (``--policies``):

* ``frontier_explorer``: the paper's explorer (``acslam_gym.agents.explorer.FrontierExplorer``) on
  ``ACSLAMExplore-v0``; it stops when no frontier is left;
* ``nearest``, ``random``, ``greedy_gain``: scripted frontier choices on
  ``ACSLAMFrontierChoice-v0`` (``acslam_gym.agents.baselines``; ``random`` is seeded with the run's
  seed);
* ``maskable_ppo``: the MaskablePPO frontier-choice model (``--frontier-model``, default
  the shipped ``agents/models/frontier_maskable_ppo.zip``);
* ``ppo_lowlevel``: PPO on the (v, omega) actions of ``ACSLAMExplore-v0``
  (``--lowlevel-model``; skipped with a note if there is no model);
* ``reactive``: the reactive wanderer (``acslam_gym.agents.reactive``), not in the default set.

Metrics per run: coverage against control steps and against path length (whole curves),
control steps and path length to 90 % and 99 % coverage (null when never reached), final
coverage, path length, path smoothness (``heading_change_per_m``: total absolute change of
the true heading per metre driven, :func:`acslam_gym.paths.path_smoothness`, turns on
the spot included, as in Table 2; null when the robot did not move), collisions,
wall time. Written to ``--out``: ``results.json`` (per policy the per-seed values, means
and 95 % confidence intervals, overall, per map family and per map, and the mean curves,
the paired differences against the reference policy and the robust aggregates of rliable:
interquartile mean with stratified-bootstrap intervals, probability of improvement,
performance profile; ``config`` names the backend and, with ``--ray-address``, the
cluster), ``results.md`` (tables), ``coverage_vs_steps.png``,
``coverage_vs_path.png``, ``steps_to_coverage.png``, ``performance_profile.png`` and
``runs/`` (one JSON per finished run, written as it finishes). ``--speed`` measures env throughput
instead and writes ``speed.json``.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, machine_info, out_dir, write_json
from acslam_gym.scripts._plot import pyplot
from acslam_gym.scripts._run import (
    RunWriter,
    TasksInterrupted,
    command,
    resolve_backend,
    run_tasks,
)
from tqdm import tqdm

from acslam_gym import stats
from acslam_gym.paths import path_smoothness
from acslam_gym.stats import mean_ci, mean_curve, paired_difference

FRONTIER_POLICIES = ("nearest", "random", "greedy_gain", "maskable_ppo")
LOWLEVEL_POLICIES = ("frontier_explorer", "ppo_lowlevel", "reactive")
ALL_POLICIES = (*LOWLEVEL_POLICIES[:1], *FRONTIER_POLICIES, *LOWLEVEL_POLICIES[1:])
DEFAULT_POLICIES = ("frontier_explorer", "nearest", "random", "greedy_gain", "maskable_ppo",
                    "ppo_lowlevel")
DEFAULT_MAPS = ("procedural", "sparse", "compressed")
THRESHOLDS = (0.90, 0.99)
#: Metrics aggregated per policy (name -> run key).
METRICS = {
    "coverage_final": "coverage_final",
    "path_length_m": "path_length_m",
    "heading_change_per_m": "heading_change_per_m",
    "steps_to_90": "steps_to_90",
    "steps_to_99": "steps_to_99",
    "path_to_90_m": "path_to_90_m",
    "path_to_99_m": "path_to_99_m",
    "collisions": "collisions",
    "control_steps": "control_steps",
    "wall_time_s": "wall_time_s",
}


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("benchmark_exploration")


# ---------------------------------------------------------------------- one run
@functools.lru_cache(maxsize=4)
def _load_learned(kind: str, path: str):
    if kind == "maskable_ppo":
        from acslam_gym.agents.ppo import MaskablePPOFrontierPolicy

        return MaskablePPOFrontierPolicy(path)
    from acslam_gym.agents.ppo import LowLevelPPOPolicy

    return LowLevelPPOPolicy(path)


def _first_reach(cov: np.ndarray, level: float) -> int | None:
    hit = np.flatnonzero(cov >= level - 1e-12)
    return int(hit[0]) if hit.size else None


def run_episode(job: dict[str, Any]) -> dict[str, Any]:
    """Run one policy on one map with one seed; return the metrics and curves.

    ``job``: ``policy``, ``map``, ``seed``, ``map_seed`` (procedural) or None, ``noise``,
    ``max_control_steps``, ``curve_every``, ``path_bin``, ``models`` (name -> path).
    """
    import gymnasium as gym
    from acslam_gym.agents.explorer import run_episode as run_policy

    import acslam_gym  # noqa: F401

    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is only needed for learned policies
        pass
    name = job["policy"]
    budget = int(job["max_control_steps"])
    options = {} if job["map_seed"] is None else {"map_seed": int(job["map_seed"])}
    seed = int(job["seed"])
    t0 = time.perf_counter()
    if name in FRONTIER_POLICIES:
        env = gym.make("ACSLAMFrontierChoice-v0", map=job["map"], noise=job["noise"],
                       max_control_steps=budget, record_trace=True, max_steps=None)
        if name == "maskable_ppo":
            policy = _load_learned(name, job["models"][name])
        else:
            from acslam_gym.agents.baselines import make_baseline

            policy = make_baseline(name, **({"seed": seed} if name == "random" else {}))
        cov, path, coll, poses = [], [], [], []

        def record(info: dict[str, Any]) -> None:  # a macro step's control steps
            tr = info["trace"]
            cov.extend(float(c) for c in tr["coverage"])
            path.extend(float(p) for p in tr["path_length"])
            coll.extend(int(c) for c in tr["collisions"])
            poses.extend(tr["true_pose"])

        # the reset's trace: the first scan (and any turn at the start); the env ends the
        # episode at the control-step budget
        result = run_policy(env, policy, seed=seed, options=options, stop_on_terminated=True,
                            on_reset=lambda _obs, info: record(info),
                            callback=lambda _step, _obs, info: record(info))
        macro = result.steps
        end = ("no_frontier" if result.info["no_frontier"]
               else ("coverage" if result.terminated else "budget"))
    else:
        env = gym.make("ACSLAMExplore-v0", map=job["map"], noise=job["noise"],
                       max_steps=budget)
        if name == "frontier_explorer":
            from acslam_gym.agents.explorer import FrontierExplorer

            policy = FrontierExplorer.for_env(env)
        elif name == "reactive":
            from acslam_gym.agents.reactive import ReactiveWanderer

            policy = ReactiveWanderer(env.unwrapped.beam_angles, rng=np.random.default_rng(seed))
        else:
            policy = _load_learned(name, job["models"][name])
        cov, path, coll, poses = [], [], [], []

        def record(info: dict[str, Any]) -> None:
            cov.append(info["coverage"])
            path.append(info["path_length"])
            coll.append(info["collisions"])
            poses.append(info["true_pose"])

        result = run_policy(env, policy, seed=seed, options=options, max_steps=budget,
                            stop_on_terminated=True, on_reset=lambda _obs, info: record(info),
                            callback=lambda _step, _obs, info: record(info))
        macro = None
        end = ("no_frontier" if result.done
               else ("coverage" if result.terminated else "budget"))
    wall = time.perf_counter() - t0
    env.close()
    cov_a = np.asarray(cov, dtype=np.float64)
    path_a = np.asarray(path, dtype=np.float64)
    smooth = path_smoothness(np.asarray(poses, dtype=np.float64).reshape(-1, 3))
    per_m = smooth.heading_change_per_m
    out: dict[str, Any] = {
        "policy": name,
        "map": job["map"],
        "seed": seed,
        "map_seed": job["map_seed"],
        "control_steps": int(cov_a.size - 1),
        "macro_steps": macro,
        "end": end,
        "coverage_final": float(cov_a[-1]),
        "path_length_m": float(path_a[-1]),
        "heading_change_rad": smooth.heading_change_rad,
        "heading_change_per_m": per_m if math.isfinite(per_m) else None,
        "collisions": int(coll[-1]),
        "wall_time_s": wall,
    }
    for level in THRESHOLDS:
        k = _first_reach(cov_a, level)
        tag = f"{round(level * 100):d}"
        out[f"steps_to_{tag}"] = k
        out[f"path_to_{tag}_m"] = None if k is None else float(path_a[k])
    every = int(job["curve_every"])
    grid = np.arange(0, budget + 1, every)
    padded = np.concatenate([cov_a, np.full(max(0, budget + 1 - cov_a.size), cov_a[-1])])
    out["curve_steps"] = np.round(padded[grid], 5).tolist()
    out["curve_path"] = _coverage_vs_path(cov_a, path_a, float(job["path_bin"])).tolist()
    return out


def _coverage_vs_path(cov: np.ndarray, path: np.ndarray, bin_m: float) -> np.ndarray:
    """Best coverage reached within each path length ``0, bin, 2 bin, ...`` (m)."""
    n = int(math.ceil(path[-1] / bin_m)) + 1
    edges = np.arange(n) * bin_m
    idx = np.searchsorted(path, edges, side="right") - 1
    return np.round(np.maximum.accumulate(cov)[np.clip(idx, 0, cov.size - 1)], 5)


# ---------------------------------------------------------------------- statistics
def summarise(runs: list[dict[str, Any]], budget: int) -> dict[str, Any]:
    """Per-seed values, mean and CI of every metric; steps/paths to a threshold also as
    'censored' means (a run that never reached it counts as the budget / its path)."""
    bounds = {"coverage_final": (0.0, 1.0), "steps_to_90": (0.0, budget),
              "steps_to_99": (0.0, budget), "control_steps": (0.0, budget)}
    out: dict[str, Any] = {"n_runs": len(runs)}
    for metric, key in METRICS.items():
        vals = [r[key] for r in runs]
        lo, hi = bounds.get(metric, (0.0, None))
        entry = {"per_seed": vals, **mean_ci(vals, lo, hi)}
        if metric.startswith("steps_to"):
            entry["n_reached"] = sum(v is not None for v in vals)
            entry["censored"] = mean_ci([budget if v is None else v for v in vals], lo, hi)
        if metric.startswith("path_to"):
            entry["n_reached"] = sum(v is not None for v in vals)
        out[metric] = entry
    out["seeds"] = [r["seed"] for r in runs]
    out["maps"] = [r["map"] for r in runs]
    out["ends"] = [r["end"] for r in runs]
    return out


#: Thresholds of the performance profile of the final coverage.
PROFILE_TAUS = np.round(np.linspace(0.0, 1.0, 101), 4)
#: Bootstrap resamples and seed of the robust aggregates (seeded: reruns are identical).
BOOTSTRAP_REPS = 2000
BOOTSTRAP_SEED = 0


def score_matrix(runs: list[dict[str, Any]], policy: str, maps: list[str], seeds: list[int],
                 value: Any) -> np.ndarray:
    """``(seeds, maps)`` array of ``value(run)`` for ``policy``: the tasks of the robust
    aggregates are the maps, the runs are the paired seeds."""
    by_key = {(r["map"], r["seed"]): r for r in runs if r["policy"] == policy}
    return np.array([[float(value(by_key[(m, s)])) for m in maps] for s in seeds])


def robust(runs: list[dict[str, Any]], policies: list[str], maps: list[str], ref: str,
           budget: int) -> dict[str, Any] | None:
    """The rliable aggregates (Agarwal et al. 2021; :mod:`acslam_gym.stats`) over the seeds
    every policy finished on every map: interquartile mean of the final coverage and of the
    censored control steps to 90 % with 95 % stratified-bootstrap intervals, the
    probability of improvement of each policy over ``ref`` (higher final coverage; fewer
    steps to 90 %), and the performance profile of the final coverage. None if no seed is
    complete."""
    done = {(r["policy"], r["map"], r["seed"]) for r in runs}
    seeds = sorted({r["seed"] for r in runs
                    if all((p, m, r["seed"]) in done for p in policies for m in maps)})
    if not seeds:
        return None
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    cov = {p: score_matrix(runs, p, maps, seeds, lambda r: r["coverage_final"])
           for p in policies}
    steps = {p: score_matrix(runs, p, maps, seeds,
                             lambda r: budget if r["steps_to_90"] is None else r["steps_to_90"])
             for p in policies}
    out: dict[str, Any] = {
        "definitions": "rliable (Agarwal et al. 2021): tasks = maps, runs = seeds; IQM = 25 % "
                       "trimmed mean of all scores; intervals = stratified bootstrap "
                       f"({BOOTSTRAP_REPS} resamples, seed {BOOTSTRAP_SEED}), percentile 95 %",
        "seeds": seeds, "tasks": maps, "reference": ref,
        "iqm_coverage_final": stats.interval_estimates(cov, stats.iqm, rng, BOOTSTRAP_REPS),
        "iqm_steps_to_90_censored": stats.interval_estimates(steps, stats.iqm, rng,
                                                             BOOTSTRAP_REPS),
        "probability_of_improvement": {},
        "performance_profile": {"taus": PROFILE_TAUS.tolist(), "policies": {}},
    }
    for p in policies:
        if p != ref:
            out["probability_of_improvement"][p] = {
                "coverage_final": stats.poi_interval(cov[p], cov[ref], rng, BOOTSTRAP_REPS),
                "steps_to_90_censored": stats.poi_interval(-steps[p], -steps[ref], rng,
                                                           BOOTSTRAP_REPS),
            }
        boot = stats.stratified_bootstrap(
            cov[p], lambda s: stats.performance_profile(s, PROFILE_TAUS), rng, BOOTSTRAP_REPS)
        lo, hi = stats.percentile_interval(boot)
        out["performance_profile"]["policies"][p] = {
            "fraction": np.round(stats.performance_profile(cov[p], PROFILE_TAUS), 5).tolist(),
            "lo": np.round(lo, 5).tolist(), "hi": np.round(hi, 5).tolist()}
    return out


# ---------------------------------------------------------------------- reporting
def _fmt(entry: dict[str, Any], scale: float = 1.0, digits: int = 1, pct: bool = False) -> str:
    if entry["mean"] is None:
        return "never"
    m = entry["mean"] * scale
    if entry["ci95"] is None:  # a single run
        return f"{m:.{digits}f}" + (" %" if pct else "")
    lo, hi = (c * scale for c in entry["ci95"])
    if pct:
        return f"{m:.{digits}f} % [{lo:.{digits}f}, {hi:.{digits}f}]"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _loadavg() -> list[float] | None:
    """The 1, 5 and 15 minute load averages now (None where the OS has none)."""
    import os

    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):  # pragma: no cover - not on every OS
        return None


def _load(machine: dict[str, Any]) -> str:
    """``"a, b, c at the start; d, e, f at the end"`` of a run's machine record."""
    def fmt(v: list[float] | None) -> str:
        return "unknown" if v is None else ", ".join(f"{x:.2f}" for x in v)

    start, end = machine.get("load_average_start"), machine.get("load_average")
    if "load_average_start" not in machine:
        return fmt(end)
    return f"{fmt(start)} at the start, {fmt(end)} at the end"


def _interval(e: dict[str, Any], scale: float, digits: int) -> str:
    lo, hi = e["ci95"]
    return (f"{e['estimate'] * scale:.{digits}f} [{lo * scale:.{digits}f}, "
            f"{hi * scale:.{digits}f}]")


def markdown(results: dict[str, Any]) -> str:
    cfg = results["config"]
    tms = cfg["test_map_seeds"]
    held_out = f" (procedural: held-out test map seeds {tms[0]}..{tms[-1]})" if tms else ""
    lines = [
        "# Exploration benchmark: scripted against learned",
        "",
        *([f"**Interrupted ({results['interrupted']})**: the (map, seed) pairs that every "
           "policy finished before it.", ""] if results.get("interrupted") else []),
        f"Command: `{results['command']}`  ",
        f"Machine: {results['machine']['cpu']}, {results['machine']['cores']} cores, "
        f"Python {results['machine']['python']}, {cfg['workers']} worker process(es), "
        f"backend {cfg.get('backend', 'local')}"
        + (f" (cluster at {cfg['ray_address']})" if cfg.get("ray_address") else "")
        + f"; load average {_load(results['machine'])}  ",
        f"Maps: {', '.join(cfg['maps'])}; {cfg['seeds']} paired seeds per map{held_out}; "
        f"noise {cfg['noise']!r}; budget {cfg['max_control_steps']} control steps of 0.1 s.",
        "",
        "Means with 95 % t-intervals over the runs (clipped to the metric's range). Steps "
        "are 0.1 s control steps (macro steps expanded). *Steps to 90 / 99 %*: over the "
        "runs that reached it (reached / runs); *censored*: a run that never reached it "
        "counts as the budget.",
        "",
    ]
    skipped = results.get("skipped", {})
    fams = cfg.get("families") or {}
    scopes = ["all", *[("family", f) for f in fams], *cfg["maps"]]
    for scope in scopes:
        if scope == "all":
            title = "All maps"
        elif isinstance(scope, tuple):
            title = f"Family `{scope[1]}` ({', '.join(fams[scope[1]])})"
        else:
            title = f"Map `{scope}`"
        lines += [f"## {title}", "",
                  "| policy | final coverage | steps to 90 % | (reached) | steps to 90 % censored "
                  "| steps to 99 % | (reached) | steps to 99 % censored | path to 90 % (m) "
                  "| path length (m) | heading change (rad/m) | collisions "
                  "| wall time / run (s) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for name, res in results["policies"].items():
            s = (res if scope == "all"
                 else res.get("per_family", {}).get(scope[1]) if isinstance(scope, tuple)
                 else res["per_map"].get(scope))
            if s is None:
                continue
            lines.append(
                f"| {name} | {_fmt(s['coverage_final'], 100, 1, pct=True)} "
                f"| {_fmt(s['steps_to_90'], digits=0)} "
                f"| {s['steps_to_90']['n_reached']}/{s['n_runs']} "
                f"| {_fmt(s['steps_to_90']['censored'], digits=0)} "
                f"| {_fmt(s['steps_to_99'], digits=0)} "
                f"| {s['steps_to_99']['n_reached']}/{s['n_runs']} "
                f"| {_fmt(s['steps_to_99']['censored'], digits=0)} "
                f"| {_fmt(s['path_to_90_m'])} | {_fmt(s['path_length_m'])} "
                f"| {_fmt(s['heading_change_per_m'], digits=2)} "
                f"| {_fmt(s['collisions'], digits=2)} | {_fmt(s['wall_time_s'], digits=2)} |"
            )
        lines.append("")
    if results.get("paired"):
        ref = results["paired_reference"]
        lines += [f"## Paired differences against `{ref}` (all maps)", "",
                  "Per-seed difference (policy minus reference), mean and 95 % CI; an interval "
                  "that excludes 0 is a significant difference.", "",
                  "| policy | final coverage (points of %) | steps to 90 % censored "
                  "| path length (m) | heading change (rad/m) |", "|---|---|---|---|---|"]
        for name, d in results["paired"].items():
            heading = d.get("heading_change_per_m")
            lines.append(f"| {name} | {_fmt(d['coverage_final'], 100, 2)} "
                         f"| {_fmt(d['steps_to_90_censored'], digits=0)} "
                         f"| {_fmt(d['path_length_m'], digits=2)} "
                         f"| {'-' if heading is None else _fmt(heading, digits=2)} |")
        lines.append("")
    rob = results.get("robust")
    if rob:
        lines += [f"## Robust aggregates (all maps, {len(rob['seeds'])} seeds)", "",
                  f"Definitions of rliable: {rob['definitions']}.", "",
                  f"| policy | IQM final coverage | IQM steps to 90 % censored "
                  f"| P(higher coverage than `{rob['reference']}`) "
                  f"| P(90 % sooner than `{rob['reference']}`) |", "|---|---|---|---|---|"]
        for name in results["policies"]:
            c, st = rob["iqm_coverage_final"][name], rob["iqm_steps_to_90_censored"][name]
            poi = rob["probability_of_improvement"].get(name)
            pc = "-" if poi is None else _interval(poi["coverage_final"], 1, 2)
            ps = "-" if poi is None else _interval(poi["steps_to_90_censored"], 1, 2)
            lines.append(f"| {name} | {_interval(c, 100, 1)} % | {_interval(st, 1, 0)} "
                         f"| {pc} | {ps} |")
        lines += ["", "Performance profile of the final coverage (fraction of runs above "
                  "each coverage, 95 % band): `performance_profile.png`.", ""]
    if skipped:
        lines += ["## Skipped policies", ""]
        lines += [f"* `{k}`: {v}" for k, v in skipped.items()]
        lines.append("")
    lines += ["Plots: `coverage_vs_steps.png`, `coverage_vs_path.png`, "
              "`steps_to_coverage.png`, `performance_profile.png`.", ""]
    return "\n".join(lines)


def plot(results: dict[str, Any], out: Path) -> list[Path]:
    plt = pyplot()

    cfg = results["config"]
    maps = cfg["maps"]
    written = []
    for kind, xlabel, fname in (
        ("steps", "control steps (0.1 s)", "coverage_vs_steps.png"),
        ("path", "path length (m)", "coverage_vs_path.png"),
    ):
        fig, axes = plt.subplots(1, len(maps), figsize=(5 * len(maps), 4), squeeze=False)
        for ax, m in zip(axes[0], maps, strict=True):
            for name, res in results["policies"].items():
                c = res["per_map"].get(m, {}).get("curves", {}).get(kind)
                if not c:
                    continue
                step = cfg["curve_every"] if kind == "steps" else cfg["path_bin"]
                x = np.arange(len(c["mean"])) * step
                ax.plot(x, c["mean"], label=name)
                ax.fill_between(x, c["lo"], c["hi"], alpha=0.2)
            ax.set(title=f"map {m}", xlabel=xlabel, ylabel="coverage", ylim=(0, 1.02))
            ax.axhline(0.9, color="grey", lw=0.5, ls="--")
            ax.axhline(0.99, color="grey", lw=0.5, ls=":")
            ax.grid(alpha=0.3)
        axes[0][0].legend(fontsize=8, loc="lower right")
        fig.suptitle("coverage (mean, 95 % CI band over seeds)")
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        written.append(out / fname)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    names = list(results["policies"])
    for ax, key, title in ((axes[0], "steps_to_90", "steps to 90 %"),
                           (axes[1], "steps_to_99", "steps to 99 %")):
        for i, name in enumerate(names):
            e = results["policies"][name][key]["censored"]
            if e["mean"] is None or e["ci95"] is None:
                continue
            lo, hi = e["ci95"]
            ax.bar(i, e["mean"], yerr=[[e["mean"] - lo], [hi - e["mean"]]], capsize=4)
        ax.set_xticks(range(len(names)), names, rotation=30, ha="right")
        ax.set(title=f"{title} (censored at the budget), all maps", ylabel="control steps")
        ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(out / "steps_to_coverage.png", dpi=110)
    plt.close(fig)
    written.append(out / "steps_to_coverage.png")
    rob = results.get("robust")
    if rob:
        fig, ax = plt.subplots(figsize=(6, 4))
        taus = np.asarray(rob["performance_profile"]["taus"])
        for name, prof in rob["performance_profile"]["policies"].items():
            ax.plot(100 * taus, prof["fraction"], label=name)
            ax.fill_between(100 * taus, prof["lo"], prof["hi"], alpha=0.2)
        ax.set(xlabel="final coverage tau (%)", ylabel="fraction of runs with coverage > tau",
               title=f"performance profile ({len(rob['seeds'])} seeds x "
                     f"{len(rob['tasks'])} maps, 95 % band)", ylim=(0, 1.02))
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
        fig.tight_layout()
        fig.savefig(out / "performance_profile.png", dpi=110)
        plt.close(fig)
        written.append(out / "performance_profile.png")
    return written


# ---------------------------------------------------------------------- main flow
def _models(args: argparse.Namespace, policies: list[str]) -> tuple[dict, dict]:
    """Model paths per learned policy, and the policies skipped (with the reason)."""
    models: dict[str, str] = {}
    skipped: dict[str, str] = {}
    root = Path(__file__).resolve().parent.parent / "agents" / "models"
    for name, arg, default in (
        ("maskable_ppo", args.frontier_model, root / "frontier_maskable_ppo.zip"),
        ("ppo_lowlevel", args.lowlevel_model, root / "lowlevel_ppo.zip"),
    ):
        if name not in policies:
            continue
        path = Path(arg) if arg else default
        algo, opt = ("maskable-ppo", "frontier") if name == "maskable_ppo" else ("ppo-lowlevel",
                                                                                 "lowlevel")
        if path.exists():
            models[name] = str(path)
        elif arg:
            raise ValueError(f"--{opt}-model {arg!r} does not exist")
        else:
            skipped[name] = (f"no model at {path}; train one with acslam train "
                             f"--algo {algo} and pass it with --{opt}-model")
    return models, skipped


def _shown(path: Path) -> str:
    """``path`` as a result file names it: relative to the working directory when inside
    it (the shipped model as ``agents/models/...`` in a checkout), else as given."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def benchmark(args: argparse.Namespace,
              backend: tuple[str, int, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Every (map, seed, policy) run as one task of the runner (``backend``: what
    :func:`acslam_gym.scripts._run.resolve_backend` returns; default from ``args``)."""
    from acslam_gym.envs.frontier_choice import TEST_MAP_SEEDS

    if args.seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.seeds!r}")
    if args.max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {args.max_steps!r}")
    backend_name, workers, options = backend or resolve_backend(args, 2)
    if args.curve_every < 1 or not args.path_bin > 0:
        raise ValueError("--curve-every must be >= 1 and --path-bin > 0, got "
                         f"{args.curve_every!r} and {args.path_bin!r}")
    policies = _items(args.policies)
    bad = [p for p in policies if p not in ALL_POLICIES]
    if bad or not policies:
        raise ValueError(f"unknown policies {bad}; expected a subset of {list(ALL_POLICIES)}")
    maps = _items(args.maps)
    if not maps:
        raise ValueError("--maps is empty")
    from acslam_gym.maps import map_names

    names = map_names()
    unknown = [m for m in maps if m not in names and not Path(m).exists()
               and not _is_family_member(m, names)]
    if unknown:
        raise ValueError(f"unknown maps {unknown}; expected names of {map_names()} or files")
    models, skipped = _models(args, policies)
    policies = [p for p in policies if p not in skipped]
    jobs = []
    for m in maps:
        for i in range(args.seeds):
            for name in policies:
                jobs.append({
                    "policy": name, "map": m, "seed": i,
                    "map_seed": TEST_MAP_SEEDS[0] + i if m == "procedural" else None,
                    "noise": args.noise, "max_control_steps": args.max_steps,
                    "curve_every": args.curve_every, "path_bin": args.path_bin,
                    "models": models,
                })
    load_start = _loadavg()
    t0 = time.perf_counter()
    bar = tqdm(total=len(jobs), desc="benchmark", unit="run", file=sys.stderr,
               mininterval=0.5 if sys.stderr.isatty() else 30.0)
    writer = RunWriter(args.out)

    def on_result(i: int, r: dict[str, Any]) -> None:
        writer.add(f"{r['policy']}-{Path(str(r['map'])).stem}-seed{r['seed']}", r)
        bar.update(1)
        bar.set_postfix(policy=r["policy"], map=r["map"], refresh=False)

    interrupted = None
    try:
        runs = run_tasks([(run_episode, {"job": job}) for job in jobs], workers=workers,
                         backend=backend_name, options=options,
                         on_result=on_result)
    except TasksInterrupted as exc:  # keep the (map, seed) pairs every policy finished
        interrupted = str(exc.args[0]) if exc.args else "SIGINT"
        runs = exc.finished()
        done = {(r["map"], r["seed"], r["policy"]) for r in runs}
        full = {(m, s) for m, s, _ in done if all((m, s, p) in done for p in policies)}
        runs = [r for r in runs if (r["map"], r["seed"]) in full]
    finally:
        bar.close()
    total_wall = time.perf_counter() - t0
    if interrupted and not runs:
        return {"command": command_line(), "machine": machine_info(), "complete": False,
                "interrupted": interrupted, "runs": []}
    maps = [m for m in maps if any(r["map"] == m for r in runs)]
    families = map_families(maps)
    per_policy: dict[str, Any] = {}
    for name in policies:
        mine = [r for r in runs if r["policy"] == name]
        entry = summarise(mine, args.max_steps)
        entry["per_map"] = {}
        for m in maps:
            sub = [r for r in mine if r["map"] == m]
            e = summarise(sub, args.max_steps)
            e["curves"] = {"steps": mean_curve([r["curve_steps"] for r in sub]),
                           "path": mean_curve([r["curve_path"] for r in sub])}
            entry["per_map"][m] = e
        entry["per_family"] = {
            fam: summarise([r for r in mine if r["map"] in members], args.max_steps)
            for fam, members in families.items()
        }
        per_policy[name] = entry
    ref = "frontier_explorer" if "frontier_explorer" in policies else policies[0]
    paired = {}
    for name in policies:
        if name == ref:
            continue
        a, b = per_policy[name], per_policy[ref]
        paired[name] = {
            "coverage_final": paired_difference(a["coverage_final"]["per_seed"],
                                                b["coverage_final"]["per_seed"]),
            "steps_to_90_censored": paired_difference(
                [args.max_steps if v is None else v for v in a["steps_to_90"]["per_seed"]],
                [args.max_steps if v is None else v for v in b["steps_to_90"]["per_seed"]]),
            "path_length_m": paired_difference(a["path_length_m"]["per_seed"],
                                               b["path_length_m"]["per_seed"]),
            "heading_change_per_m": paired_difference(a["heading_change_per_m"]["per_seed"],
                                                      b["heading_change_per_m"]["per_seed"]),
        }
    results = {
        "command": command_line(),
        "machine": machine_info(load_average_start=load_start),
        "complete": interrupted is None,
        "interrupted": interrupted,
        "config": {
            "seeds": args.seeds, "maps": maps, "families": families,
            "policies": policies, "noise": args.noise,
            "max_control_steps": args.max_steps, "control_period_s": 0.1,
            "curve_every": args.curve_every, "path_bin": args.path_bin,
            "workers": workers, "backend": getattr(args, "backend", "local"),
            # the cluster joined (--ray-address), or None: a local Ray instance of
            # `workers` CPUs (with --backend ray) or local processes
            "ray_address": options.get("address") if backend_name == "ray" else None,
            "models": {name: _shown(Path(path)) for name, path in models.items()},
            "test_map_seeds": [TEST_MAP_SEEDS[0] + i for i in range(args.seeds)]
            if "procedural" in maps else [],
        },
        "total_wall_time_s": total_wall,
        "policies": per_policy,
        "paired_reference": ref,
        "paired": paired,
        "robust": robust(runs, policies, maps, ref, args.max_steps),
        "skipped": skipped,
        "runs": [{k: v for k, v in r.items() if not k.startswith("curve")} for r in runs],
        "curves_per_run": [{"policy": r["policy"], "map": r["map"], "seed": r["seed"],
                            "steps": r["curve_steps"], "path": r["curve_path"]} for r in runs],
    }
    return results


def _is_family_member(name: str, names: list[str]) -> bool:
    family, sep, seed = name.partition(":")
    return bool(sep) and family in names and seed.isdigit()


def map_family(name: str) -> str:
    """The family a benchmark map belongs to: ``procedural``, ``case_ii`` (the paper's
    ``sparse`` and ``compressed``), a building family (``office:3`` -> ``office``; its
    ``MapSpec.meta["family"]``), else the map's own name."""
    if name == "procedural":
        return "procedural"
    from acslam_gym.maps import get_map

    spec = get_map(name, seed=0) if name in ("procedural",) else get_map(name)
    if str(spec.meta.get("source", "")).startswith("paper Case II"):
        return "case_ii"
    return str(spec.meta.get("family", Path(name).stem if Path(name).suffix else name))


def map_families(maps: list[str]) -> dict[str, list[str]]:
    """Family -> its maps (in the order given)."""
    out: dict[str, list[str]] = {}
    for m in maps:
        out.setdefault(map_family(m), []).append(m)
    return out


def _items(value: str | list[str]) -> list[str]:
    """A comma list given as a string (``"a,b"``) or a parsed list."""
    if isinstance(value, str):
        return [v for v in value.split(",") if v]
    return list(value)


def speed(args: argparse.Namespace) -> dict[str, Any]:
    """Throughput of the frontier-choice env (nearest policy) and of the low-level env
    (random actions) with ACSLAM, on procedural test maps, one process."""
    import gymnasium as gym
    from acslam_gym.agents.baselines import NearestFrontierPolicy
    from acslam_gym.envs.frontier_choice import TEST_MAP_SEEDS

    import acslam_gym  # noqa: F401

    dur = float(args.speed_seconds)
    if not dur > 0:
        raise ValueError(f"--speed-seconds must be > 0, got {args.speed_seconds!r}")
    res: dict[str, Any] = {}
    env = gym.make("ACSLAMFrontierChoice-v0", map="procedural")
    pol = NearestFrontierPolicy()
    obs, _ = env.reset(seed=0, options={"map_seed": TEST_MAP_SEEDS[0]})
    n = ctrl = eps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < dur:
        obs, _r, term, trunc, info = env.step(pol.act(obs))
        n += 1
        ctrl += info["control_steps"]
        if term or trunc:
            eps += 1
            obs, _ = env.reset(seed=eps, options={"map_seed": TEST_MAP_SEEDS[0] + eps})
    t = time.perf_counter() - t0
    env.close()
    res["frontier_choice"] = {"macro_steps_per_s": n / t, "control_steps_per_s": ctrl / t,
                              "control_steps_per_macro_step": ctrl / max(n, 1),
                              "seconds": t, "target_macro_steps_per_s": 50}
    env = gym.make("ACSLAMExplore-v0", map="procedural")
    env.action_space.seed(0)
    env.reset(seed=0, options={"map_seed": TEST_MAP_SEEDS[0]})
    n = eps = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < dur:
        _o, _r, term, trunc, _i = env.step(env.action_space.sample())
        n += 1
        if term or trunc:
            eps += 1
            env.reset(seed=eps, options={"map_seed": TEST_MAP_SEEDS[0] + eps})
    t = time.perf_counter() - t0
    env.close()
    res["lowlevel_acslam"] = {"steps_per_s": n / t, "seconds": t, "target_steps_per_s": 1500}
    res["command"] = command_line()
    res["machine"] = machine_info()
    return res


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("benchmark_exploration", argv)
    return command("benchmark-exploration", lambda: report(args), args.out, plots=True)


def report(args: argparse.Namespace) -> int:
    """Run the benchmark (or ``--speed``); write and print the results."""
    backend = None if args.speed else resolve_backend(args, 2)
    out = out_dir(args.out)
    if args.speed:
        s = speed(args)
        write_json(out / "speed.json", s)
        fc, ll = s["frontier_choice"], s["lowlevel_acslam"]
        print(f"\nThroughput on {s['machine']['cpu']} (one process)")
        print(f"  ACSLAMFrontierChoice-v0  {fc['macro_steps_per_s']:8.1f} macro steps/s "
              f"({fc['control_steps_per_s']:.0f} control steps/s, "
              f"{fc['control_steps_per_macro_step']:.1f} per macro step; target 50)")
        print(f"  ACSLAMExplore-v0 (ACSLAM) {ll['steps_per_s']:7.0f} steps/s (target 1500)")
        print(f"  written to {(out / 'speed.json').resolve()}")
        return 0
    results = benchmark(args, backend)
    write_json(out / "results.json", results)
    if not results["runs"]:
        raise KeyboardInterrupt(results["interrupted"])
    md = markdown(results)
    (out / "results.md").write_text(md)
    plot(results, out)
    print()
    print(md.split("## ", 2)[0].strip())
    overall = md.split("## All maps", 1)[1].split("## ", 1)[0]
    print("\n## All maps" + overall.rstrip())
    print(f"\nwritten to {out.resolve()}: results.json, results.md, coverage_vs_steps.png, "
          "coverage_vs_path.png, steps_to_coverage.png, performance_profile.png")
    if results["interrupted"]:
        raise KeyboardInterrupt(results["interrupted"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
