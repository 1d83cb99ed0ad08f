"""Training the other tasks end to end: swarms on a map file, extra observation channels,
the best-so-far and coverage rewards, the optimum teacher, action masks."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from tiny_runs import ROOT, resumed, rows, tiny

from swarm_patrol.agents import DDQNConfig, load_checkpoint, load_policy
from swarm_patrol.env import parallel_env
from swarm_patrol.train import (
    TrainConfig,
    from_flags,
    train,
)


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


def test_a_learning_rate_schedule_must_last_the_whole_run() -> None:
    with pytest.raises(
        ValueError, match=r"lr_decay_steps \(999\) is below the run's total_steps \(1,000\)"
    ):
        TrainConfig(total_steps=1000, ddqn=DDQNConfig(lr_decay_steps=999))
    for decay in (1000, 5000):  # reaching 0 at the end, or not at all
        assert TrainConfig(total_steps=1000, ddqn=DDQNConfig(lr_decay_steps=decay))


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
        ({"time_limit": 0}, r"RunConfig\.time_limit must be a number in \(0, "),
        ({"time_limit": float("nan")}, r"RunConfig\.time_limit .* got nan"),
        ({"time_limit": "10"}, r"RunConfig\.time_limit .* got '10'"),
        ({"reward_scale": float("inf")}, r"TrainConfig\.reward_scale .* got inf"),
        ({"reward_scale": True}, r"TrainConfig\.reward_scale .* got True"),
    ],
)
def test_bad_teacher_options_are_refused(changes: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        from_flags(**changes)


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
