"""Compiled battery kernels of the ``"numba"`` backend: :func:`swarm_patrol.core.battery.at_base`
and :func:`~swarm_patrol.core.battery.drain` for one drone, with the reference's
floating-point operations in the same order, so that both backends charge, drain and lose
the same drones (docs/batteries.md)."""

from __future__ import annotations

import numba

_jit = numba.njit(cache=True, nogil=True)


@_jit
def dark(e, i, radius2, bases, xy, idx, lost, charging, lo, hi):
    """battery.at_base for drone ``i`` of copy ``e`` (``radius2``: the base radius squared)
    into ``charging``; a charging or lost drone's spans are emptied, so that its camera
    observes no cell. Returns whether."""
    near = False
    if idx[e, i, 0] == 0:
        for b in range(bases.shape[0]):
            dx = xy[e, i, 0] - bases[b, 0]
            dy = xy[e, i, 1] - bases[b, 1]
            if dx * dx + dy * dy <= radius2:
                near = True
    charging[e, i] = near and not lost[e, i]
    if near or lost[e, i]:
        for r in range(lo.shape[2]):
            hi[e, i, r] = lo[e, i, r]
        return True
    return False


@_jit
def drain(e, i, action, hover, charge, costs, blocked, charging, level, lost):
    """battery.drain for drone ``i`` of copy ``e``, in place (``lost`` marks a new loss):
    ``hover`` and ``charge`` are the per-step shares of hovering and charging, ``costs``
    each action's share."""
    if lost[e, i]:
        return
    if charging[e, i]:
        level[e, i] = min(level[e, i] + charge, 1.0)
        return
    after = level[e, i] - (hover if blocked[e, i] else costs[action])
    if after <= 0.0:
        lost[e, i] = True
    level[e, i] = max(after, 0.0)
