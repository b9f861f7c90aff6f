"""Per-step cost of the four SLAM filters (FastSLAM 1.0 / 2.0, CESLAM, ACSLAM).

Scenarios (unknown correspondence, default :class:`SLAMParams` except ``--particles``):

* ``room``: the paper's 5 m x 5 m room, landmarks scattered at a density that puts about 6 of
  them inside the 1.10 m / 180-degree LRF; the robot drives loops and every filter builds its
  map online (the map ends at about 80 landmarks). This is ``ms_per_step``.
* ``local``: the robot turns on a tight circle (radius 0.3 m) and the pre-populated map
  holds only the landmarks it can see from there (about 14, ~6 in range each step): the
  cost of a step without any map-size effect.
* map sizes 100, 1000, 10000: pre-populated maps (the true landmarks, small covariance) at
  the same density, so the same number is in range; the robot circles in the middle. This
  is ``ms_per_step_by_map_size``.

* ``reference``: the compiled FastSLAM 2.0 and FastSLAM 1.0 (known correspondence) against
  the per-particle matrix-form reference filters of :mod:`acslam_gym.slam.reference` on the
  same inputs (the ``local`` case, ``--particles``, ``--reference-steps``), interleaved so
  both see the same machine load, and the speed-up; the same for unknown correspondence.
  The headline is **blocks**: the reference runs ``--reference-block`` steps (20), then the
  compiled filter the same steps (one ``step()`` call each from Python, the way an env or a
  script drives it), block after block. Also timed, each against the same reference time:
  the compiled filter stepped in a loop of its own, and the whole log (the same steps,
  inputs and draws in one ``filter_log`` call, the way ``run_filter_on_log`` and Table 1
  run it). Every one of these ends on the same particles bit for bit. **Per-step
  alternation** (one reference step, then the same compiled step) is the cold-cache figure:
  each compiled step then starts ~10 ms after its last one, and on this shared VM a step
  that has not run for milliseconds finds its code, data and branch history evicted and
  costs 4-7 times a warm one. ``--gap-curve`` measures that: the compiled step's time
  against an idle gap (a busy-spin) of 0 to 16 ms between two steps. A block's first
  compiled step is such a cold step and is counted; with 20 steps a block it adds at most
  ~15-20 % to the block's mean. Every speed-up is printed against the 150x target.
* ``compile`` (``--compile-times``): the cold start (numba compiles the kernels on first
  use and writes its cache) and the warm start (a later process loads them from the cache),
  each in a fresh process: import of ``acslam_gym.slam`` plus the first step of every
  filter.

Operation counts per step (Eq. 4-7 pair evaluations, gate tests, particle-steps) are
reported beside the times.

Every timing is the mean wall time per step of one run, the best of ``--repeats`` runs
(the machine may be shared); CPU time per step is reported too. Peak memory is measured by
``tracemalloc`` in a separate short run at the largest map size.

Usage: ``acslam bench-slam --out runs/bench [--particles 20] [--steps 300] [--gap-curve]``
(writes ``bench_slam.json`` to ``--out``, after each filter).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from acslam_gym.scripts import _parsers  # noqa: E402
from acslam_gym.scripts._common import command_line, machine_info, write_json  # noqa: E402
from acslam_gym.scripts._run import command  # noqa: E402

from acslam_gym.angles import wrap_angle  # noqa: E402
from acslam_gym.slam import SLAMLog, SLAMParams, make_filter, run_filter_on_log  # noqa: E402
from acslam_gym.slam.reference import ReferenceFilter, compose  # noqa: E402

NAMES = ("fastslam1", "fastslam2", "ceslam", "acslam")
MAX_RANGE = 1.10
HALF_FOV = np.pi / 2
IN_RANGE = 6.0
# Landmarks per m^2 for IN_RANGE in the half disc (x1.2: spacing and the keep-out path thin it).
DENSITY = 1.2 * IN_RANGE / (0.5 * np.pi * MAX_RANGE**2)
ODO_VAR = np.array([1e-5, 1e-5, 1.2e-5])
RANGE_VAR, BEARING_VAR = 1e-5, np.radians(0.5) ** 2




def small_op_us() -> float:
    """Cost (us) of one numpy multiply of two 20-element arrays: a per-call overhead gauge.
    A filter step is a few hundred such calls, so this shows how loaded the machine was."""
    a, b = np.random.default_rng(0).random((2, 20))
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(20000):
            a * b
        best = min(best, (time.perf_counter() - t0) / 20000)
    return 1e6 * best




def scatter(n: int, side: float, rng: np.random.Generator, keep_out=None) -> np.ndarray:
    """n landmarks uniformly in a side x side square centred on the origin, at least 0.25 m
    apart (rejection on a grid) and away from the ``keep_out(points)`` mask."""
    pts = rng.uniform(-side / 2, side / 2, (3 * n, 2))
    if keep_out is not None:
        pts = pts[~keep_out(pts)]
    cell = 0.25
    taken: dict[tuple[int, int], np.ndarray] = {}
    out = []
    for p in pts:
        i, j = int(np.floor(p[0] / cell)), int(np.floor(p[1] / cell))
        near = [taken.get((i + a, j + b)) for a in (-1, 0, 1) for b in (-1, 0, 1)]
        if all(q is None or np.hypot(*(p - q)) >= cell for q in near):
            taken[(i, j)] = p
            out.append(p)
            if len(out) == n:
                break
    return np.array(out)


def circle_run(steps: int, radius: float, step_len: float = 0.05):
    """True poses and noise-free increments of a counter-clockwise circle about the origin."""
    dth = step_len / radius
    inc = np.array([radius * np.sin(dth), radius * (1 - np.cos(dth)), dth])
    pose = np.array([radius, 0.0, np.pi / 2])
    poses = [pose]
    for _ in range(steps):
        pose = compose(pose[None], inc)[0]
        poses.append(pose)
    return np.array(poses), np.tile(inc, (steps, 1))


def observations(poses: np.ndarray, landmarks: np.ndarray, rng: np.random.Generator):
    """Noisy (ranges, bearings, landmark ids) of the landmarks in range and FOV, per pose."""
    out = []
    for pose in poses:
        d = landmarks - pose[:2]
        near = np.flatnonzero((np.abs(d[:, 0]) <= MAX_RANGE) & (np.abs(d[:, 1]) <= MAX_RANGE))
        d = d[near]
        r = np.hypot(d[:, 0], d[:, 1])
        b = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - pose[2])
        seen = (r <= MAX_RANGE) & (np.abs(b) <= HALF_FOV) & (r > 0.05)
        r = r[seen] + rng.normal(0, np.sqrt(RANGE_VAR), int(seen.sum()))
        b = np.asarray(b)[seen] + rng.normal(0, np.sqrt(BEARING_VAR), int(seen.sum()))
        out.append((np.abs(r), wrap_angle(b).reshape(-1), near[seen]))
    return out


def make_case(n_landmarks: int | None, steps: int, seed: int):
    """(landmarks to preload or None, start pose, odometry (T, 3), observations)."""
    rng = np.random.default_rng(seed)
    radius = 1.5
    poses, inc = circle_run(steps, radius)

    def on_path(p):
        return np.abs(np.hypot(p[:, 0], p[:, 1]) - radius) < 0.15

    if n_landmarks is None:  # the room: built online
        landmarks = scatter(int(DENSITY * 25), 5.0, rng, on_path)
        preload = None
    elif n_landmarks == 0:  # local: a tight circle, only the landmarks around it exist
        radius = 0.3
        poses, inc = circle_run(steps, radius, step_len=0.03)
        disc = scatter(int(DENSITY * 16), 4.0, rng, on_path)
        landmarks = disc[np.hypot(disc[:, 0], disc[:, 1]) < radius + MAX_RANGE]
        preload = landmarks
    else:
        side = float(np.sqrt(n_landmarks / DENSITY))
        landmarks = scatter(n_landmarks, side, rng, on_path)
        preload = landmarks
    odo = inc + rng.normal(0, np.sqrt(ODO_VAR), inc.shape)
    return preload, poses[0], odo, observations(poses[1:], landmarks, rng), len(landmarks)


def time_filter(name: str, case, particles: int, seed: int, steps: int | None = None):
    """Mean wall and CPU seconds per step of one run, and the mean number of observations."""
    preload, start, odo, obs, _ = case
    f = make_filter(name, SLAMParams(n_particles=particles), rng=np.random.default_rng(seed))
    f.reset(start)
    if preload is not None:
        f.preload_map(preload)
    n = len(odo) if steps is None else min(steps, len(odo))
    wall = cpu = 0.0
    for t in range(n):
        r, b, _ = obs[t]
        w0, c0 = time.perf_counter(), time.process_time()
        f.step(odo[t], r, b)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
    return wall / n, cpu / n, float(np.mean([len(o[0]) for o in obs[:n]])), f


def per_step_counts(f, n_steps: int) -> dict[str, float]:
    """The filter's operation counts divided by the steps it ran."""
    return {k: v / n_steps for k, v in f.operation_counts.items()}


