"""Multi-drone Double-DQN learner: weight sharing, batched acting, schedule, resume."""

from __future__ import annotations

import ast
import io
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from swarm_patrol.agents.ddqn import DDQNConfig
from swarm_patrol.agents.learner import MultiDroneDDQN

AGENTS_DIR = Path(__file__).resolve().parents[2] / "swarm_patrol" / "agents"


def _config(**kw) -> DDQNConfig:
    base = {"network": "cpu", "replay_capacity": 2_000, "learning_starts": 0, "batch_size": 16}
    return DDQNConfig(**{**base, **kw})


def _random_obs(rng: np.random.Generator, *lead: int) -> np.ndarray:
    obs = rng.random((*lead, 2, 64, 64), dtype=np.float32)
    obs[..., 1, :, :] = obs[..., 1, :, :] > 0.7
    return obs


def _fill(learner: MultiDroneDDQN, steps: int, seed: int, reward_sign: np.ndarray | None = None):
    rng = np.random.default_rng(seed)
    n = learner.n_drones
    sign = np.ones(n) if reward_sign is None else reward_sign
    for _ in range(steps):
        obs = _random_obs(rng, n)
        learner.observe(
            obs, rng.integers(0, 12, n), sign * rng.random(n), _random_obs(rng, n), np.zeros(n),
            np.zeros(n),
        )  # fmt: skip


def test_shared_weights_are_one_parameter_set_and_one_replay() -> None:
    learner = MultiDroneDDQN(3, 2, _config(), weights="shared", seed=0)
    assert learner.n_networks == 1 and len(learner.replays) == 1
    assert learner.network(0) is learner.network(2)
    assert learner.replay(0) is learner.replay(2)
    _fill(learner, 5, seed=1)
    assert len(learner.replays[0]) == 15  # every drone's transitions in the one memory


def test_independent_weights_are_distinct_and_diverge() -> None:
    learner = MultiDroneDDQN(2, 2, _config(lr=1e-3), weights="independent", seed=0)
    assert learner.n_networks == 2 and len(learner.replays) == 2
    p0 = list(learner.network(0).parameters())
    p1 = list(learner.network(1).parameters())
    assert all(a.data_ptr() != b.data_ptr() for a, b in zip(p0, p1, strict=True))
    assert learner.optimizers[0] is not learner.optimizers[1]
    # Start both networks from the same weights, then train on different data.
    state = learner.online.stacked_state()
    for k in state:
        state[k][1] = state[k][0]
    learner.online.load_stacked_state(state)
    learner.target.copy_from(learner.online)
    assert all(torch.equal(a, b) for a, b in zip(p0, p1, strict=True))
    _fill(learner, 40, seed=2, reward_sign=np.array([1.0, -1.0]))
    assert len(learner.replays[0]) == len(learner.replays[1]) == 40
    for _ in range(5):
        learner.update()
    diff = max((a - b).abs().max().item() for a, b in zip(p0, p1, strict=True))
    assert diff > 1e-4
    x = torch.as_tensor(_random_obs(np.random.default_rng(3), 8))
    with torch.no_grad():
        assert learner.network(0)(x).mean() > learner.network(1)(x).mean()


