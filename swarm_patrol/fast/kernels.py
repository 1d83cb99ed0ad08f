"""Compiled kernels of the ``"numba"`` backend: every drone of every env copy in one call.

Each kernel does what the numpy reference in :mod:`swarm_patrol.core` does, with the same
floating-point operations in the same order wherever the result decides something
discrete: which cells a footprint observes (the tie rule of
:mod:`swarm_patrol.core.coverage`), which map cell a crop pixel samples, whether a move is
blocked. Masks, observations, states and temporal masks are therefore equal bit for bit;
only sums (observed relevance, CTOR, rewards, the coverage score) are accumulated in
another order and agree to rounding (about 1e-16). ``fastmath`` is off everywhere except
in those sums, which may be reordered and fused.

- ``footprint``: :func:`swarm_patrol.core.camera.footprint` (eq. 15-17), with cos and sin
  from lattice tables built by numpy.
- scanline fill: :func:`swarm_patrol.core.coverage.footprint_masks` as one column interval
  per map row. Each edge's inside test, evaluated exactly as the reference evaluates it,
  is monotone along a row (IEEE rounding is monotone), so an interval found from an
  estimate and then corrected by exact tests is the same set of cells.
- CTOR and rewards (eq. 18-20), the temporal update (eq. 21 and the resolution rule),
  :func:`swarm_patrol.core.kinematics.propose` and ``enforce_separation``, and the
  rotated crops of :mod:`swarm_patrol.core.observation` (the sample positions computed
  as the reference computes them, a row at a time so that the loop vectorises).

Array layout: ``E`` env copies, ``N`` drones, a map of ``m x n`` cells; spans ``lo, hi``
``(E, N, m)`` hold the observed columns ``lo <= c < hi`` of each row (empty: ``lo = hi``).
``grids (E, 2, m n + 1)`` float32 holds, per copy, the flat map ``M / max(R)`` (or its
window mean, :mod:`swarm_patrol.fast.pixels`) that channel 0 samples and a scratch grid of
one drone's footprint for channel 1, each with a last cell that stays 0 for the samples
outside the map.
Kernels are compiled on first use and cached on disk (``cache=True``): the first run on
a machine compiles for about 10 s, later processes load the cache in well under a
second.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from swarm_patrol.fast.airspace import allowed as _allowed
from swarm_patrol.fast.battery import dark as _dark
from swarm_patrol.fast.battery import drain as _drain
from swarm_patrol.fast.pixels import mean_plane as _mean_plane

# Layout of the float parameter vector ``par``.
WIDTH, HEIGHT, CELL_W, CELL_H, TOL, DELTA, EDGE_X, EDGE_Y = range(8)
A0, A1, A2, A3, FLOOR, RECOVERY, SEPARATION, SCALE_C, SCALE_R, NUDGE, REWARD_SCALE = range(8, 19)
AIR_TOL, BASE_R2, HOVER, CHARGE = 19, 20, 21, 22
N_PAR = 23
# Layout of the integer flag vector ``flags``.
# BATTERY_OBS: the battery-level channel (the home plane follows it); 0 without.
# WINDOW_R, WINDOW_C: EnvConfig.obs_window, the cells a pixel averages (1, 1: nearest).
DYNAMIC, PAPER_RULE, DIFFERENCE, OTHERS, BASE, ZONES, BATTERY, BATTERY_OBS = range(8)
WINDOW_R, WINDOW_C = 8, 9
N_FLAGS = 10
# Columns of the per-drone results ``values (E, N, 5)``.
AREA, K_PEN, RHO, CTOR, REWARD = range(5)
N_VALUES = 5
# Rows of the lattice table ``lat (8, K)``.
Z, PSI, PHI, F, COS_PSI, SIN_PSI, COS_PHI, SIN_PHI = range(8)

_jit = numba.njit(cache=True, nogil=True)


@_jit
def _penalty(area: float, a0: float, a1: float, a2: float, a3: float) -> float:
    """:func:`swarm_patrol.core.coverage.penalty` for one area."""
    if a1 == a0:
        up = 1.0 if area >= a0 else 0.0
    else:
        up = min(max((area - a0) / (a1 - a0), 0.0), 1.0)
    if a3 == a2:
        down = 1.0 if area <= a3 else 0.0
    else:
        down = min(max((a3 - area) / (a3 - a2), 0.0), 1.0)
    return min(up, down)


@_jit
def _views(e, i, par, lat, corner, xs, ys, xy, idx, edge, corners, values, states, lo, hi):
    """Footprint, area, k, state row and row spans of drone ``i`` of copy ``e``."""
    rows = ys.shape[0]
    cols = xs.shape[0]
    x = xy[e, i, 0]
    y = xy[e, i, 1]
    iz, ip, it, jf = idx[e, i, 0], idx[e, i, 1], idx[e, i, 2], idx[e, i, 3]
    z = lat[Z, iz]
    f = lat[F, jf]
    cp, sp = lat[COS_PSI, ip], lat[SIN_PSI, ip]
    ct, st = lat[COS_PHI, it], lat[SIN_PHI, it]
    states[e, i, 0] = x
    states[e, i, 1] = y
    states[e, i, 2] = z
    states[e, i, 3] = lat[PSI, ip]
    states[e, i, 4] = lat[PHI, it]
    states[e, i, 5] = f
    # camera.footprint, operation by operation.
    for v in range(4):
        vx = corner[0, v]
        vz = corner[1, v]
        ty = f * ct + vz * st
        tz = -f * st + vz * ct
        wx = sp * vx + cp * ty
        wy = -cp * vx + sp * ty
        d = -z / tz
        corners[e, i, v, 0] = x + d * wx
        corners[e, i, v, 1] = y + d * wy
    # camera.polygon_area: numpy sums the four terms left to right.
    total = 0.0
    for v in range(4):
        w = (v + 1) % 4
        total += (
            corners[e, i, v, 0] * corners[e, i, w, 1] - corners[e, i, w, 0] * corners[e, i, v, 1]
        )
    area = 0.5 * abs(total)
    values[e, i, AREA] = area
    values[e, i, K_PEN] = _penalty(area, par[A0], par[A1], par[A2], par[A3])
    # coverage.footprint_masks: the bounding box grown by a cell, then the edge tests.
    cw, ch = par[CELL_W], par[CELL_H]
    min_x = min(
        min(corners[e, i, 0, 0], corners[e, i, 1, 0]), min(corners[e, i, 2, 0], corners[e, i, 3, 0])
    )
    max_x = max(
        max(corners[e, i, 0, 0], corners[e, i, 1, 0]), max(corners[e, i, 2, 0], corners[e, i, 3, 0])
    )
    min_y = min(
        min(corners[e, i, 0, 1], corners[e, i, 1, 1]), min(corners[e, i, 2, 1], corners[e, i, 3, 1])
    )
    max_y = max(
        max(corners[e, i, 0, 1], corners[e, i, 1, 1]), max(corners[e, i, 2, 1], corners[e, i, 3, 1])
    )
    c0 = max(math.floor(min_x / cw) - 1, 0)
    r0 = max(math.floor(min_y / ch) - 1, 0)
    c1 = min(math.ceil(max_x / cw) + 1, cols)
    r1 = min(math.ceil(max_y / ch) + 1, rows)
    tol = par[TOL]
    for v in range(4):
        w = (v + 1) % 4
        ex = corners[e, i, w, 0] - corners[e, i, v, 0]
        ey = corners[e, i, w, 1] - corners[e, i, v, 1]
        edge[0, v] = ex
        edge[1, v] = ey
        edge[2, v] = ex * corners[e, i, v, 1] - ey * corners[e, i, v, 0] - tol * math.hypot(ex, ey)
    for r in range(rows):
        lo[e, i, r] = 0
        hi[e, i, r] = 0
    if c0 >= c1 or r0 >= r1:
        return
    for r in range(r0, r1):
        left, right = c0, c1  # the interval [left, right) of columns inside every edge
        yr = ys[r]
        for v in range(4):
            a = edge[0, v] * yr
            b = edge[1, v]
            o = edge[2, v]
            # Inside edge v: (a - b * xs[c]) - o >= 0, as in the reference.
            if b == 0.0:
                if not a - b * xs[c0] - o >= 0.0:
                    left = right
            elif b > 0.0:  # a prefix of the columns: find its last one
                est = (a - o) / b / cw - 0.5
                if not est >= c0 - 1:
                    m = c0 - 1
                elif est > c1 - 1:
                    m = c1 - 1
                else:
                    m = math.floor(est)
                while m >= c0 and not a - b * xs[m] - o >= 0.0:
                    m -= 1
                while m + 1 < c1 and a - b * xs[m + 1] - o >= 0.0:
                    m += 1
                right = min(right, m + 1)
            else:  # a suffix: find its first column
                est = (a - o) / b / cw - 0.5
                if not est >= c0:
                    m = c0
                elif est > c1:
                    m = c1
                else:
                    m = math.ceil(est)
                while m < c1 and not a - b * xs[m] - o >= 0.0:
                    m += 1
                while m - 1 >= c0 and a - b * xs[m - 1] - o >= 0.0:
                    m -= 1
                left = max(left, m)
            if left >= right:
                break
        if left < right:
            lo[e, i, r] = left
            hi[e, i, r] = right


#: Sums need no fixed order (they match the reference to rounding, not bit for bit), so
#: their loops may be reordered and vectorised.
_jit_sum = numba.njit(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"})


@_jit_sum
def _rho(e, i, lo, hi, relevance, mask):
    """Sum of ``relevance * mask`` over drone ``i``'s cells (eq. 18 on M = R S)."""
    total = 0.0
    for r in range(relevance.shape[1]):
        rel, msk = relevance[e, r], mask[e, r]
        for c in range(lo[e, i, r], hi[e, i, r]):
            total += rel[c] * msk[c]
    return total


