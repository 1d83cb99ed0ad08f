"""Train the swarm with RLlib's new API stack (DQN or PPO), then evaluate the result.

Local: ``python -m training.train_rllib --algo PPO --iterations 1 --num-env-runners 0``.
Cluster: ``--address auto`` (or ``ray://host:10001``) with ``--num-env-runners N``.
``--policies shared`` trains one module for every drone (parameter sharing);
``independent`` one module per drone. The modules are RLlib's default CNN encoder with
:data:`CONV_FILTERS` (CpuQNetwork's two convolutions) over channels-last observations
(:mod:`swarm_patrol.integrations.rllib`). The run folder holds ``config.json``,
``metrics.csv``, the algorithm checkpoint and ``evaluation.json``: mean reward per
drone-step and mean coverage score S on test-split maps (:mod:`swarm_patrol.seeds`), the
RLlib policy next to the greedy and random baselines, through
:func:`swarm_patrol.eval.rollout.run_episode`.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import time
from pathlib import Path
from typing import Literal

import numpy as np
import tyro

from swarm_patrol.baselines import make_baseline
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.eval.rollout import run_episode, start_states
from swarm_patrol.integrations.rllib import RLlibPolicy, register
from swarm_patrol.seeds import map_seeds

#: [out_channels, [kernel, kernel], stride] per layer: CpuQNetwork's convolutions.
CONV_FILTERS = [[16, [8, 8], 4], [32, [4, 4], 2]]


@dataclasses.dataclass
class Args:
    """RLlib training of the swarm patrol."""

    algo: Literal["DQN", "PPO"] = "PPO"
    """RLlib algorithm."""
    policies: Literal["shared", "independent"] = "shared"
    """One module for all drones, or one per drone."""
    n_drones: int = 2
    """Drones in the env."""
    mode: Literal["static", "dynamic"] = "dynamic"
    """Env mode."""
    max_cycles: int = 200
    """Episode length in steps."""
    iterations: int = 10
    """Training iterations (``Algorithm.train()`` calls)."""
    batch_size: int = 400
    """Env steps per training batch (PPO) or minimum sampled per iteration (DQN)."""
    num_env_runners: int = 0
    """Remote env runners; 0 samples in the driver."""
    address: str | None = None
    """Ray cluster address (``auto``, ``ray://host:10001``); None starts Ray locally."""
    num_cpus: int | None = None
    """CPUs for a local Ray (None: all)."""
    eval_maps: int = 2
    """Test-split maps for the evaluation (0 skips it)."""
    seed: int = 0
    """Seed of RLlib, the start states and the baselines."""
    out: Path = Path("runs/rllib")
    """Run folder (created; its files are overwritten)."""


def _algorithm_config(args: Args):
    """PPO's or DQN's config with the training settings of ``args``."""
    if args.algo == "PPO":
        from ray.rllib.algorithms.ppo import PPOConfig

        config = PPOConfig().training(
            train_batch_size_per_learner=args.batch_size,
            minibatch_size=min(128, args.batch_size),
            num_epochs=1,
            lr=3e-4,
        )
    else:
        from ray.rllib.algorithms.dqn import DQNConfig

        config = (
            DQNConfig()
            .training(
                replay_buffer_config={
                    "type": "MultiAgentEpisodeReplayBuffer",
                    "capacity": 10_000,
                },
                num_steps_sampled_before_learning_starts=min(100, args.batch_size),
                train_batch_size_per_learner=32,
                double_q=True,
                dueling=False,
                n_step=1,
            )
            .reporting(min_sample_timesteps_per_iteration=args.batch_size)
        )
    return config


def build_config(args: Args, env_config: dict):
    """The RLlib ``AlgorithmConfig`` for ``args``."""
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    config = _algorithm_config(args)
    agents = [f"drone_{i}" for i in range(args.n_drones)]
    module_ids = ["shared"] if args.policies == "shared" else agents
    model_config = {"conv_filters": CONV_FILTERS}
    config = (
        config.api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .environment(register(), env_config=env_config)
        .framework("torch")
        .env_runners(num_env_runners=args.num_env_runners, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .multi_agent(
            policies=set(module_ids),
            policy_mapping_fn=(
                (lambda agent_id, episode, **kw: "shared")
                if args.policies == "shared"
                else (lambda agent_id, episode, **kw: agent_id)
            ),
        )
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={m: RLModuleSpec(model_config=model_config) for m in module_ids}
            )
        )
        .debugging(seed=args.seed)
    )
    return config


def evaluate(args: Args, env_config: dict, checkpoint: Path) -> dict:
    """Mean reward per drone-step and mean S of the RLlib policy and two baselines."""
    config = EnvConfig.from_dict(env_config)
    env = SwarmPatrolEnv(config=config)
    mapping = {a: ("shared" if args.policies == "shared" else a) for a in env.possible_agents}
    rows = {}
    for name in ("rllib", "greedy", "random"):
        rewards, scores = [], []
        policy = (
            RLlibPolicy(checkpoint, mapping)
            if name == "rllib"
            else make_baseline(name, env, args.seed)
        )
        for map_seed in map_seeds("test", args.eval_maps):
            relevance = random_relevance_map(config.map_shape, map_seed)
            start = start_states(args.seed, map_seed, 0, config)
            episode = run_episode(env, policy, relevance, start, seed=args.seed)
            rewards.append(float(episode.rewards.mean()))
            scores.append(float(episode.score.mean()))
        rows[name] = {"reward_per_step": float(np.mean(rewards)), "mean_S": float(np.mean(scores))}
    env.close()
    return rows


def main(args: Args) -> dict:
    import ray

    env_config = {"n_drones": args.n_drones, "mode": args.mode, "max_cycles": args.max_cycles}
    EnvConfig.from_dict(env_config)  # fail early on a bad env argument
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(
        json.dumps({**dataclasses.asdict(args), "out": str(args.out)}, indent=2) + "\n"
    )
    t0 = time.perf_counter()
    ray.init(
        address=args.address,
        num_cpus=None if args.address else args.num_cpus,
        include_dashboard=False,
        ignore_reinit_error=True,
    )
    algo = build_config(args, env_config).build_algo()
    print(f"built {args.algo} in {time.perf_counter() - t0:.1f}s", flush=True)
    rows = []
    for it in range(1, args.iterations + 1):
        t = time.perf_counter()
        result = algo.train()
        runners = result.get("env_runners", {})
        row = {
            "iteration": it,
            "seconds": round(time.perf_counter() - t, 2),
            "env_steps": result.get(
                "num_env_steps_sampled_lifetime",
                runners.get("num_env_steps_sampled_lifetime", float("nan")),
            ),
            "episode_return_mean": runners.get("episode_return_mean", float("nan")),
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    with open(out / "metrics.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    checkpoint = Path(algo.save_to_path(str(out / "checkpoint")))
    algo.stop()
    summary = {"checkpoint": str(checkpoint), "iterations": rows}
    if args.eval_maps:
        summary["evaluation"] = evaluate(args, env_config, checkpoint)
        (out / "evaluation.json").write_text(json.dumps(summary["evaluation"], indent=2) + "\n")
        print(json.dumps(summary["evaluation"]), flush=True)
    ray.shutdown()
    return summary


if __name__ == "__main__":
    main(tyro.cli(Args))
