"""Peers' learners side by side at the same wall-clock budget: ``python -m evaluation.peers``.

Trains each named peer (``swarm_patrol.eval.peers.PEERS``: ours, BenchMARL's, RLlib's) on one task,
one run at a time, with a snapshot at every mark; flies every snapshot with the task's suite
on the same test maps; flies greedy and zig-zag there once; and writes ``README.md`` (the
table at each budget, the configurations, the versions) and ``curves.png`` (mean S against
minutes) into ``--out``. A peer whose run already reached the last mark is not trained again,
and a snapshot already evaluated is not flown again, so that the comparison can be built
over several sessions; ``--report-only`` only rewrites the page.

    python -m evaluation.peers --task n4 --peers ours_pqn_shared benchmarl_iql --marks 5 15 30 60
    python -m evaluation.peers --task n4 --report-only
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import tyro

from swarm_patrol.eval.peers import (
    PEER_TASKS,
    SETTINGS_FILE,
    Peer,
    budget_table,
    check_marks,
    check_peers,
    compared_on,
    curves_figure,
    is_flown,
    left_out_on,
    peer_rows,
    read_progress,
    run_folder,
    snapshot_folder,
    snapshot_spec,
    suite_command,
    suite_scores,
    unflown_snapshots,
    write_task,
)
from swarm_patrol.reporting import markdown_table, write_text_atomic

_ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass
class Args:
    """Options of the peers' comparison."""

    task: str = "n4"
    """n4 (four drones' patrol) or n1 (one drone's)."""
    peers: tuple[str, ...] = ()
    """The learners, trained in this order (none named: every one of COMPARED that has a
    configuration for the task)."""
    marks: tuple[float, ...] = (5.0, 10.0, 15.0, 20.0, 30.0, 45.0, 60.0)
    """Minutes at which each run keeps a snapshot (the curves' points)."""
    budgets: tuple[float, ...] = (15.0, 30.0, 60.0)
    """The table's columns: marks at which the snapshots are compared."""
    maps: int = 50
    """Test maps each snapshot is flown on."""
    steps: int | None = None
    """Steps of each test episode (None: the suite's 1,000)."""
    seed: int = 0
    """Every run's seed."""
    threads: int = 2
    """Torch threads of each run."""
    workers: int = 2
    """Worker processes of each suite run."""
    frames_per_batch: int | None = None
    """BenchMARL and RLlib: frames collected per iteration (None: the library's default)."""
    python_benchmarl: Path = Path(".venv-benchmarl/bin/python")
    """The interpreter of the BenchMARL venv (docs/ecosystem/benchmarl.md)."""
    python_rllib: Path = Path(".venv-rllib/bin/python")
    """The interpreter of the RLlib venv (docs/ecosystem/rllib.md)."""
    out: Path = Path("results/peers")
    """The comparison's folder."""
    report_only: bool = False
    """Only rewrite README.md and curves.png from what is there."""


#: How to make each library's venv (the versions of .ci/ecosystem.sh).
_VENVS = {
    "benchmarl": ("python_benchmarl", "benchmarl==1.5.2 torchrl==0.11.1 tensordict==0.11.0"),
    "rllib": ("python_rllib", "'ray[rllib]==2.61.0' gymnasium==1.2.2"),
}


def _python(args: Args, peer: Peer) -> str:
    """The interpreter that trains and flies ``peer``."""
    if peer.library == "ours":
        return sys.executable
    option, packages = _VENVS[peer.library]
    path = getattr(args, option)
    if not path.exists():
        venv = f".venv-{peer.library}"
        raise FileNotFoundError(
            f"{peer.name} needs {peer.library}'s venv at {path} (--{option.replace('_', '-')}): "
            f"python3 -m venv {venv} && {venv}/bin/pip install torch==2.13.0 && "
            f"{venv}/bin/pip install -e . {packages} torch==2.13.0"
        )
    return str(path)


def _run(command: list[str]) -> None:
    print("$", " ".join(command), flush=True)
    subprocess.run(command, cwd=_ROOT, check=True)


def train_peer(args: Args, peer: Peer, marks: list[float]) -> None:
    """Train ``peer`` unless its run already reached the last mark.

    A finished run is kept even where it lacks some of ``marks`` (a run made with other
    marks, or a snapshot whose row was taken out): it is an hour of the machine, and new
    marks would need that hour again. The page shows the marks the run has.
    """
    done = {
        row["minutes_mark"] for row in read_progress(run_folder(args.out, args.task, peer.name))
    }
    if max(marks) in done:
        if missing := sorted(set(marks) - done):
            print(f"{peer.name}: finished without marks {missing}; not trained again", flush=True)
        return
    command = [_python(args, peer), "-m", "evaluation.peer_train", "--peer", peer.name,
               "--task", args.task, "--marks", *map(str, marks), "--out", str(args.out),
               "--seed", str(args.seed), "--threads", str(args.threads)]  # fmt: skip
    if args.frames_per_batch is not None:
        command += ["--frames-per-batch", str(args.frames_per_batch)]
    _run(command)