def _preloaded(name: str, params: SLAMParams, seed: int, start, preload, known: bool):
    """The compiled filter of a case, seeded, with the case's map preloaded."""
    f = make_filter(name, params, rng=np.random.default_rng(seed), initial_pose=start)
    if preload is not None:
        f.preload_map(preload, ids=np.arange(preload.shape[0]) if known else None)
    return f


def time_whole_log(name: str, params: SLAMParams, seed: int, case, n: int, known: bool):
    """The compiled filter over the first ``n`` steps of the case in ONE call
    (:meth:`~acslam_gym.slam.filters.SLAMFilter.filter_log`: the same kernels and draws as
    stepping it, with no per-step Python): (wall s, CPU s) per step and the filter."""
    preload, start, odo, obs, _ = case
    f = _preloaded(name, params, seed, start, preload, known)
    offsets = np.concatenate([[0], np.cumsum([len(o[0]) for o in obs[:n]])])
    flat = [np.concatenate([o[k] for o in obs[:n]]) for k in range(3)]
    best, mean = np.empty((n + 1, 3)), np.empty((n + 1, 3))
    n_particles, ess = np.empty(n, dtype=np.int64), np.empty(n)
    w0, c0 = time.perf_counter(), time.process_time()
    f.filter_log(odo[:n], offsets, flat[0], flat[1], flat[2].astype(np.int64) if known else None,
                 best, mean, n_particles, ess)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return wall / n, cpu / n, f


