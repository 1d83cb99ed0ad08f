"""Peers' learners on our tasks at the same wall-clock budget (``python -m evaluation.peers``).

A *peer* is one library's learner (ours, BenchMARL's, RLlib's) trained on one of
:data:`PEER_TASKS` for a wall-clock budget on this machine, one run at a time. A run takes
a snapshot of its policy at each *mark* (minutes of training since its setup ended) and
stops after the last; the suites then fly every snapshot on the same test maps, through
the same policy interface. A run's folder::

    <out>/runs/<task>/<peer>/
        progress.csv               a row per snapshot: its mark, the minutes and the frames
                                   (environment steps, each one step of every drone) it
                                   was taken at
        versions.json              the packages the run used
        settings.json              its seed, threads, marks and frames per batch
        snapshots/m<mark>/         the snapshot (:func:`snapshot_spec` names what the suites load)
        snapshots/m<mark>/eval/    the suite's report on it

Ours is the shipped recipe of the task, on the machine's cores, with its own selection:
a snapshot is the run's ``best.pt`` so far, chosen on validation maps (disjoint from the
test maps), whose cost is inside its minutes. The other libraries' snapshots are their
policy at the mark.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.metadata
import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_patrol.config import EnvConfig
from swarm_patrol.reporting import write_text_atomic

#: The training families of the shipped policies (docs/maps.md); the suites draw the test
#: maps from them.
TRAINING_FAMILIES = ["blobs", "roads", "parcels", "points"]

_VIEW = {
    "mode": "dynamic",
    "max_cycles": 128,
    "obs_pixel": 2.0,
    "reward": "coverage",
    "reward_scale": 100.0,
    "map_family": TRAINING_FAMILIES,
    "observe_base": True,
    "observe_camera": True,
}

#: The tasks, as EnvConfig keywords: the env of the shipped recipes (their view, reward and
#: 128-step training episodes), so that every learner sees the same observation and reward.
PEER_TASKS: dict[str, dict[str, Any]] = {
    "n4": {**_VIEW, "n_drones": 4, "observe_others": True},
    "n1": {**_VIEW, "n_drones": 1},
}

#: The share of the machine's memory an off-policy peer's replay may take. The libraries'
#: default capacities hold image frames that fit nowhere: BenchMARL's million frames would
#: take 98 GB for two drones with three channels, RLlib DQN's 50,000 steps of four drones
#: with seven channels 23 GB.
REPLAY_MEMORY_SHARE = 0.25

#: A run's settings (seed, threads, marks, frames_per_batch), beside its versions.
SETTINGS_FILE = "settings.json"

#: Packages whose versions a run records.
PACKAGES = ("swarm_patrol", "torch", "numpy", "numba", "pettingzoo", "gymnasium",
            "benchmarl", "torchrl", "tensordict", "ray")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class Peer:
    """One learner of the comparison.

    Attributes:
        name: its name on the command line and in the tables.
        library: ``"ours"``, ``"benchmarl"`` or ``"rllib"`` (each trains in its own venv).
        algorithm: the library's name for it.
        about: its configuration, as the results page states it.
        recipes: ours only: the recipe per task (a task without one is not run).
        overrides: ours only: TrainConfig fields changed from the recipe.
        not_compared: the tasks where the comparison leaves it out, each with why (it
            would repeat another peer there); it can still be trained there by name.
    """

    name: str
    library: str
    algorithm: str
    about: str
    recipes: Mapping[str, str] = dataclasses.field(default_factory=dict)
    overrides: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    not_compared: Mapping[str, str] = dataclasses.field(default_factory=dict)

    def runs_on(self, task: str) -> bool:
        """Whether this peer has a configuration for ``task``."""
        return self.library != "ours" or task in self.recipes


#: The Double DQN recipes trained on blob maps with another view: these give them the task's.
_FAMILIES_ENV = {
    "env_config": "training/configs/wide_view_coverage_families.json",
    "observe_base": True,
    "observe_camera": True,
}
_BENCHMARL = "BenchMARL's defaults (ExperimentConfig, the algorithm's and CnnConfig's YAML)"
_RLLIB = "RLlib's defaults, one module shared by the drones"
#: What the off-policy peers change: their default replay does not fit in memory.
_FITTED = "; a replay of what fits in a quarter of memory"

#: Every peer, by name.
PEERS: dict[str, Peer] = {
    p.name: p
    for p in (
        # The task's 128 m view: patrol_families' own 200 m view would show our drone
        # more than the other peers see.
        Peer("ours_pqn_shared", "ours", "pqn", "the shipped recipe (PQN, shared weights)",
             {"n4": "swarm_families", "n1": "patrol_families"},
             {"env_config": _FAMILIES_ENV["env_config"]}),
        Peer("ours_pqn_independent", "ours", "pqn", "swarm_families with independent weights",
             {"n4": "swarm_families"}, {"weights": "independent"}),
        Peer("ours_ddqn_shared", "ours", "ddqn", "the Double DQN recipe on the task's maps",
             {"n4": "swarm", "n1": "patrol"}, _FAMILIES_ENV),
        Peer("ours_ddqn_independent", "ours", "ddqn",
             "the Double DQN recipe with independent weights on the task's maps",
             {"n4": "swarm"}, {**_FAMILIES_ENV, "weights": "independent",
                               "ddqn": {"replay_capacity": 50_000, "actions_per_epoch": 32}},
             not_compared={"n1": "with one drone, independent weights are shared ones"}),
        Peer("benchmarl_iql", "benchmarl", "iql", _BENCHMARL + _FITTED),
        Peer("benchmarl_vdn", "benchmarl", "vdn", _BENCHMARL + _FITTED,
             not_compared={"n1": "with one drone, VDN is IQL: its mixer sums one Q-value, "
                           "its team reward is the mean of one reward, and its defaults "
                           "are IQL's"}),
        Peer("benchmarl_qmix", "benchmarl", "qmix", _BENCHMARL + _FITTED),
        Peer("benchmarl_mappo", "benchmarl", "mappo", _BENCHMARL),
        Peer("benchmarl_ippo", "benchmarl", "ippo", _BENCHMARL),
        Peer("rllib_ppo", "rllib", "ppo", _RLLIB),
        Peer("rllib_dqn", "rllib", "dqn", _RLLIB + _FITTED + ", uniform (RLlib's "
             "prioritized multi-agent one fails with four drones on one module)"),
    )
}  # fmt: skip


#: The peers of the comparison on the results page, in the order they are trained.
COMPARED = ("ours_pqn_shared", "ours_ddqn_shared", "ours_ddqn_independent", "benchmarl_iql",
            "benchmarl_vdn", "benchmarl_mappo", "rllib_ppo", "rllib_dqn")  # fmt: skip


def compared_on(task: str) -> list[str]:
    """The peers of :data:`COMPARED` that have a configuration for ``task`` and that the
    comparison does not leave out there."""
    return [name for name in COMPARED
            if PEERS[name].runs_on(task) and task not in PEERS[name].not_compared]  # fmt: skip


def left_out_on(task: str) -> dict[str, str]:
    """``{peer: why}`` of the peers of :data:`COMPARED` left out on ``task``."""
    return {name: PEERS[name].not_compared[task] for name in COMPARED
            if task in PEERS[name].not_compared}  # fmt: skip


def check_peers(names: Sequence[str], task: str) -> list[Peer]:
    """The peers named, each checked to exist and to run on ``task``.

    Raises:
        ValueError: An unknown task or peer, or a peer without a configuration for it.
    """
    if task not in PEER_TASKS:
        raise ValueError(f"unknown task {task!r}; choose from {sorted(PEER_TASKS)}")
    unknown = [n for n in names if n not in PEERS]
    if unknown:
        raise ValueError(f"unknown peers {unknown}; choose from {sorted(PEERS)}")
    missing = [n for n in names if not PEERS[n].runs_on(task)]
    if missing:
        raise ValueError(f"peers {missing} have no configuration for task {task!r}")
    return [PEERS[n] for n in names]


def check_marks(marks: Sequence[float]) -> list[float]:
    """The marks, sorted, each a positive finite number of minutes, none twice."""
    values = sorted(float(m) for m in marks)
    if not values or any(not math.isfinite(m) or m <= 0 for m in values):
        raise ValueError(f"marks must be positive finite minutes, got {list(marks)}")
    if len(set(values)) != len(values):
        raise ValueError(f"marks must differ, got {list(marks)}")
    return values


def run_folder(out: Path, task: str, peer: str) -> Path:
    """Where ``peer``'s run on ``task`` keeps its progress and snapshots."""
    return Path(out) / "runs" / task / peer


