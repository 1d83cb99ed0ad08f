"""The batched evaluation runner records exactly what the one-episode runner records.

``swarm_patrol.eval.rollout.run_episodes`` steps E episodes in one batched env, with one
forward pass for a checkpoint policy and one lookahead call for greedy on a shared static
map; ``run_episode`` (one ``SwarmPatrolEnv``, one policy call per step) is its reference.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swarm_patrol.agents import DDQNConfig, MultiDroneDDQN, save_checkpoint
from swarm_patrol.config import EnvConfig
from swarm_patrol.core.maps import random_relevance_map
from swarm_patrol.env import SwarmPatrolEnv
from swarm_patrol.eval.policies import make_policy, observed_as
from swarm_patrol.eval.rollout import run_episode, run_episodes, start_states

FIELDS = ("states", "ctor", "score", "actions", "blocked", "rewards")


def _checkpoint(tmp_path: Path, n: int, weights: str) -> str:
    learner = MultiDroneDDQN(n, 2, DDQNConfig(), weights=weights, seed=11)
    config = EnvConfig(n_drones=n).to_dict()
    return str(save_checkpoint(tmp_path / f"{weights}.pt", learner, env_config=config))


def _compare(
    config: EnvConfig, spec: str, map_seeds: list[int], idleness: bool, epsilon: float = 0.0
) -> list:
    maps = [random_relevance_map(config.map_shape, s) for s in map_seeds]
    starts = [start_states(0, s, run, config) for run, s in enumerate(map_seeds)]
    seeds = [3 + run for run in range(len(map_seeds))]
    batched = run_episodes(config, spec, maps, starts, seeds, idleness=idleness, epsilon=epsilon)
    env = SwarmPatrolEnv(config=config)
    policy = make_policy(spec, env, 0, config.n_drones)
    for e, got in enumerate(batched):
        want = run_episode(
            env, policy, maps[e], starts[e], seed=seeds[e], idleness=idleness, epsilon=epsilon
        )
        fields = FIELDS + (("idleness_mean", "idleness_worst") if idleness else ())
        for field in fields:
            assert np.array_equal(getattr(got, field), getattr(want, field)), (spec, e, field)
        assert len(got.actions) == config.episode_length
    # The runs are not all alike (else equality would prove little).
    assert len({ep.states[-1].tobytes() for ep in batched}) > 1
    return batched


@pytest.mark.parametrize("spec", ["greedy", "random", "policy"])
def test_static_runs_on_one_map_match_the_reference(spec: str, tmp_path: Path) -> None:
    config = EnvConfig(mode="static", max_cycles=40)
    if spec == "policy":
        spec = _checkpoint(tmp_path, 1, "shared")
    _compare(config, spec, [2_000_000] * 4, idleness=False)


@pytest.mark.parametrize("spec", ["greedy", "random", "zigzag", "shared", "independent"])
def test_dynamic_swarm_runs_on_several_maps_match_the_reference(spec: str, tmp_path: Path) -> None:
    config = EnvConfig(mode="dynamic", n_drones=2, max_cycles=30)
    if spec in ("shared", "independent"):
        spec = _checkpoint(tmp_path, 2, spec)
    _compare(config, spec, [2_000_000, 2_000_001, 2_000_002], idleness=True)


@pytest.mark.parametrize("spec", ["shared", "independent", "greedy"])
def test_exploring_runs_match_the_reference_and_leave_the_greedy_actions(
    spec: str, tmp_path: Path
) -> None:
    """With epsilon each batched copy draws what its one-episode run draws, and every
    flight leaves the greedy one from the same start."""
    config = EnvConfig(mode="dynamic", n_drones=2, max_cycles=60)
    if spec != "greedy":
        spec = _checkpoint(tmp_path, 2, spec)
    seeds = [2_000_000, 2_000_001, 2_000_002]
    exploring = _compare(config, spec, seeds, idleness=False, epsilon=0.3)
    greedy = _compare(config, spec, seeds, idleness=False)
    pairs = zip(exploring, greedy, strict=True)
    assert all(np.any(a.actions != b.actions) for a, b in pairs)


def test_exploring_is_refused_out_of_range_and_with_a_battery() -> None:
    config = EnvConfig(mode="dynamic", max_cycles=5)
    relevance = random_relevance_map(config.map_shape, 0)
    start = start_states(0, 0, 0, config)
    with pytest.raises(ValueError, match=r"epsilon must be a number in \[0.0, 1.0\]"):
        run_episodes(config, "greedy", [relevance], [start], [0], epsilon=1.5)
    battery = config.replace(battery={"bases": [(50.0, 0.0)]})
    start = start_states(0, 0, 0, battery)
    with pytest.raises(ValueError, match="not available with a battery"):
        run_episodes(battery, "greedy", [relevance], [start], [0], epsilon=0.1)
    env = SwarmPatrolEnv(config=battery)
    with pytest.raises(ValueError, match="not available with a battery"):
        run_episode(env, make_policy("greedy", env, 0), relevance, start, epsilon=0.1)


def test_bad_arguments_are_refused() -> None:
    config = EnvConfig(mode="static", max_cycles=5)
    relevance = random_relevance_map(config.map_shape, 0)
    with pytest.raises(ValueError, match="one start and one seed per map"):
        run_episodes(config, "greedy", [relevance], [], [0])


def test_a_checkpoint_policy_sees_its_own_view_in_the_suites_task(tmp_path: Path) -> None:
    """Two policies trained with different views (here the camera channels and 2 m pixels
    of window means) are compared on one task: each runs with its own observation options."""
    view = {"observe_camera": True, "obs_pixel": 2.0, "obs_sampling": "mean"}
    learner = MultiDroneDDQN(2, 5, DDQNConfig(), seed=12)
    spec = str(
        save_checkpoint(
            tmp_path / "cam.pt", learner, env_config=EnvConfig(n_drones=2, **view).to_dict()
        )
    )
    task = EnvConfig(mode="dynamic", n_drones=2, max_cycles=20, reward_scale=3.0)
    maps = [random_relevance_map(task.map_shape, s) for s in (2_000_000, 2_000_001)]
    starts = [start_states(0, s, 0, task) for s in (2_000_000, 2_000_001)]
    got = run_episodes(task, spec, maps, starts, [0, 1])
    # The reference: the same task in an env with the policy's view (reward scale kept).
    env = SwarmPatrolEnv(config=task.replace(**view))
    policy = make_policy(spec, env, 0, 2)
    for e, episode in enumerate(got):
        want = run_episode(env, policy, maps[e], starts[e], seed=e)
        for field in FIELDS:
            assert np.array_equal(getattr(episode, field), getattr(want, field)), field


def test_an_older_checkpoint_without_the_view_fields_gets_the_default_view() -> None:
    wide = EnvConfig(observe_camera=True, obs_pixel=2.0, obs_sampling="mean")
    old = {
        k: v
        for k, v in EnvConfig().to_dict().items()
        if k not in ("observe_camera", "obs_sampling")
    }
    assert observed_as(wide, old) == EnvConfig()
    assert observed_as(EnvConfig(), wide.to_dict()) == wide
    # A policy that records no env config (one built from a learner) keeps the task's view.
    assert observed_as(wide, {}) == wide and observed_as(wide, None) == wide


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("action_mask", [True, False])
def test_a_policy_instance_flies_as_its_checkpoint_path(action_mask: bool) -> None:
    """A loaded Policy given as is (its saved view applied) records the same episodes as
    the spec of the file it came from."""
    from swarm_patrol.agents import load_policy

    path = ROOT / "models" / "static_n1" / "policy.pt"
    policy = load_policy(path)
    task = EnvConfig(mode="static", max_cycles=20)  # the default view: not the policy's
    assert observed_as(task, policy.env_config) != task
    maps = [random_relevance_map(task.map_shape, s) for s in (2_000_000, 2_000_001)]
    starts = [start_states(0, s, 0, task) for s in (2_000_000, 2_000_001)]
    want = run_episodes(task, str(path), maps, starts, [0, 1], action_mask=action_mask)
    got = run_episodes(task, policy, maps, starts, [0, 1], action_mask=action_mask)
    for a, b in zip(got, want, strict=True):
        for field in FIELDS:
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert not np.array_equal(want[0].states, want[1].states)
    assert len(want[0].actions) == 20 and np.any(want[0].actions != want[0].actions[0])


def test_a_learner_snapshot_flies_in_the_tasks_own_view(tmp_path: Path) -> None:
    """Policy.from_learner records no env config: it flies the task as given (here with
    the camera channels, which the default view lacks), as the learner's checkpoint
    saved with that task's config does."""
    from swarm_patrol.agents import Policy

    task = EnvConfig(mode="dynamic", n_drones=2, max_cycles=15, observe_camera=True)
    learner = MultiDroneDDQN(2, task.n_channels, DDQNConfig(), seed=13)
    assert task.n_channels != EnvConfig().n_channels
    spec = str(save_checkpoint(tmp_path / "l.pt", learner, env_config=task.to_dict()))
    maps = [random_relevance_map(task.map_shape, s) for s in (2_000_000, 2_000_001)]
    starts = [start_states(0, s, 0, task) for s in (2_000_000, 2_000_001)]
    want = run_episodes(task, spec, maps, starts, [0, 1])
    got = run_episodes(task, Policy.from_learner(learner), maps, starts, [0, 1])
    for a, b in zip(got, want, strict=True):
        for field in FIELDS:
            assert np.array_equal(getattr(a, field), getattr(b, field)), field


