"""acslam_gym.scripts.soak on a few steps."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
from acslam_gym.scripts import soak


def test_soak_tiny(tmp_path, capsys):
    assert soak.main(["--steps", "120", "--check-every", "20", "--warmup", "20",
                      "--reset-every", "50", "--out", str(tmp_path)]) == 0
    r = json.loads((tmp_path / "soak.json").read_text())
    assert r["complete"] and r["steps_done"] == 120
    assert r["episodes"] >= 3 and r["checks"]["checks"] == 6
    assert r["checks"]["nan_poses"] == 0 and r["checks"]["non_pd"] == 0
    assert r["rss_kib_after_warmup"] > 0 and r["rss_kib_end"] > 0
    assert "soak:" in capsys.readouterr().out


def test_check_filter_flags_bad_covariances():
    from acslam_gym.slam import SLAMParams, make_filter

    f = make_filter("acslam", SLAMParams.paper(), rng=np.random.default_rng(0))
    f.step(np.array([0.01, 0.0, 0.0]), [0.5, 0.7], [0.1, -0.3])
    ok = soak.check_filter(f)
    assert ok["checked"] > 0 and ok["non_pd"] == 0 and ok["nan_landmarks"] == 0
    cov = np.array(f._ps.covariances)
    cov[0, 0] = [[1.0, 0.0], [0.0, -1.0]]
    mu = np.array(f._ps.means)
    mu[1, 0, 0] = np.nan
    fake = SimpleNamespace(_ps=SimpleNamespace(poses=f._ps.poses, counts=f._ps.counts,
                                               max_count=f._ps.max_count, means=mu,
                                               covariances=cov))
    bad = soak.check_filter(fake)
    assert bad["non_pd"] == 1 and bad["nan_landmarks"] == 1
