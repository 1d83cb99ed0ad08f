"""Checkpoints (atomic, weights_only) and the greedy dict-in/dict-out policy."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch

from swarm_patrol.agents.checkpoint import (
    CheckpointError,
    _digest,
    export_policy,
    load_checkpoint,
    save_checkpoint,
)
from swarm_patrol.agents.ddqn import DDQNConfig
from swarm_patrol.agents.learner import MultiDroneDDQN
from swarm_patrol.agents.policy import (
    Policy,
    average_policies,
    ensemble_member,
    ensemble_policies,
    load_policy,
)

ENV_CONFIG = {"n_drones": 2, "map_size": [100, 100], "temporal_update": "resolution"}


def _learner(weights: str, n: int = 2, seed: int = 0) -> MultiDroneDDQN:
    config = DDQNConfig(network="cpu", replay_capacity=64, learning_starts=0, batch_size=4)
    learner = MultiDroneDDQN(n, 2, config, weights=weights, seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(4):
        obs = _obs(rng, n)
        actions, rewards, next_obs = rng.integers(0, 12, n), rng.random(n), _obs(rng, n)
        learner.observe(obs, actions, rewards, next_obs, np.zeros(n), np.zeros(n))
    learner.update()
    return learner


def _obs(rng: np.random.Generator, n: int) -> np.ndarray:
    obs = rng.random((n, 2, 64, 64), dtype=np.float32)
    obs[:, 1] = obs[:, 1] > 0.5
    return obs


def _as_dict(obs: np.ndarray) -> dict[str, np.ndarray]:
    return {f"drone_{i}": o for i, o in enumerate(obs)}


@pytest.mark.parametrize("weights", ["shared", "independent"])
def test_round_trip_gives_identical_actions(tmp_path: Path, weights: str) -> None:
    learner = _learner(weights)
    path = save_checkpoint(tmp_path / "run" / "best.pt", learner, ENV_CONFIG, {"step": 4})
    policy = load_policy(path)
    assert isinstance(policy, Policy)
    assert policy.env_config == ENV_CONFIG and policy.extra == {"step": 4}
    assert policy.weights == weights and policy.n_drones == 2
    assert policy.config == learner.config
    rng = np.random.default_rng(1)
    for _ in range(5):
        obs = _obs(rng, 2)
        expected = learner.act(obs, 0.0)
        actions = policy(_as_dict(obs), {})
        assert actions == {f"drone_{i}": int(a) for i, a in enumerate(expected)}
        assert all(isinstance(a, int) for a in actions.values())
    # Dict order does not matter: drone i always uses network i.
    obs = _obs(rng, 2)
    reversed_obs = {"drone_1": obs[1], "drone_0": obs[0]}
    assert policy(reversed_obs, {}) == policy(_as_dict(obs), {})
    assert policy({}, {}) == {}
    # Only the weights file is left in the folder (no temporary files).
    assert [p.name for p in (tmp_path / "run").iterdir()] == ["best.pt"]


def test_checkpoint_resumes_the_learner(tmp_path: Path) -> None:
    learner = _learner("independent")
    path = save_checkpoint(tmp_path / "ckpt.pt", learner, ENV_CONFIG, include_replay=True)
    data = load_checkpoint(path)
    resumed = MultiDroneDDQN.from_state_dict(data["learner"])
    assert resumed.n_updates == learner.n_updates == 1
    assert len(resumed.replays[1]) == len(learner.replays[1]) == 4
    for k in learner.online.param_names:
        assert torch.equal(resumed.online.stacked[k], learner.online.stacked[k])


def test_shared_weights_work_for_any_number_of_drones(tmp_path: Path) -> None:
    learner = _learner("shared", n=2)
    policy = load_policy(save_checkpoint(tmp_path / "c.pt", learner, ENV_CONFIG))
    obs = _obs(np.random.default_rng(2), 5)
    actions = policy(_as_dict(obs), {})
    assert sorted(actions) == [f"drone_{i}" for i in range(5)]
    single = MultiDroneDDQN(5, 2, learner.config, weights="shared")
    single.load_state_dict({**learner.state_dict(), "n_drones": 5}, restore_torch_rng=False)
    assert list(actions.values()) == single.act(obs, 0.0).tolist()


def test_independent_weights_need_the_checkpoints_agents(tmp_path: Path) -> None:
    learner = _learner("independent", n=2)
    policy = load_policy(save_checkpoint(tmp_path / "c.pt", learner, ENV_CONFIG))
    obs = _obs(np.random.default_rng(3), 3)
    with pytest.raises(ValueError, match="independent weights for 2 drones"):
        policy(_as_dict(obs), {})
    with pytest.raises(ValueError, match="independent weights for 2 drones"):
        policy({"drone_0": obs[0]}, {})
    with pytest.raises(ValueError, match="drone_<i>"):
        policy({"uav_0": obs[0], "drone_1": obs[1]}, {})
    with pytest.raises(ValueError, match="expected"):
        policy({"drone_0": obs[0, :1], "drone_1": obs[1]}, {})


def test_corrupt_or_foreign_files_raise_a_clear_error(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "good.pt", _learner("shared"), ENV_CONFIG)
    raw = path.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(raw[: len(raw) // 2])
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all" * 10)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    for bad in (truncated, garbage, foreign):
        with pytest.raises(CheckpointError, match=re.escape(bad.name)):
            load_policy(bad)
    with pytest.raises(FileNotFoundError, match=r"missing\.pt"):
        load_policy(tmp_path / "missing.pt")


def test_overwrite_is_atomic_and_configs_must_be_json(tmp_path: Path) -> None:
    path = tmp_path / "c.pt"
    save_checkpoint(path, _learner("shared", seed=0), ENV_CONFIG, {"step": 1})
    save_checkpoint(path, _learner("shared", seed=1), ENV_CONFIG, {"step": 2})
    assert load_checkpoint(path)["extra"] == {"step": 2}
    with pytest.raises(TypeError, match="env_config must be JSON-compatible"):
        save_checkpoint(path, _learner("shared"), {"array": np.zeros(3)})
    assert load_checkpoint(path)["extra"] == {"step": 2}  # the old file is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pt"]


def test_loading_a_policy_leaves_the_global_rng_alone(tmp_path: Path) -> None:
    path = save_checkpoint(tmp_path / "c.pt", _learner("independent"), ENV_CONFIG)
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    load_policy(path)
    assert torch.equal(torch.rand(3), expected)


@pytest.mark.parametrize("weights", ["shared", "independent"])
def test_from_learner_gives_the_learners_q_values_bit_for_bit(
    weights: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The snapshot reads the online weights alone (no state_dict: no optimiser, target,
    generator or replay copies) and answers exactly as the learner does."""
    learner = _learner(weights, n=3)

    def refuse(*args, **kwargs):  # type: ignore[no-untyped-def]
        raise AssertionError("from_learner must not build the learner's whole state")

    monkeypatch.setattr(learner, "state_dict", refuse)
    policy = Policy.from_learner(learner)
    assert policy.config == learner.config and policy.weights == weights
    assert policy.network.device == learner.device
    rng = np.random.default_rng(7)
    batch = np.stack([_obs(rng, 3) for _ in range(4)])  # (E=4, N=3)
    for e in range(4):  # the same batches as the learner's (float rounding follows them)
        got, want = policy.q_values(_as_dict(batch[e])), learner.q_values(batch[e])
        for i in range(3):
            np.testing.assert_array_equal(got[f"drone_{i}"], want[i])
    with torch.no_grad():
        q = policy.network.forward_drones(torch.as_tensor(batch)).numpy()
    np.testing.assert_array_equal(q, learner.q_values(batch))
    np.testing.assert_array_equal(policy.act_batch(batch), learner.act(batch, 0.0))