@_jit_sum
def _sum(a):
    """``sum(a)`` of a 1-D array, in any order."""
    total = 0.0
    for j in range(a.shape[0]):
        total += a[j]
    return total


@_jit
def observer_counts(e, lo, hi, count):
    """How many drones of copy ``e`` observe each cell, into ``count (m, n)``."""
    count[:, :] = 0
    for i in range(lo.shape[1]):
        for r in range(count.shape[0]):
            for c in range(lo[e, i, r], hi[e, i, r]):
                count[r, c] += 1


@_jit_sum
def _rho_alone(e, i, lo, hi, count, relevance, mask):
    """Like :func:`_rho`, over the cells no other drone observes (the difference reward)."""
    total = 0.0
    for r in range(relevance.shape[1]):
        for c in range(lo[e, i, r], hi[e, i, r]):
            if count[r, c] == 1:
                total += relevance[e, r, c] * mask[e, r, c]
    return total


@_jit
def _propose(e, i, action, par, lat, directions, steps, air, xy, idx):
    """kinematics.propose for one drone, in place; returns ``blocked``."""
    if action < 4:
        heading = idx[e, i, 1]
        px = xy[e, i, 0] + par[DELTA] * directions[heading, action, 0]
        py = xy[e, i, 1] + par[DELTA] * directions[heading, action, 1]
        w, h = par[WIDTH], par[HEIGHT]
        tx, ty = par[EDGE_X], par[EDGE_Y]
        if px < -tx or px > w + tx or py < -ty or py > h + ty:
            return True
        px, py = min(max(px, 0.0), w), min(max(py, 0.0), h)
        if not _allowed(px, py, air, e, par[AIR_TOL]):
            return True
        xy[e, i, 0] = px
        xy[e, i, 1] = py
        return False
    size = lat.shape[1]
    new = np.empty(4, np.int64)
    for j in range(4):
        new[j] = idx[e, i, j] + steps[action, j]
    new[1] %= size  # yaw wraps modulo 2 pi
    for j in range(4):
        if new[j] < 0 or new[j] >= size:
            return True
    for j in range(4):
        idx[e, i, j] = new[j]
    return False


