"""Bad files: truncated, damaged or crafted checkpoints, a checkpoint of another config
or network, and result folders that already exist.

Cases (13): truncated checkpoint, empty file, a changed weight (checksum), a crafted
torch file and a plain pickle that would run code, a foreign torch file, a missing file;
resume with a checkpoint of another environment config, of another network, of another
drone count; a training run into an existing run folder; a report into a non-empty
--out, and into a file.
"""

from __future__ import annotations

import pickle
import shutil
from pathlib import Path

import pytest
import torch
from tiny_runs import TINY

from swarm_patrol.agents import (
    CheckpointError,
    DDQNConfig,
    MultiDroneDDQN,
    load_checkpoint,
    load_policy,
    save_checkpoint,
)
from swarm_patrol.reporting import prepare_out
from swarm_patrol.train import from_flags, train


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("runs")
    return train(from_flags(**TINY, out=out, run_name="base", total_steps=100))


def _copy(run: Path, tmp_path: Path, name: str = "copy") -> Path:
    return Path(shutil.copytree(run, tmp_path / name))


class _Exploit:
    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (Path.touch, (Path(self.target),))


def test_damaged_checkpoints(run: Path, tmp_path: Path, assert_clear) -> None:
    raw = (run / "checkpoints" / "latest.pt").read_bytes()
    truncated, empty = tmp_path / "truncated.pt", tmp_path / "empty.pt"
    truncated.write_bytes(raw[: len(raw) // 3])
    empty.write_bytes(b"")
    for path in (truncated, empty):
        with pytest.raises(CheckpointError) as excinfo:
            load_checkpoint(path)
        assert_clear(excinfo, path.name, "corrupt")
    # A flipped byte inside a tensor still unpickles: the checksum catches it.
    data = load_checkpoint(run / "checkpoints" / "latest.pt")
    weights = next(v for v in data["learner"]["online"].values() if v.numel() > 10)
    weights.view(-1)[3] += 1.0
    flipped = tmp_path / "flipped.pt"
    torch.save(data, flipped)
    with pytest.raises(CheckpointError) as excinfo:
        load_policy(flipped)
    assert_clear(excinfo, "flipped.pt", "checksum")


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_a_crafted_checkpoint_cannot_run_code(tmp_path: Path, assert_clear) -> None:
    target = tmp_path / "pwned"
    exploit = _Exploit()
    exploit.target = str(target)  # type: ignore[attr-defined]
    crafted = tmp_path / "crafted.pt"
    torch.save({"format": "swarm_patrol.agents.checkpoint", "x": exploit}, crafted)
    plain = tmp_path / "plain.pt"
    plain.write_bytes(pickle.dumps(exploit))
    for path in (crafted, plain):
        with pytest.raises(CheckpointError) as excinfo:
            load_checkpoint(path)
        assert_clear(excinfo, path.name)
    assert not target.exists(), "loading a checkpoint ran code"
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    with pytest.raises(CheckpointError) as excinfo:
        load_checkpoint(foreign)
    assert_clear(excinfo, "foreign.pt", "not a")
    with pytest.raises(FileNotFoundError) as excinfo:
        load_checkpoint(tmp_path / "gone.pt")
    assert_clear(excinfo, "gone.pt", "does not exist")


def _resume_with(run: Path, tmp_path: Path, name: str, **changes: object) -> Path:
    """A copy of ``run`` whose latest.pt comes from a run with other options."""
    other = train(from_flags(**{**TINY, **changes}, out=tmp_path, run_name=name, total_steps=100))
    target = _copy(run, tmp_path, f"{name}-target")
    shutil.copy(other / "checkpoints" / "latest.pt", target / "checkpoints" / "latest.pt")
    return target


def test_checkpoint_of_another_environment(run: Path, tmp_path: Path, assert_clear) -> None:
    target = _resume_with(run, tmp_path, "env", reward_scale=5.0)
    with pytest.raises(CheckpointError) as excinfo:
        train(from_flags(resume=target, total_steps=200, progress=False))
    assert_clear(excinfo, "another environment config", "reward_scale")


def test_checkpoint_of_another_network_or_swarm(run: Path, tmp_path: Path, assert_clear) -> None:
    # A checkpoint with the right environment but another network.
    target = _copy(run, tmp_path)
    latest = target / "checkpoints" / "latest.pt"
    data = load_checkpoint(latest)
    config = DDQNConfig.from_dict({**data["learner"]["config"], "network": "paper"})
    learner = MultiDroneDDQN(1, 2, config, seed=0)
    save_checkpoint(latest, learner, data["env_config"], data["extra"])
    with pytest.raises(CheckpointError) as excinfo:
        train(from_flags(resume=target, total_steps=200, progress=False))
    assert_clear(excinfo, "network", "paper", "cpu")
    # And one of two drones where the run has one (env config differs: n_drones).
    target = _resume_with(run, tmp_path, "swarm", n_drones=2)
    with pytest.raises(CheckpointError) as excinfo:
        train(from_flags(resume=target, total_steps=200, progress=False))
    assert_clear(excinfo, "n_drones")


def test_existing_results_are_never_overwritten(run: Path, tmp_path: Path, assert_clear) -> None:
    before = (run / "metrics.csv").read_bytes()
    with pytest.raises(FileExistsError) as excinfo:
        train(from_flags(**TINY, out=run.parent, run_name=run.name, total_steps=100))
    assert_clear(excinfo, "exists", "--resume")
    assert (run / "metrics.csv").read_bytes() == before
    out = tmp_path / "report"
    out.mkdir()
    (out / "old.md").write_text("earlier results")
    with pytest.raises(FileExistsError) as excinfo:
        prepare_out(out)
    assert_clear(excinfo, "not empty", "--overwrite")
    assert (out / "old.md").read_text() == "earlier results"
    assert prepare_out(out, overwrite=True) == out
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError):
        prepare_out(tmp_path / "file")


def test_an_interrupted_evaluation_says_what_is_missing(tmp_path: Path, assert_clear) -> None:
    """A suite writes report.md last: a folder with tables but no report was interrupted."""
    out = tmp_path / "static"
    out.mkdir()
    (out / "runs.csv").write_text("policy,best_ctor\n")
    with pytest.raises(FileExistsError) as excinfo:
        prepare_out(out)
    assert_clear(excinfo, "interrupted", "report.md is missing", "runs.csv", "--overwrite")
    (out / "report.md").write_text("# done\n")
    with pytest.raises(FileExistsError) as excinfo:
        prepare_out(out)
    assert "holds an interrupted run" not in str(excinfo.value)
