"""The prototype of the hypothesis score (docs/results.md, "Two association hypotheses,
the likelier kept"): on the logs named, the single-hypothesis smoother (own association)
under the white model and under the turn-rate process; each final association solved
again under both models from a fresh weighting, and its cost, landmarks and observations
left out written to OUT.json; prototype_score.py ranks them.

    python docs/results/mrclam_smoother/hypotheses/prototype_pick.py RUNS_DIR OUT.json \\
        REC:ROBOT,REC:ROBOT,...

Run on commit 908dad4 (one hypothesis); at later commits add ``hypotheses=False,
loop_closure=False`` to the smoother's call to repeat it.
"""

import json
import sys
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from acslam_gym.slam import smoother as sm
from acslam_gym.slam.replay import load_log, replay_one

RUNS, OUT, SPEC = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
LOGS = [tuple(map(int, x.split(":"))) for x in SPEC.split(",")]
CAPTURED = {}
_gauss_newton = sm._gauss_newton


def capturing(graph, st, *args, **kwargs):
    CAPTURED["st"] = st  # the last solve's state is the final one
    return _gauss_newton(graph, st, *args, **kwargs)


sm._gauss_newton = capturing


def evaluate(log, params, st) -> dict:
    g = sm._Graph(log, params, 10)
    s2 = sm._State(st.poses.copy(), np.zeros(g.n), st.scale.copy(), st.lms.copy(),
                   st.assoc.copy(), np.ones(st.assoc.size))
    if params.turn_rate_noise_sd > 0 and st.bias.shape == s2.bias.shape:
        s2.bias = st.bias.copy()
    _gauss_newton(g, s2, 1, g.n, 50, sm.MATCH_D2, 1e-9)
    res, _, _, d2 = g.residuals(s2.poses, s2.bias, s2.scale, s2.lms, s2.assoc, s2.w, 1, g.n,
                                jacobian=False)
    return {"cost": float(res @ res), "meas": float(np.minimum(d2, sm.MATCH_D2).sum()),
            "left": int((s2.assoc < 0).sum()),
            "lm": int(np.unique(s2.assoc[s2.assoc >= 0]).size)}


def one(log_id: tuple[int, int]) -> dict:
    rec, robot = log_id
    log, p = load_log("mrclam", RUNS / f"mrclam-sim-{rec}", robot)
    p = replace(p, known_correspondence=False)
    p_tr = replace(p, turn_rate_noise_sd=0.03, turn_rate_noise_time_constant_s=2.0)
    out = {"rec": rec, "robot": robot}
    for name, pv in (("base", p), ("tr", p_tr)):
        r = replay_one(log, pv, "smoother", 0, standard_metrics=False)
        st = CAPTURED["st"]
        out[name] = {"ratio": r["rmse_over_odometry"], "rot": r["alignment_rotation_deg"],
                     "ev_base": evaluate(log, p, st), "ev_tr": evaluate(log, p_tr, st)}
    return out


if __name__ == "__main__":
    done = []
    with Pool(2) as pool:
        for row in pool.imap(one, LOGS):
            done.append(row)
            print(row["rec"], row["robot"], round(row["base"]["ratio"], 2),
                  round(row["tr"]["ratio"], 2), flush=True)
            OUT.write_text(json.dumps(done))
