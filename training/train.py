"""Train Double DQN drones on swarm_patrol (paper sec. 3.4; docs/design.md section 8).

Usage: ``python -m training.train --recipe static --seed 3`` (a named recipe of
training/recipes, any flag overriding it), or flags alone on the defaults
(``--n-drones 1 --mode static --total-steps 200000``); ``--resume runs/NAME`` continues
a run. Writes config.json, metrics.csv, speed.csv, TensorBoard events and
checkpoints/{latest,best}.pt into ``{--out}/{--run-name}``; see docs/training.md.
"""

from __future__ import annotations

import os
import sys

# Sleeping, not spinning, OpenMP workers: on a busy shared machine torch's spinning
# threads otherwise slow every update down by up to 30x. Must precede importing torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import tyro

from swarm_patrol.train import TrainConfig, read_recipe, recipe_names, train


def parse(argv: list[str] | None = None) -> TrainConfig:
    """The TrainConfig of a command line: ``--recipe``'s values (if given) as defaults,
    overridden by every other flag."""
    args = sys.argv[1:] if argv is None else list(argv)
    recipe = None
    for i, arg in enumerate(args):
        if arg == "--recipe" and i + 1 < len(args):
            recipe = args[i + 1]
        elif arg.startswith("--recipe="):
            recipe = arg.split("=", 1)[1]
    default = read_recipe(recipe) if recipe is not None else TrainConfig()
    description = f"{__doc__}\nNamed recipes: {', '.join(recipe_names())}."
    return tyro.cli(
        tyro.conf.OmitArgPrefixes[TrainConfig], args=args, default=default, description=description
    )


def main(argv: list[str] | None = None) -> int:
    try:
        config = parse(argv)
        run_dir = train(config)
    except (FileExistsError, FileNotFoundError, ValueError, RuntimeError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"run written to {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
