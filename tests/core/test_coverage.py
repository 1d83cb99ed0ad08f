"""Observed cells, the tie rule, penalty k and rho (docs/design.md sections 2 and 5, eq. 18-19)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.camera import footprint
from swarm_patrol.core.coverage import (
    TIE_TOLERANCE,
    cell_centres,
    exclusive_ctor,
    footprint_masks,
    observed_relevance,
    penalty,
)
from swarm_patrol.core.kinematics import Lattice

SW, SH = 6.4, 4.8
BAND = 1e-7  # centres this close to the boundary may legitimately go either way


def brute_force(
    corners: np.ndarray, width: float, height: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(inside, ambiguous) per cell, from shapely point tests on the cell centres.

    Cell (r, c) has centre ((c + 1/2) W/n, (r + 1/2) H/m). ``inside`` is the closed rule
    (a tiny outward buffer makes boundary points count); ``ambiguous`` marks centres
    within ``BAND`` of the boundary.
    """
    rows, cols = shape
    yy, xx = np.meshgrid(
        (np.arange(rows) + 0.5) * height / rows, (np.arange(cols) + 0.5) * width / cols
    )
    yy, xx = yy.T, xx.T  # (rows, cols)
    poly = shapely.Polygon(corners)
    closed = poly.buffer(1e-12 * max(width, height), join_style="mitre")
    outer, inner = poly.buffer(BAND), poly.buffer(-BAND)
    for g in (closed, outer, inner):
        shapely.prepare(g)
    inside = shapely.contains_xy(closed, xx, yy)
    ambiguous = shapely.contains_xy(outer, xx, yy) & ~shapely.contains_xy(inner, xx, yy)
    return inside, ambiguous


def random_states(rng: np.random.Generator, n: int, width: float, height: float) -> np.ndarray:
    c = EnvConfig()
    return np.column_stack(
        [
            rng.uniform(-0.1 * width, 1.1 * width, n),
            rng.uniform(-0.1 * height, 1.1 * height, n),
            rng.uniform(c.z_min, c.z_max, n),
            rng.uniform(0, 2 * math.pi, n),
            rng.uniform(c.phi_min, math.pi / 2, n),
            rng.uniform(c.f_min, c.f_max, n),
        ]
    )


def test_cell_centres_by_hand() -> None:
    """Column c centre (c + 1/2) W/n, row r centre (r + 1/2) H/m; row 0 at low y."""
    xs, ys = cell_centres(10.0, 6.0, (3, 5))
    np.testing.assert_allclose(xs, [1.0, 3.0, 5.0, 7.0, 9.0])
    np.testing.assert_allclose(ys, [1.0, 3.0, 5.0])


def test_axis_aligned_rectangle_by_hand() -> None:
    """A rectangle x in [2.2, 6.9], y in [0.5, 3.1] on a 10 x 6 area of 1 m cells covers
    rows 0-2 and columns 2-6 (centres 2.5 ... 6.5 and 0.5 ... 2.5)."""
    rect = np.array([[[2.2, 0.5], [6.9, 0.5], [6.9, 3.1], [2.2, 3.1]]])
    mask = footprint_masks(rect, 10.0, 6.0, (6, 10))[0]
    expected = np.zeros((6, 10), dtype=bool)
    expected[0:3, 2:7] = True
    np.testing.assert_array_equal(mask, expected)


def test_masks_match_brute_force_on_random_footprints() -> None:
    """On 2,000 random states over random non-square areas and maps, the mask equals the
    shapely point-in-polygon test away from the boundary band, and rho agrees."""
    rng = np.random.default_rng(11)
    checked = non_trivial = exact_sums = 0
    for _ in range(200):
        width, height = rng.uniform(10, 150, 2)
        shape = (int(rng.integers(2, 60)), int(rng.integers(2, 60)))
        relevance = rng.random(shape)
        corners = footprint(random_states(rng, 10, width, height), SW, SH)
        masks = footprint_masks(corners, width, height, shape)
        assert masks.shape == (10, *shape)
        assert masks.dtype == bool
        rho = observed_relevance(masks, relevance)
        for b in range(10):
            inside, ambiguous = brute_force(corners[b], width, height, shape)
            np.testing.assert_array_equal(masks[b][~ambiguous], inside[~ambiguous])
            checked += 1
            non_trivial += 0 < inside.sum() < inside.size
            if not ambiguous.any():
                assert rho[b] == pytest.approx(relevance[inside].sum(), rel=1e-12, abs=1e-12)
                exact_sums += 1
    assert checked == 2000
    assert non_trivial > 500  # the test exercises partial coverage, not just empty masks
    assert exact_sums > 1900