@_jit
def _masks_copy(e, par, directions, steps, air, xy, idx, out):
    """kinematics.action_masks of copy ``e``'s drones into ``out[e] (N, A)`` int8: 1 where
    :func:`_propose` would not block the action (the same tests, not applied)."""
    size = directions.shape[0]
    w, h, tx, ty, delta = par[WIDTH], par[HEIGHT], par[EDGE_X], par[EDGE_Y], par[DELTA]
    for i in range(xy.shape[1]):
        heading = idx[e, i, 1]
        for a in range(4):
            px = xy[e, i, 0] + delta * directions[heading, a, 0]
            py = xy[e, i, 1] + delta * directions[heading, a, 1]
            inside = not (px < -tx or px > w + tx or py < -ty or py > h + ty)
            if inside:
                px, py = min(max(px, 0.0), w), min(max(py, 0.0), h)
                inside = _allowed(px, py, air, e, par[AIR_TOL])
            out[e, i, a] = 1 if inside else 0
        for a in range(4, steps.shape[0]):
            legal = 1
            for j in range(4):
                value = idx[e, i, j] + steps[a, j]
                if j == 1:
                    value %= size  # yaw wraps modulo 2 pi
                if value < 0 or value >= size:
                    legal = 0
            out[e, i, a] = legal


