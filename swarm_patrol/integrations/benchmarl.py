"""BenchMARL tasks for the swarm: one drone's patrol and four drones' patrol.

Needs BenchMARL and the TorchRL release it accepts (docs/ecosystem/benchmarl.md)::

    pip install torch==2.13.0
    pip install benchmarl==1.5.2 torchrl==0.11.1 torch==2.13.0

Use it like one of BenchMARL's own tasks::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import CnnConfig

    from swarm_patrol.integrations.benchmarl import SwarmPatrolTask

    task = SwarmPatrolTask.PATROL_N4.get_task()  # or .get_task(config={...})
    config = ExperimentConfig.get_from_yaml()  # BenchMARL's defaults: 3 M frames
    config.loggers = ["csv"]  # the defaults also name wandb
    experiment = Experiment(
        task=task,
        algorithm_config=MappoConfig.get_from_yaml(),
        model_config=CnnConfig.get_from_yaml(),
        seed=0,
        config=config,
    )
    experiment.run()

Each task is ``swarm_patrol.parallel_env(**task.config)`` in TorchRL's
``PettingZooWrapper``: the drones form one group ``"drone"``, the actions are categorical
(12 per drone) and the wrapper reads ``infos[agent]["action_mask"]`` into
``("drone", "action_mask")``, which BenchMARL's algorithms use to pick only allowed
actions. A task's config is a flat dict of :class:`swarm_patrol.EnvConfig` keywords
(:data:`TASK_DEFAULTS`; ``relevance_map`` is also accepted); a YAML file of them loads with
``SwarmPatrolTask.PATROL_N4.get_from_yaml(path)``. The transforms turn each observation
from ``(C, 64, 64)`` into the ``(64, 64, C)`` images that BenchMARL's CNN reads.

The tasks are for the Python API: BenchMARL's command line (``benchmarl/run.py``) lists
only the tasks in its own package. Batteries are refused, since a drone that is lost
leaves the episode and BenchMARL's algorithms do not mask lost agents.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

try:
    from benchmarl.environments.common import Task, TaskClass
    from torchrl.data import Composite
    from torchrl.envs import EnvBase, PermuteTransform, Transform
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
except ImportError as err:  # pragma: no cover - exercised only without BenchMARL
    raise ImportError(
        "swarm_patrol.integrations.benchmarl needs BenchMARL and TorchRL: "
        "pip install torch==2.13.0 && "
        "pip install benchmarl==1.5.2 torchrl==0.11.1 torch==2.13.0 "
        f"(docs/ecosystem/benchmarl.md); import failed with: {err}"
    ) from err

import swarm_patrol
from swarm_patrol.config import EnvConfig

#: The group TorchRL makes of ``drone_0 … drone_{N-1}`` (it groups by name prefix).
GROUP = "drone"

#: Each task's default config: keywords of ``swarm_patrol.parallel_env``.
TASK_DEFAULTS: dict[str, dict[str, Any]] = {
    "PATROL_N1": {"n_drones": 1, "mode": "dynamic", "max_cycles": 1000},
    "PATROL_N4": {"n_drones": 4, "mode": "dynamic", "max_cycles": 1000, "observe_others": True},
}

#: Keys a task config may hold besides :class:`EnvConfig`'s fields.
EXTRA_KEYS = ("relevance_map",)


def check_task_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """The config as a new dict, checked by :class:`EnvConfig` (its errors name the field).

    Raises ``TypeError`` for a key that is no env option and ``ValueError`` for a battery.
    """
    if not isinstance(config, Mapping):
        raise TypeError(f"a swarm_patrol task config must be a mapping, got {config!r}")
    config = dict(config)
    options = {k: v for k, v in config.items() if k not in EXTRA_KEYS}
    env_config = EnvConfig.from_dict(options)
    if env_config.battery is not None:
        raise ValueError(
            "swarm_patrol's BenchMARL tasks take no battery: a lost drone leaves the episode, "
            "and BenchMARL's algorithms do not mask agents that have left"
        )
    return config


def episode_length(config: Mapping[str, Any]) -> int:
    """``max_cycles`` of the config, or the env's default for its mode."""
    options = {k: v for k, v in config.items() if k not in EXTRA_KEYS}
    return EnvConfig.from_dict(options).episode_length


