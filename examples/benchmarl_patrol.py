"""BenchMARL on the swarm: a few frames of IQL and of MAPPO on a swarm_patrol task.

Run: ``python examples/benchmarl_patrol.py --task patrol_n4 --iterations 2`` (needs
``pip install torch==2.13.0`` then ``pip install benchmarl==1.5.2 torchrl==0.11.1
torch==2.13.0``; docs/ecosystem/benchmarl.md). Each algorithm runs as one BenchMARL
``Experiment`` on the CPU with a small CNN over the drones' ``(64, 64, C)`` views and short
episodes, so that each collected batch ends some; no logger is on, and the experiment's
only files (BenchMARL's ``config.pkl`` and its marl-eval JSON of evaluation returns) go to
a temporary folder that is removed at the end. The figures come from a callback: the
training loss, the mean return of the episodes collected last, each evaluation episode's
return and final coverage score S (lower is better), and the number of collected actions
that the drones' action masks forbade (0: the algorithms pick only allowed actions).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import tempfile
from pathlib import Path

import torch
from benchmarl.algorithms import IqlConfig, MappoConfig
from benchmarl.algorithms.common import AlgorithmConfig
from benchmarl.experiment import Experiment, ExperimentConfig
from benchmarl.experiment.callback import Callback
from benchmarl.models import CnnConfig
from tensordict import TensorDictBase

from swarm_patrol.integrations.benchmarl import GROUP, TASK_DEFAULTS, SwarmPatrolTask

ALGORITHMS: dict[str, type[AlgorithmConfig]] = {"iql": IqlConfig, "mappo": MappoConfig}


class Figures(Callback):
    """Keeps the last training loss, every evaluation episode's return and final S, and how
    many collected actions the env's action mask forbade (BenchMARL's policies read it)."""

    def __init__(self) -> None:
        super().__init__()
        self.loss = math.nan
        self.masked_actions = 0
        self.eval_returns: list[float] = []
        self.eval_coverage: list[float] = []

    def on_batch_collected(self, batch: TensorDictBase) -> None:
        allowed = batch[GROUP, "action_mask"].gather(-1, batch[GROUP, "action"].unsqueeze(-1))
        self.masked_actions += int((~allowed).sum())

    def on_train_end(self, training_td: TensorDictBase, group: str) -> None:
        losses = [value.mean() for key, value in training_td.items() if key.startswith("loss")]
        self.loss = float(torch.stack(losses).sum())

    def on_evaluation_end(self, rollouts: list[TensorDictBase]) -> None:
        for rollout in rollouts:
            # Summed over the episode, averaged over the drones.
            self.eval_returns.append(float(rollout["next", GROUP, "reward"].sum(0).mean()))
            final = rollout["next", GROUP, "info", "coverage_score"][-1]
            self.eval_coverage.append(float(final.mean()))


def small_cnn() -> CnnConfig:
    """Two strided convolutions and one hidden layer: quick on a CPU, for smoke runs."""
    return CnnConfig(
        cnn_num_cells=[8, 8],
        cnn_kernel_sizes=[8, 4],
        cnn_strides=[4, 2],
        cnn_paddings=0,
        cnn_activation_class=torch.nn.ReLU,
        mlp_num_cells=[32],
        mlp_layer_class=torch.nn.Linear,
        mlp_activation_class=torch.nn.ReLU,
    )


def tiny_experiment(folder: Path, iterations: int, frames: int, n_envs: int) -> ExperimentConfig:
    """BenchMARL's default experiment cut down to ``iterations`` batches of ``frames`` steps."""
    return dataclasses.replace(
        ExperimentConfig.get_from_yaml(),
        sampling_device="cpu",
        train_device="cpu",
        buffer_device="cpu",
        max_n_frames=None,
        max_n_iters=iterations,
        on_policy_collected_frames_per_batch=frames,
        on_policy_n_envs_per_worker=n_envs,
        on_policy_n_minibatch_iters=1,
        on_policy_minibatch_size=max(1, frames // 2),
        off_policy_collected_frames_per_batch=frames,
        off_policy_n_envs_per_worker=n_envs,
        off_policy_n_optimizer_steps=2,
        off_policy_train_batch_size=max(1, frames // 2),
        off_policy_memory_size=frames * iterations,
        evaluation=True,
        evaluation_interval=frames,
        evaluation_episodes=1,
        render=False,
        loggers=[],
        create_json=True,  # evaluation runs only with a logger or the JSON file
        save_folder=str(folder),
        checkpoint_interval=0,
        checkpoint_at_end=False,
    )


def task_config(task: str, config: ExperimentConfig) -> dict[str, object]:
    """The task's defaults with episodes short enough that every env copy ends one a batch."""
    if task.upper() not in TASK_DEFAULTS:
        raise ValueError(f"task must be one of {[t.lower() for t in TASK_DEFAULTS]}, got {task!r}")
    frames = config.on_policy_collected_frames_per_batch
    steps_per_copy = frames // config.on_policy_n_envs_per_worker
    return {**TASK_DEFAULTS[task.upper()], "max_cycles": steps_per_copy}


def run(algorithm: str, task: str, config: ExperimentConfig, seed: int) -> dict[str, float]:
    """One experiment of ``algorithm`` on ``task``; its figures, keyed ``<algorithm>_...``."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm must be one of {sorted(ALGORITHMS)}, got {algorithm!r}")
    figures = Figures()
    experiment = Experiment(
        task=SwarmPatrolTask[task.upper()].get_task(config=dict(task_config(task, config))),
        algorithm_config=ALGORITHMS[algorithm].get_from_yaml(),
        model_config=small_cnn(),
        seed=seed,
        config=config,
        callbacks=[figures],
    )
    experiment.run()
    return {
        f"{algorithm}_frames": float(experiment.total_frames),
        f"{algorithm}_train_return": float(experiment.mean_return),
        f"{algorithm}_loss": figures.loss,
        f"{algorithm}_eval_return": sum(figures.eval_returns) / len(figures.eval_returns),
        f"{algorithm}_eval_coverage": figures.eval_coverage[-1],
        f"{algorithm}_masked_actions": float(figures.masked_actions),
    }


def main(
    algorithms: tuple[str, ...] = ("iql", "mappo"),
    task: str = "patrol_n4",
    iterations: int = 2,
    frames: int = 32,
    n_envs: int = 2,
    seed: int = 0,
) -> dict[str, float]:
    """Run each algorithm for ``iterations`` batches of ``frames`` env steps; their figures."""
    if frames % n_envs:
        raise ValueError(f"frames ({frames}) must be a multiple of n_envs ({n_envs})")
    results: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="benchmarl_patrol_") as folder:
        config = tiny_experiment(Path(folder), iterations, frames, n_envs)
        for algorithm in algorithms:
            results.update(run(algorithm, task, config, seed))
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algorithms", nargs="+", default=["iql", "mappo"], choices=ALGORITHMS)
    parser.add_argument("--task", default="patrol_n4", choices=["patrol_n1", "patrol_n4"])
    parser.add_argument("--iterations", type=int, default=2)
    parser.add_argument("--frames", type=int, default=32, help="env steps per batch")
    parser.add_argument("--n-envs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    cli = parser.parse_args()
    print(main(tuple(cli.algorithms), cli.task, cli.iterations, cli.frames, cli.n_envs, cli.seed))