@_jit
def action_masks(par, directions, steps, air, xy, idx, out):
    """kinematics.action_masks of every drone of every copy into ``out (E, N, A)``."""
    for e in range(xy.shape[0]):
        _masks_copy(e, par, directions, steps, air, xy, idx, out)


@_jit
def _separate(e, old_xy, old_idx, lat, separation, xy, idx, blocked):
    """kinematics.enforce_separation, in place: drones resolved in agent order."""
    n = xy.shape[1]
    final = np.empty((n, 3))
    for j in range(n):
        final[j, 0] = old_xy[j, 0]
        final[j, 1] = old_xy[j, 1]
        final[j, 2] = lat[Z, old_idx[j, 0]]
    for i in range(n):
        px, py, pz = xy[e, i, 0], xy[e, i, 1], lat[Z, idx[e, i, 0]]
        if px == old_xy[i, 0] and py == old_xy[i, 1] and pz == lat[Z, old_idx[i, 0]]:
            continue
        close = False
        for j in range(n):
            if j != i:
                dx = final[j, 0] - px
                dy = final[j, 1] - py
                dz = final[j, 2] - pz
                if math.sqrt(dx * dx + dy * dy + dz * dz) < separation:
                    close = True
                    break
        if close:
            xy[e, i, 0] = old_xy[i, 0]
            xy[e, i, 1] = old_xy[i, 1]
            for j in range(4):
                idx[e, i, j] = old_idx[i, j]
            blocked[e, i] = True
        else:
            final[i, 0] = px
            final[i, 1] = py
            final[i, 2] = pz


@_jit
def _temporal(e, par, paper, lo, hi, values, relevance, peaks, sum_rel, mask_in, mask_out, grids):
    """temporal.temporal_update of copy ``e`` (not in place); refreshes the map grid.

    Returns the coverage score ``sum(R S') / sum(R)``.
    """
    rows, cols = relevance.shape[1], relevance.shape[2]
    floor, recovery = par[FLOOR], par[RECOVERY]
    k_max = np.empty(cols)
    column_sums = np.zeros(cols)  # of R S', summed at the end: no reduction in the loop
    peak = peaks[e]
    for r in range(rows):
        k_max[:] = -1.0  # -1: no drone observes the cell
        for i in range(lo.shape[1]):
            ki = values[e, i, K_PEN]
            for c in range(lo[e, i, r], hi[e, i, r]):
                k_max[c] = max(k_max[c], ki)
        s_in, s_out, rel = mask_in[e, r], mask_out[e, r], relevance[e, r]
        out = grids[e, 0, r * cols : (r + 1) * cols]
        # Branch-free so that it vectorises; the same values as the reference's np.where.
        for c in range(cols):
            s = s_in[c]
            best = k_max[c]
            if paper:
                value = floor if best >= 0.0 else min(1.0, s + recovery)
            else:
                value = s - best * (s - floor) if best > 0.0 else min(1.0, s + recovery)
            s_out[c] = value
            dynamic = rel[c] * value
            out[c] = dynamic / peak
            column_sums[c] += dynamic
    return _sum(column_sums) / sum_rel[e]


