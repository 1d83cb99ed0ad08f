"""Double DQN pieces: targets (eq. 11-12), soft update (eq. 13), epsilon, config."""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import replace as dataclasses_replace

import pytest
import torch
from torch import nn

from swarm_patrol.agents.ddqn import (
    DDQNConfig,
    advantage_correction,
    cap_values,
    clipped_double_target,
    ddqn_loss,
    double_dqn_target,
    epsilon_at,
    gradient_step,
    make_adam,
    margin_loss,
    max_target,
    soft_update_,
    td_loss,
)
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


def test_double_target_differs_from_max_target_by_hand() -> None:
    q_online_next = torch.tensor([[1.0, 3.0, 2.0], [0.0, 0.0, 9.0]])
    q_target_next = torch.tensor([[5.0, 1.0, 4.0], [7.0, 8.0, 6.0]])
    rewards = torch.tensor([0.5, 1.0])
    dones = torch.tensor([0.0, 0.0])
    # Online argmax: action 1 then 2; the target net values them 1 and 6.
    y_double = double_dqn_target(q_online_next, q_target_next, rewards, dones, 0.5)
    assert y_double.tolist() == [0.5 + 0.5 * 1.0, 1.0 + 0.5 * 6.0]
    y_max = max_target(q_target_next, rewards, dones, 0.5)
    assert y_max.tolist() == [0.5 + 0.5 * 5.0, 1.0 + 0.5 * 8.0]
    # A terminal s' gives the reward alone in both rules.
    done = torch.tensor([1.0, 1.0])
    assert double_dqn_target(q_online_next, q_target_next, rewards, done, 0.5).tolist() == [0.5, 1]


def test_clipped_target_takes_the_smaller_value_of_the_online_choice_by_hand() -> None:
    q_online_next = torch.tensor([[1.0, 3.0, 2.0], [0.0, 0.0, 9.0]])
    q_target_next = torch.tensor([[5.0, 1.0, 4.0], [7.0, 8.0, 16.0]])
    rewards = torch.tensor([0.5, 1.0])
    # Online argmax: action 1 (online 3, target 1) then 2 (online 9, target 16).
    y = clipped_double_target(q_online_next, q_target_next, rewards, torch.zeros(2), 0.5)
    assert y.tolist() == [0.5 + 0.5 * 1.0, 1.0 + 0.5 * 9.0]
    # Never above eq. 12's target, equal to it where the target net values a* lower.
    y_double = double_dqn_target(q_online_next, q_target_next, rewards, torch.zeros(2), 0.5)
    assert y.tolist()[0] == y_double.tolist()[0] and y.tolist()[1] < y_double.tolist()[1]
    assert clipped_double_target(
        q_online_next, q_target_next, rewards, torch.ones(2), 0.5
    ).tolist() == [0.5, 1.0]


def test_every_target_caps_its_bootstrap_at_the_ceiling_by_hand() -> None:
    q_online_next = torch.tensor([[1.0, 3.0, 2.0], [0.0, 0.0, 9.0]])
    q_target_next = torch.tensor([[5.0, 1.0, 4.0], [7.0, 8.0, 16.0]])
    rewards, alive = torch.tensor([0.5, 1.0]), torch.zeros(2)
    ceilings = torch.tensor([0.5, math.inf])
    # Eq. 12 values a* = 1, 2 at 1 and 16; capped: min(1, 0.5) and 16 (no bound).
    y = double_dqn_target(q_online_next, q_target_next, rewards, alive, 0.5, ceilings)
    assert y.tolist() == [0.5 + 0.5 * 0.5, 1.0 + 0.5 * 16.0]
    # Eq. 11's maxima 5 and 16, capped at 0.5 and not at all.
    y = max_target(q_target_next, rewards, alive, 0.5, ceilings)
    assert y.tolist() == [0.5 + 0.5 * 0.5, 1.0 + 0.5 * 16.0]
    # The clipped rule's min(1, 3) = 1 and min(16, 9) = 9, then the cap.
    y = clipped_double_target(q_online_next, q_target_next, rewards, alive, 0.5, ceilings)
    assert y.tolist() == [0.5 + 0.5 * 0.5, 1.0 + 0.5 * 9.0]
    # A terminal s' does not bootstrap, capped or not.
    y = double_dqn_target(q_online_next, q_target_next, rewards, torch.ones(2), 0.5, ceilings)
    assert y.tolist() == [0.5, 1.0]
    # An infinite ceiling leaves every value exactly as it was; a value below stays.
    values = torch.tensor([-2.0, 0.1 + 0.2, 1e30])
    assert torch.equal(cap_values(values, torch.full((3,), math.inf)), values)
    capped = cap_values(values, torch.tensor([-1.0, 1.0, 3.0]))
    assert capped.tolist() == [-2.0, float(values[1]), 3.0]
    assert cap_values(values, None) is values


