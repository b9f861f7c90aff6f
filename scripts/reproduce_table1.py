"""Reproduce Table 1 (Case I) and Figs. 11-14: the four SLAM filters on the same recorded runs.

    acslam table1 --out runs/table1 [--seeds 10] [--steps 1500] [--seed 0]
        [--particle-scale 1] [--heading-noise 1.2e-5]
        [--workers N] [--backend local|ray [--ray-address HOST:PORT]]

Each run ``i``: the simulated robot (``ACSLAMSensors-v0``, ``case1`` map, paper noise) drives
the map's closed tour (``meta["tour"]``) with a waypoint controller for ``--steps`` steps
of 0.1 s (:func:`acslam_gym.envs.recording.record_tour`, env seed ``seed + i``); ONE log is recorded
(odometry, landmark observations, true poses and landmarks) and FastSLAM 1.0, FastSLAM 2.0,
CESLAM and ACSLAM are run on it (:func:`acslam_gym.slam.run_filter_on_log`), with unknown
correspondence (maximum-likelihood association), :meth:`SLAMParams.paper` (16 particles for
the fixed-size filters, ACSLAM M in [10, 20]). The filter of index k gets the generator
``numpy.random.default_rng([seed, i, k])``: seeded runs are bit-identical.

Besides the paper's settings, every run also gives (the paper compares the filters at equal
mean population, so both are reported):

* ``fastslam1_equal``, ``fastslam2_equal``, ``ceslam_equal``: the fixed-size filters with
  ACSLAM's measured mean population of that run (rounded) instead of 16 particles;
* ``acslam_fixed``: the ablation "ACSLAM with a fixed population", Eq. 14-16 switched off
  (``m_min = m_max = n_particles``), so the population rule is measured on its own.

Metrics per filter and run: ``runtime_s`` (sum of the filter's step wall times, the
recording and the simulator excluded), ``mean_position_error_m`` (mean over poses 0..T of
the distance between the best particle's position and the true one; the paper's "average
localization error"), ``mean_position_error_px`` (1 px = 1 cm,
docs/paper-reading.md#units-and-scale),
``mean_particles``, ``final_landmarks`` (map size of the best particle), and the operation
counts of the run (``pair_evaluations``: (particle, landmark) pairs on which Eq. 4-7 were
evaluated, ``gate_tests``, ``particle_steps``, ``landmark_updates``), in total and per step.
Summaries: mean and 95 % confidence interval (Student t) over the runs; the runtime ratios
to FastSLAM 2.0 are summarised the same way over the runs' ratios.

Writes to ``--out``: ``table1.json``, ``table1.md`` (beside the paper's Table 1),
``table1_population.png`` (Fig. 11), ``table1_xy_error.png`` (Figs. 13-14: mean and
variance of the x and y errors per step over the runs), ``table1_trajectories.png``
(Fig. 12: estimated against true trajectory and landmarks, run 0).

``--particle-scale S`` multiplies every population by S (fixed filters 16 S, ACSLAM in
[10 S, 20 S]): not the paper's setting, but the regime where a step's cost grows with the
number of particles, which is where the paper's runtime ratios come from (docs/results.md).
``--against OLD/table1.json`` compares these runs with those of an earlier run of the same
settings (typically another commit's, on the same logs: the recording does not depend on
the filters): per filter the paired per-run difference of the mean position error (this
run minus that one) with its 95 % interval, the smallest difference the runs could detect
(80 % power) and a verdict (worse / better / undecidable,
:func:`acslam_gym.stats.paired_change`), written to ``against.json`` and ``against.md``.
``--heading-noise VAR`` sets the variance (rad^2 per step) of the rotational odometry noise,
which the paper does not give, in the simulator and in the filters alike (default: our
1.2e-5); the localisation error follows it (docs/results.md).

Each run is one task of the runner (:mod:`acslam_gym.scripts._run`): ``--workers N`` runs N
at once in local processes, ``--backend ray`` on a local Ray instance or the cluster at
``--ray-address``; the per-run values are the same whatever the backend (runtimes, which
share the machine's cores, aside).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from acslam_gym.envs.recording import record_tour
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, fmt, fmt_ci, machine_info, out_dir, write_json
from acslam_gym.scripts._plot import pyplot
from acslam_gym.scripts._run import RunWriter, TasksInterrupted, command, resolve_backend, run_tasks
from tqdm import tqdm

from acslam_gym.robot import OdometryParams
from acslam_gym.slam import SLAMParams, make_filter, run_filter_on_log
from acslam_gym.slam.log import RunResult
from acslam_gym.stats import mean_ci, paired_change
from acslam_gym.world import WorldConfig

FILTERS = ("fastslam1", "fastslam2", "ceslam", "acslam")
#: The fixed-size filters again at ACSLAM's mean population, and ACSLAM without Eq. 14-16.
VARIANTS = ("fastslam1_equal", "fastslam2_equal", "ceslam_equal", "acslam_fixed")
ALL = FILTERS + VARIANTS
LABELS = {"fastslam1": "FastSLAM 1.0", "fastslam2": "FastSLAM 2.0", "ceslam": "CESLAM",
          "acslam": "ACSLAM", "fastslam1_equal": "FastSLAM 1.0 (ACSLAM's mean M)",
          "fastslam2_equal": "FastSLAM 2.0 (ACSLAM's mean M)",
          "ceslam_equal": "CESLAM (ACSLAM's mean M)",
          "acslam_fixed": "ACSLAM, fixed M (no Eq. 14-16)"}
OPS = ("pair_evaluations", "gate_tests", "particle_steps", "landmark_updates")
#: Table 1 of the paper: runtime (s) and average localisation error (px = cm).
PAPER_TABLE1 = {
    "fastslam1": {"runtime_s": 67.26, "error_px": 6.42},
    "fastslam2": {"runtime_s": 99.46, "error_px": 2.15},
    "ceslam": {"runtime_s": 56.53, "error_px": 1.95},
    "acslam": {"runtime_s": 56.64, "error_px": 1.15},
}
PX_PER_M = 100.0
#: The runtime ratios to FastSLAM 2.0 (paper populations) the results are printed against.
RUNTIME_RATIO_TARGETS = {"ceslam": 0.57, "acslam": 0.40}
METRICS = ("runtime_s", "mean_position_error_m", "mean_position_error_px", "mean_particles",
           "final_landmarks", "ms_per_step", "runtime_ratio_to_fastslam2",
           "runtime_ratio_to_fastslam2_equal", *(f"{op}_per_step" for op in OPS))


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("reproduce_table1")


def table1_params(scale: int = 1, heading_noise: float | None = None) -> SLAMParams:
    """:meth:`SLAMParams.paper` with every population multiplied by ``scale`` (>= 1) and,
    if given, the rotational odometry noise variance ``heading_noise`` (rad^2, >= 0)."""
    if isinstance(scale, bool) or int(scale) != scale or scale < 1:
        raise ValueError(f"--particle-scale must be an integer >= 1, got {scale!r}")
    base = SLAMParams.paper()
    extra = {}
    if heading_noise is not None:
        if not (math.isfinite(heading_noise) and heading_noise >= 0.0):
            raise ValueError(f"--heading-noise must be a finite variance >= 0 (rad^2), "
                             f"got {heading_noise!r}")
        extra["var_dtheta"] = float(heading_noise)
    return SLAMParams.paper(n_particles=base.n_particles * int(scale),
                            m_min=base.m_min * int(scale), m_max=base.m_max * int(scale),
                            **extra)


def world_config(params: SLAMParams) -> WorldConfig:
    """The simulator's configuration for ``params``: the paper noise, with the filters'
    rotational odometry noise (the one the paper leaves open)."""
    return WorldConfig(odometry=OdometryParams(var_dtheta=params.var_dtheta))


#: Processes whose filter kernels :func:`warm_up` has compiled (or loaded from the cache).
_WARM_PIDS: set[int] = set()


def warm_up(params: SLAMParams) -> None:
    """Compile every filter's kernels (or load them from numba's cache) before anything is
    timed: one short untimed run of each filter, once per process (worker processes of the
    task runner included). Its own seeds; the timed runs' values do not depend on it."""
    if os.getpid() in _WARM_PIDS:
        return
    log = record_tour("case1", "paper", seed=0, steps=30,
                      env_kwargs={"world_config": world_config(params)})
    for name in FILTERS:
        rng = np.random.default_rng(0)
        filt = make_filter(name, params, rng=rng, initial_pose=log.initial_pose())
        run_filter_on_log(filt, log, rng=rng)
    _WARM_PIDS.add(os.getpid())


