"""Drone states, the lattice and the 12 actions (paper eq. 14, docs/design.md section 3)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import (
    ACTION_NAMES,
    N_ACTIONS,
    Action,
    DroneStates,
    Lattice,
    action_masks,
    enforce_separation,
    propose,
)

# W != H and K = 8 so that psi takes multiples of pi/4: delta = min(140, 70) / 7 = 10 m,
# dz = (16 - 2) / 7 = 2 m, dphi = (90 - 48) / 7 = 6 deg, df = (11 - 4) / 7 = 1 mm.
CONFIG = EnvConfig(
    width=140.0, height=70.0, map_shape=(35, 70), z_min=2.0, z_max=16.0, phi_min_deg=48.0,
    f_min=4.0, f_max=11.0, lattice_size=8,
)  # fmt: skip
LATTICE = Lattice.from_config(CONFIG)
K = 8
W, H = 140.0, 70.0
DELTA = 10.0

MOVES = (Action.MOVE_FORWARD, Action.MOVE_BACKWARD, Action.MOVE_LEFT, Action.MOVE_RIGHT)


def drones(xy: list[tuple[float, float]], index: list[tuple[int, int, int, int]]) -> DroneStates:
    return DroneStates(np.array(xy, dtype=np.float64), np.array(index, dtype=np.int64))


def rot90(v: tuple[int, int]) -> tuple[int, int]:
    """Counter-clockwise quarter turn seen from above (exact on integers)."""
    return (-v[1], v[0])


def world_direction(heading_quarters: int, action: Action) -> tuple[int, int]:
    """Unit move direction for heading psi = quarters x pi/2, from quarter turns only."""
    h = (1, 0)
    for _ in range(heading_quarters):
        h = rot90(h)
    left = rot90(h)
    return {
        Action.MOVE_FORWARD: h,
        Action.MOVE_BACKWARD: (-h[0], -h[1]),
        Action.MOVE_LEFT: left,
        Action.MOVE_RIGHT: (-left[0], -left[1]),
    }[action]


def test_action_order_and_names() -> None:
    """Discrete(12) in docs/design.md section 3's fixed order."""
    assert N_ACTIONS == 12
    assert ACTION_NAMES == (
        "MOVE_FORWARD", "MOVE_BACKWARD", "MOVE_LEFT", "MOVE_RIGHT", "MOVE_UP", "MOVE_DOWN",
        "ROTATE_LEFT", "ROTATE_RIGHT", "TILT_DOWN", "TILT_UP", "ZOOM_IN", "ZOOM_OUT",
    )  # fmt: skip
    assert [int(a) for a in Action] == list(range(12))


def test_lattice_values_by_hand() -> None:
    """K = 5 on an 80 x 40 area: the values of docs/design.md section 3, written out."""
    config = EnvConfig(
        width=80.0, height=40.0, z_min=2.0, z_max=10.0, phi_min_deg=40.0, f_min=4.0,
        f_max=8.0, lattice_size=5,
    )  # fmt: skip
    lat = Lattice.from_config(config)
    np.testing.assert_allclose(lat.x, [0, 20, 40, 60, 80])
    np.testing.assert_allclose(lat.y, [0, 10, 20, 30, 40])
    np.testing.assert_allclose(lat.z, [2, 4, 6, 8, 10])
    np.testing.assert_allclose(
        lat.psi, [0, 0.4 * math.pi, 0.8 * math.pi, 1.2 * math.pi, 1.6 * math.pi]
    )
    np.testing.assert_allclose(np.degrees(lat.phi), [40, 52.5, 65, 77.5, 90])
    np.testing.assert_allclose(lat.f, [4, 5, 6, 7, 8])
    assert lat.delta == pytest.approx(10.0)  # min(W, H) / (K - 1)
    assert lat.size == 5
    assert lat.x[-1] == 80.0 and lat.y[-1] == 40.0 and lat.phi[-1] == math.pi / 2


