"""``python -m evaluation.site``: the shipped policy and the baselines over the example site,
its GIF and report, and the example site itself (roads, buildings, a perimeter, two zones)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from PIL import Image
from shapely.geometry import Point, Polygon

from evaluation import site
from swarm_patrol.geo import load_site


def test_the_example_site_holds_what_it_says() -> None:
    loaded = load_site("examples/site.geojson")
    assert (loaded.width, loaded.height, loaded.relevance.shape) == (160.0, 120.0, (120, 160))
    assert len(loaded.no_fly) == 2 and loaded.boundary is not None
    boundary = Polygon(loaded.boundary)
    rows, cols = np.nonzero(loaded.relevance)
    centres = [Point(c + 0.5, r + 0.5) for r, c in zip(rows, cols, strict=True)]
    assert all(boundary.covers(p) for p in centres[::50])  # relevance only inside it


def test_flying_the_shipped_policy_over_the_site(tmp_path) -> None:
    args = site.Args(out=tmp_path / "site", steps=150, gif_steps=6)
    folder = site.main(args)
    with open(folder / "summary.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["policy"] for r in rows] == [args.policy, "greedy", "zigzag"]
    assert all(0.0 < float(r["mean_S"]) <= 1.0 for r in rows)
    assert int(rows[2]["blocked_actions"]) == 0  # zig-zag routes around the zones
    with Image.open(folder / "site.gif") as gif:
        assert gif.n_frames == 7
    with Image.open(folder / "site.png") as frame:
        assert frame.size[0] > frame.size[1]  # the map, its colour bar and the S panel
    report = (folder / "report.md").read_text()
    assert "below the best baseline" in report and "site.gif" in report
    with pytest.raises(FileExistsError, match="not empty"):
        site.main(args)
