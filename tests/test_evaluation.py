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
    # Without --families or --map-dir: no family column, no families.csv.
    assert "family" not in rows[0] and not (out / "families.csv").exists()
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


def test_patrol_with_random_zones_flies_each_map_with_its_own(tmp_path: Path) -> None:
    """--no-fly draws each map's zones from its seed: the suite's episode is a direct run
    with map_zones, and no drone state lies inside a zone."""
    from swarm_patrol.config import EnvConfig
    from swarm_patrol.core.maps import random_relevance_map
    from swarm_patrol.episodes import map_zones
    from swarm_patrol.eval.rollout import run_episodes, start_states

    out = tmp_path / "zones"
    argv = ["--quick", "--maps", "1", "--no-fly", "4", "--compare", "zigzag", "--out", str(out)]
    assert patrol.main(argv) == 0
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert {r["in_no_fly"] for r in rows} == {"0"}
    assert "4 random no-fly zones" in (out / "report.md").read_text()
    config = EnvConfig(mode="dynamic", n_drones=1, max_cycles=150, random_no_fly=4)
    seed = int(rows[0]["map_seed"])
    relevance = random_relevance_map(config.map_shape, seed)
    start = start_states(0, seed, 0, config)
    (episode,) = run_episodes(
        config, "greedy", [relevance], [start], [0], zones=[map_zones(config, seed)]
    )
    greedy = next(r for r in rows if r["policy"] == "greedy")
    assert float(greedy["mean_S"]) == pytest.approx(float(np.mean(episode.score[31:])), abs=1e-9)
    (free,) = run_episodes(config.replace(random_no_fly=0), "greedy", [relevance], [start], [0])
    assert not np.array_equal(free.states, episode.states)  # the zones changed the flight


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


def _rows(path: Path) -> list[dict]:
    return list(csv.DictReader(path.open()))


def test_static_by_family_against_its_runs(tmp_path: Path) -> None:
    """families.csv's figures are the means and shares of runs.csv's rows, per family; each
    family flies the same seeds, its maps are the family's, and the report names the worst."""
    from swarm_patrol.config import EnvConfig
    from swarm_patrol.core.maps import random_relevance_map
    from swarm_patrol.optimal import exact_optimum

    out = tmp_path / "static"
    argv = ["--maps", "2", "--runs", "3", "--steps", "30", "--optimum-k", "8"]
    assert static.main([*argv, "--families", "roads", "points", "--out", str(out)]) == 0
    runs, table = _rows(out / "runs.csv"), _rows(out / "families.csv")
    maps = _rows(out / "maps.csv")
    assert [(m["family"], m["map_seed"]) for m in maps] == [
        (f, str(s)) for f in ("roads", "points") for s in (2_000_000, 2_000_001)
    ]
    relevance = random_relevance_map((100, 100), 2_000_001, family="points")
    optimum = exact_optimum(relevance, 8, config=EnvConfig(), top=1).ctor
    assert float(maps[3]["optimum_k8"]) == pytest.approx(optimum, rel=1e-12)
    greedy = {(r["family"], r["map_seed"], r["run"]): float(r["best_ctor"]) for r in runs
              if r["policy"] == "greedy"}  # fmt: skip
    assert len(table) == 4  # 2 families x (greedy, random)
    for row in table:
        mine = [r for r in runs if r["family"] == row["family"] and r["policy"] == row["policy"]]
        assert int(row["runs"]) == len(mine) == 6
        ratios = [float(r["ratio_k8"]) for r in mine]
        assert float(row["ratio_k8"]) == pytest.approx(np.mean(ratios), rel=1e-12)
        if row["policy"] == "random":
            below = [float(r["best_ctor"]) < greedy[r["family"], r["map_seed"], r["run"]] - 1e-12
                     for r in mine]  # fmt: skip
            assert float(row["worse_than_greedy"]) == pytest.approx(np.mean(below))
    report = (out / "report.md").read_text()
    randoms = {r["family"]: float(r["ratio_k8"]) for r in table if r["policy"] == "greedy"}
    worst = min(randoms, key=randoms.get)
    assert f"on **{worst}** (the worst family)" in report.split("## By map family")[1]
    assert "](families.png)" in report and (out / "families.png").stat().st_size > 1000