def test_lattice_directions_are_consistent_unit_vectors() -> None:
    """For every heading: unit vectors, forward at angle psi, backward = -forward,
    left = forward turned CCW, right = -left."""
    for k in (8, 32, 7):
        lat = Lattice.from_config(CONFIG.replace(lattice_size=k))
        d = lat.directions
        assert d.shape == (k, 4, 2)
        np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)
        np.testing.assert_allclose(d[:, 0, 0], np.cos(lat.psi), atol=1e-12)
        np.testing.assert_allclose(d[:, 0, 1], np.sin(lat.psi), atol=1e-12)
        np.testing.assert_allclose(d[:, 1], -d[:, 0], atol=1e-12)
        np.testing.assert_allclose(d[:, 2], np.stack([-d[:, 0, 1], d[:, 0, 0]], -1), atol=1e-12)
        np.testing.assert_allclose(d[:, 3], -d[:, 2], atol=1e-12)


@pytest.mark.parametrize("quarters", [0, 1, 2, 3])
@pytest.mark.parametrize("action", MOVES)
def test_moves_blocked_exactly_at_the_edge(quarters: int, action: Action) -> None:
    """Each move along each axis direction: from one step before the edge it lands exactly
    on the edge; from the edge, or from less than a step before it, it is blocked and the
    drone is unchanged."""
    dx, dy = world_direction(quarters, action)
    psi_index = 2 * quarters  # K = 8: index 2 is pi/2
    index = (3, psi_index, 4, 2)
    if dx:
        edge = W if dx > 0 else 0.0
        starts = [(edge - dx * DELTA, 33.0), (edge, 33.0), (edge - dx * (DELTA - 0.5), 33.0)]
        landing = (edge, 33.0)
    else:
        edge = H if dy > 0 else 0.0
        starts = [(47.0, edge - dy * DELTA), (47.0, edge), (47.0, edge - dy * (DELTA - 0.5))]
        landing = (47.0, edge)
    states = drones(starts, [index] * 3)
    new, blocked = propose(states, np.full(3, int(action)), LATTICE, CONFIG)
    assert blocked.tolist() == [False, True, True]
    assert tuple(new.xy[0]) == landing  # exactly on the edge
    np.testing.assert_array_equal(new.xy[1:], states.xy[1:])
    np.testing.assert_array_equal(new.index, states.index)


@pytest.mark.parametrize("quarters", [0, 1, 2, 3])
def test_move_directions_follow_heading(quarters: int) -> None:
    """Forward moves along psi, left is CCW (+y at psi = 0), right CW, backward opposite;
    each by exactly delta = min(W, H)/(K - 1)."""
    start = (70.0, 35.0)
    states = drones([start] * 4, [(0, 2 * quarters, 0, 0)] * 4)
    new, blocked = propose(states, np.array([int(a) for a in MOVES]), LATTICE, CONFIG)
    assert not blocked.any()
    for row, action in enumerate(MOVES):
        dx, dy = world_direction(quarters, action)
        np.testing.assert_allclose(new.xy[row], [70.0 + DELTA * dx, 35.0 + DELTA * dy], atol=1e-12)
    if quarters == 0:  # spelled out for psi = 0
        np.testing.assert_array_equal(new.xy, [[80, 35], [60, 35], [70, 45], [70, 25]])


def test_diagonal_move_leaves_the_lattice_and_stays_in_area() -> None:
    """psi = pi/4: forward goes delta/sqrt(2) along x and y; a diagonal move that would
    cross a corner is blocked."""
    states = drones([(0.0, 0.0), (W, 35.0), (W - DELTA / math.sqrt(2), H - DELTA / math.sqrt(2))],
                    [(0, 1, 0, 0)] * 3)  # fmt: skip
    new, blocked = propose(states, np.zeros(3, dtype=int), LATTICE, CONFIG)
    assert blocked.tolist() == [False, True, False]
    np.testing.assert_allclose(new.xy[0], [DELTA / math.sqrt(2)] * 2)
    np.testing.assert_allclose(new.xy[2], [W, H], atol=1e-9)
    assert (new.xy[2] <= [W, H]).all()  # a landing on the corner up to rounding stays inside


