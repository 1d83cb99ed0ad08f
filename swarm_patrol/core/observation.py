"""Drone-centred, heading-aligned observation crops (paper sec. 3.4, docs/design.md section 7).

Each drone sees a ``size x size`` grid centred on its position and rotated so that its
heading points to row 0 ("up"); columns increase to the drone's right. Pixel ``(i, j)``
samples the world point ``p + u h + r q`` where ``h = (cos psi, sin psi)`` is the heading,
``q = (sin psi, -cos psi)`` its right-hand side, ``u = (size/2 - 1/2 - i) s`` and
``r = (j - size/2 + 1/2) s`` for a pixel size ``s``: the drone sits at the centre of the
grid, between the four middle pixels. A sample takes the value of the map cell that
contains it (nearest neighbour; a point on a cell border belongs to the higher cell) and
is 0 outside the map.
"""

from __future__ import annotations

import numpy as np

#: Nudge, in cells, of a sample before flooring, so that a point on a border (up to
#: rounding) lands in the higher cell every time.
BORDER_NUDGE = 1e-9


def crop_offsets(size: int, pixel: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward and rightward offsets ``(size*size,)`` of every pixel, in metres."""
    centre = size / 2.0 - 0.5
    i, j = np.meshgrid(np.arange(size), np.arange(size), indexing="ij")
    return ((centre - i) * pixel).ravel(), ((j - centre) * pixel).ravel()


def crop_indices(
    xy: np.ndarray,
    psi: np.ndarray,
    offsets: tuple[np.ndarray, np.ndarray],
    width: float,
    height: float,
    shape: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray]:
    """Flat map indices sampled by each drone's crop.

    Returns:
        ``(index, inside)``, both ``(N, size*size)``: the flat cell index (0 where the
        sample is outside the map) and whether the sample lies on the map.
    """
    rows, cols = shape
    forward, right = offsets
    cos, sin = np.cos(psi)[:, None], np.sin(psi)[:, None]
    wx = xy[:, 0, None] + forward * cos + right * sin
    wy = xy[:, 1, None] + forward * sin - right * cos
    c = np.floor(wx * (cols / width) + BORDER_NUDGE).astype(np.int64)
    r = np.floor(wy * (rows / height) + BORDER_NUDGE).astype(np.int64)
    inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
    return np.where(inside, r * cols + c, 0), inside


def gather(values: np.ndarray, index: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """Sample a map ``(m, n)`` (shared) or per-drone maps ``(N, m, n)`` at crop indices."""
    if values.ndim == 2:
        sampled = values.ravel()[index]
    else:
        sampled = np.take_along_axis(values.reshape(len(values), -1), index, axis=1)
    return np.where(inside, sampled, 0)


#: Columns of ``DroneStates.index`` that the camera channels show: z, phi and f.
CAMERA_INDEX_COLUMNS = (0, 2, 3)


def camera_values(index: np.ndarray, lattice_size: int) -> np.ndarray:
    """``(..., 3)`` float32 altitude, tilt and focal length as lattice fractions
    ``index / (K - 1)`` of lattice indices ``(..., 4)`` (z, psi, phi, f)."""
    chosen = np.asarray(index)[..., list(CAMERA_INDEX_COLUMNS)]
    return (chosen / float(lattice_size - 1)).astype(np.float32)


def box_mean(values: np.ndarray, window: tuple[int, int]) -> np.ndarray:
    """The mean of a map ``(m, n)`` over a centred window of ``(rows, cols)`` cells (odd
    counts), the cells beyond the map's edge reading 0: what a pixel shows with
    ``obs_sampling="mean"``. Summed along each row first, then down the columns, each in
    the window's order, as the compiled backend sums, so that both give the same
    observations bit for bit."""
    wr, wc = window
    m, n = values.shape
    padded = np.pad(values, ((0, 0), (wc // 2, wc // 2)))
    across = np.zeros((m, n))
    for dc in range(wc):
        across += padded[:, dc : dc + n]
    padded = np.pad(across, ((wr // 2, wr // 2), (0, 0)))
    total = np.zeros((m, n))
    for dr in range(wr):
        total += padded[dr : dr + m]
    return total / (wr * wc)


def observation_peak(relevance: np.ndarray, window: tuple[int, int]) -> float:
    """The value that channel 0 divides by: max(R), or the peak of its window mean."""
    if window == (1, 1):
        return float(relevance.max())
    return float(box_mean(relevance, window).max())


def observed_map(values: np.ndarray, window: tuple[int, int], peak: float) -> np.ndarray:
    """The map ``(m, n)`` that the crop samples: ``values / peak`` with one cell per sample,
    else their window mean over ``peak``."""
    if window == (1, 1):
        return values / peak
    return box_mean(values, window) / peak
