"""The exact CTOR optimum over the K^6 state lattice, and CTOR of arbitrary states.

:func:`exact_optimum` is the paper's sec. 4 brute force made fast by branch and bound
(how, and why the answer stays the exhaustive one: :mod:`swarm_patrol.optimal.kernels`).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numba
import numpy as np

from swarm_patrol.checks import check_int
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.airspace import bound_relevance
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import TIE_TOLERANCE, cell_centres, penalty
from swarm_patrol.core.kinematics import Lattice
from swarm_patrol.core.maps import load_relevance_map
from swarm_patrol.optimal.kernels import (
    band_extents,
    polygon_sums_kernel,
    search_shapes,
    shape_bounds,
)

#: Shapes searched first, in one chunk, to seed the incumbent for the parallel search.
SEED_SHAPES = 64
#: Chunks of the parallel search (many more than threads, so that work balances).
CHUNKS = 256
#: Absolute slack of the pruning test: bounds within it of the incumbent are searched.
#: Sums are of a map normalised to 1, so rounding errors are ~1e-16.
BOUND_SLACK = 1e-12
#: Bands of the tighter bound (a shape's y-range split in this many x-extents).
N_BANDS = 6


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
        return polygon_sums_kernel(corners, xs, ys, prefix, width / cols, height / rows, tol)
    finally:
        numba.set_num_threads(previous)


def _lattice_state(lattice: Lattice, shape_index: tuple[int, int, int, int], i: int, j: int):
    a, b, c, d = shape_index
    return np.array(
        [lattice.x[i], lattice.y[j], lattice.z[a], lattice.psi[b], lattice.phi[c], lattice.f[d]]
    )


@dataclasses.dataclass(frozen=True)
class _Shapes:
    """The lattice's footprint shapes with k > 0, placed at x = y = 0.

    Attributes:
        grid: ``(K^4, 4)`` lattice indices (z, psi, phi, f) of every shape.
        live: Indices into ``grid`` of the shapes with k > 0.
        rel_x, rel_y: ``(S, 4)`` their corners relative to the drone's position.
        kval: ``(S,)`` their penalties k.
    """

    grid: np.ndarray
    live: np.ndarray
    rel_x: np.ndarray
    rel_y: np.ndarray
    kval: np.ndarray


def _live_shapes(lattice: Lattice, cfg: EnvConfig) -> _Shapes:
    """Every (z, psi, phi, f) shape at x = y = 0 with its k (area is psi-independent, but
    computing it per shape is cheap and avoids a second code path); those with k > 0."""
    k_size = lattice.size
    grid = np.stack(np.meshgrid(*(np.arange(k_size),) * 4, indexing="ij"), axis=-1).reshape(-1, 4)
    shape_states = np.zeros((len(grid), 6))
    shape_states[:, 2] = lattice.z[grid[:, 0]]
    shape_states[:, 3] = lattice.psi[grid[:, 1]]
    shape_states[:, 4] = lattice.phi[grid[:, 2]]
    shape_states[:, 5] = lattice.f[grid[:, 3]]
    rel = footprint(shape_states, cfg.sensor_width, cfg.sensor_height)
    kval = penalty(polygon_area(rel), cfg.k_corners)
    live = np.flatnonzero(kval > 0)
    return _Shapes(
        grid=grid,
        live=live,
        rel_x=np.ascontiguousarray(rel[live, :, 0]),
        rel_y=np.ascontiguousarray(rel[live, :, 1]),
        kval=np.ascontiguousarray(kval[live]),
    )


def _branch_and_bound(
    fixed: tuple, bounds: np.ndarray, top: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """The best ``top`` values and their (shape, i, j) found by :func:`search_shapes`
    (-1 where a chunk found fewer), and the count of exact evaluations.

    The :data:`SEED_SHAPES` shapes of the highest bound are searched first, in one
    chunk; their ``top``-th value then prunes the other shapes, searched in parallel
    chunks. ``fixed`` holds the kernel's arguments after the chunking.
    """
    order = np.argsort(-bounds, kind="stable")
    seed = order[:SEED_SHAPES]
    values, where, count = search_shapes(
        seed, np.array([0, len(seed)]), *fixed, -1.0, top, BOUND_SLACK
    )
    n_exact = int(count.sum())
    found_values, found_where = [values.ravel()], [where.reshape(-1, 3)]
    threshold = float(values[0, top - 1])
    rest = order[SEED_SHAPES:]
    rest = rest[bounds[rest] + BOUND_SLACK >= threshold]
    if len(rest):
        chunks = min(CHUNKS, len(rest))
        # Interleave so that every chunk gets shapes of every bound: balanced work.
        perm = np.concatenate([rest[c::chunks] for c in range(chunks)])
        sizes = np.array([len(rest[c::chunks]) for c in range(chunks)])
        ptr = np.concatenate([[0], np.cumsum(sizes)])
        values, where, count = search_shapes(perm, ptr, *fixed, threshold, top, BOUND_SLACK)
        n_exact += int(count.sum())
        found_values.append(values.ravel())
        found_where.append(where.reshape(-1, 3))
    return np.concatenate(found_values), np.concatenate(found_where), n_exact


def _allowed_positions(cfg: EnvConfig) -> np.ndarray:
    """``(K, K)`` uint8: 1 where the lattice position (x_i, y_j) is in the airspace."""
    k = cfg.lattice_size
    allowed = np.zeros((k, k), dtype=np.uint8)
    if cfg.airspace is None:
        allowed[:] = 1
    else:
        cells = cfg.airspace.start_cells(cfg.width, cfg.height, k)
        allowed[cells[:, 0], cells[:, 1]] = 1
    return allowed


def _search_lattice(
    relevance: np.ndarray, cfg: EnvConfig, lattice: Lattice, top: int
) -> tuple[list[np.ndarray], int]:
    """The best ``top`` lattice states by the search's own values (fewer if fewer have
    k > 0 and a positive value), best first, and the count of exact evaluations."""
    rows, cols = relevance.shape
    cw, ch = cfg.width / cols, cfg.height / rows
    xs, ys = cell_centres(cfg.width, cfg.height, relevance.shape)
    tol = TIE_TOLERANCE * max(cfg.width, cfg.height)
    prefix, table = _tables(relevance)
    shapes = _live_shapes(lattice, cfg)
    if not len(shapes.live):
        return [], 0
    rel_x, rel_y, kval, px, py = shapes.rel_x, shapes.rel_y, shapes.kval, lattice.x, lattice.y
    band_y, band_lx, band_hx = band_extents(rel_x, rel_y, N_BANDS)
    bounds = shape_bounds(rel_x, rel_y, kval, px, py, table, cw, ch)
    fixed = (rel_x, rel_y, kval, band_y, band_lx, band_hx, px, py, _allowed_positions(cfg),
             xs, ys, prefix, table, cw, ch, tol)  # fmt: skip
    values, where, n_exact = _branch_and_bound(fixed, bounds, top)
    keep = where[:, 0] >= 0
    best = where[keep][np.argsort(-values[keep], kind="stable")][:top]
    states = [
        _lattice_state(lattice, tuple(shapes.grid[shapes.live[s]]), int(i), int(j))
        for s, i, j in best
    ]
    return states, n_exact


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
        ``linspace(0, W, K)``, y likewise, psi ``k 2 pi / K`` (:class:`Lattice`). With a
        ``boundary`` or ``no_fly`` zones, only the positions a drone may hold count, and
        the map's relevance outside the boundary is 0, as in the env.
    """
    check_int("top", top)
    start = time.perf_counter()
    relevance = load_relevance_map(relevance_map)
    cfg = _resolve_config(relevance, K, config, options)
    relevance = bound_relevance(cfg, relevance, "relevance map")
    lattice = Lattice.from_config(cfg)
    previous = _set_threads(threads)
    try:
        candidates, n_exact = _search_lattice(relevance, cfg, lattice, top)
    finally:
        numba.set_num_threads(previous)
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
        lattice_size=lattice.size,
        n_states=lattice.size**6,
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
