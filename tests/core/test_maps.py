"""Relevance maps: validation, normalisation, files and random maps (docs/design.md section 2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from swarm_patrol.core.maps import load_relevance_map, normalise_relevance, random_relevance_map


def test_normalise_sums_to_one_and_keeps_proportions() -> None:
    """R / sum(R): sums to 1, ratios between cells kept, float64, input untouched."""
    values = np.array([[1, 2, 0], [3, 0, 4]])
    out = normalise_relevance(values)
    assert out.dtype == np.float64
    assert out.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(out, values / 10.0)
    np.testing.assert_array_equal(values, [[1, 2, 0], [3, 0, 4]])


def test_normalise_accepts_nested_lists_and_bool() -> None:
    """Lists of numbers and boolean masks are numeric maps."""
    np.testing.assert_allclose(normalise_relevance([[1.0, 3.0]]), [[0.25, 0.75]])
    np.testing.assert_allclose(normalise_relevance(np.array([[True, False]])), [[1.0, 0.0]])


@pytest.mark.parametrize(
    ("values", "error", "words"),
    [
        (np.array([[1.0, np.nan]]), ValueError, ["finite", "nan"]),
        (np.array([[1.0, np.inf]]), ValueError, ["finite", "inf"]),
        (np.array([[1.0, -np.inf]]), ValueError, ["finite"]),
        (np.array([[1.0, -0.5]]), ValueError, ["negative"]),
        (np.zeros((3, 4)), ValueError, ["all zero"]),
        (np.array([1.0, 2.0]), ValueError, ["2-d"]),
        (np.ones((2, 2, 2)), ValueError, ["2-d"]),
        (np.ones((0, 3)), ValueError, ["empty"]),
        (np.ones((3, 0)), ValueError, ["empty"]),
        ([["a", "b"], ["c", "d"]], TypeError, ["numeric"]),
        (np.array([[1.0, None]], dtype=object), TypeError, ["numeric"]),
        (np.array([[1, 2]], dtype=object), TypeError, ["numeric"]),
        ([[1.0, 2.0], [3.0]], TypeError, ["numeric"]),
        (np.array([[1 + 1j, 2]]), TypeError, ["real"]),
    ],
    ids=[
        "nan", "inf", "-inf", "negative", "all-zero", "1-d", "3-d", "empty-rows",
        "empty-cols", "strings", "object-none", "object-ints", "ragged", "complex",
    ],
)  # fmt: skip
def test_normalise_rejects_invalid_maps(values: object, error: type, words: list[str]) -> None:
    """Every invalid map raises the documented error type with a message naming the problem."""
    with pytest.raises(error) as info:
        normalise_relevance(values, name="my map")
    message = str(info.value).lower()
    assert "my map" in message
    for word in words:
        assert word in message


def test_nan_message_locates_the_cell() -> None:
    """The NaN error says where the first bad value is."""
    values = np.ones((3, 4))
    values[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"row 2, col 1"):
        normalise_relevance(values)


# --- files -------------------------------------------------------------------------------


def test_missing_file_raises_file_not_found(tmp_path: Path) -> None:
    """A path that does not exist is FileNotFoundError naming it."""
    path = tmp_path / "nope.npy"
    with pytest.raises(FileNotFoundError, match=r"nope\.npy"):
        load_relevance_map(path)
    with pytest.raises(FileNotFoundError, match=r"nope\.npy"):
        load_relevance_map(str(path))


def test_npy_round_trip(tmp_path: Path) -> None:
    """A saved non-square array loads back normalised, same orientation."""
    values = np.arange(1.0, 13.0).reshape(3, 4)
    path = tmp_path / "map.npy"
    np.save(path, values)
    np.testing.assert_allclose(load_relevance_map(path), values / values.sum())
    np.testing.assert_allclose(load_relevance_map(str(path)), values / values.sum())


def test_array_source_is_normalised() -> None:
    """An array is validated and normalised directly."""
    np.testing.assert_allclose(load_relevance_map(np.array([[2.0, 6.0]])), [[0.25, 0.75]])


def test_truncated_npy_names_the_file(tmp_path: Path) -> None:
    """A .npy cut short is ValueError naming the file."""
    path = tmp_path / "cut.npy"
    np.save(path, np.ones((20, 30)))
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.npy"):
        load_relevance_map(path)


def test_pickled_npy_is_refused_naming_the_file(tmp_path: Path) -> None:
    """An object-array .npy (needs pickle) is ValueError naming the file."""
    path = tmp_path / "obj.npy"
    np.save(path, np.array([[1, None]], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match=r"obj\.npy"):
        load_relevance_map(path)


def test_invalid_npy_content_names_the_file(tmp_path: Path) -> None:
    """A readable .npy holding a 1-D array fails validation with the file's name."""
    path = tmp_path / "flat.npy"
    np.save(path, np.ones(5))
    with pytest.raises(ValueError, match=r"flat\.npy.*2-D|2-D.*flat\.npy"):
        load_relevance_map(path)


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".bmp"])
def test_garbage_image_names_the_file(tmp_path: Path, suffix: str) -> None:
    """A file with an image suffix but garbage bytes is ValueError naming the file."""
    path = tmp_path / f"junk{suffix}"
    path.write_bytes(b"this is not an image" * 50)
    with pytest.raises(ValueError, match=f"junk\\{suffix}"):
        load_relevance_map(path)