@pytest.mark.parametrize("action", MOVES)
def test_walk_across_the_default_area_reaches_the_far_edge(action: Action) -> None:
    """Reference preset (W = H = 100, K = 32): from every lattice x (or y) the drone walks
    to the edge it faces in exactly the number of lattice steps between them (no step is
    refused for accumulated rounding), ends on the edge up to rounding and inside the area,
    and the next step is blocked."""
    config = EnvConfig()
    lattice = Lattice.from_config(config)
    k = lattice.size
    dx, dy = world_direction(0, action)  # psi = 0
    axis = 0 if dx else 1
    sign = dx or dy
    edge = 100.0 if sign > 0 else 0.0
    for start in range(k):
        steps = (k - 1 - start) if sign > 0 else start
        xy = [50.0, 50.0]
        xy[axis] = lattice.x[start]
        states = drones([tuple(xy)], [(0, 0, 0, 0)])
        for _ in range(steps):
            states, blocked = propose(states, np.array([int(action)]), lattice, config)
            assert not blocked[0]
        assert states.xy[0, axis] == pytest.approx(edge, abs=1e-9)
        assert 0.0 <= states.xy[0, axis] <= 100.0
        assert states.xy[0, 1 - axis] == 50.0
        _, blocked = propose(states, np.array([int(action)]), lattice, config)
        assert blocked[0]


@pytest.mark.parametrize(
    ("action", "column", "step"),
    [
        (Action.MOVE_UP, 0, +1),
        (Action.MOVE_DOWN, 0, -1),
        (Action.TILT_DOWN, 2, +1),
        (Action.TILT_UP, 2, -1),
        (Action.ZOOM_IN, 3, +1),
        (Action.ZOOM_OUT, 3, -1),
    ],
)
def test_lattice_parameters_blocked_exactly_at_their_ends(
    action: Action, column: int, step: int
) -> None:
    """z, phi, f: the action works from one index before the end and is blocked at it."""
    end = K - 1 if step > 0 else 0
    base = [4, 3, 4, 4]
    before, at = list(base), list(base)
    before[column] = end - step
    at[column] = end
    states = drones([(50.0, 30.0)] * 2, [tuple(before), tuple(at)])
    new, blocked = propose(states, np.full(2, int(action)), LATTICE, CONFIG)
    assert blocked.tolist() == [False, True]
    assert new.index[0, column] == end
    np.testing.assert_array_equal(new.index[1], at)
    np.testing.assert_array_equal(new.xy, states.xy)


def test_lattice_actions_change_values_by_their_spacing() -> None:
    """MoveUp +2 m, TiltDown +6 deg towards nadir, ZoomIn +1 mm, RotateLeft +pi/4 (CCW);
    their opposites subtract the same; only that one parameter changes."""
    index = (3, 3, 3, 3)
    states = drones([(50.0, 30.0)] * 8, [index] * 8)
    actions = np.arange(4, 12)
    new, blocked = propose(states, actions, LATTICE, CONFIG)
    assert not blocked.any()
    before = states.as_array(LATTICE)
    after = new.as_array(LATTICE)
    change = after - before
    expected = np.zeros((8, 6))
    expected[0, 2], expected[1, 2] = 2.0, -2.0
    expected[2, 3], expected[3, 3] = math.pi / 4, -math.pi / 4
    expected[4, 4], expected[5, 4] = math.radians(6), -math.radians(6)
    expected[6, 5], expected[7, 5] = 1.0, -1.0
    np.testing.assert_allclose(change, expected, atol=1e-12)


def test_tilt_down_reaches_nadir() -> None:
    """TiltDown from one index below the top gives phi = pi/2 exactly."""
    states = drones([(50.0, 30.0)], [(0, 0, K - 2, 0)])
    new, _ = propose(states, np.array([int(Action.TILT_DOWN)]), LATTICE, CONFIG)
    assert new.as_array(LATTICE)[0, 4] == math.pi / 2
    assert new.as_array(LATTICE)[0, 4] > states.as_array(LATTICE)[0, 4]


