"""The copies in one log's map (docs/results.md, "Missed loop closures: a map mapped
twice"): the smoother with its own association and two hypotheses, no loop closure; for
every landmark, the post the log's ids say it is and when it was first seen; then the rigid
copies the loop closure would try, each with how many of its pairs are one post twice.

    python docs/results/mrclam_smoother/loop_closure/trace_copies.py RUNS_DIR REC ROBOT
"""

import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from acslam_gym.slam.replay import load_log
from acslam_gym.slam.smoother import _rigid_copies, smooth_log

RUNS, REC, ROBOT = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
log, params = load_log("mrclam", RUNS / f"mrclam-sim-{REC}", ROBOT)
res = smooth_log(log, replace(params, known_correspondence=False), loop_closure=False)
ids, assoc = np.asarray(log.obs_id), res.association
t = log.times[log.obs_step] - log.times[0]
n = res.landmarks.shape[0]
post = [int(np.bincount(ids[assoc == k]).argmax()) for k in range(n)]
first_s = np.array([t[assoc == k].min() for k in range(n)])
print(f"{n} landmarks for {np.unique(ids).size} posts, ratio to odometry: see the replay")
for k in np.argsort(first_s):
    print(f"  landmark {k:2d}: post {post[k]:2d}, first seen {first_s[k]:5.1f} s, "
          f"{int((assoc == k).sum())} observations, at {np.round(res.landmarks[k], 2)}")
first = np.searchsorted(np.sort(first_s), first_s)  # the order of first sight
together = np.zeros((n, n), dtype=bool)
for step in np.unique(log.obs_step):
    seen = np.unique(assoc[(log.obs_step == step) & (assoc >= 0)])
    together[np.ix_(seen, seen)] = True
for transform, pairs in _rigid_copies(res.landmarks, first, together):
    same = sum(post[i] == post[j] for i, j in pairs)
    gaps = [float(np.hypot(*(res.landmarks[i] - res.landmarks[j]))) for i, j in pairs]
    print(f"copy: turned {math.degrees(transform[0]):.1f} deg, {len(pairs)} pairs, {same} of "
          f"them one post twice, {min(gaps):.1f}-{max(gaps):.1f} m apart")
