"""No-fly zones and the boundary in the env, both backends: no drone ever inside a zone or
outside the boundary, the action mask and infos say what is blocked and why, starts
outside the zones, relevance 0 outside the boundary, and the zones' observation channel."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

from swarm_patrol import SwarmPatrolEnv
from swarm_patrol.baselines import make_baseline
from swarm_patrol.core.airspace import random_zones
from swarm_patrol.core.kinematics import BLOCKED_BY, DroneStates, neighbours
from swarm_patrol.geo import load_site
from swarm_patrol.vector import BatchedSwarmPatrol

SQUARE = ((40.0, 40.0), (60.0, 40.0), (60.0, 60.0), (40.0, 60.0))
PENTAGON = ((5.0, 5.0), (95.0, 10.0), (90.0, 80.0), (50.0, 98.0), (8.0, 70.0))


def _inside(zone: Polygon, xy: np.ndarray) -> bool:
    """Strictly inside and clear of the edge (where the tie rule decides)."""
    point = Point(xy)
    return zone.contains(point) and zone.exterior.distance(point) > 1e-6


@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    backend=st.sampled_from(["numpy", "numba"]),
    bounded=st.booleans(),
)
def test_no_drone_ever_enters_a_zone_or_leaves_the_boundary(seed, backend, bounded) -> None:
    zones = random_zones(100.0, 100.0, 8, np.random.default_rng(seed), size=0.08)
    env = SwarmPatrolEnv(
        n_drones=3, mode="dynamic", lattice_size=12, backend=backend, obs_size=16,
        no_fly=zones, boundary=PENTAGON if bounded else None,
    )  # fmt: skip
    env.reset(seed=seed)
    shapes = [Polygon(z) for z in zones]
    boundary = Polygon(PENTAGON)
    rng = np.random.default_rng(seed)
    for _ in range(150):
        _, _, _, _, infos = env.step({a: int(rng.integers(4)) for a in env.agents})
        for xy in env.drone_states[:, :2]:
            assert not any(_inside(z, xy) for z in shapes), xy
            if bounded:
                assert boundary.buffer(1e-6).covers(Point(xy)), xy
        states = DroneStates(env.drone_states[:, :2], _indices(env))
        _, blocked = neighbours(states, env.lattice, env.config)
        masks = np.stack([infos[a]["action_mask"] for a in env.possible_agents])
        np.testing.assert_array_equal(masks.ravel(), ~blocked)


def _indices(env: SwarmPatrolEnv) -> np.ndarray:
    """The lattice indices (z, psi, phi, f) of the env's drones."""
    lat = env.lattice
    s = env.drone_states
    return np.stack(
        [np.abs(s[:, j, None] - grid[None]).argmin(axis=1) for j, grid in
         ((2, lat.z), (3, lat.psi), (4, lat.phi), (5, lat.f))],
        axis=1,
    )  # fmt: skip


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_blocked_by_says_why(backend) -> None:
    # K = 11: 10 m steps; heading index 0 looks along +x, so "left" (action 2) is +y.
    notch = ((0, 0), (100, 0), (100, 100), (0, 100), (0, 58), (20, 58), (20, 42), (0, 42))
    env = SwarmPatrolEnv(
        n_drones=4, lattice_size=11, backend=backend, no_fly=[SQUARE], min_separation=5.0,
        boundary=notch,
    )  # fmt: skip
    z, phi, f = env.lattice.z[0], env.lattice.phi[0], env.lattice.f[0]
    states = [[40, 50, z, 0, phi, f], [100, 10, z, 0, phi, f], [10, 40, z, 0, phi, f],
              [70, 10, z, 0, phi, f]]  # fmt: skip
    env.reset(seed=0, options={"states": states})
    _, _, _, _, infos = env.step({"drone_0": 0, "drone_1": 0, "drone_2": 2, "drone_3": 0})
    assert [BLOCKED_BY[infos[a]["blocked_by"]] for a in env.possible_agents] == [
        "no_fly", "range", "boundary", ""
    ]  # fmt: skip
    assert [infos[a]["action_mask"][0] for a in env.possible_agents] == [0, 0, 1, 1]
    env.step({"drone_0": 6, "drone_1": 6, "drone_2": 6, "drone_3": 0})  # drone_3 to (90, 10)
    _, _, _, _, infos = env.step({"drone_0": 6, "drone_1": 6, "drone_2": 6, "drone_3": 0})
    assert BLOCKED_BY[infos["drone_3"]["blocked_by"]] == "separation"  # (100, 10): drone_1
    assert [infos[a]["blocked_by"] for a in env.possible_agents[:3]] == [0] * 3


def test_starts_avoid_the_zones_and_given_starts_inside_are_refused() -> None:
    zone = ((-1.0, -1.0), (101.0, -1.0), (101.0, 95.0), (-1.0, 95.0))  # only y = 100 is free
    env = SwarmPatrolEnv(n_drones=5, lattice_size=11, no_fly=[zone])
    for seed in range(5):
        env.reset(seed=seed)
        assert (env.drone_states[:, 1] == 100.0).all()
    with pytest.raises(ValueError, match=r"drone 0 at \[50.0, 50.0\] is inside a no-fly zone"):
        env.reset(options={"states": [[50, 50, 2, 0, env.lattice.phi[0], 4]] * 5})