def test_ddqn_loss_caps_the_bootstrap_where_the_batch_carries_ceilings() -> None:
    online, target, batch = _two_transitions()
    # s'_0's bootstrap 10 capped at 4: y_0 = 1 + 0.5 * 4 = 3; s'_1 is terminal: y_1 = 2.
    capped = batch._replace(ceilings=torch.tensor([4.0, 0.0]))
    loss, _ = ddqn_loss(online, target, capped, DDQNConfig(gamma=0.5))
    assert loss.item() == ((2 - 3) ** 2 + (0 - 2) ** 2) / 2
    unbounded = batch._replace(ceilings=torch.full((2,), math.inf))
    assert ddqn_loss(online, target, unbounded, DDQNConfig(gamma=0.5))[0].item() == 10.0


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


def _two_transitions(
    teacher_actions: torch.Tensor | None = None,
) -> tuple[TableQ, TableQ, ReplaySample]:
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
        teacher_actions=teacher_actions,
    )
    return online, target, batch


def test_ddqn_loss_uses_online_argmax_and_target_values() -> None:
    online, target, batch = _two_transitions()
    config = DDQNConfig(gamma=0.5)
    loss, q_taken = ddqn_loss(online, target, batch, config)
    # Q(s, a) = [2, 0]; argmax_online(s'_0) = 0, valued 10 by the target: y = 1 + 5 = 6;
    # s'_1 is terminal: y = 2. MSE = ((2 - 6)^2 + (0 - 2)^2) / 2 = 10.
    assert q_taken.tolist() == [2.0, 0.0]
    assert loss.item() == 10.0
    # Plain max over the target net would give y_0 = 1 + 0.5 * 20 = 11.
    loss_max, _ = ddqn_loss(online, target, batch, DDQNConfig(gamma=0.5, target="target"))
    assert loss_max.item() == ((2 - 11) ** 2 + (0 - 2) ** 2) / 2
    # The clipped rule takes min(target 10, online 3) for s'_0: y_0 = 1 + 0.5 * 3 = 2.5.
    loss_clip, _ = ddqn_loss(online, target, batch, DDQNConfig(gamma=0.5, target="clipped"))
    assert loss_clip.item() == ((2 - 2.5) ** 2 + (0 - 2) ** 2) / 2
    # The target network receives no gradient.
    loss.backward()
    assert target.table.grad is None and online.table.grad is not None


def test_margin_loss_by_hand() -> None:
    q = torch.tensor([[1.0, 2.0, 0.0], [1.0, 2.0, 0.0], [5.0, 0.0, 0.0], [3.0, 3.0, 3.0]])
    # Row 0, teacher 0: max(1 + 0, 2 + .8, 0 + .8) - 1 = 1.8. Row 1, teacher 1: max(1.8, 2,
    # .8) - 2 = 0. Row 2 has no teacher action (-1): left out. Row 3, ties: 3.8 - 3 = 0.8.
    teacher = torch.tensor([0, 1, -1, 2])
    assert margin_loss(q, teacher, 0.8).item() == pytest.approx((1.8 + 0.0 + 0.8) / 3)
    assert margin_loss(q, torch.full((4,), -1), 0.8).item() == 0.0
    # Only the teacher's action lifts the gradient up; the margin-violating one goes down.
    table = q.clone().requires_grad_(True)
    margin_loss(table, teacher, 0.8).backward()
    assert table.grad is not None
    assert table.grad[0].tolist() == pytest.approx([-1 / 3, 1 / 3, 0.0])
    assert table.grad[2].tolist() == [0.0, 0.0, 0.0]


