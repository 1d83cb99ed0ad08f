"""The compiled (``"numba"``) backend of the environment.

The numpy core in :mod:`swarm_patrol.core` stays the reference; the kernels here compute
the same masks, states, temporal masks and observations bit for bit, and the same sums
to rounding, for every drone of every env copy in one call (see
:mod:`swarm_patrol.fast.kernels`). Nothing here is imported until a ``"numba"`` env is
built, so ``import swarm_patrol`` stays free of numba's import and compile costs.

Kernels compile on their first call and are cached on disk next to this package
(numba's ``cache=True``), so only the very first run on a machine pays the compile.
Without numba installed, ``backend="numba"`` falls back to ``"numpy"`` with one warning.
"""

from __future__ import annotations

import functools
import importlib.util
import warnings

from swarm_patrol.checks import check_choice
from swarm_patrol.config import BACKENDS


@functools.cache
def numba_available() -> bool:
    """Whether numba can be imported."""
    return importlib.util.find_spec("numba") is not None


def resolve_backend(backend: str) -> str:
    """The backend an env will use: ``backend``, or ``"numpy"`` if numba is missing."""
    check_choice("backend", backend, BACKENDS)
    if backend == "numba" and not numba_available():
        _warn_fallback()
        return "numpy"
    return backend


@functools.cache
def _warn_fallback() -> None:
    warnings.warn(
        "backend='numba' asked for but numba is not installed: using the numpy reference "
        "backend (same results, about 10x slower). Install numba>=0.60 for the fast path.",
        RuntimeWarning,
        stacklevel=3,
    )
