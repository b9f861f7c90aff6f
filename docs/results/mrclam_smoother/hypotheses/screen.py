"""The batch smoother with its own association on every log of the MRCLAM-like
recordings 0-27 (docs/results.md, "Two association hypotheses, the likelier kept" and
"Missed loop closures: a map mapped twice").

    python docs/results/mrclam_smoother/hypotheses/screen.py RUNS_DIR OUT.json \\
        [FIRST LAST | REC:ROBOT,REC:ROBOT,...] [one|two]

RUNS_DIR holds ``mrclam-sim-S`` for S = FIRST-LAST (default 0-27; ``acslam mrclam-sim
--duration 600 --seed S``), or the logs named. Each log: the MRCLAM preset without the
barcode ids, the smoother as ``acslam replay --filters smoother`` runs it; with ``one``:
one association hypothesis and no loop closure (``smooth_log(..., hypotheses=False,
loop_closure=False)``), with ``two``: two hypotheses and no loop closure (the smoother of
commit b948b50, where the hypotheses section was run with this script's default). Two
logs at a time. Writes the per-log results (ratio to odometry, rotation of the best rigid
fit, landmarks, seconds, the kept hypothesis, the hypotheses' scores, the loop closures
made and the final score) to OUT.json as they finish.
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
ARGS = sys.argv[3:]
if ARGS and ":" in ARGS[0]:
    LOGS = [tuple(int(x) for x in item.split(":")) for item in ARGS.pop(0).split(",")]
else:
    FIRST, LAST = (int(ARGS.pop(0)), int(ARGS.pop(0))) if len(ARGS) > 1 else (0, 27)
    LOGS = [(rec, robot) for rec in range(FIRST, LAST + 1) for robot in range(1, 6)]
if ARGS == ["one"]:
    smoother.smooth_log = partial(smoother.smooth_log, hypotheses=False, loop_closure=False)
elif ARGS == ["two"]:
    smoother.smooth_log = partial(smoother.smooth_log, loop_closure=False)


def one(log_id: tuple[int, int]) -> dict:
    rec, robot = log_id
    log, params = load_log("mrclam", RUNS / f"mrclam-sim-{rec}", robot)
    run = replay_one(log, replace(params, known_correspondence=False), SMOOTHER, 0,
                     standard_metrics=False)
    return {"rec": rec, "robot": robot, "ratio": run["rmse_over_odometry"],
            "rot": run["alignment_rotation_deg"], "lm": run["estimated_landmarks"],
            "s": run["runtime_s"], "kept": run["smoother_hypothesis"],
            "scores": run["smoother_hypothesis_scores"],
            "closures": run.get("smoother_loop_closures"), "score": run.get("smoother_score")}


if __name__ == "__main__":
    done = []
    with Pool(2) as pool:
        for row in pool.imap(one, LOGS):
            done.append(row)
            print(row["rec"], row["robot"], round(row["ratio"], 3), row["kept"], flush=True)
            OUT.write_text(json.dumps(done, indent=0))