def test_yaw_wraps_both_ways_and_is_never_blocked() -> None:
    """RotateLeft from K-1 gives index 0 (psi 0); RotateRight from 0 gives K-1; psi in [0, 2pi)."""
    states = drones([(50.0, 30.0)] * 2, [(0, K - 1, 0, 0), (0, 0, 0, 0)])
    new, blocked = propose(
        states, np.array([int(Action.ROTATE_LEFT), int(Action.ROTATE_RIGHT)]), LATTICE, CONFIG
    )
    assert not blocked.any()
    assert new.index[:, 1].tolist() == [0, K - 1]
    psi = new.as_array(LATTICE)[:, 3]
    assert psi[0] == 0.0
    assert psi[1] == pytest.approx(2 * math.pi * (K - 1) / K)
    for _ in range(3 * K):
        new, blocked = propose(new, np.array([6, 7]), LATTICE, CONFIG)
        assert not blocked.any()
        psi = new.as_array(LATTICE)[:, 3]
        assert ((psi >= 0) & (psi < 2 * math.pi)).all()


def expected_effect(
    xy: np.ndarray, index: np.ndarray, action: int
) -> tuple[np.ndarray | None, np.ndarray | None, bool | None]:
    """Independent model of one action: (new xy, new index, blocked); None = ambiguous."""
    offsets = {0: 0.0, 1: math.pi, 2: math.pi / 2, 3: -math.pi / 2}
    if action < 4:
        a = index[1] * 2 * math.pi / K + offsets[action]
        target = xy + DELTA * np.array([math.cos(a), math.sin(a)])
        margin = np.minimum(target, np.array([W, H]) - target).min()
        if abs(margin) < 1e-6:
            return None, None, None
        if margin < 0:
            return xy, index, True
        return target, index, False
    column = {4: 0, 5: 0, 6: 1, 7: 1, 8: 2, 9: 2, 10: 3, 11: 3}[action]
    step = 1 if action % 2 == 0 else -1
    new = index.copy()
    new[column] += step
    if column == 1:
        new[1] %= K
    elif not 0 <= new[column] < K:
        return xy, index, True
    return xy, new, False


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12))
def test_propose_matches_independent_model(seed: int, n: int) -> None:
    """On random lattice (and off-lattice) states and actions, propose matches an
    independent model; blocked drones are unchanged; xy stays in the area."""
    rng = np.random.default_rng(seed)
    states = DroneStates.random(n, LATTICE, rng)
    off = rng.random(n) < 0.5
    states.xy[off] = rng.uniform([0, 0], [W, H], (off.sum(), 2))
    for _ in range(4):
        actions = rng.integers(0, 12, n)
        new, blocked = propose(states, actions, LATTICE, CONFIG)
        assert ((new.xy >= 0) & (new.xy <= [W, H])).all()
        for i in range(n):
            xy, index, block = expected_effect(states.xy[i], states.index[i], int(actions[i]))
            if block is None:
                if blocked[i]:
                    np.testing.assert_array_equal(new.xy[i], states.xy[i])
                continue
            assert blocked[i] == block
            np.testing.assert_allclose(new.xy[i], xy, atol=1e-9)
            np.testing.assert_array_equal(new.index[i], index)
            if block:
                np.testing.assert_array_equal(new.xy[i], states.xy[i])
        states = new


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 12))
def test_action_masks_match_the_independent_model(seed: int, n: int) -> None:
    """The mask is 1 exactly where the independent model says an action is not blocked;
    states on the edges and ends of every range are common (half the drones are pushed
    there), and leading axes are kept."""
    rng = np.random.default_rng(seed)
    states = DroneStates.random(2 * n, LATTICE, rng)
    edge = rng.random((2 * n, 6)) < 0.5
    states.xy = np.where(edge[:, :2], rng.choice([0.0, 1.0], (2 * n, 2)) * [W, H], states.xy)
    states.index = np.where(edge[:, 2:], rng.choice([0, K - 1], (2 * n, 4)), states.index)
    masks = action_masks(states.xy.reshape(2, n, 2), states.index.reshape(2, n, 4), LATTICE,
                         CONFIG)  # fmt: skip
    assert masks.shape == (2, n, N_ACTIONS) and masks.dtype == np.int8
    masks = masks.reshape(2 * n, N_ACTIONS)
    for i in range(2 * n):
        for a in range(N_ACTIONS):
            _, _, block = expected_effect(states.xy[i], states.index[i], a)
            if block is not None:
                assert masks[i, a] == (not block), (i, a)
            _, blocked = propose(DroneStates(states.xy[i : i + 1], states.index[i : i + 1]),
                                 np.array([a]), LATTICE, CONFIG)  # fmt: skip
            assert masks[i, a] == (not blocked[0]), (i, a)


