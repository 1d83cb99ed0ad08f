"""PQN (swarm_patrol.agents.pqn): Q(lambda) targets by hand, a task it must solve,
determinism, resume, checkpoints and refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from swarm_patrol.agents import (
    DDQNConfig,
    MultiDroneDDQN,
    MultiDronePQN,
    Policy,
    PQNConfig,
    q_lambda_returns,
)

# ------------------------------------------------------------------ Q(lambda) by hand


def returns(rewards, values, terminations=(0, 0, 0), ends=(0, 0, 0), gamma=0.5, lam=0.5):
    column = lambda x: torch.tensor(x, dtype=torch.float32)[:, None]  # noqa: E731
    out = q_lambda_returns(
        column(rewards), column(values), column(terminations), column(ends), gamma, lam
    )
    return out[:, 0].tolist()


def test_q_lambda_returns_match_the_recursion_worked_by_hand() -> None:
    # G2 = 3 + .5 * 30 = 18; G1 = 2 + .5 (.5 * 18 + .5 * 20) = 11.5;
    # G0 = 1 + .5 (.5 * 11.5 + .5 * 10) = 6.375.
    assert returns([1, 2, 3], [10, 20, 30]) == pytest.approx([6.375, 11.5, 18.0])


def test_lambda_zero_is_the_one_step_target_and_one_the_bootstrapped_return() -> None:
    assert returns([1, 2, 3], [10, 20, 30], lam=0.0) == pytest.approx([6.0, 12.0, 18.0])
    # lambda = 1: 1 + .5 * 2 + .25 * 3 + .125 * 30 = 6.5.
    assert returns([1, 2, 3], [10, 20, 30], lam=1.0) == pytest.approx([6.5, 11.0, 18.0])


def test_an_episode_end_cuts_the_return_and_a_termination_stops_the_bootstrap() -> None:
    # Truncated after step 1: G1 = 2 + .5 * 20 = 12 (it bootstraps from its own last
    # observation, not from step 2, which belongs to the next episode); G0 = 6.5.
    assert returns([1, 2, 3], [10, 20, 30], ends=(0, 1, 0)) == pytest.approx([6.5, 12.0, 18.0])
    # Terminated after step 1: G1 = 2; G0 = 1 + .5 (.5 * 2 + .5 * 10) = 4.
    cut = returns([1, 2, 3], [10, 20, 30], terminations=(0, 1, 0), ends=(0, 1, 0))
    assert cut == pytest.approx([4.0, 2.0, 18.0])


# ------------------------------------------------------------------ a task to solve

#: The network, one small batch and a quick schedule: the tests run in seconds.
QUICK = DDQNConfig(network="cpu_ln", batch_size=32, lr=1e-3, eps_decay=300.0, gamma=0.5)


def bandit_obs(states: np.ndarray) -> np.ndarray:
    """``(E, 1, 2, 64, 64)``: channel 0 shows the state (0 or 1), channel 1 is blank."""
    obs = np.zeros((len(states), 1, 2, 64, 64), dtype=np.float32)
    obs[:, 0, 0] = states[:, None, None]
    return obs


def play(learner: MultiDronePQN, rounds: int, seed: int = 0) -> list[dict[str, float]]:
    """A two-state contextual bandit: action 3 pays 1 in state 0, action 8 in state 1."""
    rng = np.random.default_rng(seed)
    infos = []
    states = rng.integers(0, 2, 8)
    for t in range(rounds * learner.pqn.rollout_steps):
        obs = bandit_obs(states)
        actions = learner.act(obs)
        rewards = (actions[:, 0] == np.where(states == 1, 8, 3)).astype(np.float32)[:, None]
        states = rng.integers(0, 2, 8)
        last = (t + 1) % learner.pqn.rollout_steps == 0
        learner.observe(
            obs, actions, rewards, bandit_obs(states), np.zeros((8, 1)), np.full((8, 1), last)
        )
        info = learner.maybe_update()
        if info is not None:
            infos.append(info)
    return infos


def test_pqn_learns_the_best_action_of_each_state() -> None:
    learner = MultiDronePQN(1, 2, QUICK, PQNConfig(rollout_steps=4, epochs=4), seed=0)
    infos = play(learner, rounds=60)
    assert len(infos) == 60 and learner.n_updates == 60 * 4  # 32 samples: 1 batch x 4 epochs
    greedy = learner.act(bandit_obs(np.array([0, 1])), epsilon=0.0)[:, 0]
    assert greedy.tolist() == [3, 8]
    q = learner.q_values(bandit_obs(np.array([0, 1])))[:, 0]
    # The values of a bandit at gamma = 0.5 under the greedy policy: 1 + .5 V', V' near 2.
    assert q[0, 3] == pytest.approx(2.0, abs=0.5) and q[1, 8] == pytest.approx(2.0, abs=0.5)


def test_the_exploration_ladder_leaves_the_last_copies_greedy() -> None:
    # A constant epsilon of 0.5: without the ladder every copy takes a random action half
    # the time; with a spread of 40 the last copy's rate is 0.5 ** 41, so it never does.
    flat = dataclasses.replace(QUICK, eps_start=0.5, eps_end=0.5)
    obs = bandit_obs(np.zeros(8))
    for spread, first, last in ((0.0, 0.5, 0.5), (40.0, 0.5, 0.0)):
        learner = MultiDronePQN(1, 2, dataclasses.replace(flat, eps_ladder=spread), seed=0)
        greedy = learner.act(obs, epsilon=0.0)
        off = np.mean([learner.act(obs) != greedy for _ in range(400)], axis=0)[:, 0]
        # A random action is greedy's own one time in twelve: off-greedy 11/12 of the rate.
        assert off[0] == pytest.approx(first * 11 / 12, abs=0.08)
        assert off[-1] == pytest.approx(last * 11 / 12, abs=0.08)


def test_same_seed_same_weights_and_the_state_resumes_exactly() -> None:
    config = PQNConfig(rollout_steps=4, epochs=2)
    a, b = (MultiDronePQN(1, 2, QUICK, config, seed=3) for _ in range(2))
    play(a, rounds=5)
    play(b, rounds=5)
    for k, v in a.online.stacked_state().items():
        assert torch.equal(v, b.online.stacked_state()[k]), k
    # Resume b into a fresh learner and go on: the same as a going on.
    c = MultiDronePQN(1, 2, QUICK, config, seed=99)
    c.load_state_dict(b.state_dict())
    play(a, rounds=3, seed=1)
    play(c, rounds=3, seed=1)
    assert (a.env_steps, a.n_updates) == (c.env_steps, c.n_updates)
    for k, v in a.online.stacked_state().items():
        assert torch.equal(v, c.online.stacked_state()[k]), k


def test_the_optimisers_follow_the_learning_rate_schedule_and_resume_on_it() -> None:
    # 8 copies x 4 steps = 32 env steps a rollout; the rate falls from 1e-3 to 0 over 320.
    config = dataclasses.replace(QUICK, lr_decay_steps=320)
    a = MultiDronePQN(1, 2, config, PQNConfig(rollout_steps=4, epochs=1), seed=0)
    play(a, rounds=3)  # the third update ran at env step 96: 1e-3 (1 - 96 / 320)
    assert a.optimizers[0].param_groups[0]["lr"] == pytest.approx(7e-4)
    b = MultiDronePQN(1, 2, config, PQNConfig(rollout_steps=4, epochs=1), seed=5)
    b.load_state_dict(a.state_dict())
    play(a, rounds=2, seed=1)
    play(b, rounds=2, seed=1)
    assert b.optimizers[0].param_groups[0]["lr"] == pytest.approx(5e-4)  # env step 160
    for k, v in a.online.stacked_state().items():
        assert torch.equal(v, b.online.stacked_state()[k]), k
    play(a, rounds=10, seed=2)  # past step 320: the weights no longer move
    before = {k: v.clone() for k, v in a.online.stacked_state().items()}
    play(a, rounds=1, seed=3)
    assert all(torch.equal(v, a.online.stacked_state()[k]) for k, v in before.items())


def test_independent_weights_fit_each_drone_on_its_own_samples() -> None:
    learner = MultiDronePQN(
        2, 2, QUICK, PQNConfig(rollout_steps=2, epochs=1), weights="independent", seed=0
    )
    obs = np.zeros((4, 2, 2, 64, 64), dtype=np.float32)
    before = {k: v.clone() for k, v in learner.online.stacked_state().items()}
    for _ in range(2):
        # Only drone 1 is rewarded: drone 0's targets are its own values, drone 1's are not.
        learner.observe(obs, np.zeros((4, 2), int), np.array([[0.0, 5.0]] * 4), obs,
                        np.zeros((4, 2)), np.zeros((4, 2)))  # fmt: skip
    info = learner.maybe_update()
    assert info is not None and info["updates"] == 1.0
    after = learner.online.stacked_state()
    moved = [not torch.equal(before[k][g], after[k][g]) for g in range(2) for k in before]
    assert any(moved)
    q = learner.q_values(obs[:1])[0]
    assert q[1, 0] > q[0, 0]


def test_advantage_learning_takes_alpha_times_the_action_gap_off_each_return() -> None:
    """With one-step returns (lambda 0) and gamma 0, a return is r - alpha (max_b Q(s, b) -
    Q(s, a)), the Q-values those of the network that flew the rollout."""
    config = dataclasses.replace(QUICK, gamma=0.0, advantage_alpha=0.5, lr=1e-12)
    learner = MultiDronePQN(1, 2, config, PQNConfig(q_lambda=0.0, rollout_steps=1), seed=0)
    obs = np.random.default_rng(1).random((3, 1, 2, 64, 64), dtype=np.float32)
    q = learner.q_values(obs)[:, 0]
    actions = np.array([[0], [5], [int(q[2].argmax())]])
    mask = np.ones((3, 1, 12))
    mask[0, 0, 1:] = 0  # drone of copy 0 may only take action 0: its gap is 0
    learner.observe(obs, actions, np.ones((3, 1)), obs, np.zeros((3, 1)), np.ones((3, 1)), mask)
    gaps = learner._rollout.gaps[0][:, 0].numpy()
    expected = [0.0, q[1].max() - q[1, 5], 0.0]
    assert np.allclose(gaps, expected, atol=1e-5) and expected[1] > 0


# ------------------------------------------------------------------ persistence, errors


def test_a_pqn_checkpoint_is_a_policy_and_refuses_to_resume_a_ddqn_state() -> None:
    learner = MultiDronePQN(1, 2, QUICK, seed=0)
    state = learner.state_dict()
    assert state["algo"] == "pqn" and state["pqn"] == PQNConfig().to_dict()
    policy = Policy.from_state(learner.state_dict(resumable=False))
    obs = {"drone_0": np.random.default_rng(0).random((2, 64, 64), dtype=np.float32)}
    expected = learner.q_values(obs["drone_0"][None])[0]
    assert np.allclose(policy.q_values(obs)["drone_0"], expected, atol=1e-6)
    ddqn = MultiDroneDDQN(1, 2, QUICK, seed=0)
    with pytest.raises(ValueError, match="'ddqn' learner"):
        learner.load_state_dict(ddqn.state_dict())
    with pytest.raises(ValueError, match="version"):
        ddqn.load_state_dict(state)
    with pytest.raises(ValueError, match="policy weights"):
        learner.load_state_dict(learner.state_dict(resumable=False))
    # A warm start from a Double DQN network of the same kind is allowed.
    learner.init_weights(ddqn.state_dict())
    assert np.array_equal(
        learner.q_values(obs["drone_0"][None]), ddqn.q_values(obs["drone_0"][None])
    )


def test_no_checkpoint_inside_a_rollout_and_one_shape_per_rollout() -> None:
    learner = MultiDronePQN(1, 2, QUICK, PQNConfig(rollout_steps=4), seed=0)
    obs = np.zeros((1, 2, 64, 64), dtype=np.float32)
    learner.observe(obs, [0], [0.0], obs, [0], [0])
    with pytest.raises(RuntimeError, match="rollout of 1 steps is in progress"):
        learner.state_dict()
    with pytest.raises(ValueError, match=r"observe\(\) got \(2, 1\)"):
        learner.observe(np.zeros((2, 1, 2, 64, 64)), [[0], [0]], [[0.0], [0.0]],
                        np.zeros((2, 1, 2, 64, 64)), [[0], [0]], [[0], [0]])  # fmt: skip


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("q_lambda", 1.5, "q_lambda"),
        ("rollout_steps", 0, "rollout_steps"),
        ("epochs", True, "epochs"),
    ],
)
def test_pqn_config_names_a_bad_value(field: str, value: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PQNConfig(**{field: value})
    with pytest.raises(ValueError, match="no fields"):
        PQNConfig.from_dict({"lambda": 0.5})
