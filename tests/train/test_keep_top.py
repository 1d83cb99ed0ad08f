"""keep_top: a run keeps its best validated networks, training.select_top ranks them
(and their average), training.ensemble joins them, training.export ships any of them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tiny_runs import copy_run, resumed, rows, tiny

from swarm_patrol.agents import load_checkpoint, load_policy
from swarm_patrol.eval.args import StaticArgs, SwarmArgs
from swarm_patrol.eval.static import run_static
from swarm_patrol.eval.swarm import run_swarm
from swarm_patrol.train import export_run, from_flags, train
from training.ensemble import main as ensemble_main
from training.select_top import main as select_main


@pytest.fixture(scope="module")
def top_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """keep_top=2 over five validations (steps 0, 100, 200, 300, 400)."""
    return train(tiny(tmp_path_factory.mktemp("top"), "top", total_steps=400, keep_top=2))


def best_two(run: Path) -> list[tuple[float, int]]:
    """(score, step) of the two best validations in metrics.csv, earliest first on ties."""
    validated = [r for r in rows(run / "metrics.csv") if r["val_ctor_frac"]]
    assert len(validated) == 5
    scores = [(float(r["val_ctor_frac"]), int(r["env_steps"])) for r in validated]
    return sorted(scores, key=lambda e: (-e[0], e[1]))[:2]


def test_the_two_best_networks_are_kept_and_a_resume_drops_later_files(
    top_run: Path, tmp_path: Path
) -> None:
    run = copy_run(top_run, tmp_path)
    kept = best_two(run)
    expected = [f"step_{step:09d}.pt" for _, step in kept]
    assert sorted(p.name for p in (run / "checkpoints" / "top").iterdir()) == sorted(expected)
    state = load_checkpoint(run / "checkpoints" / "latest.pt")["extra"]["run"]
    assert [int(s) for _, s in state["top"]] == [step for _, step in kept]
    assert load_policy(run / "checkpoints" / "top" / expected[0]).in_channels == 2
    # An orphan (a file from after the resumed checkpoint) is removed on resume.
    orphan = run / "checkpoints" / "top" / "step_000000999.pt"
    orphan.write_bytes(b"")
    train(resumed(run, total_steps=500))
    assert not orphan.exists()
    assert len(list((run / "checkpoints" / "top").iterdir())) == 2
    with pytest.raises(ValueError, match="keep_top"):
        from_flags(keep_top=-1)


def test_an_exported_kept_network_reports_its_own_step_and_score(
    top_run: Path, tmp_path: Path
) -> None:
    """Not the run's best; and the shipped files say where the run was as its config.json
    says (moved runs have it edited before export)."""
    run = copy_run(top_run, tmp_path)
    score, step = best_two(run)[1]
    recorded = json.loads((run / "config.json").read_text())
    recorded["train"]["run"]["out"] = "runs/moved"
    (run / "config.json").write_text(json.dumps(recorded))
    shipped = export_run(run, tmp_path / "second", f"top/step_{step:09d}.pt")
    train_config = load_checkpoint(shipped / "policy.pt")["extra"]["train_config"]
    assert train_config["run"]["out"] == "runs/moved"
    readme = (shipped / "README.md").read_text()
    assert f"`top/step_{step:09d}.pt` at step {step:,}, validation best CTOR" in readme
    assert f"{score:.4f} (1 validation maps" in readme


def test_select_top_ranks_the_kept_networks_and_their_average(
    top_run: Path, tmp_path: Path
) -> None:
    run = copy_run(top_run, tmp_path)
    assert select_main([str(run), "--maps", "1", "--runs", "2"]) == 0
    ranked = rows(run / "selection.csv")
    # best.pt is the best of the kept ones here, so it is not flown twice.
    kept = {f"top/{p.name}" for p in (run / "checkpoints" / "top").iterdir()}
    assert {r["checkpoint"] for r in ranked} == kept
    values = [float(r["score"]) for r in ranked]
    assert values == sorted(values, reverse=True) and all(0 < v <= 1.01 for v in values)
    # --average 2: one more candidate, the mean of the weights of the two best.
    assert select_main([str(run), "--maps", "1", "--runs", "2", "--average", "2"]) == 0
    again = {r["checkpoint"] for r in rows(run / "selection.csv")}
    assert again == kept | {"avg_best2.pt"}
    averaged = load_checkpoint(run / "checkpoints" / "avg_best2.pt")["extra"]["averaged_from"]
    sources = [Path(r["file"]).relative_to(run / "checkpoints").as_posix() for r in averaged]
    assert sources == [r["checkpoint"] for r in ranked[:2]]
    readme = (export_run(run, tmp_path / "avg", "avg_best2.pt") / "README.md").read_text()
    assert "`avg_best2.pt`, the mean of the weights of the networks of steps" in readme
    assert select_main([str(run), "--maps", "1", "--average", "3"]) == 2  # only 2 to average
    # --best 1: only the kept network the run's own validation ranked first (= best.pt).
    (_, first), _ = load_checkpoint(run / "checkpoints" / "latest.pt")["extra"]["run"]["top"]
    assert select_main([str(run), "--maps", "1", "--runs", "2", "--best", "1"]) == 0
    chosen = [r["checkpoint"] for r in rows(run / "selection.csv")]
    assert chosen == [f"top/step_{int(first):09d}.pt"]
    assert select_main([str(run), "--best", "0"]) == 2
    assert select_main([str(tmp_path / "nothing")]) == 2


def test_an_ensemble_of_the_kept_networks_exports_and_is_scored(
    top_run: Path, tmp_path: Path
) -> None:
    run = copy_run(top_run, tmp_path)
    tops = [str(p) for p in sorted((run / "checkpoints" / "top").iterdir())]
    ensemble = run / "checkpoints" / "ensemble.pt"
    assert ensemble_main([*tops, "--out", str(ensemble)]) == 0
    assert load_policy(ensemble).members == 2
    assert ensemble_main([*tops, "--out", str(ensemble)]) == 2  # exists: not replaced
    assert ensemble_main([*tops, "--out", str(ensemble), "--overwrite"]) == 0
    assert ensemble_main([tops[0], "--out", str(tmp_path / "one.pt")]) == 2  # one source
    assert ensemble_main([*tops, "--out", tops[0]]) == 2  # would overwrite a member
    assert not (tmp_path / "one.pt").exists()
    # An ensemble among the sources brings its members: the shipped file grows.
    assert ensemble_main([str(ensemble), tops[0], "--out", str(tmp_path / "x.pt")]) == 0
    assert load_policy(tmp_path / "x.pt").members == 3
    # --member writes one network of one ensemble back out, and refuses anything else.
    member = tmp_path / "m2.pt"
    assert ensemble_main([str(ensemble), "--member", "2", "--out", str(member)]) == 0
    assert load_policy(member).extra["member_of"]["file"] == tops[1]
    assert ensemble_main([str(ensemble), "--member", "3", "--out", str(tmp_path / "m3.pt")]) == 2
    assert ensemble_main([*tops, "--member", "1", "--out", str(tmp_path / "m3.pt")]) == 2
    assert not (tmp_path / "m3.pt").exists()
    readme = (export_run(run, tmp_path / "ens", "ensemble.pt") / "README.md").read_text()
    assert "`ensemble.pt`, an ensemble of 2 networks acting on the mean of" in readme
    assert load_policy(tmp_path / "ens" / "policy.pt").members == 2
    args = {"maps": 1, "runs": 2, "steps": 10, "optimum_k": (8,), "out": tmp_path / "s"}
    out = run_static(StaticArgs(policy=str(ensemble), **args))
    assert (out / "summary.csv").is_file()


def test_select_top_flies_a_swarm_run_on_as_many_drones_as_it_validates(
    tmp_path: Path,
) -> None:
    config = tiny(
        tmp_path, "swarm", mode="dynamic", n_drones=2, weights="independent",
        total_steps=200, keep_top=2, eval_steps=20, eval_burn_in=5,
    )  # fmt: skip
    run = train(config)
    assert select_main([str(run), "--maps", "1", "--runs", "2"]) == 2  # one episode a map
    assert select_main([str(run), "--maps", "1"]) == 0
    ranked = rows(run / "selection.csv")
    assert {r["checkpoint"] for r in ranked} == {
        f"top/{p.name}" for p in (run / "checkpoints" / "top").iterdir()
    }
    # Each score is the swarm suite's mean S of two drones on the first validation map.
    first = ranked[0]["checkpoint"]
    out = run_swarm(
        SwarmArgs(policy=str(run / "checkpoints" / first), split="validation", maps=1,
                  n_drones=(2,), compare=(), out=tmp_path / "suite")
    )  # fmt: skip
    summary = rows(out / "summary.csv")
    assert [r["n_drones"] for r in summary] == ["2"]
    assert float(ranked[0]["score"]) == pytest.approx(float(summary[0]["mean_S"]), abs=1e-12)
    values = [float(r["score"]) for r in ranked]
    assert values == sorted(values)  # lower S is better