def test_action_masks_by_hand() -> None:
    """A drone in the corner (0, 0), heading +x, at the lowest altitude, at nadir, fully
    zoomed in: backward, right, down, tilt down and zoom in are blocked."""
    mask = action_masks(np.array([0.0, 0.0]), np.array([0, 0, K - 1, K - 1]), LATTICE, CONFIG)
    blocked = {Action.MOVE_BACKWARD, Action.MOVE_RIGHT, Action.MOVE_DOWN, Action.TILT_DOWN,
               Action.ZOOM_IN}  # fmt: skip
    assert mask.tolist() == [int(a not in blocked) for a in Action]


def test_propose_does_not_modify_its_input() -> None:
    """The old states survive a step untouched."""
    states = drones([(10.0, 10.0), (W, 10.0)], [(0, 0, 0, 0), (0, 0, 0, 0)])
    xy, index = states.xy.copy(), states.index.copy()
    propose(states, np.array([0, 4]), LATTICE, CONFIG)
    np.testing.assert_array_equal(states.xy, xy)
    np.testing.assert_array_equal(states.index, index)


# --- DroneStates -------------------------------------------------------------------------


def test_random_states_are_uniform_on_the_lattice() -> None:
    """Every parameter takes lattice values with roughly equal frequency; seeded."""
    states = DroneStates.random(8000, LATTICE, np.random.default_rng(0))
    again = DroneStates.random(8000, LATTICE, np.random.default_rng(0))
    np.testing.assert_array_equal(states.xy, again.xy)
    np.testing.assert_array_equal(states.index, again.index)
    for column, grid in ((0, LATTICE.x), (1, LATTICE.y)):
        hits = np.abs(states.xy[:, column, None] - grid[None]).argmin(axis=1)
        np.testing.assert_array_equal(grid[hits], states.xy[:, column])
        counts = np.bincount(hits, minlength=K)
        assert counts.min() > 800 and counts.max() < 1200
    for column in range(4):
        counts = np.bincount(states.index[:, column], minlength=K)
        assert len(counts) == K
        assert counts.min() > 800 and counts.max() < 1200


def test_from_array_round_trip() -> None:
    """as_array -> from_array gives back the same xy and indices, off-lattice xy included."""
    rng = np.random.default_rng(1)
    states = DroneStates.random(50, LATTICE, rng)
    states.xy[:25] = rng.uniform([0, 0], [W, H], (25, 2))
    back = DroneStates.from_array(states.as_array(LATTICE), LATTICE, CONFIG)
    np.testing.assert_array_equal(back.xy, states.xy)
    np.testing.assert_array_equal(back.index, states.index)


def test_from_array_literal_state() -> None:
    """(x, y, z, psi, phi, f) = (12.5, 70, 6, pi/2, 90 deg, 5) -> indices (2, 2, 7, 1)."""
    state = np.array([[12.5, 70.0, 6.0, math.pi / 2, math.pi / 2, 5.0]])
    drone = DroneStates.from_array(state, LATTICE, CONFIG)
    assert drone.index.tolist() == [[2, 2, 7, 1]]
    assert drone.xy.tolist() == [[12.5, 70.0]]


@pytest.mark.parametrize(
    ("psi", "index"),
    [(2 * math.pi, 0), (-math.pi / 4, 7), (9 * math.pi / 4, 1), (1e-8, 0), (-1e-8, 0)],
)
def test_from_array_wraps_psi(psi: float, index: int) -> None:
    """psi is taken modulo 2 pi, with the same tolerance on either side of a lattice value."""
    state = np.array([[10.0, 10.0, 2.0, psi, LATTICE.phi[0], 4.0]])
    assert DroneStates.from_array(state, LATTICE, CONFIG).index[0, 1] == index


