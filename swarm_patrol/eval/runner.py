"""Running a suite's tasks (in this process, a spawn process pool, or on Ray) and the
command line wrapper of the ``evaluation/`` entry points."""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

from swarm_patrol.eval.args import CommonArgs

#: The failures a suite reports as ``error: ...`` with exit code 2 (bad options or files).
EXPECTED_ERRORS = (
    FileExistsError,
    FileNotFoundError,
    NotADirectoryError,
    ValueError,
    RuntimeError,
)


def _worker_init() -> None:
    """One thread per worker: the pool already runs one task per core."""
    import numba

    numba.set_num_threads(1)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def run_tasks(
    function: Callable[[Any], Any],
    tasks: Sequence[Any],
    workers: int,
    desc: str,
    executor: str = "process",
    address: str | None = None,
) -> list[Any]:
    """``[function(t) for t in tasks]``: in a spawn process pool when ``workers > 1``, or
    as Ray tasks with ``executor="ray"`` (:mod:`swarm_patrol.integrations.ray_executor`).

    Raises:
        ValueError: If ``executor`` is neither ``"process"`` nor ``"ray"``.
    """
    if executor == "ray":
        from swarm_patrol.integrations.ray_executor import run_tasks_ray

        return run_tasks_ray(function, tasks, desc, address)
    if executor != "process":
        raise ValueError(f"executor must be 'process' or 'ray', got {executor!r}")
    from tqdm import tqdm

    results: list[Any] = [None] * len(tasks)
    with tqdm(total=len(tasks), desc=desc, unit="task", file=sys.stderr) as bar:
        if workers <= 1:
            for i, task in enumerate(tasks):
                results[i] = function(task)
                bar.update()
            return results
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init) as pool:
            futures = {pool.submit(function, task): i for i, task in enumerate(tasks)}
            for future in as_completed(futures):
                results[futures[future]] = future.result()
                bar.update()
    return results


def cli_main(
    args_type: type[CommonArgs],
    runner: Callable[[Any], Path],
    description: str | None,
    argv: list[str] | None = None,
) -> int:
    """Parse ``args_type`` with tyro, run, and turn expected failures into exit code 2."""
    import tyro

    args = tyro.cli(args_type, args=argv, description=description)
    try:
        out = runner(args)
    except EXPECTED_ERRORS as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"report written to {out / 'report.md'}")
    return 0
