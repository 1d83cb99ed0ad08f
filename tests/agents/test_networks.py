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
