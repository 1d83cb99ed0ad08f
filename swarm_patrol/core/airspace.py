"""The airspace: an optional boundary polygon and no-fly zones (docs/sites.md).

A drone's (x, y) is allowed when it lies inside or on the boundary (if there is one) and
not strictly inside any no-fly zone. A point within ``EDGE_TOLERANCE`` times the area's
larger side of a polygon's edge counts as on it, so that a lattice move that lands on an
edge up to rounding is allowed whatever the last bit. A move to a position that is not
allowed is blocked, as a move out of the area is (:func:`swarm_patrol.core.kinematics.propose`).
The compiled kernels (:mod:`swarm_patrol.fast.airspace`) run the same test, in the same
order of operations.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import numpy as np

from swarm_patrol.core.kinematics import EDGE_TOLERANCE

#: Polygon kinds of :meth:`Airspace.packed`.
BOUNDARY, NO_FLY = 0, 1

Polygon = tuple[tuple[float, float], ...]


def check_polygon(vertices: object, name: str) -> Polygon:
    """``vertices`` as a tuple of (x, y) floats, if they make a simple polygon.

    A vertex equal to the one before it (the closing vertex, equal to the first, included)
    is dropped.

    Raises:
        ValueError: fewer than 3 vertices, non-finite values, zero area, or edges that cross
            (the message says which, with shapely's reason).
    """
    import shapely
    from shapely.geometry import Polygon as ShapelyPolygon

    try:
        array = np.asarray(vertices, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a list of (x, y) vertices, got {vertices!r}") from exc
    if array.ndim != 2 or array.shape[1] != 2:
        raise ValueError(f"{name} must be a list of (x, y) vertices, got shape {array.shape}")
    # Repeated vertices (a closing one included) would make zero-length edges.
    if len(array) > 1:
        array = array[np.r_[True, np.any(array[1:] != array[:-1], axis=1)]]
    if len(array) > 1 and np.array_equal(array[0], array[-1]):
        array = array[:-1]
    if len(array) < 3:
        raise ValueError(f"{name} needs at least 3 vertices, got {len(array)}")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} has NaN or infinite coordinates")
    polygon = ShapelyPolygon(array)
    if not polygon.is_valid:
        reason = shapely.is_valid_reason(polygon)
        raise ValueError(f"{name} is not a simple polygon ({reason}): its edges must not cross")
    if not polygon.area > 0:
        raise ValueError(f"{name} has zero area")
    return tuple((float(x), float(y)) for x, y in array)


@dataclasses.dataclass(frozen=True, eq=False)
class Airspace:
    """The polygons that limit where drones fly, in env metres.

    Attributes:
        polygons: ``(V, 2)`` vertex arrays, each ring open (its last vertex is not the first).
        kinds: :data:`BOUNDARY` or :data:`NO_FLY` per polygon.
        tol: The on-edge distance, metres.
    """

    polygons: tuple[np.ndarray, ...]
    kinds: tuple[int, ...]
    tol: float
    # Grids derived from the airspace, kept with it (not in a module-wide cache, which
    # would keep every episode's random zones alive).
    _grids: dict = dataclasses.field(default_factory=dict, repr=False)

    def _grid(self, key: tuple, make: Callable[[], np.ndarray]) -> np.ndarray:
        """``make()``, computed once per ``key`` and read-only."""
        if key not in self._grids:
            grid = make()
            grid.flags.writeable = False
            self._grids[key] = grid
        return self._grids[key]

    def allowed(self, xy: np.ndarray) -> np.ndarray:
        """``(...)`` bool: whether each ``xy (..., 2)`` position may hold a drone."""
        return self.refusal(xy) == 0

    def refusal(self, xy: np.ndarray) -> np.ndarray:
        """``(...)`` int8: 0 where ``xy`` is allowed, else 1 + the kind of the first polygon
        that refuses it (1: outside the boundary, 2: inside a no-fly zone)."""
        xy = np.asarray(xy, dtype=np.float64)
        out = np.zeros(xy.shape[:-1], dtype=np.int8)
        for polygon, kind in zip(self.polygons, self.kinds, strict=True):
            inside, near = _inside_near(xy, polygon, self.tol)
            refused = ~(inside | near) if kind == BOUNDARY else (inside & ~near)
            out = np.where((out == 0) & refused, np.int8(kind + 1), out)
        return out

    def start_cells(self, width: float, height: float, k: int) -> np.ndarray:
        """``(P, 2)`` int: the (x, y) index pairs of the K x K lattice positions over
        ``width`` x ``height`` where a drone may start (read-only)."""

        def make() -> np.ndarray:
            xs, ys = np.linspace(0.0, width, k), np.linspace(0.0, height, k)
            i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
            ok = self.allowed(np.stack([xs[i], ys[j]], axis=-1))
            return np.stack([i[ok], j[ok]], axis=1).astype(np.int64)

        return self._grid(("starts", width, height, k), make)

    def inside_boundary(self, width: float, height: float, shape: tuple[int, int]) -> np.ndarray:
        """``(m, n)`` bool: the cells whose centres lie inside or on the boundary (every cell
        without one), read-only."""

        def make() -> np.ndarray:
            if BOUNDARY not in self.kinds:
                return np.ones(shape, dtype=bool)
            ring, near = _inside_near(
                _centres(width, height, shape), self.polygons[self.kinds.index(BOUNDARY)], self.tol
            )
            return ring | near

        return self._grid(("inside", width, height, shape), make)

    def forbidden_cells(self, width: float, height: float, shape: tuple[int, int]) -> np.ndarray:
        """``(m, n)`` float32: 1 where a cell's centre is not allowed (``observe_zones``)."""

        def make() -> np.ndarray:
            return (~self.allowed(_centres(width, height, shape))).astype(np.float32)

        return self._grid(("forbidden", width, height, shape), make)


def _centres(width: float, height: float, shape: tuple[int, int]) -> np.ndarray:
    """``(m, n, 2)``: the (x, y) of every cell's centre."""
    from swarm_patrol.core.coverage import cell_centres

    return np.stack(np.meshgrid(*cell_centres(width, height, shape)), axis=-1)


def _inside_near(xy: np.ndarray, polygon: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Crossing-number inside test and the within-``tol``-of-an-edge test of ``xy (..., 2)``."""
    x, y = xy[..., 0], xy[..., 1]
    inside = np.zeros(x.shape, dtype=bool)
    near = np.zeros(x.shape, dtype=bool)
    count = len(polygon)
    for v in range(count):
        ax, ay = polygon[v]
        bx, by = polygon[(v + 1) % count]
        ex, ey = bx - ax, by - ay
        t = np.clip(((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        dx, dy = x - (ax + t * ex), y - (ay + t * ey)
        near |= dx * dx + dy * dy <= tol * tol
        straddles = (ay > y) != (by > y)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            cross = ax + (y - ay) * ex / ey
        inside ^= straddles & (x < cross)
    return inside, near


@functools.lru_cache(maxsize=64)
def airspace_of(
    width: float, height: float, boundary: Polygon | None, no_fly: tuple[Polygon, ...]
) -> Airspace | None:
    """The airspace of a config's ``boundary`` and ``no_fly``, or None if it has neither."""
    if boundary is None and not no_fly:
        return None
    polygons = ([] if boundary is None else [boundary]) + list(no_fly)
    kinds = ([] if boundary is None else [BOUNDARY]) + [NO_FLY] * len(no_fly)
    arrays = tuple(np.asarray(p, dtype=np.float64) for p in polygons)
    for array in arrays:
        array.flags.writeable = False
    return Airspace(arrays, tuple(kinds), edge_tolerance(width, height))


def edge_tolerance(width: float, height: float) -> float:
    """The on-edge distance of a ``width`` x ``height`` area's airspace, metres."""
    return EDGE_TOLERANCE * max(width, height)


def random_zones(
    width: float, height: float, count: int, rng: np.random.Generator, size: float = 0.1
) -> tuple[Polygon, ...]:
    """``count`` no-fly zones: rectangles with uniform centres over the area, sides of
    ``size`` to 2 ``size`` of the smaller side and a uniform rotation (seeded by ``rng``)."""
    zones = []
    side = min(width, height)
    for _ in range(count):
        cx, cy = rng.uniform(0, width), rng.uniform(0, height)
        half = rng.uniform(size, 2 * size, 2) * side / 2
        angle = rng.uniform(0, np.pi)
        turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half @ turn.T
        zones.append(tuple((float(cx + x), float(cy + y)) for x, y in corners))
    return tuple(zones)


def forbidden_cells(config: object) -> np.ndarray:
    """``(m, n)`` float32 of ``config``'s map grid: 1 where a cell's centre is not allowed
    (what ``observe_zones`` shows), all 0 without an airspace."""
    space = config.airspace  # type: ignore[attr-defined]
    shape = config.map_shape  # type: ignore[attr-defined]
    if space is None:
        return np.zeros(shape, dtype=np.float32)
    return space.forbidden_cells(config.width, config.height, shape)  # type: ignore[attr-defined]


def bound_relevance(config: object, relevance: np.ndarray, name: str) -> np.ndarray:
    """``relevance`` with the cells outside ``config``'s boundary set to 0, renormalised.

    Raises:
        ValueError: the boundary leaves no relevance.
    """
    space = config.airspace  # type: ignore[attr-defined]
    if space is None or BOUNDARY not in space.kinds:
        return relevance
    inside = space.inside_boundary(config.width, config.height, relevance.shape)  # type: ignore[attr-defined]
    kept = np.where(inside, relevance, 0.0)
    total = kept.sum()
    if not total > 0:
        raise ValueError(f"the boundary excludes all of the {name}'s relevance")
    return kept / total
