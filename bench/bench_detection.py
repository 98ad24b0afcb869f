"""Figure 1: detection cost per keyframe (candidate search + verification) as the map grows.

The map grows by `LoopClosureDetector.add_keyframe` on a dense-AP floor revisited lap after
lap (bench/workload.py). To reach 100k keyframes in minutes, keyframes up to each window
are added with the candidate search switched off (the index's minimum travelled distance
set to infinity: every keyframe is still indexed and encoded exactly as in operation, only
no earlier keyframe is eligible). Around each map size the search is switched back on:
after a warm-up of w/2 keyframes (so that verification runs in steady state, 9 keyframes
behind the search), `window` add_keyframe calls are timed one by one; the candidate search
inside them (CandidateIndex.scores) is timed separately.

The literal reference (core.reference: plain loops over every eligible keyframe, and the
same sequence verification with the window similarity matrix computed pair by pair by
`similarity_literal`) is timed on a sample of the same keyframes where it finishes in
reasonable time (<= --ref-max-size keyframes). Beyond that it is extrapolated from its
measured cost per eligible keyframe (search) and per candidate (verification), using the
eligible and candidate counts of the fast run at that size; the output says so.

    python bench/bench_detection.py [--smoke] [--sizes 1000 10000 100000]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl

from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.reference import candidates_literal, similarity_literal
from wifi_loop_closure.core.similarity import SimilarityModel
from wifi_loop_closure.core.verification import SequenceVerifier
from wifi_loop_closure.params import Config

NAME = "detection"


class LiteralSimilarity(SimilarityModel):
    """Window similarity matrices pair by pair from the literal formula (reference path)."""

    def matrix(
        self, rows: Sequence[Fingerprint], cols: Sequence[Fingerprint] | None = None
    ) -> np.ndarray:
        cols = rows if cols is None else cols
        a = [f.as_dict() for f in rows]
        b = [f.as_dict() for f in cols]
        return np.array(
            [[similarity_literal(x, y, self.sigma, self.formula) for y in b] for x in a]
        ).reshape(len(a), len(b))


class _Timed:
    """Wraps CandidateIndex.scores to time the candidate search inside add_keyframe."""

    def __init__(self, fn):
        self.fn = fn
        self.last = 0.0

    def __call__(self, fp, max_id):
        t = time.perf_counter()
        out = self.fn(fp, max_id)
        self.last = time.perf_counter() - t
        return out


def _reference_sample(
    det: LoopClosureDetector, dicts: list[dict], ids: Sequence[int], cfg: Config
) -> dict:
    """Literal search + verification for keyframes `ids`; timing and agreement with fast."""
    p = cfg.section("detection")
    sim = det.similarity
    verifier = SequenceVerifier(
        cfg.section("verification"), LiteralSimilarity(cfg.section("similarity"))
    )
    travelled = [k.travelled_distance_m for k in det.keyframes]
    search_s, verify_s, per_kf, per_cand, agree = [], [], [], [], 0
    found, above, found_capped, capped = 0, 0, 0, 0
    for j in ids:
        kf = det.keyframes[j]
        t = time.perf_counter()
        everything = candidates_literal(  # uncapped: the cap is a sort of what is found
            dicts[:j],
            travelled[:j],
            dicts[j],
            kf.travelled_distance_m,
            sigma=sim.sigma,
            formula=sim.formula,
            min_distance_m=p.min_accumulated_distance_m,
            min_similarity=p.min_similarity,
            max_candidates=j + 1,
        )
        ts = time.perf_counter() - t
        cands = everything[: p.max_candidates]
        t = time.perf_counter()
        for i, s in cands:
            verifier.verify(det.keyframes, i, j, s)
        tv = time.perf_counter() - t
        eligible = det.index.last_eligible_id(kf.travelled_distance_m) + 1
        fast = det.index.query(kf.fingerprint, kf.travelled_distance_m)
        agree += int(list(fast.ids) == [i for i, _ in cands])
        # candidate recall against the exhaustive (literal) search: of the keyframes above
        # threshold there, the share the fast search also returns above threshold, and of
        # the capped candidates (the ones verified), the share among the fast ones
        f_ids, f_sims = det.index.scores(kf.fingerprint, eligible - 1)
        f_above = set(f_ids[f_sims >= p.min_similarity].tolist())
        found += sum(i in f_above for i, _ in everything)
        above += len(everything)
        found_capped += len({i for i, _ in cands} & set(fast.ids.tolist()))
        capped += len(cands)
        search_s.append(ts)
        verify_s.append(tv)
        per_kf.append(ts / max(eligible, 1))
        if cands:
            per_cand.append(tv / len(cands))
    total = [a + b for a, b in zip(search_s, verify_s)]
    return {
        "measured": True,
        "samples": len(ids),
        "total": wl.stats_ms(total),
        "search": wl.stats_ms(search_s),
        "verification": wl.stats_ms(verify_s),
        "search_s_per_eligible_keyframe": float(np.median(per_kf)),
        "verify_s_per_candidate": float(np.median(per_cand)) if per_cand else None,
        "candidates_agree_with_fast": agree,
        "candidate_recall": found / above if above else None,
        "candidates_above_threshold": above,
        "candidate_recall_capped": found_capped / capped if capped else None,
    }


def _extrapolated(ref: dict, eligible: np.ndarray, cands: np.ndarray, from_size: int) -> dict:
    per_kf = ref["search_s_per_eligible_keyframe"]
    per_c = ref["verify_s_per_candidate"] or 0.0
    est = per_kf * eligible + per_c * cands
    return {
        "measured": False,
        "extrapolated_from_size": from_size,
        "how": "search: measured s per eligible keyframe x eligible keyframes; "
        "verification: measured s per candidate x candidates (fast run's counts)",
        "total": wl.stats_ms(est.tolist()),
        "search": wl.stats_ms((per_kf * eligible).tolist()),
        "verification": wl.stats_ms((per_c * cands).tolist()),
    }


def run(
    sizes: Sequence[int],
    windows: Sequence[int],
    ref_samples: Sequence[int],
    ref_max_size: int,
    sim_duration_s: float,
    max_window_s: float,
    profile_to: Path | None = None,
) -> dict:
    """profile_to: pyinstrument profile of the fast path in the last size's window."""
    cfg = Config()
    sim_run = wl.load_run(wl.dense_config(sim_duration_s))
    stream = wl.LapStream(sim_run)
    det = LoopClosureDetector(cfg)
    timed = _Timed(det.index.scores)
    det.index.scores = timed  # instance attribute: add_keyframe's search goes through it
    min_distance = det.index.min_distance_m
    warmup = det.verifier.keyframes_after + 1
    need = max(s + w for s, w in zip(sizes, windows)) + warmup + 1
    gen = stream.keyframes(need)
    dicts: list[dict] = []

    def add(search_on: bool) -> tuple[float, int]:
        kf, _ = next(gen)
        if len(dicts) == kf.id and kf.id <= ref_max_size + max(windows):
            dicts.append(kf.fingerprint.as_dict())
        det.index.min_distance_m = min_distance if search_on else math.inf
        before = det.index.postings_touched
        t = time.perf_counter()
        det.add_keyframe(kf)
        return time.perf_counter() - t, det.index.postings_touched - before

    started = time.perf_counter()
    points = []
    ref_at_largest: tuple[int, dict] | None = None
    for size, window, n_ref in zip(sizes, windows, ref_samples):
        start = max(size - window // 2, warmup)
        t_fill = time.perf_counter()
        while len(det.keyframes) < start - warmup:
            add(False)
        fill_s = time.perf_counter() - t_fill
        for _ in range(warmup):
            add(True)
        total, search, touched, eligible, ncand = [], [], [], [], []
        profiler = None
        if profile_to is not None and size == sizes[-1]:
            from pyinstrument import Profiler

            profiler = Profiler(interval=0.0005)
            profiler.start()
        t_win = time.perf_counter()
        for _ in range(window):
            c0 = det.counters.get("candidates", 0)
            dt, dp = add(True)
            total.append(dt)
            search.append(timed.last)
            touched.append(dp)
            kf = det.keyframes[-1]
            eligible.append(det.index.last_eligible_id(kf.travelled_distance_m) + 1)
            ncand.append(det.counters.get("candidates", 0) - c0)
            if time.perf_counter() - t_win > max_window_s and len(total) >= 15:
                break
        if profiler is not None:
            profiler.stop()
            profile_to.parent.mkdir(parents=True, exist_ok=True)
            profile_to.write_text(profiler.output_text(unicode=False, color=False))
        first, last = len(det.keyframes) - len(total), len(det.keyframes) - 1
        for _ in range(warmup):  # the window's own candidates get verified (not timed)
            add(True)
        eligible_a, ncand_a = np.array(eligible, float), np.array(ncand, float)
        point = {
            "map_size": size,
            "window_ids": [first, last],
            "fast": {
                "total": wl.stats_ms(total),
                "search": wl.stats_ms(search),
                "verification_and_rest": wl.stats_ms([a - b for a, b in zip(total, search)]),
            },
            "eligible_keyframes_median": float(np.median(eligible_a)),
            "postings_touched_median": float(np.median(touched)),
            "candidates_per_keyframe_mean": float(ncand_a.mean()),
            "rss_mb": wl.rss_mb(),
            "prefill_s": fill_s,
        }
        if size <= ref_max_size and n_ref > 0:
            ids = np.linspace(first, last, n_ref).round().astype(int).tolist()
            point["reference"] = _reference_sample(det, dicts, sorted(set(ids)), cfg)
            ref_at_largest = (size, point["reference"])
        elif ref_at_largest is not None:
            point["reference"] = _extrapolated(
                ref_at_largest[1], eligible_a, ncand_a, ref_at_largest[0]
            )
        ref = point.get("reference")
        if ref and point["fast"]["total"]["median_ms"]:
            point["speedup_median"] = (
                ref["total"]["median_ms"] / point["fast"]["total"]["median_ms"]
            )
        points.append(point)
        if size > ref_max_size:
            dicts.clear()
    return {
        "figure": 1,
        "name": NAME,
        "config": {
            "sizes": list(sizes),
            "windows": list(windows),
            "ref_samples": list(ref_samples),
            "ref_max_size": ref_max_size,
            "sim_duration_s": sim_duration_s,
            "scans_per_lap": stream.scans_per_lap,
            "visibility": wl.visibility(sim_run),
            "counters": det.counters,
        },
        "points": points,
        "wall_s": time.perf_counter() - started,
    }


def report(res: dict) -> None:
    rows = []
    for p in res["points"]:
        f, r = p["fast"], p.get("reference", {})
        rows.append(
            [
                p["map_size"],
                f["total"]["n"],
                f["total"]["median_ms"],
                f["total"]["p95_ms"],
                f["search"]["median_ms"],
                f["verification_and_rest"]["median_ms"],
                r.get("total", {}).get("median_ms"),
                r.get("total", {}).get("p95_ms"),
                ("measured" if r.get("measured") else "extrapolated") if r else "-",
                p.get("speedup_median"),
                p["postings_touched_median"],
                p["candidates_per_keyframe_mean"],
                r.get("candidate_recall"),
            ]
        )
    vis = res["config"]["visibility"]
    wl.print_table(
        f"Figure 1: detection per keyframe (ms), {vis['bssids']} BSSIDs, "
        f"{vis['p5']:.0f}/{vis['median']:.0f}/{vis['p95']:.0f} APs per scan (p5/median/p95)",
        [
            "keyframes",
            "n",
            "fast med",
            "fast p95",
            "search med",
            "verif med",
            "ref med",
            "ref p95",
            "reference",
            "speed-up",
            "postings",
            "cands/kf",
            "recall",
        ],
        rows,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="tiny sizes, a few seconds")
    ap.add_argument("--sizes", type=int, nargs="+")
    ap.add_argument(
        "--profile",
        action="store_true",
        help="pyinstrument profile of the last size's window (timings inflated)",
    )
    ap.add_argument("--out", type=Path, default=None, help="JSON folder (bench/results)")
    args = ap.parse_args(argv)
    out_dir = args.out or wl.RESULTS
    if args.smoke:
        kw = dict(
            sizes=[150, 400],
            windows=[20, 20],
            ref_samples=[3, 0],
            ref_max_size=200,
            sim_duration_s=240.0,
            max_window_s=5.0,
        )
    else:
        kw = dict(
            sizes=[1000, 10000, 100000],
            windows=[300, 200, 60],
            ref_samples=[30, 8, 0],
            ref_max_size=10000,
            sim_duration_s=3600.0,
            max_window_s=45.0,
        )
    if args.sizes:
        kw["sizes"] = args.sizes
        kw["windows"] = (kw["windows"] + [kw["windows"][-1]] * 9)[: len(args.sizes)]
        kw["ref_samples"] = [
            (n if s <= kw["ref_max_size"] else 0)
            for s, n in zip(args.sizes, kw["ref_samples"] + [kw["ref_samples"][-1]] * 9)
        ]
    if args.profile:
        kw["profile_to"] = out_dir / "detection_profile.txt"
    res = run(**kw)
    return wl.finish_profiled_run(NAME, res, args, report)


if __name__ == "__main__":
    sys.exit(main())
