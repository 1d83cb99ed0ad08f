"""Fixed short runs against files recorded before the code was reorganised.

The files in tests/data/golden/ were written by the code as it stood before the
training and evaluation packages were split up (the redesign of issue 25, whose
behaviour must not change). Each test runs the same command as a user would and
compares the output byte for byte: a training run's ``metrics.csv`` (static, with the
teacher, best-so-far reward, advantage learning and action masks; dynamic, two drones
on the coverage reward with the base map and other drones' footprints), and the static
and patrol suites' CSV files for two shipped policies. The patrol suite's files were
recorded again each time `models/dynamic_n1` was replaced (by the map-family policy,
by the ensemble of two one-drone runs, then by that ensemble with a 200 m view), and
the static suite's when `models/static_n1` was replaced (by the PQN policy, by the
map-family one, then by the map-family recipe's two-seed ensemble).

A training run's floats depend on the CPU: torch picks its kernels by the CPU's vector
instructions (``torch.backends.cpu.get_cpu_capability()``), and from the first update on
the losses of an AVX2 and an AVX-512 machine differ in the last digits, which in the
static run changes later actions too. So the training runs have one recording per
capability, in tests/data/golden/training/<capability>/: the AVX2 files are those of the
code before the redesign; the AVX-512 ones were recorded by the same code as it passed
the AVX2 files (no line of the packages changed in between). A machine of another
capability fails with a message saying so rather than passing unchecked. The suites'
files do not depend on the CPU.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from evaluation.patrol import main as patrol_main
from evaluation.static import main as static_main
from training.train import main as train_main

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "golden"

STATIC_RUN = [
    "--total-steps", "2048", "--num-envs", "4", "--episode-length", "64",
    "--eval-every", "1024", "--eval-maps", "2", "--eval-starts", "2",
    "--learning-starts", "256", "--batch-size", "32", "--replay-capacity", "4096",
    "--observe-camera", "--best-reward", "--action-mask", "--teacher", "optimum",
    "--advantage-alpha", "0.9", "--gamma", "0.98",
    "--env-config", "training/configs/whole_map_view.json",
    "--seed", "5", "--threads", "1", "--no-progress",
]  # fmt: skip
DYNAMIC_RUN = [
    "--n-drones", "2", "--mode", "dynamic", "--total-steps", "1024", "--num-envs", "2",
    "--episode-length", "64", "--eval-every", "512", "--eval-maps", "1",
    "--eval-starts", "1", "--eval-steps", "120", "--eval-burn-in", "20",
    "--learning-starts", "128", "--batch-size", "32", "--replay-capacity", "2048",
    "--observe-others", "--observe-camera", "--observe-base", "--keep-top", "2",
    "--env-config", "training/configs/wide_view_coverage.json",
    "--threads", "1", "--seed", "6", "--no-progress",
]  # fmt: skip


def _same(produced: Path, recorded: str) -> None:
    assert produced.read_bytes() == (GOLDEN / recorded).read_bytes(), (
        f"{produced} differs from tests/data/golden/{recorded}"
    )


def _training_recording() -> str:
    """The folder, under tests/data/golden, of this CPU's training-run recordings."""
    capability = torch.backends.cpu.get_cpu_capability().lower()
    if not (GOLDEN / "training" / capability).is_dir():
        pytest.fail(
            f"no training run recorded for torch's CPU capability {capability!r}: "
            "record one from a commit whose other recordings pass"
        )
    return f"training/{capability}"


@pytest.mark.parametrize(
    ("name", "argv", "files"),
    [
        (
            "static",
            STATIC_RUN,
            {"metrics.csv": "static_metrics.csv",
             "validation.json": "static_validation.json"},
        ),
        ("dynamic", DYNAMIC_RUN, {"metrics.csv": "dynamic_metrics.csv"}),
    ],
)  # fmt: skip
def test_training_run_is_unchanged(tmp_path, monkeypatch, name, argv, files):
    monkeypatch.chdir(ROOT)
    recording = _training_recording()
    assert train_main([*argv, "--out", str(tmp_path), "--run-name", name]) == 0
    for produced, recorded in files.items():
        _same(tmp_path / name / produced, f"{recording}/{recorded}")


def test_static_suite_is_unchanged(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the policy path is recorded as given
    out = tmp_path / "static"
    argv = ["--policy", "models/static_n1/policy.pt", "--maps", "2", "--runs", "3"]
    argv += ["--steps", "60", "--optimum-k", "8", "--out", str(out)]
    assert static_main(argv) == 0
    _same(out / "summary.csv", "static_summary.csv")
    _same(out / "runs.csv", "static_runs.csv")


def test_patrol_suite_is_unchanged(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "patrol"
    argv = ["--policy", "models/dynamic_n1/policy.pt", "--maps", "1", "--runs", "1"]
    argv += ["--steps", "150", "--burn-in", "30", "--out", str(out)]
    assert patrol_main(argv) == 0
    _same(out / "summary.csv", "patrol_summary.csv")
    _same(out / "episodes.csv", "patrol_episodes.csv")
