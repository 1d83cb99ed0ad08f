"""Compiled coverage reward of the ``"numba"`` backend: :func:`swarm_patrol.core.temporal.
coverage_shares` of every drone of every copy (``reward="coverage"``), from the row spans
of :mod:`swarm_patrol.fast.kernels`."""

from __future__ import annotations

import numba
import numpy as np

from swarm_patrol.fast.kernels import REWARD, observer_counts

_jit = numba.njit(cache=True, nogil=True)


@_jit
def coverage_rewards(lo, hi, relevance, sum_rel, mask_in, mask_out, scale, values):
    """temporal.coverage_shares of every copy, times ``scale``, into ``values[..., REWARD]``."""
    n, rows, cols = lo.shape[1], relevance.shape[1], relevance.shape[2]
    count = np.empty((rows, cols), np.int32)
    own = np.empty(n)
    for e in range(lo.shape[0]):
        observer_counts(e, lo, hi, count)
        total = 0.0
        for r in range(rows):
            for c in range(cols):
                total += relevance[e, r, c] * (mask_in[e, r, c] - mask_out[e, r, c])
        covered = 0.0
        for i in range(n):
            acc = 0.0
            for r in range(rows):
                for c in range(lo[e, i, r], hi[e, i, r]):
                    drop = relevance[e, r, c] * (mask_in[e, r, c] - mask_out[e, r, c])
                    acc += drop / count[r, c]
            own[i] = acc
            covered += acc
        rest = (total - covered) / n
        for i in range(n):
            values[e, i, REWARD] = scale * (own[i] + rest) / sum_rel[e]
