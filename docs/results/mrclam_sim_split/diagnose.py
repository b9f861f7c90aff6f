"""Where a filter with its own association turns its map on a simulated MRCLAM-like log.

    python diagnose.py RUNS_DIR REC:ROBOT:FILTER:SEED [...]

Replays each log with the MRCLAM preset one step at a time (``SLAMFilter.step``, the same
particles as ``acslam replay``: ``numpy.random.default_rng(seed)``) and stops at the first
step after which the best particle's heading is more than 10 deg off and the ESS below 3.
For the particles just before that step (predicted by the step's odometry without noise)
it prints their heading error, and for each observation of the step, against the true
landmark ids of the recording: how many particles have the observed post within the gate
(d2 <= 50.7 under V = H Sigma H^T + R), in 50.7-100 (rejected) or beyond 100 / not mapped
(a new landmark), how many have a wrong post within the gate, and the match of the particle
whose heading is nearest to the best particle's after the step.
"""
import math
import sys
from pathlib import Path

import numpy as np

from acslam_gym.slam.filters import make_filter
from acslam_gym.slam.replay import load_log


def wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def compose(p, o):
    c, s = math.cos(p[2]), math.sin(p[2])
    return np.array([p[0] + c * o[0] - s * o[1], p[1] + s * o[0] + c * o[1], wrap(p[2] + o[2])])


def matches(pose, means, covs, z, true_xy, true_ids, r_cov):
    """(d2, true id of the estimate) for every landmark of one particle."""
    out = []
    for mu, sg in zip(means, covs, strict=True):
        dx, dy = mu - pose[:2]
        q = dx * dx + dy * dy
        h = np.array([[dx, dy] / np.sqrt(q), [-dy / q, dx / q]])
        v = h @ sg @ h.T + r_cov
        nu = np.array([z[0] - math.sqrt(q), wrap(z[1] - math.atan2(dy, dx) + pose[2])])
        tid = int(true_ids[np.linalg.norm(true_xy - mu, axis=1).argmin()])
        out.append((float(nu @ np.linalg.solve(v, nu)), tid))
    return out


def main(runs: Path, spec: str) -> None:
    rec, robot, name, seed = spec.split(":")
    log, params = load_log("mrclam", runs / f"mrclam-sim-{rec}", int(robot))
    f = make_filter(name, params)
    f.reset(log.initial_pose(), np.random.default_rng(int(seed)))
    xy, ids, r_cov = log.true_landmarks, log.true_landmark_ids, params.measurement_noise
    gate, new = params.association_d2, params.new_landmark_d2
    last = 0
    for t in range(log.n_steps):
        r, b, oid = log.observations(t)
        if len(r):
            ps = f.particles
            pre = [(compose(ps.poses[m], log.odometry[t]), ps.means[m, :ps.counts[m]].copy(),
                    ps.covariances[m, :ps.counts[m]].copy()) for m in range(ps.n)]
        f.step(log.odometry[t], r, b, None)
        if not len(r):
            continue
        truth = log.true_poses[t + 1]
        err = math.degrees(wrap(f.best_pose()[2] - truth[2]))
        if abs(err) > 10.0 and f.ess < 3.0:
            hd = np.degrees([wrap(p[0][2] - truth[2]) for p in pre])
            stretch = log.odometry[last + 1:t + 1]
            print(f"{spec}: t = {t * log.dt:.1f} s, {(t - last) * log.dt:.1f} s after the last "
                  f"measurement (path {np.hypot(stretch[:, 0], stretch[:, 1]).sum():.2f} m, "
                  f"turned {math.degrees(np.abs(stretch[:, 2]).sum()):.0f} deg); before: "
                  f"{len(pre)} particles, heading error {hd.mean():.1f} +- "
                  f"{hd.std():.1f} deg [{hd.min():.1f}, {hd.max():.1f}]; after: best particle "
                  f"{err:.1f} deg off, ESS {f.ess:.1f}")
            near = int(np.argmin(np.abs(hd - err)))
            for j in range(len(r)):
                rows = [matches(p, mu, sg, (r[j], b[j]), xy, ids, r_cov) for p, mu, sg in pre]
                true_d2 = np.array([min([d for d, i in m if i == oid[j]], default=math.inf)
                                    for m in rows])
                wrong = sum(any(d <= gate and i != oid[j] for d, i in m) for m in rows)
                mapped = sum(any(i == oid[j] for _, i in m) for m in rows)
                d2w, idw = min(rows[near], default=(math.inf, -1))
                print(f"    post {oid[j]} at {r[j]:.2f} m (mapped in {mapped} particles): "
                      f"within the gate {(true_d2 <= gate).sum()}, rejected "
                      f"{((true_d2 > gate) & (true_d2 <= new)).sum()}, "
                      f"new {(true_d2 > new).sum()}; "
                      f"a wrong post within the gate: {wrong}; the particle nearest the winner "
                      f"({hd[near]:.1f} deg off): post {idw} at d2 {d2w:.1f}")
            return
        last = t
    print(f"{spec}: no step leaves the best particle more than 10 deg off with ESS < 3")


if __name__ == "__main__":
    for s in sys.argv[2:]:
        main(Path(sys.argv[1]), s)
