"""Child of test_crash_safety: ``python -m training.train`` with an optional stall.

``CRASH_AT=save:N`` stalls inside the N-th write of latest.pt of this process (the bytes
are written to the temporary file, which is not yet renamed); ``CRASH_AT=update:N``
stalls inside the N-th gradient step. Either way it first creates ``CRASH_MARKER``, so
the test knows where the SIGKILL lands. Without ``CRASH_AT`` it runs normally.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from pathlib import Path

import swarm_patrol.agents.checkpoint as checkpoint
from swarm_patrol.agents.learner import MultiDroneDDQN
from training.train import main


def _stall_at(kind: str, n: int) -> None:
    marker = Path(os.environ["CRASH_MARKER"])
    calls = [0]

    def stall() -> None:
        calls[0] += 1
        if calls[0] == n:
            marker.write_text(kind)
            time.sleep(600)

    if kind == "save":
        real_atomic_write = checkpoint.atomic_write

        @contextlib.contextmanager
        def atomic_write(path, mode="wb"):  # type: ignore[no-untyped-def]
            with real_atomic_write(path, mode) as handle:
                yield handle
                if Path(path).name == "latest.pt":  # written, not yet fsynced nor renamed
                    handle.flush()
                    stall()

        checkpoint.atomic_write = atomic_write
    elif kind == "update":
        real_update = MultiDroneDDQN.update

        def update(self, *args, **kwargs):  # type: ignore[no-untyped-def]
            stall()
            return real_update(self, *args, **kwargs)

        MultiDroneDDQN.update = update  # type: ignore[method-assign]
    else:
        raise ValueError(f"unknown CRASH_AT kind {kind!r}")


if __name__ == "__main__":
    if os.environ.get("CRASH_AT"):
        kind, n = os.environ["CRASH_AT"].split(":")
        _stall_at(kind, int(n))
    sys.exit(main(sys.argv[1:]))