def run_one(i: int, args: argparse.Namespace, params: SLAMParams) -> tuple[Any, dict]:
    """Record run ``i`` and run every filter on it: (log, {filter: (RunResult, operation
    counts)}). The filter of index k in :data:`ALL` gets ``default_rng([seed, i, k])``;
    ACSLAM runs before the ``_equal`` variants, which take its mean population. The
    kernels are compiled first (:func:`warm_up`), so that no run's runtime includes it."""
    warm_up(params)
    log = record_tour("case1", "paper", seed=args.seed + i, steps=args.steps,
                      env_kwargs={"world_config": world_config(params)})
    results: dict[str, tuple[RunResult, dict[str, int]]] = {}
    for k, name in enumerate(ALL):
        base = name.split("_")[0]
        if name.endswith("_equal"):
            m = max(1, int(round(float(results["acslam"][0].n_particles.mean()))))
            p = replace(params, n_particles=m)
        elif name == "acslam_fixed":
            p = replace(params, m_min=params.n_particles, m_max=params.n_particles)
        else:
            p = params
        rng = np.random.default_rng([args.seed, i, k])
        filt = make_filter(base, p, rng=rng, initial_pose=log.initial_pose())
        results[name] = (run_filter_on_log(filt, log, rng=rng), filt.operation_counts)
    return log, results


