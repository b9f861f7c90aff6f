"""ACSLAMFrontierChoice-v0: spaces, masks, macro steps, rewards, seeds, errors."""

import gymnasium as gym
import numpy as np
import pytest
from acslam_gym.agents.baselines import NearestFrontierPolicy, RandomFrontierPolicy
from acslam_gym.envs.frontier_choice import (
    FRONTIER_FEATURES,
    OUTCOMES,
    TEST_MAP_SEEDS,
    TRAIN_MAP_SEEDS,
    VALIDATION_MAP_SEEDS,
    ACSLAMFrontierChoiceEnv,
    ProceduralMapSeeds,
)
from gymnasium.utils.env_checker import check_env

import acslam_gym  # noqa: F401

ID = "ACSLAMFrontierChoice-v0"


def _make(**kw):
    kw.setdefault("map", "small_room")
    return gym.make(ID, **kw)


def test_check_env_gymnasium_and_sb3_on_a_procedural_map():
    sb3_checker = pytest.importorskip("stable_baselines3.common.env_checker")
    env = _make(map="procedural")
    check_env(env.unwrapped, skip_render_check=True)
    sb3_checker.check_env(env, warn=False)
    env.close()


def _assert_masks_match(env, obs, info):
    u = env.unwrapped
    fm = u.frontier_map
    k = u.n_slots
    n = min(len(fm), k)
    mask = obs["frontier_mask"]
    assert mask.dtype == np.int8 and mask.shape == (k,)
    assert np.array_equal(mask, info["action_mask"])
    assert np.array_equal(mask.astype(bool), u.action_masks())
    assert mask.sum() == n and mask[:n].all()  # valid slots first
    assert info["n_frontiers"] == len(fm)
    # every valid slot is a kept frontier, each at most once
    slots = u.slot_frontiers
    assert slots.shape == (n, 2)
    for p in slots:
        assert fm.contains(p)
    assert len({tuple(p) for p in slots}) == n
    # features are the slot's geometry in the robot frame of the estimated pose
    pose = obs["est_pose"].astype(np.float64)
    d = np.hypot(*(slots - pose[:2]).T)
    dist_col = FRONTIER_FEATURES.index("distance")
    np.testing.assert_allclose(obs["frontiers"][:n, dist_col], d, atol=1e-4)
    assert np.all(obs["frontiers"][n:] == 0)
    assert np.all(obs["frontiers"][:n, FRONTIER_FEATURES.index("gain")] >= 0)


def test_masks_match_the_kept_frontiers_and_random_policy_stays_valid():
    env = _make()
    obs, info = env.reset(seed=3)
    _assert_masks_match(env, obs, info)
    policy = RandomFrontierPolicy(seed=3)
    for _ in range(60):
        mask = obs["frontier_mask"].astype(bool)
        assert mask.any(), "the mask is never all False while an action is due"
        a = policy.act(obs)
        assert mask[a]
        obs, reward, term, trunc, info = env.step(a)
        assert info["outcome"] in OUTCOMES
        assert np.isfinite(reward)
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
        _assert_masks_match(env, obs, info)
    assert term, "small_room is explored within 60 macro steps"
    if info["no_frontier"]:
        assert not obs["frontier_mask"].any()
    env.close()


def test_action_space_sample_only_draws_valid_slots():
    env = _make()
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    mask = obs["frontier_mask"].astype(bool)
    draws = {int(env.action_space.sample()) for _ in range(50)}
    assert all(mask[d] for d in draws)
    # an explicit mask works as for Discrete
    assert int(env.action_space.sample(mask=np.eye(env.action_space.n, dtype=np.int8)[0])) == 0
    env.close()


def test_bad_actions_raise_clear_value_errors():
    env = _make(invalid_action="raise")
    obs, _ = env.reset(seed=0)
    k = env.unwrapped.n_slots
    masked = np.flatnonzero(obs["frontier_mask"] == 0)
    assert masked.size, "small_room starts with fewer than K frontiers"
    with pytest.raises(ValueError, match=r"masked slot"):
        env.step(int(masked[0]))
    with pytest.raises(ValueError, match=r"outside the slots"):
        env.step(k)
    with pytest.raises(ValueError, match=r"outside the slots"):
        env.step(-1)
    with pytest.raises(ValueError, match=r"integer slot"):
        env.step(0.5)
    with pytest.raises(ValueError, match=r"integer slot"):
        env.step(np.array([0, 1]))
    env.step(np.int64(0))  # numpy integers and 0-d arrays are fine
    env.close()


def _first_masked(obs):
    masked = np.flatnonzero(obs["frontier_mask"] == 0)
    assert masked.size, "small_room starts with fewer than K frontiers"
    return int(masked[-1])


