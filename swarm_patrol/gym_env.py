"""A single-drone Gymnasium view of the patrol (``SwarmPatrol-v0``), for single-agent
libraries such as Stable-Baselines3. Same options as the parallel env, with N = 1."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.episodes import MapLike


class SwarmPatrolGymEnv(gymnasium.Env):
    """One drone, the paper's setting. See :class:`swarm_patrol.SwarmPatrolEnv`.

    Observation ``Box(0, 1, (C, 64, 64), float32)``, action ``Discrete(12)``, reward eq. 20;
    never terminates, truncates after ``max_cycles``. ``info`` is the drone's info dict.
    """

    metadata = SwarmPatrolEnv.metadata

    def __init__(
        self,
        relevance_map: MapLike | None = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        if options.get("n_drones", 1) != 1:
            raise ValueError(
                f"SwarmPatrol-v0 is the single-drone env: n_drones must be 1, got "
                f"{options['n_drones']!r} (use swarm_patrol.parallel_env for swarms)"
            )
        options.pop("n_drones", None)
        self.parallel = SwarmPatrolEnv(relevance_map, render_mode, **options)
        self.render_mode = render_mode
        self.observation_space = self.parallel.observation_space("drone_0")
        self.action_space = self.parallel.action_space("drone_0")
        self.config = self.parallel.config

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is None and self.parallel._relevance is None:
            # Derive the first reset from gymnasium's seeding so a None seed stays random.
            seed = int(self.np_random.integers(2**31))
        observations, infos = self.parallel.reset(seed=seed, options=options)
        return observations["drone_0"], infos["drone_0"]

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        observations, rewards, terminations, truncations, infos = self.parallel.step(
            {"drone_0": action}
        )
        return (
            observations["drone_0"],
            rewards["drone_0"],
            terminations["drone_0"],
            truncations["drone_0"],
            infos["drone_0"],
        )

    def render(self) -> np.ndarray | None:
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()
