"""Compare the smoother with two association hypotheses (screen.py's per-log JSON) with the
single-hypothesis smoother's replays of the same logs (../*/results.json, own association).

    python docs/results/mrclam_smoother/hypotheses/compare.py PER_LOG.json
"""

import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import binomtest

HERE = Path(__file__).resolve().parent
SINGLE = ["smoother_own_0011", "heldout_own_1215", "heldout_own_1619", "heldout_own_2023",
          "heldout_own_2427"]

single = {}
for name in SINGLE:
    for run in json.loads((HERE.parent / name / "results.json").read_text())["runs"]:
        if run["filter"] == "smoother":
            single[(int(run["dataset"].rsplit("-", 1)[1]), run["robot"])] = run
new = {(r["rec"], r["robot"]): r for r in json.loads(Path(sys.argv[1]).read_text())}
keys = sorted(set(single) & set(new))
b = np.array([single[k]["rmse_over_odometry"] for k in keys])
n = np.array([new[k]["ratio"] for k in keys])
kept = np.array([new[k]["kept"] for k in keys])
print(f"{len(keys)} logs; at or below 0.30: one hypothesis {int((b <= 0.3).sum())}, "
      f"two {int((n <= 0.3).sum())}")
print(f"  median ratio {np.median(b):.3f} / {np.median(n):.3f}; mean {b.mean():.3f} / "
      f"{n.mean():.3f}")
print(f"  second hypothesis kept on {int(kept.sum())} of {len(keys)}")
lb = np.array([single[k]["estimated_landmarks"] for k in keys])
ln = np.array([new[k]["lm"] for k in keys])
print(f"  landmarks (15 true): {lb.mean():.1f} / {ln.mean():.1f}")
rb = np.array([single[k]["alignment_rotation_deg"] for k in keys])
rn = np.array([new[k]["rot"] for k in keys])
print(f"  median rotation of the best rigid fit: {np.median(rb):.2f} / {np.median(rn):.2f} deg")
sb = np.array([single[k]["runtime_s"] for k in keys])
sn = np.array([new[k]["s"] for k in keys])
print(f"  median seconds a log: {np.median(sb):.1f} / {np.median(sn):.1f}")
broken = [(k[0], k[1], round(float(x), 2), round(float(y), 2))
          for k, x, y in zip(keys, b, n, strict=True) if x <= 0.3 < y]
fixed = [(k[0], k[1], round(float(x), 2), round(float(y), 2))
         for k, x, y in zip(keys, b, n, strict=True) if y <= 0.3 < x]
print("  broken (one <= 0.30 < two):", broken)
print("  fixed (two <= 0.30 < one):", fixed)
if broken or fixed:
    p = binomtest(len(fixed), len(fixed) + len(broken)).pvalue
    print(f"  sign test on the changed outcomes: p = {p:.2g}")
print("  still above 0.30:", [(k[0], k[1], round(float(y), 2), round(new[k]["rot"], 1))
                             for k, y in zip(keys, n, strict=True) if y > 0.3])