def test_ddqn_loss_adds_the_weighted_margin_loss_only_when_asked() -> None:
    online, target, batch = _two_transitions(teacher_actions=torch.tensor([0, -1]))
    plain, _ = ddqn_loss(online, target, batch, DDQNConfig(gamma=0.5))
    assert plain.item() == 10.0  # as above: the teacher column is ignored at weight 0
    taught, _ = ddqn_loss(
        online, target, batch, DDQNConfig(gamma=0.5, teacher_weight=2.0, teacher_margin=0.5)
    )
    # State 0, teacher action 0: max(1 + 0, 2 + 0.5) - 1 = 1.5; state 1 has none.
    assert taught.item() == pytest.approx(10.0 + 2.0 * 1.5)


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


def test_learning_rate_decays_linearly_then_stays() -> None:
    constant = DDQNConfig(lr=3e-4)
    assert constant.learning_rate(0) == constant.learning_rate(10**9) == 3e-4
    config = DDQNConfig(lr=4e-4, lr_end=1e-4, lr_decay_steps=1_000)
    assert config.learning_rate(0) == 4e-4
    assert config.learning_rate(250) == pytest.approx(3.25e-4)
    assert config.learning_rate(500) == pytest.approx(2.5e-4)
    assert config.learning_rate(1_000) == pytest.approx(1e-4)
    assert config.learning_rate(5_000) == pytest.approx(1e-4)
    rising = DDQNConfig(lr=1e-4, lr_end=3e-4, lr_decay_steps=10)
    assert rising.learning_rate(5) == pytest.approx(2e-4)
    # Saved before the option existed: a constant rate.
    old = {k: v for k, v in config.to_dict().items() if k not in ("lr_end", "lr_decay_steps")}
    assert DDQNConfig.from_dict(old).lr_end is None
    assert DDQNConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("gamma", 1.5, r"DDQNConfig.gamma must be a number in \[0.0, 1.0\], got 1.5"),
        ("lr", 0.0, r"DDQNConfig.lr must be a number in \(0.0"),
        ("batch_size", 0, r"DDQNConfig.batch_size must be an int >= 1, got 0"),
        ("batch_size", 32.0, r"batch_size must be an int"),
        ("tau", 0.0, r"DDQNConfig.tau must be a number in \(0.0, 1.0\]"),
        ("loss", "l1", r"DDQNConfig.loss must be one of \('mse', 'huber'\), got 'l1'"),
        ("network", "big", r"DDQNConfig.network must be one of"),
        ("grad_clip", -1.0, r"DDQNConfig.grad_clip"),
        ("eps_end", 2.0, r"DDQNConfig.eps_end must be a number in \[0.0, 1.0\]"),
        ("eps_decay", 0, r"DDQNConfig.eps_decay"),
        ("actions_per_epoch", 0, r"DDQNConfig.actions_per_epoch must be an int >= 1"),
        ("learning_starts", -1, r"DDQNConfig.learning_starts"),
        ("replay_binary_channels", [1], r"DDQNConfig.replay_binary_channels"),
        ("replay_constant_channels", [2], r"DDQNConfig.replay_constant_channels"),
        ("n_step", 0, r"DDQNConfig.n_step must be an int >= 1, got 0"),
        ("lr_end", 0.0, r"DDQNConfig.lr_end must be a number in \(0.0"),
        ("lr_decay_steps", 0, r"DDQNConfig.lr_decay_steps must be an int >= 1, got 0"),
        ("teacher_weight", -1.0, r"DDQNConfig.teacher_weight must be a number in \[0.0"),
        ("teacher_margin", 0.0, r"DDQNConfig.teacher_margin must be a number in \(0.0"),
        ("advantage_alpha", -0.1, r"DDQNConfig.advantage_alpha must be a number in \[0.0"),
        ("advantage_alpha", 1.0, r"DDQNConfig.advantage_alpha must be < 1"),
    ],
)
def test_config_validation_names_field_value_and_range(field: str, value, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        DDQNConfig(**{field: value})


def test_config_is_frozen_and_round_trips_through_json() -> None:
    config = DDQNConfig(network="cpu", grad_clip=None, replay_binary_channels=(1, 2))
    with pytest.raises(AttributeError):
        config.gamma = 0.5  # type: ignore[misc]
    text = json.dumps(config.to_dict())
    assert DDQNConfig.from_dict(json.loads(text)) == config
    assert DDQNConfig.from_dict(DDQNConfig().to_dict()) == DDQNConfig()
    assert DDQNConfig().actions_per_epoch == 20  # the paper's epoch
    with pytest.raises(ValueError, match="no fields"):
        DDQNConfig.from_dict({"gama": 0.9})


def test_make_adam_fused_or_fallback() -> None:
    p = nn.Parameter(torch.zeros(3))
    opt = make_adam([p], 1e-3, fused=True)
    assert opt.defaults["lr"] == 1e-3
    assert make_adam([p], 1e-3, fused=False).defaults["fused"] in (None, False)


def test_ddqn_loss_folds_the_configs_constant_channels() -> None:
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
    folded_cfg = DDQNConfig(network="cpu", replay_constant_channels=(2, 3, 4))
    folded, q_folded = ddqn_loss(online, target, batch, folded_cfg)
    convolved, q_convolved = ddqn_loss(online, target, batch, DDQNConfig(network="cpu"))
    torch.testing.assert_close(folded, convolved, rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(q_folded, q_convolved, rtol=1e-4, atol=1e-6)

    varied = batch._replace(obs=batch.obs.clone(), next_obs=batch.next_obs.clone())
    varied.obs[:, 2, 8:, 8:] += 1.0
    varied.next_obs[:, 3, :, 8:] += 1.0
    assert torch.equal(ddqn_loss(online, target, varied, folded_cfg)[0], folded)
    assert not torch.equal(
        ddqn_loss(online, target, varied, DDQNConfig(network="cpu"))[0], convolved
    )


def test_fold_can_be_turned_off_and_old_configs_read_as_off() -> None:
    legacy = DDQNConfig().to_dict()
    del legacy["fold_constant_channels"]
    assert DDQNConfig.from_dict(legacy).fold_constant_channels is False
    assert DDQNConfig().fold_constant_channels is True
    with pytest.raises(ValueError, match="fold_constant_channels"):
        DDQNConfig(fold_constant_channels="yes")  # type: ignore[arg-type]
    # Off, the loss convolves the planes: a plane's other pixels change it.
    from swarm_patrol.agents.networks import make_q_network

    torch.manual_seed(0)
    online, target = make_q_network("cpu", 3), make_q_network("cpu", 3)
    obs = torch.rand(4, 3, 64, 64)
    obs[:, 2] = 0.5
    batch = ReplaySample(obs, torch.zeros(4, dtype=torch.long), torch.ones(4), obs, torch.zeros(4))
    varied = batch._replace(obs=obs.clone())
    varied.obs[:, 2, 20:, 20:] = 0.9
    off = DDQNConfig(network="cpu", replay_constant_channels=(2,), fold_constant_channels=False)
    on = dataclasses_replace(off, fold_constant_channels=True)
    assert not torch.equal(
        ddqn_loss(online, target, varied, off)[0], ddqn_loss(online, target, batch, off)[0]
    )
    assert torch.equal(
        ddqn_loss(online, target, varied, on)[0], ddqn_loss(online, target, batch, on)[0]
    )


def test_ddqn_loss_bootstraps_over_the_legal_actions_by_hand() -> None:
    """Masks in the batch restrict every target's choice at s' (and advantage learning's
    max at s) to the legal actions; masks that allow every action change nothing."""
    online, target, batch = _two_transitions()
    config = DDQNConfig(gamma=0.5)
    everything = batch._replace(masks=torch.tensor([3, 3]), next_masks=torch.tensor([3, 3]))
    for rule in ("double", "target", "clipped"):
        cfg = DDQNConfig(gamma=0.5, target=rule)
        assert torch.equal(ddqn_loss(online, target, everything, cfg)[0],
                           ddqn_loss(online, target, batch, cfg)[0])  # fmt: skip
    # s'_0 allows only action 1 (bit 1): eq. 12 takes it (online 1, target 20): y_0 = 11.
    only_1 = batch._replace(next_masks=torch.tensor([2, 3]))
    loss, _ = ddqn_loss(online, target, only_1, config)
    assert loss.item() == ((2 - 11) ** 2 + (0 - 2) ** 2) / 2
    # Eq. 11 over action 0 alone (target 10): y_0 = 6; the clipped rule min(10, 3) = 3.
    only_0 = batch._replace(next_masks=torch.tensor([1, 3]))
    loss_max, _ = ddqn_loss(online, target, only_0, DDQNConfig(gamma=0.5, target="target"))
    assert loss_max.item() == ((2 - 6) ** 2 + (0 - 2) ** 2) / 2
    loss_clip, _ = ddqn_loss(online, target, only_0, DDQNConfig(gamma=0.5, target="clipped"))
    assert loss_clip.item() == ((2 - 2.5) ** 2 + (0 - 2) ** 2) / 2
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