def test_masks_match_brute_force_on_random_convex_polygons() -> None:
    """Random convex quadrilaterals (not camera footprints), partly off the map."""
    rng = np.random.default_rng(12)
    for _ in range(300):
        width, height = rng.uniform(5, 80, 2)
        shape = (int(rng.integers(2, 40)), int(rng.integers(2, 40)))
        while True:
            pts = rng.uniform([-0.3 * width, -0.3 * height], [1.3 * width, 1.3 * height], (8, 2))
            hull = shapely.MultiPoint(pts).convex_hull
            ring = shapely.get_exterior_ring(hull)
            coords = np.asarray(ring.coords)[:-1]
            if len(coords) >= 4:
                break
        coords = coords[:4]
        if not shapely.is_ccw(shapely.LinearRing(coords)):
            coords = coords[::-1]
        mask = footprint_masks(coords[None], width, height, shape)[0]
        inside, ambiguous = brute_force(coords, width, height, shape)
        np.testing.assert_array_equal(mask[~ambiguous], inside[~ambiguous])


def test_footprint_off_the_map_observes_nothing() -> None:
    """A footprint wholly outside [0, W] x [0, H] gives an empty mask."""
    off = np.array([[[-20.0, -20.0], [-5.0, -20.0], [-5.0, -5.0], [-20.0, -5.0]]])
    far = off + np.array([200.0, 300.0])
    masks = footprint_masks(np.concatenate([off, far]), 100.0, 60.0, (30, 50))
    assert not masks.any()


def test_footprint_larger_than_map_observes_everything() -> None:
    """A footprint containing the whole area observes every cell."""
    big = np.array([[[-1.0, -1.0], [101.0, -1.0], [101.0, 61.0], [-1.0, 61.0]]])
    assert footprint_masks(big, 100.0, 60.0, (30, 50)).all()


# --- the tie rule ------------------------------------------------------------------------


def nudge(corners: np.ndarray, rng: np.random.Generator, ulps: int = 3) -> np.ndarray:
    """Move every coordinate by up to ``ulps`` ulps in a random direction."""
    out = corners.copy()
    for _ in range(ulps):
        direction = np.where(rng.random(out.shape) < 0.5, -np.inf, np.inf)
        step = rng.random(out.shape) < 0.7
        out = np.where(step, np.nextafter(out, direction), out)
    return out


@pytest.mark.parametrize("psi", [0.0, math.pi / 2, math.pi, 3 * math.pi / 2])
def test_nadir_edges_through_cell_centres_are_included(psi: float) -> None:
    """z/f = 5/4 at nadir gives a 6 m x 8 m rectangle; centred on a cell centre of 1 m
    cells its edges pass exactly through centres, which are inside (closed polygon); a
    few-ulp perturbation of the corners changes nothing."""
    x, y = 50.5, 30.5
    corners = footprint(np.array([x, y, 10.0, psi, math.pi / 2, 8.0]), SW, SH)
    along, across = 3, 4  # half sides in whole cells
    rows, cols = np.mgrid[0:60, 0:100]
    dx, dy = cols + 0.5 - x, rows + 0.5 - y  # exact small integers
    if psi in (0.0, math.pi):
        expected = (np.abs(dx) <= along) & (np.abs(dy) <= across)
    else:
        expected = (np.abs(dy) <= along) & (np.abs(dx) <= across)
    assert expected.sum() == 7 * 9
    mask = footprint_masks(corners[None], 100.0, 60.0, (60, 100))[0]
    np.testing.assert_array_equal(mask, expected)
    closed, _ = brute_force(corners, 100.0, 60.0, (60, 100))
    np.testing.assert_array_equal(closed, expected)
    rng = np.random.default_rng(5)
    for _ in range(50):
        nudged = footprint_masks(nudge(corners, rng)[None], 100.0, 60.0, (60, 100))[0]
        np.testing.assert_array_equal(nudged, expected)


