"""The minimum number of actions between two states (docs/design.md section 9).

Moves go along the L-th roots of unity, L = lcm(K, 4) (eq. 14); for L a power of two the
net count along each direction pair is fixed by the displacement, which makes the
minimum exact (:func:`min_actions`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.kinematics import DroneStates, Lattice


def _direction_grid(lattice_size: int) -> int:
    """L = lcm(K, 4): every move direction is an L-th root of unity (eq. 14)."""
    return lattice_size * 4 // math.gcd(lattice_size, 4)


def move_direction(action: int, heading_index: int, lattice_size: int) -> int | None:
    """Index j of the move's direction ``exp(2 pi i j / L)``, L = lcm(K, 4); None if no move.

    MoveForward goes along psi, MoveBackward along psi + pi, MoveLeft along psi + pi/2,
    MoveRight along psi - pi/2 (docs/design.md section 3).
    """
    if action not in (0, 1, 2, 3):
        return None
    grid = _direction_grid(lattice_size)
    offset = (0, grid // 2, grid // 4, 3 * grid // 4)[action]
    return (heading_index * (grid // lattice_size) + offset) % grid


def net_moves(
    actions: np.ndarray, headings: np.ndarray, blocked: np.ndarray, lattice_size: int
) -> np.ndarray:
    """Net move counts ``n (L/2,)`` of a trajectory, L = lcm(K, 4).

    The displacement is ``delta sum_j n_j exp(2 pi i j / L)``: a move along direction
    ``j < L/2`` adds 1 to ``n_j``, one along ``j + L/2`` (the opposite) subtracts 1.

    Args:
        actions: ``(T,)`` action ids.
        headings: ``(T,)`` yaw lattice index before each action.
        blocked: ``(T,)`` whether each action was blocked (blocked moves do not count).
        lattice_size: K.
    """
    half = _direction_grid(lattice_size) // 2
    counts = np.zeros(half, dtype=np.int64)
    for action, heading, stopped in zip(actions, headings, blocked, strict=True):
        j = move_direction(int(action), int(heading), lattice_size)
        if j is None or stopped:
            continue
        if j < half:
            counts[j] += 1
        else:
            counts[j - half] -= 1
    return counts


@dataclasses.dataclass(frozen=True)
class MinActions:
    """The minimum number of actions between two states, by kind.

    ``exact`` is True when ``total`` is the exact minimum (K a power of two, ignoring the
    area's edges); otherwise ``total`` is a proven lower bound.
    """

    total: int
    moves: int
    rotations: int
    altitude: int
    tilt: int
    zoom: int
    exact: bool


def _is_power_of_two(n: int) -> bool:
    return n > 0 and n & (n - 1) == 0


def min_rotations(
    start_heading: int, end_heading: int, required: set[int] | frozenset[int], lattice_size: int
) -> int:
    """Fewest yaw steps from one heading to another passing, for every required move
    direction j (mod L/2), a heading from which some move goes along j.

    Any walk of yaw steps on the circle of K headings visits an arc ``[h0 - a, h0 + b]``;
    the cheapest walk that covers that arc and ends at ``h0 + t`` costs
    ``2a + 2b - |t|`` (sweep the nearer end first). Every arc is tried.
    """
    k = lattice_size
    grid = _direction_grid(k)
    quarter = grid // 4
    # The moves from heading h go along h L/K + m L/4: they serve direction class
    # (h L/K) mod L/4. Direction j (mod L/2) needs class j mod L/4.
    needed = 0
    for j in required:
        needed |= 1 << (j % quarter)
    cls = [1 << ((h * (grid // k)) % quarter) for h in range(k)]
    h0, h1 = start_heading % k, end_heading % k
    target = (h1 - h0) % k
    left = [0] * k  # classes of the headings h0, h0 - 1, ..., h0 - a
    right = [0] * k  # likewise h0, ..., h0 + b
    for d in range(k):
        left[d] = cls[(h0 - d) % k] | (left[d - 1] if d else 0)
        right[d] = cls[(h0 + d) % k] | (right[d - 1] if d else 0)
    best = None
    for a in range(k):
        for b in range(k - a):
            if (left[a] | right[b]) & needed != needed:
                continue
            for t in (target, target - k):
                if -a <= t <= b:
                    cost = 2 * a + 2 * b - abs(t)
                    if best is None or cost < best:
                        best = cost
    assert best is not None  # the arc of all K headings covers every class
    return best


def min_actions(
    start_index: tuple[int, int, int, int] | np.ndarray,
    end_index: tuple[int, int, int, int] | np.ndarray,
    moves: np.ndarray,
    lattice_size: int,
) -> MinActions:
    """The minimum number of actions from one state to another (docs/design.md section 9).

    The target's position is given exactly, as net move counts ``moves (L/2,)`` (see
    :func:`net_moves`) relative to the start; ``start_index``/``end_index`` are the lattice
    indices of (z, psi, phi, f).

    What is computed. Altitude, tilt and zoom each need ``|index difference|`` actions
    (one step per action; ranges are intervals, so never blocked on the way). Moves: the
    directions ``exp(2 pi i j / L)`` with ``L = lcm(K, 4)``; for L a power of two
    (K = 4, 8, 16, 32, ...), ``1, w, ..., w^(L/2 - 1)`` are linearly independent over the
    rationals (the cyclotomic polynomial is ``x^(L/2) + 1``), so every sequence of moves
    that lands exactly on the target has the same net count ``n_j`` along each direction
    pair ``(j, j + L/2)``: at least ``sum |n_j|`` moves, exactly that many suffice, and
    the directions with ``n_j != 0`` must each be flown from a heading that offers them.
    Yaw: :func:`min_rotations` over every arc of headings. Moves, yaw, altitude, tilt and
    zoom are separate actions, so the minimum is the sum. The one thing ignored is the
    area's edges (a move that would leave the area is blocked): the result is exact
    whenever some shortest ordering stays inside, and a lower bound otherwise.

    For other K (L not a power of two) more relations hold between directions; the
    result is then a lower bound (``exact=False``): ``ceil(|displacement| / delta)`` moves
    and the circular yaw distance.
    """
    k = lattice_size
    s = np.asarray(start_index, dtype=np.int64)
    e = np.asarray(end_index, dtype=np.int64)
    moves = np.asarray(moves, dtype=np.int64)
    grid = _direction_grid(k)
    if moves.shape != (grid // 2,):
        raise ValueError(f"moves must have shape ({grid // 2},) for K={k}, got {moves.shape}")
    altitude, tilt, zoom = (int(abs(e[i] - s[i])) for i in (0, 2, 3))
    if _is_power_of_two(grid):
        n_moves = int(np.abs(moves).sum())
        required = {j for j in range(grid // 2) if moves[j] != 0}
        rotations = min_rotations(int(s[1]), int(e[1]), required, k)
        exact = True
    else:
        angles = 2 * np.pi * np.arange(grid // 2) / grid
        length = abs(complex(np.sum(moves * np.cos(angles)), np.sum(moves * np.sin(angles))))
        n_moves = math.ceil(length - 1e-9)
        d = abs(int(e[1] - s[1])) % k
        rotations = min(d, k - d)
        exact = False
    total = n_moves + rotations + altitude + tilt + zoom
    return MinActions(total, n_moves, rotations, altitude, tilt, zoom, exact)


def min_actions_between(
    start_state: np.ndarray, end_state: np.ndarray, config: EnvConfig | None = None
) -> MinActions:
    """:func:`min_actions` between two states whose (x, y) differ by whole move steps
    along the axes (e.g. two lattice states of a square area).

    Raises:
        ValueError: the displacement is not a whole number of steps along x and y; pass
            the trajectory's net moves to :func:`min_actions` instead.
    """
    config = config or EnvConfig()
    lattice = Lattice.from_config(config)
    states = np.array([start_state, end_state], dtype=np.float64)
    parsed = DroneStates.from_array(states, lattice, config)
    shift = (parsed.xy[1] - parsed.xy[0]) / lattice.delta
    steps = np.round(shift)
    if np.abs(shift - steps).max() > 1e-6:
        raise ValueError(
            f"the displacement {shift.tolist()} (in steps of delta={lattice.delta}) is not "
            "whole steps along x and y; pass net move counts to min_actions()"
        )
    grid = _direction_grid(config.lattice_size)
    moves = np.zeros(grid // 2, dtype=np.int64)
    moves[0] = int(steps[0])  # +x is direction 0
    moves[grid // 4] = int(steps[1])  # +y is direction L/4
    return min_actions(parsed.index[0], parsed.index[1], moves, config.lattice_size)
