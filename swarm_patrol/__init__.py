"""swarm_patrol: camera drones learning to patrol a relevance map.

``swarm_patrol.parallel_env(**config)`` is the PettingZoo parallel environment,
``swarm_patrol.env(**config)`` its AEC form, and ``gymnasium.make("SwarmPatrol-v0")``
the single-drone Gymnasium environment (registered on import).
"""

from __future__ import annotations

import gymnasium

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.battery import Battery
from swarm_patrol.env import SwarmPatrolEnv, env, parallel_env

__version__ = "0.1.0"

__all__ = ["Battery", "EnvConfig", "SwarmPatrolEnv", "__version__", "env", "parallel_env"]

if "SwarmPatrol-v0" not in gymnasium.registry:
    gymnasium.register(id="SwarmPatrol-v0", entry_point="swarm_patrol.gym_env:SwarmPatrolGymEnv")
