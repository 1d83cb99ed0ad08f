"""Exact optimum (paper sec. 4's brute force) and the minimum number of actions."""

from __future__ import annotations

import itertools
import math
import time
from collections import deque

import numpy as np
import pytest

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import footprint_masks, observed_relevance, penalty
from swarm_patrol.core.kinematics import Action, DroneStates, Lattice, propose
from swarm_patrol.core.maps import normalise_relevance, random_relevance_map
from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.optimal import (
    ctor_of_states,
    exact_optimum,
    min_actions,
    min_actions_between,
    min_rotations,
    move_direction,
    net_moves,
)


def naive_ctor_table(relevance: np.ndarray, config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
    """Reference: CTOR of every lattice state by the core's functions, state by state."""
    lattice = Lattice.from_config(config)
    grids = (lattice.x, lattice.y, lattice.z, lattice.psi, lattice.phi, lattice.f)
    states = np.array(list(itertools.product(*grids)))
    values = np.empty(len(states))
    for start in range(0, len(states), 4096):
        chunk = states[start : start + 4096]
        corners = footprint(chunk, config.sensor_width, config.sensor_height)
        k = penalty(polygon_area(corners), config.k_corners)
        masks = footprint_masks(corners, config.width, config.height, relevance.shape)
        values[start : start + 4096] = k * observed_relevance(masks, relevance)
    return states, values


CASES = {
    "square": (dict(width=40.0, height=40.0), (20, 20), 11),
    "non-square": (dict(width=60.0, height=40.0), (12, 18), 12),
    "step-ramps": (
        dict(width=50.0, height=30.0, k_corners=(30.0, 30.0, 200.0, 200.0)),
        (9, 16),
        13,
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_optimum_equals_naive_search(case: str) -> None:
    options, shape, seed = CASES[case]
    relevance = random_relevance_map(shape, seed)
    config = EnvConfig(lattice_size=6, map_shape=shape, **options)
    states, values = naive_ctor_table(relevance, config)
    result = exact_optimum(relevance, 6, top=5, **options)
    assert result.ctor == pytest.approx(values.max(), abs=1e-12)
    assert result.n_states == 6**6
    top_values = [c for _, c in result.top]
    np.testing.assert_allclose(top_values, np.sort(values)[::-1][:5], atol=1e-12)
    # Each reported state is a lattice state with the reported value.
    for state, value in result.top:
        match = np.flatnonzero(np.all(np.isclose(states, state, atol=1e-12), axis=1))
        assert len(match) == 1
        assert values[match[0]] == pytest.approx(value, abs=1e-12)


def test_optimum_with_zones_equals_the_naive_search_over_allowed_positions() -> None:
    """A zone over the free optimum's position and a boundary: the optimum is the best
    state whose position a drone may hold, on the map bounded as the env bounds it."""
    relevance = random_relevance_map((20, 20), 11)
    free = exact_optimum(relevance, 6, width=40.0, height=40.0)
    x, y = free.state[:2]
    zone = ((x - 5, y - 5), (x + 5, y - 5), (x + 5, y + 5), (x - 5, y + 5))
    boundary = ((0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 30.0))
    options = dict(width=40.0, height=40.0, no_fly=[zone], boundary=boundary)
    config = EnvConfig(lattice_size=6, map_shape=(20, 20), **options)
    env = SwarmPatrolEnv(relevance_map=relevance, config=config)
    env.reset(seed=0)
    states, values = naive_ctor_table(np.asarray(env.relevance_map), config)
    allowed = config.airspace.allowed(states[:, :2])
    result = exact_optimum(relevance, 6, **options)
    assert result.ctor == pytest.approx(values[allowed].max(), abs=1e-12)
    assert result.ctor < free.ctor and config.airspace.allowed(result.state[:2])


def test_optimum_is_what_the_env_reports() -> None:
    relevance = random_relevance_map((100, 100), 2_000_000)
    result = exact_optimum(relevance, 8, top=3)
    env = SwarmPatrolEnv(relevance_map=relevance, lattice_size=8)
    for state, value in result.top:
        _, infos = env.reset(seed=0, options={"states": state[None]})
        assert infos["drone_0"]["ctor"] == pytest.approx(value, abs=1e-12)
    # And it beats every state the env can start from on this lattice (spot check).
    rng = np.random.default_rng(0)
    lattice = Lattice.from_config(env.config)
    random_states = DroneStates.random(2000, lattice, rng).as_array(lattice)
    assert ctor_of_states(random_states, env.relevance_map, env.config).max() <= result.ctor


def test_optimum_normalises_and_accepts_a_config() -> None:
    relevance = random_relevance_map((10, 15), 4)
    config = EnvConfig(width=30.0, height=20.0)
    a = exact_optimum(relevance * 7.0, 4, config=config)
    b = exact_optimum(relevance, 4, width=30.0, height=20.0)
    assert a.ctor == pytest.approx(b.ctor, abs=1e-15)
    assert a.lattice_size == 4 and a.state.shape == (6,)
    with pytest.raises(ValueError, match="top"):
        exact_optimum(relevance, 4, top=0)


def test_ctor_of_states_matches_the_core_bit_for_bit() -> None:
    """Lattice states (many edges through cell centres) and off-lattice ones."""
    config = EnvConfig(width=60.0, height=40.0, map_shape=(40, 60))
    relevance = normalise_relevance(np.random.default_rng(1).random((40, 60)))
    lattice = Lattice.from_config(config)
    rng = np.random.default_rng(2)
    states = DroneStates.random(3000, lattice, rng).as_array(lattice)
    states[1500:, :2] = rng.uniform(0, 1, (1500, 2)) * [60.0, 40.0]
    states[::3, 4] = np.pi / 2  # nadir: footprint edges on cell centres
    states[::5, 3] = np.pi / 4 * rng.integers(0, 8, len(states[::5]))
    corners = footprint(states, config.sensor_width, config.sensor_height)
    masks = footprint_masks(corners, config.width, config.height, relevance.shape)
    expected = penalty(polygon_area(corners), config.k_corners) * observed_relevance(
        masks, relevance
    )
    got = ctor_of_states(states, relevance, config)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)


# Minimum number of actions ---------------------------------------------------------------


def test_move_directions_follow_eq_14() -> None:
    k = 32
    assert move_direction(Action.MOVE_FORWARD, 0, k) == 0
    assert move_direction(Action.MOVE_BACKWARD, 0, k) == 16
    assert move_direction(Action.MOVE_LEFT, 0, k) == 8
    assert move_direction(Action.MOVE_RIGHT, 0, k) == 24
    assert move_direction(Action.MOVE_FORWARD, 3, k) == 3
    assert move_direction(Action.ROTATE_LEFT, 3, k) is None
    # K = 6: directions on the grid of L = lcm(6, 4) = 12.
    assert move_direction(Action.MOVE_LEFT, 1, 6) == 5


def test_net_moves_match_the_kinematics() -> None:
    config = EnvConfig(lattice_size=16)
    lattice = Lattice.from_config(config)
    rng = np.random.default_rng(3)
    state = DroneStates(np.array([[50.0, 50.0]]), np.array([[5, 0, 5, 5]]))
    start = state.xy.copy()
    actions, headings, blocked = [], [], []
    for _ in range(60):
        action = int(rng.integers(12))
        headings.append(int(state.index[0, 1]))
        state, stop = propose(state, np.array([action]), lattice, config)
        actions.append(action)
        blocked.append(bool(stop[0]))
    counts = net_moves(np.array(actions), np.array(headings), np.array(blocked), 16)
    angles = 2 * np.pi * np.arange(8) / 16
    shift = lattice.delta * np.array([counts @ np.cos(angles), counts @ np.sin(angles)])
    np.testing.assert_allclose(shift, state.xy[0] - start[0], atol=1e-9)


@pytest.mark.parametrize(
    ("start", "end", "moves", "expected"),
    [
        # Nothing to do.
        ((0, 0, 0, 0), (0, 0, 0, 0), {}, 0),
        # Three steps forward, two left: no rotation (all moves of heading 0's class).
        ((0, 0, 0, 0), (0, 0, 0, 0), {0: 3, 2: 2}, 5),
        # Backward and right are the same directions negated.
        ((0, 0, 0, 0), (0, 0, 0, 0), {0: -3, 2: -2}, 5),
        # One step at 45 degrees (K = 8): turn, move, turn back.
        ((0, 0, 0, 0), (0, 0, 0, 0), {1: 1}, 3),
        # ... or end facing that way.
        ((0, 0, 0, 0), (0, 1, 0, 0), {1: 1}, 2),
        # From heading 2 (class 0), direction 1 needs heading 1 or 3: there and back.
        ((0, 2, 0, 0), (0, 2, 0, 0), {1: 1}, 3),
        # Only altitude, tilt and zoom: index distances.
        ((1, 0, 5, 2), (4, 0, 1, 2), {}, 7),
        # Yaw only: circular distance (7 -> 0 is one step).
        ((0, 7, 0, 0), (0, 0, 0, 0), {}, 1),
    ],
)
def test_min_actions_hand_made_k8(start, end, moves, expected) -> None:
    counts = np.zeros(4, dtype=np.int64)
    for j, n in moves.items():
        counts[j] = n
    result = min_actions(start, end, counts, 8)
    assert result.exact
    assert result.total == expected


def _bfs_depths(k: int, depth: int, half: int | None = None) -> dict[tuple, int]:
    """Every (net moves, heading) reachable within ``depth`` moves/rotations, from heading 0.

    ``half`` is half the number of distinct move directions: K / 2 for K a power of two.
    """
    half = k // 2 if half is None else half
    first: dict[tuple, int] = {((0,) * half, 0): 0}
    queue = deque(first)
    while queue:
        node = queue.popleft()
        d = first[node]
        if d == depth:
            continue
        counts, heading = node
        nexts = [(counts, (heading + 1) % k), (counts, (heading - 1) % k)]
        for action in range(4):
            j = move_direction(action, heading, k)
            step = list(counts)
            if j < half:
                step[j] += 1
            else:
                step[j - half] -= 1
            nexts.append((tuple(step), heading))
        for nxt in nexts:
            if nxt not in first:
                first[nxt] = d + 1
                queue.append(nxt)
    return first


@pytest.mark.parametrize(("k", "depth"), [(4, 6), (8, 5)])
def test_min_actions_equals_breadth_first_search(k: int, depth: int) -> None:
    """For K a power of two the formula is the exact shortest path (area edges aside)."""
    for (counts, heading), d in _bfs_depths(k, depth).items():
        result = min_actions((0, 0, 0, 0), (0, heading, 0, 0), np.array(counts), k)
        assert result.total == d, (counts, heading, d, result)


def test_min_actions_is_a_lower_bound_for_other_k() -> None:
    """K = 6: moves on the 12-direction grid have extra relations; a bound, never above."""
    k = 6
    first = _bfs_depths(k, 4, half=6)  # 12 move directions for K = 6
    for (counts, heading), d in first.items():
        result = min_actions((0, 0, 0, 0), (0, heading, 0, 0), np.array(counts), k)
        assert not result.exact
        assert result.total <= d


def test_min_rotations_covers_required_classes() -> None:
    # K = 32: heading h serves directions h mod 8 (and those +8, +16, +24).
    assert min_rotations(0, 0, set(), 32) == 0
    assert min_rotations(0, 16, set(), 32) == 16
    assert min_rotations(0, 0, {8}, 32) == 0  # MoveLeft at heading 0
    assert min_rotations(0, 0, {3}, 32) == 6  # to 3 and back
    # Classes 3 and 5 (direction 13): out to heading 5 and back beats both sides (12).
    assert min_rotations(0, 0, {3, 13}, 32) == 10
    assert min_rotations(0, 0, set(range(16)), 32) == 14  # sweep 7 classes and return


def test_min_actions_between_lattice_states() -> None:
    config = EnvConfig(lattice_size=8)
    lattice = Lattice.from_config(config)
    a = np.array(
        [lattice.x[1], lattice.y[2], lattice.z[0], lattice.psi[0], lattice.phi[3], lattice.f[7]]
    )
    b = np.array(
        [lattice.x[4], lattice.y[0], lattice.z[2], lattice.psi[2], lattice.phi[3], lattice.f[5]]
    )
    result = min_actions_between(a, b, config)
    # 3 + 2 axis moves, both available at heading 0 (and at heading 2); yaw 0 -> 2.
    assert (result.moves, result.rotations, result.altitude, result.zoom) == (5, 2, 2, 2)
    assert result.total == 11 and result.exact
    off = b.copy()
    off[0] += 0.5 * lattice.delta
    with pytest.raises(ValueError, match="whole steps"):
        min_actions_between(a, off, config)


@pytest.mark.slow
def test_k32_optimum_under_a_minute() -> None:
    relevance = random_relevance_map((100, 100), 2_000_001)
    exact_optimum(relevance, 8)  # compile / load the cache outside the timing
    start = time.perf_counter()
    result = exact_optimum(relevance, 32)
    assert time.perf_counter() - start < 60
    assert result.n_states == 32**6 and math.isfinite(result.ctor)
