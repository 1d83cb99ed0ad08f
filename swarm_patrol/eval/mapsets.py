"""The maps a suite flies: seeds of a split in one or more map families, or folders of
the user's own maps (``--families``, ``--map-dir``; docs/maps.md).

A map is a :class:`MapSpec`, cheap to send to a worker, which builds the map itself. Without
either option every map is ``random_relevance_map(shape, seed)`` of the split's first
seeds, as the suites always flew. With ``--families`` each family flies the same seeds
(a family's seed is mixed with its name, so the families share no structure and the
splits stay disjoint per family). ``--map-dir`` adds one family per folder, named after
it: its ``.npy``/``.png``/``.jpg``/``.jpeg``/``.tif``/``.tiff`` files in sorted order, each
read with :func:`~swarm_patrol.core.maps.load_relevance_map` and, if its shape is not the
suite's ``map_shape``, resampled to it (so each is flown over the suite's area).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from swarm_patrol.core.families import check_family, resample
from swarm_patrol.core.maps import load_relevance_map, normalise_relevance, random_relevance_map
from swarm_patrol.seeds import map_seeds

#: The suffixes ``--map-dir`` reads.
MAP_SUFFIXES = (".npy", ".png", ".jpg", ".jpeg", ".tif", ".tiff")


@dataclasses.dataclass(frozen=True)
class MapSpec:
    """One map of a suite: a family's map of ``seed``, or the file ``path``.

    Attributes:
        family: A family name, or a ``--map-dir`` folder's name.
        seed: The map seed (for a file: its index in the sorted folder), what the start
            states are drawn from.
        path: The file of a ``--map-dir`` map; None for a family's map.
    """

    family: str
    seed: int
    path: str | None = None

    def load(self, shape: tuple[int, int]) -> np.ndarray:
        """The normalised map, of ``shape``."""
        if self.path is None:
            return random_relevance_map(shape, self.seed, family=self.family)
        relevance = load_relevance_map(self.path)
        if relevance.shape == tuple(shape):
            return relevance
        return normalise_relevance(resample(relevance, shape), f"resampled map {self.path!r}")


def map_files(directory: str | Path) -> list[Path]:
    """The map files of a ``--map-dir`` folder, sorted, each checked to load.

    Raises:
        NotADirectoryError: ``directory`` is not a folder.
        ValueError: the folder holds no map file, or a file is not a valid map (named).
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise NotADirectoryError(f"--map-dir: {str(folder)!r} is not a folder")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MAP_SUFFIXES)
    if not files:
        raise ValueError(
            f"--map-dir: {str(folder)!r} holds no map file ({', '.join(MAP_SUFFIXES)})"
        )
    for path in files:
        try:
            load_relevance_map(path)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"--map-dir: {path.name!r} is not a valid map: {exc}") from exc
    return files


def suite_maps(
    split: str,
    count: int,
    families: tuple[str, ...] = (),
    map_dirs: str | os.PathLike[str] | Sequence[str | os.PathLike[str]] = (),
) -> list[MapSpec]:
    """The maps of a suite: ``count`` seeds of ``split`` per family (blobs if no family and
    no folder), then every file of each folder of ``map_dirs`` (one path or several), each
    folder a family named after it.

    Raises:
        ValueError: an unknown family, a family or folder name given twice, or a bad folder.
    """
    for family in families:
        check_family(family, "--families")
    if len(set(families)) != len(families):
        raise ValueError(f"--families names a family twice: {list(families)}")
    folders = _folders_by_name(map_dirs)
    for name in folders:
        if name in families:
            raise ValueError(f"--map-dir's folder name {name!r} is also a family of --families")
    chosen = families or (() if folders else ("blobs",))
    seeds = map_seeds(split, count)
    specs = [MapSpec(family, seed) for family in chosen for seed in seeds]
    for name, folder in folders.items():
        specs += [MapSpec(name, i, str(path)) for i, path in enumerate(map_files(folder))]
    return specs


def _folders_by_name(
    map_dirs: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
) -> dict[str, Path]:
    """The ``--map-dir`` folders by the family name each gives its maps (its own name).

    Raises:
        ValueError: two folders of one name (their maps would merge into one family).
    """
    paths = [map_dirs] if isinstance(map_dirs, (str, os.PathLike)) else list(map_dirs)
    folders: dict[str, Path] = {}
    for path in map(Path, paths):
        name = path.resolve().name
        if name in folders:
            raise ValueError(
                f"--map-dir: {str(folders[name])!r} and {str(path)!r} are both named "
                f"{name!r}, and a folder's name is its family's; rename one"
            )
        folders[name] = path
    return folders
