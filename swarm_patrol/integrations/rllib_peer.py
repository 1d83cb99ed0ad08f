"""RLlib's PPO and DQN on a task of the peers' comparison, for a wall-clock budget.

:func:`train_for_minutes` trains one module shared by every drone (RLlib's new API stack)
with the algorithm's defaults, keeps an algorithm checkpoint at each mark (the folder the
suites load through :class:`swarm_patrol.integrations.rllib.RLlibPolicy`) and stops after
the last (``python -m evaluation.peers``, docs/evaluation.md). What differs from RLlib's
defaults, and why:

- the env (:func:`swarm_patrol.integrations.rllib.register`) and one policy ``"shared"``
  for every drone, as parameter sharing needs;
- DQN's replay is RLlib's multi-agent episode buffer, uniform, where the default is
  prioritized: RLlib needs a multi-agent buffer for a multi-agent env, and its prioritized
  one fails when three or more drones share a module (its per-module trees hold twice the
  capacity, rounded up to a power of two, of agent steps, while it evicts by env steps:
  an IndexError at 4,096 env steps of four drones, before any eviction; RLlib 2.61). It
  holds no more steps than fit in a quarter of the machine's memory
  (:func:`swarm_patrol.eval.peers.replay_frames`; the default 50,000 steps of four drones'
  images take 23 GB);
- with ``frames_per_batch``, the frames each training iteration samples (and PPO's
  minibatch, where the default would be larger than the batch).

RLlib's default CNN encoder for 64 x 64 images is used as it is. Its modules do not see
the action mask: a move a range blocks is taken, and the drone hovers.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from swarm_patrol.eval.peers import check_marks, record_snapshot, replay_frames, snapshot_folder
from swarm_patrol.integrations.rllib import register

#: The algorithms, by the peers' names.
ALGORITHMS = ("ppo", "dqn")


def algorithm_config(
    algorithm: str, task_config: Mapping[str, Any], seed: int, frames_per_batch: int | None
) -> Any:
    """RLlib's config of ``algorithm`` for the task, with the changes the module names."""
    if algorithm == "ppo":
        from ray.rllib.algorithms.ppo import PPOConfig

        config = PPOConfig()
        if frames_per_batch is not None:
            config = config.training(
                train_batch_size_per_learner=frames_per_batch,
                minibatch_size=min(config.minibatch_size, frames_per_batch),
            )
    elif algorithm == "dqn":
        from ray.rllib.algorithms.dqn import DQNConfig

        config = DQNConfig()
        default = config.replay_buffer_config
        replay = {**default, "type": "MultiAgentEpisodeReplayBuffer",
                  "capacity": min(default["capacity"], replay_frames(task_config))}  # fmt: skip
        config = config.training(replay_buffer_config=replay)
        if frames_per_batch is not None:
            config = config.reporting(min_sample_timesteps_per_iteration=frames_per_batch)
    else:
        raise ValueError(f"unknown RLlib algorithm {algorithm!r}; choose from {ALGORITHMS}")
    return (
        config.environment(register(), env_config=dict(task_config))
        .framework("torch")
        .multi_agent(policies={"shared"}, policy_mapping_fn=lambda agent, episode, **kw: "shared")
        .debugging(seed=seed)
    )


def train_for_minutes(
    task_config: Mapping[str, Any],
    algorithm: str,
    minutes: Sequence[float],
    out: Path,
    seed: int = 0,
    frames_per_batch: int | None = None,
) -> list[Path]:
    """Train until the last of ``minutes`` (wall clock from the built algorithm), keeping a
    checkpoint at the first iteration end after each; returns the snapshot folders."""
    import ray
    from ray.rllib.utils.metrics import NUM_ENV_STEPS_SAMPLED_LIFETIME

    marks = check_marks(minutes)
    config = algorithm_config(algorithm, task_config, seed, frames_per_batch)
    ray.init(include_dashboard=False, ignore_reinit_error=True)
    folders = []
    try:
        algo = config.build_algo()
        start = time.perf_counter()
        while marks:
            result = algo.train()
            elapsed = (time.perf_counter() - start) / 60.0
            steps = result.get(NUM_ENV_STEPS_SAMPLED_LIFETIME) or result.get("env_runners", {}).get(
                NUM_ENV_STEPS_SAMPLED_LIFETIME, 0
            )
            while marks and elapsed >= marks[0]:
                mark = marks.pop(0)
                folders.append(_save(algo, snapshot_folder(out, mark)))
                record_snapshot(out, mark, elapsed, int(steps))
        algo.stop()
    finally:
        ray.shutdown()
    return folders


def _save(algo: Any, folder: Path) -> Path:
    """The algorithm's checkpoint in ``folder``, written beside it and then renamed."""
    # RLlib reads a relative path as a URI without a scheme and refuses it.
    folder = Path(folder).resolve()
    partial = folder.with_name(folder.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.parent.mkdir(parents=True, exist_ok=True)
    algo.save_to_path(str(partial))
    partial.rename(folder)
    return folder
