"""Training runs with ``algo="pqn"``: options, determinism, resume, the policy it writes,
and the time-to-level benchmark that compares learners (evaluation.time_to_level)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from evaluation import time_to_level
from swarm_patrol.agents import load_checkpoint, load_policy
from swarm_patrol.train import from_flags, read_recipe, train
from swarm_patrol.train.curves import time_to_levels

TINY = {
    "algo": "pqn", "num_envs": 4, "episode_length": 20, "rollout_steps": 5, "batch_size": 16,
    "network": "cpu_ln", "eval_maps": 1, "eval_starts": 2, "eval_steps": 20,
    "eval_every": 80, "checkpoint_every": 80, "eval_greedy": False, "progress": False,
    "threads": 1,
}  # fmt: skip


def tiny(tmp_path: Path, name: str, **changes: object):
    return from_flags(**{**TINY, "out": tmp_path, "run_name": name, **changes})


def test_same_seed_same_run_and_a_resumed_run_is_bit_identical(tmp_path: Path) -> None:
    """PQN keeps no replay, so a resumed run needs no saved memory to be exact."""
    whole = train(tiny(tmp_path, "whole", seed=4, total_steps=320))
    again = train(tiny(tmp_path, "again", seed=4, total_steps=320))
    part = train(tiny(tmp_path, "part", seed=4, total_steps=160))
    train(from_flags(resume=part, progress=False, total_steps=320))
    expected = (whole / "metrics.csv").read_bytes()
    assert (again / "metrics.csv").read_bytes() == expected
    assert (part / "metrics.csv").read_bytes() == expected
    # 4 rounds of 4 rollouts of 4 copies x 5 steps, each 2 epochs of 2 batches (16 + 4).
    rows = (whole / "metrics.csv").read_text().splitlines()
    assert rows[1].split(",")[2] == "0" and rows[-1].split(",")[2] == str(4 * 4 * 2 * 2)


def test_a_pqn_run_writes_a_policy_the_suites_load(tmp_path: Path) -> None:
    run = train(tiny(tmp_path, "policy", seed=1, total_steps=80))
    data = load_checkpoint(run / "checkpoints" / "best.pt")
    assert data["learner"]["algo"] == "pqn" and data["learner"]["config"]["network"] == "cpu_ln"
    policy = load_policy(run / "checkpoints" / "best.pt")
    assert policy.weights == "shared" and policy.n_drones == 1
    config = json.loads((run / "config.json").read_text())["train"]
    assert config["algo"] == "pqn" and config["pqn"]["rollout_steps"] == 5


def test_a_ddqn_run_cannot_resume_as_pqn(tmp_path: Path) -> None:
    changes = {k: v for k, v in TINY.items() if k not in ("algo", "rollout_steps", "network")}
    ddqn = train(from_flags(**changes, out=tmp_path, run_name="ddqn", total_steps=80,
                            learning_starts=20, replay_capacity=200))  # fmt: skip
    config = json.loads((ddqn / "config.json").read_text())
    assert config["train"]["algo"] == "ddqn"
    config["train"] |= {"algo": "pqn", "pqn": {**config["train"]["pqn"], "rollout_steps": 5}}
    (ddqn / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="'ddqn' learner, this learner is 'pqn'"):
        train(from_flags(resume=ddqn, progress=False, total_steps=160))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"rollout_steps": 7}, r"rollout_steps \(7\) must divide episode_length \(20\)"),
        ({"algo": "ppo"}, "algo must be one of"),
    ],
)
def test_bad_pqn_options_are_named(tmp_path: Path, changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        tiny(tmp_path, "bad", **changes)


def test_time_to_level_stops_a_run_at_its_levels_and_tables_it(tmp_path: Path) -> None:
    recipe = tmp_path / "tiny_pqn.json"
    config = {k: v for k, v in tiny(tmp_path, "x").to_dict().items() if k not in ("run",)}
    config["total_steps"] = 4000
    recipe.write_text(json.dumps({"summary": "tiny", "config": config}))
    args = time_to_level.Args(
        recipes=[str(recipe)], minutes=5.0, static_levels=[0.0], out=tmp_path / "ttl"
    )
    (row,) = time_to_level.main(args)
    # Level 0 is reached by the first validation (step 0): the run stops after one round.
    assert row["steps_to_0"] == 0 and row["min_to_0"] == 0.0
    run = tmp_path / "ttl" / "tiny_pqn"
    assert time_to_levels(run, [0.0, 2.0]) == {0.0: (0.0, 0), 2.0: None}
    lines = (tmp_path / "ttl" / "time_to_level.csv").read_text().splitlines()
    assert lines[0].startswith("recipe,algo,task,weights,budget_min,env_steps_per_s")
    assert lines[1].startswith("tiny_pqn,pqn,static,shared,5.0,") and len(lines) == 2
    table = time_to_level.table([row | {"min_to_0.9": None}])
    assert "| 0 | 0.9 |" in table and "> 5" in table


def test_time_to_level_runs_recipes_side_by_side_each_with_its_budget(tmp_path: Path) -> None:
    recipe = tmp_path / "tiny_pqn.json"
    config = {k: v for k, v in tiny(tmp_path, "x").to_dict().items() if k not in ("run",)}
    config |= {"total_steps": 80, "n_drones": 2}
    recipe.write_text(json.dumps({"summary": "tiny", "config": config}))
    args = time_to_level.Args(
        recipes=[str(recipe), f"{recipe}:0.5"], static_levels=[2.0], parallel=2, threads=1,
        weights="independent", out=tmp_path / "ttl",
    )  # fmt: skip
    rows = time_to_level.main(args)
    assert [r["budget_min"] for r in rows] == [12.0, 0.5]
    assert [r["weights"] for r in rows] == ["independent", "independent"]
    assert all(r["min_to_2"] is None and r["steps_to_2"] is None for r in rows)
    assert "> 0.5" in time_to_level.table(
        rows
    ) and "tiny_pqn, independent |" in time_to_level.table(rows)


def test_each_task_is_measured_at_its_own_levels() -> None:
    args = time_to_level.Args()
    levels = {
        name: time_to_level.levels_of(read_recipe(name), args) for name in time_to_level.RECIPES
    }
    assert levels["static"] == levels["static_pqn"] == levels["paper"] == [0.85, 0.90, 0.92]
    # Patrol recipes train four drones but validate one, so they meet one drone's levels.
    assert levels["patrol"] == levels["patrol_pqn"] == [0.72, 0.70]
    assert levels["swarm"] == levels["swarm_pqn"] == [0.3622, 0.3543]


@pytest.mark.parametrize("spec", ["static:soon", "static:0", "static:-1"])
def test_a_bad_budget_is_named(spec: str) -> None:
    with pytest.raises(ValueError, match="budget"):
        time_to_level.split_budget(spec, 12.0)
