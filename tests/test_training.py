"""The training entry point: determinism, outputs, resume, errors (swarm_patrol.train).

Runs are tiny (a few hundred environment steps, a handful of validation runs) so the
file stays well under a minute and a half on two cores; the end-to-end tests run
``python -m training.train`` in a subprocess, as a user would.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from swarm_patrol import seeds
from swarm_patrol.agents import CheckpointError, load_checkpoint, load_policy
from swarm_patrol.agents.learner import MultiDroneDDQN
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.env import parallel_env
from swarm_patrol.train import (
    METRIC_FIELDS,
    TrainConfig,
    Validator,
    from_flags,
    train,
    validation_map_seeds,
)
from training.train import main

ROOT = Path(__file__).resolve().parents[1]

#: A tiny run: 4 copies x 25 steps = 100 environment steps per round.
TINY = {
    "num_envs": 4,
    "episode_length": 25,
    "batch_size": 16,
    "learning_starts": 50,
    "replay_capacity": 1_000,
    "eps_decay": 200.0,
    "eval_maps": 1,
    "eval_starts": 2,
    "eval_steps": 20,
    "eval_every": 100,
    "checkpoint_every": 100,
    "eval_greedy": False,
    "progress": False,
    # One torch thread: on a shared 2-core machine two threads can be 30x slower.
    "threads": 1,
}
TINY_ARGS = [
    f"--{k.replace('_', '-')}={v}" for k, v in TINY.items() if k not in ("eval_greedy", "progress")
]
TINY_ARGS += ["--no-eval-greedy", "--no-progress"]


def tiny(tmp_path: Path, name: str, **changes: object) -> TrainConfig:
    return from_flags(**{**TINY, "out": tmp_path, "run_name": name, **changes})


def resumed(run: Path, **changes: object) -> TrainConfig:
    return from_flags(resume=run, progress=False, **changes)


def rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [sys.executable, "-m", "training.train", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One CLI run of 200 steps (two rounds); tests copy it before changing it."""
    out = tmp_path_factory.mktemp("cli")
    result = run_cli("--total-steps", "200", "--out", str(out), "--run-name", "cli", *TINY_ARGS)
    assert result.returncode == 0, result.stderr
    return out / "cli"


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One in-process run of 100 steps; tests copy it before changing it."""
    return train(tiny(tmp_path_factory.mktemp("small"), "small", total_steps=100))


def copy_run(run: Path, tmp_path: Path) -> Path:
    return Path(shutil.copytree(run, tmp_path / run.name))


# Determinism --------------------------------------------------------------------------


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


# The command line, end to end ---------------------------------------------------------


def test_cli_writes_every_output_and_best_checkpoint_drives_parallel_env(cli_run: Path) -> None:
    run = cli_run
    for name in ("config.json", "metrics.csv", "speed.csv", "validation.json"):
        assert (run / name).is_file(), name
    assert (run / "checkpoints" / "latest.pt").is_file()
    assert (run / "checkpoints" / "best.pt").is_file()
    assert list(run.glob("events.out.tfevents.*"))
    config = json.loads((run / "config.json").read_text())
    assert config["train"]["total_steps"] == 200 and config["env"]["max_cycles"] == 25
    assert config["train"]["ddqn"]["batch_size"] == 16 and config["run_name"] == "cli"
    speed = rows(run / "speed.csv")
    assert float(speed[-1]["env_steps_per_s"]) > 0 and float(speed[-1]["updates_per_s"]) > 0
    validation = json.loads((run / "validation.json").read_text())
    assert validation["map_seeds"] == [seeds.VALIDATION.start]

    policy = load_policy(run / "checkpoints" / "best.pt")
    env = parallel_env(max_cycles=10)
    obs, infos = env.reset(seed=0, options={"map_seed": seeds.TEST.start})
    steps = 0
    while env.agents:
        actions = policy(obs, infos)
        assert set(actions) == {"drone_0"} and 0 <= actions["drone_0"] < 12
        obs, _, _, _, infos = env.step(actions)
        steps += 1
    assert steps == 10


def test_cli_resume_continues_counters_without_duplicate_rows(
    cli_run: Path, tmp_path: Path
) -> None:
    run = copy_run(cli_run, tmp_path)
    before = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert before["learner"]["counters"]["env_steps"] == 200
    # A row written after the checkpoint by a run that then crashed must not survive.
    with open(run / "metrics.csv", "a") as f:
        f.write("300" + "," * (len(METRIC_FIELDS) - 1) + "\n")

    second = run_cli("--resume", str(run), "--total-steps", "400", "--no-progress")
    assert second.returncode == 0, second.stderr
    after = load_checkpoint(run / "checkpoints" / "latest.pt")
    assert after["learner"]["counters"]["env_steps"] == 400
    assert after["learner"]["counters"]["n_updates"] > before["learner"]["counters"]["n_updates"]
    assert after["extra"]["run"]["episodes"] == 16 and after["extra"]["run"]["resumes"] == 1
    steps = [int(r["env_steps"]) for r in rows(run / "metrics.csv")]
    assert steps == [0, 100, 200, 300, 400]
    assert [int(r["env_steps"]) for r in rows(run / "speed.csv")] == steps
    # The replay was not saved: it refilled, updates waited for learning_starts steps.
    table = rows(run / "metrics.csv")
    assert int(table[3]["updates"]) - int(table[2]["updates"]) < 100 // 8
    config = json.loads((run / "config.json").read_text())
    assert config["train"]["total_steps"] == 200  # the file records the original run


# Errors -------------------------------------------------------------------------------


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


def test_help_lists_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for flag in (
        "--n-drones",
        "--weights",
        "--mode",
        "--network",
        "--map-file",
        "--total-steps",
        "--seed",
        "--device",
        "--out",
        "--resume",
        "--run-name",
    ):
        assert flag in text, flag


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--n-drones", "0"], "n_drones"),
        (["--weights", "both"], "weights"),
        (["--mode", "patrol"], "mode"),
        (["--gamma", "1.5"], "gamma"),
        (["--device", "tpu"], "device"),
    ],
)
def test_bad_options_give_clear_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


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


def test_select_top_shares_its_maps_out_among_a_runs_families(tmp_path: Path) -> None:
    """A run on roads and points is selected on --maps 2 = one validation map of each (the
    patrol suite's figure over them), not on blob maps."""
    from evaluation import patrol
    from training.select_top import main as select_main

    (tmp_path / "env.json").write_text(
        json.dumps({"mode": "dynamic", "map_family": ["roads", "points"]})
    )
    env = str(tmp_path / "env.json")
    run = train(
        tiny(tmp_path, "fam", mode="dynamic", env_config=env, eval_burn_in=5, total_steps=100)
    )
    assert select_main([str(run), "--maps", "2"]) == 0
    row = next(r for r in rows(run / "selection.csv") if r["checkpoint"] == "best.pt")
    argv = ["--policy", str(run / "checkpoints" / "best.pt"), "--split", "validation"]
    argv += ["--maps", "1", "--families", "roads", "points", "--out"]
    patrol.main([*argv, str(tmp_path / "fam_suite")])
    summary = rows(tmp_path / "fam_suite" / "summary.csv")[0]  # the policy's row
    assert float(row["score"]) == pytest.approx(float(summary["mean_S"]), rel=1e-12)
    patrol.main([*argv[:6], "--out", str(tmp_path / "blob_suite")])
    blobs = rows(tmp_path / "blob_suite" / "summary.csv")[0]
    assert float(blobs["mean_S"]) != pytest.approx(float(row["score"]), rel=1e-6)


# Other tasks ----------------------------------------------------------------------------


def test_dynamic_swarm_with_independent_weights_on_a_map_file(tmp_path: Path) -> None:
    relevance = np.random.default_rng(0).random((40, 60))
    np.save(tmp_path / "map.npy", relevance)
    config = tiny(
        tmp_path,
        "swarm",
        n_drones=2,
        weights="independent",
        mode="dynamic",
        map_file=tmp_path / "map.npy",
        observe_others=True,
        total_steps=100,
        eval_steps=30,
        eval_burn_in=10,
    )
    run = train(config)
    table = rows(run / "metrics.csv")
    assert 0.0 < float(table[-1]["val_coverage"]) <= 1.0
    assert float(table[-1]["coverage_score"]) < 1.0
    saved = json.loads((run / "config.json").read_text())
    assert saved["env"]["map_shape"] == [40, 60] and saved["env"]["observe_others"]
    policy = load_policy(run / "checkpoints" / "best.pt")
    assert policy.n_drones == 2 and policy.weights == "independent"
    assert dataclasses.replace(config, total_steps=None).planned_steps == 200_000


def test_a_missing_map_file_fails_cleanly_and_leaves_no_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--map-file", str(tmp_path / "nope.npy"), "--out", str(tmp_path), "--run-name", "m"]
    assert main(argv) == 2
    assert "nope.npy" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


def test_time_limit_stops_after_one_round_and_resume_goes_on(
    small_run: Path, tmp_path: Path
) -> None:
    run = copy_run(small_run, tmp_path)
    train(resumed(run, total_steps=400, time_limit=1e-6))
    assert [int(r["env_steps"]) for r in rows(run / "metrics.csv")] == [0, 100, 200]
    assert rows(run / "metrics.csv")[-1]["val_ctor_frac"] != ""  # validated on stopping
    train(resumed(run, total_steps=300))
    assert load_checkpoint(run / "checkpoints" / "latest.pt")["extra"]["run"]["resumes"] == 2


def test_plot_writes_a_learning_curve(small_run: Path, tmp_path: Path) -> None:
    from training.plot import main as plot_main

    out = tmp_path / "curve.png"
    assert plot_main([str(small_run), str(small_run), "--labels", "a", "b", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_export_ships_a_small_policy_with_the_command_that_trained_it(
    small_run: Path, tmp_path: Path
) -> None:
    import shlex

    from swarm_patrol.train import train_command
    from training.export import main as export_main

    out = tmp_path / "models" / "tiny"
    assert export_main([str(small_run), "--out", str(out)]) == 0
    for name in ("policy.pt", "config.json", "metrics.csv", "README.md", "learning_curve.png"):
        assert (out / name).is_file(), name
    full = small_run / "checkpoints" / "best.pt"
    assert (out / "policy.pt").stat().st_size < 0.5 * full.stat().st_size
    # Same greedy actions as the full checkpoint, and the env config travels with it.
    shipped, original = load_policy(out / "policy.pt"), load_policy(full)
    assert shipped.env_config == original.env_config
    obs = {"drone_0": np.random.default_rng(0).random((2, 64, 64), dtype=np.float32)}
    assert np.array_equal(shipped.q_values(obs)["drone_0"], original.q_values(obs)["drone_0"])
    from swarm_patrol.agents import MultiDroneDDQN

    with pytest.raises(ValueError, match="only policy weights"):  # cannot resume from it
        MultiDroneDDQN.from_state_dict(load_checkpoint(out / "policy.pt")["learner"])
    # The recorded command parses back to the run's config (up to where it is written).
    command = train_command(
        TrainConfig.from_dict(json.loads((out / "config.json").read_text())["train"])
    )
    assert f"```\n{command}\n```" in (out / "README.md").read_text()
    from training.train import parse

    parsed = parse(shlex.split(command)[3:])
    saved = TrainConfig.from_dict(json.loads((small_run / "config.json").read_text())["train"])
    where = {"out": saved.run.out, "run_name": saved.run.run_name, "progress": False}
    assert dataclasses.replace(parsed, run=dataclasses.replace(parsed.run, **where)) == saved
    assert load_policy(out / "policy.pt").extra["train_command"] == command
    # A folder that is not a run is refused by name.
    assert export_main([str(tmp_path), "--out", str(tmp_path / "x")]) == 2


def latest_acts_on_its_env(run: Path, channels: int) -> np.ndarray:
    """The run's latest network, loaded as a policy, reads ``channels`` channels and picks
    a valid action on a fresh env built from its own saved config; drone 0's first
    observation."""
    policy = load_policy(run / "checkpoints" / "latest.pt")
    assert policy.in_channels == channels
    env = parallel_env(**{k: v for k, v in policy.env_config.items() if k != "max_cycles"})
    obs, infos = env.reset(seed=0)
    assert obs["drone_0"].shape == (channels, 64, 64)
    assert policy(obs, infos)["drone_0"] in range(12)
    return obs["drone_0"]


def test_camera_channels_train_end_to_end(tmp_path: Path) -> None:
    run = train(tiny(tmp_path, "cam", total_steps=200, observe_camera=True, save_replay=True))
    saved = json.loads((run / "config.json").read_text())
    assert saved["env"]["observe_camera"] is True
    latest_acts_on_its_env(run, 5)
    # One-step returns: every transition of the 2 rounds x 4 copies x 25 steps is stored.
    state = load_checkpoint(run / "checkpoints" / "latest.pt")["learner"]
    assert state["counters"]["env_steps"] == 200
    assert state["replays"][0]["size"] == 2 * 4 * 25


def test_best_reward_trains_end_to_end(tmp_path: Path) -> None:
    """best_reward: the env pays the improvement of the best CTOR so far and shows it as
    a last constant channel, kept as one value per plane in the replay; refused outside
    static mode; a loaded policy acts on the 6-channel observation."""
    with pytest.raises(ValueError, match="best_reward needs mode='static'"):
        TrainConfig(mode="dynamic", best_reward=True)
    config = tiny(tmp_path, "best", total_steps=200, observe_camera=True, best_reward=True)
    env_config = config.make_env_config()
    assert env_config.reward == "best" and env_config.observe_best is True
    assert env_config.constant_channels == (2, 3, 4, 5)
    run = train(config)
    saved = json.loads((run / "config.json").read_text())
    assert saved["env"]["reward"] == "best" and saved["env"]["observe_best"] is True
    rewards = [float(r["episode_return"]) for r in rows(run / "metrics.csv") if r["episode_return"]]
    assert rewards and min(rewards) >= 0.0  # the best so far never falls
    latest_acts_on_its_env(run, 6)


def test_base_map_channel_trains_end_to_end_stored_dense(tmp_path: Path) -> None:
    """observe_base: the channel goes into the env, the saved config and the replay as a
    dense (float16) plane, not bits; a loaded policy acts on the 6-channel observation."""
    config = tiny(
        tmp_path, "base", total_steps=200, mode="dynamic", eval_burn_in=10,
        observe_base=True, observe_camera=True,
    )  # fmt: skip
    env = config.make_env_config()
    assert env.binary_channels == (1,) and env.constant_channels == (3, 4, 5)
    run = train(config)
    saved = json.loads((run / "config.json").read_text())
    assert saved["env"]["observe_base"] is True and saved["train"]["observe_base"] is True
    obs = latest_acts_on_its_env(run, 6)
    np.testing.assert_array_equal(obs[2], obs[0])  # S = 1 at reset
    assert 0.0 < obs[2].max() <= 1.0
    # Without the option the footprints are still the bits, channels 1 (and 2).
    others = TrainConfig(observe_camera=True, observe_others=True).make_env_config()
    assert others.binary_channels == (1, 2)
    assert others.constant_channels == (3, 4, 5)
    # training.select_top scores a dynamic run with the patrol suite (mean S, one drone).
    from training.select_top import main as select_main

    assert select_main([str(run), "--maps", "1"]) == 0
    (row,) = rows(run / "selection.csv")
    assert row["checkpoint"] == "best.pt" and 0.0 < float(row["score"]) <= 1.0


def test_keep_top_keeps_the_best_validated_networks_and_select_ranks_them(
    tmp_path: Path,
) -> None:
    """keep_top=2 over five validations: checkpoints/top holds the two best scores'
    networks (policy-only, loadable), the run state lists them, a resume that redoes
    later validations drops files written after its checkpoint, and training.select_top
    scores best.pt and both on validation maps and writes selection.csv."""
    from swarm_patrol.train import export_run
    from training.select_top import main as select_main

    config = tiny(tmp_path, "top", total_steps=400, keep_top=2)
    run = train(config)
    validated = [r for r in rows(run / "metrics.csv") if r["val_ctor_frac"]]
    assert len(validated) == 5  # steps 0, 100, 200, 300, 400
    scores = sorted(
        ((float(r["val_ctor_frac"]), int(r["env_steps"])) for r in validated),
        key=lambda e: (-e[0], e[1]),
    )
    expected = [f"step_{step:09d}.pt" for _, step in scores[:2]]
    assert sorted(p.name for p in (run / "checkpoints" / "top").iterdir()) == sorted(expected)
    state = load_checkpoint(run / "checkpoints" / "latest.pt")["extra"]["run"]
    assert [int(s) for _, s in state["top"]] == [step for _, step in scores[:2]]
    policy = load_policy(run / "checkpoints" / "top" / expected[0])
    assert policy.in_channels == 2
    # Exported, a kept network reports its own step and score, not the run's best.
    second_score, second_step = scores[1]
    # The shipped files agree on where the run was, as its config.json says (moved runs
    # have it edited before export).
    original = (run / "config.json").read_text()
    recorded = json.loads(original)
    recorded["train"]["run"]["out"] = "runs/moved"
    (run / "config.json").write_text(json.dumps(recorded))
    shipped = export_run(run, tmp_path / "second", f"top/{expected[1]}")
    (run / "config.json").write_text(original)
    train_config = load_checkpoint(shipped / "policy.pt")["extra"]["train_config"]
    assert train_config["run"]["out"] == "runs/moved"
    readme = (shipped / "README.md").read_text()
    assert f"`top/{expected[1]}` at step {second_step:,}, validation best CTOR" in readme
    assert f"{second_score:.4f} (1 validation maps" in readme
    # An orphan (a file from after the resumed checkpoint) is removed on resume.
    orphan = run / "checkpoints" / "top" / "step_000000999.pt"
    orphan.write_bytes(b"")
    train(resumed(run, total_steps=500))
    assert not orphan.exists()
    assert len(list((run / "checkpoints" / "top").iterdir())) == 2
    assert select_main([str(run), "--maps", "1", "--runs", "2"]) == 0
    ranked = rows(run / "selection.csv")
    # best.pt is the best of the kept ones here, so it is not flown twice.
    assert {r["checkpoint"] for r in ranked} == {
        f"top/{p.name}" for p in (run / "checkpoints" / "top").iterdir()
    }
    values = [float(r["score"]) for r in ranked]
    assert values == sorted(values, reverse=True) and all(0 < v <= 1.01 for v in values)
    # --average 2: one more candidate, the mean of the weights of the two best.
    assert select_main([str(run), "--maps", "1", "--runs", "2", "--average", "2"]) == 0
    again = rows(run / "selection.csv")
    assert {r["checkpoint"] for r in again} == {r["checkpoint"] for r in ranked} | {"avg_best2.pt"}
    averaged = load_checkpoint(run / "checkpoints" / "avg_best2.pt")["extra"]["averaged_from"]
    best_two = [r["checkpoint"] for r in ranked[:2]]
    assert [Path(r["file"]).relative_to(run / "checkpoints").as_posix() for r in averaged] == (
        best_two
    )
    readme = (export_run(run, tmp_path / "avg", "avg_best2.pt") / "README.md").read_text()
    assert "`avg_best2.pt`, the mean of the weights of the networks of steps" in readme
    assert select_main([str(run), "--maps", "1", "--average", "3"]) == 2  # only 2 to average
    # training.ensemble: the two kept networks as one policy; it exports and is scored
    # by the static suite like any other.
    from swarm_patrol.eval.args import StaticArgs
    from swarm_patrol.eval.static import run_static
    from training.ensemble import main as ensemble_main

    tops = [str(run / "checkpoints" / r["checkpoint"]) for r in ranked[:2]]
    ensemble = run / "checkpoints" / "ensemble.pt"
    assert ensemble_main([*tops, "--out", str(ensemble)]) == 0
    assert load_policy(ensemble).members == 2
    assert ensemble_main([*tops, "--out", str(ensemble)]) == 2  # exists: not replaced
    assert ensemble_main([*tops, "--out", str(ensemble), "--overwrite"]) == 0
    assert ensemble_main([tops[0], "--out", str(tmp_path / "one.pt")]) == 2  # one source
    assert ensemble_main([tops[0], str(ensemble), "--out", str(tmp_path / "x.pt")]) == 2
    assert ensemble_main([*tops, "--out", tops[0]]) == 2  # would overwrite a member
    assert not (tmp_path / "one.pt").exists() and not (tmp_path / "x.pt").exists()
    readme = (export_run(run, tmp_path / "ens", "ensemble.pt") / "README.md").read_text()
    assert "`ensemble.pt`, an ensemble of 2 networks acting on the mean of" in readme
    assert load_policy(tmp_path / "ens" / "policy.pt").members == 2
    out = run_static(
        StaticArgs(
            policy=str(ensemble), maps=1, runs=2, steps=10, optimum_k=(8,), out=tmp_path / "s"
        )
    )
    assert (out / "summary.csv").is_file()
    # --best 1: only the kept network the run's own validation ranked first (= best.pt).
    (_, first), _ = load_checkpoint(run / "checkpoints" / "latest.pt")["extra"]["run"]["top"]
    assert select_main([str(run), "--maps", "1", "--runs", "2", "--best", "1"]) == 0
    chosen = [r["checkpoint"] for r in rows(run / "selection.csv")]
    assert chosen == [f"top/step_{int(first):09d}.pt"]
    assert select_main([str(run), "--best", "0"]) == 2
    assert select_main([str(tmp_path / "nothing")]) == 2
    with pytest.raises(ValueError, match="keep_top"):
        from_flags(keep_top=-1)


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


def test_the_optimum_teacher_leads_the_behaviour_and_resumes_exactly(tmp_path: Path) -> None:
    options = {"teacher": "optimum", "teacher_prob": 0.5, "save_replay": True, "seed": 8}
    whole = train(tiny(tmp_path, "whole", total_steps=200, **options))
    part = train(tiny(tmp_path, "part", total_steps=100, **options))
    train(resumed(part, total_steps=200))
    # The teacher's generator is saved with the run: the resumed run is the same run.
    assert (part / "metrics.csv").read_bytes() == (whole / "metrics.csv").read_bytes()
    saved = json.loads((whole / "config.json").read_text())["train"]
    assert saved["teacher"] == {"kind": "optimum", "prob": 0.5, "lattice": 8}
    # Half the drones' actions are the teacher's: it flies towards the optimum, so the
    # runs' best views beat those of the same run without it.
    plain = train(tiny(tmp_path, "plain", total_steps=200, seed=8, save_replay=True))
    best = [float(r["episode_ctor_best"]) for r in rows(whole / "metrics.csv")[1:]]
    alone = [float(r["episode_ctor_best"]) for r in rows(plain / "metrics.csv")[1:]]
    assert np.mean(best) > np.mean(alone)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"teacher": "oracle"}, r"TeacherConfig\.kind must be one of"),
        ({"teacher": "optimum", "mode": "dynamic"}, r"needs mode='static'"),
        ({"teacher": "optimum", "teacher_prob": 1.5}, r"TeacherConfig\.prob must be a number in"),
        ({"teacher_lattice": 1}, r"TeacherConfig\.lattice"),
    ],
)
def test_bad_teacher_options_are_refused(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        from_flags(**changes)


def test_init_from_starts_every_independent_network_from_a_shared_policy(
    small_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    source = small_run / "checkpoints" / "best.pt"
    want = load_checkpoint(source)["learner"]["online"]
    # No gradient step within the run (learning_starts beyond it): the weights it ends
    # with are the source's, copied into both drones' networks, online and target.
    config = tiny(
        tmp_path,
        "warm",
        n_drones=2,
        weights="independent",
        mode="dynamic",
        total_steps=100,
        eval_steps=30,
        eval_burn_in=10,
        learning_starts=10_000,
        init_from=source,
    )
    learner = load_checkpoint(train(config) / "checkpoints" / "latest.pt")["learner"]
    for key, value in want.items():
        for part in ("online", "target"):
            assert all(torch.equal(learner[part][key][g], value[0]) for g in range(2)), key
    # A fresh start differs, so the equality above is the warm start's doing.
    cold_run = dataclasses.replace(config.run, run_name="cold")
    cold = train(dataclasses.replace(config, run=cold_run, init_from=None))
    cold_online = load_checkpoint(cold / "checkpoints" / "latest.pt")["learner"]["online"]
    assert not all(torch.equal(cold_online[k][0], v[0]) for k, v in want.items())
    # Weights for another observation (5 channels with the camera) are refused by name,
    # before the run folder is made.
    argv = ["--init-from", str(source), "--observe-camera", "--out", str(tmp_path)]
    assert main([*argv, "--run-name", "bad", *TINY_ARGS]) == 2
    err = capsys.readouterr().err
    assert "--init-from" in err and "best.pt" in err and "in_channels" in err
    assert not (tmp_path / "bad").exists()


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


def test_the_coverage_reward_config_trains_a_patrol_run(tmp_path: Path) -> None:
    """training/configs/wide_view_coverage.json: the coverage reward on the wide view; a
    static run with it is refused by name."""
    config_file = ROOT / "training" / "configs" / "wide_view_coverage.json"
    config = tiny(tmp_path, "coverage", mode="dynamic", env_config=config_file, eval_burn_in=10,
                  total_steps=100)  # fmt: skip
    env = config.make_env_config()
    assert env.reward == "coverage" and env.mode == "dynamic" and env.obs_pixel == 2.0
    run = train(config)
    validated = [r for r in rows(run / "metrics.csv") if r["val_coverage"]]
    assert 0.0 < float(validated[-1]["val_coverage"]) < 1.0
    with pytest.raises(ValueError, match="reward='coverage' needs mode='dynamic'"):
        tiny(tmp_path, "static", env_config=config_file).make_env_config()


def test_action_mask_training_never_takes_a_blocked_action(tmp_path: Path) -> None:
    """--action-mask: exploration, the greedy choice and validation keep to the legal
    actions, so every stored action was legal in its state; the replay holds each
    state's mask (every action, without the option), and the run is reproducible."""
    options = {"save_replay": True, "seed": 3, "total_steps": 400}
    masked = train(tiny(tmp_path, "masked", action_mask=True, **options))
    again = train(tiny(tmp_path, "again", action_mask=True, **options))
    plain = train(tiny(tmp_path, "plain", **options))
    assert (masked / "metrics.csv").read_bytes() == (again / "metrics.csv").read_bytes()
    assert json.loads((masked / "config.json").read_text())["train"]["action_mask"] is True

    def replay(run: Path) -> dict:
        return load_checkpoint(run / "checkpoints" / "latest.pt")["learner"]["replays"][0]

    arrays = replay(masked)["arrays"]
    actions = arrays["actions"].numpy()
    legal = arrays["masks"].numpy().astype(np.int64)
    assert ((legal >> actions) & 1).all()  # every action taken was legal in its state
    assert (legal != 0xFFFF).all() and (legal != (1 << 12) - 1).any()  # real masks, some block
    unmasked = replay(plain)["arrays"]
    assert (unmasked["masks"].numpy() == 0xFFFF).all()
