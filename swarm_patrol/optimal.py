"""Exact CTOR optimum over the K^6 state lattice, and CTOR of arbitrary states, compiled.

The exhaustive search of the paper's sec. 4 ("brute force", BF): the largest
``CTOR(s) = k(area(T(s))) rho(s)`` (eq. 18-19) over every lattice state
``s = (x_i, y_j, z_a, psi_b, phi_c, f_d)`` of DESIGN section 3 (K values per parameter,
K^6 states; 1.07e9 at K = 32). The answer equals evaluating every state with the core's
own rule (a cell is observed when its centre lies inside the closed footprint, with the
tie rule of :mod:`swarm_patrol.core.coverage`), so it is what the environment reports.

How it stays fast without changing the answer:

* A footprint's shape depends on (z, psi, phi, f) only; x and y translate it. Its
  penalty k depends on its area, i.e. on (z, phi, f): shapes with k = 0 are skipped.
  The relative corners come from :func:`swarm_patrol.core.camera.footprint` at x = y = 0,
  and each translated corner is ``x + corner``: the same floating-point operations as the
  core, so the masks are bit-for-bit the core's.
* For each row of cells the observed cells form one run (the footprint is convex and
  each edge test is monotone in x, also in floating point); the run's ends come from the
  four edge inequalities, solved for x and then settled by the core's exact test, and
  the run's relevance is a difference of row prefix sums: O(rows) per state.
* Branch and bound: k times the relevance inside the core's cell bounding box of the
  footprint (an O(1) lookup in a summed-area table) bounds CTOR from above, since
  ``R >= 0`` and the bounding box holds every observed cell. Shapes, then positions,
  whose bound is below the best value found so far are skipped. A bound never prunes a
  state that could beat the incumbent, so the result is the exhaustive one.

The kernels use numba (``cache=True``; the first call compiles for a few seconds,
later processes load the cache), parallel over ``threads`` numba threads.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import TIE_TOLERANCE, cell_centres, penalty
from swarm_patrol.core.kinematics import Lattice
from swarm_patrol.core.maps import load_relevance_map

#: Shapes searched first, in one chunk, to seed the incumbent for the parallel search.
SEED_SHAPES = 64
#: Chunks of the parallel search (many more than threads, so that work balances).
CHUNKS = 256
#: Absolute slack of the pruning test: bounds within it of the incumbent are searched.
#: Sums are of a map normalised to 1, so rounding errors are ~1e-16.
BOUND_SLACK = 1e-12
#: Bands of the tighter bound (a shape's y-range split in this many x-extents).
N_BANDS = 6
#: Margin (metres) by which a band's box is widened: far more than the tie tolerance
#: (1e-7 m at 100 m) and rounding, far less than a cell.
BAND_EPS = 1e-5


@dataclasses.dataclass(frozen=True)
class OptimumResult:
    """The exact optimum of one map.

    Attributes:
        state: ``(6,)`` the best lattice state ``(x, y, z, psi, phi, f)``.
        ctor: its CTOR, computed by the core exactly as the environment does.
        top: the best ``len(top)`` states, best first, as ``(state, ctor)`` pairs
            (``top[0]`` is the optimum).
        lattice_size: K.
        n_states: K^6, the states the search covers.
        n_exact: states whose CTOR the search evaluated cell by cell (the rest were
            ruled out by k = 0 or by the bound).
        seconds: wall time of the search, seconds.
    """

    state: np.ndarray
    ctor: float
    top: tuple[tuple[np.ndarray, float], ...]
    lattice_size: int
    n_states: int
    n_exact: int
    seconds: float


# Compiled kernels ---------------------------------------------------------------------


@njit(cache=True, inline="always")
def _cell_range(lo: float, hi: float, size: float, count: int) -> tuple[int, int]:
    """The core's candidate cell range [a, b) of a footprint extent (coverage.py)."""
    a = max(math.floor(lo / size) - 1, 0)
    b = min(math.ceil(hi / size) + 1, count)
    return a, b


