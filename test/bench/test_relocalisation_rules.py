"""Acceptance rules replayed on relocaliser traces (bench/relocalisation_rules.py)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))
import relocalisation_rules as rr  # noqa: E402

PASS = dict.fromkeys(("inliers", "latest", "travel", "similarity", "spread", "residual"), True)


def step(travel: float, tx: float, error: float = 0.5, ok: bool = True) -> dict:
    """A keyframe at (travel, 0) in odometry whose best fit shifts it by tx."""
    return {
        "travel_m": travel,
        "error_m": error,
        "tests": {**PASS, "ambiguity": True, "latest": ok},
        "support": 10.0,
        "rival_support": 1.0,
        "chain_m": 0.0,
        "mean_similarity": 0.5,
        "best": [0.0, tx, 0.0],
        "xy": [travel, 0.0],
    }


def test_the_default_rule_places_after_the_confirmation_travel():
    steps = [step(t, 0.0) for t in (12.0, 14.0, 16.0, 18.0, 20.0)]
    got = rr.accept(steps)
    assert got is not None and got["travel_m"] == 18.0  # 6 m after 12
    assert rr.accept(steps, confirm_m=0.0)["travel_m"] == 12.0


def test_one_outlier_restarts_one_chain_but_not_two():
    steps = [step(12.0, 0.0), step(15.0, 0.0), step(16.0, 5.0), step(17.0, 0.0), step(18.0, 0.0)]
    assert rr.accept(steps, chains=1) is None
    assert rr.accept(steps, chains=2)["travel_m"] == 18.0
    # a fit that fails a test ends both
    failing = steps[:2] + [step(16.0, 0.0, ok=False)] + steps[3:]
    assert rr.accept(failing, chains=2) is None


def test_main_reports_each_rule_per_dataset(tmp_path, capsys):
    traces = {
        "ipin:t01/r02": [step(t, 0.0) for t in (12.0, 14.0, 16.0, 18.0)],
        "ipin:t01/r03": [step(t, 0.0, error=5.0) for t in (12.0, 18.0)],
    }
    path = tmp_path / "traces.json"
    path.write_text(json.dumps(traces))
    assert rr.main([str(path)]) == 0
    out = capsys.readouterr().out
    assert "default (two chains): ipin 2/2, 100% within 30 m, median 18.0 m, 1 wrong" in out
