"""Compiled airspace test of the ``"numba"`` backend: :meth:`Airspace.allowed
<swarm_patrol.core.airspace.Airspace.allowed>` of one point, with the reference's
floating-point operations in the same order, so that both backends block the same moves.

Each env copy has its own airspace (random no-fly zones differ per episode); :func:`packed`
puts all of them in the flat arrays the kernels take.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

from swarm_patrol.core.airspace import NO_FLY, Airspace

#: ``(vertices (V, 2), starts (P + 1,), kinds (P,), first (E + 1,))``: polygon p is
#: ``vertices[starts[p]:starts[p + 1]]`` of kind ``kinds[p]``, and copy e's polygons are
#: ``first[e]`` to ``first[e + 1]``.
Packed = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def packed(spaces: Sequence[Airspace | None]) -> Packed:
    """Every copy's airspace (None: none) as the kernels' :data:`Packed` arrays."""
    polygons = [p for s in spaces if s is not None for p in s.polygons]
    kinds = [k for s in spaces if s is not None for k in s.kinds]
    counts = [0 if s is None else len(s.polygons) for s in spaces]
    vertices = np.concatenate([np.zeros((0, 2)), *polygons])
    starts = np.cumsum([0, *(len(p) for p in polygons)]).astype(np.int64)
    first = np.cumsum([0, *counts]).astype(np.int64)
    return np.ascontiguousarray(vertices), starts, np.asarray(kinds, dtype=np.int64), first


_jit = numba.njit(cache=True, nogil=True)


@_jit
def _inside_near(x, y, vertices, first, last, tol):
    """airspace._inside_near of one point and polygon ``vertices[first:last]``."""
    inside = False
    near = False
    count = last - first
    for v in range(count):
        ax, ay = vertices[first + v, 0], vertices[first + v, 1]
        w = first + (v + 1) % count
        bx, by = vertices[w, 0], vertices[w, 1]
        ex, ey = bx - ax, by - ay
        t = min(max(((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        dx, dy = x - (ax + t * ex), y - (ay + t * ey)
        if dx * dx + dy * dy <= tol * tol:
            near = True
        if (ay > y) != (by > y) and x < ax + (y - ay) * ex / ey:
            inside = not inside
    return inside, near


@_jit
def allowed(x, y, air, e, tol):
    """Airspace.allowed of one point in copy ``e``; ``air`` is :data:`Packed`."""
    vertices, starts, kinds, first = air
    for p in range(first[e], first[e + 1]):
        inside, near = _inside_near(x, y, vertices, starts[p], starts[p + 1], tol)
        if kinds[p] == NO_FLY:
            if inside and not near:
                return False
        elif not (inside or near):
            return False
    return True
