"""Speed-up of the benchmark on the Ray backend from 1 to 2 workers, the per-task overhead,
and the figures behind a projection to a large cluster.

    python -m acslam_gym.scripts.bench_scaling --out runs/scaling [--repeats 3] [--seeds 4]
        [--policies nearest,frontier_explorer] [--maps procedural] [--max-control-steps 1000]
    python -m acslam_gym.scripts.bench_scaling --driver --out runs/scaling

Measured, each on a fresh local Ray instance (``--workers`` CPUs, loopback):

* ``workload``: the benchmark's runs (``benchmark_exploration.run_episode``: one
  (seed, map, policy) per Ray task) with 1 and with 2 workers, **interleaved** (1, 2, 1,
  2, ...: ``--repeats`` rounds), so that a change of the machine's load hits both alike.
  The figure per round is the wall time from the first submission to the last result
  (the instance's start-up and the workers' first import are outside it: a warm-up task
  per CPU runs first); speed-up = T(1) / T(2) per round, and the median over the rounds.
  The sum of the runs' own wall times (``wall_time_s`` of each result) divided by the
  elapsed time is the parallel efficiency numerator: on an idle 2-core machine it is
  close to 2 with 2 workers.
* ``overhead``: ``--overhead-tasks`` empty tasks through the same backend with 1 worker:
  the round trip per task (submit, schedule, run, return, get) in ms; and the driver's
  share of it (submission plus result handling, timed in the driver).
* ``result_size``: the pickled size of one benchmark result (bytes), which the object
  store and the driver move per task.
* ``start_up``: seconds to start the local instance and import a task's modules once.

``--driver`` measures instead what the driver pays per result (``driver.json``): a
result's pickled size and the time to write it as one run file, at budgets of 1000 and
5000 control steps.

The machine's load average (1, 5, 15 min) is recorded before and after every round:
speed-ups measured on a shared machine are only meaningful beside it. Prints the figures
and writes ``scaling.json``.
"""

from __future__ import annotations

import argparse
import os
import pickle
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, machine_info, out_dir, write_json


def build_parser() -> argparse.ArgumentParser:
    """The command's parser (:mod:`acslam_gym.scripts._parsers`)."""
    return _parsers.build_parser("bench_scaling")


def driver_figures(out: Path, writes: int = 300) -> dict[str, Any]:
    """What the driver pays per result: one benchmark run (``nearest``, the first held-out
    map) at budgets of 1000 and 5000 control steps; its pickled size, and the time to
    write it as one run file (:class:`acslam_gym.scripts._run.RunWriter`, as the commands
    do for every finished run), the median of ``writes`` writes."""
    import tempfile

    from acslam_gym.scripts._run import RunWriter

    ns = argparse.Namespace(maps="procedural", seeds=1, policies="nearest")
    res: dict[str, Any] = {"command": command_line(), "machine": machine_info(), "budgets": {}}
    for budget in (1000, 5000):
        ns.max_control_steps = budget
        r = timed_run(jobs(ns)[0])
        w = RunWriter(tempfile.mkdtemp(prefix="acslam_driver_", dir=out))
        times = []
        for i in range(writes):
            t0 = time.perf_counter()
            w.add(f"run{i}", r)
            times.append(time.perf_counter() - t0)
        res["budgets"][str(budget)] = {
            "pickled_bytes": len(pickle.dumps(r, protocol=5)),
            "write_ms_median": 1e3 * statistics.median(times),
            "control_steps_run": r["control_steps"], "end": r["end"]}
    res["load_after"] = _load()
    return res


def _noop() -> None:
    return None


def _warm(job: dict[str, Any]) -> int:
    """A short run of one policy: the imports and the compiled kernels' loading happen once
    per worker process, outside the timed part."""
    from acslam_gym.scripts.benchmark_exploration import run_episode

    run_episode({**job, "max_control_steps": 20})
    return os.getpid()


def timed_run(job: dict[str, Any]) -> dict[str, Any]:
    """One benchmark run plus the CPU time its process spent on it (``cpu_time_s``): on a
    shared machine the CPU time per run is the steady figure, the wall time is not."""
    from acslam_gym.scripts.benchmark_exploration import run_episode

    c0 = time.process_time()
    out = run_episode(job)
    out["cpu_time_s"] = time.process_time() - c0
    return out


