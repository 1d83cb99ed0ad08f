"""Temporal mask (paper eq. 21, docs/design.md section 6) and the coverage score."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from swarm_patrol.core.temporal import coverage_score, temporal_update

# A 3 x 4 grid and four overlapping footprints with different k (hand-made).
MASK = np.array(
    [
        [1.00, 0.50, 0.20, 0.90],
        [0.60, 1.00, 0.30, 0.10],
        [0.99, 0.40, 0.70, 0.80],
    ]
)
OBSERVED = np.zeros((4, 3, 4), dtype=bool)
OBSERVED[0, 0:2, 0:2] = True  # drone 0, k = 1.0: top-left 2 x 2
OBSERVED[1, 0:2, 1:3] = True  # drone 1, k = 0.5: overlaps drone 0 in column 1
OBSERVED[2, 1:3, 2:4] = True  # drone 2, k = 0.0 (too coarse): overlaps drone 1 at (1, 2)
OBSERVED[3, 2, 0:3] = True  # drone 3, k = 0.25: overlaps drone 2 at (2, 2)
K = np.array([1.0, 0.5, 0.0, 0.25])


def test_paper_rule_by_hand() -> None:
    """eq. 21: every cell in any footprint (k ignored) -> 0.1, the rest min(1, S + 0.02)."""
    new = temporal_update(MASK, OBSERVED, K, floor=0.1, recovery=0.02, rule="paper")
    expected = np.array(
        [
            [0.10, 0.10, 0.10, 0.92],
            [0.10, 0.10, 0.10, 0.10],
            [0.10, 0.10, 0.10, 0.10],
        ]
    )
    np.testing.assert_allclose(new, expected)


def test_resolution_rule_by_hand() -> None:
    """S - k_max (S - 0.1) with k_max the best k among observing footprints; k = 0
    footprints count as not observing, so those cells recover."""
    new = temporal_update(MASK, OBSERVED, K, floor=0.1, recovery=0.02, rule="resolution")
    expected = np.array(
        [
            # (0,0),(0,1): drone 0 k=1 -> 0.1; (0,2): drone 1 only, k=.5: .2-.5*.1 = .15;
            # (0,3): nobody -> .92
            [0.10, 0.10, 0.15, 0.92],
            # (1,0),(1,1): drone 0 -> 0.1; (1,2): drones 1 (.5) and 2 (0): .3-.5*.2 = .2;
            # (1,3): drone 2 only (k=0) -> recovers .1+.02 = .12
            [0.10, 0.10, 0.20, 0.12],
            # (2,0),(2,1): drone 3 k=.25: .99-.25*.89 = .7675, .4-.25*.3 = .325;
            # (2,2): drones 2 (0), 3 (.25): .7-.25*.6 = .55; (2,3): drone 2 only -> .82
            [0.7675, 0.325, 0.55, 0.82],
        ]
    )
    np.testing.assert_allclose(new, expected)


def test_rules_agree_where_k_is_one() -> None:
    """With every k = 1 the resolution rule is eq. 21."""
    ones = np.ones(4)
    paper = temporal_update(MASK, OBSERVED, ones, rule="paper")
    resolution = temporal_update(MASK, OBSERVED, ones, rule="resolution")
    np.testing.assert_allclose(resolution, paper)


def test_custom_floor_and_recovery() -> None:
    """floor 0.3 and delta 0.25: observed cells go to 0.3, others recover capped at 1."""
    mask = np.array([[0.5, 0.9, 0.3]])
    observed = np.array([[[True, False, False]]])
    new = temporal_update(mask, observed, np.array([1.0]), floor=0.3, recovery=0.25, rule="paper")
    np.testing.assert_allclose(new, [[0.3, 1.0, 0.55]])
    new = temporal_update(
        mask, observed, np.array([0.5]), floor=0.3, recovery=0.25, rule="resolution"
    )
    np.testing.assert_allclose(new, [[0.4, 1.0, 0.55]])


def test_update_returns_a_new_array() -> None:
    """The input mask is not modified."""
    mask = MASK.copy()
    temporal_update(mask, OBSERVED, K, rule="resolution")
    temporal_update(mask, OBSERVED, K, rule="paper")
    np.testing.assert_array_equal(mask, MASK)


def test_unknown_rule_is_value_error() -> None:
    """An unknown rule name raises ValueError naming it."""
    with pytest.raises(ValueError, match="bogus"):
        temporal_update(MASK, OBSERVED, K, rule="bogus")


def test_repeated_observation_converges_to_floor_and_recovery_to_one() -> None:
    """Watching a cell with k = 0.5 halves its distance to the floor each step; an
    unwatched cell climbs by delta and stops at 1."""
    mask = np.array([[1.0, 0.9]])
    observed = np.array([[[True, False]]])
    for step in range(1, 8):
        mask = temporal_update(mask, observed, np.array([0.5]), floor=0.1, recovery=0.02)
        assert mask[0, 0] == pytest.approx(0.1 + 0.9 * 0.5**step)
        assert mask[0, 1] == pytest.approx(min(1.0, 0.9 + 0.02 * step))


@settings(max_examples=80, deadline=None)
@given(
    data=st.data(),
    shape=st.tuples(st.integers(1, 6), st.integers(1, 6)),
    n=st.integers(1, 4),
    floor=st.floats(0.0, 0.95),
    recovery=st.floats(0.0, 1.0),
    rule=st.sampled_from(["paper", "resolution"]),
    steps=st.integers(1, 5),
)
def test_mask_stays_within_floor_and_one(
    data: st.DataObject,
    shape: tuple[int, int],
    n: int,
    floor: float,
    recovery: float,
    rule: str,
    steps: int,
) -> None:
    """From any S in [floor, 1], any footprints and any k in [0, 1], S stays in [floor, 1];
    observed cells never go up and unobserved cells never go down."""
    mask = data.draw(hnp.arrays(np.float64, shape, elements=st.floats(floor, 1.0)))
    for _ in range(steps):
        observed = data.draw(hnp.arrays(bool, (n, *shape)))
        k = data.draw(hnp.arrays(np.float64, n, elements=st.floats(0.0, 1.0)))
        new = temporal_update(mask, observed, k, floor=floor, recovery=recovery, rule=rule)
        assert new.shape == shape
        assert (new >= floor - 1e-12).all()
        assert (new <= 1.0).all()
        if rule == "paper":
            seen = observed.any(axis=0)
        else:
            seen = (observed & (k[:, None, None] > 0)).any(axis=0)
        assert (new[seen] <= mask[seen] + 1e-12).all()
        assert (new[~seen] >= mask[~seen]).all()
        mask = new


def test_coverage_score_by_hand() -> None:
    """S_t = sum(R S) / sum(R): 1 for an untouched mask, a weighted mean of S otherwise."""
    relevance = np.array([[0.1, 0.3], [0.2, 0.4]])
    assert coverage_score(relevance * np.ones((2, 2)), relevance) == pytest.approx(1.0)
    mask = np.array([[0.1, 1.0], [0.5, 0.1]])
    expected = (0.1 * 0.1 + 0.3 * 1.0 + 0.2 * 0.5 + 0.4 * 0.1) / 1.0
    assert coverage_score(relevance * mask, relevance) == pytest.approx(expected)
    assert isinstance(coverage_score(relevance * mask, relevance), float)
    unnormalised = relevance * 7.0
    assert coverage_score(unnormalised * mask, unnormalised) == pytest.approx(expected)
