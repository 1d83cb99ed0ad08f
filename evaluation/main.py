"""The main job: a quick train-and-evaluate on the embedded defaults.

Usage: ``python -m evaluation.main --out runs/main`` (``--help`` lists every option).

1. Trains the CPU Double-DQN drone on static random maps (N = 1, the paper's task) for
   ``--total-steps`` environment steps, validating on held-out maps.
2. Evaluates the best checkpoint against the exact optimum and the greedy and random
   baselines on ``--maps`` test maps (paper Table 1, the ``evaluation.static`` suite).
3. Records a GIF of the trained drone, and one of four greedy drones patrolling a
   dynamic map.
4. Writes ``report.md`` with the learning curve, the table and links to everything.

About seven minutes on two CPU cores with the defaults; ``--quick`` is a two-minute smoke.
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

import swarm_patrol
from swarm_patrol.baselines import make_baseline
from swarm_patrol.experiments import StaticArgs, run_static
from swarm_patrol.render import record_episode
from swarm_patrol.reporting import markdown_table, prepare_out, write_text_atomic
from swarm_patrol.seeds import map_seeds
from swarm_patrol.training import TrainConfig, plot_learning_curve, train


@dataclasses.dataclass
class Args:
    """Options of the main job."""

    out: Path = Path("runs/main")
    """Folder for the report, the training run and the GIFs (must be new or empty)."""
    total_steps: int = 40_000
    """Training environment steps (all env copies together)."""
    maps: int = 5
    """Test maps of the static evaluation."""
    runs: int = 20
    """Runs from random lattice starts per map."""
    seed: int = 0
    """Seed of training and evaluation."""
    quick: bool = False
    """A smoke run: 4,000 training steps, 2 maps, 5 runs per map."""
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


def main(args: Args) -> Path:
    if args.quick:
        args = dataclasses.replace(args, total_steps=4_000, maps=2, runs=5)
    out = prepare_out(args.out, args.overwrite)
    started = time.perf_counter()

    # 1. Train.
    quick_eval = dict(eval_every=max(1_000, args.total_steps // 6), eval_maps=4, eval_starts=2)
    config = TrainConfig(
        total_steps=args.total_steps,
        seed=args.seed,
        out=out,
        run_name="train",
        checkpoint_every=max(1_000, args.total_steps // 6),
        **quick_eval,
    )
    run_dir = train(config)
    best = run_dir / "checkpoints" / "best.pt"
    train_seconds = time.perf_counter() - started
    plot_learning_curve(run_dir, out / "learning_curve.png", title="quick run, N = 1, static")
    points = _validation_points(_read_csv(run_dir / "metrics.csv"))

    # 2. Evaluate against the optimum and the baselines on test maps.
    static_dir = run_static(
        StaticArgs(
            policy=str(best),
            maps=args.maps,
            runs=args.runs,
            seed=args.seed,
            out=out / "static",
            compare=("greedy", "random"),
        )
    )
    summary = _read_csv(static_dir / "summary.csv")

    # 3. GIFs: the trained drone on a test map, and a greedy swarm on a dynamic map.
    from swarm_patrol.agents import load_policy

    test_seed = map_seeds("test", 1)[0]
    policy = load_policy(best)
    env_options = {k: v for k, v in policy.env_config.items() if k != "max_cycles"}
    env = swarm_patrol.parallel_env(render_mode="rgb_array", **env_options)
    record_episode(
        env, policy, out / "policy_static.gif", seed=args.seed, options={"map_seed": test_seed}
    )
    swarm = swarm_patrol.parallel_env(
        n_drones=4, mode="dynamic", max_cycles=400, render_mode="rgb_array"
    )
    greedy = make_baseline("greedy", swarm, seed=args.seed)
    record_episode(
        swarm, greedy, out / "swarm_greedy_patrol.gif", seed=args.seed,
        options={"map_seed": test_seed}, fps=20,
    )  # fmt: skip

    # 4. Report.
    columns = ["policy", "runs", "best_ctor", "ratio_k8", "ratio_k32", "actions_ratio"]
    rows = [
        [row[c] if c in ("policy", "runs") else float(row[c]) for c in columns] for row in summary
    ]
    curve = [[s, f] for s, f in points]
    text = [
        "# swarm_patrol: quick train and evaluate\n",
        f"Trained the CPU Double-DQN drone (N = 1, static random training maps) for "
        f"{args.total_steps:,} environment steps with seed {args.seed} in "
        f"{train_seconds / 60:.1f} min; evaluated its best checkpoint (by validation) on "
        f"{args.maps} held-out test maps, {args.runs} runs each from random lattice starts. "
        f"Total time {(time.perf_counter() - started) / 60:.1f} min.\n",
        "## Static maps against the exact optimum (paper Table 1)\n",
        "A run's CTOR is the best along its 200-step trajectory; ratios are to the exact "
        "optimum over the K^6 lattice at K = 8 (the paper's setting) and K = 32. The actions "
        "ratio is actions taken to reach the best state over the minimum needed.\n",
        markdown_table(columns, rows),
        "\nFull tables: [static/report.md](static/report.md).\n",
        "## Learning curve\n",
        "![validation CTOR over the optimum](learning_curve.png)\n",
        markdown_table(["env steps", "validation CTOR / optimum K=8"], curve),
        "\n## Pictures\n",
        f"- [policy_static.gif](policy_static.gif): the trained drone on test map {test_seed}.",
        "- [swarm_greedy_patrol.gif](swarm_greedy_patrol.gif): four greedy one-step-lookahead "
        "drones patrolling the same map in dynamic mode.",
        "- [static/solutions.png](static/solutions.png): solutions on the first map.\n",
        "Training run (config, metrics, TensorBoard, checkpoints): [train/](train/).\n",
    ]
    write_text_atomic(out / "report.md", "\n".join(text))
    return out


if __name__ == "__main__":
    result = main(tyro.cli(Args, description=__doc__))
    print(f"report written to {result / 'report.md'}")
    sys.exit(0)
