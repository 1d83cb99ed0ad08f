"""Double DQN pieces: targets (eq. 11-12), soft update (eq. 13), epsilon, config."""

from __future__ import annotations

import itertools
import json
import math

import pytest
import torch
from torch import nn

from swarm_patrol.agents.ddqn import (
    DDQNConfig,
    advantage_correction,
    ddqn_loss,
    double_dqn_target,
    epsilon_at,
    gradient_step,
    make_adam,
    soft_update_,
    td_loss,
)
from swarm_patrol.agents.exploration import epsilon_ladder
from swarm_patrol.agents.replay import ReplaySample


class TableQ(nn.Module):
    """Q(s, .) = table[s], with the state id stored in pixel (0, 0, 0)."""

    def __init__(self, table: list[list[float]]) -> None:
        super().__init__()
        self.table = nn.Parameter(torch.tensor(table))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.table[obs[:, 0, 0, 0].long()]


def _states(ids: list[int]) -> torch.Tensor:
    obs = torch.zeros(len(ids), 1, 64, 64)
    obs[:, 0, 0, 0] = torch.tensor(ids, dtype=torch.float32)
    return obs


def test_double_target_by_hand() -> None:
    q_online_next = torch.tensor([[1.0, 3.0, 2.0], [0.0, 0.0, 9.0]])
    q_target_next = torch.tensor([[5.0, 1.0, 4.0], [7.0, 8.0, 6.0]])
    rewards = torch.tensor([0.5, 1.0])
    dones = torch.tensor([0.0, 0.0])
    # Online argmax: action 1 then 2; the target net values them 1 and 6 (its own maxima,
    # 5 and 8, would be eq. 11's).
    y_double = double_dqn_target(q_online_next, q_target_next, rewards, dones, 0.5)
    assert y_double.tolist() == [0.5 + 0.5 * 1.0, 1.0 + 0.5 * 6.0]
    # A terminal s' gives the reward alone.
    done = torch.tensor([1.0, 1.0])
    assert double_dqn_target(q_online_next, q_target_next, rewards, done, 0.5).tolist() == [0.5, 1]


def test_advantage_learning_lowers_the_targets_of_the_other_actions_by_hand() -> None:
    q_target = torch.tensor([[4.0, 1.0, 3.0], [2.0, 7.0, 7.0]])
    # Row 0 took action 1 (gap 4 - 1 = 3), row 1 action 2 (tied with the maximum: 0).
    got = advantage_correction(q_target, torch.tensor([1, 2]), 0.5)
    assert got.tolist() == [1.5, 0.0]
    online, target, batch = _two_transitions()
    with torch.no_grad():
        target.table[0] = torch.tensor([4.0, 1.0])  # s_0 took action 1: gap 3
        target.table[1] = torch.tensor([2.0, 7.0])  # s_1 took action 0: gap 5
    # Eq. 12's targets 6 and 2 (as in the test below) less 0.5 x 3 and 0.5 x 5.
    loss, _ = ddqn_loss(online, target, batch, DDQNConfig(gamma=0.5, advantage_alpha=0.5))
    assert loss.item() == ((2 - 4.5) ** 2 + (0 - (-0.5)) ** 2) / 2
    assert ddqn_loss(online, target, batch, DDQNConfig(gamma=0.5))[0].item() == 10.0


def _two_transitions() -> tuple[TableQ, TableQ, ReplaySample]:
    """Online and target tables and a batch of two transitions: states 0 and 1 are s,
    states 2 and 3 are s'; the second s' is terminal."""
    online = TableQ([[1.0, 2.0], [0.0, 4.0], [3.0, 1.0], [0.0, 2.0]])
    target = TableQ([[0.0, 0.0], [0.0, 0.0], [10.0, 20.0], [30.0, 5.0]])
    batch = ReplaySample(
        obs=_states([0, 1]),
        actions=torch.tensor([1, 0]),
        rewards=torch.tensor([1.0, 2.0]),
        next_obs=_states([2, 3]),
        dones=torch.tensor([0.0, 1.0]),
    )
    return online, target, batch


def test_ddqn_loss_uses_online_argmax_and_target_values() -> None:
    online, target, batch = _two_transitions()
    config = DDQNConfig(gamma=0.5)
    loss, q_taken = ddqn_loss(online, target, batch, config)
    # Q(s, a) = [2, 0]; argmax_online(s'_0) = 0, valued 10 by the target: y = 1 + 5 = 6;
    # s'_1 is terminal: y = 2. MSE = ((2 - 6)^2 + (0 - 2)^2) / 2 = 10.
    assert q_taken.tolist() == [2.0, 0.0]
    assert loss.item() == 10.0  # (the target net's own max, 20, would give 11 for y_0)
    # The target network receives no gradient.
    loss.backward()
    assert target.table.grad is None and online.table.grad is not None


