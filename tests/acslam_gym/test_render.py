"""The renderer and its overlay protocol: frame size, legend, status, particles, ellipses,
slot numbers, colours."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import acslam_gym  # noqa: F401  (registers the env ids)
from acslam_gym import render
from acslam_gym.maps import get_map
from acslam_gym.render import (
    Overlay,
    SceneRenderer,
    attach_overlay,
    detach_overlay,
    ellipse_points,
    merge_overlays,
)


def _pixels(img: np.ndarray, colour, rect=None) -> int:
    if rect is not None:
        x, y, w, h = rect
        img = img[y : y + h, x : x + w]
    return int((img == np.asarray(colour)).all(axis=-1).sum())


def _frame(renderer: SceneRenderer, overlay: Overlay | None = None) -> np.ndarray:
    renderer.draw(np.array([1.0, 1.0, 0.3]), overlay=overlay)
    return renderer.to_array()


def test_merge_overlays_later_layers_win_status_and_text_accumulate():
    a = Overlay(frontiers=np.zeros((2, 2)), goal=np.array([1.0, 1.0]), status={"step": "1"},
                text=["a"])
    b = Overlay(goal=np.array([2.0, 2.0]), status={"ESS": "3.0"}, text=["b"])
    m = merge_overlays([a, None, b])
    assert m.frontiers.shape == (2, 2)
    assert m.goal.tolist() == [2.0, 2.0]
    assert m.status == {"step": "1", "ESS": "3.0"} and m.text == ["a", "b"]
    assert a.status == {"step": "1"}  # inputs untouched
    with pytest.raises(TypeError, match="expected Overlay"):
        merge_overlays([{"goal": (1, 1)}])


def test_attach_overlay_registers_a_source_and_rejects_non_sources():
    env = gym.make("ACSLAMSensors-v0", render_mode="rgb_array")

    class Marker:
        def render_overlay(self):
            return Overlay(goal=np.array([2.5, 2.5]), status={"marker": "on"})

    src = Marker()
    attach_overlay(env, src)
    attach_overlay(env, src)  # once only
    assert sum(s is src for s in env.unwrapped.overlay_sources) == 1
    env.reset(seed=0)
    img = env.render()
    panel_x = env.unwrapped._renderer.panel_rect[0]
    assert _pixels(img[:, :panel_x], render.GOAL) > 20
    assert "marker" in env.unwrapped.overlay_sources.collect().status
    detach_overlay(env, src)
    assert _pixels(env.render()[:, :panel_x], render.GOAL) == 0
    with pytest.raises(TypeError, match="render_overlay"):
        attach_overlay(env, object())
    env.close()


def test_ellipse_points_have_the_two_sigma_half_axes():
    cov = np.array([[[0.04, 0.0], [0.0, 0.01]]])  # sigma 0.2 m along x, 0.1 m along y
    pts = ellipse_points(np.array([[1.0, 2.0]]), cov)[0]
    d = pts - [1.0, 2.0]
    assert np.isclose(np.abs(d[:, 0]).max(), 2 * 0.2, rtol=1e-3)
    assert np.isclose(np.abs(d[:, 1]).max(), 2 * 0.1, rtol=1e-2)
    rot = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    r = ellipse_points(np.zeros((1, 2)), rot @ cov[0] @ rot.T)[0]
    assert np.allclose(np.hypot(r[:, 0], r[:, 1]).max(), 0.4, rtol=1e-2)
    with pytest.raises(ValueError, match="covariances"):
        ellipse_points(np.zeros((2, 2)), cov)


def test_palette_colours_are_distinct():
    layers = [render.ROBOT, render.TRUE_PATH, render.EST, render.PARTICLE, render.FRONTIER,
              render.GOAL, render.LANDMARK]
    assert len(set(layers)) == len(layers)
    assert render.FRONTIER != render.EST_LANDMARK
    assert set(render.OKABE_ITO.values()) >= {render.ROBOT, render.FRONTIER, render.PARTICLE}


def test_fixed_render_size_and_bad_sizes():
    env = gym.make("ACSLAMExplore-v0", render_mode="rgb_array", render_size=(640, 480))
    env.reset(seed=0)
    assert env.render().shape == (480, 640, 3)
    env.close()
    for bad in [(100, 480), (640.5, 480), "640x480", (640,)]:
        with pytest.raises(ValueError, match="render_size"):
            gym.make("ACSLAMSensors-v0", render_size=bad)


def test_frame_size_is_stable_across_procedural_resets():
    env = gym.make("ACSLAMExplore-v0", map="procedural", render_mode="rgb_array")
    shapes, extents = set(), set()
    for seed in range(4):
        env.reset(seed=seed)
        env.step(np.zeros(2, np.float32))
        shapes.add(env.render().shape)
        extents.add(env.unwrapped.map_spec.size)
    assert len(extents) > 1  # the maps differ in size, the frames do not
    assert len(shapes) == 1
    env.close()


def test_legend_and_status_line_are_drawn():
    env = gym.make("ACSLAMExplore-v0", render_mode="rgb_array", render_size=(800, 560))
    env.reset(seed=0)
    for _ in range(15):
        env.step(np.array([0.5, 0.3], np.float32))
    img = env.render()
    r = env.unwrapped._renderer
    labels = [label for label, _ in r.legend]
    for want in ("robot (true)", "particles", "estimated landmark", "true path"):
        assert want in labels
    # every legend colour is present inside the legend box
    for label, colour in r.legend:
        assert _pixels(img, colour, r.legend_rect) > 0, label
    status = env.unwrapped.overlay_sources.collect(env.unwrapped.render_overlay()).status
    assert {"step", "coverage", "pose error", "particles", "ESS"} <= set(status)
    assert status["step"] == "15"
    # the status text is drawn above the legend in the panel (dark pixels)
    x, _, w, _ = r.panel_rect
    top = img[: r.legend_rect[1], x : x + w]
    assert (top.sum(axis=-1) < 150).sum() > 200
    env.close()


def test_particles_are_drawn_at_a_readable_size():
    spec = get_map("case1")
    r = SceneRenderer(spec, size=(900, 620))
    rng = np.random.default_rng(0)
    poses = np.column_stack([rng.uniform(1, 4, 30), rng.uniform(1, 4, 30),
                             rng.uniform(-3, 3, 30)])
    img = _frame(r, Overlay(particles=poses))
    x_panel = r.panel_rect[0]
    # a mark per particle of more than a couple of pixels
    assert _pixels(img[:, :x_panel], render.PARTICLE) >= 30 * 8


def test_landmark_covariance_ellipses_are_drawn():
    spec = get_map("case1")
    r = SceneRenderer(spec, size=(900, 620))
    means = np.array([[2.5, 2.5]])
    x_panel = r.panel_rect[0]
    small = _pixels(_frame(r, Overlay(est_landmarks=means))[:, :x_panel], render.EST_LANDMARK)
    cov = np.array([[[0.04, 0.01], [0.01, 0.02]]])
    big = _pixels(_frame(r, Overlay(est_landmarks=means, est_landmark_covs=cov))[:, :x_panel],
                  render.EST_LANDMARK)
    assert big > small + 100  # the ellipse outline (about 2 * pi * 0.3 m at 100 px/m)


def test_overlay_must_be_an_overlay():
    r = SceneRenderer(get_map("case1"))
    with pytest.raises(TypeError, match="Overlay"):
        r.draw(np.zeros(3), overlay={"goal": (1, 1)})


def test_frontier_choice_frame_numbers_its_slots():
    env = gym.make("ACSLAMFrontierChoice-v0", render_mode="rgb_array")
    obs, _ = env.reset(seed=0)
    img = env.render()
    r = env.unwrapped.explore_env.unwrapped._renderer
    n_valid = int(obs["action_mask"].sum()) if "action_mask" in obs else int(
        env.unwrapped.action_masks().sum())
    assert n_valid >= 1
    assert [t for t, _ in r.labels] == [str(k) for k in range(n_valid)]
    for _, (x, y, w, h) in r.labels:
        box = img[y : y + h, x : x + w]
        assert (box.sum(axis=-1) < 150).sum() >= 4  # the digit's dark pixels
    env.close()