@pytest.mark.parametrize("mode", ["first", "wrap"])
def test_a_masked_slot_is_replaced_by_a_valid_one_flagged_and_penalised(mode):
    kw = {"noise": "none", "invalid_action_penalty": 2.0}
    if mode != "first":
        kw["invalid_action"] = mode
    env, ref = _make(**kw), _make(noise="none")
    obs, _ = env.reset(seed=1)
    ref.reset(seed=1)
    bad = _first_masked(obs)
    assert env.action_space.contains(bad)
    n_valid = int(obs["frontier_mask"].sum())
    expected = 0 if mode == "first" else bad % n_valid
    obs1, r1, *_, info1 = env.step(bad)
    obs2, r2, *_, info2 = ref.step(expected)  # the replacement, chosen directly
    assert info1["invalid_action"] and info1["requested_slot"] == bad
    assert info1["slot"] == expected
    assert not info2["invalid_action"] and info2["requested_slot"] == expected
    np.testing.assert_array_equal(info1["goal"], info2["goal"])
    for key in obs1:
        np.testing.assert_array_equal(obs1[key], obs2[key])
    assert r1 == pytest.approx(r2 - 2.0)
    env.close()
    ref.close()


def test_every_action_the_space_contains_is_accepted_by_step():
    env = _make(noise="none")
    k = env.unwrapped.n_slots
    for a in range(k):
        assert env.action_space.contains(a)
        obs, _ = env.reset(seed=0)
        _obs, _r, _term, _trunc, info = env.step(a)
        assert info["invalid_action"] == (not obs["frontier_mask"][a])
    assert not env.action_space.contains(k)
    env.close()


def test_make_vec_accepts_unmasked_random_actions():
    envs = gym.make_vec(ID, num_envs=2, vectorization_mode="sync", map="small_room",
                        noise="none")
    obs, _ = envs.reset(seed=0)
    plain = gym.spaces.MultiDiscrete([envs.unwrapped.single_action_space.n] * 2, seed=0)
    flagged = 0
    for _ in range(6):
        obs, reward, term, trunc, info = envs.step(plain.sample())
        assert np.isfinite(reward).all()
        flagged += int(np.sum(info["invalid_action"][info["_invalid_action"]]))
        assert envs.single_observation_space["frontier_mask"].contains(obs["frontier_mask"][0])
    assert flagged > 0, "random slots of 8 hit masked ones on small_room"
    envs.close()


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["PPO", "A2C", "DQN"])
def test_plain_sb3_algorithms_learn_on_the_env(algo):
    sb3 = pytest.importorskip("stable_baselines3")
    import torch

    torch.set_num_threads(1)
    env = _make(noise="none")
    kwargs = {
        "PPO": {"n_steps": 64, "batch_size": 32, "n_epochs": 1},
        "A2C": {"n_steps": 16},
        "DQN": {"learning_starts": 32, "buffer_size": 512, "train_freq": 4},
    }[algo]
    model = getattr(sb3, algo)("MultiInputPolicy", env, seed=0, **kwargs)
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    obs, _ = env.reset(seed=5)
    action, _ = model.predict(obs, deterministic=True)
    _obs, reward, *_ = env.step(action)  # a trained plain policy's action is accepted
    assert np.isfinite(reward)
    env.close()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_slots": 0}, "n_slots"),
        ({"distance_cost": -1.0}, "distance_cost"),
        ({"macro_step_budget": 0}, "macro_step_budget"),
        ({"replan": "never"}, "replan"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"map_resolution": 0.0}, "map_resolution"),
        ({"invalid_action": "ignore"}, "invalid_action"),
        ({"invalid_action_penalty": -1.0}, "invalid_action_penalty"),
    ],
)
def test_bad_arguments_raise_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ACSLAMFrontierChoiceEnv(map="small_room", **kwargs)


def test_reward_is_new_area_minus_distance_and_collision_costs():
    env = _make(distance_cost=0.3, collision_penalty=0.5, record_trace=True)
    obs, info = env.reset(seed=1)
    collisions = info["collisions"]
    for _ in range(5):
        obs, reward, term, trunc, info = env.step(NearestFrontierPolicy().act(obs))
        new_coll = info["trace"]["collisions"]
        n_new = int(np.count_nonzero(np.diff(np.concatenate([[collisions], new_coll]))))
        expected = info["new_area_m2"] - 0.5 * n_new - 0.3 * info["distance_m"]
        assert reward == pytest.approx(expected, abs=1e-9)
        assert info["control_steps"] == len(info["trace"]["coverage"]) >= 1
        collisions = info["collisions"]
        if term or trunc:
            break
    env.close()


def test_control_step_budget_truncates_mid_macro_step():
    env = _make(max_control_steps=30)
    obs, info = env.reset(seed=0)
    while True:
        obs, _r, term, trunc, info = env.step(0)
        if term or trunc:
            break
    assert trunc and not term
    assert info["total_control_steps"] == 30
    assert info["outcome"] == "time_limit"
    assert obs["budget_used"][0] == pytest.approx(1.0)
    env.close()


