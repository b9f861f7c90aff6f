"""Compare the smoother with the turn-rate error process (screen.py's per-log JSON) with the
landed smoother's replays of the same logs (docs/results/mrclam_smoother/*/results.json).

    python docs/results/mrclam_smoother/turn_rate/compare.py own OWN.json ids IDS.json
"""

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LANDED = {"own": ["smoother_own_0011", "heldout_own_1215", "heldout_own_1619",
                  "heldout_own_2023"],
          "ids": ["smoother_ids_0011", "heldout_ids_1215", "heldout_ids_1619",
                  "heldout_ids_2023"]}


def landed(mode: str) -> dict:
    out = {}
    for name in LANDED[mode]:
        for run in json.loads((HERE.parent / name / "results.json").read_text())["runs"]:
            if run["filter"] == "smoother":
                rec = int(run["dataset"].rsplit("-", 1)[1])
                out[(rec, run["robot"])] = run
    return out


for mode, path in zip(sys.argv[1::2], sys.argv[2::2], strict=True):
    base = landed(mode)
    new = {(r["rec"], r["robot"]): r for r in json.loads(Path(path).read_text())}
    keys = sorted(set(base) & set(new))
    b = np.array([base[k]["rmse_over_odometry"] for k in keys])
    n = np.array([new[k]["ratio"] for k in keys])
    print(f"{mode}: {len(keys)} logs; at or below 0.30: landed {int((b <= 0.3).sum())}, "
          f"with the process {int((n <= 0.3).sum())}")
    print(f"  median ratio landed {np.median(b):.3f}, with the process {np.median(n):.3f}; "
          f"mean {b.mean():.3f} / {n.mean():.3f}")
    rb = np.array([base[k]["alignment_rotation_deg"] for k in keys])
    rn = np.array([new[k]["rot"] for k in keys])
    print(f"  median rotation of the best rigid fit: landed {np.median(rb):.2f} deg, with the "
          f"process {np.median(rn):.2f} deg")
    if all("aligned" in new[k] for k in keys):
        ab = np.array([base[k]["ape_aligned_rmse_m"] for k in keys])
        an = np.array([new[k]["aligned"] for k in keys])
        print(f"  median aligned RMSE: landed {np.median(ab):.3f} m, with the process "
              f"{np.median(an):.3f} m; smaller with the process on {int((an < ab).sum())} "
              f"of {len(keys)}")
    lb = np.array([base[k]["estimated_landmarks"] for k in keys])
    ln = np.array([new[k]["lm"] for k in keys])
    print(f"  landmarks (15 true): landed {lb.mean():.1f}, with the process {ln.mean():.1f}")
    print("  broken (landed <= 0.30 < with the process):",
          [(k[0], k[1], round(float(bb), 2), round(float(nn), 2))
           for k, bb, nn in zip(keys, b, n, strict=True) if bb <= 0.3 < nn])
    print("  fixed (with the process <= 0.30 < landed):",
          [(k[0], k[1], round(float(bb), 2), round(float(nn), 2))
           for k, bb, nn in zip(keys, b, n, strict=True) if nn <= 0.3 < bb])
