from __future__ import annotations

from _ecosystem import require

from swarm_patrol.seeds import split_of


def test_ray_tasks_come_back_in_order() -> None:
    require("ray")
    from swarm_patrol.integrations.ray_executor import run_tasks_ray

    seeds = [2_000_000, 0, 1_000_000, 5]
    assert run_tasks_ray(split_of, seeds, num_cpus=2) == [split_of(s) for s in seeds]


def test_patrol_suite_on_ray_equals_local_processes(tmp_path) -> None:
    """`--executor ray` fans the same tasks out: identical episode and curve tables."""
    require("ray")
    from swarm_patrol.eval.args import PatrolArgs
    from swarm_patrol.eval.patrol import run_patrol

    common = dict(policy="greedy", quick=True, maps=2, compare=("zigzag",))
    local = run_patrol(PatrolArgs(out=tmp_path / "local", **common))
    remote = run_patrol(PatrolArgs(out=tmp_path / "ray", executor="ray", **common))
    for name in ("episodes.csv", "curves.csv"):
        assert (local / name).read_bytes() == (remote / name).read_bytes(), name