@njit(cache=True)
def _polygon_sum(cx, cy, xs, ys, prefix, cw, ch, tol) -> float:
    """Relevance of the cells whose centres lie inside a convex CCW quadrilateral.

    ``cx, cy`` are its absolute corners; the inside test is the core's, operation for
    operation. ``prefix[r, c]`` is the sum of row r's first c cells.
    """
    rows = prefix.shape[0]
    cols = prefix.shape[1] - 1
    ex = np.empty(4)
    ey = np.empty(4)
    off = np.empty(4)
    for v in range(4):
        w = (v + 1) % 4
        ex[v] = cx[w] - cx[v]
        ey[v] = cy[w] - cy[v]
        off[v] = ex[v] * cy[v] - ey[v] * cx[v] - tol * math.hypot(ex[v], ey[v])
    min_x = min(min(cx[0], cx[1]), min(cx[2], cx[3]))
    max_x = max(max(cx[0], cx[1]), max(cx[2], cx[3]))
    min_y = min(min(cy[0], cy[1]), min(cy[2], cy[3]))
    max_y = max(max(cy[0], cy[1]), max(cy[2], cy[3]))
    c0, c1 = _cell_range(min_x, max_x, cw, cols)
    r0, r1 = _cell_range(min_y, max_y, ch, rows)
    total = 0.0
    for r in range(r0, r1):
        yc = ys[r]
        lo = c0
        hi = c1 - 1
        for v in range(4):
            if lo > hi:
                break
            a = ex[v] * yc
            e = ey[v]
            if e == 0.0:
                if not (a - e * xs[lo] - off[v] >= 0.0):
                    lo = hi + 1
                continue
            est = ((a - off[v]) / e) / cw - 0.5
            if e > 0.0:
                # Inside for x up to a bound: find the last inside column in [lo, hi].
                est = min(max(est, lo - 1.0), hi + 0.0)
                c = math.floor(est)
                while c >= lo and not (a - e * xs[c] - off[v] >= 0.0):
                    c -= 1
                while c < hi and a - e * xs[c + 1] - off[v] >= 0.0:
                    c += 1
                hi = c
            else:
                # Inside for x from a bound on: find the first inside column.
                est = min(max(est, lo + 0.0), hi + 1.0)
                c = math.ceil(est)
                while c <= hi and not (a - e * xs[c] - off[v] >= 0.0):
                    c += 1
                while c > lo and a - e * xs[c - 1] - off[v] >= 0.0:
                    c -= 1
                lo = c
        if lo <= hi:
            total += prefix[r, hi + 1] - prefix[r, lo]
    return total


@njit(cache=True, parallel=True)
def _polygon_sums(corners, xs, ys, prefix, cw, ch, tol):
    """:func:`_polygon_sum` of each ``(B, 4, 2)`` polygon."""
    out = np.empty(corners.shape[0])
    for b in prange(corners.shape[0]):
        out[b] = _polygon_sum(corners[b, :, 0], corners[b, :, 1], xs, ys, prefix, cw, ch, tol)
    return out


@njit(cache=True, inline="always")
def _box_sum(table, r0, r1, c0, c1) -> float:
    if r0 >= r1 or c0 >= c1:
        return 0.0
    return table[r1, c1] - table[r0, c1] - table[r1, c0] + table[r0, c0]


@njit(cache=True, parallel=True)
def _shape_bounds(rel_x, rel_y, kval, px, py, table, cw, ch):
    """Per shape, k times the largest bounding-box relevance over all positions."""
    rows = table.shape[0] - 1
    cols = table.shape[1] - 1
    out = np.empty(rel_x.shape[0])
    for s in prange(rel_x.shape[0]):
        lx = rel_x[s].min()
        hx = rel_x[s].max()
        ly = rel_y[s].min()
        hy = rel_y[s].max()
        best = 0.0
        for j in range(py.shape[0]):
            r0, r1 = _cell_range(py[j] + ly, py[j] + hy, ch, rows)
            for i in range(px.shape[0]):
                c0, c1 = _cell_range(px[i] + lx, px[i] + hx, cw, cols)
                best = max(best, _box_sum(table, r0, r1, c0, c1))
        out[s] = kval[s] * best
    return out


