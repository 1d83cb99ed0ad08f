"""Parameter sharing through SuperSuit: every drone is one slot of a vector env.

Run: ``python examples/supersuit_vec.py --steps 256`` (needs
``pip install supersuit stable-baselines3``). ``pettingzoo_env_to_vec_env_v1`` turns the
N-drone ParallelEnv into a vector env of N single-drone envs that all share one policy;
``concat_vec_envs_v1`` stacks copies of it and exposes it as an SB3 ``VecEnv``, on which
any SB3 algorithm trains one shared network (here PPO with our CNN as features).
"""

from __future__ import annotations

import argparse

import gymnasium
import supersuit as ss
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.utils import set_random_seed

import swarm_patrol
from swarm_patrol.agents.networks import CpuQNetwork


class SwarmPatrolCNN(BaseFeaturesExtractor):
    """CpuQNetwork without its last layer: observations (B, C, 64, 64) -> 512 features."""

    def __init__(self, observation_space: gymnasium.spaces.Box) -> None:
        super().__init__(observation_space, features_dim=512)
        self.trunk = CpuQNetwork(in_channels=observation_space.shape[0]).layers[:-1]

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.trunk(observations)


def make_vec_env(n_drones: int = 2, copies: int = 1, max_cycles: int = 64):
    """An SB3 VecEnv of ``n_drones * copies`` drones, one slot each."""
    env = swarm_patrol.parallel_env(n_drones=n_drones, mode="dynamic", max_cycles=max_cycles)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    return ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")


def main(steps: int = 256, n_drones: int = 2, seed: int = 0) -> dict[str, float]:
    """Train PPO with one shared policy for about ``steps`` steps per slot."""
    venv = make_vec_env(n_drones)
    # SuperSuit 3.11's ConcatVecEnv has no seed(), which SB3's VecEnv.seed() and the
    # algorithms' seed= argument call: seed the env through reset and torch directly.
    venv.venv.reset(seed=seed)
    set_random_seed(seed)
    model = PPO(
        "MlpPolicy",
        venv,
        policy_kwargs={"features_extractor_class": SwarmPatrolCNN, "net_arch": []},
        n_steps=64,
        batch_size=64,
        n_epochs=1,
        verbose=0,
    )
    model.learn(total_timesteps=steps)
    obs = venv.reset()
    total = 0.0
    for _ in range(32):
        actions, _ = model.predict(obs, deterministic=True)
        obs, rewards, _, _ = venv.step(actions)
        total += float(rewards.sum())
    venv.close()
    return {"num_envs": float(venv.num_envs), "return_32_steps": total}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=256)
    parser.add_argument("--n-drones", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    cli = parser.parse_args()
    print(main(cli.steps, cli.n_drones, cli.seed))