@pytest.mark.parametrize("psi", [math.pi / 4, 3 * math.pi / 4, 5 * math.pi / 4, 7 * math.pi / 4])
def test_diagonal_nadir_edges_through_cell_centres_are_included(psi: float) -> None:
    """At psi = pi/4 (mod pi/2) with half sides 3/sqrt(2) and 4/sqrt(2), centred on a cell
    centre, the edges lie on |dx + dy| = 3 and |dx - dy| = 4 (or swapped), through centres."""
    x, y = 40.5, 20.5
    zf = 2 * (3 / math.sqrt(2)) / SH  # along-heading half side s_h z/(2f) = 3/sqrt(2)
    corners = footprint(np.array([x, y, 8.0 * zf, psi, math.pi / 2, 8.0]), SW, SH)
    rows, cols = np.mgrid[0:45, 0:90]
    dx, dy = cols + 0.5 - x, rows + 0.5 - y
    # Heading (±1, ±1)/sqrt(2): the along coordinate is (±dx ± dy)/sqrt(2).
    hx, hy = round(math.cos(psi) * math.sqrt(2)), round(math.sin(psi) * math.sqrt(2))
    along = np.abs(hx * dx + hy * dy)
    across = np.abs(-hy * dx + hx * dy)
    expected = (along <= 3) & (across <= 4)
    assert (along == 3).any() and (across == 4).any()  # ties do occur
    mask = footprint_masks(corners[None], 90.0, 45.0, (45, 90))[0]
    np.testing.assert_array_equal(mask, expected)
    rng = np.random.default_rng(6)
    for _ in range(50):
        nudged = footprint_masks(nudge(corners, rng)[None], 90.0, 45.0, (45, 90))[0]
        np.testing.assert_array_equal(nudged, expected)