@njit(cache=True)
def _band_extents(rel_x, rel_y, n_bands):
    """Split each shape's y-range into bands; the shape's x-extent within each band.

    Returns ``(edges (S, n_bands + 1), low (S, n_bands), high (S, n_bands))`` relative to
    the drone's position.
    """
    n = rel_x.shape[0]
    edges = np.empty((n, n_bands + 1))
    low = np.empty((n, n_bands))
    high = np.empty((n, n_bands))
    for s in range(n):
        ly = rel_y[s].min()
        hy = rel_y[s].max()
        for b in range(n_bands + 1):
            edges[s, b] = ly + (hy - ly) * b / n_bands
        for b in range(n_bands):
            y0 = edges[s, b]
            y1 = edges[s, b + 1]
            lo = np.inf
            hi = -np.inf
            for v in range(4):
                xa, ya = rel_x[s, v], rel_y[s, v]
                w = (v + 1) % 4
                xb, yb = rel_x[s, w], rel_y[s, w]
                if y0 <= ya <= y1:
                    lo = min(lo, xa)
                    hi = max(hi, xa)
                for yy in (y0, y1):
                    if (ya - yy) * (yb - yy) < 0.0:
                        xx = xa + (xb - xa) * (yy - ya) / (yb - ya)
                        lo = min(lo, xx)
                        hi = max(hi, xx)
            low[s, b] = lo
            high[s, b] = hi
    return edges, low, high


@njit(cache=True, inline="always")
def _centre_range(lo: float, hi: float, size: float, count: int) -> tuple[int, int]:
    """Cells [a, b) whose centres may lie in [lo, hi], widened by BAND_EPS."""
    a = max(math.ceil((lo - BAND_EPS) / size - 0.5), 0)
    b = min(math.floor((hi + BAND_EPS) / size - 0.5) + 1, count)
    return a, b


@njit(cache=True, parallel=True)
def _search(
    order,
    chunk_ptr,
    rel_x,
    rel_y,
    kval,
    band_y,
    band_lx,
    band_hx,
    px,
    py,
    xs,
    ys,
    prefix,
    table,
    cw,
    ch,
    tol,
    threshold,
    top_n,
    slack,
):
    """Branch and bound over ``order``'s shapes, split into chunks searched in parallel.

    Returns, per chunk, the best ``top_n`` values and their (shape, i, j), and the count
    of exact evaluations. ``threshold`` is a known lower bound on the ``top_n``-th value.
    """
    rows = prefix.shape[0]
    cols = prefix.shape[1] - 1
    n_chunks = chunk_ptr.shape[0] - 1
    values = np.full((n_chunks, top_n), -1.0)
    where = np.full((n_chunks, top_n, 3), -1, dtype=np.int64)
    n_exact = np.zeros(n_chunks, dtype=np.int64)
    for chunk in prange(n_chunks):
        vals = values[chunk]
        idx = where[chunk]
        cx = np.empty(4)
        cy = np.empty(4)
        for t in range(chunk_ptr[chunk], chunk_ptr[chunk + 1]):
            s = order[t]
            k = kval[s]
            lx = rel_x[s].min()
            hx = rel_x[s].max()
            ly = rel_y[s].min()
            hy = rel_y[s].max()
            for j in range(py.shape[0]):
                y = py[j]
                r0, r1 = _cell_range(y + ly, y + hy, ch, rows)
                for i in range(px.shape[0]):
                    x = px[i]
                    bar = max(threshold, vals[top_n - 1])
                    c0, c1 = _cell_range(x + lx, x + hx, cw, cols)
                    if k * _box_sum(table, r0, r1, c0, c1) + slack < bar:
                        continue
                    # Tighter: the sum over the bands' boxes (a coarse raster of the shape).
                    bound = 0.0
                    for b in range(band_lx.shape[1]):
                        b0, b1 = _centre_range(y + band_y[s, b], y + band_y[s, b + 1], ch, rows)
                        a0, a1 = _centre_range(x + band_lx[s, b], x + band_hx[s, b], cw, cols)
                        bound += _box_sum(table, b0, b1, a0, a1)
                    if k * bound + slack < bar:
                        continue
                    for v in range(4):
                        cx[v] = x + rel_x[s, v]
                        cy[v] = y + rel_y[s, v]
                    value = k * _polygon_sum(cx, cy, xs, ys, prefix, cw, ch, tol)
                    n_exact[chunk] += 1
                    if value > vals[top_n - 1]:
                        pos = top_n - 1
                        while pos > 0 and vals[pos - 1] < value:
                            vals[pos] = vals[pos - 1]
                            idx[pos] = idx[pos - 1]
                            pos -= 1
                        vals[pos] = value
                        idx[pos, 0] = s
                        idx[pos, 1] = i
                        idx[pos, 2] = j
    return values, where, n_exact