#: Runs of the compiled filter alone and over the whole log per comparison (median kept).
SHORT_RUNS = 5
#: Steps per block of the interleaved comparison: the reference runs a block of steps, then
#: the compiled filter runs the same steps (one ``step()`` call each), block after block.
#: Only the first compiled step of a block starts on caches evicted while the reference ran
#: (see :func:`gap_curve`: 4-7 times a warm step after a gap of 4 ms or more); with 20
#: steps a block it adds ~15 % to the block's mean, and the two halves of a block still
#: run within a fraction of a second of each other, under the same load.
REFERENCE_BLOCK = 20
#: The idle gaps (ms) of :func:`gap_curve`.
GAP_CURVE_MS = (0.0, 0.3, 1.0, 2.0, 4.0, 8.0, 16.0)


def _reference_pair(name: str, case, params: SLAMParams, seed: int, known: bool):
    """The compiled filter and the per-particle reference of a case, the same seed and map."""
    preload, start, _, _, _ = case
    fast = _preloaded(name, params, seed, start, preload, known)
    slow = ReferenceFilter(name, params, np.random.default_rng(seed), start)
    if preload is not None:
        slow.preload_map(preload)
        if known:
            slow.slot_of_id = {int(i): int(i) for i in range(preload.shape[0])}
    return fast, slow


def _pose_gap(fast, slow) -> float:
    return float(np.abs(fast.poses - np.array([q.pose for q in slow.particles])).max())