def test_relevance_outside_the_boundary_is_zero_and_a_boundary_without_any_is_refused() -> None:
    env = SwarmPatrolEnv(boundary=PENTAGON, map_shape=(50, 50))
    env.reset(seed=1)
    kept = env.relevance_map
    assert kept.sum() == pytest.approx(1.0)
    assert kept[0, 0] == 0.0 and kept[49, 0] == 0.0 and kept[25, 25] > 0
    corner = np.zeros((10, 10))
    corner[0, 0] = 1.0
    with pytest.raises(ValueError, match="boundary excludes all of the relevance map's"):
        SwarmPatrolEnv(relevance_map=corner, boundary=((50, 50), (90, 50), (90, 90)))


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_zones_channel_shows_the_forbidden_airspace(backend) -> None:
    env = SwarmPatrolEnv(
        lattice_size=11, observe_zones=True, observe_others=True, no_fly=[SQUARE],
        obs_size=40, backend=backend,
    )  # fmt: skip
    assert env.config.zones_channel == 3 and env.config.n_channels == 4
    phi, f = env.lattice.phi[0], env.lattice.f[0]
    obs, _ = env.reset(options={"states": [[30.0, 50.0, 2.0, 0.0, phi, f]]})
    zones = obs["drone_0"][3]
    # One cell per pixel, heading +x: pixel (i, j) samples x = 30 + (19.5 - i) and
    # y = 50 - (j - 19.5) (the right-hand side is -y).
    assert zones[9, 19] == 1.0  # x = 40.5, y = 50.5: inside the square
    assert zones[14, 19] == 0.0  # x = 35.5: outside it
    assert zones[39, 19] == 0.0 and zones[0, 19] == 1.0  # x = 10.5 free; x = 49.5 inside
    far = env.reset(options={"states": [[0.0, 0.0, 2.0, 0.0, phi, f]]})[0]["drone_0"][3]
    assert far[39, 0] == 1.0 and far[0, 0] == 0.0  # x = -19.5: beyond the area's edge


def test_a_site_brings_its_boundary_and_zones() -> None:
    square = [[0, 0], [60, 0], [60, 40], [0, 40], [0, 0]]
    zone = [[20, 10], [30, 10], [30, 20], [20, 20], [20, 10]]
    site = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "properties": {"relevance": 1.0},
             "geometry": {"type": "Polygon", "coordinates": [square]}},
            {"type": "Feature", "properties": {"role": "no_fly"},
             "geometry": {"type": "Polygon", "coordinates": [zone]}},
            {"type": "Feature", "properties": {"role": "boundary"},
             "geometry": {"type": "Polygon", "coordinates": [[[0, 0], [60, 0], [0, 40], [0, 0]]]}},
        ],
    }  # fmt: skip
    loaded = load_site(site)
    assert loaded.no_fly == (((20.0, 10.0), (30.0, 10.0), (30.0, 20.0), (20.0, 20.0)),)
    env = SwarmPatrolEnv(relevance_map=site, lattice_size=7)
    assert env.config.no_fly == loaded.no_fly and env.config.boundary == loaded.boundary
    env.reset(seed=0)
    assert env.relevance_map[35, 55] == 0.0 and env.relevance_map[2, 2] > 0


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_batched_env_keeps_every_copy_out_of_the_zones(backend) -> None:
    zones = random_zones(100.0, 100.0, 10, np.random.default_rng(7), size=0.08)
    batch = BatchedSwarmPatrol(
        4, n_drones=4, lattice_size=12, no_fly=zones, backend=backend, obs_size=16,
        observe_zones=True,
    )  # fmt: skip
    batch.reset(seed=3)
    rng = np.random.default_rng(3)
    shapes = [Polygon(z) for z in zones]
    for _ in range(100):
        batch.step(rng.integers(0, 12, (4, 4)))
        for xy in batch.drone_states[..., :2].reshape(-1, 2):
            assert not any(_inside(z, xy) for z in shapes), xy


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_baselines_fly_around_the_zones(seed) -> None:
    """Zig-zag routes around the zones (never blocked, and it still completes sweeps);
    greedy never enters one."""
    zones = random_zones(100.0, 100.0, 6, np.random.default_rng(seed), size=0.1)
    shapes = [Polygon(z) for z in zones]
    for name in ("zigzag", "greedy"):
        env = SwarmPatrolEnv(n_drones=2, mode="dynamic", no_fly=zones, obs_size=16)
        obs, infos = env.reset(seed=seed)
        policy = make_baseline(name, env, seed=seed)
        blocked = 0
        for _ in range(700):
            obs, _, _, _, infos = env.step(policy(obs, infos))
            blocked += sum(
                BLOCKED_BY[infos[a]["blocked_by"]] in ("no_fly", "range")
                for a in env.possible_agents
            )
            for xy in env.drone_states[:, :2]:
                assert not any(_inside(z, xy) for z in shapes), (name, xy)
        if name == "zigzag":
            assert blocked == 0 and min(policy.sweeps.values()) >= 1
