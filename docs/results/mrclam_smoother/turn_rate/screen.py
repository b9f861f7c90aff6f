"""The batch smoother with the turn-rate error process on every log of the MRCLAM-like
recordings 0-23 (docs/results.md, "A turn-rate error in the smoother: tried and left off").

    python docs/results/mrclam_smoother/turn_rate/screen.py RUNS_DIR own|ids OUT.json

RUNS_DIR holds ``mrclam-sim-S`` for S = 0-23 (``acslam mrclam-sim --duration 600 --seed S``).
Each log: the MRCLAM preset with ``--turn-rate-noise 0.03 2`` (the process measured by
``acslam_gym.slam.noise.turn_rate_noise_fit`` on recordings 0 and 1), its own association
(``own``) or the barcode ids (``ids``); two logs at a time. Writes the per-log results to
OUT.json as they finish.
"""

import json
import sys
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

from acslam_gym.slam.replay import SMOOTHER, load_log, replay_one

RUNS, MODE, OUT = Path(sys.argv[1]), sys.argv[2], Path(sys.argv[3])
LOGS = [(rec, robot) for rec in range(24) for robot in range(1, 6)]


def one(log_id: tuple[int, int]) -> dict:
    rec, robot = log_id
    log, params = load_log("mrclam", RUNS / f"mrclam-sim-{rec}", robot)
    params = replace(params, known_correspondence=MODE == "ids", turn_rate_noise_sd=0.03,
                     turn_rate_noise_time_constant_s=2.0)
    run = replay_one(log, params, SMOOTHER, 0, standard_metrics=False)
    return {"rec": rec, "robot": robot, "ratio": run["rmse_over_odometry"],
            "rot": run["alignment_rotation_deg"], "aligned": run["ape_aligned_rmse_m"],
            "lm": run["estimated_landmarks"], "s": run["runtime_s"]}


if __name__ == "__main__":
    done = []
    with Pool(2) as pool:
        for row in pool.imap(one, LOGS):
            done.append(row)
            print(row["rec"], row["robot"], round(row["ratio"], 3), flush=True)
            OUT.write_text(json.dumps(done, indent=0))
