"""Cost of maps (issue 11 §4): save and load of a map of N keyframes, and the relocalisation
search per fingerprint against it.

The map is the dense floor's lap stream (bench/workload.py, the detection benchmark's
workload) as one session: N keyframes, an odometry chain with the backend's noise and a
prior, saved with `core.map_store.save_map` and read back with `load_map` (full validation
and the parameter check included). The search is what a new session does for each of its
fingerprints before it has relocalised: `LoopClosureDetector` holding the map
(`load_map`), the candidate search over every map keyframe without the distance gate
(`CandidateIndex.scores` + `select`), timed for the fingerprints of another lap. Beside it,
the step of `relocalisation.method: sequence` (core/sequence_filter.py: an odometry step,
the fingerprint's similarities and the posterior's concentration), over the same
fingerprints and the odometry steps of the map's first keyframes ("sequence ms"; its
raster built once at load: "sequence build s").
Goals: save <= 1 s, load <= 1 s, search <= 5 ms per fingerprint at 10k keyframes.

    python bench/bench_maps.py [--smoke] [--sizes 1000 10000]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl

from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.map_store import MapFactor, WifiMap, load_map, save_map
from wifi_loop_closure.core.planar import between
from wifi_loop_closure.core.sequence_filter import SequenceFilter
from wifi_loop_closure.core.types import Keyframe
from wifi_loop_closure.params import Config

GOALS = {"save_s": 1.0, "load_s": 1.0, "search_ms": 5.0}


def make_map(stream: wl.LapStream, n: int, cfg: Config) -> WifiMap:
    kfs: list[Keyframe] = []
    gts = []
    for kf, gt in stream.keyframes(n):
        kfs.append(kf)
        gts.append(gt)
    backend = PoseGraphBackend(cfg.section("backend"))  # for its noise model only
    p = cfg.section("backend")
    prior = np.diag(np.square([p.prior_sigma_xy_m, p.prior_sigma_xy_m, p.prior_sigma_yaw_rad]))
    factors = [MapFactor("prior", 0, 0, kfs[0].pose, prior)]
    for a, b in zip(kfs, kfs[1:]):
        factors.append(
            MapFactor(
                "odometry",
                a.id,
                b.id,
                between(a.pose, b.pose),
                backend.odometry_covariance(b.travelled_distance_m - a.travelled_distance_m),
            )
        )
    poses = np.array([k.pose.as_array() for k in kfs])
    return WifiMap(kfs, poses, [], factors, cfg.as_dict(), np.array(gts), {0: "bench"})


def measure(n: int, stream: wl.LapStream, cfg: Config, repeats: int = 3) -> dict:
    wmap = make_map(stream, n, cfg)
    readings = sum(len(k.fingerprint) for k in wmap.keyframes)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "map.db"
        saves, loads = [], []
        for _ in range(repeats):
            t = time.perf_counter()
            save_map(path, wmap)
            saves.append(time.perf_counter() - t)
            t = time.perf_counter()
            loaded = load_map(path, cfg)
            loads.append(time.perf_counter() - t)
        size_mb = os.path.getsize(path) / 1e6
    assert len(loaded) == n
    det = LoopClosureDetector(cfg)
    t = time.perf_counter()
    det.load_map(loaded)  # indexing, and the map's own similarity levels (map_contrast.py)
    index_s = time.perf_counter() - t
    # another session's fingerprints: a lap the map does not contain
    lap = n // stream.scans_per_lap + 1
    queries = stream.fingerprints(lap)[:200]
    times = []
    for fp in queries:
        t = time.perf_counter()
        ids, sims = det.index.scores(fp, n - 1)
        det.index.select(ids, sims)
        times.append(time.perf_counter() - t)
    search = wl.stats_ms(times)
    # the sequence filter's step against the map, with the lap's odometry steps
    t = time.perf_counter()
    mc = det.map_contrast
    flt = SequenceFilter(
        np.asarray(loaded.poses)[:, :2],
        mc.s_near if mc is not None else 0.6,
        mc.s_far if mc is not None else 0.2,
        mc.near_spread if mc is not None else 0.1,
        radius_m=cfg["relocalisation.inlier_m"],
    )
    build_s = time.perf_counter() - t
    poses = [k.pose for k in loaded.keyframes[: len(queries) + 1]]
    n_map = len(loaded)
    seq_times = []
    for q, fp in enumerate(queries):
        ids, sims = det.index.scores(fp, n_map - 1)
        t = time.perf_counter()
        if q:
            flt.predict(between(poses[q - 1], poses[q]))
        flt.update(ids, sims)
        flt.concentration()
        seq_times.append(time.perf_counter() - t)
    seq = wl.stats_ms(seq_times)
    return {
        "keyframes": n,
        "readings": readings,
        "file_mb": size_mb,
        "save_s": float(np.median(saves)),
        "load_s": float(np.median(loads)),
        "index_s": index_s,
        "search_ms": search["median_ms"],
        "search_p95_ms": search["p95_ms"],
        "sequence_build_s": build_s,
        "sequence_ms": seq["median_ms"],
        "sequence_p95_ms": seq["p95_ms"],
        "sequence_cells": int(flt.p.size),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--smoke", action="store_true", help="small sizes, for a quick check")
    ap.add_argument("--sizes", type=int, nargs="+", default=None)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    sizes = args.sizes or ([500] if args.smoke else [1000, 10000])
    cfg = Config()
    run = wl.load_run(wl.dense_config(300.0 if args.smoke else 1500.0))
    stream = wl.LapStream(run)
    rows = [measure(n, stream, cfg) for n in sizes]
    wl.print_table(
        "maps: save / load / relocalisation search",
        [
            "keyframes",
            "readings",
            "file MB",
            "save s",
            "load s",
            "index s",
            "search ms (median)",
            "p95",
            "sequence build s",
            "sequence ms (median)",
            "p95",
        ],
        [
            [
                r["keyframes"],
                r["readings"],
                wl.fmt(r["file_mb"], 1),
                wl.fmt(r["save_s"], 3),
                wl.fmt(r["load_s"], 3),
                wl.fmt(r["index_s"], 3),
                wl.fmt(r["search_ms"], 3),
                wl.fmt(r["search_p95_ms"], 3),
                wl.fmt(r["sequence_build_s"], 3),
                wl.fmt(r["sequence_ms"], 3),
                wl.fmt(r["sequence_p95_ms"], 3),
            ]
            for r in rows
        ],
    )
    big = rows[-1]
    met = {k: big[k] is not None and big[k] <= v for k, v in GOALS.items()}
    print(
        f"goals at {big['keyframes']} keyframes: "
        + ", ".join(
            f"{k} {big[k]:.3f} <= {v:g}: {'met' if met[k] else 'MISSED'}" for k, v in GOALS.items()
        )
    )
    wl.write_json(
        "maps",
        {"smoke": args.smoke, "rows": rows, "goals": GOALS, "met": met, "machine": wl.machine()},
        args.out,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
