"""The results page reads the suites' summaries and judges each target by hand-made numbers."""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

import pytest

from evaluation.compare import Args, main


def _write(path: Path, rows: list[dict[str, object]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _static_row(policy: str, k8: float, actions: float) -> dict[str, object]:
    return {"policy": policy, "runs": 5000, "best_ctor": 0.1, "ratio_k8": k8,
            "ratio_k32": k8 - 0.02, "actions_ratio": actions}  # fmt: skip


def _results(tmp_path: Path, patrol_s: float, shared_s: float) -> Path:
    root = tmp_path / "results"
    _write(root / "static" / "summary.csv", [_static_row("policy (policy.pt)", 0.96, 1.6),
           _static_row("greedy", 0.80, 1.2), _static_row("random", 0.3, 3.5)])  # fmt: skip
    for name, flown in itertools.product(
        ("static_families", "static_area_60x60", "static_area_200x150"), ("", "_epsilon")
    ):
        blobs, points = ((0.96, 0.04), (0.85, 0.2)) if not flown else ((0.97, 0.03), (0.91, 0.1))
        _write(root / f"{name}{flown}" / "families.csv", [
            {"family": f, "policy": p, "runs": 500, "best_ctor": 0.1, "ratio_k8": k8,
             "worse_than_greedy": below, "protocol": side}
            for f, side, (mine, below) in (("blobs", "training", blobs),
                                           ("points", "held-out", points))
            for p, k8 in (("policy (policy.pt)", mine), ("greedy", 0.7))
        ])  # fmt: skip
    for name in ("patrol", "patrol_paper"):
        _write(root / name / "summary.csv", [
            {"policy": "models/x.pt", "mean_S": patrol_s},
            {"policy": "zigzag", "mean_S": 0.8},
            {"policy": "greedy", "mean_S": 0.7},
        ])  # fmt: skip
    for name, roads, rasters, worse in (
        ("patrol_families", 0.55, 0.63, 0.04),
        ("patrol_families_epsilon", 0.5, 0.6, 0.01),
    ):
        _write(root / name / "families.csv", [
            {"family": f, "policy": p, "runs": 50, "mean_S": v, "protocol": side,
             "worse_than_zigzag": worse if p.startswith("policy") else "nan"}
            for f, side, policy_s in (("roads", "training", roads),
                                      ("rasters", "held-out", rasters))
            for p, v in (("policy (x.pt)", policy_s), ("zigzag", 0.8), ("greedy", 0.7))
        ])  # fmt: skip
    _write(root / "swarm_n4" / "summary.csv", [
        {"n_drones": 4, "policy": p, "mean_S": s}
        for p, s in (("shared", shared_s), ("independent", 0.38), ("zigzag", 0.6), ("greedy", 0.4))
    ])  # fmt: skip
    _write(root / "swarm_families" / "families.csv", [
        {"n_drones": 4, "family": f, "policy": p, "mean_S": v, "protocol": side}
        for f, side, shared in (("blobs", "training", 0.34), ("terrain", "held-out", 0.36))
        for p, v in (("shared", shared), ("independent", 0.38), ("zigzag", 0.6), ("greedy", 0.4))
    ])  # fmt: skip
    for name, drones, inside in (("zones_n1", 1, 0), ("zones_n4", 4, 2)):
        _write(root / name / "families.csv", [
            {"n_drones": drones, "family": f, "policy": p, "mean_S": v, "protocol": side}
            for f, side, mine in (("roads", "training", 0.5), ("blobs", "training", 0.54),
                                  ("terrain", "held-out", 0.35))
            for p, v in (("policy (policy.pt)", mine), ("zigzag", 0.8), ("greedy", 0.6))
        ])  # fmt: skip
        _write(root / name / "episodes.csv", [
            {"policy": "policy (policy.pt)", "in_no_fly": inside},
            {"policy": "greedy", "in_no_fly": 5},
        ])  # fmt: skip
    _write(root / "battery_n4" / "episodes.csv", [
        {"policy": p, "mean_S": v, "lost": lost, "on_station": 0.4, "none_on_station": 0.1}
        for p, v, lost in (("policy", 0.6, 0), ("policy", 0.7, 1), ("zigzag", 0.9, 0),
                           ("zigzag", 0.9, 0), ("greedy", 0.7, 0), ("greedy", 0.8, 0))
    ])  # fmt: skip
    _write(root / "swarm" / "summary.csv", [
        {"n_drones": n, "policy": p, "mean_S": s / n}
        for n in (1, 2, 4, 8) for p, s in (("policy", 0.8), ("greedy", 0.9))
    ])  # fmt: skip
    return root


def test_targets_are_judged_from_the_summaries(tmp_path: Path) -> None:
    text = main(Args(results=_results(tmp_path, patrol_s=0.6, shared_s=0.36))).read_text()
    # Static: 0.96 >= 0.95 met; actions 1.6 > 1.5 missed by 0.1.
    assert "| CTOR / optimum K=8 | 92.27% | >= 0.95 | 0.9600 | 0.8000 | 0.3000 | met |" in text
    assert "missed by 0.100" in text
    # Static by family: blobs (training) 0.96 >= 0.95 on the 100 m area, points (held out)
    # 0.05 short of 0.90 with 20% of its runs below greedy's (15 points over 5%); on the
    # other areas every family's target is 0.90.
    assert "| blobs | training | 0.9600 | 0.7000 | 4.0% | 0.9500 | met / met |" in text
    assert "| points | held-out | 0.8500 | 0.7000 | 20.0% | 0.9000 | missed by 0.050 / " \
        "missed by 0.150 |" in text  # fmt: skip
    assert text.count("| blobs | training | 0.9600 | 0.7000 | 4.0% | 0.9000 | met / met |") == 2
    assert text.count("Means over the families: training 0.9600; held-out 0.8500.") == 3
    assert "--env-config evaluation/configs/area_200x150.json" in text
    # The second flight of each area, with exploration: its own table under each area.
    assert text.count("Flown with epsilon 0.3:") == 3
    assert "| blobs | training | 0.9700 | 0.7000 | 3.0% | 0.9500 | met / met |" in text
    assert text.count("| blobs | training | 0.9700 | 0.7000 | 3.0% | 0.9000 | met / met |") == 2
    assert text.count("| points | held-out | 0.9100 | 0.7000 | 10.0% | 0.9000 | met / " \
                      "missed by 0.050 |") == 3  # fmt: skip
    assert text.count("Means over the families: training 0.9700; held-out 0.9100.") == 3
    assert "--epsilon 0.3 --out results/static_area_60x60_epsilon" in text
    # Patrol: 1 - 0.6/0.8 = 25% vs zig-zag (met), 1 - 0.6/0.7 = 14.3% vs greedy (met).
    assert "| improvement vs zig-zag | ~20% | >= 25% | 0.2500 | 0.1250 | - | met |" in text
    assert "| improvement vs greedy | - | >= 10% | 0.1429 | - | - | met |" in text
    # Swarm: shared 0.36 is 10% below greedy 0.4 (met), independent 0.38 is 5% (missed).
    assert "| shared | 0.3600 | 0.1000 | 0.4000 | met |" in text and "missed by 0.050" in text
    assert "Shared weights win: mean S 0.3600 against 0.3800 (5.3% lower)" in text
    assert "S falls at every step from N = 1 to N = 8 for the learned policy" in text
    assert "python -m evaluation.static --policy models/static_n1/policy.pt" in text
    # By family: roads 1 - 0.55/0.7 = 21.4% (met), 1 - 0.55/0.8 = 31.25% (met); rasters (held
    # out) 1 - 0.63/0.7 = 10%, 5 short of 15%, and 1 - 0.63/0.8 = 21.25%, 3.75 short of 25%.
    assert "| roads | training | 0.5500 | 0.7000 | 0.8000 | 0.2143 | 0.3125 | met / met |" in text
    assert "| rasters | held-out | 0.6300 | 0.7000 | 0.8000 | 0.1000 | 0.2125 | missed by 0.050" \
        " / missed by 0.037 |" in text  # fmt: skip
    assert "training: 21.4% below greedy" in text and "held-out: 10.0% below greedy" in text
    # With exploration: roads 1 - 0.5/0.7 = 28.6%, 1 - 0.5/0.8 = 37.5%; rasters 1 - 0.6/0.7 =
    # 14.3%, 1 - 0.6/0.8 = 25%; worse than zig-zag 0.01 x 50 x 2 = 1 of 100 (greedily 4).
    assert "training: 28.6% below greedy and 37.5% below zig-zag; held-out: 14.3% below " \
        "greedy and 25.0% below zig-zag" in text  # fmt: skip
    assert "Episodes worse than zig-zag: 1 of 100, against 4 flown greedily" in text
    # Four drones by family: blobs 1 - 0.34/0.4 = 15% (met); terrain (held out) 1 - 0.36/0.4
    # = 10%, 2 short of 12%; independent 1 - 0.38/0.4 = 5% on both.
    assert (
        "| blobs | training | 0.3400 | 0.3800 | 0.4000 | 0.6000 | 0.1500 | 0.0500 | met |" in text
    )
    assert "| terrain | held-out | 0.3600 | 0.3800 | 0.4000 | 0.6000 | 0.1000 | 0.0500 | " \
        "missed by 0.020 |" in text  # fmt: skip
    assert "training: shared 15.0% and independent 5.0% below greedy" in text
    # Zones, training side: roads 1 - 0.5/0.6 = 16.7%, blobs 1 - 0.54/0.6 = 10% (the worst,
    # 5 short of 15%), mean 13.3%; held out: terrain 1 - 0.35/0.6 = 41.7%. Four drones
    # have 2 states inside a zone (greedy's 5 are not counted).
    assert "| 1 | training | 0.5200 | 0.6000 | 0.8000 | 0.1333 | blobs 10.0% | 0 | " \
        "missed by 0.050 |" in text  # fmt: skip
    assert "| 1 | held-out | 0.3500 | 0.6000 | 0.8000 | 0.4167 | terrain 41.7% | 0 | met |" in text
    assert "| 4 | held-out | 0.3500 | 0.6000 | 0.8000 | 0.4167 | terrain 41.7% | 2 | missed: " \
        "2 states inside a zone |" in text  # fmt: skip
    # Batteries: policy 0.65 is 1 - 0.65/0.75 = 13.3% below greedy, but lost a drone.
    assert "| policy | 0.6500 | 1 | 1 of 2 | 0.4000 | 0.1000 |" in text
    assert "The policy is 13.3% below greedy: missed: 1 drones lost." in text


def test_a_missed_patrol_target_says_by_how_much(tmp_path: Path) -> None:
    text = main(Args(results=_results(tmp_path, patrol_s=0.7, shared_s=0.39))).read_text()
    # 1 - 0.7/0.8 = 0.125: 0.125 short of 0.25; vs greedy 0: 0.1 short.
    assert "missed by 0.125" in text and "missed by 0.100" in text


def test_a_missing_report_is_named(tmp_path: Path) -> None:
    root = _results(tmp_path, 0.6, 0.36)
    (root / "swarm_n4" / "summary.csv").unlink()
    with pytest.raises(FileNotFoundError, match="swarm_n4"):
        main(Args(results=root))