def test_from_learner_is_a_snapshot() -> None:
    learner = _learner("shared")
    policy = Policy.from_learner(learner)
    obs = _obs(np.random.default_rng(4), 2)
    q_before = policy.q_values(_as_dict(obs))
    for _ in range(3):
        learner.update()
    np.testing.assert_array_equal(policy.q_values(_as_dict(obs))["drone_0"], q_before["drone_0"])


def test_every_writer_goes_through_one_atomic_checksummed_writer(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """save_checkpoint, export_policy, average_policies and ensemble_policies each write
    through the atomic writer a file that load_checkpoint reads and whose checksum is the
    content's; a changed weight in any of them fails that checksum."""
    import swarm_patrol.agents.checkpoint as checkpoint_module

    written = []
    real = checkpoint_module.atomic_write

    def spy(path, mode="wb"):  # type: ignore[no-untyped-def]
        written.append(Path(path).name)
        return real(path, mode)

    monkeypatch.setattr(checkpoint_module, "atomic_write", spy)
    a = save_checkpoint(tmp_path / "a.pt", _learner("shared", seed=0), ENV_CONFIG, {"k": 1})
    b = save_checkpoint(tmp_path / "b.pt", _learner("shared", seed=1), ENV_CONFIG)
    outputs = {
        "a.pt": (a, 2),
        "exported.pt": (export_policy(a, tmp_path / "exported.pt", {"note": "x"}), 2),
        "avg.pt": (average_policies([a, b], tmp_path / "avg.pt"), 2),
        "ens.pt": (ensemble_policies([a, b], tmp_path / "ens.pt"), 3),
    }
    assert written == ["a.pt", "b.pt", "exported.pt", "avg.pt", "ens.pt"]
    for name, (path, version) in outputs.items():
        data = load_checkpoint(path)
        assert data["version"] == version and data["sha256"] == _digest(data), name
        assert data["env_config"] == ENV_CONFIG
        load_policy(path)
        online = data["learner"]["online"]
        key = next(iter(online))
        online[key] = online[key] + 1.0
        torch.save(data, tmp_path / "changed.pt")
        with pytest.raises(CheckpointError, match="fails its checksum"):
            load_checkpoint(tmp_path / "changed.pt")
    assert load_checkpoint(outputs["exported.pt"][0])["extra"] == {"k": 1, "note": "x"}
    with pytest.raises(TypeError, match="extra must be JSON-compatible"):
        export_policy(a, tmp_path / "bad.pt", {"x": np.zeros(2)})
    assert not (tmp_path / "bad.pt").exists()


def test_policy_only_checkpoint_is_smaller_and_not_resumable(tmp_path: Path) -> None:
    learner = _learner("independent")
    full = save_checkpoint(tmp_path / "full.pt", learner, ENV_CONFIG)
    small = save_checkpoint(tmp_path / "small.pt", learner, ENV_CONFIG, resumable=False)
    assert small.stat().st_size < 0.3 * full.stat().st_size
    obs = _as_dict(_obs(np.random.default_rng(5), 2))
    assert load_policy(small)(obs, {}) == load_policy(full)(obs, {})
    with pytest.raises(ValueError, match="resumable=False"):
        MultiDroneDDQN.from_state_dict(load_checkpoint(small)["learner"])


def test_average_policies_means_the_weights(tmp_path: Path) -> None:
    learners = [_learner("independent", seed=s) for s in (0, 1, 2)]
    paths = [
        save_checkpoint(tmp_path / f"s{i}.pt", lrn, ENV_CONFIG, {"run": "r"}, resumable=i != 1)
        for i, lrn in enumerate(learners)
    ]
    out = average_policies(paths, tmp_path / "avg.pt", {"note": "x"})
    data = load_checkpoint(out)
    for name, tensor in data["learner"]["online"].items():
        stack = torch.stack([lrn.online.stacked_state()[name] for lrn in learners])
        torch.testing.assert_close(tensor, stack.mean(0), rtol=0, atol=1e-7)
        assert tensor.dtype == stack.dtype
    assert [r["file"] for r in data["extra"]["averaged_from"]] == [str(p) for p in paths]
    assert data["extra"]["run"] == "r" and data["extra"]["note"] == "x"
    assert data["env_config"] == ENV_CONFIG
    with pytest.raises(ValueError, match="resumable=False"):
        MultiDroneDDQN.from_state_dict(data["learner"])
    # One network averaged with copies of itself is that network, exactly.
    same = average_policies([paths[0]] * 3, tmp_path / "same.pt")
    obs = _as_dict(_obs(np.random.default_rng(3), 2))
    q_same, q_first = load_policy(same).q_values(obs), load_policy(paths[0]).q_values(obs)
    for name in obs:
        np.testing.assert_array_equal(q_same[name], q_first[name])


def test_average_policies_refuses_what_cannot_be_averaged(tmp_path: Path) -> None:
    a = save_checkpoint(tmp_path / "a.pt", _learner("shared"), ENV_CONFIG)
    b = save_checkpoint(tmp_path / "b.pt", _learner("independent"), ENV_CONFIG)
    other_env = save_checkpoint(
        tmp_path / "c.pt", _learner("shared", seed=4), {**ENV_CONFIG, "n_drones": 3}
    )
    with pytest.raises(ValueError, match="weights 'independent' vs 'shared'"):
        average_policies([a, b], tmp_path / "out.pt")
    with pytest.raises(ValueError, match=r"environment configs differ in \['n_drones'\]"):
        average_policies([a, other_env], tmp_path / "out.pt")
    with pytest.raises(ValueError, match="at least one"):
        average_policies([], tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()


@pytest.mark.parametrize("weights", ["shared", "independent"])
def test_an_ensemble_acts_on_the_mean_of_its_members_q_values(tmp_path: Path, weights: str) -> None:
    learners = [_learner(weights, seed=s) for s in (0, 1, 2)]
    paths = [
        save_checkpoint(tmp_path / f"s{i}.pt", lrn, ENV_CONFIG) for i, lrn in enumerate(learners)
    ]
    out = ensemble_policies(paths, tmp_path / "ens.pt", {"note": "x"})
    ensemble, members = load_policy(out), [load_policy(p) for p in paths]
    assert ensemble.members == 3 and all(m.members == 1 for m in members)
    assert ensemble.weights == weights and ensemble.env_config == ENV_CONFIG
    record = ensemble.extra["ensemble_of"]
    assert [r["file"] for r in record] == [str(p) for p in paths]
    assert [r["seed"] for r in record] == [0, 1, 2] and ensemble.extra["note"] == "x"
    rng = np.random.default_rng(5)
    for _ in range(4):
        obs = _obs(rng, 2)
        q = ensemble.q_values(_as_dict(obs))
        for name in q:  # the mean of the members' own Q-values, each loaded alone
            mean = np.mean([m.q_values(_as_dict(obs))[name] for m in members], axis=0)
            np.testing.assert_allclose(q[name], mean, rtol=1e-6, atol=1e-6)
        expected = {name: int(np.argmax(values)) for name, values in q.items()}
        assert ensemble(_as_dict(obs)) == expected
        batch = np.stack([obs, obs[::-1]])
        acts = ensemble.act_batch(batch)
        assert acts[0].tolist() == [expected["drone_0"], expected["drone_1"]]
        mask = np.zeros((2, 2, 12), dtype=np.int8)
        mask[..., 3] = mask[..., 7] = 1
        assert set(ensemble.act_batch(batch, mask).ravel()) <= {3, 7}
    # An ensemble survives export (the policy-only copy keeps every member).
    again = load_policy(export_policy(out, tmp_path / "exported.pt"))
    obs = _as_dict(_obs(rng, 2))
    assert again.members == 3
    for name, values in again.q_values(obs).items():
        np.testing.assert_array_equal(values, ensemble.q_values(obs)[name])
    # A member that is a mean of weights keeps that record as its own, not the ensemble's.
    avg = average_policies(paths[:2], tmp_path / "avg.pt")
    mixed = load_policy(ensemble_policies([avg, paths[2]], tmp_path / "mixed.pt")).extra
    assert "averaged_from" not in mixed
    assert len(mixed["ensemble_of"][0]["averaged_from"]) == 2
    assert "averaged_from" not in mixed["ensemble_of"][1]
    # An ensemble named as a source brings its members: the same policy as naming them.
    grown = load_policy(ensemble_policies([tmp_path / "mixed.pt", paths[1]], tmp_path / "g.pt"))
    flat = load_policy(ensemble_policies([avg, paths[2], paths[1]], tmp_path / "flat.pt"))
    assert grown.members == 3 and grown.extra["ensemble_of"] == flat.extra["ensemble_of"]
    assert [r["file"] for r in grown.extra["ensemble_of"]] == [
        str(avg),
        str(paths[2]),
        str(paths[1]),
    ]
    for name, values in grown.q_values(obs).items():
        np.testing.assert_array_equal(values, flat.q_values(obs)[name])
    # Copies of one network make that network, to rounding.
    same = load_policy(ensemble_policies([paths[0]] * 2, tmp_path / "same.pt"))
    for name, values in same.q_values(obs).items():
        np.testing.assert_allclose(values, members[0].q_values(obs)[name], rtol=1e-6)


def test_ensembles_refuse_what_cannot_be_combined(tmp_path: Path) -> None:
    a = save_checkpoint(tmp_path / "a.pt", _learner("shared"), ENV_CONFIG)
    b = save_checkpoint(tmp_path / "b.pt", _learner("independent"), ENV_CONFIG)
    c = save_checkpoint(tmp_path / "c.pt", _learner("shared", seed=3), ENV_CONFIG)
    with pytest.raises(ValueError, match="weights 'independent' vs 'shared'"):
        ensemble_policies([a, b], tmp_path / "out.pt")
    with pytest.raises(ValueError, match="at least two"):
        ensemble_policies([a], tmp_path / "out.pt")
    ens = ensemble_policies([a, c], tmp_path / "ens.pt")
    with pytest.raises(ValueError, match="already an ensemble"):
        average_policies([ens, a], tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()
    learner = _learner("shared", seed=7)
    with pytest.raises(ValueError, match="ensemble of 2 networks"):
        learner.init_weights(load_checkpoint(ens)["learner"])
    # A well-checksummed ensemble without its members' records is no source of another.
    data = load_checkpoint(ens)
    bare = {**data, "extra": {k: v for k, v in data["extra"].items() if k != "ensemble_of"}}
    bare["sha256"] = _digest(bare)
    torch.save(bare, tmp_path / "bare.pt")
    with pytest.raises(ValueError, match="holds 2 networks but records of 0"):
        ensemble_policies([tmp_path / "bare.pt", a], tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()
    # A well-checksummed file whose ensemble is malformed, or that claims version 2.
    for version, members in (
        (3, data["learner"]["ensemble"][:1]),
        (2, data["learner"]["ensemble"]),
    ):
        bad = {**data, "version": version, "learner": {**data["learner"], "ensemble": members}}
        bad["sha256"] = _digest(bad)
        torch.save(bad, tmp_path / "bad.pt")
        with pytest.raises(CheckpointError, match="malformed ensemble"):
            load_policy(tmp_path / "bad.pt")


def test_an_ensembles_member_is_the_network_it_was_made_from(tmp_path: Path) -> None:
    """Each member written back out of an ensemble (of an ensemble and a network) has
    its source's weights bit for bit, acts as that source, warm-starts a learner, and
    records where it came from; what is not a member is refused, nothing written."""
    learners = [_learner("shared", seed=s) for s in (0, 1, 2)]
    paths = [save_checkpoint(tmp_path / f"s{i}.pt", n, ENV_CONFIG) for i, n in enumerate(learners)]
    pair = ensemble_policies(paths[:2], tmp_path / "pair.pt")
    three = ensemble_policies([pair, paths[2]], tmp_path / "three.pt")
    obs = _as_dict(_obs(np.random.default_rng(3), 2))
    for index, source in enumerate(paths, start=1):
        out = ensemble_member(three, index, tmp_path / f"m{index}.pt")
        mine, theirs = load_checkpoint(out), load_checkpoint(source)
        for key, value in theirs["learner"]["online"].items():
            assert torch.equal(mine["learner"]["online"][key], value), (index, key)
        assert "ensemble" not in mine["learner"] and mine["env_config"] == ENV_CONFIG
        assert (
            mine["learner"]["counters"]["env_steps"] == theirs["learner"]["counters"]["env_steps"]
        )
        member = load_policy(out)
        assert member.members == 1 and member(obs) == load_policy(source)(obs)
        assert member.extra["member_of"]["ensemble"] == str(three)
        assert member.extra["member_of"]["file"] == str(source)
        assert member.extra["member_of"]["index"] == index
        assert member.extra["member_of"]["seed"] == index - 1
        assert set(member.extra) == {"member_of"}
        warm = _learner("shared", seed=9)
        warm.init_weights(mine["learner"])
        assert Policy.from_learner(warm)(obs) == member(obs)
    # Members joined again keep their own records, not the first member's run's.
    again = load_policy(
        ensemble_policies([tmp_path / "m3.pt", tmp_path / "m1.pt"], tmp_path / "a.pt")
    )
    assert [r["seed"] for r in again.extra["ensemble_of"]] == [2, 0]
    assert [r["file"] for r in again.extra["ensemble_of"]] == [str(paths[2]), str(paths[0])]
    for index in (0, 4):
        with pytest.raises(ValueError, match="ensemble of 3 networks: member"):
            ensemble_member(three, index, tmp_path / "out.pt")
    with pytest.raises(ValueError, match="one network, not an ensemble"):
        ensemble_member(paths[0], 1, tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()


@pytest.mark.parametrize("weights", ["shared", "independent"])
def test_action_mask_restricts_the_argmax(weights: str) -> None:
    """With a mask the policy takes the best allowed action, by its own Q-values; the dict
    call (infos' action_mask) and the batched call agree."""
    policy = Policy.from_learner(_learner(weights))
    rng = np.random.default_rng(3)
    obs = _obs(rng, 2)
    q = policy.q_values(_as_dict(obs))
    masks = np.ones((2, 12), dtype=np.int8)
    for i in range(2):  # forbid each drone's favourite and a random other action
        masks[i, np.argmax(q[f"drone_{i}"])] = 0
        masks[i, rng.integers(12)] = 0
    expected = {
        f"drone_{i}": int(np.flatnonzero(masks[i])[np.argmax(q[f"drone_{i}"][masks[i] == 1])])
        for i in range(2)
    }
    infos = {f"drone_{i}": {"action_mask": masks[i]} for i in range(2)}
    assert policy(_as_dict(obs), infos) == expected
    assert all(masks[i, expected[f"drone_{i}"]] for i in range(2))
    batched = policy.act_batch(np.stack([obs, obs]), np.stack([masks, masks]))
    assert batched.tolist() == [[expected["drone_0"], expected["drone_1"]]] * 2
    # Without a mask (no infos, or infos without the key) every action counts.
    plain = {name: int(np.argmax(v)) for name, v in q.items()}
    assert policy(_as_dict(obs)) == plain == policy(_as_dict(obs), {"drone_0": {}})
    assert policy.act_batch(obs[None]).tolist() == [[plain["drone_0"], plain["drone_1"]]]


def test_action_mask_errors_name_the_problem() -> None:
    policy = Policy.from_learner(_learner("shared"))
    obs = _obs(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="action_mask has shape"):
        policy.act_batch(obs[None], np.ones((1, 2, 11), dtype=np.int8))
    none = {"drone_0": {"action_mask": np.zeros(12, np.int8)}}
    with pytest.raises(ValueError, match="forbids every action"):
        policy(_as_dict(obs), none)
