"""A callback that keeps the run's best policy at fixed wall-clock minutes.

:class:`MinuteSnapshots` copies ``checkpoints/best.pt`` (the best validated network so
far) to a file of its own each time the run's clock passes a mark, and stops the run after
the last mark. ``python -m evaluation.peers`` uses it to compare learners at the same
budgets; a user may pass it to ``train(config, callbacks=[...])`` for the same purpose.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_patrol.train.callbacks import Callback

if TYPE_CHECKING:
    from swarm_patrol.train.loop import Run

_clock = time.perf_counter  # the run's wall clock (a test replaces it)


class MinuteSnapshots(Callback):
    """Snapshots of ``best.pt`` at ``marks`` minutes after the run is set up.

    The clock is checked at the end of every round, so a snapshot comes at the first round
    end after its mark; ``on_snapshot(mark, minutes, env_steps)`` is then told when it
    came. After the last mark the run is asked to stop.

    Args:
        marks: minutes, increasing.
        path_of: where the snapshot of a mark goes (its folder is created).
        on_snapshot: called after each snapshot is written.
    """

    def __init__(
        self,
        marks: Sequence[float],
        path_of: Callable[[float], Path],
        on_snapshot: Callable[[float, float, int], None] | None = None,
    ) -> None:
        if list(marks) != sorted(marks) or not marks:
            raise ValueError(f"marks must be a non-empty increasing list, got {list(marks)}")
        self.marks, self.path_of, self.on_snapshot = list(marks), path_of, on_snapshot
        self._start = _clock()

    def on_run_start(self, run: Run) -> None:
        self._start = _clock()

    def on_round_end(self, run: Run, row: Mapping[str, Any], timing: Mapping[str, Any]) -> None:
        minutes = (_clock() - self._start) / 60.0
        while self.marks and minutes >= self.marks[0]:
            mark = self.marks.pop(0)
            path = Path(self.path_of(mark))
            path.parent.mkdir(parents=True, exist_ok=True)
            partial = path.with_name(path.name + ".partial")
            shutil.copyfile(run.run_dir / "checkpoints" / "best.pt", partial)
            partial.replace(path)
            if self.on_snapshot is not None:
                self.on_snapshot(mark, minutes, int(row["env_steps"]))
        if not self.marks:
            run.request_stop()
