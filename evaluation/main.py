"""The main job: a quick reproduction with the shipped policies, or a quick train-and-evaluate.

Usage: ``python -m evaluation.main --out runs/main`` (``--help`` lists every option).

With the shipped policies (``models/``, the default):

1. Static maps (paper Table 1): the static N = 1 policy against the exact optimum (K = 8
   and K = 32) and the greedy and random baselines on ``--maps`` test maps.
2. Patrol (paper Fig. 7): the dynamic N = 1 policy against zig-zag and greedy.
3. Swarm: four drones with shared and with independent weights against the partitioned
   zig-zag and independent greedy drones.
4. GIFs of the static drone and of the four shared-weight drones patrolling, and
   ``report.md`` with the tables and links to each suite's full report.

With ``--train``: trains the CPU Double-DQN drone on static random maps (N = 1) for
``--total-steps`` environment steps, then runs step 1 with its best checkpoint and writes
the learning curve (about seven minutes on two CPU cores; ``--quick`` is a smoke run).

The full evaluation on 100 test maps and the training of each shipped policy are the
commands in ``results/README.md`` and ``models/*/README.md``.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import sys
import time
from pathlib import Path

import tyro

# Sleeping, not spinning, OpenMP workers (see training/train.py); before torch loads.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from swarm_patrol.eval.args import PatrolArgs, StaticArgs, SwarmArgs
from swarm_patrol.eval.patrol import run_patrol
from swarm_patrol.eval.static import run_static
from swarm_patrol.eval.swarm import run_swarm
from swarm_patrol.render import record_policy_gif
from swarm_patrol.reporting import markdown_table, prepare_out, write_text_atomic
from swarm_patrol.seeds import map_seeds
from swarm_patrol.train import from_flags, plot_learning_curve, train

ROOT = Path(__file__).resolve().parents[1]
#: The shipped policies under ``models/``, by setting.
SHIPPED = {
    "static": "static_n1",
    "patrol": "dynamic_n1",
    "shared": "dynamic_n4_shared",
    "independent": "dynamic_n4_independent",
}


@dataclasses.dataclass
class Args:
    """Options of the main job."""

    out: Path = Path("runs/main")
    """Folder for the report, the suites' reports and the GIFs (must be new or empty)."""
    models: Path = ROOT / "models"
    """Folder of the shipped policies (one sub-folder per setting, each with policy.pt)."""
    train: bool = False
    """Train a static N = 1 policy from scratch first and evaluate it instead of the
    shipped ones (static maps only)."""
    total_steps: int = 40_000
    """With --train: training environment steps (all env copies together)."""
    maps: int = 5
    """Test maps of each suite."""
    runs: int = 20
    """Static runs from random lattice starts per map."""
    seed: int = 0
    """Seed of training and evaluation."""
    quick: bool = False
    """A smoke run: 2 maps, 5 static runs per map, shorter patrols (and 4,000 training
    steps with --train)."""
    overwrite: bool = False
    """Allow a non-empty --out."""


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as handle:
        return list(csv.DictReader(handle))


def _validation_points(metrics: list[dict[str, str]]) -> list[tuple[int, float]]:
    """(env steps, validation CTOR / K=8 optimum) of every validation round."""
    return [
        (int(row["env_steps"]), float(row["val_ctor_frac"]))
        for row in metrics
        if row.get("val_ctor_frac")
    ]


def _numbers(row: dict[str, str], columns: list[str]) -> list[object]:
    out: list[object] = []
    for c in columns:
        for kind in (int, float):
            try:
                out.append(kind(row[c]))
                break
            except (TypeError, ValueError):
                continue
        else:
            out.append(row[c])
    return out


def shipped_policies(models: Path) -> dict[str, Path]:
    """The shipped ``policy.pt`` of every setting, or a clear error naming what is missing."""
    paths = {key: models / name / "policy.pt" for key, name in SHIPPED.items()}
    missing = [str(p) for p in paths.values() if not p.is_file()]
    if missing:
        raise FileNotFoundError(
            f"shipped policies not found: {', '.join(missing)}; pass --models DIR, or --train "
            "to train one from scratch"
        )
    return paths


def _static_section(out: Path, policy: Path, args: Args, label: str) -> list[str]:
    static_dir = run_static(
        StaticArgs(
            policy=str(policy),
            maps=args.maps,
            runs=args.runs,
            seed=args.seed,
            out=out / "static",
            compare=("greedy", "random"),
        )
    )
    columns = ["policy", "runs", "best_ctor", "ratio_k8", "ratio_k32", "actions_ratio"]
    rows = [_numbers(r, columns) for r in _read_csv(static_dir / "summary.csv")]
    return [
        "## Static maps against the exact optimum (paper Table 1)\n",
        f"{label}. A run's CTOR is the best along its 200-step trajectory; ratios are to the "
        "exact optimum over the K^6 lattice at K = 8 (the paper's setting) and K = 32. The "
        "actions ratio is actions taken to reach the best state over the minimum needed.\n",
        markdown_table(columns, rows),
        "\nFull report: [static/report.md](static/report.md).\n",
    ]


