"""The update benchmark runs (speed itself is measured by `python -m swarm_patrol.agents.bench`,
not asserted in tests)."""

from __future__ import annotations

from swarm_patrol.agents.bench import benchmark_act, benchmark_updates


def test_benchmark_updates_returns_a_rate() -> None:
    assert benchmark_updates("cpu", batch_size=8, seconds=0.2, warmup=1) > 0
    assert benchmark_act("cpu", 2, "independent", seconds=0.1) > 0


def test_benchmark_constant_fold_returns_both_rates() -> None:
    from swarm_patrol.agents.bench import benchmark_constant_fold

    planes, folded = benchmark_constant_fold("cpu", batch_size=8, seconds=0.1)
    assert planes > 0 and folded > 0


def test_benchmark_replay_sample_checks_both_decodes_agree() -> None:
    from swarm_patrol.agents.bench import benchmark_replay_sample

    for base_map in (False, True):
        reference, rate = benchmark_replay_sample(8, seconds=0.05, base_map=base_map)
        assert reference > 0 and rate > 0
