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
