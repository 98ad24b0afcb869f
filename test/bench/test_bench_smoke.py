"""Each benchmark's --smoke mode runs and writes its JSON, so the scripts cannot rot.

No timing assertions: the numbers belong to `make bench`, not to the test suite.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from timing import scaled

REPO = Path(__file__).resolve().parents[2]
BENCH = REPO / "bench"


def _smoke(script: str, out: Path, *extra: str, env=None, timeout: float = 120) -> dict:
    """Run one benchmark in --smoke mode (at most scaled(timeout)); its JSON."""
    proc = subprocess.run(
        [sys.executable, str(BENCH / script), "--smoke", "--out", str(out), *extra],
        capture_output=True,
        text=True,
        timeout=scaled(timeout),
        cwd=REPO,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    name = script.removeprefix("bench_").removesuffix(".py")
    data = json.loads((out / f"{name}.json").read_text())
    assert data["smoke"] is True and data["machine"]["nproc"] >= 1
    return data


def test_detection_smoke(tmp_path):
    d = _smoke("bench_detection.py", tmp_path)
    assert [p["map_size"] for p in d["points"]] == [150, 400]
    first, second = d["points"]
    assert first["fast"]["total"]["n"] > 0 and first["reference"]["measured"] is True
    # the literal reference finds the same candidates as the inverted index
    assert first["reference"]["candidates_agree_with_fast"] == first["reference"]["samples"]
    assert second["reference"]["measured"] is False  # beyond --ref-max-size: extrapolated
    assert 30 <= d["config"]["visibility"]["median"] <= 250


def test_backend_smoke(tmp_path):
    d = _smoke("bench_backend.py", tmp_path)
    assert d["closures"] > 0 and d["closure_status"].get("added", 0) == d["closures"]
    assert d["points"][-1]["loop_update"]["n"] > 0
    assert d["points"][-1]["odometry_update"]["n"] > 0
    assert d["points"][-1]["per_keyframe_ms"] > 0
    assert d["points"][-1]["loop_batch_update"]["n"] > 0  # closures reach iSAM2 in a batch


def test_offline_smoke(tmp_path):
    d = _smoke("bench_offline.py", tmp_path)
    assert d["keyframes"] > 50 and d["realtime_factor"] > 0
    assert d["data_duration_s"] == pytest.approx(120.0, abs=2.0)


def test_memory_smoke(tmp_path):
    d = _smoke("bench_memory.py", tmp_path)
    assert d["keyframes_mb"] > 0 and d["detector_mb"] > 0
    assert d["per_10k"]["bytes_per_keyframe"] > 1000  # ~130 APs per keyframe


@pytest.mark.ros
@pytest.mark.timing
def test_live_smoke(tmp_path):
    pytest.importorskip("rclpy")
    pytest.importorskip("wifi_loop_closure_msgs.msg")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    dom = 210 + (os.getpid() * 3) % 20  # clear of the run-wide and node-test domain ids
    d = _smoke("bench_live.py", tmp_path, "--domain-id", str(dom), env=env)
    assert d["node_exit_code"] == 0
    assert d["fingerprints_sent"] > 0 and d["keyframes_received"] > 0
    assert [s["rate"] for s in d["steps"]] == [5.0, 20.0]


def test_run_all_summary(tmp_path):
    """run_all's summary from the smoke JSONs (no re-run: the scripts are tested above)."""
    sys.path.insert(0, str(BENCH))
    import run_all

    det = {
        "points": [
            {
                "map_size": 10000,
                "fast": {"total": {"median_ms": 1.0, "p95_ms": 2.0}},
                "speedup_median": 60.0,
                "reference": {
                    "measured": True,
                    "total": {"median_ms": 60.0},
                    "candidate_recall": 0.98,
                    "candidates_above_threshold": 50,
                    "samples": 8,
                },
            }
        ]
    }
    be = {
        "points": [
            {
                "map_size": 10000,
                "odometry_update": {"median_ms": 0.1, "p95_ms": 1.0},
                "loop_update": {"median_ms": 0.1, "p95_ms": 0.2},
                "per_keyframe_ms": 0.6,
                "loop_batch_update": {"median_ms": 5.0, "p95_ms": 9.0},
            }
        ]
    }
    rows = run_all.goals(
        {
            "detection": det,
            "backend": be,
            "offline": {"realtime_factor": 999.0, "data_duration_s": 3600},
        }
    )
    for r in rows:  # issue 14 §5: one entry per figure, {name, goal, measured, unit, met}
        assert {"name", "goal", "measured", "unit", "met"} <= set(r), r
    assert len({r["name"] for r in rows}) == len(rows)
    met = {r["name"]: r["met"] for r in rows}
    # the amortised cost, not the per-call median (a queued call costs nothing)
    assert met["isam2_per_keyframe_10k_mean"] is False
    assert met["isam2_loop_batch_update_10k_median"] is True
    verdict = {r["goal"]: r["met"] for r in rows if r["goal"] != "-" and r["figure"] in (1, 2, 3)}
    assert verdict == {
        "<= 2 ms": True,
        "<= 20 ms": True,
        ">= 50x": True,
        ">= 0.99": False,  # candidate recall 0.98
        "<= 0.5 ms": False,
        "<= 10 ms": True,
        ">= 1000x": False,
    }
    # the real-data targets of issues 10 and 16, from real_data.json's aggregates
    agg = {
        "ipin": {
            "mean_precision": 1.0,
            "mean_recall": 0.7,
            "sessions": 8,
            "sessions_made_worse": 2,
            "sessions_with_closures": 8,
        },
        "all": {"mean_ate_reduction_3_true": 0.5, "sessions": 8},
    }
    real_data = {
        "aggregates": agg,
        "wall_s": 812.0,
        "sessions": 2,
        "jobs": 1,
        "rows": [
            {"dataset": "ipin", "wall_time_s": 300.0},
            {"dataset": "ipin", "wall_time_s": 500.0},
        ],
    }
    got = run_all.goals({"real_data": real_data})
    real = {r["what"]: r["met"] for r in got if r["figure"] == "real" and r["goal"] != "-"}
    assert real == {
        "ipin: mean precision": True,
        "ipin: mean recall": False,
        "all: mean ATE reduction, sessions with >= 3 true closures": True,
        "ipin: sessions the closures made worse (ATE > 1.02x odometry)": False,
    }
    walls = {r["name"]: r["measured"] for r in got if "wall_time" in r["name"]}
    assert walls == {
        "real_data_wall_time": 812.0,
        "real_data_ipin_longest_session_wall_time": 500.0,
    }