def test_gradient_step_clips_and_reports() -> None:
    online = TableQ([[0.0, 0.0]])
    target = TableQ([[0.0, 0.0]])
    batch = ReplaySample(
        _states([0]), torch.tensor([0]), torch.tensor([100.0]), _states([0]), torch.tensor([1.0])
    )
    opt = torch.optim.SGD(online.parameters(), lr=1.0)
    info = gradient_step(online, target, opt, batch, DDQNConfig(grad_clip=1.0))
    # dL/dQ = 2 (0 - 100) = -200; clipped to norm 1, so one SGD step moves Q by 1.
    assert info["grad_norm"] == pytest.approx(200.0)
    assert online.table[0, 0].item() == pytest.approx(1.0, abs=1e-5)
    assert info["loss"] == 10_000.0


def test_soft_update_exact_values() -> None:
    target = [torch.tensor([0.0, 1.0, 2.0]), torch.tensor([[8.0]])]
    online = [torch.tensor([4.0, 5.0, 6.0]), torch.tensor([[0.0]])]
    soft_update_(target, online, 0.25)
    assert target[0].tolist() == [1.0, 2.0, 3.0]
    assert target[1].tolist() == [[6.0]]
    soft_update_(target, online, 1.0)  # alpha = 1 is a hard copy
    assert target[0].tolist() == [4.0, 5.0, 6.0]


def test_losses() -> None:
    q, y = torch.tensor([0.0, 0.0]), torch.tensor([0.5, 3.0])
    assert td_loss(q, y, "mse").item() == (0.25 + 9.0) / 2
    assert td_loss(q, y, "huber", 1.0).item() == (0.5 * 0.25 + (3.0 - 0.5)) / 2


def test_epsilon_schedule_values() -> None:
    assert epsilon_at(0, 1.0, 0.05, 100.0) == 1.0
    assert epsilon_at(100, 1.0, 0.05, 100.0) == pytest.approx(0.05 + 0.95 / math.e)
    assert epsilon_at(10_000, 1.0, 0.05, 100.0) == pytest.approx(0.05)
    values = [epsilon_at(t, 1.0, 0.1, 50.0) for t in range(0, 500, 10)]
    assert all(a > b for a, b in itertools.pairwise(values))
    config = DDQNConfig(eps_start=0.5, eps_end=0.0, eps_decay=10.0)
    assert config.epsilon(10) == pytest.approx(0.5 / math.e)


