"""The update benchmark runs and the CPU network is the faster one."""

from __future__ import annotations

import pytest
import torch

from swarm_patrol.agents.bench import benchmark_act, benchmark_updates


def test_benchmark_updates_returns_a_rate() -> None:
    assert benchmark_updates("cpu", batch_size=8, seconds=0.2, warmup=1) > 0
    assert benchmark_act("cpu", 2, "independent", seconds=0.1) > 0


@pytest.mark.slow
def test_cpu_network_is_5x_faster_per_update() -> None:
    """Best of interleaved runs, so that load from other processes hits both alike."""
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        paper, cpu = 0.0, 0.0
        for _ in range(5):
            paper = max(paper, benchmark_updates("paper", 32, seconds=1.0, warmup=1))
            cpu = max(cpu, benchmark_updates("cpu", 32, seconds=1.0, warmup=1))
    finally:
        torch.set_num_threads(threads)
    assert cpu >= 5 * paper, f"cpu {cpu:.1f} vs paper {paper:.1f} updates/s"