def makespan(durations: list[float], workers: int, per_task_s: float = 0.0) -> float:
    """Longest-processing-time-first list schedule of ``durations`` on ``workers`` (the
    order Ray's queue gives is the task order, the LPT bound is within 4/3 of it)."""
    loads = [0.0] * workers
    for d in sorted(durations, reverse=True):
        k = loads.index(min(loads))
        loads[k] += d + per_task_s
    return max(loads)


def jobs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """The benchmark's task arguments for these settings (same layout as the benchmark)."""
    from acslam_gym.envs.frontier_choice import TEST_MAP_SEEDS

    out = []
    for m in [x for x in args.maps.split(",") if x]:
        for i in range(args.seeds):
            for name in [x for x in args.policies.split(",") if x]:
                out.append({"policy": name, "map": m, "seed": i,
                            "map_seed": TEST_MAP_SEEDS[0] + i if m == "procedural" else None,
                            "noise": "paper", "max_control_steps": args.max_control_steps,
                            "curve_every": 10, "path_bin": 0.25, "models": {}})
    return out


def _load() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return None


def _round(workers: int, tasks: list, overhead_tasks: int = 0) -> dict[str, Any]:
    """One measurement on a fresh local instance with ``workers`` CPUs."""
    from acslam_gym.scripts import _ray

    rec: dict[str, Any] = {"workers": workers, "load_before": _load()}
    t0 = time.perf_counter()
    _ray.connect(None, num_cpus=workers)
    try:
        # Warm-up: a short run of each policy on every CPU, so that every worker process
        # exists and has imported and loaded everything before the timed part.
        kinds = list({t[1]["job"]["policy"]: t[1]["job"] for t in tasks}.values())
        warm = [(_warm, {"job": j}) for j in kinds for _ in range(workers)]
        pids = [r for _, r in _ray.ray_backend(warm, workers)]
        rec["start_up_s"] = time.perf_counter() - t0
        rec["worker_processes"] = len(set(pids))
        t1 = time.perf_counter()
        results = dict(_ray.ray_backend(tasks, workers))
        rec["elapsed_s"] = time.perf_counter() - t1
        rec["tasks"] = len(results)
        rec["sum_task_wall_s"] = sum(r["wall_time_s"] for r in results.values())
        rec["sum_task_cpu_s"] = sum(r["cpu_time_s"] for r in results.values())
        # The share of a core each worker got: 1.0 on an idle machine.
        rec["core_share_per_worker"] = rec["sum_task_cpu_s"] / (rec["elapsed_s"] * workers)
        rec["results"] = [results[i] for i in range(len(tasks))]
        rec["task_cpu_s"] = [r["cpu_time_s"] for r in rec["results"]]
        if overhead_tasks:
            t2 = time.perf_counter()
            n = sum(1 for _ in _ray.ray_backend([(_noop, {})] * overhead_tasks, workers))
            rec["overhead_ms_per_task"] = 1e3 * (time.perf_counter() - t2) / n
    finally:
        _ray.shutdown()
    rec["load_after"] = _load()
    return rec


