"""Q-networks (paper sec. 3.4) and the stacked multi-network container."""

from __future__ import annotations

import pytest
import torch

from swarm_patrol.agents.networks import (
    CpuQNetwork,
    PaperQNetwork,
    QNetworkStack,
    count_parameters,
    make_q_network,
    q_forward,
)


def test_paper_network_has_the_papers_parameter_count() -> None:
    net = PaperQNetwork(2)
    assert count_parameters(net) == 14_843_932
    first_fc = net.layers[3]
    assert (first_fc.in_features, first_fc.out_features) == (16 * 29 * 29, 1024)
    assert count_parameters(first_fc) / count_parameters(net) > 0.92


def test_cpu_network_is_small() -> None:
    assert count_parameters(CpuQNetwork(2)) == 606_780


@pytest.mark.parametrize("name", ["paper", "cpu"])
@pytest.mark.parametrize("channels", [2, 3])
def test_output_shape(name: str, channels: int) -> None:
    net = make_q_network(name, channels)
    q = net(torch.rand(5, channels, 64, 64))
    assert q.shape == (5, 12)
    assert q.dtype == torch.float32


def test_registry_rejects_unknown_names_and_sizes() -> None:
    with pytest.raises(ValueError, match="network must be one of"):
        make_q_network("resnet", 2)
    with pytest.raises(ValueError, match="in_channels"):
        make_q_network("cpu", 0)


def test_stack_forward_all_matches_each_network() -> None:
    torch.manual_seed(0)
    stack = QNetworkStack("cpu", 2, 12, 3)
    x = torch.rand(3, 4, 2, 64, 64)
    with torch.no_grad():
        batched = stack.forward_all(x)
        looped = torch.stack([stack.networks[g](x[g]) for g in range(3)])
    torch.testing.assert_close(batched, looped, rtol=1e-5, atol=1e-5)
    # The copies are distinct parameter sets.
    w = stack.stacked[stack.param_names[0]]
    assert not torch.equal(w[0], w[1])


def test_stack_modules_are_views_of_the_stack() -> None:
    stack = QNetworkStack("cpu", 2, 12, 2)
    net1 = stack.networks[1]
    before = stack.stacked_state()
    opt = torch.optim.SGD(net1.parameters(), lr=0.1)
    net1(torch.rand(2, 2, 64, 64)).sum().backward()
    opt.step()
    after = stack.stacked
    for k in stack.param_names:
        torch.testing.assert_close(after[k][0], before[k][0], rtol=0, atol=0)
    assert any(not torch.equal(after[k][1], before[k][1]) for k in stack.param_names)
    # ... and forward_all sees the update.
    x = torch.rand(2, 1, 2, 64, 64)
    with torch.no_grad():
        torch.testing.assert_close(stack.forward_all(x)[1], net1(x[1]), rtol=1e-5, atol=1e-5)


def test_stack_copy_network_and_refuses_moves() -> None:
    stack = QNetworkStack("cpu", 2, 12, 2)
    net = stack.copy_network(1)
    x = torch.rand(3, 2, 64, 64)
    with torch.no_grad():
        torch.testing.assert_close(net(x), stack.networks[1](x))
    with pytest.raises(RuntimeError, match="cannot be moved"):
        stack.to("cpu")
    with pytest.raises(ValueError, match="shape"):
        stack.forward_all(torch.rand(3, 1, 2, 64, 64))


def _with_constant_planes(batch: int, channels: int, constant: tuple[int, ...]) -> torch.Tensor:
    g = torch.Generator().manual_seed(7)
    obs = torch.rand(batch, channels, 64, 64, generator=g)
    for c in constant:
        obs[:, c] = torch.rand(batch, 1, 1, generator=g)
    return obs


@pytest.mark.parametrize("name", ["paper", "cpu"])
@pytest.mark.parametrize(
    ("channels", "constant"), [(5, (2, 3, 4)), (6, (3, 4, 5)), (5, (1, 3)), (3, (0,))]
)
def test_folding_constant_channels_gives_the_convolutions_values_and_gradients(
    name: str, channels: int, constant: tuple[int, ...]
) -> None:
    torch.manual_seed(3)
    net = make_q_network(name, channels)
    obs = _with_constant_planes(4, channels, constant)
    weights = torch.randn(4, net.layers[-1].out_features)

    full = net(obs)
    (full * weights).sum().backward()
    grads_full = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    folded = q_forward(net, obs, constant)
    (folded * weights).sum().backward()
    grads_folded = [p.grad.clone() for p in net.parameters()]

    torch.testing.assert_close(folded, full, rtol=1e-5, atol=1e-5)
    for g_full, g_folded in zip(grads_full, grads_folded, strict=True):
        torch.testing.assert_close(g_folded, g_full, rtol=1e-4, atol=1e-5)


def test_folding_reads_the_constant_value_not_the_rest_of_the_plane() -> None:
    # The fold is only valid for constant planes: a plane that varies changes net(obs)
    # but not the folded value, which reads pixel (0, 0) (the replay guarantees planes
    # are constant, so this documents the contract rather than a use).
    torch.manual_seed(0)
    net = make_q_network("cpu", 3)
    obs = _with_constant_planes(2, 3, (2,))
    varied = obs.clone()
    varied[:, 2, 10:, 10:] += 0.5
    torch.testing.assert_close(q_forward(net, varied, (2,)), q_forward(net, obs, (2,)))
    assert not torch.allclose(net(varied), net(obs))


def test_fold_is_plain_forward_without_constant_channels_or_for_other_modules() -> None:
    torch.manual_seed(0)
    net = make_q_network("cpu", 2)
    obs = torch.rand(3, 2, 64, 64)
    assert torch.equal(q_forward(net, obs), net(obs))
    other = torch.nn.Sequential(torch.nn.Flatten(), torch.nn.Linear(2 * 64 * 64, 12))
    assert torch.equal(q_forward(other, obs, (1,)), other(obs))
    assert torch.equal(q_forward(net, obs, (0, 1)), net(obs))  # every channel constant


def test_fold_rejects_channels_out_of_range() -> None:
    net = make_q_network("cpu", 3)
    with pytest.raises(ValueError, match="constant_channels"):
        q_forward(net, torch.rand(1, 3, 64, 64), (3,))


def test_forward_drones_gives_each_drone_its_networks_q_values() -> None:
    torch.manual_seed(0)
    obs = torch.rand(2, 3, 2, 64, 64)  # E = 2 copies of N = 3 drones
    with torch.no_grad():
        shared = QNetworkStack("cpu", 2, 12, 1)
        q = shared.forward_drones(obs)
        assert q.shape == (2, 3, 12)
        torch.testing.assert_close(q.reshape(6, 12), shared.networks[0](obs.reshape(6, 2, 64, 64)))
        independent = QNetworkStack("cpu", 2, 12, 3)
        q = independent.forward_drones(obs)
        for g in range(3):
            torch.testing.assert_close(q[:, g], independent.networks[g](obs[:, g]))
    with pytest.raises(ValueError, match="3 networks"):
        independent.forward_drones(obs[:, :2])
    with pytest.raises(ValueError, match=r"\(E, N, C, H, W\)"):
        shared.forward_drones(obs[0])