def evaluate_peer(args: Args, peer: Peer, task_file: Path) -> None:
    """Fly each snapshot of ``peer`` that has no evaluation yet: the table's budgets first,
    the last first (a library's snapshot can take ten minutes to fly, and a session cut
    short still has the table's figures), then the curves' other marks."""
    run = run_folder(args.out, args.task, peer.name)
    marks = [row["minutes_mark"] for row in read_progress(run)]
    for mark in sorted(marks, key=lambda m: (m not in args.budgets, -m)):
        if is_flown(run, mark):
            continue
        folder = snapshot_folder(run, mark)
        spec = snapshot_spec(peer, folder)
        suite = suite_command(
            args.task, spec, task_file, args.maps, args.workers, folder / "eval", args.steps
        )
        _run([_python(args, peer), "-m", *suite])


def baselines(args: Args, task_file: Path) -> dict[str, float]:
    """Greedy's and zig-zag's mean S on the same test maps (flown once)."""
    folder = args.out / "baselines" / args.task
    if not (folder / "summary.csv").is_file():
        suite = suite_command(
            args.task, "greedy", task_file, args.maps, args.workers, folder, args.steps, ["zigzag"]
        )
        _run([sys.executable, "-m", *suite])
    scores = suite_scores(folder)
    return {name: scores[name] for name in ("greedy", "zigzag")}


def write_page(args: Args, peers: list[Peer], budgets: list[float], base: dict[str, float]) -> Path:
    """README.md and curves.png of the comparison."""
    rows = peer_rows(args.out, args.task, peers)
    figure = f"curves_{args.task}.png"
    title = f"task {args.task}: {PEER_TASKS[args.task]['n_drones']} drone(s), {args.maps} test maps"
    curves_figure(rows, base, title, args.out / figure)
    headers, table = budget_table(rows, budgets, base)
    configs = [[p.name, p.library, p.algorithm, _configuration(args, p)] for p in peers]
    versions = {
        p.name: found
        for p in peers
        if (found := _read_json(run_folder(args.out, args.task, p.name) / "versions.json"))
    }
    text = "\n".join([
        f"# Peers' learners on task {args.task}\n",
        f"Mean S (lower is better) on {args.maps} test maps (the test split's blob maps, "
        "one of the training families), each learner's snapshot after "
        "the minutes of training shown (wall clock on this machine, one run at a time). "
        f"Task: `{json.dumps(PEER_TASKS[args.task])}`.\n",
        markdown_table(headers, table),
        _not_run(args, peers, rows),
        f"\n![mean S against minutes]({figure})\n",
        "## Configurations\n",
        markdown_table(["learner", "library", "algorithm", "configuration"], configs),
        "\n## Versions\n",
        "```json\n" + json.dumps(versions, indent=2) + "\n```\n",
    ])  # fmt: skip
    path = args.out / f"README_{args.task}.md"
    write_text_atomic(path, text)
    return path


def _page_peers(peers: list[Peer], task: str) -> list[Peer]:
    """The task's compared peers, then any other peer named: a page written after one run
    still shows all the runs made before it, in the same order."""
    compared = compared_on(task)
    return check_peers(compared, task) + [p for p in peers if p.name not in compared]


def _not_run(args: Args, peers: list[Peer], rows: list[dict]) -> str:
    """The sentences naming the peers not trained yet, the snapshots not flown yet and the
    peers the task leaves out (with why)."""
    unflown = unflown_snapshots(args.out, args.task, peers)
    started = {r["peer"] for r in rows} | {name for name, _, _ in unflown}
    missing = [p.name for p in peers if p.name not in started]
    text = f"\nNot run yet: {', '.join(missing)}.\n" if missing else ""
    kept = ", ".join(f"{n} at {m:g} min" for n, m, here in unflown if here)
    gone = ", ".join(f"{n} at {m:g} min" for n, m, here in unflown if not here)
    if kept:
        text += f"\nTaken, not flown yet: {kept}.\n"
    if gone:
        text += (f"\nTaken, not flown, and gone (snapshots are not kept in git; to fly them, "
                 f"train the run again): {gone}.\n")  # fmt: skip
    for name, why in left_out_on(args.task).items():
        text += f"\nLeft out: {name}, since {why}.\n"
    return text


def _read_json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.is_file() else {}


def _configuration(args: Args, peer: Peer) -> str:
    """The peer's configuration, with the frames per batch its run was given, if any."""
    run = run_folder(args.out, args.task, peer.name)
    frames = _read_json(run / SETTINGS_FILE).get("frames_per_batch")
    return peer.about if frames is None else f"{peer.about}; {frames} frames per batch"


def main(args: Args) -> Path:
    peers = check_peers(args.peers or compared_on(args.task), args.task)
    marks = check_marks(args.marks)
    budgets = check_marks(args.budgets)
    if not set(budgets) <= set(marks):
        raise ValueError(f"every budget must be a mark: budgets {budgets}, marks {marks}")
    task_file = write_task(args.out, args.task)
    if not args.report_only:
        for peer in peers:
            train_peer(args, peer, marks)
            evaluate_peer(args, peer, task_file)
    page = write_page(args, _page_peers(peers, args.task), budgets, baselines(args, task_file))
    print(f"written: {page}")
    return page


if __name__ == "__main__":
    main(tyro.cli(Args))
