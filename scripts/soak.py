"""Soak test: step ``ACSLAMExplore-v0`` for a long time with random actions and resets.

    acslam soak --out runs/soak [--steps 100000] [--seed 0] \\
        [--check-every 500]
        [--warmup 2000] [--map case1] [--filter acslam]

Actions are uniform in [-1, 1]^2, held for 1-20 steps (a random walk that reaches the
walls); the episode is reset on termination / truncation (the env's 5000-step limit) and
every ``--reset-every`` steps. Every ``--check-every`` steps the filter's landmark
covariances (every particle, every slot) are checked for NaN / inf and for positive
definiteness (symmetric, both eigenvalues > 0), and the particle poses for NaN.

Resident memory is read from ``/proc/self/status`` (VmRSS) after ``--warmup`` steps and at
the end; the target is < 5 % growth, no NaN and no non-positive-definite covariance.
Writes ``soak.json`` to ``--out`` and prints a one-line summary.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from acslam_gym.scripts import _parsers
from acslam_gym.scripts._common import command_line, machine_info, write_json
from acslam_gym.scripts._run import check_interrupt, command
from tqdm import tqdm

import acslam_gym  # noqa: F401  (registers the env ids)

MEMORY_GROWTH_TARGET = 0.05


def rss_kib() -> int | None:
    """Resident set size of this process (KiB) from /proc/self/status, None if unknown."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_filter(slam: Any) -> dict[str, int]:
    """Counts of NaN / non-finite values and of non-positive-definite 2x2 landmark
    covariances over every particle and landmark slot in use."""
    ps = slam._ps
    counts = ps.counts
    c = int(ps.max_count)
    nan_poses = int((~np.isfinite(ps.poses)).any(axis=1).sum())
    if c == 0:
        return {"nan_poses": nan_poses, "nan_landmarks": 0, "non_pd": 0, "checked": 0}
    used = np.arange(c)[None, :] < counts[:, None]
    mu = ps.means[:, :c][used]
    cov = ps.covariances[:, :c][used]
    bad_mu = ~np.isfinite(mu).all(axis=1)
    bad_cov = ~np.isfinite(cov).all(axis=(1, 2))
    a, b, d = cov[:, 0, 0], 0.5 * (cov[:, 0, 1] + cov[:, 1, 0]), cov[:, 1, 1]
    asym = np.abs(cov[:, 0, 1] - cov[:, 1, 0]) > 1e-9 * (np.abs(a) + np.abs(d) + 1e-300)
    non_pd = ~bad_cov & ((a <= 0) | (a * d - b * b <= 0) | asym)
    return {"nan_poses": nan_poses, "nan_landmarks": int((bad_mu | bad_cov).sum()),
            "non_pd": int(non_pd.sum()), "checked": int(used.sum())}


def build_parser() -> argparse.ArgumentParser:
    """The command line (``acslam_gym.scripts._parsers``: parsing imports nothing heavy)."""
    return _parsers.build_parser("soak")


