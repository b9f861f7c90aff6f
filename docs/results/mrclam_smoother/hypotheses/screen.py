"""The batch smoother with its own association and two association hypotheses (the
default) on every log of the MRCLAM-like recordings 0-27 (docs/results.md, "Two
association hypotheses, the likelier kept").

    python docs/results/mrclam_smoother/hypotheses/screen.py RUNS_DIR OUT.json [FIRST LAST [one]]

RUNS_DIR holds ``mrclam-sim-S`` for S = FIRST-LAST (default 0-27; ``acslam mrclam-sim
--duration 600 --seed S``). Each log: the MRCLAM preset without the barcode ids, the
smoother as ``acslam replay --filters smoother`` runs it (with ``one``: one association
hypothesis, ``smooth_log(..., hypotheses=False)``); two logs at a time. Writes the per-log
results (ratio to odometry, rotation of the best rigid fit, landmarks, seconds, the kept
hypothesis and the scores) to OUT.json as they finish.
"""

import json
import sys
from dataclasses import replace
from functools import partial
from multiprocessing import Pool
from pathlib import Path

from acslam_gym.slam import smoother
from acslam_gym.slam.replay import SMOOTHER, load_log, replay_one

RUNS, OUT = Path(sys.argv[1]), Path(sys.argv[2])
FIRST, LAST = (int(sys.argv[3]), int(sys.argv[4])) if len(sys.argv) > 4 else (0, 27)
LOGS = [(rec, robot) for rec in range(FIRST, LAST + 1) for robot in range(1, 6)]
if sys.argv[5:] == ["one"]:
    smoother.smooth_log = partial(smoother.smooth_log, hypotheses=False)


def one(log_id: tuple[int, int]) -> dict:
    rec, robot = log_id
    log, params = load_log("mrclam", RUNS / f"mrclam-sim-{rec}", robot)
    run = replay_one(log, replace(params, known_correspondence=False), SMOOTHER, 0,
                     standard_metrics=False)
    return {"rec": rec, "robot": robot, "ratio": run["rmse_over_odometry"],
            "rot": run["alignment_rotation_deg"], "lm": run["estimated_landmarks"],
            "s": run["runtime_s"], "kept": run["smoother_hypothesis"],
            "scores": run["smoother_hypothesis_scores"]}


if __name__ == "__main__":
    done = []
    with Pool(2) as pool:
        for row in pool.imap(one, LOGS):
            done.append(row)
            print(row["rec"], row["robot"], round(row["ratio"], 3), row["kept"], flush=True)
            OUT.write_text(json.dumps(done, indent=0))
