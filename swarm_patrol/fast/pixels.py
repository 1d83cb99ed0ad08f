"""The window mean that a pixel shows with ``obs_sampling="mean"``, compiled:
:func:`swarm_patrol.core.observation.observed_map` with the same sums in the same order."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def mean_plane(relevance, mask, rows_window, cols_window, peak, out):
    """Writes the window mean of ``relevance * mask`` (both ``(m, n)``) over ``peak`` into
    the flat float32 grid ``out`` (``m n`` cells and the zero cell after them): sums along
    each row, then down the columns. A window cell beyond the map's edge adds nothing, as
    the reference's zero padding adds 0."""
    rows, cols = relevance.shape
    half_r, half_c = rows_window // 2, cols_window // 2
    across = np.zeros((rows, cols))
    for r in range(rows):
        for c in range(cols):
            total = 0.0
            for cc in range(c - half_c, c + half_c + 1):
                if 0 <= cc < cols:
                    total += relevance[r, cc] * mask[r, cc]
            across[r, c] = total
    count = rows_window * cols_window
    for r in range(rows):
        for c in range(cols):
            total = 0.0
            for rr in range(r - half_r, r + half_r + 1):
                if 0 <= rr < rows:
                    total += across[rr, c]
            out[r * cols + c] = total / count / peak