def test_nearest_slot_with_update_replanning_reproduces_the_scripted_explorer():
    """Composition check: the macro env drives exactly like FrontierExplorer when the agent
    always picks slot 0 and re-decides at every frontier update."""
    from acslam_gym.agents.explorer import FrontierExplorer

    n = 400
    low = gym.make("ACSLAMExplore-v0", map="small_room")
    obs, info = low.reset(seed=5)
    explorer = FrontierExplorer.for_env(low)
    explorer.reset()
    ref_cov, ref_path = [info["coverage"]], [info["path_length"]]
    ref_pose = [np.asarray(info["true_pose"], dtype=np.float64)]
    for _ in range(n):
        a = explorer.act(obs)
        if explorer.done:
            break
        obs, _r, term, trunc, info = low.step(a)
        ref_cov.append(info["coverage"])
        ref_path.append(info["path_length"])
        ref_pose.append(np.asarray(info["true_pose"], dtype=np.float64))
        if term or trunc:
            break
    env = _make(replan="update", record_trace=True)
    obs, info = env.reset(seed=5)
    cov, path = list(info["trace"]["coverage"]), list(info["trace"]["path_length"])
    pose = list(info["trace"]["true_pose"])
    while len(cov) < len(ref_cov):
        obs, _r, term, trunc, info = env.step(0)
        cov += list(info["trace"]["coverage"])
        path += list(info["trace"]["path_length"])
        pose += list(info["trace"]["true_pose"])
        if term or trunc:
            break
    m = min(len(cov), len(ref_cov))
    assert m >= min(len(ref_cov), 100)
    assert len(pose) == len(cov)
    assert cov[:m] == ref_cov[:m]
    assert path[:m] == ref_path[:m]
    np.testing.assert_array_equal(np.array(pose[:m]), np.array(ref_pose[:m]))
    low.close()
    env.close()


def test_episode_ends_when_no_frontier_is_left():
    env = _make()
    obs, info = env.reset(seed=2)
    while True:
        obs, _r, term, trunc, info = env.step(0)
        if term or trunc:
            break
        assert obs["frontier_mask"].any()
    assert term
    assert info["no_frontier"] or info["outcome"] == "coverage"
    assert info["coverage"] > 0.9
    env.close()


def test_seed_ranges_are_disjoint_and_procedural_map_seeds_wrapper():
    ranges = sorted([TRAIN_MAP_SEEDS, VALIDATION_MAP_SEEDS, TEST_MAP_SEEDS])
    for (lo0, hi0), (lo1, _hi1) in zip(ranges, ranges[1:], strict=False):
        assert lo0 < hi0 <= lo1
    env = ProceduralMapSeeds(_make(map="procedural"), 10, 20)
    seeds = [env.reset(seed=s)[1]["map_seed"] for s in (0, 1, 0)]
    assert all(10 <= s < 20 for s in seeds) and seeds[0] == seeds[2]
    assert env.reset(options={"map_seed": 77})[1]["map_seed"] == 77
    cyc = ProceduralMapSeeds(_make(map="procedural"), 5, 7, mode="cycle")
    assert [cyc.reset(seed=0)[1]["map_seed"] for _ in range(3)] == [5, 6, 5]
    with pytest.raises(ValueError, match="procedural"):
        ProceduralMapSeeds(_make(), 0, 10)
    with pytest.raises(ValueError, match="low"):
        ProceduralMapSeeds(_make(map="procedural"), 5, 5)
    env.close()
    cyc.close()


def test_render_shows_frontiers_and_is_an_rgb_array():
    env = _make(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    ov = env.unwrapped.explore_env.unwrapped.overlay_sources.collect()
    assert ov.frontiers is not None and ov.slots is not None
    env.close()


def test_env_card_docstring_sections():
    doc = ACSLAMFrontierChoiceEnv.__doc__
    for section in ("## Description", "## Action Space", "## Observation Space", "## Rewards",
                    "## Starting State", "## Episode End", "## Arguments", "## Version History"):
        assert section in doc


def test_a_start_facing_walls_turns_round_before_it_gives_up():
    # map seed 2000026 starts the robot in a corner facing the walls: its first scan has no
    # free beam and the grid's boundary lies at the robot, so no frontier is found; the
    # explorer turns on the spot (half a turn) before it decides there is nothing to explore
    env = gym.make("ACSLAMFrontierChoice-v0", map="procedural")
    try:
        obs, info = env.reset(seed=26, options={"map_seed": 2000026})
        assert info["control_steps"] > 1  # the turn on the spot ran first
        assert env.unwrapped.action_masks().any()
        _, _, terminated, _, info = env.step(int(np.flatnonzero(env.unwrapped.action_masks())[0]))
        assert info["control_steps"] >= 1
    finally:
        env.close()
