"""Fan evaluation tasks out over a Ray cluster: a drop-in for
:func:`swarm_patrol.eval.runner.run_tasks` (which runs them in local processes).

``run_tasks_ray(function, tasks, desc, address)`` returns ``[function(t) for t in tasks]``
in order, one Ray task per item at one CPU each. ``function`` must be a module-level
function of an installed package (Ray pickles it by reference), so every node needs the
project installed.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any


def _call(function: Callable[[Any], Any], task: Any) -> Any:
    # One thread per task, as in the process pool: Ray already runs one task per CPU.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "numba" in sys.modules:
        sys.modules["numba"].set_num_threads(1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)
    return function(task)


def run_tasks_ray(
    function: Callable[[Any], Any],
    tasks: Sequence[Any],
    desc: str = "tasks",
    address: str | None = None,
    num_cpus: int | None = None,
) -> list[Any]:
    """``[function(t) for t in tasks]`` as Ray tasks.

    Args:
        function: Module-level function of one task.
        tasks: Picklable task descriptions.
        desc: Progress bar label.
        address: Ray cluster address (``auto``, ``ray://host:10001``); None starts a local
            Ray (and shuts it down afterwards). Ignored when Ray is already initialised.
        num_cpus: CPUs of a local Ray (None: all).
    """
    import ray
    from tqdm import tqdm

    started = not ray.is_initialized()
    if started:
        ray.init(
            address=address,
            num_cpus=None if address else num_cpus,
            include_dashboard=False,
            log_to_driver=False,
        )
    try:
        remote = ray.remote(num_cpus=1)(_call)
        refs = [remote.remote(function, task) for task in tasks]
        index = {ref: i for i, ref in enumerate(refs)}
        results: list[Any] = [None] * len(tasks)
        pending = list(refs)
        with tqdm(total=len(tasks), desc=desc, unit="task", file=sys.stderr) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for ref in done:
                    results[index[ref]] = ray.get(ref)
                    bar.update()
        return results
    finally:
        if started:
            ray.shutdown()
