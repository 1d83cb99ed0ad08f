"""The evaluation entry points, in --quick mode, as a user runs them."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from evaluation import patrol, static, swarm
from swarm_patrol.eval.static import read_optima
from swarm_patrol.reporting import markdown_table, prepare_out, write_text_atomic

ROOT = Path(__file__).resolve().parents[1]


def test_static_quick(tmp_path: Path) -> None:
    out = tmp_path / "static"
    assert static.main(["--quick", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "## Table 1" in report and "| map | BF K=8" in report
    assert "| mean |" in report
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert {r["policy"] for r in rows} == {"greedy", "random"}
    for row in rows:
        assert 0.0 <= float(row["optimum_distance"]) < float("inf")
        assert float(row["best_ctor"]) >= float(row["start_ctor"])
        assert int(row["best_step"]) == 0 or int(row["min_actions"]) <= int(row["best_step"])
    assert (out / "solutions.png").stat().st_size > 1000
    assert (out / "run_ratios.png").stat().st_size > 1000
    # The spread table: each policy's fractions, counted here from runs.csv.
    for policy in ("greedy", "random"):
        ratios = [float(r["ratio_k8"]) for r in rows if r["policy"] == policy]
        high = sum(r >= 0.95 for r in ratios) / len(ratios)
        low = sum(r < 0.8 for r in ratios) / len(ratios)
        spread_section = report.split("## How the runs spread")[1]
        line = next(
            x for x in spread_section.splitlines() if x.startswith(f"| {policy} | {len(ratios)} |")
        )
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert float(cells[2]) == pytest.approx(high, abs=1e-4)
        assert float(cells[4]) == pytest.approx(low, abs=1e-4)
    # A non-empty --out is refused without --overwrite.
    assert static.main(["--quick", "--out", str(out)]) == 2
    assert static.main(["--quick", "--out", str(out), "--overwrite", "--runs", "1"]) == 0


def test_static_reuses_recorded_optima_and_checks_them(
    tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    """--optima-from gives the searched optima back unchanged; a file from other maps, a
    tampered value or missing seeds are refused by name."""
    first, second = tmp_path / "first", tmp_path / "second"
    quick = ["--quick", "--compare", "random"]
    assert static.main([*quick, "--out", str(first)]) == 0
    maps = first / "maps.csv"
    assert static.main([*quick, "--out", str(second), "--optima-from", str(maps)]) == 0
    assert (second / "maps.csv").read_text() == maps.read_text()
    assert (second / "summary.csv").read_text() == (first / "summary.csv").read_text()
    rows = list(csv.DictReader(maps.open()))
    seeds = [int(r["map_seed"]) for r in rows]
    known = read_optima(maps, seeds, (8, 16, 32))
    assert sorted(known[seeds[0]]) == [8, 16]  # K = 32 is not in the file: searched again
    with pytest.raises(ValueError, match=r"lacks map seeds \[12345\]"):
        read_optima(maps, [12345], (8,))
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_optima(tmp_path / "none.csv", seeds, (8,))
    rows[1]["optimum_k8"] = str(float(rows[1]["optimum_k8"]) * 1.01)
    tampered = tmp_path / "tampered.csv"
    with tampered.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    args = [*quick, "--out", str(tmp_path / "third"), "--optima-from", str(tampered)]
    assert static.main(args) == 2
    assert "is not its state's CTOR on this map" in capsys.readouterr().err


def test_patrol_quick_with_workers(tmp_path: Path) -> None:
    out = tmp_path / "patrol"
    assert patrol.main(["--quick", "--workers", "2", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "improvement vs zig-zag" in report and "| zigzag |" in report
    assert (out / "coverage.png").exists()
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 2 * 2  # two maps, greedy and zigzag (greedy is the policy)
    assert all(0 < float(r["mean_S"]) <= 1 for r in rows)


def test_patrol_flies_one_drone_with_a_policy_trained_for_four(tmp_path: Path) -> None:
    """Fig. 7 is one drone: a shared-weights policy saved with n_drones = 4 (its own env
    config) is flown alone, as in a direct one-drone run on the same map and start."""
    import numpy as np

    from swarm_patrol.agents import DDQNConfig, MultiDroneDDQN, save_checkpoint
    from swarm_patrol.config import EnvConfig
    from swarm_patrol.core.maps import random_relevance_map
    from swarm_patrol.eval.rollout import run_episodes, start_states

    learner = MultiDroneDDQN(4, 2, DDQNConfig(), seed=5)
    saved = EnvConfig(n_drones=4, mode="dynamic").to_dict()
    spec = str(save_checkpoint(tmp_path / "n4.pt", learner, env_config=saved))
    out = tmp_path / "patrol"
    argv = ["--quick", "--maps", "1", "--policy", spec, "--compare", "--out", str(out)]
    assert patrol.main(argv) == 0
    (row,) = csv.DictReader((out / "episodes.csv").open())
    alone = EnvConfig(mode="dynamic", n_drones=1, max_cycles=150)
    seed = int(row["map_seed"])
    relevance = random_relevance_map(alone.map_shape, seed)
    (episode,) = run_episodes(alone, spec, [relevance], [start_states(0, seed, 0, alone)], [0])
    assert episode.states.shape[1] == 1
    assert float(row["mean_S"]) == pytest.approx(float(np.mean(episode.score[31:])), abs=1e-9)


def test_swarm_quick(tmp_path: Path) -> None:
    out = tmp_path / "swarm"
    assert swarm.main(["--quick", "--out", str(out), "--temporal-update", "paper"]) == 0
    report = (out / "report.md").read_text()
    assert "| N | policy | mean S |" in report and "paper" in report
    rows = list(csv.DictReader((out / "summary.csv").open()))
    assert {(r["n_drones"], r["policy"]) for r in rows} == {
        (n, p) for n in ("1", "2") for p in ("greedy", "zigzag", "random")
    }
    assert (out / "swarm.png").exists()


def test_unknown_policy_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert static.main(["--quick", "--policy", "no/such.pt", "--out", str(tmp_path / "x")]) == 2
    assert "neither a baseline" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


ENTRY_POINTS = ("static", "patrol", "swarm", "main", "compare", "benchmark")


@pytest.mark.parametrize("how", ["module", "path"])
@pytest.mark.parametrize("name", ENTRY_POINTS)
def test_entry_point_runs_as_a_module_and_by_path(name: str, how: str) -> None:
    """``python -m evaluation.X`` and ``python evaluation/X.py`` both parse their options."""
    target = ["-m", f"evaluation.{name}"] if how == "module" else [f"evaluation/{name}.py"]
    result = subprocess.run(
        [sys.executable, *target, "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "usage:" in result.stdout and "--help" in result.stdout
    if name in ("static", "patrol", "swarm"):
        assert "--policy" in result.stdout and "--workers" in result.stdout


def test_report_helpers(tmp_path: Path) -> None:
    out = prepare_out(tmp_path / "r")
    write_text_atomic(out / "a.md", "x")
    assert (out / "a.md").read_text() == "x"
    assert [p.name for p in out.iterdir()] == ["a.md"]  # no temporary file left
    with pytest.raises(FileExistsError):
        prepare_out(out)
    prepare_out(out, overwrite=True)
    table = markdown_table(["a", "b"], [[1, 0.5], ["x", float("nan")]])
    assert table.splitlines()[2] == "| 1 | 0.5000 |" and "—" in table


def test_ratio_spread_by_hand() -> None:
    from swarm_patrol.eval.static import ratio_spread

    spread = ratio_spread([1.0, 0.96, 0.92, 0.85, 0.5, float("nan")])  # NaN: optimum 0
    assert spread["ratios"].size == 5
    assert spread["at_least_0.95"] == pytest.approx(2 / 5)
    assert spread["at_least_0.9"] == pytest.approx(3 / 5)
    assert spread["below_0.8"] == pytest.approx(1 / 5)
    assert spread["median"] == pytest.approx(0.92)
    assert spread["p25"] == pytest.approx(0.85)  # numpy's linear rule: position 1 of 0..4
    assert spread["p10"] == pytest.approx(0.5 + 0.4 * (0.85 - 0.5))  # position 0.4
    empty = ratio_spread([float("nan")])
    assert empty["ratios"].size == 0 and np.isnan(empty["median"])


def test_view_distance_and_distance_bins_by_hand() -> None:
    """At nadir the footprint is centred under the drone: the distance between two views is
    that of the drones; a run lands in the bin of its distance."""
    from swarm_patrol.config import EnvConfig
    from swarm_patrol.eval.static import by_distance, view_centre

    cfg = EnvConfig()
    nadir = np.pi / 2
    a = np.array([10.0, 20.0, 30.0, 0.3, nadir, 6.0])
    b = np.array([40.0, 60.0, 15.0, 2.0, nadir, 9.0])
    assert np.hypot(*(view_centre(b, cfg) - view_centre(a, cfg))) == pytest.approx(50.0)
    rows = [
        {"optimum_distance": 5.0, "r": 1.0},
        {"optimum_distance": 15.0, "r": 0.6},
        {"optimum_distance": 50.0, "r": 0.9},
        {"optimum_distance": 200.0, "r": float("nan")},  # optimum 0: left out
    ]
    assert by_distance(rows, "r") == ["2: 0.8000, 0.500", "-", "1: 0.9000, 0.000", "-", "-"]