def run_task(i: int, args: argparse.Namespace, params: SLAMParams,
             example: bool = False) -> dict[str, Any]:
    """Run ``i`` as one task of the runner (:func:`run_one`, then the per-run records):
    ``records`` per filter, the population and x / y error (cm) per step of the paper's
    four filters, laps and collisions, and with ``example`` the log and results that
    Fig. 12 draws. Seeded from ``args.seed`` and ``i`` alone, so any backend gives the same
    values."""
    log, results = run_one(i, args, params)
    recs = {}
    for name, (res, ops) in results.items():
        rec = run_record(log, res, ops)
        rec["run"] = i
        rec["env_seed"] = args.seed + i
        recs[name] = rec
    for ref_name in ("fastslam2", "fastslam2_equal"):
        for rec in recs.values():
            rec[f"runtime_ratio_to_{ref_name}"] = rec["runtime_s"] / recs[ref_name]["runtime_s"]
    return {
        "records": recs,
        "population": {n: results[n][0].n_particles for n in FILTERS},
        "xy_error_cm": {n: PX_PER_M * (results[n][0].best[:, :2] - log.true_poses[:, :2])
                        for n in FILTERS},
        "laps": log.metadata["laps_completed"], "collisions": log.metadata["collisions"],
        "true_landmarks": int(len(log.true_landmarks)),
        "example": (log, {n: results[n][0] for n in FILTERS}) if example else None,
    }


def run_record(log: Any, res: RunResult, ops: dict[str, int]) -> dict[str, Any]:
    err = np.hypot(*(res.best[:, :2] - log.true_poses[:, :2]).T)
    steps = max(log.n_steps, 1)
    return {
        "runtime_s": res.runtime_s,
        "cpu_s": res.cpu_s,
        "ms_per_step": 1e3 * res.runtime_s / steps,
        "mean_position_error_m": float(err.mean()),
        "mean_position_error_px": float(PX_PER_M * err.mean()),
        "max_position_error_m": float(err.max()),
        "final_position_error_m": float(err[-1]),
        "rmse_m": res.rmse(log.true_poses),
        "mean_particles": float(res.n_particles.mean()),
        "final_landmarks": int(len(res.landmarks)),
        "operations": dict(ops),
        **{f"{op}_per_step": ops[op] / steps for op in OPS},
    }


