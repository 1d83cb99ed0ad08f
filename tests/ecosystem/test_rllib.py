"""One-iteration RLlib smoke runs of ``training/train_rllib.py`` (DQN and PPO), each
checkpointed and evaluated through :class:`swarm_patrol.integrations.rllib.RLlibPolicy`."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from _ecosystem import require


@pytest.mark.parametrize(("algo", "policies"), [("PPO", "shared"), ("DQN", "independent")])
def test_one_rllib_iteration_checkpoints_and_evaluates(
    algo: str, policies: str, tmp_path: Path
) -> None:
    require("ray.rllib")
    from training.train_rllib import Args, main

    args = Args(
        algo=algo,
        policies=policies,
        n_drones=2,
        max_cycles=32,
        iterations=1,
        batch_size=128,
        num_env_runners=0,
        num_cpus=2,
        eval_maps=1,
        out=tmp_path / "run",
    )
    summary = main(args)
    assert len(summary["iterations"]) == 1
    modules = ["shared"] if policies == "shared" else ["drone_0", "drone_1"]
    rl_module = Path(summary["checkpoint"]) / "learner_group" / "learner" / "rl_module"
    assert all((rl_module / m).is_dir() for m in modules)
    evaluation = json.loads((tmp_path / "run" / "evaluation.json").read_text())
    assert set(evaluation) == {"rllib", "greedy", "random"}
    assert all(math.isfinite(v) for row in evaluation.values() for v in row.values())
    # The evaluation suite takes the RLlib checkpoint as --policy, like one of ours.
    from swarm_patrol.eval.args import PatrolArgs
    from swarm_patrol.eval.patrol import run_patrol

    env_config = tmp_path / "env.json"
    env_config.write_text(json.dumps({"n_drones": 2, "mode": "static", "max_cycles": 32}))
    report = run_patrol(
        PatrolArgs(
            policy=str(summary["checkpoint"]),
            quick=True,
            maps=1,
            compare=(),
            out=tmp_path / "patrol",
            env_config=env_config,
        )
    )
    assert (report / "report.md").is_file()


def test_an_rllib_dqn_peer_keeps_a_replay_that_fits_in_memory() -> None:
    require("ray.rllib")
    from swarm_patrol.eval.peers import PEER_TASKS, replay_frames
    from swarm_patrol.integrations.rllib_peer import algorithm_config

    replay = algorithm_config("dqn", PEER_TASKS["n4"], 0, None).replay_buffer_config
    assert replay["type"] == "MultiAgentEpisodeReplayBuffer"
    assert replay["capacity"] == min(50_000, replay_frames(PEER_TASKS["n4"]))
    tiny = algorithm_config("dqn", {"n_drones": 1, "obs_size": 8}, 0, None)
    assert tiny.replay_buffer_config["capacity"] == 50_000  # RLlib's default where it fits


def test_an_rllib_dqn_peer_of_four_drones_learns_past_a_full_replay(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Four drones share one module and the replay holds 16 env steps: the first iteration
    (64 env steps) must evict from it and train on (RLlib's prioritized multi-agent buffer
    stops there with an IndexError)."""
    require("ray.rllib")
    from swarm_patrol.eval.peers import read_progress
    from swarm_patrol.integrations import rllib_peer

    monkeypatch.setattr(rllib_peer, "replay_frames", lambda task, budget=None: 16)
    task = {"n_drones": 4, "mode": "dynamic", "max_cycles": 16, "obs_size": 10}
    folders = rllib_peer.train_for_minutes(task, "dqn", [0.001], tmp_path, frames_per_batch=64)
    assert [f.name for f in folders] == ["m0.001"]
    assert read_progress(tmp_path)[0]["frames"] >= 64


@pytest.mark.parametrize("algorithm", ["ppo", "dqn"])
def test_an_rllib_peer_keeps_a_checkpoint_at_each_mark(
    algorithm: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The peers' trainer (swarm_patrol.integrations.rllib_peer): one snapshot per mark,
    taken at the first iteration end after it, each loadable by the suites; the run's
    folder may be relative, as python -m evaluation.peers gives it."""
    require("ray.rllib")
    from swarm_patrol.env import SwarmPatrolEnv
    from swarm_patrol.eval.peers import read_progress
    from swarm_patrol.eval.policies import make_policy
    from swarm_patrol.integrations.rllib import RLlibPolicy
    from swarm_patrol.integrations.rllib_peer import train_for_minutes

    task = {"n_drones": 2, "mode": "dynamic", "max_cycles": 16, "observe_others": True}
    monkeypatch.chdir(tmp_path)
    run = Path("runs") / algorithm
    folders = train_for_minutes(task, algorithm, [0.001, 0.002], run, frames_per_batch=64)
    assert [f.name for f in folders] == ["m0.001", "m0.002"]
    rows = read_progress(run)
    assert [r["minutes_mark"] for r in rows] == [0.001, 0.002]
    assert all(r["minutes"] >= r["minutes_mark"] for r in rows)
    env = SwarmPatrolEnv(**task)
    policy = make_policy(str(run / "snapshots" / "m0.002"), env, 0, 2)  # relative, too
    assert isinstance(policy, RLlibPolicy)
    observations, _ = env.reset(seed=0)
    actions = policy(observations)
    assert set(actions) == set(env.agents) and all(0 <= a < 12 for a in actions.values())
    with pytest.raises(ValueError, match="choose from"):
        train_for_minutes(task, "a2c", [1.0], tmp_path / "bad")
