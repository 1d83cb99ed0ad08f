"""Relevance maps (paper sec. 3.1, docs/design.md section 2).

A relevance map is a finite, non-negative 2-D array ``R[m, n]``, not all zero, whose cell
(row r, column c) covers x in [c W/n, (c+1) W/n], y in [r H/m, (r+1) H/m]; row 0 is the
low-y edge. Every map is normalised to sum 1 on load, so CTOR is a fraction of all the
relevance. Maps come from an array, a ``.npy`` file, a grayscale image, or a seeded
generator of a map family (:mod:`swarm_patrol.core.families`; Gaussian blobs by default).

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
    family: str = "blobs",
    n_blobs: tuple[int, int] | None = None,
    spread: tuple[float, float] | None = None,
) -> np.ndarray:
    """A seeded random map of a family of :mod:`swarm_patrol.core.families`, sum 1.

    The default family, Gaussian blobs: 3-8 blobs with uniform random centres, an
    axis-aligned spread drawn per axis from ``spread`` (fractions of the map's smaller
    side), and weights in [0.2, 1]. Same seed, same map. The defaults give maps whose exact
    K=8 optimum CTOR is about 0.09 on average (0.065-0.15 over seeds 0-19 at the default
    camera), like the paper's 0.063-0.10 (its Table 1). docs/maps.md describes every family.

    Args:
        shape: ``(m, n)`` rows and columns.
        seed: an int seed or a numpy ``Generator`` (consumed).
        family: a name of ``swarm_patrol.core.families.FAMILIES``.
        n_blobs: blobs only: inclusive range of the number of blobs (default (3, 8)).
        spread: blobs only: range of the blobs' standard deviations, as fractions of
            min(m, n) (default (0.08, 0.25)).

    Raises:
        ValueError: an unknown family, or blob options for another family.
    """
    from swarm_patrol.core import families

    if family == "blobs" and (n_blobs is not None or spread is not None):
        rng = families.family_rng("blobs", seed)
        values = families.blob_map(
            shape, rng, n_blobs or (3, 8), spread if spread is not None else (0.08, 0.25)
        )
        return normalise_relevance(values, "random relevance map")
    if n_blobs is not None or spread is not None:
        raise ValueError(f"n_blobs and spread apply to family 'blobs' only, got family={family!r}")
    return families.family_map(shape, seed, family)
