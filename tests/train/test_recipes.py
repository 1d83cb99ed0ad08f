"""Recipes (swarm_patrol.train.recipes, training/recipes/*.json) and the command line."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_patrol.core.families import HELD_OUT_FAMILIES
from swarm_patrol.train import read_recipe, recipe_names, train_command
from swarm_patrol.train.config import TrainConfig
from training.train import main, parse

ROOT = Path(__file__).resolve().parents[2]


def _recorded(model: str) -> dict:
    """The training config a shipped model's run recorded (its config.json)."""
    return json.loads((ROOT / "models" / model / "config.json").read_text())["train"]


def test_every_named_recipe_loads_and_records_its_name() -> None:
    assert recipe_names() == [
        "paper", "patrol", "patrol_families", "patrol_pqn", "patrol_zones", "static",
        "static_families", "static_pqn", "static_quick", "swarm", "swarm_battery",
        "swarm_families", "swarm_pqn", "swarm_zones",
    ]  # fmt: skip
    for name in recipe_names():
        config = read_recipe(name)
        assert config.run.recipe == name
        assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


@pytest.mark.parametrize(
    ("recipe", "flags", "model"),
    [
        ("static_families", [], "static_n1"),
        ("patrol_families", [], "dynamic_n1"),
        ("swarm_families", [], "dynamic_n4_shared"),
        ("swarm_families", ["--weights", "independent"], "dynamic_n4_independent"),
        (
            "patrol_zones",
            ["--total-steps", "1769472", "--lr-decay-steps", "1769472", "--time-limit", "None"],
            "zones_n1",
        ),
        ("swarm_zones", [], "zones_n4"),
    ],
)
def test_a_recipe_is_how_its_shipped_model_was_trained(
    recipe: str, flags: list[str], model: str
) -> None:
    """The recipe (and the flags its model's README gives) with the model's seed gives the
    model's recorded config, up to where it was written and the recipe's own name."""
    recorded = TrainConfig.from_dict(_recorded(model))
    config = parse(["--recipe", recipe, *flags, "--seed", str(recorded.seed)])
    same_place = {
        "out": recorded.run.out, "run_name": recorded.run.run_name, "recipe": recorded.run.recipe,
        "progress": recorded.run.progress,
    }  # fmt: skip
    config = dataclasses.replace(config, run=dataclasses.replace(config.run, **same_place))
    assert config == recorded


def test_the_paper_recipe_is_the_papers_learner() -> None:
    config = read_recipe("paper")
    assert config.ddqn.network == "paper" and config.ddqn.loss == "mse"
    assert (config.ddqn.batch_size, config.ddqn.actions_per_epoch) == (32, 20)
    assert config.reward_scale == 1.0 and config.n_drones == 1 and config.mode == "static"


def test_flags_override_a_recipe_and_the_command_says_so() -> None:
    config = parse(
        ["--recipe", "static", "--gamma", "0.9", "--no-action-mask", "--eval-every", "7"]
    )
    assert config.ddqn.gamma == 0.9 and not config.action_mask and config.eval.every == 7
    assert config.teacher.kind == "optimum"  # the rest is the recipe's
    command = train_command(config)
    assert command.startswith("python -m training.train --recipe static ")
    assert "--gamma 0.9" in command and "--no-action-mask" in command
    assert "--eval-every 7" in command and "--teacher" not in command
    assert parse(command.split()[3:]) == config


def test_bad_recipes_are_refused_by_name(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["--recipe", "nope"]) == 2
    assert "no such recipe" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"config": {"ddqn": {"gama": 0.9}}}))
    with pytest.raises(ValueError, match=r"bad\.json.*gama"):
        read_recipe(str(bad))
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not readable JSON"):
        read_recipe(str(bad))
    bad.write_text(json.dumps({"config": {}, "notes": 1}))
    with pytest.raises(ValueError, match="unknown keys"):
        read_recipe(str(bad))


@pytest.mark.parametrize(
    "script",
    ["train", "export", "ensemble", "plot", "select_top", "values", "train_rllib"],
)
def test_every_training_entry_point_runs_by_module_and_by_path(script: str) -> None:
    for command in (["-m", f"training.{script}"], [f"training/{script}.py"]):
        result = subprocess.run(
            [sys.executable, *command, "--help"], cwd=ROOT, capture_output=True, text=True,
            timeout=120,
        )  # fmt: skip
        assert result.returncode == 0, (command, result.stderr[-2000:])
        assert "usage" in result.stdout.lower()


@pytest.mark.parametrize("name", recipe_names())
def test_no_recipe_trains_on_a_held_out_family(name: str) -> None:
    """The leave-family-out protocol: training (and its validation, which flies the
    training env's families) never sees a held-out family."""
    families = read_recipe(name).make_env_config().map_families
    assert not set(families) & set(HELD_OUT_FAMILIES), (name, families)
