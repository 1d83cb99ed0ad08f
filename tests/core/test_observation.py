"""Drone-centred, heading-up observation crops (paper sec. 3.4, docs/design.md section 7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm_patrol.config import EnvConfig
from swarm_patrol.core.observation import (
    box_mean,
    crop_indices,
    crop_offsets,
    gather,
    observation_peak,
    observed_map,
)

# A non-square area of 1 m cells: W = 80 (columns), H = 50 (rows).
W, H = 80.0, 50.0
SHAPE = (50, 80)
IDS = np.arange(1, 50 * 80 + 1, dtype=np.float64).reshape(SHAPE)  # > 0 everywhere


def cell_id(x: float, y: float) -> float:
    """The id of the 1 m cell containing the point (row = floor y, column = floor x)."""
    return IDS[math.floor(y), math.floor(x)]


def crop(
    values: np.ndarray,
    x: float,
    y: float,
    psi: float,
    size: int = 16,
    pixel: float = 1.0,
    width: float = W,
    height: float = H,
) -> np.ndarray:
    """One drone's (size, size) crop of a shared map."""
    shape = values.shape[-2:]
    index, inside = crop_indices(
        np.array([[x, y]]), np.array([psi]), crop_offsets(size, pixel), width, height, shape
    )
    return gather(values, index, inside).reshape(size, size)


def test_offsets_centre_the_drone_between_the_middle_pixels() -> None:
    """Rows 7 and 8 of a 16-pixel crop are 0.5 px ahead/behind; row 0 is 7.5 px ahead;
    columns grow to the right."""
    forward, right = (o.reshape(16, 16) for o in crop_offsets(16, 2.0))
    np.testing.assert_allclose(forward[:, 0], 2.0 * (7.5 - np.arange(16)))
    np.testing.assert_allclose(right[0], 2.0 * (np.arange(16) - 7.5))
    assert forward[7, 3] == 1.0 and forward[8, 3] == -1.0
    assert (forward == forward[:, :1]).all() and (right == right[:1]).all()


def test_psi_zero_ahead_is_up_and_right_is_minus_y() -> None:
    """Drone at (40, 25), psi = 0: pixel (i, j) shows the point 7.5 - i m ahead (+x) and
    j - 7.5 m to the right (-y)."""
    image = crop(IDS, 40.0, 25.0, 0.0)
    for i in range(16):
        for j in range(16):
            assert image[i, j] == cell_id(40.0 + 7.5 - i, 25.0 - (j - 7.5))
    # The row above the centre row is one cell further along +x, the column to the right
    # of the centre column one cell further along -y (one row of the map lower).
    assert image[7, 7] - image[8, 7] == 1.0  # +1 column
    assert image[8, 8] - image[8, 7] == -80.0  # -1 row


def test_marked_cell_appears_at_expected_pixel() -> None:
    """A single marked cell 5.5 m ahead and 0.5 m left of the drone lands on pixel (2, 7)
    at psi = 0; at psi = pi/2 the cell 5.5 m along +y and 0.5 m along +x (right) lands on
    pixel (2, 8)."""
    marked = np.zeros(SHAPE)
    marked[25, 45] = 1.0  # cell x in [45, 46], y in [25, 26]
    image = crop(marked, 40.0, 25.0, 0.0)  # point (45.5, 25.5) = ahead 5.5, left 0.5
    assert np.argwhere(image).tolist() == [[2, 7]]
    marked = np.zeros(SHAPE)
    marked[30, 40] = 1.0  # point (40.5, 30.5) = ahead 5.5 (+y), right 0.5 (+x)
    image = crop(marked, 40.0, 25.0, math.pi / 2)
    assert np.argwhere(image).tolist() == [[2, 8]]


def test_heading_points_to_row_zero_for_each_quarter_turn() -> None:
    """With a map of x (or of y), the crop's row 0 shows the far point along the heading."""
    cols = np.tile(np.arange(80, dtype=float) + 1, (50, 1))  # value = column + 1
    rows = np.tile(np.arange(50, dtype=float)[:, None] + 1, (1, 80))  # value = row + 1
    x, y = 40.0, 25.0
    # psi = 0 (+x up): x decreases down the rows, constant across columns.
    im = crop(cols, x, y, 0.0)
    assert (np.diff(im, axis=0) == -1).all() and (np.diff(im, axis=1) == 0).all()
    # psi = pi/2 (+y up): y decreases down the rows; right is +x so x grows across columns.
    im_y, im_x = crop(rows, x, y, math.pi / 2), crop(cols, x, y, math.pi / 2)
    assert (np.diff(im_y, axis=0) == -1).all() and (np.diff(im_y, axis=1) == 0).all()
    assert (np.diff(im_x, axis=1) == 1).all() and (np.diff(im_x, axis=0) == 0).all()
    # psi = pi (-x up): x grows down the rows; right is +y.
    im_x, im_y = crop(cols, x, y, math.pi), crop(rows, x, y, math.pi)
    assert (np.diff(im_x, axis=0) == 1).all() and (np.diff(im_y, axis=1) == 1).all()
    # psi = 3 pi/2 (-y up): y grows down the rows; right is -x.
    im_y, im_x = crop(rows, x, y, 3 * math.pi / 2), crop(cols, x, y, 3 * math.pi / 2)
    assert (np.diff(im_y, axis=0) == 1).all() and (np.diff(im_x, axis=1) == -1).all()