def time_against_reference(name: str, case, particles: int, seed: int, steps: int,
                           known: bool, block: int = REFERENCE_BLOCK) -> dict:
    """The compiled filter and the per-particle reference on the same inputs, interleaved
    (so both see the same machine load), wall seconds per step of each, timed

    * in blocks (the headline): the reference runs ``block`` steps, then the compiled
      filter the same ``block`` steps, one ``step()`` call each, and so on over the log;
      the compiled steps run one after the other, as a script or an env steps a filter.
      Per block the mean step time of each (the compiled one includes the block's first,
      cold step); the speed-up is the median over the blocks of their ratio, the times
      the medians over the blocks (one preemption spoils one block, not the figure);
    * in per-step alternation (the cold-cache figure): one reference step, then the same
      step of the compiled filter. Each compiled step then follows ~10 ms of other code,
      which on this VM leaves its code and data cold (:func:`gap_curve`): it is the cost of
      a step run once every 10 ms, not of a filter stepped in a loop. Mean over the log.

    Right after, the compiled filter is also timed over the same steps stepped on its own
    (one ``step()`` call per step in a loop) and in one call (:func:`time_whole_log`), each
    the median of :data:`SHORT_RUNS` runs; all four are shown against the reference time of
    the blocks (the per-step alternation against its own). Every run ends on the same
    particles bit for bit."""
    preload, start, odo, obs, _ = case
    params = SLAMParams(n_particles=particles, known_correspondence=known)
    n = min(steps, len(odo))
    # blocks: reference block, then the compiled filter on the same steps
    fast, slow = _reference_pair(name, case, params, seed, known)
    b_fast, b_slow, b_cpu, first, later = [], [], 0.0, [], []
    for t0 in range(0, n, block):
        t1 = min(t0 + block, n)
        w0 = time.perf_counter()
        for t in range(t0, t1):
            r, b, i = obs[t]
            slow.step(odo[t], r, b, i)
        b_slow.append((time.perf_counter() - w0) / (t1 - t0))
        c0, total = time.process_time(), 0.0
        for t in range(t0, t1):
            r, b, i = obs[t]
            w0 = time.perf_counter()
            fast.step(odo[t], r, b, i)
            dt = time.perf_counter() - w0
            total += dt
            (later if t > t0 else first).append(dt)
        b_cpu += time.process_time() - c0
        b_fast.append(total / (t1 - t0))
    block_gap = _pose_gap(fast, slow)
    blocked = fast
    # per-step alternation: one reference step, then the same compiled step
    fast, slow = _reference_pair(name, case, params, seed, known)
    t_fast = t_slow = c_fast = 0.0
    for t in range(n):
        r, b, i = obs[t]
        w0, c0 = time.perf_counter(), time.process_time()
        fast.step(odo[t], r, b, i)
        w1, c1 = time.perf_counter(), time.process_time()
        slow.step(odo[t], r, b, i)
        w2 = time.perf_counter()
        t_fast += w1 - w0
        c_fast += c1 - c0
        t_slow += w2 - w1
    # these runs take milliseconds, so one preemption can double one: the median of a few
    logs = [time_whole_log(name, params, seed, case, n, known) for _ in range(SHORT_RUNS)]
    log_wall = statistics.median(x[0] for x in logs)
    log_cpu = statistics.median(x[1] for x in logs)
    whole = logs[0][2]
    alone_runs = []
    for _ in range(SHORT_RUNS):
        alone = _preloaded(name, params, seed, start, preload, known)
        w0, c0 = time.perf_counter(), time.process_time()
        for t in range(n):
            r, b, i = obs[t]
            alone.step(odo[t], r, b, i)
        alone_runs.append(((time.perf_counter() - w0) / n, (time.process_time() - c0) / n))
    alone_wall = statistics.median(x[0] for x in alone_runs)
    alone_cpu = statistics.median(x[1] for x in alone_runs)
    # per block the two halves ran under the same load; one preemption spoils one block,
    # so the median over the blocks (a block's mean includes its cold first step)
    ref_block = statistics.median(b_slow)
    ratios = [a / c for a, c in zip(b_slow, b_fast, strict=True)]
    return {"block_steps": block, "blocks": len(b_fast),
            "block_compiled_ms_per_step": 1e3 * statistics.median(b_fast),
            "block_compiled_cpu_ms_per_step": 1e3 * b_cpu / n,
            "block_reference_ms_per_step": 1e3 * ref_block,
            "block_speedup": statistics.median(ratios), "block_speedups": ratios,
            "block_first_step_median_ms": 1e3 * statistics.median(first),
            "block_later_steps_median_ms": 1e3 * statistics.median(later) if later else None,
            "compiled_ms_per_step": 1e3 * t_fast / n, "compiled_cpu_ms_per_step": 1e3 * c_fast / n,
            "reference_ms_per_step": 1e3 * t_slow / n, "speedup": t_slow / t_fast,
            "stepped_alone_ms_per_step": 1e3 * alone_wall,
            "stepped_alone_cpu_ms_per_step": 1e3 * alone_cpu,
            "stepped_alone_speedup": ref_block / alone_wall,
            "whole_log_ms_per_step": 1e3 * log_wall, "whole_log_cpu_ms_per_step": 1e3 * log_cpu,
            "whole_log_speedup": ref_block / log_wall,
            "whole_log_equals_stepped": bool(np.array_equal(whole.poses, fast.poses)
                                             and np.array_equal(whole.poses, blocked.poses)),
            "steps": n, "observations_per_step": float(np.mean([len(o[0]) for o in obs[:n]])),
            "max_pose_difference_m": max(_pose_gap(fast, slow), block_gap),
            "ops_per_step": per_step_counts(fast, n)}


