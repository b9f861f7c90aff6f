"""The benchmark's per-run loop is the shared episode loop
(:func:`acslam_gym.agents.explorer.run_episode`): a run's figures are those of the env
played by hand, on both envs."""

import gymnasium as gym
import numpy as np
from acslam_gym.agents.explorer import FrontierExplorer, run_episode
from acslam_gym.scripts import benchmark_exploration as be

import acslam_gym  # noqa: F401


def _job(policy: str, budget: int) -> dict:
    return {"policy": policy, "map": "small_room", "seed": 0, "map_seed": None,
            "noise": "none", "max_control_steps": budget, "curve_every": 10, "path_bin": 0.5,
            "models": {}}


def test_a_frontier_choice_run_is_the_env_played_macro_step_by_macro_step():
    out = be.run_episode(_job("nearest", 120))
    env = gym.make("ACSLAMFrontierChoice-v0", map="small_room", noise="none",
                   max_control_steps=120, record_trace=True, max_steps=None)
    obs, info = env.reset(seed=0)
    cov = [float(c) for c in info["trace"]["coverage"]]
    macro = 0
    while True:  # the nearest rule: the first valid slot
        obs, _r, term, trunc, info = env.step(int(np.argmax(obs["frontier_mask"])))
        macro += 1
        cov += [float(c) for c in info["trace"]["coverage"]]
        if term or trunc:
            break
    env.close()
    assert out["macro_steps"] == macro and out["control_steps"] == len(cov) - 1
    assert out["coverage_final"] == cov[-1]
    assert out["path_length_m"] == info["path_length"]
    assert out["end"] == ("no_frontier" if info["no_frontier"] else
                          "coverage" if term else "budget")


def test_an_explore_env_run_counts_control_steps_from_the_reset():
    out = be.run_episode(_job("frontier_explorer", 60))
    env = gym.make("ACSLAMExplore-v0", map="small_room", noise="none")
    r = run_episode(env, FrontierExplorer.for_env(env), seed=0, max_steps=60,
                    stop_on_terminated=True)
    env.close()
    assert out["control_steps"] == r.steps and out["macro_steps"] is None
    assert out["coverage_final"] == r.coverage and out["path_length_m"] == r.path_length_m
    assert out["end"] == ("no_frontier" if r.done else "coverage" if r.terminated else "budget")
    assert len(out["curve_steps"]) == 60 // 10 + 1
