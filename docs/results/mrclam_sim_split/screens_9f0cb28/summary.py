"""Per filter and screen: the mean over the logs, the logs at or below 0.30, the runs above
0.30 and the paired change against the preset (t0.json for FastSLAM 2.0 / CESLAM, b14.json
for FastSLAM 1.0 / ACSLAM): ``python summary.py TAG ...`` in this folder."""
import json
import sys
from collections import defaultdict
from statistics import mean

from acslam_gym.stats import paired_change

BASE = {"fastslam2": "t0.json", "ceslam": "t0.json", "fastslam1": "b14.json",
        "acslam": "b14.json"}


def load(path):
    """The runs of a screen and, per (filter, recording, robot), the mean over the seeds."""
    runs = json.load(open(path))
    per = defaultdict(list)
    for r in runs:
        per[(r["filter"], r["rec"], r["robot"])].append(r["ratio"])
    return runs, {k: mean(v) for k, v in per.items()}


for tag in sys.argv[1:]:
    runs, per = load(tag + ".json")
    for f in sorted({k[0] for k in per}):
        base_runs, base = load(BASE[f])
        logs = sorted(k for k in per if k[0] == f)
        c = paired_change([per[k] for k in logs], [base[k] for k in logs])
        new = [r["ratio"] for r in runs if r["filter"] == f]
        old = [r["ratio"] for r in base_runs if r["filter"] == f]
        print(f"{tag:6s} {f:9s} {mean(base[k] for k in logs):.3f} -> "
              f"{mean(per[k] for k in logs):.3f}  logs<=0.30 "
              f"{sum(base[k] <= 0.3 for k in logs)} -> {sum(per[k] <= 0.3 for k in logs)} "
              f"of {len(logs)}  runs>0.30 {sum(v > 0.3 for v in old)} -> "
              f"{sum(v > 0.3 for v in new)} of {len(new)}  {c['mean']:+.3f} "
              f"[{c['ci95_low']:+.3f}, {c['ci95_high']:+.3f}] det {c['detectable']:.3f} "
              f"{c['verdict']}")
