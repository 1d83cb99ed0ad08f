"""The peers' comparison (swarm_patrol.eval.peers, python -m evaluation.peers)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from evaluation import peer_train
from evaluation import peers as cli
from swarm_patrol.config import EnvConfig
from swarm_patrol.eval import peers
from swarm_patrol.eval.peers import PEER_TASKS, PEERS, Peer, check_marks, check_peers
from swarm_patrol.train import TrainConfig
from swarm_patrol.train.recipes import read_recipe


def _differences(peer: Peer, task: str) -> dict[str, tuple]:
    config = TrainConfig.merged(read_recipe(peer.recipes[task]), dict(peer.overrides))
    got, want = config.make_env_config(), EnvConfig.from_dict(PEER_TASKS[task])
    return {k: (getattr(got, k), getattr(want, k)) for k in EnvConfig.field_names()
            if getattr(got, k) != getattr(want, k)}  # fmt: skip


@pytest.mark.parametrize("name", [n for n, p in PEERS.items() if p.library == "ours"])
def test_our_peers_train_on_the_tasks_env(name: str) -> None:
    """Our recipes see the task's observation, reward and maps; for one drone the shipped
    PQN recipe trains one drone in each env copy, and the Double DQN one trains four drones
    with shared weights and flies one."""
    peer = PEERS[name]
    assert peer.recipes
    for task in peer.recipes:
        four_flown_alone = task == "n1" and peer.algorithm == "ddqn"
        expected = {"n_drones": (4, 1)} if four_flown_alone else {}
        assert _differences(peer, task) == expected, (name, task)


def test_the_compared_peers_are_the_ones_each_task_can_train() -> None:
    assert peers.compared_on("n4") == list(peers.COMPARED)
    # one drone: nothing to be independent of, nothing to mix
    left_out = {"ours_ddqn_independent", "benchmarl_vdn"}
    assert set(peers.left_out_on("n1")) == left_out and peers.left_out_on("n4") == {}
    assert peers.compared_on("n1") == [n for n in peers.COMPARED if n not in left_out]
    # left out of the comparison, it can still be trained there by name
    assert check_peers(["benchmarl_vdn"], "n1") == [PEERS["benchmarl_vdn"]]
    assert {PEERS[n].library for n in peers.COMPARED} == {"ours", "benchmarl", "rllib"}


def test_a_replay_holds_the_frames_that_fit_in_its_memory() -> None:
    # four drones, seven 64 x 64 float32 channels, observation and next one: 917,504 bytes,
    # and 1,024 a drone besides
    frame = 2 * 4 * 7 * 64 * 64 * 4 + 4 * 1024
    assert EnvConfig.from_dict(PEER_TASKS["n4"]).n_channels == 7
    assert peers.replay_frames(PEER_TASKS["n4"], 3 * frame + 5) == 3
    assert peers.replay_frames(PEER_TASKS["n4"], 10) == 1  # never an empty replay
    one = 2 * 1 * 6 * 64 * 64 * 4 + 1024  # one drone: no others' channel
    assert peers.replay_frames(PEER_TASKS["n1"], 3 * frame) == 3 * frame // one == 13


def test_bad_names_and_marks_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown task"):
        check_peers(["ours_pqn_shared"], "n9")
    with pytest.raises(ValueError, match="unknown peers"):
        check_peers(["nobody"], "n4")
    with pytest.raises(ValueError, match="no configuration for task 'n1'"):
        check_peers(["ours_pqn_independent"], "n1")
    assert check_marks([30, 15]) == [15.0, 30.0]
    for bad in ([], [0], [float("nan")], [15, 15]):
        with pytest.raises(ValueError, match="marks"):
            check_marks(bad)
    with pytest.raises(ValueError, match="every budget must be a mark"):
        cli.main(cli.Args(peers=("ours_pqn_shared",), marks=(5.0,), budgets=(15.0,)))


def _fake_run(out: Path, peer: str, scores: dict[float, float]) -> None:
    run = peers.run_folder(out, "n4", peer)
    for mark, score in scores.items():
        peers.record_snapshot(run, mark, mark + 0.1, int(1000 * mark))
        folder = peers.snapshot_folder(run, mark) / "eval"
        folder.mkdir(parents=True)
        (folder / "summary.csv").write_text(f"n_drones,policy,mean_S\n4,policy,{score}\n")
    (run / "versions.json").write_text(json.dumps({"torch": "2.13.0"}))


def test_the_page_shows_each_budget_and_the_margin_below_greedy(tmp_path: Path) -> None:
    _fake_run(tmp_path, "ours_pqn_shared", {15.0: 0.5, 30.0: 0.4})
    _fake_run(tmp_path, "benchmarl_iql", {15.0: 0.9})
    _fake_run(tmp_path, "rllib_ppo", {15.0: 0.7, 30.0: 0.6})
    late = tmp_path / "runs" / "n4" / "rllib_ppo" / "progress.csv"  # saved between iterations
    late.write_text("minutes_mark,minutes,frames\n15,15.9,100\n20,20.5,150\n30,37.25,200\n")
    (late.parent / peers.SETTINGS_FILE).write_text(json.dumps({"frames_per_batch": 1000}))
    peers.snapshot_folder(late.parent, 20.0).mkdir(parents=True)  # taken, still here
    iql = peers.run_folder(tmp_path, "n4", "benchmarl_iql")
    peers.record_snapshot(iql, 30.0, 30.1, 30_000)  # taken, its folder gone as in a clone
    base = tmp_path / "baselines" / "n4"
    base.mkdir(parents=True)
    (base / "summary.csv").write_text("n_drones,policy,mean_S\n4,greedy,0.5\n4,zigzag,0.6\n")
    args = cli.Args(peers=("ours_pqn_shared", "benchmarl_iql", "rllib_ppo"), marks=(15.0, 30.0),
                    budgets=(15.0, 30.0), out=tmp_path, report_only=True)  # fmt: skip
    text = cli.main(args).read_text()
    assert "| ours_pqn_shared | 0.5000 | 0.4000 | 20.0% | 30,000 |" in text  # 1 - 0.4 / 0.5
    assert "| benchmarl_iql | 0.9000 | - | - | - |" in text  # 30 minutes not flown
    assert "| rllib_ppo | 0.7000 | 0.6000 (at 37.2 min) | -20.0% | 200 |" in text
    assert (
        "| rllib_ppo | rllib | ppo | RLlib's defaults, one module shared by the drones; "
        "1000 frames per batch |" in text
    )
    assert "| greedy | 0.5000 | 0.5000 |  |  |" in text
    assert "Not run yet: ours_ddqn_shared, ours_ddqn_independent, benchmarl_vdn" in text
    assert "Taken, not flown yet: rllib_ppo at 20 min." in text  # no eval/ for 20 minutes
    assert "train the run again): benchmarl_iql at 30 min." in text
    assert '"ours_ddqn_shared"' not in text.split("## Versions")[1]  # no run, no versions
    assert '"torch": "2.13.0"' in text and "BenchMARL's defaults" in text
    assert "Left out" not in text  # n4 leaves nobody out
    assert (tmp_path / "curves_n4.png").stat().st_size > 0
    (tmp_path / "baselines" / "n1").mkdir()
    (tmp_path / "baselines" / "n1" / "summary.csv").write_text(
        "n_drones,policy,mean_S\n1,greedy,0.7\n1,zigzag,0.8\n"
    )
    one = cli.main(dataclasses.replace(args, task="n1", peers=("ours_pqn_shared",))).read_text()
    assert "Left out: benchmarl_vdn, since with one drone, VDN is IQL" in one


def test_one_of_our_peers_end_to_end(tmp_path: Path, monkeypatch) -> None:
    """A tiny recipe of ours: trained to its mark (a snapshot at the first round end),
    flown by the swarm suite, and on the page beside greedy and zig-zag."""
    recipe = tmp_path / "tiny.json"
    recipe.write_text(json.dumps({"config": {
        "n_drones": 4, "mode": "dynamic", "num_envs": 2, "episode_length": 25,
        "env_config": "training/configs/wide_view_coverage_families.json",
        "observe_base": True, "observe_others": True, "observe_camera": True,
        "ddqn": {"batch_size": 16, "learning_starts": 50, "replay_capacity": 1000},
        "eval": {"every": 100, "maps": 1, "starts": 1, "steps": 20, "burn_in": 5},
    }}))  # fmt: skip
    monkeypatch.setitem(PEERS, "tiny", Peer("tiny", "ours", "ddqn", "a test", {"n4": str(recipe)}))
    out = tmp_path / "peers"
    peer_train.main(peer_train.Args(peer="tiny", marks=(0.0001,), out=out, threads=1))
    run = peers.run_folder(out, "n4", "tiny")
    assert [r["minutes_mark"] for r in peers.read_progress(run)] == [0.0001]
    args = cli.Args(peers=("tiny",), marks=(0.0001,), budgets=(0.0001,), maps=1, steps=150,
                    workers=1, out=out)  # fmt: skip
    text = cli.main(args).read_text()
    assert "| tiny |" in text and "| zigzag |" in text
    evaluated = peers.snapshot_folder(run, 0.0001) / "eval"
    assert (evaluated / "report.md").is_file()
    assert list(peers.suite_scores(evaluated)) == ["policy"]  # no baseline flown beside it


def test_a_snapshot_gone_from_a_finished_run_says_how_to_take_it_again(tmp_path: Path) -> None:
    _fake_run(tmp_path, "ours_pqn_shared", {15.0: 0.5})
    run = peers.run_folder(tmp_path, "n4", "ours_pqn_shared")
    peers.record_snapshot(run, 30.0, 30.1, 3000)  # taken, never flown, and not in git
    args = cli.Args(peers=("ours_pqn_shared",), marks=(15.0, 30.0), budgets=(15.0, 30.0),
                    out=tmp_path)  # fmt: skip
    with pytest.raises(FileNotFoundError, match=r"m30/policy\.pt is gone .* delete .*ours_pqn"):
        cli.main(args)


def test_a_missing_venv_says_how_to_make_it(tmp_path: Path) -> None:
    args = cli.Args(peers=("rllib_ppo",), python_rllib=tmp_path / "none", out=tmp_path)
    with pytest.raises(FileNotFoundError, match=r"--python-rllib.*pip install -e \."):
        cli.main(args)


def test_a_run_past_its_last_mark_is_not_trained_again(tmp_path: Path, monkeypatch) -> None:
    """A run that reached the last mark is kept though it lacks one (no hour retrained); a
    run stopped before the last mark is trained again."""
    commands: list[list[str]] = []
    monkeypatch.setattr(cli, "_run", commands.append)
    run = peers.run_folder(tmp_path, "n4", "ours_pqn_shared")
    args = cli.Args(peers=("ours_pqn_shared",), out=tmp_path)
    for mark in (5.0, 60.0):
        peers.record_snapshot(run, mark, mark + 0.1, 100)
    cli.train_peer(args, PEERS["ours_pqn_shared"], [5.0, 10.0, 60.0])
    assert commands == []
    cli.train_peer(args, PEERS["ours_pqn_shared"], [5.0, 10.0, 60.0, 90.0])
    assert len(commands) == 1 and commands[0][commands[0].index("--marks") + 4] == "90.0"


def test_the_budgets_snapshots_are_flown_first(tmp_path: Path, monkeypatch) -> None:
    """The table's budgets, the last first, then the other marks; a flown one is not flown
    again."""
    commands: list[list[str]] = []
    monkeypatch.setattr(cli, "_run", commands.append)
    _fake_run(tmp_path, "ours_pqn_shared", {20.0: 0.4})
    run = peers.run_folder(tmp_path, "n4", "ours_pqn_shared")
    for mark in (5.0, 15.0, 30.0):
        peers.record_snapshot(run, mark, mark + 0.1, 100)
        peers.snapshot_folder(run, mark).mkdir(parents=True)
        (peers.snapshot_folder(run, mark) / "policy.pt").write_bytes(b"")
    args = cli.Args(peers=("ours_pqn_shared",), budgets=(15.0, 30.0), out=tmp_path)
    cli.evaluate_peer(args, PEERS["ours_pqn_shared"], tmp_path / "n4.json")
    flown = [c[c.index("--policy") + 1].split("/")[-2] for c in commands]
    assert flown == ["m30", "m15", "m5"]