def snapshot_folder(run: Path, mark: float) -> Path:
    """The folder of the snapshot at ``mark`` minutes."""
    return Path(run) / "snapshots" / f"m{mark:g}"


def _snapshot_path(peer: Peer, folder: Path) -> Path:
    return folder / "policy.pt" if peer.library == "ours" else folder


def snapshot_spec(peer: Peer, folder: Path) -> str:
    """What the suites load for a snapshot (``--policy``): ours' ``policy.pt``, the folder
    of the other libraries.

    Raises:
        FileNotFoundError: The snapshot is gone (snapshots are not kept in git, so a fresh
            clone has a run's progress and evaluations but not its unflown snapshots).
    """
    spec = _snapshot_path(peer, folder)
    if not spec.exists():
        run = folder.parent.parent
        raise FileNotFoundError(
            f"{peer.name}: the snapshot {spec} is gone (snapshots are not kept in git); "
            f"to fly it, train the run again: delete {run} and run the same command"
        )
    return str(spec)


def read_progress(run: Path) -> list[dict[str, float]]:
    """The rows of a run's ``progress.csv`` (none before its first snapshot)."""
    path = Path(run) / "progress.csv"
    if not path.is_file():
        return []
    with path.open(newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def record_snapshot(run: Path, mark: float, minutes: float, frames: int) -> None:
    """Add a snapshot's row to ``progress.csv`` (rewritten whole, atomically)."""
    rows = [*read_progress(run), {"minutes_mark": mark, "minutes": minutes, "frames": frames}]
    lines = ["minutes_mark,minutes,frames"] + [
        f"{r['minutes_mark']:g},{r['minutes']:.6f},{int(r['frames'])}" for r in rows
    ]
    write_text_atomic(Path(run) / "progress.csv", "\n".join(lines) + "\n")


def replay_frames(env_options: Mapping[str, Any], budget: int | None = None) -> int:
    """How many frames of the env of ``env_options`` (EnvConfig keywords) fit in ``budget``
    bytes of replay (default: :data:`REPLAY_MEMORY_SHARE` of the machine's memory); each
    frame stores the drones' observation and next observation (float32) and a little more."""
    if budget is None:
        memory = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        budget = int(memory * REPLAY_MEMORY_SHARE)
    env = EnvConfig.from_dict(dict(env_options))
    frame = 2 * env.n_drones * env.n_channels * env.obs_size**2 * 4 + 1024 * env.n_drones
    return max(1, budget // frame)


def library_versions() -> dict[str, str]:
    """This interpreter's version and venv, and the versions of :data:`PACKAGES` in it."""
    # The environment's folder name (.venv, .venv-benchmarl), not a path of this machine.
    found = {"python": sys.version.split()[0], "venv": Path(sys.prefix).name}
    for name in PACKAGES:
        try:
            found[name] = importlib.metadata.version(name.replace("_", "-"))
        except importlib.metadata.PackageNotFoundError:
            continue
    return found


def write_task(out: Path, task: str) -> Path:
    """The task's EnvConfig as a JSON file the suites read (``--env-config``)."""
    path = Path(out) / "tasks" / f"{task}.json"
    write_text_atomic(path, json.dumps(PEER_TASKS[task], indent=2) + "\n")
    return path


def train_ours(
    peer: Peer, task: str, run: Path, marks: Sequence[float], seed: int, threads: int
) -> None:
    """Train ``peer`` (ours) on ``task`` with its recipe until the last mark."""
    from swarm_patrol.train import TrainConfig, train
    from swarm_patrol.train.recipes import read_recipe
    from swarm_patrol.train.snapshots import MinuteSnapshots

    config = read_recipe(peer.recipes[task])
    changes = {
        **peer.overrides,
        "seed": seed,
        "run": {"out": str(run), "run_name": "train", "time_limit": max(marks) + 5.0,
                "threads": threads, "progress": False},
    }  # fmt: skip
    config = TrainConfig.merged(config, changes)
    snapshots = MinuteSnapshots(
        check_marks(marks),
        lambda mark: snapshot_folder(run, mark) / "policy.pt",
        lambda mark, minutes, frames: record_snapshot(run, mark, minutes, frames),
    )
    train(config, callbacks=[snapshots])


def suite_command(
    task: str,
    spec: str,
    task_file: Path,
    maps: int,
    workers: int,
    out: Path,
    steps: int | None = None,
    compare: Sequence[str] = (),
) -> list[str]:
    """The suite's arguments (after ``python -m``) that fly ``spec`` on the task's test maps,
    with the ``compare`` baselines beside it (none by default): the swarm suite for four
    drones, the patrol suite for one (``steps`` per episode; None: the suite's 1,000)."""
    n = PEER_TASKS[task]["n_drones"]
    suite = ["evaluation.swarm", "--n-drones", str(n)] if n > 1 else ["evaluation.patrol"]
    return [*suite, "--policy", spec, "--maps", str(maps), "--env-config", str(task_file),
            "--workers", str(workers), "--out", str(out), "--overwrite", "--compare", *compare,
            *(() if steps is None else ("--steps", str(steps)))]  # fmt: skip


def suite_scores(folder: Path) -> dict[str, float]:
    """``{policy: mean S}`` from a suite's ``summary.csv`` in ``folder``."""
    path = Path(folder) / "summary.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: the suite did not finish")
    with path.open(newline="") as handle:
        return {row["policy"]: float(row["mean_S"]) for row in csv.DictReader(handle)}


def is_flown(run: Path, mark: float) -> bool:
    """Whether the run's snapshot at ``mark`` has been flown by the suite."""
    return (snapshot_folder(run, mark) / "eval" / "summary.csv").is_file()


def unflown_snapshots(out: Path, task: str, peers: Sequence[Peer]) -> list[tuple[str, float, bool]]:
    """``(peer, mark, kept)`` of each snapshot taken but not flown yet, ``kept`` saying
    whether the snapshot is still here (a fresh clone has none: they are not in git)."""
    found = []
    for peer in peers:
        run = run_folder(out, task, peer.name)
        for row in read_progress(run):
            mark = row["minutes_mark"]
            if not is_flown(run, mark):
                kept = _snapshot_path(peer, snapshot_folder(run, mark)).exists()
                found.append((peer.name, mark, kept))
    return found


def peer_rows(out: Path, task: str, peers: Sequence[Peer]) -> list[dict[str, Any]]:
    """One row per flown snapshot: peer, mark, minutes, frames and the test maps' mean S
    (the suite's main policy, its first row)."""
    rows = []
    for peer in peers:
        run = run_folder(out, task, peer.name)
        for progress in read_progress(run):
            mark = progress["minutes_mark"]
            if not is_flown(run, mark):
                continue
            scores = suite_scores(snapshot_folder(run, mark) / "eval")
            rows.append({"peer": peer.name, **progress, "mean_S": next(iter(scores.values()))})
    return rows


def budget_table(
    rows: Sequence[Mapping[str, Any]], budgets: Sequence[float], baselines: Mapping[str, float]
) -> tuple[list[str], list[list[Any]]]:
    """Headers and rows of the results table: each peer's mean S at each budget (its
    snapshot at that mark), then how far below greedy it is at the last budget and the
    environment steps it had made by then (learners differ by orders of magnitude in
    steps a minute); the baselines' mean S beneath. A budget a peer has not reached yet
    shows "-"; a snapshot taken later than its mark (a library that saves only between
    iterations) shows the minutes it was taken at."""
    last = budgets[-1]
    headers = ["learner", *[f"{b:g} min" for b in budgets], f"vs greedy at {last:g} min",
               f"env steps at {last:g} min"]  # fmt: skip
    table = []
    for peer in dict.fromkeys(r["peer"] for r in rows):
        mine = {r["minutes_mark"]: r for r in rows if r["peer"] == peer}
        below = (
            f"{1 - mine[last]['mean_S'] / baselines['greedy']:.1%}"
            if last in mine and "greedy" in baselines
            else "-"
        )
        steps = f"{int(mine[last]['frames']):,}" if last in mine else "-"
        cells = [_budget_cell(mine[b]) if b in mine else "-" for b in budgets]
        table.append([peer, *cells, below, steps])
    for name, value in baselines.items():
        table.append([name, *[value] * len(budgets), "", ""])
    return headers, table


#: How late after its mark a snapshot may be taken and still count as taken at it.
LATE_MINUTES = 1.0


def _budget_cell(row: Mapping[str, Any]) -> float | str:
    """A snapshot's mean S, with the minutes it was taken at when that is past its mark."""
    if row["minutes"] > row["minutes_mark"] + LATE_MINUTES:
        return f"{row['mean_S']:.4f} (at {row['minutes']:.1f} min)"
    return row["mean_S"]


def curves_figure(
    rows: Sequence[Mapping[str, Any]], baselines: Mapping[str, float], title: str, path: Path
) -> Path:
    """Each peer's test-map mean S against the minutes its snapshots were taken at, with
    the baselines as horizontal lines."""
    from matplotlib.figure import Figure

    from swarm_patrol.reporting import save_figure_atomic

    figure = Figure(figsize=(8.4, 4.2), dpi=100)
    axes = figure.subplots()
    for peer in dict.fromkeys(r["peer"] for r in rows):
        mine = sorted((r["minutes"], r["mean_S"]) for r in rows if r["peer"] == peer)
        axes.plot(*zip(*mine, strict=True), marker="o", markersize=3, linewidth=1, label=peer)
    for name, value in baselines.items():
        axes.axhline(value, linestyle="--", linewidth=1, color="grey")
        # At the left edge of the axes, whatever minutes the curves start at.
        axes.annotate(
            name,
            (0.01, value),
            xycoords=("axes fraction", "data"),
            fontsize=8,
            color="grey",
            va="bottom",
        )
    axes.set_xlabel("minutes of training (wall clock, this machine)")
    axes.set_ylabel("mean S on the test maps (lower is better)")
    axes.set_title(title, fontsize=10)
    if rows:  # beside the axes: inside, it hides whichever curve passes under it
        axes.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    figure.tight_layout()
    save_figure_atomic(figure, path)
    return Path(path)