def test_on_step_sees_what_the_policy_saw_and_chose(tmp_path: Path) -> None:
    """The hook gets every step's batched observations, infos and chosen actions: the
    policy's own greedy choice of those observations, the actions the episode records."""
    from swarm_patrol.agents import load_policy

    spec = _checkpoint(tmp_path, 2, "independent")
    policy = load_policy(spec)
    config = EnvConfig(mode="dynamic", n_drones=2, max_cycles=12)
    maps = [random_relevance_map(config.map_shape, s) for s in (2_000_000, 2_000_001)]
    starts = [start_states(0, s, 0, config) for s in (2_000_000, 2_000_001)]
    seen: list[tuple[int, np.ndarray]] = []

    def hook(t: int, obs: np.ndarray, infos: dict, actions: np.ndarray) -> None:
        assert obs.shape[:2] == (2, 2) and infos["action_mask"].shape == (2, 2, 12)
        assert np.array_equal(actions, policy.act_batch(obs, infos["action_mask"]))
        seen.append((t, actions.copy()))

    episodes = run_episodes(config, spec, maps, starts, [0, 1], on_step=hook)
    assert [t for t, _ in seen] == list(range(12))
    recorded = np.stack([ep.actions for ep in episodes], axis=1)  # (T, E, N)
    assert np.array_equal(np.stack([a for _, a in seen]), recorded)


def test_a_policy_must_be_a_spec_or_a_policy() -> None:
    config = EnvConfig(mode="static", max_cycles=5)
    relevance = random_relevance_map(config.map_shape, 0)
    start = start_states(0, 0, 0, config)
    with pytest.raises(TypeError, match=r"spec string or a swarm_patrol\.agents\.Policy"):
        run_episodes(config, object(), [relevance], [start], [0])  # type: ignore[arg-type]
