"""FrontierExplorer: the paper's explorer as a policy on ACSLAMExplore-v0."""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.explorer import (
    OBSERVATION_KEYS,
    EpisodeResult,
    FrontierExplorer,
    run_episode,
)

import acslam_gym  # noqa: F401  (registers the env ids)
from acslam_gym.explore import ExploreParams
from acslam_gym.maps import MapSpec, box_walls

COVERAGE_TARGET = 0.95


def make_env(map_name="small_room", noise="none", **kw):
    return gym.make("ACSLAMExplore-v0", map=map_name, noise=noise, coverage_threshold=1.0,
                    **kw)


def jittered_start(spec: MapSpec, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    d = np.concatenate([rng.uniform(-0.05, 0.05, 2), rng.uniform(-0.5, 0.5, 1)])
    return np.asarray(spec.start_pose) + d


# ---------------------------------------------------------------------- construction
def test_for_env_reads_the_configuration_not_the_state():
    env = make_env()
    ex = FrontierExplorer.for_env(env)  # before any reset: there is no state to read
    cfg = env.unwrapped.world_config
    np.testing.assert_array_equal(ex.beam_angles, cfg.lidar.angles)
    assert ex.max_range == cfg.lidar.max_range
    assert ex.v_max == cfg.robot.v_max and ex.omega_max == cfg.robot.omega_max
    assert ex.params.v_max == cfg.robot.v_max and ex.params.dt == cfg.dt
    assert ex.params.robot_radius == cfg.robot.radius
    assert ex.params.use_planner
    env.close()


def test_given_params_are_limited_to_the_robot():
    p = ExploreParams.paper(1.10, v_max=2.0, omega_max=9.0, alpha=0.5)
    ex = FrontierExplorer(np.linspace(-1, 1, 11), 1.10, v_max=0.4, omega_max=1.5, params=p)
    assert ex.params.v_max == 0.4 and ex.params.omega_max == 1.5 and ex.params.alpha == 0.5


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_range": 0.0}, "max_range"),
        ({"v_max": -1.0}, "v_max"),
        ({"omega_max": math.nan}, "omega_max"),
        ({"dt": 0.0}, "dt"),
        ({"beam_angles": [0.0]}, "beam_angles"),
        ({"field_grid": (0.5, 1)}, "field_grid"),
    ],
)
def test_constructor_rejects_bad_values(kwargs, match):
    args = {"beam_angles": np.linspace(-1, 1, 11), "max_range": 1.1, "v_max": 0.4,
            "omega_max": 1.5}
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        FrontierExplorer(args.pop("beam_angles"), args.pop("max_range"), **args)


def test_for_env_needs_a_world_config():
    with pytest.raises(ValueError, match="world_config"):
        FrontierExplorer.for_env(object())


# ---------------------------------------------------------------------- the policy API
def _observations(n=40, seed=0):
    env = make_env()
    policy = FrontierExplorer.for_env(env)
    obs, _ = env.reset(seed=seed)
    policy.reset()
    out = [obs]
    for _ in range(n):
        obs, *_ = env.step(policy.act(obs))
        out.append(obs)
    env.close()
    return out, env


def test_act_returns_a_normalised_float32_action():
    obs_seq, env = _observations(30)
    ex = FrontierExplorer.for_env(env)
    ex.reset()
    for obs in obs_seq:
        a = ex.act(obs)
        assert a.dtype == np.float32 and a.shape == (2,)
        assert np.all(np.abs(a) <= 1.0) and env.action_space.contains(a)
    cmd = ex.last_command
    assert cmd is not None
    np.testing.assert_allclose(a, [cmd.v / ex.v_max, cmd.omega / ex.omega_max], rtol=1e-6)


def test_reads_only_the_estimate_and_the_scan():
    """Same actions from the observation's three keys alone: no truth, no raw landmarks."""
    obs_seq, env = _observations(40)
    full = FrontierExplorer.for_env(env)
    only = FrontierExplorer.for_env(env)
    full.reset()
    only.reset()
    for obs in obs_seq:
        m = obs["est_landmarks_mask"].astype(bool)
        minimal = {
            "est_pose": obs["est_pose"].copy(),
            "est_landmarks": obs["est_landmarks"][m].copy(),  # no mask: all rows used
            "scan": obs["scan"].copy(),
        }
        np.testing.assert_array_equal(full.act(obs), only.act(minimal))
    assert set(OBSERVATION_KEYS) == set(minimal)


def test_missing_keys_and_bad_scans_are_named():
    ex = FrontierExplorer(np.linspace(-1, 1, 11), 1.1, v_max=0.4, omega_max=1.5)
    with pytest.raises(ValueError, match="est_pose"):
        ex.act({"scan": np.ones(11), "est_landmarks": np.zeros((0, 2))})
    with pytest.raises(ValueError, match="scan"):
        ex.act({"scan": np.ones(5), "est_landmarks": np.zeros((0, 2)),
                "est_pose": np.zeros(3)})


