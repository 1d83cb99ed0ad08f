"""Relevance maps (paper sec. 3.1, docs/design.md section 2).

A relevance map is a finite, non-negative 2-D array ``R[m, n]``, not all zero, whose cell
(row r, column c) covers x in [c W/n, (c+1) W/n], y in [r H/m, (r+1) H/m]; row 0 is the
low-y edge. Every map is normalised to sum 1 on load, so CTOR is a fraction of all the
relevance. Maps come from an array, a ``.npy`` file, a grayscale image, or a seeded
random mixture of Gaussian blobs.

Images are read as a picture of the area seen from above, north (high y) at the top:
the image's top row becomes the map's last row.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".gif", ".tif", ".tiff")

MapSource = "np.ndarray | str | os.PathLike[str]"


def normalise_relevance(values: object, name: str = "relevance map") -> np.ndarray:
    """Validate a relevance array and scale it to sum 1.

    Raises:
        TypeError: not numeric.
        ValueError: not 2-D, empty, with NaN, inf or negative values, or all zero.
    """
    try:
        array = np.asarray(values)
    except Exception as exc:  # ragged nested lists and the like
        raise TypeError(f"{name} must be a 2-D numeric array, got {type(values).__name__}") from exc
    if array.dtype == object or not (np.issubdtype(array.dtype, np.number) or array.dtype == bool):
        raise TypeError(f"{name} must be a 2-D numeric array, got dtype {array.dtype}")
    if np.issubdtype(array.dtype, np.complexfloating):
        raise TypeError(f"{name} must be real, got dtype {array.dtype}")
    if array.ndim != 2:
        raise ValueError(f"{name} must be 2-D (rows, cols), got shape {array.shape}")
    if array.size == 0:
        raise ValueError(f"{name} must not be empty, got shape {array.shape}")
    array = array.astype(np.float64)
    bad = ~np.isfinite(array)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(
            f"{name} must be finite: {int(bad.sum())} NaN/inf value(s), first at "
            f"row {r}, col {c} ({array[r, c]!r})"
        )
    if (array < 0).any():
        r, c = np.argwhere(array < 0)[0]
        raise ValueError(
            f"{name} must be >= 0: {int((array < 0).sum())} negative value(s), first at "
            f"row {r}, col {c} ({array[r, c]!r})"
        )
    total = array.sum()
    if not total > 0:
        raise ValueError(f"{name} is all zero: at least one cell must have relevance > 0")
    return array / total


def load_relevance_map(source: np.ndarray | str | os.PathLike[str]) -> np.ndarray:
    """A normalised relevance map from an array, a ``.npy`` file or a grayscale image.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: the file cannot be read as a map, or the map is invalid.
    """
    if not isinstance(source, (str, os.PathLike)):
        return normalise_relevance(source)
    path = Path(source)
    if not path.is_file():
        raise FileNotFoundError(f"relevance map file not found: {str(path)!r}")
    suffix = path.suffix.lower()
    name = f"relevance map {str(path)!r}"
    if suffix == ".npy":
        try:
            array = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise ValueError(f"cannot read {name} as a .npy array: {exc}") from exc
        return normalise_relevance(array, name)
    if suffix in IMAGE_SUFFIXES:
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(path) as image:
                # Integer and float images keep their values; colour ones become luminance.
                if image.mode not in ("I", "I;16", "I;16B", "I;16L", "F", "L"):
                    image = image.convert("L")
                array = np.asarray(image, dtype=np.float64)
        except (UnidentifiedImageError, OSError, ValueError) as exc:
            raise ValueError(f"cannot read {name} as an image: {exc}") from exc
        return normalise_relevance(array[::-1].copy(), name)
    raise ValueError(
        f"cannot read {name}: unknown suffix {suffix!r}; use .npy or an image "
        f"({', '.join(IMAGE_SUFFIXES)})"
    )


def random_relevance_map(
    shape: tuple[int, int] = (100, 100),
    seed: int | np.random.Generator | None = None,
    *,
    n_blobs: tuple[int, int] = (3, 8),
    spread: tuple[float, float] = (0.08, 0.25),
) -> np.ndarray:
    """A seeded random map: a mixture of Gaussian blobs, normalised to sum 1.

    Each blob has a uniform random centre on the map, an axis-aligned spread drawn per
    axis from ``spread`` (fractions of the map's smaller side), and a weight in [0.2, 1].
    Same seed, same map. The defaults give maps whose exact K=8 optimum CTOR is about
    0.09 on average (0.065-0.15 over seeds 0-19 at the default camera), like the paper's
    0.063-0.10 (its Table 1).

    Args:
        shape: ``(m, n)`` rows and columns.
        seed: an int seed or a numpy ``Generator`` (consumed).
        n_blobs: inclusive range of the number of blobs.
        spread: range of the blobs' standard deviations, as fractions of min(m, n).
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    rows, cols = shape
    count = int(rng.integers(n_blobs[0], n_blobs[1] + 1))
    centre_r = rng.uniform(0, rows, count)
    centre_c = rng.uniform(0, cols, count)
    sigma = rng.uniform(spread[0], spread[1], (count, 2)) * min(rows, cols)
    weight = rng.uniform(0.2, 1.0, count)
    r = np.arange(rows)[:, None] + 0.5
    c = np.arange(cols)[None, :] + 0.5
    values = np.zeros(shape)
    for i in range(count):
        values += weight[i] * np.exp(
            -0.5 * (((r - centre_r[i]) / sigma[i, 0]) ** 2 + ((c - centre_c[i]) / sigma[i, 1]) ** 2)
        )
    return normalise_relevance(values, "random relevance map")
