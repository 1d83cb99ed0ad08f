"""Compiled kernels of the exact CTOR search (:func:`swarm_patrol.optimal.exact_optimum`).

The exhaustive search of the paper's sec. 4 ("brute force", BF): the largest
``CTOR(s) = k(area(T(s))) rho(s)`` (eq. 18-19) over every lattice state
``s = (x_i, y_j, z_a, psi_b, phi_c, f_d)`` of docs/design.md section 3 (K values per
parameter, K^6 states; 1.07e9 at K = 32). The answer equals evaluating every state with
the core's own rule (a cell is observed when its centre lies inside the closed footprint,
with the tie rule of :mod:`swarm_patrol.core.coverage`), so it is what the environment
reports.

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

import math

import numpy as np
from numba import njit, prange

#: Margin (metres) by which a band's box is widened: far more than the tie tolerance
#: (1e-7 m at 100 m) and rounding, far less than a cell.
BAND_EPS = 1e-5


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
def polygon_sums_kernel(corners, xs, ys, prefix, cw, ch, tol):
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
def shape_bounds(rel_x, rel_y, kval, px, py, table, cw, ch):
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
def band_extents(rel_x, rel_y, n_bands):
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
def search_shapes(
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
    allowed,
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
    Positions (px[i], py[j]) with ``allowed[i, j] == 0`` (outside the airspace) are skipped.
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
                    if allowed[i, j] == 0:
                        continue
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