def test_predict_matches_act():
    obs_seq, env = _observations(40)
    a = FrontierExplorer.for_env(env)
    b = FrontierExplorer.for_env(env)
    a.reset()
    b.reset()
    state = object()
    for k, obs in enumerate(obs_seq):
        action, st = b.predict(obs, state=state, episode_start=np.array([k == 0]))
        assert st is state
        np.testing.assert_array_equal(a.act(obs), action)
    # episode_start resets: the same first observation gives the same first action again
    first = b.predict(obs_seq[0], episode_start=True)[0]
    a.reset()
    np.testing.assert_array_equal(a.act(obs_seq[0]), first)


# ---------------------------------------------------------------------- runs
@pytest.mark.parametrize("noise, seed", [("none", 0), ("none", 1), ("none", 2), ("paper", 0),
                                         ("paper", 1)])
def test_explores_the_small_room_until_no_frontier_is_left(noise, seed):
    env = make_env(noise=noise, max_episode_steps=2500)
    ex = FrontierExplorer.for_env(env)
    spec = env.unwrapped.map_spec
    r = run_episode(env, ex, seed=seed, options={"start_pose": jittered_start(spec, seed)})
    env.close()
    assert r.done and ex.done and r.frontiers_left == 0, r
    assert r.coverage >= COVERAGE_TARGET
    assert r.collisions == 0
    assert not r.truncated and r.steps < 2500
    assert r.steps_to(0.9) is not None and r.steps_to(0.9) <= r.steps
    np.testing.assert_array_equal(ex.act({"est_pose": np.zeros(3), "scan": np.ones(181),
                                          "est_landmarks": np.zeros((0, 2))}), [0.0, 0.0])


def test_seeded_runs_are_identical():
    traces = []
    for _ in range(2):
        env = make_env(noise="paper", max_episode_steps=150)
        r = run_episode(env, FrontierExplorer.for_env(env), seed=7)
        traces.append(r.trace)
        env.close()
    for key in traces[0]:
        np.testing.assert_array_equal(traces[0][key], traces[1][key])


def test_enclosed_start_ends_cleanly():
    """A box around the start: no beam reaches maximum range, so no beam frontier, and the
    grid's boundary has no cell the robot could stand in to look: it turns half round once
    (the scan has not seen behind it), then it is done."""
    spec = MapSpec(name="enclosed", size=(2.0, 2.0), walls=box_walls(0.6, 0.6, 1.4, 1.4),
                   landmarks=np.zeros((0, 3)), start_pose=(1.0, 1.0, 0.3))
    env = make_env(map_name=spec, max_episode_steps=100)
    ex = FrontierExplorer.for_env(env)
    assert ex.params.grid_finish and ex.params.initial_turn == 0.0
    r = run_episode(env, ex, seed=0)
    turn_steps = math.ceil(math.pi / (ex.omega_max * ex.params.dt))
    assert turn_steps <= r.steps <= turn_steps + 2
    assert r.done and r.frontiers_left == 0 and r.collisions == 0
    assert ex.state.events == ("done",) and r.path_length_m < 1e-3
    env.close()
    # with the look-around it turns behind itself first, then finds nothing to explore
    env = make_env(map_name=spec, max_episode_steps=100)
    ex = FrontierExplorer.for_env(env, params=replace(ex.params, initial_turn=math.pi))
    r = run_episode(env, ex, seed=0)
    turn_steps = math.ceil(math.pi / (ex.omega_max * ex.params.dt))
    assert turn_steps <= r.steps <= turn_steps + 2
    assert r.done and r.frontiers_left == 0 and r.collisions == 0
    assert ex.state.events == ("done",) and r.path_length_m < 1e-3
    obs, _ = env.reset(seed=0)
    ex.reset()
    assert not ex.done
    np.testing.assert_array_equal(ex.act(obs), [0.0, 1.0])  # turning on the spot
    env.close()


def test_run_episode_step_cap_and_result_helpers():
    env = make_env(max_episode_steps=1000)
    r = run_episode(env, FrontierExplorer.for_env(env), seed=0, max_steps=25)
    env.close()
    assert isinstance(r, EpisodeResult)
    assert r.steps == 25 and not r.done and r.trace["coverage"].shape == (25,)
    assert r.frontiers_left > 0
    assert r.steps_to(2.0) is None and r.path_to(2.0) is None
    assert r.steps_to(0.0) == 1
    assert r.cpu_time_s >= 0 and r.wall_time_s >= r.policy_time_s
    with pytest.raises(ValueError, match="max_steps"):
        run_episode(env, FrontierExplorer.for_env(env), max_steps=-1)


