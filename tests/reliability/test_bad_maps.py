"""Bad relevance maps: every kind gets an error of ours that names the problem.

Cases (17): NaN, +inf, -inf, negative, all zero, 1-D, 3-D, 0-D, empty, non-numeric
strings, complex, ragged lists (each through the loader and the env), truncated ``.npy``,
corrupt image, missing file, unknown suffix, a map whose shape differs from the env's in
``reset(options=...)``.
"""

from __future__ import annotations

import numpy as np
import pytest

from swarm_patrol.core.maps import load_relevance_map
from swarm_patrol.env import SwarmPatrolEnv


def _grid(value: float) -> np.ndarray:
    values = np.ones((4, 6))
    values[2, 3] = value
    return values


ARRAYS = [
    pytest.param(_grid(np.nan), ValueError, ("finite", "row 2, col 3"), id="nan"),
    pytest.param(_grid(np.inf), ValueError, ("finite", "inf"), id="inf"),
    pytest.param(_grid(-np.inf), ValueError, ("finite",), id="minus-inf"),
    pytest.param(_grid(-0.5), ValueError, (">= 0", "negative"), id="negative"),
    pytest.param(np.zeros((4, 6)), ValueError, ("all zero",), id="all-zero"),
    pytest.param(np.ones(6), ValueError, ("2-d", "(6,)"), id="1-d"),
    pytest.param(np.ones((2, 3, 4)), ValueError, ("2-d", "(2, 3, 4)"), id="3-d"),
    pytest.param(np.float64(1.0), ValueError, ("2-d",), id="0-d"),
    pytest.param(np.ones((0, 5)), ValueError, ("empty",), id="empty"),
    pytest.param(np.array([["a", "b"], ["c", "d"]]), TypeError, ("numeric",), id="strings"),
    pytest.param(np.ones((2, 2)) * 1j, TypeError, ("real",), id="complex"),
    pytest.param([[1.0, 2.0], [3.0]], TypeError, ("numeric",), id="ragged"),
]


@pytest.mark.parametrize(("values", "error", "words"), ARRAYS)
def test_bad_arrays(values: object, error: type, words: tuple[str, ...], assert_clear) -> None:
    with pytest.raises(error) as excinfo:
        load_relevance_map(values)  # type: ignore[arg-type]
    assert_clear(excinfo, "relevance map", *words)
    # The env constructor passes the same error through.
    with pytest.raises(error):
        SwarmPatrolEnv(values, backend="numpy")  # type: ignore[arg-type]


def test_truncated_npy(tmp_path, assert_clear) -> None:
    path = tmp_path / "map.npy"
    np.save(path, np.ones((20, 30)))
    path.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(ValueError) as excinfo:
        load_relevance_map(path)
    assert_clear(excinfo, "cannot read", "map.npy", ".npy")


def test_corrupt_image(tmp_path, assert_clear) -> None:
    path = tmp_path / "map.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"garbage" * 20)
    with pytest.raises(ValueError) as excinfo:
        load_relevance_map(path)
    assert_clear(excinfo, "cannot read", "map.png", "image")


def test_missing_file_and_unknown_suffix(tmp_path, assert_clear) -> None:
    with pytest.raises(FileNotFoundError) as excinfo:
        load_relevance_map(tmp_path / "nowhere.npy")
    assert_clear(excinfo, "not found", "nowhere.npy")
    odd = tmp_path / "map.csv"
    odd.write_text("1,2\n3,4\n")
    with pytest.raises(ValueError) as excinfo:
        load_relevance_map(odd)
    assert_clear(excinfo, "unknown suffix", ".csv")


def test_episode_map_of_the_wrong_shape(assert_clear) -> None:
    env = SwarmPatrolEnv(backend="numpy", map_shape=(10, 12))
    with pytest.raises(ValueError) as excinfo:
        env.reset(seed=0, options={"relevance_map": np.ones((12, 10))})
    assert_clear(excinfo, "(12, 10)", "map_shape")
