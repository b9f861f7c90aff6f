"""The runs of commit 68ee48c's ``acslam table1`` for the four paper filters only.

    python old_side.py CHECKOUT SEED RUNS OUT

with CHECKOUT a checkout of commit 68ee48c (installed in the interpreter's environment):
env seeds SEED..SEED+RUNS-1, each run recorded and filtered as that commit's
``reproduce_table1.run_one`` does it (``record_tour``, then the filter of index k of its
``ALL`` with ``numpy.random.default_rng([SEED, i, k])``), but without the four variants
(``*_equal``, ``acslam_fixed``) that follow the paper filters in ``ALL``, so the four errors
are those of ``acslam table1 --seed SEED --seeds RUNS`` at that commit. One JSON line per
run in OUT/runs.jsonl (a run already there is skipped, so an interrupted run resumes), then
OUT/table1.json, which ``acslam table1 --seed SEED --seeds RUNS --against OUT/table1.json``
reads.
"""
import json
import sys
import time
from pathlib import Path

import numpy as np

checkout, seed, runs, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), Path(sys.argv[4])
sys.path.insert(0, checkout)
from acslam_gym.envs.recording import record_tour  # noqa: E402
from acslam_gym.scripts import reproduce_table1 as t1  # noqa: E402

from acslam_gym.slam import make_filter, run_filter_on_log  # noqa: E402

out.mkdir(parents=True, exist_ok=True)
params = t1.table1_params(1, None)
lines = out / "runs.jsonl"
done = set()
if lines.exists():
    done = {json.loads(line)["i"] for line in lines.read_text().splitlines() if line.strip()}
with lines.open("a") as fh:
    for i in range(runs):
        if i in done:
            continue
        t0 = time.time()
        log = record_tour("case1", "paper", seed=seed + i, steps=1500,
                          env_kwargs={"world_config": t1.world_config(params)})
        recs = {}
        for k, name in enumerate(t1.FILTERS):
            assert t1.ALL[k] == name
            rng = np.random.default_rng([seed, i, k])
            filt = make_filter(name, params, rng=rng, initial_pose=log.initial_pose())
            rec = t1.run_record(log, run_filter_on_log(filt, log, rng=rng),
                                filt.operation_counts)
            recs[name] = {"env_seed": seed + i, "run": i,
                          "mean_position_error_px": rec["mean_position_error_px"],
                          "final_landmarks": rec["final_landmarks"]}
        fh.write(json.dumps({"i": i, "env_seed": seed + i, "filters": recs}) + "\n")
        fh.flush()
        print(i, f"{time.time() - t0:.1f} s",
              {n: round(r["mean_position_error_px"], 2) for n, r in recs.items()}, flush=True)
rows = sorted((json.loads(line) for line in lines.read_text().splitlines() if line.strip()),
              key=lambda r: r["i"])
report = {"command": f"old_side.py 68ee48c {seed} {runs} (the four paper filters of "
                     f"acslam table1 --seed {seed} --seeds {runs} at commit 68ee48c)",
          "settings": {"steps": 1500, "heading_noise_rad2": params.var_dtheta,
                       "particle_scale": 1, "seed": seed, "runs": runs},
          "filters": {n: {"runs": [r["filters"][n] for r in rows]} for n in t1.FILTERS}}
(out / "table1.json").write_text(json.dumps(report))
