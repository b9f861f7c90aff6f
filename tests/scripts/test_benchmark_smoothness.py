"""benchmark-exploration reports path smoothness (heading change per metre and path length)
per run, per map family, per map and paired, and records its backend."""

import json

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.explorer import FrontierExplorer, run_episode
from acslam_gym.scripts import benchmark_exploration

import acslam_gym  # noqa: F401
from acslam_gym.paths import path_smoothness

BUDGET = 120


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("smooth")
    assert benchmark_exploration.main([
        "--seeds", "2", "--maps", "sparse", "--max-steps", str(BUDGET), "--workers", "1",
        "--policies", "frontier_explorer,nearest", "--out", str(out),
    ]) == 0
    return json.loads((out / "results.json").read_text()), (out / "results.md").read_text()


def test_heading_change_of_the_scripted_explorer_is_its_episodes(results):
    res, _md = results
    runs = {(r["policy"], r["seed"]): r for r in res["runs"]}
    for seed in (0, 1):
        env = gym.make("ACSLAMExplore-v0", map="sparse", noise="paper", max_steps=BUDGET)
        ep = run_episode(env, FrontierExplorer.for_env(env), seed=seed, max_steps=BUDGET,
                         stop_on_terminated=True)
        env.close()
        run = runs[("frontier_explorer", seed)]
        assert run["heading_change_rad"] == ep.smoothness.heading_change_rad
        assert run["heading_change_per_m"] == pytest.approx(ep.smoothness.heading_change_per_m)
        assert run["path_length_m"] == pytest.approx(ep.path_length_m)


def test_heading_change_of_a_frontier_choice_run_is_its_trace():
    job = {"policy": "nearest", "map": "sparse", "seed": 0, "map_seed": None,
           "noise": "paper", "max_control_steps": BUDGET, "curve_every": 10, "path_bin": 0.5,
           "models": {}}
    run = benchmark_exploration.run_episode(job)
    env = gym.make("ACSLAMFrontierChoice-v0", map="sparse", noise="paper",
                   max_control_steps=BUDGET, record_trace=True, max_steps=None)
    obs, info = env.reset(seed=0)
    poses = list(info["trace"]["true_pose"])
    from acslam_gym.agents.baselines import make_baseline

    policy = make_baseline("nearest")
    while True:
        obs, _r, term, trunc, info = env.step(policy.act(obs))
        poses += list(info["trace"]["true_pose"])
        if term or trunc:
            break
    env.close()
    assert len(poses) == run["control_steps"] + 1  # the reset's pose, then one per step
    sm = path_smoothness(np.array(poses))
    assert run["heading_change_rad"] == sm.heading_change_rad > 0
    assert run["heading_change_per_m"] == pytest.approx(sm.heading_change_per_m)
    # the env integrates the path over its physics substeps: the same within 0.1 %
    assert sm.length_m == pytest.approx(run["path_length_m"], rel=1e-3)


def test_smoothness_is_summarised_per_family_map_and_pair(results):
    res, md = results
    for name, p in res["policies"].items():
        for scope in (p, p["per_family"]["case_ii"], p["per_map"]["sparse"]):
            entry = scope["heading_change_per_m"]
            assert len(entry["per_seed"]) == 2, name
            assert entry["mean"] == pytest.approx(np.mean(entry["per_seed"]))
            assert scope["path_length_m"]["mean"] > 0
    d = res["paired"]["nearest"]["heading_change_per_m"]
    a = res["policies"]["nearest"]["heading_change_per_m"]["per_seed"]
    b = res["policies"]["frontier_explorer"]["heading_change_per_m"]["per_seed"]
    assert d["mean"] == pytest.approx(np.mean(np.subtract(a, b)))
    assert "| heading change (rad/m) |" in md
    assert md.count("heading change (rad/m)") == 4  # all maps, the family, the map, paired


def test_the_local_backend_is_recorded_without_a_ray_address(results):
    res, md = results
    assert res["config"]["backend"] == "local" and res["config"]["ray_address"] is None
    assert len(res["machine"]["load_average_start"]) == 3
    assert "backend local; load average" in md


def test_model_paths_are_recorded_relative_to_the_working_directory(tmp_path, monkeypatch):
    model = tmp_path / "agents" / "models" / "m.zip"
    model.parent.mkdir(parents=True)
    model.write_bytes(b"")
    monkeypatch.chdir(tmp_path)
    assert benchmark_exploration._shown(model) == "agents/models/m.zip"
    monkeypatch.chdir(model.parent)
    assert benchmark_exploration._shown(tmp_path / "other.zip") == str(tmp_path / "other.zip")