# Python API -----------------------------------------------------------------------------


def _resolve_config(
    relevance_map: np.ndarray, lattice_size: int | None, config: EnvConfig | None, options: Any
) -> EnvConfig:
    if config is None:
        config = EnvConfig.from_dict(options)
    elif options:
        config = config.replace(**options)
    changes: dict[str, Any] = {"map_shape": tuple(relevance_map.shape)}
    if lattice_size is not None:
        changes["lattice_size"] = lattice_size
    return config.replace(**changes)


def _tables(relevance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row prefix sums ``(m, n + 1)`` and the summed-area table ``(m + 1, n + 1)``."""
    rows, cols = relevance.shape
    prefix = np.zeros((rows, cols + 1))
    np.cumsum(relevance, axis=1, out=prefix[:, 1:])
    table = np.zeros((rows + 1, cols + 1))
    np.cumsum(prefix, axis=0, out=table[1:])
    return prefix, table


def _set_threads(threads: int | None) -> int:
    previous = numba.get_num_threads()
    wanted = numba.config.NUMBA_NUM_THREADS if threads is None else threads
    numba.set_num_threads(max(1, min(int(wanted), numba.config.NUMBA_NUM_THREADS)))
    return previous


def ctor_of_states(
    states: np.ndarray, relevance: np.ndarray, config: EnvConfig, *, threads: int | None = 1
) -> np.ndarray:
    """CTOR (eq. 19) of arbitrary states ``(B, 6)`` on a map, as the environment computes it.

    The map is used as given (not normalised), so a dynamic map ``M_t`` works too.
    Equal to the core's ``penalty(area) * observed_relevance(footprint_masks(...), map)``
    up to the summation order (about 1e-16).
    """
    states = np.asarray(states, dtype=np.float64).reshape(-1, 6)
    relevance = np.ascontiguousarray(relevance, dtype=np.float64)
    corners = footprint(states, config.sensor_width, config.sensor_height)
    k = penalty(polygon_area(corners), config.k_corners)
    return k * polygon_sums(corners, relevance, config.width, config.height, threads=threads)


def polygon_sums(
    corners: np.ndarray,
    relevance: np.ndarray,
    width: float,
    height: float,
    *,
    threads: int | None = 1,
    prefix: np.ndarray | None = None,
) -> np.ndarray:
    """rho (eq. 18): relevance observed by each convex CCW quadrilateral ``(B, 4, 2)``.

    The inside test is :func:`swarm_patrol.core.coverage.footprint_masks`'s, bit for bit.
    ``prefix`` (row prefix sums of ``relevance``) may be passed to save recomputing it.
    """
    corners = np.ascontiguousarray(corners, dtype=np.float64)
    if corners.ndim != 3 or corners.shape[1:] != (4, 2):
        raise ValueError(f"corners must have shape (B, 4, 2), got {corners.shape}")
    relevance = np.asarray(relevance, dtype=np.float64)
    rows, cols = relevance.shape
    if prefix is None:
        prefix = np.zeros((rows, cols + 1))
        np.cumsum(relevance, axis=1, out=prefix[:, 1:])
    xs, ys = cell_centres(width, height, (rows, cols))
    tol = TIE_TOLERANCE * max(width, height)
    previous = _set_threads(threads)
    try:
        return _polygon_sums(corners, xs, ys, prefix, width / cols, height / rows, tol)
    finally:
        numba.set_num_threads(previous)


def _lattice_state(lattice: Lattice, shape_index: tuple[int, int, int, int], i: int, j: int):
    a, b, c, d = shape_index
    return np.array(
        [lattice.x[i], lattice.y[j], lattice.z[a], lattice.psi[b], lattice.phi[c], lattice.f[d]]
    )


def exact_optimum(
    relevance_map: np.ndarray,
    K: int | None = 32,
    *,
    config: EnvConfig | None = None,
    top: int = 5,
    threads: int | None = None,
    **options: Any,
) -> OptimumResult:
    """The exact best CTOR over the K^6 lattice of a map (paper sec. 4's brute force).

    Args:
        relevance_map: the map; normalised to sum 1 as the environment does on load.
        K: values per parameter (``lattice_size``); None keeps the config's.
        config: a base :class:`EnvConfig` (default: the environment's defaults).
        top: how many of the best states to return (at least 1).
        threads: numba threads (default: all numba may use).
        **options: :class:`EnvConfig` fields overriding the config (``map_shape`` is the
            map's own).

    Returns:
        The optimum; ``top[0]`` and ``state``/``ctor`` agree. Lattice x values are
        ``linspace(0, W, K)``, y likewise, psi ``k 2 pi / K`` (:class:`Lattice`).
    """
    if not isinstance(top, int) or top < 1:
        raise ValueError(f"top must be an int >= 1, got {top!r}")
    start = time.perf_counter()
    relevance = load_relevance_map(relevance_map)
    cfg = _resolve_config(relevance, K, config, options)
    lattice = Lattice.from_config(cfg)
    k_size = lattice.size
    rows, cols = relevance.shape
    cw, ch = cfg.width / cols, cfg.height / rows
    xs, ys = cell_centres(cfg.width, cfg.height, relevance.shape)
    tol = TIE_TOLERANCE * max(cfg.width, cfg.height)
    prefix, table = _tables(relevance)

    # Every (z, psi, phi, f) shape at x = y = 0, with its k (area is psi-independent, but
    # computing it per shape is cheap and avoids a second code path).
    grid = np.stack(np.meshgrid(*(np.arange(k_size),) * 4, indexing="ij"), axis=-1).reshape(-1, 4)
    shape_states = np.zeros((len(grid), 6))
    shape_states[:, 2] = lattice.z[grid[:, 0]]
    shape_states[:, 3] = lattice.psi[grid[:, 1]]
    shape_states[:, 4] = lattice.phi[grid[:, 2]]
    shape_states[:, 5] = lattice.f[grid[:, 3]]
    rel = footprint(shape_states, cfg.sensor_width, cfg.sensor_height)
    kval = penalty(polygon_area(rel), cfg.k_corners)
    live = np.flatnonzero(kval > 0)
    rel_x = np.ascontiguousarray(rel[live, :, 0])
    rel_y = np.ascontiguousarray(rel[live, :, 1])
    kval = np.ascontiguousarray(kval[live])
    band_y, band_lx, band_hx = _band_extents(rel_x, rel_y, N_BANDS)
    px, py = lattice.x, lattice.y

    previous = _set_threads(threads)
    try:
        n_exact = 0
        found_values: list[np.ndarray] = []
        found_where: list[np.ndarray] = []
        if len(live):
            bounds = _shape_bounds(rel_x, rel_y, kval, px, py, table, cw, ch)
            order = np.argsort(-bounds, kind="stable")
            seed = order[:SEED_SHAPES]
            values, where, count = _search(
                seed,
                np.array([0, len(seed)]),
                rel_x,
                rel_y,
                kval,
                band_y,
                band_lx,
                band_hx,
                px,
                py,
                xs,
                ys,
                prefix,
                table,
                cw,
                ch,
                tol,
                -1.0,
                top,
                BOUND_SLACK,
            )
            n_exact += int(count.sum())
            found_values.append(values.ravel())
            found_where.append(where.reshape(-1, 3))
            threshold = float(values[0, top - 1])
            rest = order[SEED_SHAPES:]
            rest = rest[bounds[rest] + BOUND_SLACK >= threshold]
            if len(rest):
                chunks = min(CHUNKS, len(rest))
                # Interleave so that every chunk gets shapes of every bound: balanced work.
                perm = np.concatenate([rest[c::chunks] for c in range(chunks)])
                sizes = np.array([len(rest[c::chunks]) for c in range(chunks)])
                ptr = np.concatenate([[0], np.cumsum(sizes)])
                values, where, count = _search(
                    perm,
                    ptr,
                    rel_x,
                    rel_y,
                    kval,
                    band_y,
                    band_lx,
                    band_hx,
                    px,
                    py,
                    xs,
                    ys,
                    prefix,
                    table,
                    cw,
                    ch,
                    tol,
                    threshold,
                    top,
                    BOUND_SLACK,
                )
                n_exact += int(count.sum())
                found_values.append(values.ravel())
                found_where.append(where.reshape(-1, 3))
    finally:
        numba.set_num_threads(previous)

    candidates: list[np.ndarray] = []
    if found_values:
        values = np.concatenate(found_values)
        where = np.concatenate(found_where)
        keep = where[:, 0] >= 0
        for s, i, j in where[keep][np.argsort(-values[keep], kind="stable")][:top]:
            candidates.append(_lattice_state(lattice, tuple(grid[live[s]]), int(i), int(j)))
    if not candidates:
        # Every shape has k = 0 (or the map is empty): CTOR is 0 everywhere.
        candidates.append(_lattice_state(lattice, (0, 0, 0, 0), 0, 0))
    states = np.array(candidates)
    # Report the core's own value for each state (what the env's info["ctor"] says).
    exact = _core_ctor(states, relevance, cfg)
    ranking = np.argsort(-exact, kind="stable")
    pairs = tuple((states[r], float(exact[r])) for r in ranking)
    return OptimumResult(
        state=pairs[0][0],
        ctor=pairs[0][1],
        top=pairs,
        lattice_size=k_size,
        n_states=k_size**6,
        n_exact=n_exact,
        seconds=time.perf_counter() - start,
    )


def _core_ctor(states: np.ndarray, relevance: np.ndarray, config: EnvConfig) -> np.ndarray:
    """CTOR by the core's functions, exactly as :class:`SwarmPatrolEnv` computes it."""
    from swarm_patrol.core.coverage import footprint_masks, observed_relevance

    corners = footprint(states, config.sensor_width, config.sensor_height)
    k = penalty(polygon_area(corners), config.k_corners)
    masks = footprint_masks(corners, config.width, config.height, relevance.shape)
    return k * observed_relevance(masks, relevance)


# Minimum number of actions between two states (DESIGN section 9) -------------------------


def _direction_grid(lattice_size: int) -> int:
    """L = lcm(K, 4): every move direction is an L-th root of unity (eq. 14)."""
    return lattice_size * 4 // math.gcd(lattice_size, 4)


def move_direction(action: int, heading_index: int, lattice_size: int) -> int | None:
    """Index j of the move's direction ``exp(2 pi i j / L)``, L = lcm(K, 4); None if no move.

    MoveForward goes along psi, MoveBackward along psi + pi, MoveLeft along psi + pi/2,
    MoveRight along psi - pi/2 (DESIGN section 3).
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
    """The minimum number of actions from one state to another (DESIGN section 9).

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
    from swarm_patrol.core.kinematics import DroneStates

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