def gap_curve(name: str, case, particles: int, seed: int, steps: int,
              gaps_ms=GAP_CURVE_MS) -> dict:
    """The compiled filter's ``step()`` (known correspondence) after an idle gap: per gap g
    (ms), a fresh filter steps the case's first ``steps`` steps with a busy-spin on
    ``perf_counter`` of g between two steps (the process keeps the CPU and runs nothing
    else), and the median and the smallest wall time of a step are kept. The step time
    grows with the gap: that is the cost of starting a step on caches (code, data, branch
    history) that other work on the host has evicted, the difference between the per-step
    alternation and the blocks of :func:`time_against_reference`."""
    preload, start, odo, obs, _ = case
    params = SLAMParams(n_particles=particles, known_correspondence=True)
    n = min(steps, len(odo))
    median, low = [], []
    for g in gaps_ms:
        f = _preloaded(name, params, seed, start, preload, True)
        gap = 1e-3 * g
        times = []
        for t in range(n):
            r, b, i = obs[t]
            w0 = time.perf_counter()
            f.step(odo[t], r, b, i)
            w1 = time.perf_counter()
            times.append(w1 - w0)
            while time.perf_counter() - w1 < gap:
                pass
        median.append(1e3 * statistics.median(times))
        low.append(1e3 * min(times))
    return {"filter": name, "steps": n, "gaps_ms": list(gaps_ms), "median_ms": median,
            "min_ms": low}


_COLD = """
import json, time
t0 = time.perf_counter()
import numpy as np
import numba.core.event as ev
with ev.install_recorder("numba:compile") as rec:
    from acslam_gym.slam import SLAMLog, SLAMParams, make_filter, run_filter_on_log
    t1 = time.perf_counter()
    log = SLAMLog(np.full((2, 3), 0.05), [0, 1], [0.5, 0.6], [0.1, 0.2], [0, 1])
    for known in (False, True):
        for name in ("fastslam1", "fastslam2", "ceslam", "acslam"):
            f = make_filter(name, SLAMParams(known_correspondence=known),
                            rng=np.random.default_rng(0))
            f.step([0.05, 0.0, 0.0], [0.5], [0.1], [0] if known else None)
            run_filter_on_log(f, log)
    t2 = time.perf_counter()
# per kernel: seconds from its compile start to end (inclusive) and without the kernels it
# compiled meanwhile (self)
stack, own = [], {}
for ts, e in rec.buffer:
    key = e.data["dispatcher"].py_func.__qualname__
    if e.status == ev.EventStatus.START:
        stack.append([key, ts, 0.0])
    else:
        k, start, inner = stack.pop()
        total = ts - start
        own.setdefault(k, [0.0, 0.0])
        own[k][0] += total
        own[k][1] += total - inner
        if stack:
            stack[-1][2] += total
print(json.dumps({"import_s": t1 - t0, "first_steps_s": t2 - t1, "kernels": own}))
"""


def warm_up() -> None:
    """Two steps of every filter in both correspondence modes, stepped and in one whole-log
    call, so the timings below never include loading the compiled kernels from numba's
    cache."""
    log = SLAMLog(np.full((2, 3), 0.05), [0, 1], [0.5, 0.6], [0.1, 0.2], [0, 1])
    for known in (False, True):
        for name in NAMES:
            f = make_filter(name, SLAMParams(known_correspondence=known),
                            rng=np.random.default_rng(0))
            f.step([0.05, 0.0, 0.0], [0.5], [0.1], [0] if known else None)
            f.step([0.05, 0.0, 0.0], [0.5], [0.1], [0] if known else None)
            run_filter_on_log(f, log)