def test_rotation_by_pi_is_a_half_turn_of_the_image() -> None:
    """Turning the drone by pi rotates the crop by 180 degrees."""
    a = crop(IDS, 40.0, 25.0, 0.3)
    b = crop(IDS, 40.0, 25.0, 0.3 + math.pi)
    np.testing.assert_array_equal(b, a[::-1, ::-1])


def test_outside_the_map_is_zero() -> None:
    """At the corner (0, 0) looking +x, pixels behind (x < 0) or to the right (y < 0)
    are 0 and the rest are map values."""
    index, inside = crop_indices(
        np.array([[0.0, 0.0]]), np.array([0.0]), crop_offsets(16, 1.0), W, H, SHAPE
    )
    image = gather(IDS, index, inside).reshape(16, 16)
    inside = inside.reshape(16, 16)
    expected_inside = np.zeros((16, 16), dtype=bool)
    expected_inside[:8, :8] = True  # ahead (x > 0) and left (y > 0)
    np.testing.assert_array_equal(inside, expected_inside)
    assert (image[~expected_inside] == 0).all()
    assert (image[expected_inside] > 0).all()
    assert image[7, 7] == cell_id(0.5, 0.5)


def test_far_outside_the_map_is_all_zero() -> None:
    """A crop centred well off the map is all zero."""
    assert not crop(IDS, 40.0, 25.0 + 500.0, 1.0, width=W, height=H).any()


def test_border_samples_go_to_the_higher_cell() -> None:
    """From a cell centre, samples fall on cell borders; they take the higher cell, for
    psi = 0 and also psi = pi/2 where cos(psi) is only approximately 0."""
    x, y = 40.5, 25.5
    image = crop(IDS, x, y, 0.0)
    assert image[7, 8] == IDS[25, 41]  # sample (41.0, 25.0): row 25, column 41
    image = crop(IDS, x, y, math.pi / 2)
    assert image[7, 8] == IDS[26, 41]  # sample (41.0, 26.0): row 26, column 41


def test_pixel_size_scales_the_crop() -> None:
    """With 2 m pixels the crop spans twice the ground: pixel (i, j) samples 2(7.5 - i)
    ahead and 2(j - 7.5) right."""
    image = crop(IDS, 40.0, 25.0, 0.0, pixel=2.0)
    for i in range(16):
        for j in range(16):
            x, y = 40.0 + 2 * (7.5 - i), 25.0 - 2 * (j - 7.5)
            expected = cell_id(x, y) if 0 <= x < W and 0 <= y < H else 0.0
            assert image[i, j] == expected


def test_non_unit_cells() -> None:
    """Cells of 2 m x 5 m (W = 80, 40 columns; H = 50, 10 rows): samples find their cell."""
    values = np.arange(1, 401, dtype=float).reshape(10, 40)
    image = crop(values, 30.0, 20.0, 0.0, size=8, width=80.0, height=50.0)
    for i in range(8):
        for j in range(8):
            x, y = 30.0 + 3.5 - i, 20.0 - (j - 3.5)
            assert image[i, j] == values[math.floor(y / 5.0), math.floor(x / 2.0)]


def test_float32_maps_stay_float32() -> None:
    """Observation maps are float32; gathering does not promote them."""
    values = IDS.astype(np.float32)
    assert crop(values, 40.0, 25.0, 0.5).dtype == np.float32


@pytest.mark.parametrize("psi", [0.0, 0.4, 2.0, 4.5])
def test_gather_with_per_drone_maps(psi: float) -> None:
    """(N, m, n) maps: each drone samples its own map, equal to a shared-map gather of it."""
    rng = np.random.default_rng(0)
    maps = rng.random((3, *SHAPE)) + 1.0
    xy = np.array([[10.0, 10.0], [40.0, 25.0], [79.0, 49.0]])
    psis = np.array([psi, psi + 1.0, psi + 2.0])
    index, inside = crop_indices(xy, psis, crop_offsets(8, 1.0), W, H, SHAPE)
    stacked = gather(maps, index, inside)
    assert stacked.shape == (3, 64)
    for k in range(3):
        single = gather(maps[k], index[k : k + 1], inside[k : k + 1])
        np.testing.assert_array_equal(stacked[k], single[0])
        own = crop(maps[k], xy[k, 0], xy[k, 1], psis[k], size=8)
        np.testing.assert_array_equal(stacked[k].reshape(8, 8), own)
    shared = gather(maps[0], index, inside)
    assert not np.array_equal(shared[1], stacked[1])  # drone 1 did not read map 0


