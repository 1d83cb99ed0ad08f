"""Map seeds of the training, validation and test splits (docs/design.md section 9).

Every random relevance map is ``random_relevance_map(shape, seed)`` (or an env reset
with ``options={"map_seed": seed}``) for one integer seed; the three splits below never
overlap, so no map used to pick a model or to report a result was seen in training.

* ``TRAIN``: seeds 0 .. 999,999. Training code draws its map seeds from here.
* ``VALIDATION``: 1,000,000 .. 1,000,999 (model selection, tuning).
* ``TEST``: 2,000,000 .. 2,000,999 (the reported figures; the evaluation entry points use
  its first M seeds, in order).
"""

from __future__ import annotations

import numpy as np

from swarm_patrol.checks import check_choice

TRAIN = range(0, 1_000_000)
VALIDATION = range(1_000_000, 1_001_000)
TEST = range(2_000_000, 2_001_000)

SPLITS: dict[str, range] = {"train": TRAIN, "validation": VALIDATION, "test": TEST}


def check_disjoint(splits: dict[str, range] | None = None) -> None:
    """Raise ``ValueError`` if any two splits share a seed."""
    splits = SPLITS if splits is None else splits
    names = list(splits)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            ra, rb = splits[a], splits[b]
            if ra.step != 1 or rb.step != 1:
                overlap = set(ra) & set(rb)
            else:
                overlap = range(max(ra.start, rb.start), min(ra.stop, rb.stop))
            if len(overlap):
                raise ValueError(f"seed splits {a!r} and {b!r} overlap ({len(overlap)} seeds)")


def split_of(seed: int) -> str:
    """Name of the split that holds ``seed``.

    Raises:
        ValueError: the seed is in no split.
    """
    for name, seeds in SPLITS.items():
        if seed in seeds:
            return name
    raise ValueError(f"map seed {seed} is in no split ({', '.join(SPLITS)})")


def map_seeds(split: str, count: int) -> list[int]:
    """The first ``count`` seeds of a split, in order.

    Raises:
        ValueError: unknown split, or ``count`` out of range.
    """
    check_choice("split", split, sorted(SPLITS))
    seeds = SPLITS[split]
    if not 1 <= count <= len(seeds):
        raise ValueError(f"count must be in [1, {len(seeds)}] for split {split!r}, got {count}")
    return list(seeds[:count])


def training_map_seeds(rng: np.random.Generator, count: int) -> np.ndarray:
    """``count`` map seeds drawn uniformly from ``TRAIN`` with a passed-in generator."""
    return rng.integers(TRAIN.start, TRAIN.stop, size=count)


check_disjoint()
