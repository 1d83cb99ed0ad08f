"""Compiled airspace test of the ``"numba"`` backend: :meth:`Airspace.allowed
<swarm_patrol.core.airspace.Airspace.allowed>` of one point, with the reference's
floating-point operations in the same order, so that both backends block the same moves.
"""

from __future__ import annotations

import numba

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
def allowed(x, y, air, tol):
    """Airspace.allowed of one point; ``air`` is Airspace.packed (no polygons: allowed)."""
    vertices, starts, kinds = air
    for p in range(kinds.shape[0]):
        inside, near = _inside_near(x, y, vertices, starts[p], starts[p + 1], tol)
        if kinds[p] == 0 and not (inside or near):
            return False
        if kinds[p] == 1 and inside and not near:
            return False
    return True
