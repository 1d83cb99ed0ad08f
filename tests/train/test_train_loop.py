"""The training loop in process (swarm_patrol.train): determinism, resume, the time limit,
validation's maps, and the configs with their errors."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_runs import copy_run, resumed, rows, tiny

from swarm_patrol import seeds
from swarm_patrol.agents import CheckpointError, load_checkpoint
from swarm_patrol.agents.learner import MultiDroneDDQN
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.train import (
    METRIC_FIELDS,
    TrainConfig,
    Validator,
    from_flags,
    train,
    validation_map_seeds,
)
from training.train import main


def test_same_seed_gives_byte_identical_metrics_and_another_seed_differs(tmp_path: Path) -> None:
    a = train(tiny(tmp_path, "a", seed=3, total_steps=200))
    b = train(tiny(tmp_path, "b", seed=3, total_steps=200))
    c = train(tiny(tmp_path, "c", seed=4, total_steps=200))
    text = (a / "metrics.csv").read_bytes()
    assert text == (b / "metrics.csv").read_bytes()
    assert text != (c / "metrics.csv").read_bytes()
    table = rows(a / "metrics.csv")
    assert list(table[0]) == list(METRIC_FIELDS)
    assert [int(r["env_steps"]) for r in table] == [0, 100, 200]
    assert float(table[-1]["updates"]) > 0 and table[-1]["loss"] != ""
    # Validation at 0 and after every round here; its fraction of the optimum is sane.
    assert all(0.0 < float(r["val_ctor_frac"]) <= 1.0 + 1e-9 for r in table)
    # train() leaves torch's global settings as it found them.
    assert not torch.are_deterministic_algorithms_enabled()


def test_resume_with_saved_replay_is_bit_identical_to_an_uninterrupted_run(
    tmp_path: Path,
) -> None:
    whole = train(tiny(tmp_path, "whole", seed=5, total_steps=400, save_replay=True))
    part = train(tiny(tmp_path, "part", seed=5, total_steps=200, save_replay=True))
    train(resumed(part, total_steps=400))
    assert (part / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()


def test_env_thread_keeps_fractions_of_the_round(tmp_path: Path) -> None:
    """The copies step in a second thread while the updates run: the shares of the round
    the speed log reports are fractions."""
    run = train(tiny(tmp_path, "speed", seed=6, total_steps=200))
    for row in rows(run / "speed.csv")[1:]:
        for key in ("update_fraction", "env_fraction", "wait_fraction"):
            assert 0.0 <= float(row[key]) <= 1.0, (key, row)


def test_time_limit_stops_after_one_round_and_resume_goes_on(
    small_run: Path, tmp_path: Path
) -> None:
    run = copy_run(small_run, tmp_path)
    train(resumed(run, total_steps=400, time_limit=1e-6))
    assert [int(r["env_steps"]) for r in rows(run / "metrics.csv")] == [0, 100, 200]
    assert rows(run / "metrics.csv")[-1]["val_ctor_frac"] != ""  # validated on stopping
    train(resumed(run, total_steps=300))
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["extra"]["run"]["resumes"] == 2


def test_corrupt_latest_checkpoint_gives_a_clear_error(
    small_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = copy_run(small_run, tmp_path)
    latest = run / "checkpoints" / "latest.pt"
    latest.write_bytes(latest.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="corrupt"):
        train(resumed(run, total_steps=200))
    assert main(["--resume", str(run), "--total-steps", "200"]) == 2
    assert "corrupt" in capsys.readouterr().err
    latest.unlink()
    assert main(["--resume", str(run)]) == 2
    assert "latest.pt" in capsys.readouterr().err


def test_resume_refuses_to_change_the_run(
    small_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = small_run
    assert main(["--resume", str(run), "--gamma", "0.5"]) == 2
    assert "--gamma" in capsys.readouterr().err
    assert main(["--resume", str(tmp_path / "missing")]) == 2
    assert "config.json" in capsys.readouterr().err
    # A second run into the same folder without --resume is refused too.
    with pytest.raises(FileExistsError, match="--resume"):
        train(tiny(run.parent, run.name, total_steps=100))


def test_a_checkpoint_recorded_before_observe_base_still_resumes() -> None:
    """The env record of an older checkpoint lacks observe_base: it had the default."""
    from swarm_patrol.agents import CheckpointError
    from swarm_patrol.train.checkpoints import check_recorded

    config = TrainConfig(mode="dynamic")
    env = config.make_env_config()
    old = {k: v for k, v in env.to_dict().items() if k != "observe_base"}
    checkpoint = {"env_config": old, "learner": {"config": config.ddqn.to_dict()}}
    check_recorded(checkpoint, Path("x.pt"), env, config.ddqn)
    with pytest.raises(CheckpointError, match="observe_base"):
        check_recorded(checkpoint, Path("x.pt"), env.replace(observe_base=True), config.ddqn)


def test_config_validation_and_json_round_trip() -> None:
    with pytest.raises(ValueError, match=r"TrainConfig\.num_envs"):
        TrainConfig(num_envs=0)
    with pytest.raises(ValueError, match="burn_in"):
        from_flags(mode="dynamic", eval_steps=50, eval_burn_in=50)
    config = from_flags(map_file=Path("m.npy"), total_steps=10, grad_clip=None, eval_every=7)
    assert config.ddqn.grad_clip is None and config.eval.every == 7
    assert TrainConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert config.ddqn.actions_per_epoch == 8 and config.ddqn.loss == "huber"
    gaps = from_flags(advantage_alpha=0.9, best_reward=True, teacher="optimum")
    assert gaps.ddqn.advantage_alpha == 0.9 and gaps.teacher.kind == "optimum"
    assert TrainConfig.from_dict(json.loads(json.dumps(gaps.to_dict()))) == gaps
    with pytest.raises(ValueError, match="advantage_alpha must be < 1"):
        from_flags(advantage_alpha=1.0)
    # Each sub-config names its own bad field; unknown fields are refused by name.
    with pytest.raises(ValueError, match=r"EvalConfig\.every"):
        from_flags(eval_every=0)
    with pytest.raises(ValueError, match=r"RunConfig\.threads"):
        from_flags(threads=0)
    with pytest.raises(ValueError, match=r"TrainConfig has no options \['n_step'\]"):
        from_flags(n_step=3)
    with pytest.raises(ValueError, match=r"EvalConfig has no fields \['every_n'\]"):
        TrainConfig.from_dict({"eval": {"every_n": 3}})
    with pytest.raises(ValueError, match=r"DDQNConfig has no fields \['target'\]"):
        TrainConfig.from_dict({"ddqn": {"target": "double"}})


def test_validation_maps_never_overlap_training_maps() -> None:
    chosen = validation_map_seeds(1000)
    assert chosen[0] == seeds.VALIDATION.start and all(s not in seeds.TRAIN for s in chosen)
    drawn = seeds.training_map_seeds(np.random.default_rng(0), 10_000)
    assert set(drawn.tolist()).isdisjoint(chosen)


def test_validation_flies_the_training_families_in_turn(tmp_path: Path) -> None:
    """Map i of validation is validation seed i in family i mod F of the training env, and
    validation.json records them; a blob-only env validates on the blob maps it always did."""
    families = ("roads", "points", "blobs")
    (tmp_path / "env.json").write_text(json.dumps({"map_family": list(families)}))
    config = TrainConfig.from_dict(
        {"env_config": str(tmp_path / "env.json"), "eval": {"maps": 5, "starts": 1}}
    )
    validator = Validator(config, config.make_env_config(), None)
    expected = ["roads", "points", "blobs", "roads", "points"]
    assert validator.describe()["map_families"] == expected
    for seed, family, relevance in zip(validator.map_seeds, expected, validator.maps, strict=True):
        assert np.array_equal(relevance, random_relevance_map((100, 100), seed, family=family))
    plain = TrainConfig.from_dict({"eval": {"maps": 2, "starts": 1}})
    blobs = Validator(plain, plain.make_env_config(), None)
    assert blobs.describe()["map_families"] == ["blobs", "blobs"]
    assert np.array_equal(blobs.maps[1], random_relevance_map((100, 100), seeds.VALIDATION[1]))


def test_validation_can_fly_another_number_of_drones_with_shared_weights(
    tmp_path: Path,
) -> None:
    # A 4-drone shared network validated on one drone scores what a one-drone learner with
    # the same weights scores on the one-drone validation runs.
    config = tiny(
        tmp_path,
        "four",
        n_drones=4,
        mode="dynamic",
        total_steps=100,
        eval_steps=30,
        eval_burn_in=10,
        eval_drones=1,
    )
    run = train(config)
    assert json.loads((run / "validation.json").read_text())["drones"] == 1
    last = float(rows(run / "metrics.csv")[-1]["val_coverage"])
    every_drone = dataclasses.replace(config.eval, drones=None)
    one = dataclasses.replace(config, n_drones=1, eval=every_drone)
    env_config = one.make_env_config()
    learner = MultiDroneDDQN(1, env_config.n_channels, one.ddqn, seed=0)
    learner.init_weights(load_checkpoint(run / "checkpoints" / "latest.pt")["learner"])
    assert Validator(one, env_config, None)(learner)["val_coverage"] == pytest.approx(
        last, rel=1e-6
    )
    # Flown with all four drones, the same network scores otherwise (fewer cells unseen).
    four = Validator(dataclasses.replace(config, eval=every_drone), config.make_env_config(), None)
    assert four(learner)["val_coverage"] < last - 1e-3
    with pytest.raises(ValueError, match="drones=1 differs"):
        from_flags(n_drones=2, weights="independent", eval_drones=1)
    with pytest.raises(ValueError, match=r"EvalConfig\.drones"):
        from_flags(eval_drones=0)