def _dynamic_sections(out: Path, paths: dict[str, Path], args: Args) -> list[str]:
    steps = {"steps": 300, "burn_in": 50} if args.quick else {}
    patrol_dir = run_patrol(
        PatrolArgs(
            policy=str(paths["patrol"]), maps=args.maps, seed=args.seed, out=out / "patrol",
            **steps,
        )
    )  # fmt: skip
    columns = ["policy", "mean_S", "improvement_vs_zigzag", "idleness_mean", "idleness_worst"]
    patrol_rows = [_numbers(r, columns) for r in _read_csv(patrol_dir / "summary.csv")]
    swarm_dir = run_swarm(
        SwarmArgs(
            policy=str(paths["shared"]), independent=str(paths["independent"]), maps=args.maps,
            n_drones=(4,), seed=args.seed, out=out / "swarm", compare=("zigzag", "greedy"),
            **steps,
        )
    )  # fmt: skip
    swarm_columns = ["n_drones", "policy", "mean_S", "idleness_mean", "idleness_worst"]
    swarm_rows = [_numbers(r, swarm_columns) for r in _read_csv(swarm_dir / "summary.csv")]
    return [
        "## Patrolling one dynamic map (paper Fig. 7)\n",
        "Mean coverage score S over the episode after its burn-in (lower is better), the "
        "resolution-aware temporal update; improvement = 1 - S / S(zig-zag).\n",
        markdown_table(columns, patrol_rows),
        "\nFull report: [patrol/report.md](patrol/report.md).\n",
        "## Four drones on one dynamic map\n",
        "Shared and independent weights against the partitioned zig-zag and independent "
        "greedy drones.\n",
        markdown_table(swarm_columns, swarm_rows),
        "\nFull report: [swarm/report.md](swarm/report.md).\n",
    ]


def _trained_sections(
    out: Path, args: Args, started: float, test_seed: int
) -> tuple[list[str], list[str]]:
    """Train a static N = 1 policy, then its static section and learning curve; and the
    picture lines of its GIF."""
    quick_eval = dict(eval_every=max(1_000, args.total_steps // 6), eval_maps=4, eval_starts=2)
    config = from_flags(
        total_steps=args.total_steps,
        seed=args.seed,
        out=out,
        run_name="train",
        checkpoint_every=max(1_000, args.total_steps // 6),
        **quick_eval,
    )
    run_dir = train(config)
    best = run_dir / "checkpoints" / "best.pt"
    train_minutes = (time.perf_counter() - started) / 60
    plot_learning_curve(run_dir, out / "learning_curve.png", title="quick run, N = 1, static")
    label = (
        f"The CPU Double-DQN drone trained here (N = 1, static random training maps, "
        f"{args.total_steps:,} environment steps, seed {args.seed}, "
        f"{train_minutes:.1f} min), its best checkpoint by validation"
    )
    text = _static_section(out, best, args, label)
    curve = [[s, f] for s, f in _validation_points(_read_csv(run_dir / "metrics.csv"))]
    text += [
        "## Learning curve\n",
        "![validation CTOR over the optimum](learning_curve.png)\n",
        markdown_table(["env steps", "validation CTOR / optimum K=8"], curve),
        "\nTraining run (config, metrics, TensorBoard, checkpoints): [train/](train/).\n",
    ]
    static_gif = record_policy_gif(
        best, out / "policy_static.gif", seed=args.seed, map_seed=test_seed
    )
    pictures = [f"- [{static_gif.name}]({static_gif.name}): the trained drone, test map "
                f"{test_seed}."]  # fmt: skip
    return text, pictures


def _shipped_sections(
    out: Path, paths: dict[str, Path], args: Args, test_seed: int
) -> tuple[list[str], list[str]]:
    """The three suites' sections with the shipped policies, and the picture lines of
    their GIFs."""
    shown = paths["static"]
    if shown.is_relative_to(ROOT):
        shown = shown.relative_to(ROOT)
    text = _static_section(out, paths["static"], args, f"Shipped policy `{shown}`")
    text += _dynamic_sections(out, paths, args)
    static_gif = record_policy_gif(
        paths["static"], out / "policy_static.gif", seed=args.seed, map_seed=test_seed
    )
    swarm_gif = record_policy_gif(
        paths["shared"], out / "swarm_shared_patrol.gif", seed=args.seed,
        map_seed=test_seed, max_cycles=150 if args.quick else 400,
    )  # fmt: skip
    pictures = [
        f"- [{static_gif.name}]({static_gif.name}): the static policy, test map {test_seed}.",
        f"- [{swarm_gif.name}]({swarm_gif.name}): four drones with the shared-weights "
        "policy patrolling the same map in dynamic mode.",
    ]
    return text, pictures


def main(args: Args) -> Path:
    if args.quick:
        changes = {"maps": 2, "runs": 5}
        if args.train:
            changes["total_steps"] = 4_000
        args = dataclasses.replace(args, **changes)
    paths = None if args.train else shipped_policies(args.models)
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()
    test_seed = map_seeds("test", 1)[0]
    title = "quick train and evaluate" if args.train else "quick reproduction"
    if paths is None:
        sections, pictures = _trained_sections(out, args, started, test_seed)
    else:
        sections, pictures = _shipped_sections(out, paths, args, test_seed)
    text = [
        f"# swarm_patrol: {title}\n",
        f"{args.maps} held-out test maps per suite, seed {args.seed}; total time "
        f"{(time.perf_counter() - started) / 60:.1f} min. Policies act greedily on their own "
        "observations (argmax of the Q-network).\n",
        *sections,
    ]
    text += ["## Pictures\n", *pictures, "- [static/solutions.png](static/solutions.png): "
             "solutions on the first map.\n"]  # fmt: skip
    write_text_atomic(out / "report.md", "\n".join(text))
    return out


if __name__ == "__main__":
    try:
        result = main(tyro.cli(Args, description=__doc__))
    except (FileNotFoundError, FileExistsError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
    print(f"report written to {result / 'report.md'}")
    sys.exit(0)
