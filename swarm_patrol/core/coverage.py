"""Which cells a footprint observes, the penalty k and CTOR (paper eq. 18-20).

The one observation rule (docs/design.md section 2): a cell is observed when its centre lies
inside the closed footprint polygon. Footprint edges often pass exactly through cell
centres at lattice states, where two algebraically equal formulas can land on either
side by one ulp. The tie rule, fixed here and nowhere else: a centre is inside when its
signed distance to every edge line is ``>= -TIE_TOLERANCE * max(W, H)``. Boundary points
are inside, and a perturbation of a few ulps never changes a mask.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Relative tolerance of the inside test (see the module docstring).
TIE_TOLERANCE = 1e-9


def cell_centres(
    width: float, height: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """Cell-centre coordinates: ``(xs (n,), ys (m,))`` for a map of shape ``(m, n)``.

    Row r covers y in [r H/m, (r+1) H/m] (row 0 at low y); column c covers x likewise.
    """
    rows, cols = shape
    xs = (np.arange(cols) + 0.5) * (width / cols)
    ys = (np.arange(rows) + 0.5) * (height / rows)
    return xs, ys


def footprint_masks(
    corners: np.ndarray, width: float, height: float, shape: tuple[int, int]
) -> np.ndarray:
    """Boolean masks of the cells whose centres lie inside each footprint.

    Args:
        corners: ``(B, V, 2)`` convex polygons, counter-clockwise.
        width, height: W, H of the area (metres).
        shape: ``(m, n)`` of the map.

    Returns:
        ``(B, m, n)`` bool.
    """
    corners = np.asarray(corners, dtype=np.float64)
    rows, cols = shape
    xs, ys = cell_centres(width, height, shape)
    tol = TIE_TOLERANCE * max(width, height)
    start = corners
    edge = np.roll(corners, -1, axis=-2) - start  # (B, V, 2)
    ex, ey = edge[..., 0], edge[..., 1]
    # cross(edge, q - start) >= -tol |edge|, as ex * y - ey * x - offset >= 0.
    offset = ex * start[..., 1] - ey * start[..., 0] - tol * np.hypot(ex, ey)  # (B, V)
    # Only the cells of each footprint's bounding box (grown by a cell) can be inside; the
    # test itself is the same expression for every cell.
    low = np.floor(corners.min(axis=1) / [width / cols, height / rows]).astype(int) - 1
    high = np.ceil(corners.max(axis=1) / [width / cols, height / rows]).astype(int) + 1
    c0, r0 = np.maximum(low, 0).T
    c1, r1 = np.minimum(high, [cols, rows]).T
    masks = np.zeros((len(corners), rows, cols), dtype=bool)
    for b in range(len(corners)):
        if c0[b] >= c1[b] or r0[b] >= r1[b]:
            continue
        cross = (
            ex[b, :, None, None] * ys[None, r0[b] : r1[b], None]
            - ey[b, :, None, None] * xs[None, None, c0[b] : c1[b]]
            - offset[b, :, None, None]
        )
        masks[b, r0[b] : r1[b], c0[b] : c1[b]] = np.all(cross >= 0.0, axis=0)
    return masks


def penalty(area: np.ndarray | float, corners: Sequence[float]) -> np.ndarray:
    """The double-ramp penalty k of the paper's Fig. 3.

    0 up to ``a0``, linear to 1 at ``a1``, 1 until ``a2``, linear to 0 at ``a3``, 0 beyond.
    A zero-width ramp is a step (k = 1 from ``a0 = a1`` on, 0 beyond ``a2 = a3``).
    """
    a0, a1, a2, a3 = (float(c) for c in corners)
    area = np.asarray(area, dtype=np.float64)
    up = (area >= a0).astype(np.float64) if a1 == a0 else np.clip((area - a0) / (a1 - a0), 0, 1)
    down = (area <= a3).astype(np.float64) if a3 == a2 else np.clip((a3 - area) / (a3 - a2), 0, 1)
    return np.minimum(up, down)


def observed_relevance(masks: np.ndarray, relevance: np.ndarray) -> np.ndarray:
    """rho (eq. 18): the relevance summed over each mask's cells. ``(B, m, n) -> (B,)``."""
    flat = masks.reshape(masks.shape[0], -1)
    return flat.astype(np.float64) @ np.asarray(relevance, dtype=np.float64).ravel()


def exclusive_ctor(masks: np.ndarray, k: np.ndarray, relevance: np.ndarray) -> np.ndarray:
    """Each drone's CTOR over the cells it observes and no other drone does (what the
    difference reward counts): k x their relevance summed. ``(N, m, n), (N,) -> (N,)``."""
    alone = masks & (masks.sum(axis=0) == 1)
    return k * observed_relevance(alone, relevance)