def compile_times() -> dict:
    """Seconds for the import and for the first step of every filter (both
    correspondences), in a fresh process with an empty numba cache (cold) and again with
    the cache it left (warm)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold", "warm"):
            w0 = time.perf_counter()
            res = subprocess.run([sys.executable, "-c", _COLD], capture_output=True, text=True,
                                 env=env, check=True)
            total = time.perf_counter() - w0
            doc = json.loads(res.stdout.strip().splitlines()[-1])
            kernels = {k: {"inclusive_s": v[0], "self_s": v[1]}
                       for k, v in sorted(doc["kernels"].items(), key=lambda kv: -kv[1][1])}
            out[label] = {"process_s": total, "import_s": doc["import_s"],
                          "first_steps_s": doc["first_steps_s"], "kernels": kernels}
    return out


#: Targets the figures are printed against: the compiled filters' speed-up over the
#: per-particle reference (known correspondence, ``--particles``), and the growth of the
#: gated filters' step time from the smallest to the largest map.
REFERENCE_SPEEDUP_TARGET = 150.0
GATED_GROWTH_TARGET = 2.0


def target_lines(doc: dict) -> list[str]:
    """Each target figure of the run beside its target (the speed-ups of the repeat with
    the best blocks figure; the per-step alternation's the best of its repeats)."""
    lines = []
    for key in ("fastslam2_known", "fastslam1_known"):
        v = doc["versus_reference"].get(key)
        if not v:
            continue
        for how, field in (
                ("stepped from Python in blocks interleaved with the reference's",
                 "block_speedup"),
                ("stepped from Python in a loop of its own", "stepped_alone_speedup"),
                ("whole log in one call", "whole_log_speedup"),
                ("cold cache: stepped in per-step alternation with the reference, best of "
                 "the repeats", "speedups_of_repeats")):
            x = max(v[field]) if isinstance(v[field], list) else v[field]
            lines.append(f"target: {key} compiled ({how}) vs reference speed-up {x:.0f}x "
                         f">= {REFERENCE_SPEEDUP_TARGET:.0f}x: "
                         f"{'met' if x >= REFERENCE_SPEEDUP_TARGET else 'not met'}")
    for name in ("ceslam", "acslam"):
        e = doc["filters"].get(name)
        if e and len(e["ms_per_step_by_map_size"]) > 1:
            row = list(e["ms_per_step_by_map_size"].values())
            cpu = list(e["cpu_ms_per_step_by_map_size"].values())
            growth, cpu_growth = row[-1] / row[0], cpu[-1] / cpu[0]
            met = max(growth, cpu_growth) <= GATED_GROWTH_TARGET
            lines.append(f"target: {name} step time largest / smallest map {growth:.2f} (CPU "
                         f"{cpu_growth:.2f}) <= {GATED_GROWTH_TARGET:.0f}: "
                         f"{'met' if met else 'not met'}")
    return lines


def best_of(repeats: int, fn):
    runs = [fn() for _ in range(repeats)]
    return min(runs, key=lambda r: r[0])


def peak_memory_mb(name: str, case, particles: int, steps: int) -> float:
    tracemalloc.start()
    time_filter(name, case, particles, 0, steps)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("bench_slam")


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("bench_slam", argv)
    return command("bench-slam", lambda: run(args), args.out)


def run(args: argparse.Namespace) -> int:
    """Time the filters; print the table and write ``bench_slam.json`` to ``--out``."""
    info = machine_info(numpy_small_op_us=small_op_us())
    cmd = command_line()
    print(f"command: {cmd}")
    for key, value in info.items():
        print(f"{key:>12}: {value}")

    room = make_case(None, args.steps, args.seed)
    local = make_case(0, args.steps, args.seed)
    sized = {k: make_case(k, args.steps, args.seed) for k in args.map_sizes}
    results: dict[str, dict] = {}
    out = Path(args.out) / "bench_slam.json"
    versus: dict[str, dict] = {}
    doc = {"command": cmd, "machine": info, "particles": args.particles, "steps": args.steps,
           "repeats": args.repeats, "complete": False, "filters": results,
           "versus_reference": versus, "gap_curve": None, "compile": None}
    if args.compile_times:
        doc["compile"] = compile_times()
        write_json(out, doc)
    warm_up()
    if args.gap_curve:
        doc["gap_curve"] = [gap_curve(name, local, args.particles, args.seed,
                                      args.reference_steps)
                            for name in ("fastslam2", "fastslam1")]
        write_json(out, doc)
    for name in ("fastslam2", "fastslam1"):
        for known in (True, False):
            key = f"{name}_{'known' if known else 'unknown'}"
            runs = [time_against_reference(name, local, args.particles, args.seed,
                                           args.reference_steps, known, args.reference_block)
                    for _ in range(args.repeats)]
            versus[key] = max(runs, key=lambda r: r["block_speedup"])
            versus[key]["block_speedups_of_repeats"] = [r["block_speedup"] for r in runs]
            versus[key]["speedups_of_repeats"] = [r["speedup"] for r in runs]
            write_json(out, doc)
    for name in args.filters:
        entry: dict = {}
        wall, cpu, n_obs, f = best_of(
            args.repeats, lambda name=name: time_filter(name, room, args.particles, args.seed))
        entry.update(ms_per_step=1e3 * wall, cpu_ms_per_step=1e3 * cpu,
                     observations_per_step=n_obs, room_map_size=int(f.landmark_map()[0].shape[0]),
                     final_particles=f.n_particles, room_ops_per_step=per_step_counts(
                         f, args.steps))
        wall, cpu, n_obs, _ = best_of(
            args.repeats, lambda name=name: time_filter(name, local, args.particles, args.seed))
        entry.update(ms_per_step_local=1e3 * wall, cpu_ms_per_step_local=1e3 * cpu,
                     local_map_size=local[4], local_observations_per_step=n_obs)
        by_size, cpu_by_size, obs_by_size, ops_by_size = {}, {}, {}, {}
        for k, case in sized.items():
            # FastSLAM evaluates every landmark: fewer steps at large maps keep it bearable.
            steps = args.steps_large if name.startswith("fastslam") and k >= 1000 else None
            wall, cpu, n_obs, fk = best_of(
                args.repeats, lambda name=name, case=case, steps=steps: time_filter(
                    name, case, args.particles, args.seed, steps))
            by_size[str(k)], cpu_by_size[str(k)], obs_by_size[str(k)] = \
                1e3 * wall, 1e3 * cpu, n_obs
            ops_by_size[str(k)] = per_step_counts(fk, min(steps or args.steps, len(case[2])))
        entry.update(ms_per_step_by_map_size=by_size, cpu_ms_per_step_by_map_size=cpu_by_size,
                     observations_per_step_by_map_size=obs_by_size,
                     ops_per_step_by_map_size=ops_by_size)
        largest = max(sized)
        entry["peak_memory_mb"] = peak_memory_mb(name, sized[largest], args.particles, 20)
        entry["peak_memory_map_size"] = largest
        results[name] = entry
        write_json(out, doc)  # each filter as it finishes

    ru = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    info["load_average_end"] = list(os.getloadavg())
    info["numpy_small_op_us_end"] = small_op_us()
    doc.update(complete=True, max_rss_mb=ru)
    write_json(out, doc)

    sizes = [str(k) for k in args.map_sizes]
    head = f"{'filter':<10} {'room ms':>8} {'local ms':>9} " + " ".join(
        f"{'K=' + s:>9}" for s in sizes) + f" {'10k/100':>8} {'peak MB':>8}"
    print("\n" + head)
    for name, e in results.items():
        row = e["ms_per_step_by_map_size"]
        ratio = (row[sizes[-1]] / row[sizes[0]]) if len(sizes) > 1 else float("nan")
        print(f"{name:<10} {e['ms_per_step']:8.3f} {e['ms_per_step_local']:9.3f} " +
              " ".join(f"{row[s]:9.3f}" for s in sizes) +
              f" {ratio:8.2f} {e['peak_memory_mb']:8.1f}")
    print(f"\ncompiled vs per-particle reference ({args.particles} particles, local case; "
          f"ms per step; 'blocks': the reference runs {args.reference_block} steps, then the "
          "compiled filter the same steps, one step() call each, block after block; "
          "'alternating' (cold cache): one reference step, then the same compiled step; "
          "'alone': one step() call per step in a loop of its own; 'whole log': the same "
          "steps in one filter_log call):")
    for key, v in versus.items():
        ops = v["ops_per_step"]
        print(f"  {key:<18} blocks: reference {v['block_reference_ms_per_step']:8.3f}, compiled "
              f"{v['block_compiled_ms_per_step']:.4f} (CPU "
              f"{v['block_compiled_cpu_ms_per_step']:.4f}; median first step of a block "
              f"{v['block_first_step_median_ms']:.4f}, later steps "
              f"{v['block_later_steps_median_ms'] or float('nan'):.4f})")
        print(f"  {'':<18} alternating: reference {v['reference_ms_per_step']:8.3f}, compiled "
              f"{v['compiled_ms_per_step']:.4f} (CPU {v['compiled_cpu_ms_per_step']:.4f}); "
              f"alone {v['stepped_alone_ms_per_step']:.4f} (CPU "
              f"{v['stepped_alone_cpu_ms_per_step']:.4f}), whole log "
              f"{v['whole_log_ms_per_step']:.4f} (CPU {v['whole_log_cpu_ms_per_step']:.4f})")
        print(f"  {'':<18} speed-up blocks {v['block_speedup']:.1f}x, alternating "
              f"{v['speedup']:.1f}x, alone {v['stepped_alone_speedup']:.1f}x, whole log "
              f"{v['whole_log_speedup']:.1f}x")
        print(f"  {'':<18} repeats: blocks "
              f"{', '.join(f'{x:.0f}' for x in v['block_speedups_of_repeats'])}, alternating "
              f"{', '.join(f'{x:.0f}' for x in v['speedups_of_repeats'])}; "
              f"{v['observations_per_step']:.1f} obs/step; per step {ops['pair_evaluations']:.1f}"
              f" pair evaluations, {ops['particle_steps']:.1f} particle-steps; max pose gap "
              f"to the reference {v['max_pose_difference_m']:.1e} m; whole log = stepped bit "
              f"for bit: {v['whole_log_equals_stepped']}")
    for g in doc["gap_curve"] or ():
        print(f"\ncompiled {g['filter']} step (known correspondence) after an idle gap "
              f"(busy-spin), {g['steps']} steps per gap; gap ms: median / min step ms")
        for gap, med, low in zip(g["gaps_ms"], g["median_ms"], g["min_ms"], strict=True):
            print(f"  {gap:6.1f}: {med:.4f} / {low:.4f}")
    print("\noperations per step at the largest map (pair evaluations / gate tests / "
          "particle-steps):")
    for name, e in results.items():
        ops = e["ops_per_step_by_map_size"][sizes[-1]]
        print(f"  {name:<10} {ops['pair_evaluations']:9.1f} {ops['gate_tests']:9.1f} "
              f"{ops['particle_steps']:6.1f}")
    if doc["compile"]:
        c, w = doc["compile"]["cold"], doc["compile"]["warm"]
        print(f"\ncold start (empty numba cache): import {c['import_s']:.2f} s + first steps "
              f"{c['first_steps_s']:.2f} s; warm start (cached): import {w['import_s']:.2f} s "
              f"+ first steps {w['first_steps_s']:.2f} s")
        print("compile time per kernel, cold (self s / with the kernels it calls s):")
        for k, v in list(c["kernels"].items())[:12]:
            print(f"  {k:<28} {v['self_s']:6.2f} {v['inclusive_s']:6.2f}")
    for line in target_lines(doc):
        print(line)
    first = results[next(iter(results))]
    print(f"\nobservations per step: room {first['observations_per_step']:.1f}, local "
          f"{first['local_observations_per_step']:.1f}; max RSS {ru:.0f} MB")
    print(f"load average {info['load_average']} -> {info['load_average_end']}; numpy 20-element "
          f"multiply {info['numpy_small_op_us']:.2f} -> {info['numpy_small_op_us_end']:.2f} us")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
