"""Stable-Baselines3 DQN on the single-drone ``SwarmPatrol-v0``, with our CNN as features.

Run: ``python examples/sb3_dqn.py --steps 300`` (needs ``pip install stable-baselines3``).
SB3's ``CnnPolicy`` only takes uint8 images in [0, 255]; our observations are float32 in
[0, 1], so the policy is ``MlpPolicy`` with :class:`CpuQNetwork`'s convolutional trunk as
its features extractor (``net_arch=[]`` leaves a single linear Q head on the 512 features).
"""

from __future__ import annotations

import argparse

import gymnasium
import torch
from stable_baselines3 import DQN
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

import swarm_patrol  # noqa: F401 - registers SwarmPatrol-v0
from swarm_patrol.agents.networks import CpuQNetwork


class SwarmPatrolCNN(BaseFeaturesExtractor):
    """CpuQNetwork without its last layer: observations (B, C, 64, 64) -> 512 features."""

    def __init__(self, observation_space: gymnasium.spaces.Box) -> None:
        super().__init__(observation_space, features_dim=512)
        self.trunk = CpuQNetwork(in_channels=observation_space.shape[0]).layers[:-1]

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return self.trunk(observations)


def main(steps: int = 300, seed: int = 0) -> dict[str, float]:
    """Train DQN for ``steps`` steps, then run one greedy episode; returns its scores."""
    env = gymnasium.make("SwarmPatrol-v0", mode="static", max_cycles=100)
    check_env(env.unwrapped)
    model = DQN(
        "MlpPolicy",
        env,
        policy_kwargs={"features_extractor_class": SwarmPatrolCNN, "net_arch": []},
        buffer_size=1_000,
        learning_starts=100,
        batch_size=32,
        train_freq=4,
        target_update_interval=100,
        seed=seed,
        verbose=0,
    )
    model.learn(total_timesteps=steps)
    obs, info = env.reset(seed=2_000_000)  # a test-split map (swarm_patrol.seeds.TEST)
    total, done = 0.0, False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        done = terminated or truncated
    env.close()
    return {"return": total, "ctor": float(info["ctor"])}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    cli = parser.parse_args()
    print(main(cli.steps, cli.seed))
