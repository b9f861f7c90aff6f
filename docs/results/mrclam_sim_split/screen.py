"""Screen a change of the MRCLAM preset on the simulated recordings, paired by log.

    python screen.py RUNS_DIR TAG 'JSON_OVERRIDES' RECORDINGS FILTERS SEEDS

e.g. ``python screen.py runs ess05 '{"resample_ess_ratio": 0.5}' 0,1,2,3,4,5
fastslam2,ceslam 2``: every robot of ``RUNS_DIR/mrclam-sim-S`` for S in RECORDINGS, each
filter with ``SLAMParams.mrclam(**overrides)`` (own association) and the filter seeds
0..SEEDS-1 (``acslam_gym.slam.replay.replay_one``, as ``acslam replay --summary-only``),
one line per run, and TAG.json (the runs). ``python screen.py --compare NEW.json
OLD.json`` prints, per filter, the mean over the logs (a log: the mean over its seeds), the
logs at or below 0.30 and ``acslam_gym.stats.paired_change`` of new minus old.
"""
import json
import sys
from collections import defaultdict
from dataclasses import replace
from pathlib import Path
from statistics import mean

from acslam_gym.slam.replay import load_log, replay_one
from acslam_gym.stats import paired_change


def per_log(path):
    runs = defaultdict(list)
    for r in json.load(open(path)):
        runs[(r["filter"], r["rec"], r["robot"])].append(r["ratio"])
    return {k: mean(v) for k, v in runs.items()}


if sys.argv[1] == "--compare":
    new, old = per_log(sys.argv[2]), per_log(sys.argv[3])
    for f in sorted({k[0] for k in new}):
        logs = sorted(k for k in new if k[0] == f)
        print(f, f"{mean(old[k] for k in logs):.3f} -> {mean(new[k] for k in logs):.3f},",
              f"logs <= 0.30: {sum(old[k] <= 0.3 for k in logs)} -> "
              f"{sum(new[k] <= 0.3 for k in logs)} of {len(logs)}",
              paired_change([new[k] for k in logs], [old[k] for k in logs]))
    sys.exit(0)
runs_dir, tag, overrides = Path(sys.argv[1]), sys.argv[2], json.loads(sys.argv[3])
recordings = [int(s) for s in sys.argv[4].split(",")]
filters, seeds = sys.argv[5].split(","), int(sys.argv[6])
out = []
for rec in recordings:
    for robot in range(1, 6):
        log, params = load_log("mrclam", runs_dir / f"mrclam-sim-{rec}", robot)
        params = replace(params, **overrides)
        for name in filters:
            for seed in range(seeds):
                r = replay_one(log, params, name, seed, standard_metrics=False)
                out.append({"rec": rec, "robot": robot, "filter": name, "seed": seed,
                            "ratio": r["rmse_over_odometry"], "lm": r["estimated_landmarks"]})
                print(rec, robot, name, seed, round(r["rmse_over_odometry"], 3),
                      r["estimated_landmarks"], flush=True)
json.dump(out, open(f"{tag}.json", "w"))