def exact_nadir_inside(
    states: np.ndarray, width: float, height: float, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """(inside, tie) for nadir states at psi = k pi/4, in extended precision.

    The rectangle is centre ± a h ± b q with a = s_h z/(2f), b = s_w z/(2f), h the
    heading and q its right; a centre is inside when |along| <= a and |across| <= b up to
    1e-12 m (``tie`` marks those within 1e-12 of an edge line).
    """
    ld = np.longdouble
    rows, cols = shape
    xs = (np.arange(cols, dtype=ld) + ld(0.5)) * (ld(width) / ld(cols))
    ys = (np.arange(rows, dtype=ld) + ld(0.5)) * (ld(height) / ld(rows))
    out = np.zeros((len(states), rows, cols), dtype=bool)
    tie = np.zeros_like(out)
    r2 = np.sqrt(ld(0.5))
    units = {0: (1, 0), 1: (r2, r2), 2: (0, 1), 3: (-r2, r2), 4: (-1, 0)}
    units |= {5: (-r2, -r2), 6: (0, -1), 7: (r2, -r2)}
    for b, (x, y, z, psi, _, f) in enumerate(states):
        k = round(psi / (math.pi / 4)) % 8
        hx, hy = (ld(v) for v in units[k])
        a = ld(SH) * ld(z) / (ld(2) * ld(f))
        w = ld(SW) * ld(z) / (ld(2) * ld(f))
        dx = xs[None, :] - ld(x)
        dy = ys[:, None] - ld(y)
        along = np.abs(hx * dx + hy * dy) - a
        across = np.abs(-hy * dx + hx * dy) - w
        eps = ld(1e-12)
        out[b] = (along <= eps) & (across <= eps)
        tie[b] = out[b] & ((np.abs(along) <= eps) | (np.abs(across) <= eps))
    return out, tie


def test_lattice_nadir_states_at_multiples_of_pi_over_4_are_exact() -> None:
    """Nadir lattice states with psi a multiple of pi/4, on a config whose lattice puts
    edges on cell centres: the mask equals an extended-precision closed-rectangle test,
    ties included, and survives few-ulp perturbations of the corners.

    W = 31, H = 62, K = 32 put x and y on whole metres; 1 m cells have centres at j + 1/2;
    z and f take the whole values 2..33 and 4..35, so s_h z/(2f) = 1.5 at z/f = 5/8 and
    s_w z/(2f) = 2.5 at z/f = 25/32: half sides of j + 1/2, edges through centres.
    """
    config = EnvConfig(
        width=31.0, height=62.0, map_shape=(62, 31), z_min=2.0, z_max=33.0, f_min=4.0,
        f_max=35.0, lattice_size=32,
    )  # fmt: skip
    lattice = Lattice.from_config(config)
    np.testing.assert_array_equal(lattice.z, np.arange(2.0, 34.0))
    np.testing.assert_array_equal(lattice.f, np.arange(4.0, 36.0))
    assert lattice.phi[-1] == math.pi / 2
    rng = np.random.default_rng(7)
    n = 800
    # Half the states from the tie-prone (z, f) pairs, half anywhere on the lattice.
    tie_pairs = np.array([[5, 8], [10, 16], [15, 24], [25, 32], [20, 32], [5, 24], [15, 32]])
    zf = np.where(
        (rng.random(n) < 0.5)[:, None],
        tie_pairs[rng.integers(0, len(tie_pairs), n)],
        np.column_stack([lattice.z[rng.integers(0, 32, n)], lattice.f[rng.integers(0, 32, n)]]),
    )
    states = np.column_stack(
        [
            lattice.x[rng.integers(0, 32, n)],
            lattice.y[rng.integers(0, 32, n)],
            zf[:, 0],
            lattice.psi[4 * rng.integers(0, 8, n)],
            np.full(n, lattice.phi[-1]),
            zf[:, 1],
        ]
    )
    corners = footprint(states, SW, SH)
    masks = footprint_masks(corners, config.width, config.height, config.map_shape)
    expected, tie = exact_nadir_inside(states, config.width, config.height, config.map_shape)
    assert tie.sum() > 500  # edges really do run through centres here
    np.testing.assert_array_equal(masks, expected)
    for _ in range(3):
        nudged = nudge(corners, rng)
        again = footprint_masks(nudged, config.width, config.height, config.map_shape)
        np.testing.assert_array_equal(again, expected)


def test_tie_tolerance_is_tiny_relative_to_cells() -> None:
    """The documented tolerance is a relative 1e-9: centres 1e-6 m outside are outside."""
    assert TIE_TOLERANCE <= 1e-8
    right = 4.5 - 1e-6
    rect = np.array([[[2.0, 0.0], [right, 0.0], [right, 3.0], [2.0, 3.0]]])
    mask = footprint_masks(rect, 10.0, 6.0, (6, 10))[0]
    assert not mask[:, 4].any()  # column 4 centre x = 4.5 lies 1e-6 outside
    assert mask[0:3, 2:4].all()


# --- penalty k ---------------------------------------------------------------------------

CORNERS = (16.0, 64.0, 256.0, 1024.0)


def test_penalty_exact_values() -> None:
    """Fig. 3 double ramp: 0 at a0, 1/2 half-way up, 1 on [a1, a2], 1/2 half-way down."""
    areas = [0.0, 10.0, 16.0, 40.0, 64.0, 100.0, 256.0, 640.0, 1024.0, 2000.0, 1e9]
    expected = [0.0, 0.0, 0.0, 0.5, 1.0, 1.0, 1.0, 0.5, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(penalty(np.array(areas), CORNERS), expected, atol=1e-15)
    assert penalty(28.0, CORNERS) == pytest.approx(0.25)  # (28 - 16) / 48
    assert penalty(832.0, CORNERS) == pytest.approx(0.25)  # (1024 - 832) / 768


@settings(max_examples=80, deadline=None)
@given(
    # Rounded so that ramp widths are 0 or >= 1e-6: a subnormal width overflows the division
    # to inf (then clipped, harmlessly) with a RuntimeWarning.
    corners=st.lists(st.floats(0, 1e4).map(lambda v: round(v, 6)), min_size=4, max_size=4).map(
        sorted
    ),
    areas=st.lists(st.floats(0, 2e4), min_size=2, max_size=20),
)
def test_penalty_shape_properties(corners: list[float], areas: list[float]) -> None:
    """k in [0, 1]; 0 below a0 and above a3; 1 on [a1, a2]; non-decreasing up to a1 and
    non-increasing from a2."""
    a0, a1, a2, a3 = corners
    areas_arr = np.sort(np.array(areas))
    k = penalty(areas_arr, corners)
    assert k.shape == areas_arr.shape
    assert ((k >= 0) & (k <= 1)).all()
    assert (k[areas_arr < a0] == 0).all()
    assert (k[areas_arr > a3] == 0).all()
    assert (k[(areas_arr >= a1) & (areas_arr <= a2)] == 1).all()
    rising = k[areas_arr <= a1]
    falling = k[areas_arr >= a2]
    assert (np.diff(rising) >= 0).all()
    assert (np.diff(falling) <= 0).all()


def test_penalty_steps_when_ramps_have_zero_width() -> None:
    """a0 == a1: k jumps to 1 at a0; a2 == a3: k is 1 at a3 and 0 just beyond."""
    up_step = (50.0, 50.0, 100.0, 200.0)
    k = penalty(np.array([49.999, 50.0, 50.001, 150.0]), up_step)
    np.testing.assert_allclose(k, [0.0, 1.0, 1.0, 0.5])
    down_step = (10.0, 20.0, 80.0, 80.0)
    k = penalty(np.array([15.0, 79.999, 80.0, 80.001]), down_step)
    np.testing.assert_allclose(k, [0.5, 1.0, 1.0, 0.0])
    both = (30.0, 30.0, 60.0, 60.0)
    k = penalty(np.array([29.0, 30.0, 45.0, 60.0, 61.0]), both)
    np.testing.assert_allclose(k, [0.0, 1.0, 1.0, 1.0, 0.0])


def test_penalty_of_scalar_is_scalar_array() -> None:
    """A float area gives a 0-d result."""
    assert np.ndim(penalty(100.0, CORNERS)) == 0
    assert float(penalty(100.0, CORNERS)) == 1.0


# --- rho ---------------------------------------------------------------------------------


def test_observed_relevance_equals_loop_sum() -> None:
    """rho(b) = sum of R over the cells of mask b, by explicit loops."""
    rng = np.random.default_rng(8)
    masks = rng.random((4, 7, 9)) < 0.3
    relevance = rng.random((7, 9))
    rho = observed_relevance(masks, relevance)
    assert rho.shape == (4,)
    for b in range(4):
        total = 0.0
        for r in range(7):
            for c in range(9):
                if masks[b, r, c]:
                    total += relevance[r, c]
        assert rho[b] == pytest.approx(total, rel=1e-12)
    assert observed_relevance(np.zeros((2, 7, 9), dtype=bool), relevance).tolist() == [0.0, 0.0]
    assert observed_relevance(np.ones((1, 7, 9), dtype=bool), relevance)[0] == pytest.approx(
        relevance.sum()
    )


def test_exclusive_ctor_counts_only_the_cells_no_other_drone_sees() -> None:
    relevance = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    masks = np.zeros((3, 2, 3), bool)
    masks[0, 0, :2] = True  # cells of relevance 1 and 2
    masks[1, 0, 1:] = True  # 2 and 3: the 2 is shared with drone 0
    masks[2, 1, 2] = True  # 6, alone
    k = np.array([1.0, 0.5, 2.0])
    # by hand: drone 0 alone on 1, drone 1 alone on 3, drone 2 alone on 6
    np.testing.assert_allclose(exclusive_ctor(masks, k, relevance), [1.0, 1.5, 12.0])
    # one drone: every cell it sees is its own, its plain CTOR
    np.testing.assert_allclose(exclusive_ctor(masks[:1], k[:1], relevance), [3.0])
