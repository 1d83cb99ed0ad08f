"""TorchRL's ``PettingZooWrapper`` over the swarm: one shared Q-network for the drone group.

Run: ``python examples/torchrl_pettingzoo.py --steps 64`` (needs ``pip install torchrl``).
The wrapper groups agents by name prefix, so ``drone_0 … drone_{N-1}`` become one group
``"drone"`` whose observations are stacked to ``(N, C, 64, 64)``; a single
:class:`CpuQNetwork` maps them to per-drone Q-values and TorchRL's ``QValueModule`` picks
the greedy action of each drone (one-hot actions with ``categorical_actions=False``).
"""

from __future__ import annotations

import argparse

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs
from torchrl.modules import QValueModule

import swarm_patrol
from swarm_patrol.agents.networks import CpuQNetwork


def make_env(n_drones: int = 2, max_cycles: int = 64) -> PettingZooWrapper:
    """The swarm as a TorchRL env; the group is ``"drone"``."""
    env = swarm_patrol.parallel_env(n_drones=n_drones, mode="dynamic", max_cycles=max_cycles)
    return PettingZooWrapper(env=env, categorical_actions=True, use_mask=False)


def make_policy(env: PettingZooWrapper) -> TensorDictSequential:
    """Greedy shared Q-policy: (drone, observation) -> (drone, action)."""
    in_channels = env.observation_spec["drone", "observation"].shape[-3]
    net = TensorDictModule(
        CpuQNetwork(in_channels),
        in_keys=[("drone", "observation")],
        out_keys=[("drone", "action_value")],
    )
    qvalue = QValueModule(
        action_value_key=("drone", "action_value"),
        out_keys=[("drone", "action"), ("drone", "action_value"), ("drone", "chosen_action_value")],
        action_space="categorical",  # per drone; the group spec would add its N dim twice
    )
    return TensorDictSequential(net, qvalue)


def main(steps: int = 64, n_drones: int = 2, seed: int = 0) -> dict[str, float]:
    """Check the specs, then roll the greedy shared policy out for ``steps`` steps."""
    torch.manual_seed(seed)
    env = make_env(n_drones)
    env.set_seed(seed)
    check_env_specs(env)
    policy = make_policy(env)
    with torch.no_grad():
        rollout = env.rollout(steps, policy)
    rewards = rollout["next", "drone", "reward"]
    env.close()
    return {
        "steps": float(rollout.batch_size[0]),
        "drones": float(rewards.shape[1]),
        "return": float(rewards.sum()),
    }


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=64)
    parser.add_argument("--n-drones", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    cli = parser.parse_args()
    print(main(cli.steps, cli.n_drones, cli.seed))
