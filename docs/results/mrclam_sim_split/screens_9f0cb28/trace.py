"""The steps with measurements of one replay: the odometry's and the best particle's heading
error (deg) before and after the step, the ESS and the observations (true id, range,
bearing): ``python trace.py RUNS_DIR RECORDING ROBOT FILTER SEED UNTIL_S``."""
import sys
from pathlib import Path

import numpy as np

from acslam_gym.angles import wrap_angle
from acslam_gym.slam import make_filter, run_filter_on_log
from acslam_gym.slam.replay import load_log

runs_dir, rec, robot = Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
name, seed, until = sys.argv[4], int(sys.argv[5]), float(sys.argv[6])
log, params = load_log("mrclam", runs_dir / f"mrclam-sim-{rec}", robot)
res = run_filter_on_log(make_filter(name, params), log, rng=np.random.default_rng(seed))
truth = log.true_poses
odo = np.zeros_like(truth)  # dead reckoning from the true start
odo[0] = truth[0]
for t in range(log.n_steps):
    dx, dy, dth = log.odometry[t]
    x, y, th = odo[t]
    odo[t + 1] = (x + dx * np.cos(th) - dy * np.sin(th), y + dx * np.sin(th) + dy * np.cos(th),
                  wrap_angle(th + dth))
err_filter = np.degrees(wrap_angle(res.best[:, 2] - truth[:, 2]))
err_odo = np.degrees(wrap_angle(odo[:, 2] - truth[:, 2]))
for t in np.unique(log.obs_step):
    if t * log.dt > until:
        break
    a, b = log.offsets[t], log.offsets[t + 1]
    seen = " ".join(f"id{int(i)}@{r:.1f}m,{np.degrees(bb):.0f}d" for i, r, bb in
                    zip(log.obs_id[a:b], log.obs_range[a:b], log.obs_bearing[a:b], strict=True))
    print(f"{t * log.dt:6.2f}s odo_err={err_odo[t]:6.1f} filt_err={err_filter[t]:6.1f}->"
          f"{err_filter[t + 1]:6.1f} ess={res.ess[t]:.1f} obs {seen}")
