"""One robot's smoother with barcode ids, started from its odometry and from the ground
truth: the optimum each start ends at (its cost and RMSE over odometry), and the heading
error along the path of that solution against dead reckoning's.

    python docs/results/mrclam_smoother/joint/frame_from_truth.py runs 35 3

(the folder holding ``mrclam-sim-REC``, the recording, the robot).
"""

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from acslam_gym.angles import wrap_angle
from acslam_gym.slam import smoother as sm
from acslam_gym.slam.evaluation import dead_reckoning
from acslam_gym.slam.replay import load_log

root, rec, robot = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
log, params = load_log("mrclam", root / f"mrclam-sim-{rec}", robot)
params = replace(params, known_correspondence=True)
graph = sm._Graph(log, params, 10)
run = sm._run_settings(10, 30.0, 60.0, 1.0, sm.MATCH_D2, 50)


def rmse(poses):
    d = np.hypot(*(poses[:, :2] - log.true_poses[:, :2]).T)
    return float(np.sqrt(np.mean(d * d)))


odo = dead_reckoning(log)


def report(st, tag):
    cost = sm._robust_cost(graph, st, sm.MATCH_D2)
    ratio = rmse(sm._interpolate(log, graph, st.poses)) / rmse(odo)
    print(f"{tag}: cost {cost:.1f}, RMSE / odometry {ratio:.3f}, scale errors "
          f"{np.round(st.scale, 4).tolist()}")


st = sm._solve(log, graph, params, True, **run)
report(st, "from the odometry")
ids, assoc = np.unique(np.asarray(log.obs_id), return_inverse=True)
truth = log.true_poses[graph.nodes].copy()
lms = np.zeros((ids.size, 2))
for k in range(ids.size):  # each post where the true poses put its measurements
    rows = np.flatnonzero(assoc == k)
    node = graph.obs_node[rows]
    b = truth[node, 2] + graph.obs_b[rows]
    lms[k] = [np.mean(truth[node, 0] + graph.obs_r[rows] * np.cos(b)),
              np.mean(truth[node, 1] + graph.obs_r[rows] * np.sin(b))]
gt = sm._State(truth, np.zeros(graph.n), np.zeros(2), lms, assoc.astype(np.int64),
               np.ones(assoc.size))
report(gt, "the ground truth")
sm._gauss_newton(graph, gt, 1, graph.n, 100, sm.MATCH_D2, 1e-9)
report(gt, "from the ground truth")
poses = sm._interpolate(log, graph, st.poses)
first = int(graph.nodes[graph.obs_node.min()])
print(f"first measurement at {log.times[first] - log.times[0]:.1f} s")
for t in (2, 5, 10, 20, 40, 80, 160, 320, 590):
    k = min(int(round(t / log.dt)), log.n_steps)
    err = np.degrees(wrap_angle(poses[k, 2] - log.true_poses[k, 2]))
    err_odo = np.degrees(wrap_angle(odo[k, 2] - log.true_poses[k, 2]))
    print(f"t = {t:3d} s: heading error {err:6.2f} deg (dead reckoning {err_odo:6.2f} deg)")
