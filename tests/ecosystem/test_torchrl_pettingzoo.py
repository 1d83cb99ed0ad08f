from __future__ import annotations

import math

from _ecosystem import load_example, require


def test_torchrl_wrapper_rolls_out_a_shared_policy() -> None:
    require("torchrl")
    result = load_example("torchrl_pettingzoo").main(steps=16, n_drones=2)
    assert result == {**result, "steps": 16.0, "drones": 2.0}
    assert math.isfinite(result["return"])