def test_run_episode_hooks_act_on_reset_and_return():
    """The shared loop's hooks: ``act(obs, info)`` replaces ``policy.act`` and sees the
    latest info, ``on_reset`` runs once with the reset's info, ``callback`` after every
    step, and ``episode_return`` is the sum of the rewards; a policy without ``reset``
    (an SB3 model) is fine."""
    env = gym.make("ACSLAMFrontierChoice-v0", map="small_room", max_steps=4)
    seen_infos, resets, steps = [], [], []

    class Model:  # an SB3-like model: predict only, no reset, no done
        def predict(self, obs, action_masks=None, deterministic=True):
            return int(np.flatnonzero(action_masks)[0]), None

    model = Model()

    def act(obs, info):
        seen_infos.append(info)
        return model.predict(obs, action_masks=info["action_mask"].astype(bool))[0]

    r = run_episode(env, model, seed=0, act=act, stop_on_terminated=True,
                    on_reset=lambda obs, info: resets.append(info["outcome"]),
                    callback=lambda step, obs, info: steps.append(step))
    assert resets == ["reset"] and steps == list(range(1, r.steps + 1))
    assert r.steps == len(seen_infos) and seen_infos[0]["outcome"] == "reset"
    assert r.truncated or r.terminated
    assert r.trace["coverage"].shape == (r.steps,)
    # the return is what the env paid: replay the same actions by hand
    total, info = 0.0, env.reset(seed=0)[1]
    for _ in range(r.steps):
        _o, rew, _term, _trunc, info = env.step(int(np.flatnonzero(info["action_mask"])[0]))
        total += float(rew)
    assert r.episode_return == total and np.isfinite(total)


def test_run_episode_stop_hook_and_caught_errors_end_the_run_with_a_reason():
    """``stop(steps, elapsed)`` is asked before every step and its reason ends the run; an
    exception of a ``catch`` type raised by a step ends it with ``error`` and the steps that
    finished (the real robot's budget and device failures); others propagate."""
    env = make_env()
    asked = []

    def stop(steps, elapsed):
        asked.append((steps, elapsed))
        return "budget" if steps >= 3 else None

    r = run_episode(env, FrontierExplorer.for_env(env), seed=0, stop=stop)
    assert r.stop_reason == "budget" and r.error is None and r.steps == 3
    assert [s for s, _ in asked] == [0, 1, 2, 3]
    assert all(e >= 0.0 for _, e in asked)

    class DeviceGone(RuntimeError):
        pass

    class Failing(gym.Wrapper):
        def step(self, action):
            if self.n == 2:
                raise DeviceGone("laser stopped answering")
            self.n += 1
            return self.env.step(action)

        def reset(self, **kw):
            self.n = 0
            return self.env.reset(**kw)

    failing = Failing(env)
    r = run_episode(failing, FrontierExplorer.for_env(env), seed=0, catch=(DeviceGone,))
    assert r.error == "DeviceGone: laser stopped answering" and r.stop_reason is None
    assert r.steps == 2 and r.trace["coverage"].shape == (2,)
    with pytest.raises(DeviceGone):
        run_episode(failing, FrontierExplorer.for_env(env), seed=0)
    env.close()


# ---------------------------------------------------------------------- drawing
def test_overlay_is_published_and_rendered():
    env = make_env(render_mode="rgb_array", max_episode_steps=100)
    ex = FrontierExplorer.for_env(env, field_grid=(0.5, 5))
    assert ex.render_overlay() is None  # no state yet
    ex.attach_overlay(env)
    assert any(s is ex for s in env.unwrapped.overlay_sources)
    r = run_episode(env, ex, seed=0, max_steps=30)
    assert r.steps == 30
    ov = ex.render_overlay()
    assert ov.frontiers.ndim == 2 and ov.frontiers.shape[1] == 2
    assert ov.goal is not None and ov.field.shape == (25, 4)
    assert np.all(np.isfinite(ov.field))
    merged = env.unwrapped.overlay_sources.collect()
    for key in ("particles", "est_pose", "est_path", "est_landmarks", "frontiers"):
        assert getattr(merged, key) is not None  # the SLAM layer's and the explorer's
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    # the goal is drawn in the goal colour somewhere on the map
    from acslam_gym import render

    x_panel = env.unwrapped._renderer.panel_rect[0]
    assert (img[:, :x_panel] == render.GOAL).all(axis=-1).any()
    ex.attach_overlay(env, field=False)
    assert ex.render_overlay().field is None
    ex.reset()  # no state yet: nothing drawn
    assert ex.render_overlay() is None
    ex.attach_overlay(None)
    assert not any(s is ex for s in env.unwrapped.overlay_sources)
    env.close()