def test_truncated_png_names_the_file(tmp_path: Path) -> None:
    """A PNG cut short is ValueError naming the file."""
    path = tmp_path / "cut.png"
    Image.fromarray(np.random.default_rng(0).integers(0, 255, (40, 60), dtype=np.uint8)).save(path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.png"):
        load_relevance_map(path)


def test_unknown_suffix_names_the_file(tmp_path: Path) -> None:
    """A .txt (or no suffix) is ValueError naming the file and the suffix."""
    path = tmp_path / "map.txt"
    path.write_text("1 2 3")
    with pytest.raises(ValueError, match=r"map\.txt.*\.txt"):
        load_relevance_map(path)
    bare = tmp_path / "mapfile"
    bare.write_text("1 2 3")
    with pytest.raises(ValueError, match="mapfile"):
        load_relevance_map(bare)


def test_png_top_row_is_highest_y(tmp_path: Path) -> None:
    """A grayscale PNG seen from above: the image's top row is the map's last row (high y),
    columns keep their left-to-right order, shape is (image height, image width)."""
    image = np.array(
        [[10, 20, 30, 40, 50], [60, 70, 80, 90, 100], [110, 120, 130, 140, 150]], dtype=np.uint8
    )
    path = tmp_path / "map.png"
    Image.fromarray(image, mode="L").save(path)
    loaded = load_relevance_map(path)
    assert loaded.shape == (3, 5)
    expected = image[::-1].astype(float)
    np.testing.assert_allclose(loaded, expected / expected.sum())
    assert loaded[-1, 0] == loaded.min()  # top-left pixel (10) is the last row's first cell


def test_16_bit_png_keeps_proportions(tmp_path: Path) -> None:
    """A 16-bit grayscale PNG is a grayscale image too: its values load in proportion,
    not clipped to 8 bits."""
    image = np.array([[0, 1000, 30000], [65535, 500, 2000]], dtype=np.uint16)
    path = tmp_path / "deep.png"
    Image.fromarray(image).save(path)
    with Image.open(path) as check:
        assert check.mode.startswith("I")  # Pillow really wrote 16 bits
    expected = image[::-1].astype(float)
    np.testing.assert_allclose(load_relevance_map(path), expected / expected.sum(), rtol=1e-9)


def test_float_tiff_keeps_proportions(tmp_path: Path) -> None:
    """A 32-bit float grayscale TIFF loads in proportion (no rounding to 0..255)."""
    image = np.array([[0.1, 0.5], [2.0, 0.25]], dtype=np.float32)
    path = tmp_path / "float.tif"
    Image.fromarray(image).save(path)
    expected = image[::-1].astype(float)
    np.testing.assert_allclose(load_relevance_map(path), expected / expected.sum(), rtol=1e-6)


def test_rgb_png_is_read_as_luminance(tmp_path: Path) -> None:
    """A colour PNG loads as one 2-D map; a white pixel outweighs a black one."""
    rgb = np.zeros((2, 3, 3), dtype=np.uint8)
    rgb[0, 0] = 255  # top-left white
    rgb[1, 2] = 128
    path = tmp_path / "rgb.png"
    Image.fromarray(rgb, mode="RGB").save(path)
    loaded = load_relevance_map(path)
    assert loaded.shape == (2, 3)
    assert loaded[1, 0] > loaded[0, 2] > 0  # white (top row) is now row 1
    assert loaded.sum() == pytest.approx(1.0)


def test_jpeg_loads(tmp_path: Path) -> None:
    """A JPEG loads: right shape, sums to 1, the bright top half ends up at high y."""
    image = np.zeros((32, 48), dtype=np.uint8)
    image[:16] = 240
    image[16:] = 20
    path = tmp_path / "map.jpeg"
    Image.fromarray(image, mode="L").save(path, quality=95)
    loaded = load_relevance_map(path)
    assert loaded.shape == (32, 48)
    assert loaded.sum() == pytest.approx(1.0)
    assert loaded[16:].sum() > 5 * loaded[:16].sum()
    upper = tmp_path / "MAP.JPG"
    Image.fromarray(image, mode="L").save(upper, format="JPEG")
    assert load_relevance_map(upper).shape == (32, 48)


def test_all_black_image_is_all_zero_error(tmp_path: Path) -> None:
    """A black image is an all-zero map: ValueError naming the file."""
    path = tmp_path / "black.png"
    Image.fromarray(np.zeros((4, 4), dtype=np.uint8)).save(path)
    with pytest.raises(ValueError, match=r"black\.png.*all zero"):
        load_relevance_map(path)


# --- random maps -------------------------------------------------------------------------


def test_random_map_same_seed_same_map() -> None:
    """Same int seed, same map; an equally seeded Generator gives it too."""
    a = random_relevance_map((30, 50), seed=4)
    b = random_relevance_map((30, 50), seed=4)
    np.testing.assert_array_equal(a, b)
    c = random_relevance_map((30, 50), seed=np.random.default_rng(4))
    np.testing.assert_array_equal(a, c)


def test_random_map_different_seeds_differ() -> None:
    """Ten seeds give ten different maps."""
    maps = [random_relevance_map((20, 35), seed=s) for s in range(10)]
    for i in range(10):
        for j in range(i + 1, 10):
            assert not np.allclose(maps[i], maps[j])


def test_random_map_consumes_a_generator() -> None:
    """Two draws from one Generator differ (the generator is advanced)."""
    rng = np.random.default_rng(9)
    assert not np.allclose(random_relevance_map((16, 24), rng), random_relevance_map((16, 24), rng))


@pytest.mark.parametrize("shape", [(30, 70), (70, 30), (1, 9), (100, 100)])
def test_random_map_is_a_valid_normalised_map(shape: tuple[int, int]) -> None:
    """Shape (m, n) respected exactly, finite, >= 0, sums to 1, not constant."""
    values = random_relevance_map(shape, seed=3)
    assert values.shape == shape
    assert np.isfinite(values).all()
    assert (values >= 0).all()
    assert values.sum() == pytest.approx(1.0)
    if values.size > 10:
        assert values.max() > 2 * values.mean()  # blobs, not a flat map


def test_random_map_blob_centres_follow_the_shape() -> None:
    """A single blob is brightest where its centre is; over many seeds the peaks spread over
    both axes of a non-square map (no transposition or clipping of centres)."""
    rows, cols = 20, 80
    peaks = []
    for s in range(40):
        values = random_relevance_map((rows, cols), seed=s, n_blobs=(1, 1))
        peaks.append(np.unravel_index(values.argmax(), values.shape))
    peaks_arr = np.array(peaks)
    assert peaks_arr[:, 0].max() >= rows // 2 and peaks_arr[:, 0].min() < rows // 2
    assert peaks_arr[:, 1].max() >= 3 * cols // 4 and peaks_arr[:, 1].min() < cols // 4