def _write_maps(folder: Path) -> None:
    from PIL import Image

    folder.mkdir()
    np.save(folder / "b_field.npy", np.random.default_rng(0).uniform(size=(50, 80)))
    picture = (np.random.default_rng(1).uniform(size=(120, 90)) * 255).astype(np.uint8)
    Image.fromarray(picture).save(folder / "a_site.png")
    (folder / "notes.txt").write_text("not a map")


def test_patrol_on_a_folder_of_maps(tmp_path: Path) -> None:
    """--map-dir: every map file of the folder, sorted, as one family named after it;
    worse_than_zigzag and the improvement come from episodes.csv."""
    from swarm_patrol.eval.mapsets import suite_maps

    folder = tmp_path / "my_maps"
    _write_maps(folder)
    specs = suite_maps("test", 1, (), folder)  # one path, not a list
    assert [(m.family, m.seed, Path(m.path).name) for m in specs] == [
        ("my_maps", 0, "a_site.png"), ("my_maps", 1, "b_field.npy")
    ]  # fmt: skip
    resampled = specs[1].load((100, 100))
    assert resampled.shape == (100, 100) and resampled.sum() == pytest.approx(1.0)
    out = tmp_path / "patrol"
    argv = ["--maps", "1", "--steps", "40", "--burn-in", "5", "--compare", "zigzag"]
    assert patrol.main([*argv, "--map-dir", str(folder), "--out", str(out)]) == 0
    episodes, table = _rows(out / "episodes.csv"), _rows(out / "families.csv")
    assert {r["family"] for r in episodes} == {"my_maps"} and len(table) == 2
    zigzag = {r["map_seed"]: float(r["mean_S"]) for r in episodes if r["policy"] == "zigzag"}
    greedy = [r for r in episodes if r["policy"] == "greedy"]
    row = next(r for r in table if r["policy"] == "greedy")
    worse = np.mean([float(r["mean_S"]) > zigzag[r["map_seed"]] + 1e-12 for r in greedy])
    assert float(row["worse_than_zigzag"]) == pytest.approx(worse)
    mean_s = np.mean([float(r["mean_S"]) for r in greedy])
    assert float(row["improvement_vs_zigzag"]) == pytest.approx(
        1 - mean_s / np.mean(list(zigzag.values()))
    )


def test_several_folders_are_several_families(tmp_path: Path) -> None:
    """--map-dir A B: each folder's maps as a family of its own, after --families."""
    from swarm_patrol.eval.mapsets import suite_maps

    sites, fields = tmp_path / "sites", tmp_path / "fields"
    _write_maps(sites)
    fields.mkdir()
    np.save(fields / "only.npy", np.ones((20, 20)))
    specs = suite_maps("test", 2, ("roads",), [sites, str(fields)])
    assert [(m.family, m.seed, m.path and Path(m.path).name) for m in specs] == [
        ("roads", 2_000_000, None), ("roads", 2_000_001, None),
        ("sites", 0, "a_site.png"), ("sites", 1, "b_field.npy"), ("fields", 0, "only.npy"),
    ]  # fmt: skip
    out = tmp_path / "patrol"
    argv = ["--maps", "1", "--steps", "20", "--burn-in", "5", "--compare", "zigzag"]
    assert patrol.main([*argv, "--map-dir", str(sites), str(fields), "--out", str(out)]) == 0
    table = _rows(out / "families.csv")
    assert {(r["family"], r["policy"], r["runs"]) for r in table} == {
        ("sites", "greedy", "2"), ("sites", "zigzag", "2"),
        ("fields", "greedy", "1"), ("fields", "zigzag", "1"),
    }  # fmt: skip


