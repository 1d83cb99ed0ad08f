"""Evaluation metrics: coverage score, CTOR and relevance-weighted idleness (paper sec. 4).

* Coverage score ``S_t = sum(M_t) / sum(R)`` (paper sec. 4; docs/design.md section 6): 1 when
  nothing is covered, lower is better.
* CTOR ``k(area(T(s))) rho(s; M)`` (eq. 18-19), by the core's functions.
* Idleness of a cell: steps since it was last observed (the episode start counts as an
  observation at step 0, so a never-seen cell's idleness is t). Its relevance-weighted
  mean ``sum(R * I) / sum(R)`` and its worst case (the largest idleness of a cell with
  relevance above a threshold) summarise a patrol. A cell counts as observed when its
  centre is inside a footprint (docs/design.md section 2) whose penalty k exceeds ``min_k``; with
  the ``"resolution"`` temporal update (the default) the evaluation uses ``min_k = 0``,
  i.e. a footprint too coarse to be of use (k = 0) observes nothing, as in the mask update.
"""

from __future__ import annotations

import numpy as np

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint, polygon_area
from swarm_patrol.core.coverage import footprint_masks, observed_relevance, penalty
from swarm_patrol.core.temporal import coverage_score as _coverage_score


def coverage_score(dynamic_map: np.ndarray, relevance: np.ndarray) -> float:
    """S_t = sum(M_t) / sum(R) (paper sec. 4)."""
    return _coverage_score(dynamic_map, relevance)


def ctor(states: np.ndarray, relevance: np.ndarray, config: EnvConfig) -> np.ndarray:
    """CTOR (eq. 19) of states ``(B, 6)`` on a map ``(m, n)`` (used as given), ``(B,)``."""
    states = np.asarray(states, dtype=np.float64).reshape(-1, 6)
    corners = footprint(states, config.sensor_width, config.sensor_height)
    k = penalty(polygon_area(corners), config.k_corners)
    masks = footprint_masks(corners, config.width, config.height, np.shape(relevance))
    return k * observed_relevance(masks, relevance)


def observed_cells(
    corners: np.ndarray, config: EnvConfig, shape: tuple[int, int], *, min_k: float | None = 0.0
) -> np.ndarray:
    """Cells ``(m, n)`` observed by any footprint ``(N, 4, 2)`` whose k exceeds ``min_k``.

    ``min_k=None`` counts every footprint (eq. 21's rule).
    """
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    masks = footprint_masks(corners, config.width, config.height, shape)
    if min_k is not None:
        k = penalty(polygon_area(corners), config.k_corners)
        masks = masks[k > min_k]
    return masks.any(axis=0) if len(masks) else np.zeros(shape, dtype=bool)


def weighted_idleness(idleness: np.ndarray, relevance: np.ndarray) -> float:
    """Relevance-weighted mean idleness ``sum(R * I) / sum(R)``."""
    relevance = np.asarray(relevance, dtype=np.float64)
    return float(np.sum(relevance * idleness) / np.sum(relevance))


class IdlenessTracker:
    """Steps since each cell was last observed, over one episode.

    Args:
        relevance: the static map R ``(m, n)`` (weights of the mean).
        min_relevance: the worst case is taken over cells with ``R > min_relevance *
            max(R)`` (default 0: every cell with any relevance).
    """

    def __init__(self, relevance: np.ndarray, *, min_relevance: float = 0.0) -> None:
        if not 0.0 <= min_relevance < 1.0:
            raise ValueError(f"min_relevance must be in [0, 1), got {min_relevance!r}")
        self.relevance = np.asarray(relevance, dtype=np.float64)
        self._relevant = self.relevance > min_relevance * self.relevance.max()
        self.last_seen = np.zeros(self.relevance.shape, dtype=np.int64)
        self.t = 0

    def update(self, observed: np.ndarray) -> None:
        """Advance one step; ``observed (m, n)`` are the cells observed after it."""
        self.t += 1
        self.last_seen[np.asarray(observed, dtype=bool)] = self.t

    @property
    def idleness(self) -> np.ndarray:
        """``(m, n)`` steps since each cell was last observed."""
        return self.t - self.last_seen

    def weighted_mean(self) -> float:
        """Relevance-weighted mean idleness now."""
        return weighted_idleness(self.idleness, self.relevance)

    def worst(self) -> int:
        """Largest idleness of a relevant cell now."""
        return int(self.idleness[self._relevant].max())


def window_mean(values: np.ndarray, start: int) -> float:
    """Mean of a time series ``values[start:]`` (a burn-in of ``start`` steps is skipped)."""
    values = np.asarray(values, dtype=np.float64)
    if not 0 <= start < len(values):
        raise ValueError(f"window start {start} outside a series of length {len(values)}")
    return float(values[start:].mean())
