"""Per-log summary of `acslam replay` results: logs at or below 0.30x odometry, runs above,
median / worst / mean ratio, landmarks, aligned error and rotation, seconds per run.

    python docs/results/mrclam_smoother/summary.py docs/results/mrclam_smoother/*/results.json \
        docs/results/mrclam_smoother/turn_rate/*/results.json \
        docs/results/mrclam_smoother/joint/*/results.json
"""

import json
import sys

import numpy as np

NAMES = ("fastslam1", "fastslam2", "ceslam", "acslam", "smoother", "smoother-joint")

for path in sys.argv[1:]:
    with open(path) as fh:
        doc = json.load(fh)
    per_log = [r for r in doc["summary"] if r["robot"] != "all"]
    for name in NAMES:
        rows = [r for r in per_log if r["filter"] == name]
        if not rows:
            continue
        ratios = np.array([r["rmse_over_odometry"] for r in rows])
        runs = [x for x in doc["runs"] if x["filter"] == name]
        # Over all logs: the "all" dataset's row, or the one dataset's when there is one.
        pooled = [r for r in doc["summary"] if r["robot"] == "all" and r["filter"] == name]
        pooled = next((r for r in pooled if r["dataset"] == "all"), pooled[0])
        ci = [round(x, 2) for x in pooled["rmse_over_odometry_ci95"]]
        above = sum(x["rmse_over_odometry"] > 0.30 for x in runs)
        print(f"{path.split('/')[-2]} {name}: {len(rows)} logs, <=0.30: {(ratios <= 0.30).sum()}, "
              f"runs >0.30: {above} of {len(runs)}, median {np.median(ratios):.3f}, "
              f"worst {ratios.max():.2f}, mean {pooled['rmse_over_odometry']:.2f} {ci}, "
              f"landmarks {pooled['estimated_landmarks']:.1f}, "
              f"aligned {pooled['ape_aligned_rmse_m']:.3f} m, "
              f"rot {pooled['alignment_rotation_deg']:.1f} deg, "
              f"s/run {np.mean([x['runtime_s'] for x in runs]):.1f}")
        if name.startswith("smoother"):
            bad = [(r["dataset"].split("-")[-1], r["robot"], round(r["rmse_over_odometry"], 2),
                    round(r["alignment_rotation_deg"], 1))
                   for r in rows if r["rmse_over_odometry"] > 0.30]
            print("   above 0.30 (recording, robot, ratio, rotation deg):", bad)
