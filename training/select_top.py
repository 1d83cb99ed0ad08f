"""Choose a run's network on more validation maps: ``python -m training.select_top RUN``.

Training picks ``best.pt`` on its own few validation runs (``--eval-maps``, 16 by
default), and the best of some forty checkpoints scored on 16 maps is partly luck. With
``--keep-top K`` the run also kept its K best networks (``checkpoints/top/``); this
command flies each of them (and ``best.pt``, if not among them) on the first ``--maps``
maps of the validation split (never the test split; shared out among the run's map
families when it trained on several) with the evaluation suite the run's
task belongs to (``patrol``: one drone on a dynamic map; ``static``: best CTOR against
the exact K = 8 optimum), writes ``RUN/selection.csv`` (atomically) and prints the
ranking and the command that exports the winner.

``--average K`` also flies, for each K given, one network whose weights are the mean of
the K best networks of that ranking (``checkpoints/avg_best{K}.pt``, written by
``swarm_patrol.agents.average_policies``), ranked with the rest.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import sys
import tempfile
from pathlib import Path

import tyro

from swarm_patrol.agents import average_policies, load_checkpoint
from swarm_patrol.config import EnvConfig
from swarm_patrol.eval.args import PatrolArgs, StaticArgs, SwarmArgs
from swarm_patrol.eval.patrol import run_patrol
from swarm_patrol.eval.static import run_static
from swarm_patrol.eval.swarm import run_swarm
from swarm_patrol.reporting import write_csv_atomic
from swarm_patrol.train import TrainConfig, read_metrics, read_run_record, validation_column


@dataclasses.dataclass
class Args:
    """Options of the selection."""

    run: tyro.conf.Positional[Path]
    """The training run folder (holds config.json and checkpoints/)."""
    maps: int = 100
    """Validation maps: the first M seeds of swarm_patrol.seeds.VALIDATION."""
    runs: int | None = None
    """Runs per map: None = 1 (dynamic) or 10 (static); a swarm flies one per map."""
    best: int | None = None
    """Fly only the N kept networks with the best scores of the run's own validation
    (metrics.csv); None: every kept one."""
    workers: int = 1
    """Processes for the evaluation suite."""
    average: tuple[int, ...] = ()
    """For each K given (2 or more): also fly the mean of the weights of the K best
    networks of the ranking, written as checkpoints/avg_best{K}.pt."""


def candidates(run: Path, config: TrainConfig, best: int | None = None) -> list[str]:
    """Every kept ``top/step_*.pt`` of ``run`` (or the ``best`` of them by the run's own
    validation) and ``best.pt`` unless one of them is the same network (the same step),
    as names in checkpoints/."""
    folder = run / "checkpoints"
    names = sorted(str(p.relative_to(folder)) for p in (folder / "top").glob("step_*.pt"))
    if best is not None:
        key = validation_column(config.mode)
        sign = -1.0 if config.mode == "static" else 1.0  # ascending: best first
        scored = {
            f"top/step_{int(r['env_steps']):09d}.pt": sign * r[key]
            for r in read_metrics(run / "metrics.csv")
            if r[key] is not None
        }
        names = sorted(sorted(names, key=lambda n: scored.get(n, math.inf))[:best])
    if (folder / "best.pt").is_file():
        step = int(load_checkpoint(folder / "best.pt")["learner"]["counters"]["env_steps"])
        if f"top/step_{step:09d}.pt" not in names:
            names.insert(0, "best.pt")
    return names


def flies_a_swarm(config: TrainConfig) -> bool:
    """Whether the run validates several drones on one dynamic map (the swarm suite's task)."""
    return config.mode == "dynamic" and config.validation_drones > 1


def score(
    run: Path, name: str, config: TrainConfig, args: Args, scratch: Path, families: tuple[str, ...]
) -> float:
    """The suite's figure for one checkpoint: mean S (dynamic: one drone, or the swarm the
    run validates) or mean fraction of the K = 8 optimum (static), on blob maps or, for a
    run on several map families (``families``, the ones it trained on), on an equal share
    of ``--maps`` in each."""
    common = dict(
        policy=str(run / "checkpoints" / name),
        split="validation",
        maps=math.ceil(args.maps / len(families)),
        families=families if families != ("blobs",) else (),
        workers=args.workers,
        out=scratch,
        overwrite=True,
        compare=(),
    )
    if flies_a_swarm(config):
        out = run_swarm(SwarmArgs(**common, n_drones=(config.validation_drones,)))
        column = "mean_S"
    elif config.mode == "dynamic":
        out = run_patrol(PatrolArgs(**common, runs=args.runs or 1))
        column = "mean_S"
    else:
        out = run_static(StaticArgs(**common, runs=args.runs or 10, optimum_k=(8,)))
        column = "ratio_k8"
    with open(out / "summary.csv", newline="") as f:
        return float(next(csv.DictReader(f))[column])


def _selection(args: Args) -> tuple[TrainConfig, tuple[str, ...], list[str]]:
    """The run's config, its map families and the networks to fly.

    Raises:
        ValueError: Saying why the run cannot be selected from with these options.
    """
    try:
        config, saved = read_run_record(args.run)
    except FileNotFoundError as err:
        raise ValueError(str(err)) from err
    families = EnvConfig.from_dict(saved["env"]).map_families
    if flies_a_swarm(config) and args.runs not in (None, 1):
        raise ValueError(
            f"--runs {args.runs}: the run validates {config.validation_drones} drones, "
            "and the swarm suite flies one episode per map"
        )
    if args.best is not None and args.best < 1:
        raise ValueError(f"--best must be at least 1, got {args.best}")
    names = candidates(args.run, config, args.best)
    if not names:
        raise ValueError(f"{str(args.run)!r} holds no best.pt and no top/ checkpoints")
    wrong = [k for k in args.average if not 2 <= k <= len(names)]
    if wrong:
        raise ValueError(
            f"--average {wrong[0]}: the run has {len(names)} networks to choose "
            "from; K must be at least 2 and at most that"
        )
    return config, families, names


def _ranking(
    args: Args, config: TrainConfig, families: tuple[str, ...], names: list[str]
) -> list[dict]:
    """Every network's score (and each requested average's), best first."""
    higher = config.mode == "static"
    flown = math.ceil(args.maps / len(families)) * len(families)  # maps scored, all families

    def ranked(rows: list[dict]) -> list[dict]:
        return sorted(rows, key=lambda r: -r["score"] if higher else r["score"])

    rows = []
    folder = args.run / "checkpoints"
    with tempfile.TemporaryDirectory() as scratch:
        for name in names:
            value = score(args.run, name, config, args, Path(scratch) / "eval", families)
            rows.append({"checkpoint": name, "maps": flown, "score": value})
            print(f"{name}: {value:.4f}", flush=True)
        singles = [r["checkpoint"] for r in ranked(rows)]
        for k in args.average:
            name = f"avg_best{k}.pt"
            average_policies([folder / n for n in singles[:k]], folder / name)
            value = score(args.run, name, config, args, Path(scratch) / "eval", families)
            rows.append({"checkpoint": name, "maps": flown, "score": value})
            print(f"{name} (mean of {', '.join(singles[:k])}): {value:.4f}", flush=True)
    return ranked(rows)


def main(argv: list[str] | None = None) -> int:
    args = tyro.cli(Args, args=argv, description=__doc__)
    try:
        config, families, names = _selection(args)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows = _ranking(args, config, families, names)
    write_csv_atomic(args.run / "selection.csv", rows)
    what = "fraction of the K = 8 optimum" if config.mode == "static" else "mean coverage score S"
    print(f"best on {rows[0]['maps']} validation maps ({what}): {rows[0]['checkpoint']}")
    print(f"export: python -m training.export {args.run} --checkpoint {rows[0]['checkpoint']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