@_jit
def _sample_row(ax, ay, right_sin, right_cos, scale_c, scale_r, nudge, rows, cols, cell):
    """observation.crop_indices for one crop row: flat cell per pixel, ``rows * cols``
    (the zero cell) outside the map. Free of branches and gathers, so it vectorises."""
    outside = rows * cols
    for b in range(right_sin.shape[0]):
        # The reference adds x + forward cos first, then right sin, per pixel.
        c = math.floor((ax + right_sin[b]) * scale_c + nudge)
        r = math.floor((ay - right_cos[b]) * scale_r + nudge)
        inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
        cell[b] = r * cols + c if inside else outside


@_jit
def _crop(
    e, i, par, lat, fwd, right, xy, idx, lo, hi, grids, count, others, base, zones, battery,
    level, obs,
):  # fmt: skip
    """observation.crop_indices and gather: drone ``i``'s channels into ``obs[e, i]``;
    ``base``: the base map's channel (grids plane 2), -1 for none; ``zones``: the
    forbidden airspace's channel (the last grids plane, whose outside cell is 1), -1 for
    none; ``battery``: the battery-level channel, whose value is ``level``, followed by the
    home plane's (the grids plane before the zones', outside cell 1), -1 for none."""
    rows = lo.shape[2]
    cols = (grids.shape[2] - 1) // rows
    size = fwd.shape[0]
    ip = idx[e, i, 1]
    cp, sp = lat[COS_PSI, ip], lat[SIN_PSI, ip]
    x, y = xy[e, i, 0], xy[e, i, 1]
    scale_c, scale_r, nudge = par[SCALE_C], par[SCALE_R], par[NUDGE]
    right_sin, right_cos = right * sp, right * cp
    values, own = grids[e, 0], grids[e, 1]
    lo_i, hi_i = lo[e, i], hi[e, i]
    for r in range(rows):
        own[r * cols + lo_i[r] : r * cols + hi_i[r]] = 1.0
    cell = np.empty(size, np.int64)
    for a in range(size):
        _sample_row(
            x + fwd[a] * cp, y + fwd[a] * sp, right_sin, right_cos, scale_c, scale_r, nudge,
            rows, cols, cell,
        )  # fmt: skip
        out0, out1 = obs[e, i, 0, a], obs[e, i, 1, a]
        for b in range(size):
            j = cell[b]
            out0[b] = values[j]
            out1[b] = own[j]
        if others:
            out2 = obs[e, i, 2, a]
            for b in range(size):
                j = cell[b]
                out2[b] = 1.0 if count[j] > own[j] else 0.0
        if base >= 0:
            out_base, base_map = obs[e, i, base, a], grids[e, 2]
            for b in range(size):
                out_base[b] = base_map[cell[b]]
        if zones >= 0:
            out_zones, zone_map = obs[e, i, zones, a], grids[e, grids.shape[1] - 1]
            for b in range(size):
                out_zones[b] = zone_map[cell[b]]
        if battery >= 0:
            out_level, out_home = obs[e, i, battery, a], obs[e, i, battery + 1, a]
            home_map = grids[e, 2 + int(base >= 0)]
            for b in range(size):
                out_level[b] = level
                out_home[b] = home_map[cell[b]]
    for r in range(rows):
        own[r * cols + lo_i[r] : r * cols + hi_i[r]] = 0.0


