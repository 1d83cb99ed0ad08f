"""Property-based tests (hypothesis) of the simulation core.

Footprints of any in-range state are convex counter-clockwise quadrilaterals, their area
is shapely's, the observed cells are exactly the cell centres shapely finds inside (so
the observed relevance is shapely's sum); CTOR lies in [0, 1]; the temporal mask stays in
[floor, 1]; on a static map an action followed by its inverse earns opposite rewards.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import cell_centres, footprint_masks, observed_relevance, penalty
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.core.temporal import temporal_update
from swarm_patrol.env import SwarmPatrolEnv

CONFIG = EnvConfig(width=120.0, height=80.0, map_shape=(40, 60))
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
ENVS: dict[str, SwarmPatrolEnv] = {}
INVERSE = {0: 1, 1: 0, 2: 3, 3: 2, 4: 5, 5: 4, 6: 7, 7: 6, 8: 9, 9: 8, 10: 11, 11: 10}


@st.composite
def states(draw: st.DrawFn) -> np.ndarray:
    c = CONFIG
    return np.array(
        [
            draw(st.floats(0.0, c.width)),
            draw(st.floats(0.0, c.height)),
            draw(st.floats(c.z_min, c.z_max)),
            draw(st.floats(0.0, 2 * math.pi)),
            draw(st.floats(c.phi_min, math.pi / 2)),
            draw(st.floats(c.f_min, c.f_max)),
        ]
    )


def _polygon(corners: np.ndarray) -> shapely.Polygon:
    return shapely.Polygon(corners)


@SETTINGS
@given(states())
def test_footprint_is_convex_ccw_and_its_area_is_shapelys(state: np.ndarray) -> None:
    corners = footprint(state[None], CONFIG.sensor_width, CONFIG.sensor_height)[0]
    assert np.isfinite(corners).all()
    edges = np.roll(corners, -1, axis=0) - corners
    turn = (
        edges[:, 0] * np.roll(edges, -1, axis=0)[:, 1]
        - edges[:, 1] * np.roll(edges, -1, axis=0)[:, 0]
    )
    assert (turn > 0).all(), "corners must turn left at every vertex (convex, ccw)"
    polygon = _polygon(corners)
    assert polygon.is_valid
    assert math.isclose(polygon_area(corners[None])[0], polygon.area, rel_tol=1e-9)


@SETTINGS
@given(states(), st.integers(0, 2**31 - 1))
def test_observed_cells_and_relevance_match_shapely(state: np.ndarray, seed: int) -> None:
    corners = footprint(state[None], CONFIG.sensor_width, CONFIG.sensor_height)
    mask = footprint_masks(corners, CONFIG.width, CONFIG.height, CONFIG.map_shape)[0]
    xs, ys = cell_centres(CONFIG.width, CONFIG.height, CONFIG.map_shape)
    gx, gy = np.meshgrid(xs, ys)
    polygon = _polygon(corners[0])
    inside = shapely.contains_xy(polygon, gx, gy)
    # Centres within the tie tolerance of an edge may go either way.
    near = shapely.distance(polygon.exterior, shapely.points(gx, gy)) < 1e-6
    assert np.array_equal(mask[~near], inside[~near])
    relevance = random_relevance_map(CONFIG.map_shape, seed)
    rho = observed_relevance(mask[None], relevance)[0]
    if not near.any():
        assert math.isclose(rho, relevance[inside].sum(), rel_tol=1e-12, abs_tol=1e-15)
    ctor = penalty(polygon_area(corners), CONFIG.k_corners)[0] * rho
    assert 0.0 <= rho <= 1.0 + 1e-12 and 0.0 <= ctor <= 1.0 + 1e-12


@SETTINGS
@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from(["resolution", "paper"]),
    st.floats(0.0, 0.9),
    st.floats(0.0, 1.0),
)
def test_temporal_mask_stays_in_floor_to_one(seed: int, rule: str, floor: float, recovery: float):
    rng = np.random.default_rng(seed)
    mask = np.ones((6, 7))
    for _ in range(20):
        observed = rng.random((3, 6, 7)) < 0.3
        k = rng.random(3)
        mask = temporal_update(mask, observed, k, floor=floor, recovery=recovery, rule=rule)
        assert np.isfinite(mask).all()
        assert (mask >= floor - 1e-12).all() and (mask <= 1.0).all()


@SETTINGS
@given(st.integers(0, 2**31 - 1), st.integers(0, 11), st.sampled_from(["numpy", "numba"]))
def test_an_action_and_its_inverse_earn_opposite_rewards(seed: int, action: int, backend: str):
    if backend not in ENVS:
        ENVS[backend] = SwarmPatrolEnv(config=CONFIG.replace(backend=backend))
    env = ENVS[backend]
    env.reset(seed=seed)
    start = env.drone_states.copy()
    _, r1, _, _, i1 = env.step({"drone_0": action})
    _, r2, _, _, i2 = env.step({"drone_0": INVERSE[action]})
    if i1["drone_0"]["blocked"] or i2["drone_0"]["blocked"]:
        return
    assert np.allclose(env.drone_states, start, rtol=0, atol=1e-9)
    assert math.isclose(r1["drone_0"], -r2["drone_0"], rel_tol=1e-9, abs_tol=1e-12)
    assert 0.0 <= i1["drone_0"]["ctor"] <= 1.0