def test_epsilon_ladder_values_by_hand() -> None:
    # Copy i of 3 at 0.25 ** (1 + 2 i / 2): 0.25, 0.0625, 0.015625.
    assert epsilon_ladder(0.25, 3, 2.0)[:, 0].tolist() == [0.25, 0.0625, 0.015625]
    assert epsilon_ladder(0.25, 1, 2.0).tolist() == [[0.25]]  # one copy: the schedule's
    assert epsilon_ladder(1.0, 4, 7.0)[:, 0].tolist() == [1.0] * 4  # the first steps: random


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("gamma", 1.5, r"DDQNConfig.gamma must be a number in \[0.0, 1.0\], got 1.5"),
        ("lr", 0.0, r"DDQNConfig.lr must be a number in \(0.0"),
        ("lr_decay_steps", 0, r"DDQNConfig.lr_decay_steps must be an int >= 1, got 0"),
        ("batch_size", 0, r"DDQNConfig.batch_size must be an int >= 1, got 0"),
        ("batch_size", 32.0, r"batch_size must be an int"),
        ("tau", 0.0, r"DDQNConfig.tau must be a number in \(0.0, 1.0\]"),
        ("loss", "l1", r"DDQNConfig.loss must be one of \('mse', 'huber'\), got 'l1'"),
        ("network", "big", r"DDQNConfig.network must be one of"),
        ("grad_clip", -1.0, r"DDQNConfig.grad_clip"),
        ("eps_end", 2.0, r"DDQNConfig.eps_end must be a number in \[0.0, 1.0\]"),
        ("eps_decay", 0, r"DDQNConfig.eps_decay"),
        ("eps_ladder", -1.0, r"DDQNConfig.eps_ladder must be a number in \[0.0"),
        ("actions_per_epoch", 0, r"DDQNConfig.actions_per_epoch must be an int >= 1"),
        ("learning_starts", -1, r"DDQNConfig.learning_starts"),
        ("advantage_alpha", -0.1, r"DDQNConfig.advantage_alpha must be a number in \[0.0"),
        ("advantage_alpha", 1.0, r"DDQNConfig.advantage_alpha must be < 1"),
    ],
)
def test_config_validation_names_field_value_and_range(field: str, value, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DDQNConfig(**{field: value})


def test_config_is_frozen_and_round_trips_through_json() -> None:
    config = DDQNConfig(network="cpu", grad_clip=None, advantage_alpha=0.5)
    with pytest.raises(AttributeError):
        config.gamma = 0.5  # type: ignore[misc]
    text = json.dumps(config.to_dict())
    assert DDQNConfig.from_dict(json.loads(text)) == config
    assert DDQNConfig.from_dict(DDQNConfig().to_dict()) == DDQNConfig()
    assert DDQNConfig().actions_per_epoch == 20  # the paper's epoch
    with pytest.raises(ValueError, match="no fields"):
        DDQNConfig.from_dict({"gama": 0.9})
    # Missing fields take their defaults; retired ones are unknown fields, not ignored.
    assert DDQNConfig.from_dict({"gamma": 0.5}) == DDQNConfig(gamma=0.5)
    retired = (
        "target", "n_step", "teacher_weight", "teacher_margin", "lr_end",
        "fold_constant_channels", "replay_binary_channels", "replay_constant_channels",
    )  # fmt: skip
    for name in retired:
        with pytest.raises(ValueError, match=rf"no fields \['{name}'\]"):
            DDQNConfig.from_dict({**DDQNConfig().to_dict(), name: None})


def test_learning_rate_falls_linearly_to_zero_by_hand() -> None:
    assert DDQNConfig(lr=0.4).learning_rate(10**9) == 0.4  # no schedule: constant
    decaying = DDQNConfig(lr=0.4, lr_decay_steps=1000)
    rates = [decaying.learning_rate(t) for t in (0, 250, 500, 1000, 5000)]
    assert rates == pytest.approx([0.4, 0.3, 0.2, 0.0, 0.0])


def test_make_adam_fused_or_fallback() -> None:
    p = nn.Parameter(torch.zeros(3))
    opt = make_adam([p], 1e-3, fused=True)
    assert opt.defaults["lr"] == 1e-3
    assert make_adam([p], 1e-3, fused=False).defaults["fused"] in (None, False)


def test_ddqn_loss_folds_the_given_constant_channels() -> None:
    # Camera channels are constant planes; the loss folds them into conv1's bias. The
    # folded loss matches the convolved one, and (the proof that the fold is what runs)
    # ignores a plane's other pixels, which the convolution would see.
    from swarm_patrol.agents.networks import make_q_network

    torch.manual_seed(1)
    online, target = make_q_network("cpu", 5), make_q_network("cpu", 5)
    g = torch.Generator().manual_seed(2)

    def observations() -> torch.Tensor:
        obs = torch.rand(6, 5, 64, 64, generator=g)
        obs[:, 2:] = torch.rand(6, 3, 1, 1, generator=g)
        return obs

    batch = ReplaySample(
        obs=observations(),
        actions=torch.arange(6) % 12,
        rewards=torch.rand(6, generator=g),
        next_obs=observations(),
        dones=torch.tensor([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
    )
    config = DDQNConfig(network="cpu")
    folded, q_folded = ddqn_loss(online, target, batch, config, (2, 3, 4))
    convolved, q_convolved = ddqn_loss(online, target, batch, config)
    torch.testing.assert_close(folded, convolved, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(q_folded, q_convolved, rtol=1e-4, atol=1e-6)

    varied = batch._replace(obs=batch.obs.clone(), next_obs=batch.next_obs.clone())
    varied.obs[:, 2, 8:, 8:] += 1.0
    varied.next_obs[:, 3, :, 8:] += 1.0
    assert torch.equal(ddqn_loss(online, target, varied, config, (2, 3, 4))[0], folded)
    assert not torch.equal(ddqn_loss(online, target, varied, config)[0], convolved)


def test_ddqn_loss_bootstraps_over_the_legal_actions_by_hand() -> None:
    """Masks in the batch restrict the target's choice at s' (and advantage learning's
    max at s) to the legal actions; masks that allow every action change nothing."""
    online, target, batch = _two_transitions()
    config = DDQNConfig(gamma=0.5)
    everything = batch._replace(masks=torch.tensor([3, 3]), next_masks=torch.tensor([3, 3]))
    assert torch.equal(
        ddqn_loss(online, target, everything, config)[0],
        ddqn_loss(online, target, batch, config)[0],
    )
    # s'_0 allows only action 1 (bit 1): eq. 12 takes it (online 1, target 20): y_0 = 11.
    only_1 = batch._replace(next_masks=torch.tensor([2, 3]))
    loss, _ = ddqn_loss(online, target, only_1, config)
    assert loss.item() == ((2 - 11) ** 2 + (0 - 2) ** 2) / 2
    # Advantage learning: s_0's values (4, 1), it took action 1; with action 0 illegal
    # at s_0 the max is 1 and the gap 0, so y_0 stays eq. 12's 6.
    with torch.no_grad():
        target.table[0] = torch.tensor([4.0, 1.0])
        target.table[1] = torch.tensor([2.0, 7.0])
    al = DDQNConfig(gamma=0.5, advantage_alpha=0.5)
    masked = batch._replace(masks=torch.tensor([2, 3]))
    assert ddqn_loss(online, target, masked, al)[0].item() == ((2 - 6) ** 2 + 0.5**2) / 2
    got = advantage_correction(
        torch.tensor([[4.0, 1.0, 3.0]]), torch.tensor([1]), 0.5, torch.tensor([[False, True, True]])
    )
    assert got.tolist() == [1.0]  # max over actions 1 and 2 is 3: 0.5 x (3 - 1)