@_jit
def _observe(e, par, flags, lat, fwd, right, xy, idx, lo, hi, grids, obs, level):
    """Every drone's observation of copy ``e``."""
    others = flags[OTHERS] != 0
    base = 2 + int(others) if flags[BASE] != 0 else -1
    zones = 2 + int(others) + int(flags[BASE] != 0) if flags[ZONES] != 0 else -1
    battery = flags[BATTERY_OBS] if flags[BATTERY_OBS] != 0 else -1
    rows = lo.shape[2]
    if others:
        count = np.zeros(grids.shape[2], np.float32)  # drones per cell, flat, zero cell last
        observer_counts(e, lo, hi, count[:-1].reshape(rows, -1))
    else:
        count = np.empty(1, np.float32)
    for i in range(xy.shape[1]):
        _crop(
            e, i, par, lat, fwd, right, xy, idx, lo, hi, grids, count, others, base, zones,
            battery, level[e, i], obs,
        )  # fmt: skip


@_jit
def _mean_grids(e, flags, relevance, mask, peak, grids, base):
    """``obs_sampling="mean"``: copy ``e``'s channel-0 grid (and the base map's) as means."""
    wr, wc = flags[WINDOW_R], flags[WINDOW_C]
    _mean_plane(relevance[e], mask[e], wr, wc, peak[e], grids[e, 0])
    if base:
        _mean_plane(relevance[e], mask[e], wr, wc, peak[e], grids[e, 2])


@_jit
def _load_copy(
    e, par, flags, lat, corner, xs, ys, fwd, right, relevance, mask, grids, obs_peak,
    xy, idx, lo, hi, corners, values, states, obs, bases, lost, charging, level,
):  # fmt: skip
    """Start an episode in copy ``e`` from its map and states: mask 1, views, observations."""
    rows, cols = relevance.shape[1], relevance.shape[2]
    for r in range(rows):
        for c in range(cols):
            mask[e, r, c] = 1.0
            grids[e, 0, r * cols + c] = relevance[e, r, c] * 1.0 / obs_peak[e]
            if flags[BASE] != 0:
                grids[e, 2, r * cols + c] = relevance[e, r, c] / obs_peak[e]
    if flags[WINDOW_R] * flags[WINDOW_C] > 1:
        _mean_grids(e, flags, relevance, mask, obs_peak, grids, flags[BASE] != 0)
    edge = np.empty((3, 4))
    for i in range(xy.shape[1]):
        _views(e, i, par, lat, corner, xs, ys, xy, idx, edge, corners, values, states, lo, hi)
        if flags[BATTERY] != 0:
            _dark(e, i, par[BASE_R2], bases, xy, idx, lost, charging, lo, hi)
        rho = _rho(e, i, lo, hi, relevance, mask)
        values[e, i, RHO] = rho
        values[e, i, CTOR] = values[e, i, K_PEN] * rho
    _observe(e, par, flags, lat, fwd, right, xy, idx, lo, hi, grids, obs, level)