DATASETS = REPO / ".." / "shared" / "datasets"


@pytest.mark.dataset
def test_real_data_smoke(tmp_path):
    """bench/real_data.py on a few short real sessions: rows, aggregates, JSON and markdown."""
    if not (DATASETS / "ipin2023_track3").is_dir():
        pytest.skip(f"datasets not found at {DATASETS.resolve()}")
    proc = subprocess.run(
        [
            sys.executable,
            str(BENCH / "real_data.py"),
            "--datasets",
            "ms_ilc,ipin",
            "--sessions",
            "ipin:t21,ms_ilc:site2_F1/s2",
            "--jobs",
            "2",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    d = json.loads((tmp_path / "real_data.json").read_text())
    assert [(r["dataset"], r["session"]) for r in d["rows"]] == [
        ("ms_ilc", "site2_F1/s2"),
        ("ipin", "t21"),
    ]
    ipin = d["rows"][1]
    assert ipin["error"] is None and ipin["keyframes"] > 50 and ipin["loop_closures"] >= 1
    assert ipin["true_positives"] + ipin["false_positives"] == ipin["loop_closures"]
    assert 0 <= ipin["precision"] <= 1 and ipin["ate_odometry_m"] > 0
    agg = d["aggregates"]
    assert set(agg) == {"ms_ilc", "ipin", "all"} and agg["all"]["sessions"] == 2
    assert agg["ipin"]["mean_precision"] == ipin["precision"]
    md = (tmp_path / "real_data.md").read_text()
    assert "| ipin | t21 |" in md and "## Aggregates" in md


def test_long_session_smoke(tmp_path):
    d = _smoke("bench_long_session.py", tmp_path, timeout=300)
    assert [r["duration_s"] for r in d["rows"]] == [60.0]
    for r in d["rows"]:
        assert r["exit_code"] == 0 and r["keyframes"] > 20 and r["peak_rss_mb"] > 50
    sys.path.insert(0, str(BENCH))
    import run_all

    rows = {r["name"]: r for r in run_all.goals({"long_session": d})}
    assert rows["long_session_1min_peak_rss"]["unit"] == "MB"
    assert rows["long_session_1min_wall"]["met"] is None  # the goal is for 4 h


@pytest.mark.ros
@pytest.mark.timing
def test_live_memory_smoke(tmp_path):
    pytest.importorskip("rclpy")
    pytest.importorskip("wifi_loop_closure_msgs.msg")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    dom = 230 + os.getpid() % 3  # clear of bench_live's smoke and the node tests' ids
    d = _smoke("bench_live_memory.py", tmp_path, "--domain-id", str(dom), env=env, timeout=300)
    r = d["row"]
    assert r["exit_codes"] == {"loop": 0, "backend": 0}
    assert r["keyframes"] > 100 and r["backend_rss_mb"]["end"] > 50
    assert len(d["samples"]) >= 5  # RSS sampled over the replay, once a second
    assert len(r["backend_mb_per_1000_keyframes"]["by_hour"]) == 1  # one (partial) hour
    sys.path.insert(0, str(BENCH))
    import run_all

    rows = {r["name"]: r for r in run_all.goals({"live_memory": d})}
    assert rows["live_memory_backend_growth"]["unit"] == "MB"


def test_maps_smoke(tmp_path):
    d = _smoke("bench_maps.py", tmp_path)
    (row,) = d["rows"]
    assert row["keyframes"] == 500 and row["readings"] > 0
    assert row["save_s"] > 0 and row["load_s"] > 0 and row["search_ms"] > 0


def test_relocalisation_smoke(tmp_path):
    d = _smoke("relocalisation.py", tmp_path, timeout=600)
    (row,) = d["rows"]
    assert row["dataset"] == "sim" and row["error"] is None
    assert row["relocalised"] is True and row["relocalisation_error_m"] < 3.0
    assert d["aggregates"]["sim"]["cases"] == 1
    assert (tmp_path / "relocalisation.md").read_text().startswith("## Per dataset")


def test_backend_replay_smoke(tmp_path):
    d = _smoke("backend_replay.py", tmp_path, "--set", "backend.loop_spacing_m=5", timeout=300)
    assert d["keyframes"] > 20 and d["counters"]["isam_updates"] > 0
    assert d["cliques"] > 0 and d["tree_nnz"] > 0 and d["ate_m"] is not None
    assert d["set"] == {"backend.loop_spacing_m": 5}
