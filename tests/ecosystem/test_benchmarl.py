"""swarm_patrol's BenchMARL tasks: the wrapped env's specs, the task's config checks, and
short IQL and MAPPO runs of ``examples/benchmarl_patrol.py``."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from _ecosystem import load_example, require


def _task(name: str, **changes: object):
    require("benchmarl")
    from swarm_patrol.integrations.benchmarl import TASK_DEFAULTS, SwarmPatrolTask

    return SwarmPatrolTask[name].get_task(config={**TASK_DEFAULTS[name], **changes})


@pytest.mark.parametrize(
    ("name", "n_drones", "channels"), [("PATROL_N1", 1, 2), ("PATROL_N4", 4, 3)]
)
def test_wrapped_env_has_one_drone_group_masks_and_float32_specs(
    name: str, n_drones: int, channels: int
) -> None:
    task = _task(name, max_cycles=8)
    import torch
    from torchrl.envs import TransformedEnv
    from torchrl.envs.utils import check_env_specs

    env = task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")()
    drones = [f"drone_{i}" for i in range(n_drones)]
    assert task.group_map(env) == {"drone": drones}
    check_env_specs(env)
    observation = env.observation_spec["drone", "observation"]
    assert (observation.shape, observation.dtype) == ((n_drones, channels, 64, 64), torch.float32)
    mask = env.observation_spec["drone", "action_mask"]
    assert (mask.shape, mask.dtype) == ((n_drones, 12), torch.bool)
    assert env.full_action_spec["drone", "action"].space.n == 12
    assert task.action_mask_spec(env)["drone", "action_mask"].shape == (n_drones, 12)
    assert task.max_steps(env) == 8 and task.state_spec(env) is None

    # The mask in the tensordict is the env's own infos[agent]["action_mask"].
    reset = env.reset()
    expected = [env._env.all_infos[d]["action_mask"].astype(bool).tolist() for d in drones]
    assert reset["drone", "action_mask"].tolist() == expected

    # What BenchMARL's models see: channels-last float32 images.
    transformed = TransformedEnv(env, task.get_env_transforms(env)[0])
    check_env_specs(transformed)
    spec = task.observation_spec(transformed)["drone", "observation"]
    assert (spec.shape, spec.dtype) == ((n_drones, 64, 64, channels), torch.float32)
    assert list(task.observation_spec(transformed)["drone"].keys()) == ["observation"]
    rollout = transformed.rollout(8)
    assert rollout["next", "drone", "reward"].shape == (8, n_drones, 1)
    assert rollout["next", "drone", "action_mask"].shape == (8, n_drones, 12)
    transformed.close()


def test_task_configs_are_checked(tmp_path: Path) -> None:
    require("benchmarl")
    from swarm_patrol.integrations.benchmarl import SwarmPatrolTask, check_task_config

    with pytest.raises(TypeError, match="unknown option"):
        check_task_config({"n_drones": 2, "drones": 2})
    with pytest.raises(ValueError, match="no battery"):
        check_task_config({"n_drones": 1, "mode": "dynamic", "battery": {"bases": [[50, 0]]}})
    task = _task("PATROL_N1")
    with pytest.raises(ValueError, match="discrete"):
        task.get_env_fun(num_envs=1, continuous_actions=True, seed=0, device="cpu")
    default = SwarmPatrolTask.PATROL_N4.get_from_yaml()
    assert default.config["n_drones"] == 4 and default.config["mode"] == "dynamic"
    path = tmp_path / "patrol.yaml"
    path.write_text("defaults:\n  - _self_\nn_drones: 2\nmode: dynamic\nmax_cycles: 12\n")
    loaded = SwarmPatrolTask.PATROL_N4.get_from_yaml(path)
    assert loaded.config == {"n_drones": 2, "mode": "dynamic", "max_cycles": 12}


def test_env_copies_start_from_different_seeds() -> None:
    task = _task("PATROL_N1", max_cycles=8)
    from torchrl.envs import SerialEnv

    env = SerialEnv(2, task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu"))
    observation = env.reset()["drone", "observation"]
    assert not observation[0].equal(observation[1])  # BenchMARL gives every copy seed 0
    env.close()


def test_importing_swarm_patrol_needs_neither_benchmarl_nor_torchrl() -> None:
    code = "import sys, swarm_patrol; print(sorted({'benchmarl', 'torchrl'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("algorithm", ["iql", "mappo"])
def test_a_short_benchmarl_run_gives_finite_figures(algorithm: str) -> None:
    require("benchmarl")
    result = load_example("benchmarl_patrol").main(algorithms=(algorithm,), iterations=2)
    assert result[f"{algorithm}_frames"] == 64.0
    assert len(result) == 6 and all(math.isfinite(value) for value in result.values())
    assert result[f"{algorithm}_masked_actions"] == 0.0  # the policies obey the env's mask
    assert 0.0 < result[f"{algorithm}_eval_coverage"] <= 1.0