def test_boolean_masks_can_be_cropped() -> None:
    """Footprint masks can be cropped too: the one marked cell is the one non-zero pixel."""
    mask = np.zeros(SHAPE, dtype=bool)
    mask[25, 40] = True
    index, inside = crop_indices(
        np.array([[40.0, 25.0]]), np.array([0.0]), crop_offsets(4, 1.0), W, H, SHAPE
    )
    image = gather(mask, index, inside).reshape(4, 4)
    assert np.argwhere(image).tolist() == [[1, 1]]  # (40.5, 25.5): ahead 0.5, left 0.5


def brute_box_mean(values: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Each cell's mean over the rows x cols cells centred on it, cells off the map 0."""
    out = np.zeros_like(values, dtype=float)
    m, n = values.shape
    for r in range(m):
        for c in range(n):
            total = 0.0
            for rr in range(r - rows // 2, r + rows // 2 + 1):
                for cc in range(c - cols // 2, c + cols // 2 + 1):
                    if 0 <= rr < m and 0 <= cc < n:
                        total += values[rr, cc]
            out[r, c] = total / (rows * cols)
    return out


@pytest.mark.parametrize("window", [(1, 1), (3, 3), (3, 5), (5, 1)])
def test_box_mean_equals_a_brute_force_sum(window: tuple[int, int]) -> None:
    values = np.random.default_rng(3).random((12, 17))
    np.testing.assert_allclose(box_mean(values, window), brute_box_mean(values, *window))


def test_box_mean_by_hand() -> None:
    """One cell of 9 in a 3 x 3 window: a block of ones around it, less past the corner."""
    values = np.zeros((5, 6))
    values[2, 3] = 9.0
    expected = np.zeros((5, 6))
    expected[1:4, 2:5] = 1.0
    np.testing.assert_array_equal(box_mean(values, (3, 3)), expected)
    values[0, 0] = 9.0  # at the corner, four of the window's cells are on the map
    assert box_mean(values, (3, 3))[0, 0] == 1.0 and box_mean(values, (3, 3))[1, 1] == 1.0


def test_observed_map_over_its_peak() -> None:
    values = np.zeros((6, 6))
    values[3, 3] = 2.0
    assert observation_peak(values, (1, 1)) == 2.0
    assert observation_peak(values, (3, 3)) == pytest.approx(2.0 / 9.0)
    np.testing.assert_array_equal(observed_map(values, (1, 1), 2.0), values / 2.0)
    near = observed_map(values, (3, 3), observation_peak(values, (3, 3)))
    assert near.max() == pytest.approx(1.0) and (near > 0).sum() == 9


def test_a_point_narrower_than_a_pixel_shows_from_every_pose() -> None:
    """3.125 m pixels over 1 m cells: nearest samples miss a one-cell point from most
    positions and headings; the window mean (5 x 5 cells) shows it from every one."""
    values = np.zeros(SHAPE)
    values[25, 40] = 1.0
    offsets = crop_offsets(16, 3.125)
    rng = np.random.default_rng(0)
    xy = rng.uniform([30.0, 15.0], [50.0, 35.0], (400, 2))
    psi = rng.integers(0, 16, 400) * (math.pi / 8)
    index, inside = crop_indices(xy, psi, offsets, W, H, SHAPE)
    nearest = gather(observed_map(values, (1, 1), 1.0), index, inside)
    window = EnvConfig(obs_sampling="mean", obs_pixel=3.125).obs_window
    mean = gather(observed_map(values, window, observation_peak(values, window)), index, inside)
    assert (nearest.max(axis=1) == 0).mean() > 0.8
    assert (mean.max(axis=1) > 0).all()


@pytest.mark.parametrize("pixel", [1.0, 2.0, 3.125, 5.0, 7.5])
@pytest.mark.parametrize("area", [(80.0, 50.0, (50, 80)), (90.0, 60.0, (40, 30))])
def test_the_window_mean_shows_every_cell_at_any_heading(pixel: float, area: tuple) -> None:
    """Any one cell away from the edges, drones within four pixels of it at any heading:
    some pixel of the crop shows it (non-square cells of 3 m x 1.5 m in the second area)."""
    width, height, shape = area
    config = EnvConfig(
        width=width, height=height, map_shape=shape, obs_pixel=pixel, obs_sampling="mean"
    )
    window = config.obs_window
    offsets = crop_offsets(16, pixel)
    rng = np.random.default_rng(int(pixel * 8))
    for _ in range(20):
        values = np.zeros(shape)
        r, c = (
            rng.integers(window[0], shape[0] - window[0]),
            rng.integers(window[1], shape[1] - window[1]),
        )
        values[r, c] = 1.0
        centre = np.array([(c + 0.5) * width / shape[1], (r + 0.5) * height / shape[0]])
        xy = centre + rng.uniform(-4 * pixel, 4 * pixel, (200, 2))
        psi = rng.uniform(0.0, 2 * math.pi, 200)
        index, inside = crop_indices(xy, psi, offsets, width, height, shape)
        seen = gather(observed_map(values, window, observation_peak(values, window)), index, inside)
        assert (seen.max(axis=1) > 0).all()
