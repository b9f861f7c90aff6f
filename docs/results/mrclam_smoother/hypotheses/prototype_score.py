"""Rank prototype_pick.py's two solutions of each log by cost + PENALTY x (landmarks +
observations left out), for several penalties: on how many logs the kept one is at or
below 0.30, and the logs where it is not (with the score difference white - turn-rate).

    python docs/results/mrclam_smoother/hypotheses/prototype_score.py PROTOTYPE.json \\
        [ev_base|ev_tr]
"""

import json
import sys

runs = json.loads(open(sys.argv[1]).read())
model = sys.argv[2] if len(sys.argv) > 2 else "ev_base"
for penalty in (0.0, 7.0, 13.74, 20.0, 28.0):
    right, wrong = 0, []
    for run in runs:
        score = {k: run[k][model]["cost"] + penalty * (run[k][model]["lm"] + run[k][model]["left"])
                 for k in ("base", "tr")}
        kept = min(score, key=score.get)
        if run[kept]["ratio"] <= 0.3:
            right += 1
        else:
            wrong.append((run["rec"], run["robot"], round(score["base"] - score["tr"], 1)))
    print(model, penalty, right, "/", len(runs), wrong)
