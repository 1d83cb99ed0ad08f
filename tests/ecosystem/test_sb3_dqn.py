from __future__ import annotations

import math

from _ecosystem import load_example, require


def test_sb3_dqn_example_trains_and_acts() -> None:
    require("stable_baselines3")
    result = load_example("sb3_dqn").main(steps=200)
    assert math.isfinite(result["return"])
    assert 0.0 <= result["ctor"] <= 1.0