@_jit
def _step_copy(
    e, actions, par, flags, lat, directions, steps, air, corner, xs, ys, fwd, right,
    relevance, obs_peak, sum_rel, mask_in, mask_out, grids, xy, idx, lo, hi,
    corners, values, states, blocked, score, obs, bases, lost, charging, level, costs,
):  # fmt: skip
    """One env step of copy ``e``: SwarmPatrolEnv.step of the reference, in one pass.
    With a battery, lost drones stay where they are, charging and lost drones observe
    no cell (:func:`_dark`), and the levels drain or charge (:func:`_drain`)."""
    n = xy.shape[1]
    difference = flags[DIFFERENCE] != 0 and n > 1
    count = np.empty((relevance.shape[1], relevance.shape[2]) if difference else (1, 1), np.int32)
    # CTOR of the current states on M_t (the map before this step's update).
    before = np.empty(n)
    if difference:
        observer_counts(e, lo, hi, count)
        for i in range(n):
            before[i] = values[e, i, K_PEN] * _rho_alone(e, i, lo, hi, count, relevance, mask_in)
    else:
        for i in range(n):
            before[i] = values[e, i, K_PEN] * _rho(e, i, lo, hi, relevance, mask_in)
    # Kinematics.
    old_xy = xy[e].copy()
    old_idx = idx[e].copy()
    battery = flags[BATTERY] != 0
    for i in range(n):
        if battery and lost[e, i]:
            blocked[e, i] = False
        else:
            blocked[e, i] = _propose(e, i, actions[e, i], par, lat, directions, steps, air, xy, idx)
    if par[SEPARATION] > 0.0 and n >= 2:
        _separate(e, old_xy, old_idx, lat, par[SEPARATION], xy, idx, blocked)
    # New footprints, CTOR and rewards (eq. 20), all on M_t.
    edge = np.empty((3, 4))
    for i in range(n):
        _views(e, i, par, lat, corner, xs, ys, xy, idx, edge, corners, values, states, lo, hi)
        if battery:
            _dark(e, i, par[BASE_R2], bases, xy, idx, lost, charging, lo, hi)
        rho = _rho(e, i, lo, hi, relevance, mask_in)
        values[e, i, RHO] = rho
        values[e, i, CTOR] = values[e, i, K_PEN] * rho
    if battery:
        for i in range(n):
            _drain(
                e, i, actions[e, i], par[HOVER], par[CHARGE], costs, blocked, charging, level, lost
            )
    if difference:
        observer_counts(e, lo, hi, count)
        for i in range(n):
            after = values[e, i, K_PEN] * _rho_alone(e, i, lo, hi, count, relevance, mask_in)
            values[e, i, REWARD] = par[REWARD_SCALE] * (after - before[i])
    else:
        for i in range(n):
            values[e, i, REWARD] = par[REWARD_SCALE] * (values[e, i, CTOR] - before[i])
    # Temporal mask (eq. 21 / resolution rule), then the observations of M_{t+1}.
    if flags[DYNAMIC] != 0:
        score[e] = _temporal(
            e, par, flags[PAPER_RULE] != 0, lo, hi, values, relevance, obs_peak, sum_rel,
            mask_in, mask_out, grids,
        )  # fmt: skip
        if flags[WINDOW_R] * flags[WINDOW_C] > 1:
            _mean_grids(e, flags, relevance, mask_out, obs_peak, grids, False)
    else:
        score[e] = 1.0
    _observe(e, par, flags, lat, fwd, right, xy, idx, lo, hi, grids, obs, level)


@_jit
def load_copies(
    copies, par, flags, lat, corner, xs, ys, fwd, right, relevance, mask, grids, obs_peak,
    xy, idx, lo, hi, corners, values, states, obs, bases, lost, charging, level,
):  # fmt: skip
    """Start new episodes in the given copies (their maps, states and the peaks that
    channel 0 divides by already set)."""
    for j in range(copies.shape[0]):
        _load_copy(
            copies[j], par, flags, lat, corner, xs, ys, fwd, right, relevance, mask, grids,
            obs_peak, xy, idx, lo, hi, corners, values, states, obs, bases, lost, charging,
            level,
        )  # fmt: skip


@_jit
def step_copies(
    first, last, actions, par, flags, lat, directions, steps, air, corner, xs, ys, fwd, right,
    relevance, obs_peak, sum_rel, mask_in, mask_out, grids, xy, idx, lo, hi,
    corners, values, states, blocked, score, obs, action_mask, bases, lost, charging, level,
    costs,
):  # fmt: skip
    """Step copies ``first <= e < last``. It holds no GIL, so threads can share the copies.
    ``action_mask (E, N, A)`` receives the new states' :func:`action_masks`."""
    for e in range(first, last):
        _step_copy(
            e, actions, par, flags, lat, directions, steps, air, corner, xs, ys, fwd, right,
            relevance, obs_peak, sum_rel, mask_in, mask_out, grids, xy, idx, lo, hi,
            corners, values, states, blocked, score, obs, bases, lost, charging, level, costs,
        )  # fmt: skip
        _masks_copy(e, par, directions, steps, air, xy, idx, action_mask)


def spans_to_masks(lo: np.ndarray, hi: np.ndarray, cols: int) -> np.ndarray:
    """Dense ``(..., m, n)`` bool masks from row spans ``(..., m)``."""
    c = np.arange(cols)
    return (lo[..., None] <= c) & (c < hi[..., None])
