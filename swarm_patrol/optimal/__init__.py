"""The exact CTOR optimum over the K^6 lattice and the minimum number of actions.

- :func:`exact_optimum`, :func:`ctor_of_states`, :func:`polygon_sums`
  (:mod:`swarm_patrol.optimal.exact`, compiled by :mod:`swarm_patrol.optimal.kernels`):
  the paper's sec. 4 brute force, exact and fast.
- :func:`min_actions` and its helpers (:mod:`swarm_patrol.optimal.moves`): the fewest
  actions from one state to another (docs/design.md section 9).
"""

from __future__ import annotations

from swarm_patrol.optimal.exact import OptimumResult, ctor_of_states, exact_optimum, polygon_sums
from swarm_patrol.optimal.moves import (
    MinActions,
    min_actions,
    min_actions_between,
    min_rotations,
    move_direction,
    net_moves,
)

__all__ = [
    "MinActions",
    "OptimumResult",
    "ctor_of_states",
    "exact_optimum",
    "min_actions",
    "min_actions_between",
    "min_rotations",
    "move_direction",
    "net_moves",
    "polygon_sums",
]
