"""swarm_patrol's BenchMARL tasks: the wrapped env's specs, the task's config checks, and
short IQL and MAPPO runs of ``examples/benchmarl_patrol.py``, and wall-clock peers
(``swarm_patrol.integrations.benchmarl_peer``): their snapshots and how they fly."""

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


# Wall-clock peers (swarm_patrol.integrations.benchmarl_peer): tiny runs of a few seconds.

PEER_TASK = {"n_drones": 2, "mode": "dynamic", "max_cycles": 8, "observe_others": True}
MARKS = (0.02, 0.04)  # minutes: 1.2 s and 2.4 s of training
QUICK = {  # one optimizer step of 8 frames per batch of 2 env copies (the defaults take minutes)
    "off_policy_n_optimizer_steps": 1,
    "off_policy_train_batch_size": 8,
    "on_policy_n_minibatch_iters": 1,
    "on_policy_minibatch_size": 8,
    "on_policy_n_envs_per_worker": 2,
    "off_policy_n_envs_per_worker": 2,
}


@pytest.fixture(scope="module", params=["iql", "mappo"])
def peer(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    """(algorithm, out, snapshot folders) of one tiny peer run, with the example's small CNN."""
    require("benchmarl")
    from swarm_patrol.integrations.benchmarl_peer import train_for_minutes

    out = tmp_path_factory.mktemp(f"peer_{request.param}")
    folders = train_for_minutes(
        PEER_TASK, request.param, list(MARKS), out, seed=0, frames_per_batch=8,
        model_config=load_example("benchmarl_patrol").small_cnn(), experiment_overrides=QUICK,
    )  # fmt: skip
    return request.param, out, folders


def test_a_peer_saves_a_snapshot_at_each_mark(peer) -> None:
    import csv
    import json

    algorithm, out, folders = peer
    assert folders == [out / "snapshots" / "m0.02", out / "snapshots" / "m0.04"]
    assert all((f / "policy.pt").is_file() and (f / "benchmarl.json").is_file() for f in folders)
    with (out / "progress.csv").open() as file:
        rows = list(csv.DictReader(file))
    assert [row["minutes_mark"] for row in rows] == ["0.02", "0.04"]
    minutes, frames = [float(r["minutes"]) for r in rows], [int(r["frames"]) for r in rows]
    assert all(m >= mark for m, mark in zip(minutes, MARKS, strict=True))
    assert 0 < frames[0] < frames[1] and minutes[0] < minutes[1]
    record = json.loads((folders[1] / "benchmarl.json").read_text())
    assert (record["algorithm"], record["task_config"], record["seed"]) == (algorithm, PEER_TASK, 0)
    assert (record["frames"], record["minutes"]) == (frames[1], pytest.approx(minutes[1], abs=1e-5))
    assert {"benchmarl", "torchrl", "tensordict", "torch"} <= set(record["versions"])
    assert record["experiment_config"]["loggers"] == ["csv"]
    assert not record["experiment_config"]["evaluation"]
    assert not list(folders[1].glob("*.tmp"))  # written atomically


class _MaskChecker:
    """Flies ``policy`` with each drone's favourite action also forbidden, and checks that
    both choices (under the env's mask, then the narrower one) are allowed ones."""

    def __init__(self, policy) -> None:
        self.policy, self.steps = policy, 0

    def __call__(self, observations, infos):
        import numpy as np

        free = self.policy(observations, infos)
        narrowed = {}
        for agent, info in infos.items():
            mask = np.asarray(info["action_mask"], dtype=bool)
            assert mask[free[agent]] and isinstance(free[agent], int)
            if mask.sum() > 1:
                mask = mask.copy()
                mask[free[agent]] = False
            narrowed[agent] = {**info, "action_mask": mask}
        chosen = self.policy(observations, narrowed)
        assert all(narrowed[a]["action_mask"][chosen[a]] for a in chosen)
        assert all(chosen[a] != free[a] or narrowed[a]["action_mask"].sum() == 1 for a in chosen)
        self.steps += 1
        return chosen


def test_a_snapshot_flies_as_a_policy_within_the_mask(peer) -> None:
    import numpy as np

    from swarm_patrol.config import EnvConfig
    from swarm_patrol.core.maps import random_relevance_map
    from swarm_patrol.env import SwarmPatrolEnv
    from swarm_patrol.eval.policies import make_policy, observed_as
    from swarm_patrol.eval.rollout import run_episode, run_episodes, start_states
    from swarm_patrol.integrations.benchmarl_peer import BenchMARLPolicy

    algorithm, _, folders = peer
    config = EnvConfig.from_dict(PEER_TASK)
    env = SwarmPatrolEnv(config=config)
    policy = make_policy(str(folders[-1]), env, 0, 2)
    assert isinstance(policy, BenchMARLPolicy) and policy.algorithm == algorithm
    assert policy.env_config == PEER_TASK
    assert observed_as(EnvConfig(n_drones=2), policy.env_config).observe_others
    checker = _MaskChecker(policy)
    relevance, start = random_relevance_map(config.map_shape, 5), start_states(0, 5, 0, config)
    episode = run_episode(env, checker, relevance, start, seed=0)
    assert checker.steps == len(episode.actions) == 8
    # Deterministic, and the suites' batched runner flies every copy in one forward pass
    # (act_batch) as run_episode flies each copy alone.
    seeds = (5, 6, 7)
    maps = [random_relevance_map(config.map_shape, s) for s in seeds]
    starts = [start_states(0, s, 0, config) for s in seeds]
    batched = run_episodes(config, str(folders[-1]), maps, starts, [0, 1, 2])
    for e, episode in enumerate(batched):
        plain = run_episode(env, policy, maps[e], starts[e], seed=e)
        assert np.array_equal(episode.actions, plain.actions)
    blind = SwarmPatrolEnv(config=config.replace(observe_others=False))
    with pytest.raises(ValueError, match="its own view"):
        policy(*blind.reset(seed=0))


def test_a_snapshot_acts_for_many_copies_within_their_masks(peer) -> None:
    import numpy as np

    from swarm_patrol.config import EnvConfig
    from swarm_patrol.eval.policies import make_policy
    from swarm_patrol.vector import BatchedSwarmPatrol

    _, _, folders = peer
    policy = make_policy(str(folders[-1]), None, 0, 2)
    batch = BatchedSwarmPatrol(3, config=EnvConfig.from_dict(PEER_TASK), threads=1)
    obs, infos = batch.reset(seed=[0, 1, 2])
    free = policy.act_batch(obs, infos["action_mask"])
    assert free.shape == (3, 2) and free.dtype == np.int64
    assert np.take_along_axis(infos["action_mask"], free[..., None], -1).all()
    only = np.zeros_like(infos["action_mask"], dtype=bool)
    only[0, 0, 3] = only[0, 1, 5] = True
    only[1:, :, 7] = True
    assert policy.act_batch(obs, only).tolist() == [[3, 5], [7, 7], [7, 7]]
    for e in range(3):  # each copy as the per-drone call sees it
        alone = {f"drone_{i}": obs[e, i] for i in range(2)}
        masks = {a: {"action_mask": infos["action_mask"][e, i]} for i, a in enumerate(alone)}
        assert list(policy(alone, masks).values()) == free[e].tolist()
    with pytest.raises(ValueError, match=r"shape \(E, N, C, H, W\)"):
        policy.act_batch(obs[0])
    with pytest.raises(ValueError, match="trained for the drones"):
        policy.act_batch(obs[:, :1])
    batch.close()


def test_a_peer_refuses_an_unknown_algorithm(tmp_path: Path) -> None:
    require("benchmarl")
    from swarm_patrol.integrations.benchmarl_peer import train_for_minutes

    with pytest.raises(ValueError, match=r"one of \['ippo', 'iql', 'mappo', 'qmix', 'vdn'\]"):
        train_for_minutes(PEER_TASK, "dqn", [0.01], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_a_peer_config_changes_only_what_the_budget_needs(tmp_path: Path) -> None:
    require("benchmarl")
    import dataclasses

    from benchmarl.experiment import ExperimentConfig

    from swarm_patrol.integrations.benchmarl_peer import peer_config

    config = peer_config("iql", PEER_TASK, tmp_path, frames_per_batch=40)
    defaults = ExperimentConfig.get_from_yaml()
    changed = {
        f.name for f in dataclasses.fields(config)
        if getattr(config, f.name) != getattr(defaults, f.name)
    }  # fmt: skip
    assert changed == {
        "loggers", "save_folder", "evaluation", "max_n_frames", "exploration_anneal_frames",
        "off_policy_memory_size", "on_policy_collected_frames_per_batch",
        "off_policy_collected_frames_per_batch",
    }  # fmt: skip
    assert config.exploration_anneal_frames == defaults.get_exploration_anneal_frames(False)
    assert config.off_policy_collected_frames_per_batch == 40 and config.loggers == ["csv"]
    with pytest.raises(TypeError, match="not ExperimentConfig fields"):
        peer_config("iql", PEER_TASK, tmp_path, overrides={"n_frames": 1})


def test_a_damaged_snapshot_gives_a_clear_error(peer, tmp_path: Path) -> None:
    import shutil

    from swarm_patrol.integrations.benchmarl_peer import BenchMARLPolicy

    folder = shutil.copytree(peer[2][0], tmp_path / "damaged")
    (folder / "policy.pt").write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match=r"policy\.pt: cannot read the policy weights"):
        BenchMARLPolicy(folder)
    (folder / "policy.pt").unlink()
    with pytest.raises(ValueError, match=r"has no policy\.pt"):
        BenchMARLPolicy(folder)
