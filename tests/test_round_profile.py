"""evaluation.round_profile: where a training round's time goes, on a tiny recipe."""

from __future__ import annotations

import json
from pathlib import Path

from evaluation.round_profile import PHASES, main


def test_the_profile_times_every_phase_and_its_shares_add_up(tmp_path: Path) -> None:
    recipe = tmp_path / "tiny.json"
    config = {
        "num_envs": 2, "episode_length": 32, "observe_camera": True,
        "ddqn": {"batch_size": 16, "replay_capacity": 1000, "learning_starts": 32,
                 "actions_per_epoch": 4, "advantage_alpha": 0.5},
    }  # fmt: skip
    recipe.write_text(json.dumps({"summary": "tiny", "config": config}))
    out = tmp_path / "profile.md"
    argv = ["--recipe", str(recipe), "--rounds", "2", "--warmup", "1", "--steps", "2"]
    assert main([*argv, "--out", str(out)]) == 0
    text = out.read_text()
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 3 and cells[0] in (*PHASES, "the loop's own work, logs"):
            rows[cells[0]] = (float(cells[1]), float(cells[2]))
    assert set(rows) == {*PHASES, "the loop's own work, logs"}
    # 2 rounds x 64 steps at one update per 4 steps: every gradient-step phase ran.
    for phase in ("act: forward for the actions", "sample the replay", "loss: forward passes",
                  "backward", "Adam step", "soft target update"):  # fmt: skip
        assert rows[phase][0] > 0, phase
    assert rows["teacher: its actions"][0] == 0  # the recipe has no teacher
    # The learner's phases happen in one thread, inside the rounds: they cannot add up
    # to more than the rounds took.
    assert rows["the loop's own work, logs"][0] >= 0
    assert "aten::" in text and "(all operators)" in text