def run(args: argparse.Namespace) -> dict[str, Any]:
    for name in ("steps", "check_every", "reset_every"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got "
                             f"{getattr(args, name)}")
    if args.warmup < 0:
        raise ValueError(f"--warmup must be >= 0, got {args.warmup}")
    warmup = min(args.warmup, args.steps // 2)
    rng = np.random.default_rng(args.seed)
    env = gym.make("ACSLAMExplore-v0", map=args.map, filter=args.filter)
    wrapper = env  # the SLAMObservation layer holds the filter
    while not hasattr(wrapper, "slam") and hasattr(wrapper, "env"):
        wrapper = wrapper.env
    env.reset(seed=args.seed)
    totals = {"nan_poses": 0, "nan_landmarks": 0, "non_pd": 0, "checked": 0, "checks": 0,
              "nan_obs": 0}
    first_bad: dict[str, int] = {}
    episodes, ep_len, hold, action = 1, 0, 0, np.zeros(2, dtype=np.float32)
    lm_counts: list[int] = []
    rss_warm = rss_kib() if warmup == 0 else None
    rss_trace: list[tuple[int, int | None]] = []
    start = time.perf_counter()
    info: dict[str, Any] = {}
    interrupted = None
    t = 0
    bar = tqdm(total=args.steps, desc="soak", unit="step", mininterval=2.0)
    try:
        for t in range(1, args.steps + 1):
            if hold <= 0:
                action = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
                hold = int(rng.integers(1, 21))
            hold -= 1
            obs, _, terminated, truncated, info = env.step(action)
            check_interrupt()  # a signal that came inside pymunk's callback or a finaliser
            ep_len += 1
            if not np.isfinite(obs["est_pose"]).all():
                totals["nan_obs"] += 1
                first_bad.setdefault("nan_obs", t)
            if t % args.check_every == 0:
                res = check_filter(wrapper.slam)
                totals["checks"] += 1
                for k, v in res.items():
                    totals[k] += v
                    if k != "checked" and v:
                        first_bad.setdefault(k, t)
                lm_counts.append(int(info["n_est_landmarks"]))
            if t == warmup:
                rss_warm = rss_kib()
            if t % max(args.steps // 20, 1) == 0:
                rss_trace.append((t, rss_kib()))
            if terminated or truncated or ep_len >= args.reset_every:
                lm_counts.append(int(info["n_est_landmarks"]))
                env.reset()
                episodes += 1
                ep_len = 0
            bar.update(1)
    except KeyboardInterrupt as exc:  # report the steps done, then stop
        interrupted = str(exc.args[0]) if exc.args else "SIGINT"
        t -= 1
    finally:
        bar.close()
    steps_done = max(t, 0)
    wall = time.perf_counter() - start
    rss_end = rss_kib()
    env.close()
    growth = None if not (rss_warm and rss_end) else (rss_end - rss_warm) / rss_warm
    report = {
        "command": command_line(),
        "machine": machine_info(),
        "settings": {"steps": args.steps, "seed": args.seed, "map": args.map,
                     "filter": args.filter, "check_every": args.check_every,
                     "warmup": warmup, "reset_every": args.reset_every},
        "wall_time_s": wall,
        "complete": interrupted is None,
        "interrupted": interrupted,
        "steps_done": steps_done,
        "ms_per_step": 1e3 * wall / max(steps_done, 1),
        "episodes": episodes,
        "rss_kib_after_warmup": rss_warm,
        "rss_kib_end": rss_end,
        "rss_growth": growth,
        "rss_trace_kib": rss_trace,
        "landmark_counts": {"max": max(lm_counts, default=0),
                            "mean": float(np.mean(lm_counts)) if lm_counts else 0.0,
                            "last": lm_counts[-1] if lm_counts else 0},
        "checks": totals,
        "first_bad_step": first_bad,
        "targets": {"rss_growth_max": MEMORY_GROWTH_TARGET},
    }
    report["ok"] = bool(
        growth is not None and growth < MEMORY_GROWTH_TARGET and totals["nan_poses"] == 0
        and totals["nan_landmarks"] == 0 and totals["non_pd"] == 0 and totals["nan_obs"] == 0
    )
    write_json(Path(args.out) / "soak.json", report)
    if interrupted:
        raise KeyboardInterrupt(interrupted)
    return report


def main(argv: list[str] | None = None) -> int:
    args = _parsers.parse_args("soak", argv)
    return command("soak", lambda: report(args), args.out)


def report(args: argparse.Namespace) -> int:
    """Run the soak test and print its one-line summary."""
    r = run(args)
    g = r["rss_growth"]
    c = r["checks"]
    print(f"soak: {r['settings']['steps']} steps, {r['episodes']} episodes, "
          f"{r['ms_per_step']:.2f} ms/step; RSS {r['rss_kib_after_warmup']} -> "
          f"{r['rss_kib_end']} KiB ({'-' if g is None else f'{100 * g:+.2f}'} %); "
          f"NaN poses {c['nan_poses']}, NaN landmarks {c['nan_landmarks']}, non-PD "
          f"{c['non_pd']} of {c['checked']} checked; landmarks max "
          f"{r['landmark_counts']['max']}; {'OK' if r['ok'] else 'NOT OK'}; "
          f"written to {(Path(args.out) / 'soak.json').resolve()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