def test_two_folders_of_one_name_are_refused(tmp_path: Path, capsys) -> None:
    """Two folders named alike would merge into one family: refused, naming both."""
    first, second = tmp_path / "a" / "maps", tmp_path / "b" / "maps"
    for folder in (first, second):
        folder.parent.mkdir()
        _write_maps(folder)
    argv = ["--maps", "1", "--runs", "1", "--steps", "5", "--optimum-k", "4"]
    out = tmp_path / "o"
    assert static.main([*argv, "--map-dir", str(first), str(second), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(first) in err and str(second) in err and "rename one" in err
    assert not out.exists()


def test_swarm_by_family(tmp_path: Path) -> None:
    out = tmp_path / "swarm"
    argv = ["--quick", "--compare", "zigzag", "--families", "terrain", "outlines"]
    assert swarm.main([*argv, "--out", str(out)]) == 0
    table = _rows(out / "families.csv")
    assert {(r["n_drones"], r["family"], r["policy"]) for r in table} == {
        (n, f, p) for n in ("1", "2") for f in ("terrain", "outlines") for p in ("greedy", "zigzag")
    }


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d.mkdir(), "holds no map file"),
        (lambda d: (d.mkdir(), np.save(d / "bad.npy", -np.ones((4, 4)))), "'bad.npy'"),
        (lambda d: (d.mkdir(), (d / "broken.png").write_bytes(b"no image")), "'broken.png'"),
        (lambda d: None, "is not a folder"),
    ],
    ids=["empty", "negative-npy", "broken-png", "missing"],
)
def test_bad_map_dir_is_a_clear_error(tmp_path: Path, capsys, make, message) -> None:
    folder = tmp_path / "maps"
    make(folder)
    argv = ["--maps", "1", "--runs", "1", "--steps", "5", "--optimum-k", "4"]
    assert static.main([*argv, "--map-dir", str(folder), "--out", str(tmp_path / "o")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_unknown_family_is_refused_by_name(tmp_path: Path, capsys) -> None:
    argv = ["--quick", "--families", "roads", "lakes", "--out", str(tmp_path / "o")]
    assert patrol.main(argv) == 2
    assert "'lakes'" in capsys.readouterr().err


def test_two_checkpoints_of_one_file_name_are_refused(tmp_path: Path, capsys) -> None:
    """Two runs' best.pt would share one label and their rows merge: refused up front."""
    first, second = "models/static_n1/policy.pt", "models/dynamic_n1/policy.pt"
    argv = ["--quick", "--policy", first, "--compare", second, "--out", str(tmp_path / "o")]
    assert static.main(argv) == 2
    assert "would both be reported as 'policy (policy.pt)'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_unknown_policy_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert static.main(["--quick", "--policy", "no/such.pt", "--out", str(tmp_path / "x")]) == 2
    assert "neither a baseline" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


ENTRY_POINTS = (
    "static",
    "patrol",
    "swarm",
    "main",
    "compare",
    "benchmark",
    "families",
    "round_profile",
    "time_to_level",
)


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


def test_training_and_held_out_families_are_told_apart(tmp_path: Path) -> None:
    """A checkpoint's saved map_family decides each family's side; the protocol table
    averages per-family means with each family weighted equally and names the worst."""
    from swarm_patrol.agents import save_checkpoint
    from swarm_patrol.agents.ddqn import DDQNConfig
    from swarm_patrol.agents.learner import MultiDroneDDQN
    from swarm_patrol.config import EnvConfig
    from swarm_patrol.eval import by_family
    from swarm_patrol.eval.policies import training_families

    learner = MultiDroneDDQN(1, 2, DDQNConfig(network="cpu"), seed=0)
    trained = EnvConfig(map_family=("roads", "points")).to_dict()
    path = save_checkpoint(tmp_path / "p.pt", learner, trained)
    assert training_families(str(path)) == ("roads", "points")
    old = save_checkpoint(tmp_path / "old.pt", learner, EnvConfig().to_dict())
    assert training_families(str(old)) == ("blobs",)
    assert training_families("greedy") == ()
    table = [
        {"family": f, "policy": p, "ratio": v}
        for f, p, v in [("roads", "a", 0.9), ("points", "a", 0.7), ("rasters", "a", 0.8),
                        ("terrain", "a", 0.6), ("roads", "b", 0.5), ("rasters", "b", 0.4)]
    ]  # fmt: skip
    by_family.mark_protocol(table, ("roads", "points"))
    assert [r["protocol"] for r in table] == ["training", "training", "held-out", "held-out",
                                              "training", "held-out"]  # fmt: skip
    rows = by_family.protocol_rows(table, "ratio", higher_is_better=True)
    assert [(r["policy"], r["families"], r["count"], r["worst"]) for r in rows] == [
        ("a", "training", 2, "points"), ("a", "held-out", 2, "terrain"),
        ("b", "training", 1, "roads"), ("b", "held-out", 1, "rasters"),
    ]  # fmt: skip
    assert [r["ratio"] for r in rows] == pytest.approx([0.8, 0.7, 0.5, 0.4])
    assert rows[1]["worst_ratio"] == pytest.approx(0.6)
    lower = by_family.protocol_rows(table, "ratio", higher_is_better=False)
    assert lower[0]["worst"] == "roads"
    untouched = [{"family": "roads", "policy": "greedy", "ratio": 0.5}]
    by_family.mark_protocol(untouched, ())
    assert "protocol" not in untouched[0]


def test_static_flies_the_policy_with_epsilon_and_the_baselines_as_they_are(
    tmp_path: Path,
) -> None:
    """--epsilon changes the learned policy's runs to run_episodes' exploring ones from the
    same starts; greedy's runs are those of the greedy flight; the report says so."""
    from swarm_patrol.agents import DDQNConfig, MultiDroneDDQN, save_checkpoint
    from swarm_patrol.config import EnvConfig
    from swarm_patrol.core.maps import random_relevance_map
    from swarm_patrol.eval.rollout import run_episodes, start_states
    from swarm_patrol.eval.static import best_along

    learner = MultiDroneDDQN(1, 2, DDQNConfig(), seed=5)
    spec = str(save_checkpoint(tmp_path / "s.pt", learner, env_config=EnvConfig().to_dict()))
    argv = ["--quick", "--maps", "1", "--policy", spec, "--compare", "greedy"]
    flights = {}
    for epsilon in ("0", "0.5"):
        out = tmp_path / f"e{epsilon}"
        assert static.main([*argv, "--epsilon", epsilon, "--out", str(out)]) == 0
        flights[epsilon] = {(r["policy"], r["run"]): r for r in _rows(out / "runs.csv")}
    greedy = {k: v["best_ctor"] for k, v in flights["0"].items() if k[0] == "greedy"}
    assert greedy == {k: v["best_ctor"] for k, v in flights["0.5"].items() if k[0] == "greedy"}
    mine = sorted((k, v) for k, v in flights["0.5"].items() if k[0] == spec)
    cfg = EnvConfig(mode="static", max_cycles=60)
    seed = int(mine[0][1]["map_seed"])
    relevance = random_relevance_map(cfg.map_shape, seed)
    starts = [start_states(0, seed, run, cfg) for run in range(4)]
    episodes = run_episodes(cfg, spec, [relevance] * 4, starts, [0, 1, 2, 3], epsilon=0.5)
    for (_, row), episode in zip(mine, episodes, strict=True):
        assert float(row["best_ctor"]) == pytest.approx(best_along(episode, cfg)["best_ctor"])
    assert [r["best_step"] for _, r in mine] != [flights["0"][k]["best_step"] for k, _ in mine]
    assert "exploration epsilon = 0.5" in (tmp_path / "e0.5" / "report.md").read_text()
    assert "exploration epsilon" not in (tmp_path / "e0" / "report.md").read_text()