@pytest.mark.parametrize("network", ["cpu", "paper"])
@pytest.mark.parametrize("weights", ["shared", "independent"])
def test_batched_act_equals_per_drone_act(network: str, weights: str) -> None:
    n = 3
    learner = MultiDroneDDQN(n, 2, _config(network=network), weights=weights, seed=4)
    obs = _random_obs(np.random.default_rng(5), n)
    batched_q = learner.q_values(obs)
    with torch.no_grad():
        single_q = np.stack(
            [learner.network(i)(torch.as_tensor(obs[i : i + 1]))[0].numpy() for i in range(n)]
        )
    np.testing.assert_allclose(batched_q, single_q, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(learner.act(obs, 0.0), single_q.argmax(axis=1))


def test_act_with_environment_copies_and_epsilon() -> None:
    learner = MultiDroneDDQN(2, 2, _config(), weights="independent", seed=6)
    rng = np.random.default_rng(7)
    obs = _random_obs(rng, 4, 2)  # (E=4, N=2, C, H, W)
    q = learner.q_values(obs)
    assert q.shape == (4, 2, 12)
    np.testing.assert_allclose(q[2], learner.q_values(obs[2]), rtol=1e-5, atol=1e-6)
    assert learner.act(obs, 0.0).shape == (4, 2)
    random_actions = np.concatenate([learner.act(obs[0], 1.0) for _ in range(600)])
    counts = np.bincount(random_actions, minlength=12)
    assert counts.min() > 50  # uniform over the 12 actions
    assert learner.epsilon == learner.config.eps_start
    with pytest.raises(ValueError, match="shape"):
        learner.act(_random_obs(rng, 3), 0.0)


def test_a_shared_network_acts_for_any_number_of_drones() -> None:
    # One network acts per drone, so a 4-drone learner can fly 1 or 6 drones (validation
    # of a swarm-trained network on one drone); independent weights cannot.
    learner = MultiDroneDDQN(4, 2, _config(), weights="shared", seed=8)
    obs = _random_obs(np.random.default_rng(9), 3, 6)  # (E=3, N=6)
    with torch.no_grad():
        want = learner.network(0)(torch.as_tensor(obs.reshape(18, 2, 64, 64))).numpy()
    np.testing.assert_allclose(learner.q_values(obs), want.reshape(3, 6, 12), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(
        learner.q_values(obs[:, :1]), want.reshape(3, 6, 12)[:, :1], rtol=1e-5, atol=1e-6
    )
    assert learner.q_values(obs[0, :1]).shape == (1, 12)
    assert learner.act(obs[:, :1], 1.0).shape == (3, 1)
    with pytest.raises(ValueError, match="shape"):
        learner.q_values(obs[..., :32])  # not a 64 x 64 observation
    independent = MultiDroneDDQN(4, 2, _config(), weights="independent", seed=8)
    with pytest.raises(ValueError, match="N=4"):
        independent.q_values(obs[:, :1])


def test_act_is_one_forward_call_for_all_drones(monkeypatch: pytest.MonkeyPatch) -> None:
    learner = MultiDroneDDQN(4, 2, _config(), weights="independent", seed=0)
    calls = []
    original = learner.online.forward_all
    monkeypatch.setattr(learner.online, "forward_all", lambda x: calls.append(x) or original(x))
    learner.act(_random_obs(np.random.default_rng(0), 4), 0.0)
    assert len(calls) == 1 and calls[0].shape[:2] == (4, 1)


def _frame(t: int, e: int, n: int) -> np.ndarray:
    """Observations of step t for E copies and N drones, tagged with t, copy and drone."""
    obs = np.zeros((e, n, 2, 64, 64), dtype=np.float32)
    obs[..., 0, :, :] = t / 1024  # exact in float16
    for c in range(e):
        for d in range(n):
            obs[c, d, 1, 0, d] = 1.0  # the drone's id
            obs[c, d, 1, 1, c] = 1.0  # the copy's id
    return obs


def test_observe_keeps_each_drones_transitions_together() -> None:
    """Sampled next_obs really follows obs, for the same drone (and env copy)."""
    for weights in ("shared", "independent"):
        n, e = 3, 2
        learner = MultiDroneDDQN(n, 2, _config(replay_capacity=100), weights=weights, seed=1)

        for t in range(40):  # 80 steps > capacity: the ring buffer wraps
            copies_drones = np.arange(e)[:, None] * 10 + np.arange(n)[None, :]
            learner.observe(
                _frame(t, e, n),
                np.broadcast_to((t + np.arange(n)) % 12, (e, n)),
                t * 100.0 + copies_drones,
                _frame(t + 1, e, n),
                np.zeros((e, n)),
                np.zeros((e, n)),
            )
        for g, memory in enumerate(learner.replays):
            batch = memory.sample(64)
            t = np.rint(batch.obs[:, 0, 5, 5].numpy() * 1024).astype(int)
            t_next = np.rint(batch.next_obs[:, 0, 5, 5].numpy() * 1024).astype(int)
            np.testing.assert_array_equal(t_next, t + 1)
            drone = batch.obs[:, 1, 0, :n].numpy().argmax(axis=1)
            copy_ = batch.obs[:, 1, 1, :e].numpy().argmax(axis=1)
            np.testing.assert_array_equal(batch.next_obs[:, 1].numpy(), batch.obs[:, 1].numpy())
            np.testing.assert_array_equal(batch.actions.numpy(), (t + drone) % 12)
            np.testing.assert_array_equal(batch.rewards.numpy(), t * 100.0 + copy_ * 10 + drone)
            if weights == "independent":
                assert np.all(drone == g)
        assert learner.env_steps == 80


def test_update_schedule_every_actions_per_epoch() -> None:
    learner = MultiDroneDDQN(
        1, 2, _config(actions_per_epoch=20, learning_starts=40, batch_size=8), seed=0
    )
    made = []
    for step in range(1, 101):
        _fill(learner, 1, seed=step)
        info = learner.maybe_update()
        if info is not None:
            made.append((step, info["updates"]))
    assert made == [(40, 1.0), (60, 1.0), (80, 1.0), (100, 1.0)]
    assert learner.n_updates == 4


def test_soft_update_after_each_update() -> None:
    learner = MultiDroneDDQN(2, 2, _config(tau=0.25), weights="independent", seed=0)
    _fill(learner, 20, seed=0)
    target_before = learner.target.stacked_state()
    learner.update()
    for k, online in learner.online.stacked.items():
        expected = target_before[k].mul(0.75).add(online, alpha=0.25)
        assert torch.equal(learner.target.stacked[k], expected)


def _train(learner: MultiDroneDDQN, steps: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    actions = []
    obs = _random_obs(rng, learner.n_drones)
    for _ in range(steps):
        a = learner.act(obs)
        actions.append(a)
        next_obs = _random_obs(rng, learner.n_drones)
        ended = rng.random(2) < 0.1
        learner.observe(obs, a, rng.random(learner.n_drones), next_obs, ended, np.zeros(2))
        learner.maybe_update()
        obs = next_obs
    return actions


def _config_for_resume() -> DDQNConfig:
    return _config(actions_per_epoch=2, eps_decay=20.0, batch_size=8, learning_starts=10)


def test_same_seed_same_results() -> None:
    runs = []
    for _ in range(2):
        learner = MultiDroneDDQN(2, 2, _config_for_resume(), weights="independent", seed=11)
        actions = _train(learner, 30, seed=12)
        runs.append((actions, learner.online.stacked_state()))
    assert all(np.array_equal(a, b) for a, b in zip(runs[0][0], runs[1][0], strict=True))
    assert all(torch.equal(runs[0][1][k], runs[1][1][k]) for k in runs[0][1])
    other = MultiDroneDDQN(2, 2, _config_for_resume(), weights="independent", seed=13)
    assert not torch.equal(
        other.online.stacked_state()["layers.0.weight"], runs[0][1]["layers.0.weight"]
    )


def test_state_dict_gives_an_exact_resume() -> None:
    learner = MultiDroneDDQN(2, 2, _config_for_resume(), weights="independent", seed=21)
    _train(learner, 20, seed=22)
    buf = io.BytesIO()
    torch.save(learner.state_dict(include_replay=True), buf)
    buf.seek(0)
    resumed = MultiDroneDDQN.from_state_dict(torch.load(buf, weights_only=True))
    assert resumed.env_steps == 20 and resumed.n_updates == learner.n_updates > 0
    torch.manual_seed(0)
    a = _train(learner, 15, seed=23)
    torch.manual_seed(0)
    b = _train(resumed, 15, seed=23)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    for k in learner.online.param_names:
        assert torch.equal(learner.online.stacked[k], resumed.online.stacked[k])
        assert torch.equal(learner.target.stacked[k], resumed.target.stacked[k])
    with pytest.raises(ValueError, match="state is for"):
        MultiDroneDDQN(3, 2, _config_for_resume(), weights="independent").load_state_dict(
            learner.state_dict()
        )


def test_updates_run_at_the_scheduled_learning_rate() -> None:
    # Epochs of 2 steps from step 10 on; the rate falls from 1e-3 to 0 over 40 steps.
    config = _config(actions_per_epoch=2, batch_size=8, learning_starts=10, lr=1e-3)
    learner = MultiDroneDDQN(2, 2, replace(config, lr_decay_steps=40), seed=0)
    _train(learner, 30, seed=1)  # the last update ran at env step 30: 1e-3 (1 - 30 / 40)
    assert [g["lr"] for o in learner.optimizers for g in o.param_groups] == pytest.approx([2.5e-4])
    _train(learner, 12, seed=2)  # past step 40: 0
    assert learner.optimizers[0].param_groups[0]["lr"] == 0.0


def _band_obs(k: np.ndarray) -> np.ndarray:
    """Observations whose channel-0 band ``k`` (rows 5k..5k+4) says "press k"."""
    obs = np.zeros((*k.shape, 2, 64, 64), dtype=np.float32)
    for idx in np.ndindex(k.shape):
        obs[idx][0, 5 * k[idx] : 5 * k[idx] + 5, :] = 1.0
        obs[idx][1, 30:34, 30:34] = 1.0
    return obs


@pytest.mark.parametrize("weights", ["shared", "independent"])
def test_identity_task_is_solved(weights: str) -> None:
    """One-step episodes; the observation shows which action earns reward 1.

    With independent weights drone d is paid for action (k + d) mod 12 instead, which
    only per-drone networks fed with their own drone's data can learn.
    """
    n, copies = 2, 8
    config = DDQNConfig(
        network="cpu",
        lr=1e-3,
        batch_size=32,
        learning_starts=64,
        actions_per_epoch=copies,  # one update per joint step of the 8 copies
        eps_end=0.5,  # off-policy: keep every action in the data
        eps_decay=100.0,
        replay_capacity=5_000,
        tau=0.05,
    )
    learner = MultiDroneDDQN(n, 2, config, weights=weights, seed=0)
    shift = np.arange(n) if weights == "independent" else np.zeros(n, dtype=int)
    rng = np.random.default_rng(1)
    eval_k = np.repeat(np.arange(12)[:, None], n, axis=1)  # (12 copies, N drones)
    eval_obs = _band_obs(eval_k)

    def accuracy() -> float:
        greedy = learner.q_values(eval_obs).argmax(axis=-1)
        return float(np.mean(greedy == (eval_k + shift) % 12))

    best = 0.0
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # robust on a busy machine (no OpenMP spin-waits)
    try:
        while learner.n_updates < 300 and best < 0.95:
            k = rng.integers(0, 12, (copies, n))
            obs = _band_obs(k)
            actions = learner.act(obs)
            rewards = (actions == (k + shift) % 12).astype(np.float32)
            ended = np.ones((copies, n))
            learner.observe(obs, actions, rewards, np.zeros_like(obs), ended, np.zeros_like(ended))
            if learner.maybe_update() is not None and learner.n_updates % 10 == 0:
                best = accuracy()
    finally:
        torch.set_num_threads(threads)
    assert best >= 0.95, f"greedy accuracy {best} after {learner.n_updates} updates"


def test_agents_import_only_numpy_torch_and_stdlib() -> None:
    allowed = {"numpy", "torch", "swarm_patrol"}
    stdlib = {
        "__future__", "argparse", "collections", "copy", "dataclasses", "hashlib", "json", "math",
        "os", "pathlib", "pickle", "re", "tempfile", "time", "typing",
    }  # fmt: skip
    for path in AGENTS_DIR.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                root = name.split(".")[0]
                assert root in allowed | stdlib, f"{path.name} imports {name}"
                # The agents, and the stdlib-only atomic writer and validators.
                if root == "swarm_patrol":
                    own = ("swarm_patrol.agents", "swarm_patrol.atomic", "swarm_patrol.checks")
                    assert name.startswith(own), f"{path.name} imports {name}"


def _scalar_obs(value: float) -> np.ndarray:
    """A (1, 1, 2, 64, 64) observation that encodes one number (to identify states)."""
    obs = np.zeros((1, 1, 2, 64, 64), dtype=np.float32)
    obs[..., 0, 0, 0] = value
    return obs


def test_a_warm_start_copies_one_shared_network_into_every_independent_one() -> None:
    source = MultiDroneDDQN(1, 2, _config(), weights="shared", seed=4)
    learner = MultiDroneDDQN(3, 2, _config(), weights="independent", seed=9)
    obs = _random_obs(np.random.default_rng(5), 3)
    want = source.q_values(obs[:, None])[:, 0]  # each drone's view through the one network
    assert not np.allclose(learner.q_values(obs), want)
    env_steps, replay_rng = learner.env_steps, learner.replays[1].rng.bit_generator.state
    learner.init_weights(source.state_dict(resumable=False))
    # Equal up to float rounding (vmapped stack vs one network); the weights are exact.
    np.testing.assert_allclose(learner.q_values(obs), want, rtol=1e-5, atol=1e-6)
    for k, v in learner.online.stacked.items():
        assert torch.equal(learner.target.stacked[k], v)
        assert all(torch.equal(v[g], source.online.stacked[k][0]) for g in range(3))
    # Nothing but the weights is taken.
    assert learner.env_steps == env_steps
    assert learner.replays[1].rng.bit_generator.state == replay_rng
    # The copies are separate parameters: an update of one leaves the others alone.
    _fill(learner, 20, seed=6, reward_sign=np.array([1.0, -1.0, 1.0]))
    learner.update()
    assert not all(torch.equal(v[0], v[1]) for v in learner.online.stacked.values())


def test_a_warm_start_refuses_weights_that_do_not_fit() -> None:
    learner = MultiDroneDDQN(2, 2, _config(), weights="independent", seed=0)
    three = MultiDroneDDQN(3, 2, _config(), weights="independent", seed=0).state_dict()
    with pytest.raises(ValueError, match="hold 3 networks; this learner has 2"):
        learner.init_weights(three)
    camera = MultiDroneDDQN(1, 5, _config(), seed=0).state_dict()
    with pytest.raises(ValueError, match=r"\(in_channels, n_actions, network\) = \(5, 12, 'cpu'\)"):
        learner.init_weights(camera)
    paper = MultiDroneDDQN(1, 2, _config(network="paper"), seed=0).state_dict(resumable=False)
    with pytest.raises(ValueError, match="'paper'"):
        learner.init_weights(paper)


def test_masked_acting_keeps_to_the_legal_actions() -> None:
    """Random actions are uniform over the legal ones, greedy ones the best legal one."""
    learner = MultiDroneDDQN(2, 2, _config(), seed=0)
    rng = np.random.default_rng(1)
    obs = _random_obs(rng, 500, 2)
    mask = np.zeros((500, 2, 12), dtype=np.int8)
    mask[:, 0, [1, 4, 7]] = 1
    mask[:, 1, 11] = 1
    explored = learner.act(obs, epsilon=1.0, action_mask=mask)
    assert set(explored[:, 0].tolist()) == {1, 4, 7} and set(explored[:, 1].tolist()) == {11}
    counts = np.bincount(explored[:, 0], minlength=12)[[1, 4, 7]]
    assert counts.min() > 130  # about 167 each
    q = learner.q_values(obs[:5])
    greedy = learner.act(obs[:5], epsilon=0.0, action_mask=mask[:5])
    best = np.array([1, 4, 7])[q[:, 0, [1, 4, 7]].argmax(axis=-1)]
    assert greedy[:, 0].tolist() == best.tolist() and greedy[:, 1].tolist() == [11] * 5
    with pytest.raises(ValueError, match="action_mask has shape"):
        learner.act(obs[:5], action_mask=mask[:4])
    with pytest.raises(ValueError, match="forbids every action"):
        learner.act(obs[:5], action_mask=np.zeros((5, 2, 12)))


def test_masks_reach_the_replay_with_their_states() -> None:
    """A transition stores the masks of its s and of its s' as bit fields, each drone's
    with its own transition; none given is every action."""
    learner = MultiDroneDDQN(2, 2, _config(), weights="independent", seed=0)
    now, after = np.zeros((3, 2, 12), int), np.zeros((3, 2, 12), int)
    for e in range(3):
        now[e, 0, e], now[e, 1, e + 3] = 1, 1
        after[e, :, 11 - e] = 1
    obs = np.zeros((3, 2, 2, 64, 64), dtype=np.float32)
    learner.observe(obs, np.zeros((3, 2), int), np.zeros((3, 2)), obs, np.zeros((3, 2)),
                    np.zeros((3, 2)), now, after)  # fmt: skip
    first, second = (memory.get(np.arange(3)) for memory in learner.replays)
    assert first.masks.tolist() == [1 << 0, 1 << 1, 1 << 2]
    assert second.masks.tolist() == [1 << 3, 1 << 4, 1 << 5]
    assert first.next_masks.tolist() == second.next_masks.tolist() == [1 << 11, 1 << 10, 1 << 9]
    plain = MultiDroneDDQN(1, 2, _config(), seed=0)
    plain.observe(_scalar_obs(0.0), np.array([[0]]), np.array([[1.0]]), _scalar_obs(0.1),
                  np.array([[0]]), np.array([[0]]))  # fmt: skip
    assert plain.replays[0].get(np.arange(1)).next_masks.tolist() == [0xFFFF]


def _step(n: int = 2, e: int = 3) -> dict[str, np.ndarray]:
    """A valid joint step of E copies and N drones, as observe's keyword arguments."""
    obs = np.zeros((e, n, 2, 64, 64), dtype=np.float32)
    zeros = np.zeros((e, n))
    return {
        "obs": obs, "actions": np.zeros((e, n), int), "rewards": zeros, "next_obs": obs.copy(),
        "terminations": zeros, "truncations": zeros, "action_mask": np.ones((e, n, 12)),
        "next_action_mask": np.ones((e, n, 12)),
    }  # fmt: skip


def _drone_1_forbids_all() -> np.ndarray:
    mask = np.ones((3, 2, 12))
    mask[:, 1] = 0
    return mask


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("obs", np.zeros((3, 2, 3, 64, 64)), r"obs must have shape \(N, ...\) or \(E, N, ...\)"),
        ("next_obs", np.zeros((2, 2, 2, 64, 64)), r"next_obs must have shape \(3, 2, 2, 64, 64\)"),
        ("actions", np.zeros((2, 2), int), r"actions must have shape \(3, 2\)"),
        ("actions", np.full((3, 2), 0.5), r"actions must be integers in \[0, 12\), got float64"),
        ("actions", np.array([[0, 12]] * 3), r"actions must be integers in \[0, 12\), got values"),
        ("actions", np.array([[0, -1]] * 3), r"actions must be integers in \[0, 12\)"),
        ("rewards", np.array([[0.0, np.nan]] * 3), "rewards must be finite"),
        ("rewards", np.zeros((3, 3)), r"rewards must have shape \(N, ...\)"),
        ("terminations", np.zeros(4), r"terminations must have shape \(N, ...\)"),
        ("truncations", np.zeros((1, 2)), r"truncations must have shape \(3, 2\) like actions"),
        ("action_mask", np.ones((3, 2, 11)), r"action_mask must have shape .* \(12,\)"),
        (
            "action_mask",
            _drone_1_forbids_all(),
            r"^masks \(the actions legal in s\) must be",
        ),
        (
            "next_action_mask",
            _drone_1_forbids_all(),
            r"^next_masks \(the actions legal in s'\)",
        ),
    ],
)
@pytest.mark.parametrize("weights", ["shared", "independent"])
def test_observe_names_each_bad_array_and_stores_nothing(
    weights: str, field: str, value: np.ndarray, match: str
) -> None:
    """Every array is checked before anything is stored, so a bad one (where it can, only
    drone 1's) leaves every replay as it was, with independent weights too."""
    learner = MultiDroneDDQN(2, 2, _config(), weights=weights, seed=0)
    with pytest.raises(ValueError, match=match):
        learner.observe(**{**_step(), field: value})
    assert all(len(memory) == 0 for memory in learner.replays) and learner.env_steps == 0
    learner.observe(**_step())
    assert sum(len(memory) for memory in learner.replays) == 6 and learner.env_steps == 3


def test_replay_add_gives_the_same_errors_for_the_same_arrays() -> None:
    """ReplayMemory.add and observe share one check: the same bad array, the same error."""
    memory = MultiDroneDDQN(1, 2, _config(), seed=0).replays[0]
    obs = np.zeros((3, 2, 64, 64), dtype=np.float32)
    good = (obs, np.zeros(3, int), np.zeros(3), obs, np.zeros(3))
    for index, value, match in (
        (1, np.full(3, 12), r"actions must be integers in \[0, 12\)"),
        (2, np.array([0.0, np.inf, 0.0]), "rewards must be finite"),
        (4, np.zeros(2), r"dones must have shape \(3,\)"),
    ):
        args = list(good)
        args[index] = value
        with pytest.raises(ValueError, match=match):
            memory.add(*args)
    with pytest.raises(ValueError, match=r"^masks \(the actions legal in s\) must be"):
        memory.add(*good, masks=np.array([1, 0, 1]))
    assert len(memory) == 0


def test_update_folds_the_learners_constant_channels(monkeypatch: pytest.MonkeyPatch) -> None:
    """The loss folds the channels the learner was built with (its replay's layout)."""
    import swarm_patrol.agents.learner as learner_module

    seen = []
    real = learner_module.gradient_step

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(args[5:])
        return real(*args, **kwargs)

    monkeypatch.setattr(learner_module, "gradient_step", spy)
    learner = MultiDroneDDQN(1, 5, _config(), seed=0, constant_channels=(4, 2, 3))
    assert learner.constant_channels == (2, 3, 4) and learner.binary_channels == (1,)
    obs = np.zeros((16, 1, 5, 64, 64), dtype=np.float32)
    obs[..., 2:, :, :] = 0.25
    zeros = np.zeros((16, 1))
    learner.observe(obs, zeros.astype(int), zeros, obs, zeros, zeros)
    learner.update()
    assert seen == [((2, 3, 4),)]


def test_the_replay_channels_are_recorded_and_checked_on_load() -> None:
    learner = MultiDroneDDQN(1, 6, _config(), seed=0, constant_channels=(3, 4, 5),
                             binary_channels=(1,))  # fmt: skip
    assert learner.replays[0].dense_channels == (0, 2)
    state = learner.state_dict()
    assert state["constant_channels"] == [3, 4, 5] and state["binary_channels"] == [1]
    assert learner.state_dict(resumable=False)["constant_channels"] == [3, 4, 5]
    resumed = MultiDroneDDQN.from_state_dict(state)
    assert (resumed.constant_channels, resumed.binary_channels) == ((3, 4, 5), (1,))
    assert resumed.replays[0].dense_channels == (0, 2)
    other = MultiDroneDDQN(1, 6, _config(), seed=0, constant_channels=(3, 4, 5))
    assert other.binary_channels == (1, 2)  # the default: all but 0 and the constant ones
    with pytest.raises(ValueError, match=r"replay channels \(constant, binary\)"):
        other.load_state_dict(state)
    with pytest.raises(ValueError, match="learner version 1"):
        learner.load_state_dict({**state, "version": 1})
    with pytest.raises(ValueError, match=r"constant_channels must be ints in \[0, 6\)"):
        MultiDroneDDQN(1, 6, _config(), constant_channels=(6,))
    with pytest.raises(ValueError, match="both binary and constant"):
        MultiDroneDDQN(1, 6, _config(), constant_channels=(3,), binary_channels=(1, 3))
