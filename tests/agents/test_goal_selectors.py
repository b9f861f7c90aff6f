"""ExplorerCore's goal-selection hook: selectors, GoalChoice, begin / send, request_choice."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.explorer import FrontierExplorer, run_episode

import acslam_gym  # noqa: F401  (registers the env ids)
from acslam_gym.explore import (
    CHOICE_REASONS,
    GoalChoice,
    GreedyGainSelector,
    RandomSelector,
    explore_params_for_world,
    nearest_selector,
    run_step,
    straight_line_selector,
)


def make_env(map_name="small_room"):
    return gym.make("ACSLAMExplore-v0", map=map_name, noise="none", coverage_threshold=1.0)


class Recorder:
    """Wraps a selector and keeps every choice it was asked."""

    def __init__(self, inner):
        self.inner = inner
        self.choices: list[GoalChoice] = []

    def __call__(self, choice):
        self.choices.append(choice)
        return self.inner(choice)


def test_choices_are_in_the_papers_order_and_the_nearest_is_candidate_zero():
    env = make_env()
    rec = Recorder(nearest_selector)
    explorer = FrontierExplorer.for_env(env, selector=rec)
    result = run_episode(env, explorer, seed=0, max_steps=600)
    assert result.coverage >= 0.95 and rec.choices
    for c in rec.choices:
        assert c.reason in CHOICE_REASONS
        assert len(c) >= 1
        turn = explorer.params.turn_cost
        reach = (c.path_distances + turn * np.abs(c.bearings))[c.reachable]
        assert np.all(np.diff(reach) >= -1e-12), "reachable candidates by path and turn cost"
        assert np.all(c.reachable[: reach.size]), "unreachable candidates last"
        np.testing.assert_allclose(
            c.distances, np.hypot(*(c.frontiers - c.pose[:2]).T), atol=1e-12
        )
    assert rec.choices[0].reason == "start"
    env.close()


@pytest.mark.parametrize(
    "selector", [straight_line_selector, RandomSelector(0), GreedyGainSelector(1.0)]
)
def test_every_selector_explores_the_small_room(selector):
    env = make_env()
    explorer = FrontierExplorer.for_env(env, selector=selector, rechoose="event")
    result = run_episode(env, explorer, seed=0, max_steps=1500)
    assert result.coverage >= 0.95
    assert result.collisions == 0
    env.close()


def test_selector_choices_follow_their_rule():
    env = make_env()
    rec = Recorder(nearest_selector)
    run_episode(env, FrontierExplorer.for_env(env, selector=rec), seed=1, max_steps=300)
    many = [c for c in rec.choices if len(c) >= 3]
    assert many
    gain = GreedyGainSelector(1.0)
    for c in many:
        assert straight_line_selector(c) == int(np.argmin(c.distances))
        g = gain.gains(c)
        assert g.shape == (len(c),) and np.all(g >= 0) and np.all(g <= np.pi + 1e-9)
        cost = np.maximum(np.where(c.reachable, c.path_distances, c.distances), 0.25)
        assert gain(c) == int(np.argmax(g / cost))
        assert 0 <= RandomSelector(3)(c) < len(c)
    env.close()


@pytest.mark.parametrize("bad", [-1, 99, 0.5, True, None])
def test_a_selector_returning_a_bad_index_raises(bad):
    env = make_env()
    explorer = FrontierExplorer.for_env(env, selector=lambda c: bad)
    obs, _ = env.reset(seed=0)
    explorer.reset()
    with pytest.raises(ValueError, match="candidate index"):
        for _ in range(60):
            obs, *_ = env.step(explorer.act(obs))
    env.close()


def test_begin_yields_the_choice_and_request_choice_keeps_the_stall_count():
    env = make_env()
    explorer = FrontierExplorer.for_env(env)
    core = explorer.core
    obs, _ = env.reset(seed=0)
    explorer.reset()
    for _ in range(40):  # past the look-around turn
        obs, *_ = env.step(explorer.act(obs))
    assert core.goal is not None
    goal, stall = core.goal, core.state.stall_count
    core.request_choice()
    gen = core.begin(obs["est_pose"], obs["est_landmarks"], obs["scan"],
                     explorer.beam_angles, explorer.max_range,
                     landmarks_mask=obs["est_landmarks_mask"].astype(bool))
    choice = next(gen)
    assert choice.reason in ("request", "update", "reached", "covered")
    same = int(np.argmin(np.hypot(*(choice.frontiers - goal).T)))
    cmd = run_step(_resume(gen, same), nearest_selector)
    if choice.reason == "request" and np.allclose(choice.frontiers[same], goal):
        np.testing.assert_array_equal(core.goal, goal)
        assert cmd.state.stall_count in (0, stall + 1)  # progress resets it, else it counts on
    env.close()


def _resume(gen, k):
    """A generator that continues ``gen`` after answering its pending choice with ``k``."""
    try:
        choice = gen.send(k)
        while True:
            k = yield choice
            choice = gen.send(k)
    except StopIteration as stop:
        return stop.value


def test_the_factory_is_the_one_both_adapters_use():
    env = make_env()
    cfg = env.unwrapped.world_config
    p = explore_params_for_world(cfg)
    assert FrontierExplorer.for_env(env).params == p
    choice_env = gym.make("ACSLAMFrontierChoice-v0", map="small_room", noise="none")
    assert choice_env.unwrapped.explore_params == p
    assert p.use_planner and p.grid_finish and p.initial_turn == 0.0
    env.close()
    choice_env.close()