# ---------------------------------------------------------------------- pictures
def _plt():
    return pyplot()


def plot_population(pop: dict[str, np.ndarray], path: Path, m_max: int = 20) -> None:
    """Fig. 11: population per step (ACSLAM: each run thin, the mean thick)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3.8))
    steps = np.arange(1, pop["acslam"].shape[1] + 1)
    for row in pop["acslam"]:
        ax.plot(steps, row, color="tab:red", alpha=0.15, lw=0.7)
    ax.plot(steps, pop["acslam"].mean(axis=0), color="tab:red", lw=1.6,
            label=f"ACSLAM, mean over {pop['acslam'].shape[0]} runs "
                  f"(overall {pop['acslam'].mean():.2f})")
    ax.plot(steps, pop["fastslam2"].mean(axis=0), color="k", ls="--", lw=1,
            label="FastSLAM 1.0 / 2.0, CESLAM (fixed)")
    ax.set_xlabel("step (0.1 s)")
    ax.set_ylabel("particles")
    ax.set_ylim(0, 1.1 * m_max)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("Fig. 11: dynamic number of particles (Case I)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_xy_error(err: dict[str, np.ndarray], path: Path) -> None:
    """Figs. 13-14: mean (m) and variance (v) over runs of the x and y error per step."""
    plt = _plt()
    fig, axes = plt.subplots(2, len(FILTERS), figsize=(4.2 * len(FILTERS), 6.4), sharex=True,
                             squeeze=False)
    for col, name in enumerate(FILTERS):
        e = err[name]  # (runs, T + 1, 2) in cm
        steps = np.arange(e.shape[1])
        for row, (axis, fig_no) in enumerate((("x", 13), ("y", 14))):
            ax = axes[row, col]
            ax.plot(steps, e[:, :, row].mean(axis=0), color="tab:blue", lw=1.2, label="mean m (cm)")
            ax.plot(steps, e[:, :, row].var(axis=0), color="k", lw=0.9,
                    label="variance v (cm$^2$)")
            ax.axhline(0, color="grey", lw=0.6)
            ax.grid(alpha=0.3)
            ax.set_title(f"Fig. {fig_no}: {axis} error, {LABELS[name]}", fontsize=9)
            if row == 1:
                ax.set_xlabel("step (0.1 s)")
            if col == 0:
                ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Best-particle error per step over {err['acslam'].shape[0]} runs")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_trajectories(log: Any, results: dict[str, RunResult], path: Path) -> None:
    """Fig. 12: best-particle path (grey) against the truth (pink), landmarks."""
    plt = _plt()
    fig, axes = plt.subplots(1, len(FILTERS), figsize=(4.3 * len(FILTERS), 4.6), squeeze=False)
    truth = log.true_poses
    lms = log.true_landmarks
    size = 5.0
    for ax, name in zip(axes[0], FILTERS, strict=True):
        res = results[name]
        ax.plot([0, size, size, 0, 0], [0, 0, size, size, 0], color="k", lw=1.2)
        ax.scatter(*lms.T, s=60, c="saddlebrown", edgecolors="k", label="true landmarks")
        if len(res.landmarks):
            ax.scatter(*res.landmarks.T, s=110, facecolors="none", edgecolors="red",
                       label=f"estimated ({len(res.landmarks)})")
        ax.plot(*truth[:, :2].T, color="hotpink", lw=1.4, label="true path")
        ax.plot(*res.best[:, :2].T, color="grey", lw=1.0, label="best particle")
        err = 100 * np.hypot(*(res.best[:, :2] - truth[:, :2]).T).mean()
        ax.set_title(f"{LABELS[name]}: mean error {err:.2f} cm", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlim(-0.1, size + 0.1)
        ax.set_ylim(-0.1, size + 0.1)
        ax.legend(loc="center", fontsize=7)
    fig.suptitle("Fig. 12: estimated against true trajectory and landmarks (run 0)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---------------------------------------------------------------------- report
def _order(names: list[str]) -> str:
    return " < ".join(LABELS[n] for n in names)


def markdown(report: dict[str, Any]) -> str:
    m = report["machine"]
    st = report["settings"]
    lines = [
        "# Table 1 (Case I) reproduction",
        "",
        f"Command: `{report['command']}`",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}.",
        "",
        f"Settings: `case1` map, paper noise, {st['runs']} runs of {st['steps']} steps "
        f"(0.1 s) driving the closed tour, the four filters on each run's one recorded log, "
        f"unknown correspondence, {st['n_particles']} particles (fixed filters), ACSLAM M in "
        f"[{st['m_min']}, {st['m_max']}].",
        "",
        "Mean [95 % CI] over the runs; runtime = the filter's own step time per run.",
        "",
        "| filter | paper runtime (s) | runtime (s) | ms / step | paper error (px) "
        "| error (px = cm) | particles | landmarks (true "
        f"{report['true_landmarks']}) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in FILTERS:
        s = report["filters"][name]
        lines.append(
            f"| {LABELS[name]} | {PAPER_TABLE1[name]['runtime_s']:.2f} | "
            f"{fmt_ci(s['runtime_s'], 2)} | {fmt_ci(s['ms_per_step'], 2)} | "
            f"{PAPER_TABLE1[name]['error_px']:.2f} | {fmt_ci(s['mean_position_error_px'], 2)} | "
            f"{fmt(s['mean_particles']['mean'], 2)} | {fmt(s['final_landmarks']['mean'], 1)} |"
        )
    lines += [
        "",
        "## At equal mean population, and ACSLAM without Eq. 14-16",
        "",
        "The fixed-size filters again with ACSLAM's measured mean population of each run "
        "(rounded), and ACSLAM with its population fixed at "
        f"{st['n_particles']} (Eq. 14-16 off).",
        "",
        "| filter | runtime (s) | ms / step | error (px = cm) | particles |",
        "|---|---|---|---|---|",
    ]
    for name in VARIANTS:
        s = report["filters"][name]
        lines.append(
            f"| {LABELS[name]} | {fmt_ci(s['runtime_s'], 3)} | {fmt_ci(s['ms_per_step'], 3)} "
            f"| {fmt_ci(s['mean_position_error_px'], 2)} | {fmt(s['mean_particles']['mean'], 2)} |"
        )
    lines += [
        "",
        "## Runtime ratios and operation counts",
        "",
        "Runtime of each filter over FastSLAM 2.0's on the same run (16 particles, and at "
        "ACSLAM's mean population), mean [95 % CI] over the runs; operations per step: "
        "(particle, landmark) pairs on which Eq. 4-7 were evaluated, gate tests, "
        "particle-steps.",
        "",
        "| filter | / FastSLAM 2.0 | / FastSLAM 2.0 at ACSLAM's M | Eq. 4-7 pairs / step "
        "| gate tests / step | particle-steps / step |",
        "|---|---|---|---|---|---|",
    ]
    for name in ALL:
        s = report["filters"][name]
        lines.append(
            f"| {LABELS[name]} | {fmt_ci(s['runtime_ratio_to_fastslam2'], 3)} | "
            f"{fmt_ci(s['runtime_ratio_to_fastslam2_equal'], 3)} | "
            f"{fmt(s['pair_evaluations_per_step']['mean'], 1)} | "
            f"{fmt(s['gate_tests_per_step']['mean'], 1)} | "
            f"{fmt(s['particle_steps_per_step']['mean'], 1)} |"
        )
    c = report["comparison"]
    lines += [
        "",
        "## Against the paper",
        "",
        "Runtime relative to FastSLAM 2.0 (what carries over to another machine):",
        "",
        "| filter | paper | here |",
        "|---|---|---|",
    ]
    for name in FILTERS:
        lines.append(f"| {LABELS[name]} | {c['paper_runtime_ratio'][name]:.2f} | "
                     f"{c['runtime_ratio'][name]:.2f} |")
    lines += [
        "",
        f"* Error ordering (best first): paper {_order(c['paper_error_order'])}; "
        f"here {_order(c['error_order'])}"
        f" ({'same' if c['error_order'] == c['paper_error_order'] else 'different'}).",
        f"* Runtime ordering (fastest first): paper "
        f"{_order(c['paper_runtime_order'])}; here {_order(c['runtime_order'])}.",
        f"* ACSLAM has the lowest error: {'yes' if c['acslam_lowest_error'] else 'no'}; "
        f"ACSLAM / FastSLAM 2.0 runtime {c['runtime_ratio']['acslam']:.2f} (paper "
        f"{c['paper_runtime_ratio']['acslam']:.2f}).",
        "* The absolute figures do not compare: the paper's runtimes are on the authors' PC "
        "(language and trajectory length not given) and its map and tour are rebuilt from "
        "the text. Our filters are compiled numba kernels whose cost follows the operations "
        "counted above.",
        "",
        "Files: `table1.json`, `table1_population.png` (Fig. 11), `table1_xy_error.png` "
        "(Figs. 13-14), `table1_trajectories.png` (Fig. 12).",
        "",
    ]
    return "\n".join(lines)


def compare(summary: dict[str, dict[str, Any]]) -> dict[str, Any]:
    rt = {n: summary[n]["runtime_s"]["mean"] for n in FILTERS}
    er = {n: summary[n]["mean_position_error_px"]["mean"] for n in FILTERS}
    p_rt = {n: PAPER_TABLE1[n]["runtime_s"] for n in FILTERS}
    p_er = {n: PAPER_TABLE1[n]["error_px"] for n in FILTERS}
    return {
        "runtime_ratio": {n: rt[n] / rt["fastslam2"] for n in FILTERS},
        "runtime_ratio_per_run": {n: summary[n]["runtime_ratio_to_fastslam2"] for n in summary},
        "runtime_ratio_to_equal_population_per_run": {
            n: summary[n]["runtime_ratio_to_fastslam2_equal"] for n in summary},
        "paper_runtime_ratio": {n: p_rt[n] / p_rt["fastslam2"] for n in FILTERS},
        "error_ratio": {n: er[n] / er["fastslam2"] for n in FILTERS},
        "paper_error_ratio": {n: p_er[n] / p_er["fastslam2"] for n in FILTERS},
        "error_order": sorted(FILTERS, key=er.get),
        "paper_error_order": sorted(FILTERS, key=p_er.get),
        "runtime_order": sorted(FILTERS, key=rt.get),
        "paper_runtime_order": sorted(FILTERS, key=p_rt.get),
        "acslam_lowest_error": bool(min(er, key=er.get) == "acslam"),
    }


def load_against(args: argparse.Namespace) -> dict[str, Any]:
    """The table1.json of ``--against``, checked before anything runs: a ValueError naming
    the file unless it is a table1 report of the same steps, heading noise and particle
    scale with runs on at least two of this run's env seeds."""
    path = args.against
    try:
        other = json.loads(Path(path).read_text())
        theirs = other["settings"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"--against {path}: not a table1.json report ({exc})") from exc
    params = table1_params(args.particle_scale, args.heading_noise)
    mine = {"steps": args.steps, "heading_noise_rad2": params.var_dtheta,
            "particle_scale": args.particle_scale}
    for key, value in mine.items():
        if theirs.get(key) != value:
            raise ValueError(f"--against {path}: its {key} is {theirs.get(key)!r}, this "
                             f"run's {value!r}; compare runs of the same settings")
    seeds = set(range(args.seed, args.seed + args.runs))
    for n in FILTERS:
        runs = other.get("filters", {}).get(n, {}).get("runs", [])
        if len(seeds & {r.get("env_seed") for r in runs}) < 2:
            raise ValueError(f"--against {path}: fewer than 2 runs of {n} on this run's env "
                             f"seeds {args.seed}..{args.seed + args.runs - 1}")
    return other


