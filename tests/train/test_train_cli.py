"""``python -m training.train`` end to end, as a user runs it, and the tools that read a
run: its outputs, resume, help and errors, warm starts, select_top, plot and export."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from tiny_runs import TINY_ARGS, copy_run, rows, run_cli, tiny

from swarm_patrol import seeds
from swarm_patrol.agents import load_checkpoint, load_policy
from swarm_patrol.env import parallel_env
from swarm_patrol.train import (
    METRIC_FIELDS,
    TrainConfig,
    train,
)
from training.train import main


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
        # Steps past the schedule's end would train at a rate of 0.
        (["--recipe", "static_quick", "--total-steps", "600000"], "lr_decay_steps (557,056)"),
    ],
)
def test_bad_options_give_clear_errors(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_a_missing_map_file_fails_cleanly_and_leaves_no_run_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["--map-file", str(tmp_path / "nope.npy"), "--out", str(tmp_path), "--run-name", "m"]
    assert main(argv) == 2
    assert "nope.npy" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()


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
