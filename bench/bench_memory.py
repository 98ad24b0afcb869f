"""Figure 5: memory per 10k keyframes (dense floor, ~130 APs per keyframe).

Python-side memory (keyframes with their fingerprints, the detector's inverted index and
encoded fingerprints; numpy buffers included) is measured with tracemalloc:
- keyframes: what the generated keyframes hold (the detector keeps every one),
- detector: what `add_keyframe` adds on top (index postings, encodings, per-keyframe lists),
- detection transient: the extra peak of a window of keyframes with the candidate search
  and verification on, at the full map size.
The iSAM2 backend lives in C++ (GTSAM), invisible to tracemalloc: it is the RSS delta of
`PoseGraphBackend` over the same keyframes with loop closures as in figure 2. Peak RSS is
VmHWM after resetting it (/proc/self/clear_refs) at the start.

    python bench/bench_memory.py [--smoke] [--keyframes 10000]
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl
from bench_backend import DELAY_KEYFRAMES, RevisitClosures

from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.params import Config

NAME = "memory"
MB = 2.0**20


def _reset_peak_rss() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _hwm_mb() -> float | None:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return None


def run(n: int, window: int, sim_duration_s: float) -> dict:
    cfg = Config()
    stream = wl.LapStream(wl.load_run(wl.dense_config(sim_duration_s)))
    gc.collect()
    rss0 = wl.rss_mb()
    hwm_reset = _reset_peak_rss()
    started = time.perf_counter()

    tracemalloc.start()
    kfs = [kf for kf, _ in stream.keyframes(n + window)]
    gc.collect()
    keyframes_b = tracemalloc.get_traced_memory()[0] * n / (n + window)
    det = LoopClosureDetector(cfg)
    min_distance = det.index.min_distance_m
    det.index.min_distance_m = math.inf  # build the map without searching (as figure 1)
    base = tracemalloc.get_traced_memory()[0]
    for kf in kfs[:n]:
        det.add_keyframe(kf)
    gc.collect()
    detector_b = tracemalloc.get_traced_memory()[0] - base
    det.index.min_distance_m = min_distance
    tracemalloc.reset_peak()
    before = tracemalloc.get_traced_memory()[0]
    for kf in kfs[n:]:
        det.add_keyframe(kf)
    _, peak = tracemalloc.get_traced_memory()
    transient_b = peak - before
    tracemalloc.stop()
    rss_detector = wl.rss_mb() - rss0

    rss1 = wl.rss_mb()
    backend = PoseGraphBackend(cfg.section("backend"))
    lcs = RevisitClosures(stream, cfg)
    stamps: dict[int, float] = {}
    pending = []
    closures = 0
    for kf in kfs[:n]:
        stamps[kf.id] = kf.stamp
        backend.add_keyframe(kf)
        lc = lcs.closure(kf.id, stamps)
        if lc is not None:
            pending.append((kf.id + DELAY_KEYFRAMES, lc))
        while pending and pending[0][0] <= kf.id:
            backend.add_loop_closure(pending.pop(0)[1])
            closures += 1
    gc.collect()
    backend_rss = wl.rss_mb() - rss1
    hwm = _hwm_mb()
    per = 10000.0 / n
    aps = sum(len(k.fingerprint) for k in kfs[:n]) / n
    res = {
        "figure": 5,
        "name": NAME,
        "config": {
            "keyframes": n,
            "window": window,
            "sim_duration_s": sim_duration_s,
            "mean_aps_per_keyframe": aps,
        },
        "keyframes_mb": keyframes_b / MB,
        "detector_mb": detector_b / MB,
        "detection_transient_mb": transient_b / MB,
        "backend_rss_mb": backend_rss,
        "backend_closures": closures,
        "detector_rss_delta_mb": rss_detector,
        "peak_rss_mb": hwm,
        "peak_rss_delta_mb": (hwm - rss0) if hwm_reset and hwm else None,
        "baseline_rss_mb": rss0,
        "wall_s": time.perf_counter() - started,
    }
    res["per_10k"] = {
        "keyframes_mb": res["keyframes_mb"] * per,
        "detector_mb": res["detector_mb"] * per,
        "backend_mb": backend_rss * per,
        "total_retained_mb": (res["keyframes_mb"] + res["detector_mb"] + backend_rss) * per,
        "peak_rss_delta_mb": res["peak_rss_delta_mb"] * per if res["peak_rss_delta_mb"] else None,
        "bytes_per_keyframe": (keyframes_b + detector_b + backend_rss * MB) / n,
    }
    return res


def report(res: dict) -> None:
    p = res["per_10k"]
    wl.print_table(
        f"Figure 5: memory per 10k keyframes (MB), measured over {res['config']['keyframes']} "
        f"keyframes of {res['config']['mean_aps_per_keyframe']:.0f} APs",
        [
            "keyframes+fingerprints",
            "detector index",
            "iSAM2 backend",
            "total retained",
            "detection transient",
            "peak RSS delta",
            "bytes/keyframe",
        ],
        [
            [
                p["keyframes_mb"],
                p["detector_mb"],
                p["backend_mb"],
                p["total_retained_mb"],
                res["detection_transient_mb"],
                p["peak_rss_delta_mb"],
                p["bytes_per_keyframe"],
            ]
        ],
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="500 keyframes, a few seconds")
    ap.add_argument("--keyframes", type=int, default=10000)
    ap.add_argument("--out", type=Path, default=None, help="JSON folder (bench/results)")
    args = ap.parse_args(argv)
    if args.smoke:
        res = run(500, 20, 240.0)
    else:
        res = run(args.keyframes, 50, 3600.0)
    res["smoke"] = args.smoke
    report(res)
    print(f"wrote {wl.write_json(NAME, res, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
