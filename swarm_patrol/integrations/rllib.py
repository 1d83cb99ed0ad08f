"""RLlib (new API stack) adapters: the env as a ``MultiAgentEnv`` and a checkpoint as a
``policy(observations, infos) -> actions`` callable for the evaluation suite.

RLlib's default CNN encoder reads images channels-last ``(H, W, C)``; our observations are
channels-first ``(C, 64, 64)``. :class:`ChannelsLast` transposes them on the way in, and
:class:`RLlibPolicy` does the same before calling the trained module.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

import swarm_patrol

ENV_NAME = "swarm_patrol"


class ChannelsLast(BaseParallelWrapper):
    """The parallel env with observations ``(64, 64, C)`` instead of ``(C, 64, 64)``."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        space = env.observation_space(env.possible_agents[0])
        self._space = gymnasium.spaces.Box(0.0, 1.0, (*space.shape[1:], space.shape[0]), np.float32)

    def observation_space(self, agent: str) -> gymnasium.spaces.Box:
        return self._space

    @staticmethod
    def _transpose(observations: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {a: np.ascontiguousarray(o.transpose(1, 2, 0)) for a, o in observations.items()}

    def reset(self, seed: int | None = None, options: dict | None = None):
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._transpose(observations), infos

    def step(self, actions: Mapping[str, Any]):
        observations, *rest = self.env.step(actions)
        return self._transpose(observations), *rest


def make_multi_agent_env(env_config: Mapping[str, Any] | None = None) -> Any:
    """``ParallelPettingZooEnv(ChannelsLast(swarm_patrol.parallel_env(**env_config)))``."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    return ParallelPettingZooEnv(ChannelsLast(swarm_patrol.parallel_env(**dict(env_config or {}))))


def register() -> str:
    """Register the env with Ray Tune under :data:`ENV_NAME`; returns the name."""
    from ray.tune.registry import register_env

    register_env(ENV_NAME, make_multi_agent_env)
    return ENV_NAME


def module_path(checkpoint: str | os.PathLike[str], module_id: str) -> Path:
    """Where an algorithm checkpoint stores one RLModule's own checkpoint."""
    from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE

    return (
        Path(checkpoint)
        / COMPONENT_LEARNER_GROUP
        / COMPONENT_LEARNER
        / COMPONENT_RL_MODULE
        / module_id
    )


class RLlibPolicy:
    """Greedy actions of RLlib modules restored from an algorithm checkpoint.

    Args:
        checkpoint: Folder written by ``Algorithm.save_to_path``.
        mapping: Agent name -> module id (``{"drone_0": "shared", ...}``); agents not in it
            use ``default_module``.
        default_module: Module id for unmapped agents.
    """

    def __init__(
        self,
        checkpoint: str | os.PathLike[str],
        mapping: Mapping[str, str] | None = None,
        default_module: str = "shared",
    ) -> None:
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.mapping = dict(mapping or {})
        self.default_module = default_module
        # RLlib reads a relative path as a URI without a scheme and refuses it.
        self.checkpoint = Path(checkpoint).resolve()
        self._modules: dict[str, Any] = {}
        self._load = RLModule.from_checkpoint

    def _module(self, module_id: str) -> Any:
        if module_id not in self._modules:
            path = module_path(self.checkpoint, module_id)
            if not path.exists():
                raise FileNotFoundError(
                    f"no RLModule {module_id!r} in checkpoint {self.checkpoint}"
                )
            self._modules[module_id] = self._load(path)
        return self._modules[module_id]

    def __call__(
        self, observations: Mapping[str, np.ndarray], infos: Mapping[str, Any] | None = None
    ) -> dict[str, int]:
        import torch
        from ray.rllib.core.columns import Columns

        groups: dict[str, list[str]] = {}
        for agent in observations:
            groups.setdefault(self.mapping.get(agent, self.default_module), []).append(agent)
        actions: dict[str, int] = {}
        for module_id, agents in groups.items():
            batch = np.stack([observations[a].transpose(1, 2, 0) for a in agents])
            with torch.no_grad():
                out = self._module(module_id).forward_inference(
                    {Columns.OBS: torch.as_tensor(batch, dtype=torch.float32)}
                )
            if Columns.ACTIONS in out:
                chosen = out[Columns.ACTIONS]
            else:
                chosen = out[Columns.ACTION_DIST_INPUTS].argmax(dim=-1)
            actions.update(
                {a: int(c) for a, c in zip(agents, np.asarray(chosen).reshape(-1), strict=True)}
            )
        return actions
