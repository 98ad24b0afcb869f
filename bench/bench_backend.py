"""Figure 2: iSAM2 update cost against map size, per keyframe (odometry) and per loop closure.

`PoseGraphBackend` with the default parameters is fed the keyframes of the dense floor's
lap stream (bench/workload.py) and loop closures as the detector would publish them on
this route: for each keyframe, the most recent earlier pass within 1.5 m (ground truth) at
least detection.min_accumulated_distance_m of travel back; at most one closure per
verification.nms_radius_keyframes keyframes of a revisit (as NMS publishes them), handed to
the backend 19 keyframes late (the detector's delay). The measurement is the true relative
pose plus noise (0.2 m, 0.01 rad) with a covariance like the verifier's. Each
`add_keyframe` (one iSAM2 update) and `add_loop_closure` (one update plus
backend.loop_extra_iterations) is timed; statistics are over keyframes / closures whose
`to` id is within +-10 % of each map size.

With backend.update_every_keyframes > 1 most calls only queue their factor and one call in N
runs iSAM2 for all of them, so the per-call medians no longer say what iSAM2 costs. Two
figures do: the cost per keyframe amortised (every call's time in the window over its
keyframes) and the batch updates that carry a loop closure (the time from a closure to the
map that contains it is bounded by that update, once it is due).

    python bench/bench_backend.py [--smoke] [--sizes 1000 10000]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl

from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.core.types import LoopClosure
from wifi_loop_closure.params import Config

NAME = "backend"
REVISIT_RADIUS_M = 1.5
DELAY_KEYFRAMES = 19
MEAS_SIGMA = (0.2, 0.2, 0.01)
MEAS_COV = np.diag([0.3**2, 0.3**2, 0.02**2])


class RevisitClosures:
    """Loop closures of the lap stream from ground truth (see the module docstring)."""

    def __init__(self, stream: wl.LapStream, cfg: Config, seed: int = 7):
        lap0 = stream.lap(0)
        self.m = stream.scans_per_lap
        self.gt = lap0.gt
        self.travel0 = lap0.travelled
        self.tree = cKDTree(lap0.gt[:, :2])
        self.min_travel = cfg["detection.min_accumulated_distance_m"]
        self.radius = cfg["verification.nms_radius_keyframes"]
        self.rng = np.random.default_rng(seed)
        self._last_to = -math.inf

    def partner(self, j: int) -> int | None:
        lap, m = divmod(j, self.m)
        ball = np.asarray(self.tree.query_ball_point(self.gt[m, :2], REVISIT_RADIUS_M), int)
        same = ball[
            (ball < m) & (self.travel0[m] - self.travel0[np.clip(ball, 0, None)] >= self.min_travel)
        ]
        if len(same):
            return lap * self.m + int(same.max())
        if lap >= 1 and len(ball):
            return (lap - 1) * self.m + int(ball.max())
        return None

    def closure(self, j: int, stamps: dict[int, float]) -> LoopClosure | None:
        """The closure published for keyframe j, or None (no revisit, or NMS keeps it out)."""
        if j - self._last_to <= self.radius:
            return None
        i = self.partner(j)
        if i is None:
            return None
        self._last_to = j
        gi, gj = self.gt[i % self.m], self.gt[j % self.m]
        rel = wl.between(gi, gj) + self.rng.normal(0.0, MEAS_SIGMA)
        return LoopClosure(
            i,
            j,
            stamps[i],
            stamps[j],
            float(rel[0]),
            float(rel[1]),
            float(rel[2]),
            covariance=MEAS_COV.copy(),
            similarity=0.6,
            mean_residual_m=0.8,
            matched_pairs=20,
        )


class _CountingISAM2:
    """Delegates to the backend's ISAM2 and sums what each update re-eliminated and
    relinearised (the work that bounds the update cost)."""

    def __init__(self, isam):
        self._isam = isam
        self.reeliminated = 0
        self.relinearized = 0
        self.updates = 0  # calls of update(), never reset: tells a queued call from one that ran

    def update(self, *args):
        self.updates += 1
        r = self._isam.update(*args)
        self.reeliminated += r.getVariablesReeliminated()
        self.relinearized += r.getVariablesRelinearized()
        return r

    def take(self) -> tuple[int, int]:
        out = (self.reeliminated, self.relinearized)
        self.reeliminated = self.relinearized = 0
        return out

    def __getattr__(self, name):
        return getattr(self._isam, name)


def _median(xs):
    return float(np.median(xs)) if len(xs) else None


def run(sizes: Sequence[int], sim_duration_s: float, overrides: dict | None = None) -> dict:
    cfg = Config(overrides or {})
    sim_run = wl.load_run(wl.dense_config(sim_duration_s))
    stream = wl.LapStream(sim_run)
    lcs = RevisitClosures(stream, cfg)
    backend = PoseGraphBackend(cfg.section("backend"))
    counting = _CountingISAM2(backend._isam)  # instrumentation only (private attribute)
    backend._isam = counting
    kf_work: list[tuple[int, int, int]] = []
    lc_work: list[tuple[int, int, int]] = []
    n = int(max(sizes) * 1.1) + 1
    kf_t: list[tuple[int, float]] = []
    lc_t: list[tuple[int, float]] = []
    batch_t: list[tuple[int, float]] = []  # calls that ran iSAM2 with a closure in what it applied
    closure_waiting = False
    statuses: dict[str, int] = {}
    pending: list[tuple[int, LoopClosure]] = []  # (due keyframe id, closure)
    stamps: dict[int, float] = {}
    started = time.perf_counter()
    rss0 = wl.rss_mb()
    for kf, _gt in stream.keyframes(n):
        stamps[kf.id] = kf.stamp
        t = time.perf_counter()
        before = counting.updates
        backend.add_keyframe(kf)
        dt = time.perf_counter() - t
        kf_t.append((kf.id, dt))
        work = counting.take()
        kf_work.append((kf.id, *work))
        if closure_waiting and counting.updates > before:
            batch_t.append((kf.id, dt))
            lc_work.append((kf.id, *work))  # the closures' work is done in this batch
            closure_waiting = False
        lc = lcs.closure(kf.id, stamps)
        if lc is not None:
            pending.append((kf.id + DELAY_KEYFRAMES, lc))
        while pending and pending[0][0] <= kf.id:
            _, lc = pending.pop(0)
            t = time.perf_counter()
            before = counting.updates
            st = backend.add_loop_closure(lc)
            dt = time.perf_counter() - t
            lc_t.append((lc.to_id, dt))
            statuses[st] = statuses.get(st, 0) + 1
            if counting.updates > before:
                batch_t.append((kf.id, dt))
                lc_work.append((lc.to_id, *counting.take()))
            else:
                closure_waiting = True
    wall = time.perf_counter() - started
    points = []
    for size in sizes:
        lo, hi = 0.9 * size, 1.1 * size
        kt = [d for i, d in kf_t if lo <= i < hi]
        lt = [d for i, d in lc_t if lo <= i < hi]
        bt = [d for i, d in batch_t if lo <= i < hi]
        kw = np.array([w[1:] for w in kf_work if lo <= w[0] < hi]).reshape(-1, 2)
        lw = np.array([w[1:] for w in lc_work if lo <= w[0] < hi]).reshape(-1, 2)
        points.append(
            {
                "map_size": size,
                "odometry_update": wl.stats_ms(kt),
                "loop_update": wl.stats_ms(lt),
                "per_keyframe_ms": 1e3 * (sum(kt) + sum(lt)) / len(kt) if kt else None,
                "loop_batch_update": wl.stats_ms(bt),
                "window_ids": [int(lo), int(hi)],
                "odometry_reeliminated_median": _median(kw[:, 0]),
                "odometry_relinearized_mean": float(kw[:, 1].mean()) if len(kw) else None,
                "loop_reeliminated_median": _median(lw[:, 0]),
                "loop_relinearized_median": _median(lw[:, 1]),
            }
        )
    return {
        "figure": 2,
        "name": NAME,
        "config": {
            "sizes": list(sizes),
            "sim_duration_s": sim_duration_s,
            "keyframes": n,
            "loop_extra_iterations": cfg["backend.loop_extra_iterations"],
            "update_every_keyframes": cfg["backend.update_every_keyframes"],
            "robust_kernel": cfg["backend.robust_kernel"],
            "relinearize_threshold": cfg["backend.relinearize_threshold"],
            "relinearize_skip": cfg["backend.relinearize_skip"],
            "overrides": overrides or {},
        },
        "closures": len(lc_t),
        "closure_status": statuses,
        "points": points,
        "counters": dict(backend.counters),
        "wall_s": wall,
        "rss_delta_mb": wl.rss_mb() - rss0,
    }


def report(res: dict) -> None:
    rows = [
        [
            p["map_size"],
            p["odometry_update"]["n"],
            p["odometry_update"]["median_ms"],
            p["odometry_update"]["p95_ms"],
            p["loop_update"]["n"],
            p["loop_update"]["median_ms"],
            p["loop_update"]["p95_ms"],
            p["per_keyframe_ms"],
            p["loop_batch_update"]["median_ms"],
            p["loop_reeliminated_median"],
            p["loop_relinearized_median"],
        ]
        for p in res["points"]
    ]
    wl.print_table(
        f"Figure 2: iSAM2 update cost (ms), {res['closures']} loop closures in "
        f"{res['config']['keyframes']} keyframes",
        [
            "keyframes",
            "n odom",
            "odom med",
            "odom p95",
            "n loop",
            "loop med",
            "loop p95",
            "per kf",
            "loop batch",
            "loop re-elim",
            "loop relin",
        ],
        rows,
    )
    print(
        "(re-elim / relin: variables iSAM2 re-eliminated / relinearised per update carrying a "
        "closure, median)"
    )
    print(
        "(per kf: every call's time over the keyframes, amortised; loop batch: median of the "
        f"iSAM2 updates that carry a closure, one per {res['config']['update_every_keyframes']} "
        "keyframes at most)"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="tiny sizes, a few seconds")
    ap.add_argument("--sizes", type=int, nargs="+")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="NAME=VALUE",
        help="parameter overrides, e.g. backend.relinearize_skip=10",
    )
    ap.add_argument("--out", type=Path, default=None, help="JSON folder (bench/results)")
    args = ap.parse_args(argv)
    if args.smoke:
        kw = dict(sizes=[100, 400], sim_duration_s=240.0)
    else:
        kw = dict(sizes=[1000, 10000], sim_duration_s=3600.0)
    if args.sizes:
        kw["sizes"] = args.sizes
    overrides = {}
    for item in args.set:
        k, _, v = item.partition("=")
        overrides[k] = json.loads(v) if v[:1] in "-0123456789[{tfn" else v
    res = run(overrides=overrides, **kw)
    res["smoke"] = args.smoke
    report(res)
    name = NAME + ("_" + "_".join(sorted(overrides)) if overrides else "")
    print(f"wrote {wl.write_json(name, res, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
