"""The temporal mask of dynamic patrolling (paper eq. 21, docs/design.md section 6).

The dynamic map is ``M_t = R * S_t``. After each step the mask ``S`` is updated from the
joint observation of all drones' new footprints, by one of two rules:

``"paper"`` (eq. 21 as written)
    ``S <- floor`` on every cell inside any footprint, ``min(1, S + delta)`` elsewhere.
``"resolution"`` (the default)
    with ``k_max`` the largest penalty k among the footprints that observe a cell,
    ``S <- S - k_max (S - floor)`` where ``k_max > 0``, ``min(1, S + delta)`` elsewhere.
    Equal to eq. 21 wherever k = 1; a footprint too coarse to be of use (k = 0) no longer
    counts as coverage.
"""

from __future__ import annotations

import numpy as np


def temporal_update(
    mask: np.ndarray,
    observed: np.ndarray,
    k_values: np.ndarray,
    *,
    floor: float = 0.1,
    recovery: float = 0.02,
    rule: str = "resolution",
) -> np.ndarray:
    """One step of the temporal mask.

    Args:
        mask: ``(m, n)`` current S, values in [floor, 1].
        observed: ``(N, m, n)`` bool, each drone's observed cells after the step.
        k_values: ``(N,)`` the penalty k of each drone's footprint.
        floor: the value an observed cell drops to.
        recovery: delta, the per-step recovery of unobserved cells.
        rule: ``"resolution"`` or ``"paper"``.

    Returns:
        The new ``(m, n)`` mask (a new array).
    """
    observed = np.asarray(observed, dtype=bool)
    recovered = np.minimum(1.0, mask + recovery)
    if rule == "paper":
        return np.where(observed.any(axis=0), floor, recovered)
    if rule == "resolution":
        k = np.asarray(k_values, dtype=np.float64).reshape(-1, 1, 1)
        k_max = np.max(np.where(observed, k, 0.0), axis=0)
        return np.where(k_max > 0, mask - k_max * (mask - floor), recovered)
    raise ValueError(f"temporal_update rule must be 'resolution' or 'paper', got {rule!r}")


def coverage_score(dynamic_map: np.ndarray, relevance: np.ndarray) -> float:
    """S_t = sum(M_t) / sum(R): 1 when nothing is covered, lower is better (paper sec. 4)."""
    return float(np.sum(dynamic_map) / np.sum(relevance))


def coverage_shares(
    relevance: np.ndarray, mask_before: np.ndarray, mask_after: np.ndarray, masks: np.ndarray
) -> np.ndarray:
    """Each drone's share of one step's drop of the coverage score (``reward="coverage"``).

    The drop of cell c is ``R(c) (S_t(c) - S_{t+1}(c)) / sum(R)``; an observed cell's drop
    goes in equal parts to the drones whose footprints (``masks (N, m, n)``, bool) hold it,
    the rest (the unobserved cells' recovery, a negative drop) in equal parts to all N
    drones. The shares sum to ``S_t - S_{t+1}``.
    """
    drop = relevance * (mask_before - mask_after) / relevance.sum()
    count = masks.sum(axis=0)
    shared = np.where(count > 0, drop / np.maximum(count, 1), 0.0)
    own = (masks * shared).sum(axis=(1, 2))
    rest = drop[count == 0].sum()
    return own + rest / masks.shape[0]