@pytest.mark.parametrize(
    ("state", "word"),
    [
        (np.zeros((2, 5)), "shape"),
        (np.zeros(6), "shape"),
        (np.zeros((1, 2, 6)), "shape"),
        (np.array([[np.nan, 10, 2, 0, math.pi / 2, 4]]), "finite"),
        (np.array([[-0.1, 10, 2, 0, math.pi / 2, 4]]), "x"),
        (np.array([[W + 0.1, 10, 2, 0, math.pi / 2, 4]]), "x"),
        (np.array([[10, -1.0, 2, 0, math.pi / 2, 4]]), "y"),
        (np.array([[10, H + 1e-3, 2, 0, math.pi / 2, 4]]), "y"),
        (np.array([[10, 10, 3.0, 0, math.pi / 2, 4]]), "z"),
        (np.array([[10, 10, 18.0, 0, math.pi / 2, 4]]), "z"),
        (np.array([[10, 10, 2, 0.3, math.pi / 2, 4]]), "psi"),
        (np.array([[10, 10, 2, 0, 1.0, 4]]), "phi"),
        (np.array([[10, 10, 2, 0, math.pi / 2, 4.5]]), "f"),
        (np.array([[10, 10, 2, 0, math.pi / 2, 12.0]]), "f"),
    ],
)
def test_from_array_errors_name_the_parameter(state: np.ndarray, word: str) -> None:
    """Bad shapes, NaN, xy outside the area and off-lattice z, psi, phi, f are ValueError
    naming what is wrong."""
    with pytest.raises(ValueError, match=rf"\b{word}\b"):
        DroneStates.from_array(state, LATTICE, CONFIG)


def test_from_array_accepts_rounding_off_the_lattice() -> None:
    """Values within rounding of a lattice value are accepted as that value."""
    state = np.array([[W, 0.0, 2.0 + 1e-12, 3 * math.pi / 4 + 1e-12, math.pi / 2 - 1e-13, 11.0]])
    assert DroneStates.from_array(state, LATTICE, CONFIG).index.tolist() == [[0, 3, 7, 7]]


# --- separation --------------------------------------------------------------------------


def positions(states: DroneStates) -> np.ndarray:
    return np.column_stack([states.xy, LATTICE.z[states.index[:, 0]]])


def pairwise_min(points: np.ndarray) -> float:
    return min(
        float(np.sqrt(((points[i] - points[j]) ** 2).sum()))
        for i, j in itertools.combinations(range(len(points)), 2)
    )


def separate(
    states: DroneStates, actions: list[int], separation: float
) -> tuple[DroneStates, np.ndarray, DroneStates, np.ndarray]:
    proposed, range_blocked = propose(states, np.array(actions), LATTICE, CONFIG)
    new, blocked = enforce_separation(states, proposed, range_blocked, LATTICE, separation)
    return proposed, range_blocked, new, blocked


def test_separation_blocks_a_move_too_close_and_allows_one_exactly_at_the_limit() -> None:
    """Drone 0 moving to 10 m from an idle drone 1: blocked at separation 15, allowed at
    exactly 10 (the limit is inclusive); a far drone 2 moves freely."""
    states = drones([(10.0, 10.0), (30.0, 10.0), (100.0, 50.0)], [(0, 0, 0, 0)] * 3)
    actions = [int(Action.MOVE_FORWARD), int(Action.ROTATE_LEFT), int(Action.MOVE_FORWARD)]
    _, _, new, blocked = separate(states, actions, 15.0)
    assert blocked.tolist() == [True, False, False]
    np.testing.assert_array_equal(new.xy, [[10, 10], [30, 10], [110, 50]])
    assert new.index[1, 1] == 1  # drone 1's rotation went through
    _, _, new, blocked = separate(states, actions, 10.0)
    assert blocked.tolist() == [False, False, False]
    np.testing.assert_array_equal(new.xy, [[20, 10], [30, 10], [110, 50]])