def against(report: dict[str, Any], other: dict[str, Any], path: str) -> dict[str, Any]:
    """This run's filters against those of ``other`` (:func:`load_against`), run by run on
    the same env seeds: :func:`acslam_gym.stats.paired_change` of the mean position error
    (px) and of the final landmark count."""
    out: dict[str, Any] = {"against": path, "against_command": other.get("command"),
                           "filters": {}}
    for n in FILTERS:
        old = {r["env_seed"]: r for r in other.get("filters", {}).get(n, {}).get("runs", [])}
        new = {r["env_seed"]: r for r in report["filters"][n]["runs"]}
        seeds = sorted(set(old) & set(new))
        out["filters"][n] = {
            "env_seeds": seeds,
            "error_px_new": [new[s]["mean_position_error_px"] for s in seeds],
            "error_px_old": [old[s]["mean_position_error_px"] for s in seeds],
            "error_px": paired_change([new[s]["mean_position_error_px"] for s in seeds],
                                      [old[s]["mean_position_error_px"] for s in seeds]),
            "final_landmarks": paired_change([new[s]["final_landmarks"] for s in seeds],
                                             [old[s]["final_landmarks"] for s in seeds]),
        }
    return out


def against_markdown(cmp: dict[str, Any]) -> str:
    lines = [f"Paired per-run comparison against `{cmp['against_command']}` (same env seeds; "
             "this run minus that one; 95 % t interval; detectable: the smallest difference "
             "found with 80 % power).", "",
             "| filter | runs | error this (px) | error that (px) | difference (px) | "
             "detectable (px) | verdict | landmarks difference |",
             "|---|---|---|---|---|---|---|---|"]
    for n, c in cmp["filters"].items():
        e, lm = c["error_px"], c["final_landmarks"]
        lines.append(
            f"| {LABELS[n]} | {e['n']} | {np.mean(c['error_px_new']):.2f} | "
            f"{np.mean(c['error_px_old']):.2f} | {e['mean']:+.2f} [{e['ci95_low']:+.2f}, "
            f"{e['ci95_high']:+.2f}] | {e['detectable']:.2f} | {e['verdict']} | "
            f"{lm['mean']:+.2f} [{fmt(lm['ci95_low'], 2)}, {fmt(lm['ci95_high'], 2)}] |")
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Run every run; write the files; return the report."""
    if args.runs < 1:
        raise ValueError(f"--seeds must be >= 1, got {args.runs}")
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    params = table1_params(args.particle_scale, args.heading_noise)
    backend, workers, options = resolve_backend(args, 1)
    out = out_dir(args.out)
    writer = RunWriter(out)
    tasks = [(run_task, {"i": i, "args": args, "params": params, "example": i == 0})
             for i in range(args.runs)]
    done: dict[int, dict[str, Any]] = {}
    interrupted = None
    with tqdm(total=args.runs, desc="table 1", unit="run", mininterval=1.0) as bar:

        def on_result(i: int, res: dict[str, Any]) -> None:
            done[i] = res
            recs = res["records"]
            writer.add(f"run{i}", {"run": i, "env_seed": args.seed + i, "filters": recs})
            bar.update(1)
            bar.set_postfix(acslam_px=f"{recs['acslam']['mean_position_error_px']:.2f}",
                            fs2_px=f"{recs['fastslam2']['mean_position_error_px']:.2f}",
                            refresh=False)

        try:
            run_tasks(tasks, workers=workers, backend=backend, options=options,
                      on_result=on_result)
        except TasksInterrupted as exc:  # summarise the runs that finished, then stop
            interrupted = str(exc.args[0]) if exc.args else "SIGINT"
    order = sorted(done)  # task order, whatever order the runs finished in
    if not order:
        write_json(out / "table1.json", {
            "command": command_line(), "machine": machine_info(), "complete": False,
            "interrupted": interrupted, "runs_finished": 0})
        raise KeyboardInterrupt(interrupted)
    runs = {n: [done[i]["records"][n] for i in order] for n in ALL}
    pop = {n: np.stack([done[i]["population"][n] for i in order]) for n in FILTERS}
    err = {n: np.stack([done[i]["xy_error_cm"][n] for i in order]) for n in FILTERS}
    laps = [done[i]["laps"] for i in order]
    collisions = [done[i]["collisions"] for i in order]
    example = done[0]["example"] if 0 in done else None  # Fig. 12 draws run 0
    summary = {n: {k: mean_ci([r[k] for r in runs[n]], 0.0) for k in METRICS} for n in ALL}
    report: dict[str, Any] = {
        "command": command_line(),
        "machine": machine_info(),
        "complete": interrupted is None,
        "interrupted": interrupted,
        "runs_finished": len(laps),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "settings": {
            "map": "case1", "noise": "paper", "runs": args.runs, "steps": args.steps,
            "backend": getattr(args, "backend", "local"), "workers": workers,
            "seed": args.seed, "particle_scale": args.particle_scale,
            "heading_noise_rad2": params.var_dtheta, "dt_s": 0.1,
            "correspondence": "unknown (maximum likelihood)",
            "n_particles": params.n_particles, "m_min": params.m_min, "m_max": params.m_max,
            "params": {k: getattr(params, k) for k in params.__dataclass_fields__},
            "laps_completed": laps, "collisions": collisions,
        },
        "true_landmarks": done[order[0]]["true_landmarks"],
        "paper": PAPER_TABLE1,
        "filters": {n: {**summary[n], "runs": runs[n]} for n in ALL},
    }
    report["comparison"] = compare(summary)
    if getattr(args, "against", None):
        report["against"] = against(report, load_against(args), args.against)
        write_json(out / "against.json", report["against"])
        (out / "against.md").write_text(against_markdown(report["against"]))
    write_json(out / "table1.json", report)
    (out / "table1.md").write_text(markdown(report))
    plot_population(pop, out / "table1_population.png", params.m_max)
    plot_xy_error(err, out / "table1_xy_error.png")
    if example is not None:
        plot_trajectories(*example, out / "table1_trajectories.png")
    if interrupted:
        raise KeyboardInterrupt(interrupted)
    return report


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("reproduce_table1", argv)
    if args.against:
        try:
            load_against(args)
        except ValueError as exc:
            print(f"table1: error: {exc}", file=sys.stderr)
            return 2
    return command("table1", lambda: report_table(args), args.out, plots=True)


def report_table(args: argparse.Namespace) -> int:
    """Run Table 1 and print it."""
    report = run(args)
    print()
    print(f"{'filter':<13} {'paper s':>8} {'s':>8} {'ratio':>6} {'paper px':>9} {'px':>7} "
          f"{'M':>6} {'lms':>5}")
    c = report["comparison"]
    for n in FILTERS:
        s = report["filters"][n]
        print(f"{LABELS[n]:<13} {PAPER_TABLE1[n]['runtime_s']:>8.2f} "
              f"{s['runtime_s']['mean']:>8.3f} {c['runtime_ratio'][n]:>6.2f} "
              f"{PAPER_TABLE1[n]['error_px']:>9.2f} {s['mean_position_error_px']['mean']:>7.2f} "
              f"{s['mean_particles']['mean']:>6.2f} {s['final_landmarks']['mean']:>5.1f}")
    for name, target in RUNTIME_RATIO_TARGETS.items():
        r = report["filters"][name]["runtime_ratio_to_fastslam2"]
        print(f"target: {LABELS[name]} / FastSLAM 2.0 runtime {r['mean']:.3f} "
              f"[{fmt(r['ci95_low'], 3)}, {fmt(r['ci95_high'], 3)}] <= {target:.2f}: "
              f"{'met' if r['mean'] <= target else 'not met'}")
        per_run = [a["cpu_s"] / b["cpu_s"] for a, b in zip(
            report["filters"][name]["runs"], report["filters"]["fastslam2"]["runs"],
            strict=True)]
        print(f"        the same in CPU time: {fmt_ci(mean_ci(per_run, 0.0), 3)}")
    for n, c in report.get("against", {}).get("filters", {}).items():
        e = c["error_px"]
        print(f"against {args.against}: {LABELS[n]} error {e['mean']:+.2f} px "
              f"[{e['ci95_low']:+.2f}, {e['ci95_high']:+.2f}] over {e['n']} paired runs "
              f"(detectable {e['detectable']:.2f} px): {e['verdict']}")
    print(f"\nwritten to {Path(args.out).resolve()}: table1.json, table1.md, "
          "table1_population.png, table1_xy_error.png, table1_trajectories.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