def _strip(results: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "cpu_time_s")}
            for r in results]


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("bench_scaling", argv)
    out = out_dir(args.out)
    if args.driver:
        d = driver_figures(out)
        write_json(out / "driver.json", d)
        for b, f in d["budgets"].items():
            print(f"budget {b} steps ({f['control_steps_run']} run, {f['end']}): result "
                  f"{f['pickled_bytes']} bytes pickled, run file written in "
                  f"{f['write_ms_median']:.2f} ms (median); load "
                  f"{d['machine']['load_average']}")
        print(f"written to {Path(out, 'driver.json').resolve()}")
        return 0
    from acslam_gym.scripts.benchmark_exploration import run_episode

    tasks = [(timed_run, {"job": j}) for j in jobs(args)]
    rounds: list[dict[str, Any]] = []
    reference = None
    identical = True
    for rep in range(args.repeats):
        for w in (1, 2):
            r = _round(w, tasks, args.overhead_tasks if (rep == 0 and w == 1) else 0)
            same = _strip(r.pop("results"))
            if reference is None:
                reference = same
            identical &= same == reference
            r["round"] = rep
            rounds.append(r)
            print(f"round {rep} workers {w}: {r['elapsed_s']:.2f} s for {r['tasks']} runs "
                  f"(sum of run times {r['sum_task_wall_s']:.2f} s), load "
                  f"{r['load_before']} -> {r['load_after']}", file=sys.stderr)
    speedups = []
    for rep in range(args.repeats):
        t1 = next(r["elapsed_s"] for r in rounds if r["round"] == rep and r["workers"] == 1)
        t2 = next(r["elapsed_s"] for r in rounds if r["round"] == rep and r["workers"] == 2)
        speedups.append(t1 / t2)
    one = [r for r in rounds if r["workers"] == 1]
    size = len(pickle.dumps(run_episode(tasks[0][1]["job"]), protocol=5))
    per_task_s = statistics.median(r["elapsed_s"] / r["tasks"] for r in one)
    # Idle-machine model: every run takes its CPU time (median over the rounds, both worker
    # counts), plus the measured per-task overhead; 1 worker runs them back to back, 2
    # workers as a list schedule.
    cpu = [statistics.median(r["task_cpu_s"][k] for r in rounds) for k in range(len(tasks))]
    ovh = (one[0].get("overhead_ms_per_task") or 0.0) / 1e3
    model_t1 = sum(cpu) + ovh * len(cpu)
    model_t2 = makespan(cpu, 2, ovh)
    cpu_ratio = statistics.median(
        statistics.median(r["task_cpu_s"]) for r in rounds if r["workers"] == 2) / \
        statistics.median(statistics.median(r["task_cpu_s"]) for r in one)
    report = {
        "command": command_line(),
        "machine": machine_info(),
        "settings": {"repeats": args.repeats, "seeds": args.seeds, "maps": args.maps,
                     "policies": args.policies, "max_control_steps": args.max_control_steps,
                     "tasks_per_round": len(tasks)},
        "rounds": rounds,
        "speedup_per_round": speedups,
        "speedup_median": statistics.median(speedups),
        "results_identical_across_rounds": identical,
        "overhead_ms_per_task": one[0].get("overhead_ms_per_task"),
        "result_size_bytes": size,
        "seconds_per_run_1_worker": per_task_s,
        "start_up_s_median": statistics.median(r["start_up_s"] for r in rounds),
        "cpu_s_per_run_ratio_2_over_1": cpu_ratio,
        "idle_model": {"t1_s": model_t1, "t2_s": model_t2, "speedup": model_t1 / model_t2,
                       "cpu_s_per_run_median": statistics.median(cpu)},
    }
    write_json(out / "scaling.json", report)
    print(f"\nBenchmark on the Ray backend, {len(tasks)} runs per round "
          f"({args.policies} on {args.maps}, {args.max_control_steps} control steps), "
          f"{machine_info()['cores']} cores")
    for rep, s in enumerate(speedups):
        print(f"  round {rep}: speed-up 1 -> 2 workers {s:.2f}x")
    print(f"  median speed-up                 {report['speedup_median']:.2f}x  (wall clock, "
          f"load {rounds[0]['load_before']} at the start)")
    for w in (1, 2):
        share = statistics.median(r["core_share_per_worker"] for r in rounds
                                  if r["workers"] == w)
        print(f"  core share per worker, {w} worker{'s' if w > 1 else ' '} {share:.2f} "
              "(1.00 on an idle machine)")
    print(f"  CPU time per run, 2 / 1 workers {cpu_ratio:.3f}")
    im = report["idle_model"]
    print(f"  idle-machine model              {im['speedup']:.2f}x (runs at their CPU time "
          f"{im['cpu_s_per_run_median']:.2f} s, list-scheduled on 2 workers)")
    print(f"  seconds per run (1 worker)      {per_task_s:.3f} s")
    print(f"  per-task overhead (empty task)  {report['overhead_ms_per_task']:.2f} ms")
    print(f"  result size per run             {size} bytes (pickled)")
    print(f"  instance start-up + imports     {report['start_up_s_median']:.1f} s (median)")
    print(f"  per-run values identical in every round: {identical}")
    print(f"  written to {Path(out, 'scaling.json').resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