def test_separation_two_drones_moving_to_the_same_point() -> None:
    """Drones 0 and 1 both move onto (60, 30): agent order lets drone 0 go and blocks 1."""
    states = drones([(50.0, 30.0), (70.0, 30.0)], [(0, 0, 0, 0), (0, 4, 0, 0)])  # psi 0, pi
    _, _, new, blocked = separate(states, [0, 0], 5.0)
    assert blocked.tolist() == [False, True]
    np.testing.assert_array_equal(new.xy, [[60, 30], [70, 30]])


def test_separation_is_three_dimensional() -> None:
    """A drone descending to 2 m above another is blocked at separation 3 and its altitude
    restored; climbing away is allowed."""
    states = drones([(50.0, 30.0), (50.0, 30.0)], [(2, 0, 0, 0), (0, 0, 0, 0)])  # z 6 m, 2 m
    proposed, _, new, blocked = separate(states, [int(Action.MOVE_DOWN), 6], 3.0)
    assert proposed.index[0, 0] == 1
    assert blocked.tolist() == [True, False]
    assert new.index[0, 0] == 2
    _, _, new, blocked = separate(states, [int(Action.MOVE_UP), 6], 3.0)
    assert not blocked.any() and new.index[0, 0] == 3


def test_separation_checks_later_drones_at_their_current_position() -> None:
    """Documented order: drone 0 is checked against drone 1's current position, so moving
    towards a drone that is itself moving away is still blocked."""
    states = drones([(10.0, 10.0), (25.0, 10.0)], [(0, 0, 0, 0)] * 2)
    _, _, new, blocked = separate(states, [0, 0], 10.0)
    assert blocked.tolist() == [True, False]
    np.testing.assert_array_equal(new.xy, [[10, 10], [35, 10]])


def test_separation_keeps_range_blocks_and_zero_disables() -> None:
    """A range-blocked drone stays blocked; separation 0 changes nothing."""
    states = drones([(W, 10.0), (W - 40.0, 10.0)], [(0, 0, 0, 0)] * 2)
    proposed, range_blocked, new, blocked = separate(states, [0, 0], 15.0)
    assert range_blocked.tolist() == [True, False]
    assert blocked.tolist() == [True, False]  # drone 1 ends 30 m from drone 0
    np.testing.assert_array_equal(new.xy, [[W, 10], [W - 30.0, 10]])
    proposed, range_blocked, new, blocked = separate(states, [0, 0], 0.0)
    assert blocked.tolist() == range_blocked.tolist()
    np.testing.assert_array_equal(new.xy, proposed.xy)


@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(2, 6),
    separation=st.floats(1.0, 25.0),
)
def test_separation_is_kept_on_random_swarms(seed: int, n: int, separation: float) -> None:
    """Pairs at least `separation` apart stay so after any joint action; only moving
    drones get blocked, each for a real conflict; the others take their proposed state."""
    rng = np.random.default_rng(seed)
    states = DroneStates.random(n, LATTICE, rng)
    assume(pairwise_min(positions(states)) >= separation)
    for _ in range(3):
        actions = rng.integers(0, 12, n)
        proposed, range_blocked, new, blocked = separate(states, list(actions), separation)
        final = positions(new)
        assert pairwise_min(final) >= separation * (1 - 1e-12)
        old, prop = positions(states), positions(proposed)
        for i in range(n):
            if blocked[i] and not range_blocked[i]:
                others = [j for j in range(n) if j != i]
                near = min(
                    min(np.linalg.norm(prop[i] - old[j]), np.linalg.norm(prop[i] - final[j]))
                    for j in others
                )
                assert near < separation
                assert not np.array_equal(prop[i], old[i])
                np.testing.assert_array_equal(new.xy[i], states.xy[i])
                np.testing.assert_array_equal(new.index[i], states.index[i])
            elif not blocked[i]:
                np.testing.assert_array_equal(new.xy[i], proposed.xy[i])
                np.testing.assert_array_equal(new.index[i], proposed.index[i])
        states = new
