"""Frames (swarm_patrol.render): the layout, the colour bar, the airspace, trails, the
heads-up line and the S panel, checked pixel by pixel against what they must show."""

from __future__ import annotations

import numpy as np
import pytest

import swarm_patrol
from swarm_patrol.render import (
    BAR_WIDTH,
    DRONE_COLOURS,
    HUD_HEIGHT,
    PANEL_WIDTH,
    TEXT,
    HeadsUp,
    Renderer,
)
from swarm_patrol.render import ZONE as ZONE_COLOUR

ZONE = ((60.0, 60.0), (90.0, 60.0), (90.0, 90.0), (60.0, 90.0))


def _env(**options):
    return swarm_patrol.parallel_env(render_mode="rgb_array", map_shape=(50, 50), **options)


def _pixel(env, frame: np.ndarray, x: float, y: float) -> np.ndarray:
    """The frame's pixel at map point (x, y), metres."""
    scale = frame.shape[0] - HUD_HEIGHT
    col = int(x / env.config.width * scale)
    row = HUD_HEIGHT + int((1 - y / env.config.height) * scale)
    return frame[row, col].astype(int)


def test_layout_static_and_dynamic() -> None:
    static = _env()
    static.reset(seed=0)
    frame = static.render()
    side = 50 * Renderer(static.config).scale
    assert frame.shape == (HUD_HEIGHT + side, side + BAR_WIDTH, 3)
    dynamic = _env(mode="dynamic")
    dynamic.reset(seed=0)
    assert dynamic.render().shape == (HUD_HEIGHT + side, side + BAR_WIDTH + PANEL_WIDTH, 3)


def test_the_colour_bar_runs_from_the_top_colour_to_the_bottom_one() -> None:
    env = _env()
    env.reset(seed=0)
    frame = env.render()
    renderer = Renderer(env.config)
    side = frame.shape[0] - HUD_HEIGHT
    column = frame[HUD_HEIGHT:, side + 10]
    np.testing.assert_array_equal(column[0], renderer._lut[255])
    np.testing.assert_array_equal(column[-1], renderer._lut[0])


def test_zones_are_tinted_and_the_outside_of_the_boundary_dimmed() -> None:
    boundary = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 50.0))
    plain, zoned = _env(), _env(no_fly=[ZONE], boundary=boundary)
    relevance = np.ones((50, 50))
    states = {"states": [[10.0, 10.0, 2.0, 0.0, np.pi / 2, 4.0]]}
    plain.reset(options={"relevance_map": relevance, **states})
    zoned.reset(options={"relevance_map": relevance, **states})
    free, drawn = plain.render(), zoned.render()
    inside_zone, outside_boundary = (75.0, 75.0), (5.0, 95.0)
    alpha = 90 / 255  # the zones' fill: ZONE at this opacity over the map
    tinted = (1 - alpha) * _pixel(plain, free, *inside_zone) + alpha * np.array(ZONE_COLOUR)
    assert np.abs(_pixel(zoned, drawn, *inside_zone) - tinted).max() <= 2
    np.testing.assert_array_equal(_pixel(zoned, drawn, 30.0, 30.0), _pixel(plain, free, 30.0, 30.0))
    # Outside the boundary the map is 0 (the lowest colour) and dimmed to 0.3 of it.
    lowest = Renderer(zoned.config)._lut[0]
    np.testing.assert_array_equal(
        _pixel(zoned, drawn, *outside_boundary), (lowest * 0.3).astype(int)
    )


def test_a_trail_follows_the_drone_and_a_reset_clears_it() -> None:
    env = _env(lattice_size=11)  # 10 m steps; heading 0 looks along +x
    state = {"states": [[10.0, 50.0, 2.0, 0.0, np.pi / 2, 4.0]], "relevance_map": np.ones((50, 50))}
    env.reset(options=state)
    env.render()
    for _ in range(5):
        env.step({"drone_0": 0})
        frame = env.render()
    yellow = Renderer(env.config)._lut[255]  # the map's colour: every cell has the maximum
    alpha = 200 / 255  # the trail's opacity
    trail = (1 - alpha) * yellow + alpha * np.array(DRONE_COLOURS[0])
    passed = _pixel(env, frame, 25.0, 50.0)  # flown over, far from the footprint at x = 60
    assert np.abs(passed - trail).max() <= 2
    env.reset(options=state)
    env.step({"drone_0": 6})  # a rotation: no move, no trail
    np.testing.assert_array_equal(_pixel(env, env.render(), 35.0, 50.0), yellow)


def test_the_heads_up_line_and_the_score_panel() -> None:
    env = _env(mode="dynamic", n_drones=2)
    env.reset(seed=1)
    env.render()
    for _ in range(30):
        env.step({a: 0 for a in env.agents})
        frame = env.render()
    line = frame[:HUD_HEIGHT].reshape(-1, 3)
    assert (np.abs(line - np.array(TEXT)).max(axis=1) < 20).any()
    for colour in DRONE_COLOURS[:2]:  # each drone's CTOR in its colour
        assert (np.abs(line - np.array(colour)).max(axis=1) < 30).any()
    # The curve's last point: step 30 of 1,000 along x, S along y, on the panel's axes.
    side = frame.shape[0] - HUD_HEIGHT
    x0, x1 = side + BAR_WIDTH + 34, side + BAR_WIDTH + PANEL_WIDTH - 10
    y0, y1 = HUD_HEIGHT + 20, HUD_HEIGHT + side - 24
    score = env.render.__self__._heads_up[0]
    x, y = round(x0 + 30 / 1000 * (x1 - x0)), round(y1 - score * (y1 - y0))
    near = frame[y - 2 : y + 3, x - 2 : x + 3].reshape(-1, 3)
    assert (np.abs(near - np.array(TEXT)).max(axis=1) < 20).any()
    far = frame[y - 2 : y + 3, x + 20 : x + 25].reshape(-1, 3)  # no curve beyond step 30
    assert not (np.abs(far - np.array(TEXT)).max(axis=1) < 20).any()


def test_a_bare_frame_is_the_map_alone() -> None:
    env = _env()
    env.reset(seed=0)
    renderer = Renderer(env.config)
    state = env.drone_states
    bare = renderer.frame(np.zeros((50, 50)), np.zeros((1, 4, 2)), state)
    assert bare.shape == (50 * renderer.scale, 50 * renderer.scale, 3)
    full = renderer.frame(np.zeros((50, 50)), np.zeros((1, 4, 2)), state, HeadsUp(3, None, (0.5,)))
    assert full.shape == (bare.shape[0] + HUD_HEIGHT, bare.shape[1] + BAR_WIDTH, 3)


@pytest.mark.parametrize("mode", ["static", "dynamic"])
def test_a_gif_of_an_episode_with_zones(tmp_path, mode) -> None:
    from PIL import Image

    from swarm_patrol.render import record_episode

    env = _env(mode=mode, n_drones=2, no_fly=[ZONE])
    path = record_episode(env, None, tmp_path / "episode.gif", seed=0, steps=12)
    with Image.open(path) as gif:
        assert gif.n_frames == 13


def test_no_drone_wears_the_zones_colour() -> None:
    """A drone over a zone stays told apart: every drone colour is far from the zones'."""
    distances = np.linalg.norm(np.array(DRONE_COLOURS) - np.array(ZONE_COLOUR), axis=1)
    assert distances.min() > 90  # tab10 red was 28 away
