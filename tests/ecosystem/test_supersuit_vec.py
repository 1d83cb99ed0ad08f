from __future__ import annotations

import math

from _ecosystem import load_example, require


def test_supersuit_vec_env_shares_one_policy() -> None:
    require("supersuit")
    require("stable_baselines3")
    result = load_example("supersuit_vec").main(steps=128, n_drones=2)
    assert result["num_envs"] == 2
    assert math.isfinite(result["return_32_steps"])