def make_torchrl_env(
    config: Mapping[str, Any], seed: int | None = None, device: Any = "cpu"
) -> PettingZooWrapper:
    """The swarm in TorchRL's ``PettingZooWrapper``: one group ``"drone"``, action masks on.

    ``use_mask`` stays off: no drone leaves an episode without a battery. The action mask
    comes from ``infos[agent]["action_mask"]``, which the wrapper turns into
    ``("drone", "action_mask")`` (bool, ``(N, 12)``) and the action spec's mask.
    """
    env = swarm_patrol.parallel_env(**check_task_config(config))
    return PettingZooWrapper(
        env=env,
        categorical_actions=True,
        use_mask=False,
        return_state=False,
        seed=seed,
        device=device,
    )


class _ContiguousPermute(PermuteTransform):
    """A ``PermuteTransform`` whose output is contiguous: QMIX's mixer reads the drones'
    observations as its state with ``view``, which fails on a permuted tensor."""

    def _apply_transform(self, observation: Any) -> Any:
        return super()._apply_transform(observation).contiguous()


def channels_last(group: str = GROUP) -> Transform:
    """Observations ``(…, C, H, W)`` to ``(…, H, W, C)``, the layout of BenchMARL's CNN."""
    key = (group, "observation")
    return _ContiguousPermute(dims=(-2, -1, -3), in_keys=[key], out_keys=[key])


def _keep_only(spec: Composite, groups: list[str], key: str) -> Composite | None:
    """A copy of ``spec`` holding only each group's ``key`` entry; None if none has it."""
    spec = spec.clone()
    for name in list(spec.keys()):
        if name not in groups:
            del spec[name]
    for group in groups:
        for entry in list(spec[group].keys()):
            if entry != key:
                del spec[group][entry]
        if spec[group].is_empty():
            del spec[group]
    return None if spec.is_empty() else spec


def read_yaml_config(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A task config from a YAML file, without the Hydra ``defaults`` header if it has one."""
    import yaml  # PyYAML comes with BenchMARL's Hydra

    loaded = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(loaded, dict):
        raise TypeError(f"{path}: a task config must be a YAML mapping, got {loaded!r}")
    loaded.pop("defaults", None)
    return loaded


class _EnvFactory:
    """Makes the task's TorchRL envs; copy k is seeded ``seed + k``, so copies draw other maps.

    BenchMARL builds every copy of a non-vectorised env from one zero-argument function
    and hands each the same seed, so without the offset all copies would fly the same maps.
    """

    def __init__(self, config: dict[str, Any], seed: int | None, device: Any) -> None:
        self.config, self.seed, self.device = config, seed, device
        self.made = 0

    def __call__(self) -> PettingZooWrapper:
        seed = None if self.seed is None else self.seed + self.made
        self.made += 1
        return make_torchrl_env(self.config, seed=seed, device=self.device)

    def __getstate__(self) -> dict[str, Any]:
        # TorchRL's ParallelEnv (BenchMARL's parallel_collection) pickles the factory once
        # for each worker process it spawns: each pickled copy takes the next offset.
        state = dict(self.__dict__)
        self.made += 1
        return state


class SwarmPatrolClass(TaskClass):
    """How BenchMARL builds and reads a swarm_patrol task (see the module docstring)."""

    def get_env_fun(
        self,
        num_envs: int,
        continuous_actions: bool,
        seed: int | None,
        device: Any,
    ) -> Callable[[], EnvBase]:
        # Not vectorised: BenchMARL runs num_envs copies in a SerialEnv or ParallelEnv.
        if continuous_actions:
            raise ValueError("swarm_patrol's actions are discrete; pick a discrete algorithm")
        config = check_task_config(copy.deepcopy(self.config))
        return _EnvFactory(config, seed, device)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return episode_length(self.config)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def observation_spec(self, env: EnvBase) -> Composite:
        return _keep_only(env.observation_spec, list(self.group_map(env)), "observation")

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return _keep_only(env.observation_spec, list(self.group_map(env)), "action_mask")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return _keep_only(env.observation_spec, list(self.group_map(env)), "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        return [channels_last(group) for group in self.group_map(env)]

    @staticmethod
    def env_name() -> str:
        return "swarm_patrol"


class SwarmPatrolTask(Task):
    """swarm_patrol's BenchMARL tasks; defaults in :data:`TASK_DEFAULTS`."""

    PATROL_N1 = None
    PATROL_N4 = None

    @staticmethod
    def associated_class() -> type[SwarmPatrolClass]:
        return SwarmPatrolClass

    def get_from_yaml(self, path: str | os.PathLike[str] | None = None) -> SwarmPatrolClass:
        """The task with its default config, or with the config in the YAML file ``path``."""
        if path is None:
            config = copy.deepcopy(TASK_DEFAULTS[self.name])
        else:
            config = read_yaml_config(path)
        return self.get_task(config=check_task_config(config))
