"""Do AP weightings learned from the run separate true revisits from look-alikes better than
eq. 3? (issue 10, buildings with many APs; wifi_loop_closure/eval/ap_separability.py says how
each figure is made.)

Per session and variant: pair AUC, the weak-match statistic's AUC of true windows against
look-alike windows, and how often a keyframe's most similar keyframe of the other window is
within 3 m of it. With --pipeline, each variant's matrix (computed from the whole session's
keyframes at once: an upper bound on any online estimate of the same weights) replaces the
detector's similarity rows, which feed both the candidate search and the verification windows,
and the session runs through the rest of the pipeline unchanged (true/false, recall, worse).

    python bench/ap_separability.py --datasets ms_ilc --variants none,idf,above_run_median
    python bench/ap_separability.py --datasets ms_ilc --variants none,idf --pipeline \
        --set detection.threshold_mode=adaptive
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import real_data as rd

from wifi_loop_closure.eval.ap_separability import encode, separation, variant_matrix

DEFAULT_DATA = Path(__file__).resolve().parents[2] / "shared" / "datasets"
DEFAULT_OUT = Path(__file__).resolve().parent / "results" / "ap_separability"


def session_keyframes(s: rd.Session, overrides: list[str]):
    """The keyframes the pipeline makes of a session (same Keyframer and parameters) and the
    ground truth at their stamps."""
    from wifi_loop_closure.core.events import (
        FingerprintEvent,
        GroundTruthEvent,
        OdometryEvent,
        SessionStartEvent,
    )
    from wifi_loop_closure.core.keyframer import Keyframer
    from wifi_loop_closure.eval.ground_truth import interpolate_poses

    cfg = rd.default_config(overrides)
    keyframer = Keyframer.from_config(cfg)
    stamps, poses = [], []
    for ev in rd.open_loader(s):
        if isinstance(ev, OdometryEvent):
            keyframer.add_odometry(ev.sample)
        elif isinstance(ev, FingerprintEvent):
            keyframer.add_scan(ev.stamp, ev.readings, ev.source)
        elif isinstance(ev, GroundTruthEvent):
            stamps.append(ev.stamp)
            poses.append((ev.pose.x, ev.pose.y, ev.pose.yaw))
        elif isinstance(ev, SessionStartEvent):
            keyframer.start_session()
    keyframer.flush()
    kfs = keyframer.keyframes
    gt = interpolate_poses(
        np.array(stamps),
        np.array(poses).reshape(-1, 3),
        np.array([k.stamp for k in kfs]),
        max_gap_s=cfg["evaluation.gt_max_gap_s"],
    )
    return kfs, gt[:, :2]


def run_with_matrix(
    s: rd.Session, sims: np.ndarray, kfs: list, overrides: list[str], funnel: bool = False
) -> dict:
    """The session through the pipeline with `sims` (over `kfs`, the session's keyframes) as
    the detector's similarity rows; with `funnel`, where its revisits are lost too
    (eval/closure_funnel.py), under "funnel"."""
    from wifi_loop_closure import pipeline, results
    from wifi_loop_closure.eval.closure_funnel import DetectorTrace, funnel_of_run

    shares = sims > 0
    # the detector asks for the rows of the keyframe it adds and, for windows, of earlier
    # ones: a fingerprint is known by its stamp and APs
    row_of = {(k.fingerprint.stamp, k.fingerprint.bssids): n for n, k in enumerate(kfs)}

    def inject(det) -> None:  # type: ignore[no-untyped-def]
        def scores(fp, max_id):  # type: ignore[no-untyped-def]
            if max_id < 0:
                return np.zeros(0, dtype=np.int64), np.zeros(0)
            q = row_of[(fp.stamp, fp.bssids)]
            ids = np.flatnonzero(shares[q, : max_id + 1])
            return ids, sims[q, ids]

        det.index._scores = scores
        if funnel:
            trace.attach(det)

    trace = DetectorTrace()
    cfg = rd.default_config(overrides)
    res = pipeline.run(rd.open_loader(s), cfg, progress=False, observe=inject)
    if len(res.keyframes) != len(sims):
        raise RuntimeError(f"{s.label}: {len(res.keyframes)} keyframes, matrix of {len(sims)}")
    gt_kf = results.ground_truth_at_keyframes(res)
    summary, ev = results.evaluate(res, gt_kf)
    keys = ("loop_closures", "true_positives", "false_positives", "revisit_keyframes")
    out = {
        k: summary.get(k) for k in keys + ("covered_revisits", "ate_odometry_m", "ate_optimized_m")
    }
    out["made_worse"] = bool(
        out["loop_closures"] and out["ate_optimized_m"] > 1.02 * out["ate_odometry_m"]
    )
    if funnel and ev is not None:
        trace.finish()
        out["funnel"] = dict(
            funnel_of_run(trace, res.keyframes, res.closures, ev.is_true, gt_kf, cfg)
        )
    return out


def totals(rows: list[dict], variant: str) -> dict:
    mine = [r["pipeline"] for r in rows if r["variant"] == variant and r.get("pipeline")]
    tp = sum(p["true_positives"] or 0 for p in mine)
    fp = sum(p["false_positives"] or 0 for p in mine)
    cov = sum(p["covered_revisits"] or 0 for p in mine)
    rev = sum(p["revisit_keyframes"] or 0 for p in mine)
    return {
        "true": tp,
        "false": fp,
        "pooled_precision": tp / (tp + fp) if tp + fp else None,
        "pooled_recall": cov / rev if rev else None,
        "made_worse": [
            r["session"]
            for r in rows
            if r["variant"] == variant and (r.get("pipeline") or {}).get("made_worse")
        ],
        "with_closures": sum(1 for p in mine if p["loop_closures"]),
        "funnel": {
            stage: sum(p.get("funnel", {}).get(stage, 0) for p in mine)
            for stage in sorted({k for p in mine for k in p.get("funnel", {})})
        },
    }


def _pipeline_cell(p: dict) -> str:
    tf = f"{p['true_positives']}/{p['false_positives']}"
    cov = f"{p['covered_revisits']}/{p['revisit_keyframes']}"
    return f"{tf}, {cov}" + (" (worse)" if p["made_worse"] else "")


def markdown(rows: list[dict], variants: list[str], pipeline: bool) -> str:
    head = [
        "session",
        "APs",
        "variant",
        "pair AUC",
        "window AUC (true vs look-alike)",
        "window median true / look-alike",
        "best match within 3 m (median error)",
    ] + (["pipeline true/false, covered"] if pipeline else [])
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        sep = r["separation"]
        if sep is None:
            continue
        cells = [
            r["session"],
            str(r["median_aps"]),
            r["variant"],
            f"{sep['pair_auc']:.3f}",
            f"{sep['window_auc']:.3f}",
            f"{sep['window_true_median']:.3f} / {sep['window_lookalike_median']:.3f}",
            f"{sep['match_within_3m']:.2f} ({sep['match_error_median_m']:.1f} m)",
        ]
        if pipeline:
            cells.append(_pipeline_cell(r["pipeline"]))
        out.append("| " + " | ".join(cells) + " |")
    if pipeline:
        out += [
            "",
            "| variant | true/false | pooled P | pooled R | sessions made worse |",
            "|---|---|---|---|---|",
        ]
        for v in variants:
            t = totals(rows, v)
            p = "—" if t["pooled_precision"] is None else f"{t['pooled_precision']:.3f}"
            rr = "—" if t["pooled_recall"] is None else f"{t['pooled_recall']:.3f}"
            worse = f"{len(t['made_worse'])} of {t['with_closures']} {t['made_worse'] or ''}"
            out.append(f"| {v} | {t['true']}/{t['false']} | {p} | {rr} | {worse} |")
        for v in variants:
            stages = totals(rows, v)["funnel"]
            if stages:
                out.append(
                    f"\n{v}, revisit keyframes by stage: "
                    + ", ".join(
                        f"{k} {n}" for k, n in sorted(stages.items(), key=lambda kv: -kv[1])
                    )
                )
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", default="ms_ilc")
    ap.add_argument("--sessions", default="", help="patterns as in real_data.py")
    ap.add_argument(
        "--variants", default="none,idf,idf2,not_ubiquitous,above_run_median,strongest60"
    )
    ap.add_argument(
        "--pipeline", action="store_true", help="run each variant through the detector too"
    )
    ap.add_argument(
        "--funnel", action="store_true", help="with --pipeline: where the revisits are lost"
    )
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument(
        "--max-keyframes", type=int, default=4000, help="skip larger sessions (dense n x n)"
    )
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA)
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = ap.parse_args(argv)
    variants = [v for v in args.variants.split(",") if v]
    sessions = rd.select(
        rd.plan(args.datasets.split(","), args.data), [p for p in args.sessions.split(",") if p]
    )
    rows: list[dict] = []
    started = time.perf_counter()
    for s in sessions:
        kfs, gt = session_keyframes(s, args.set)
        if len(kfs) > args.max_keyframes or len(kfs) < 2:
            print(f"{s.dataset}:{s.label}: {len(kfs)} keyframes, skipped", flush=True)
            continue
        enc = encode([k.fingerprint for k in kfs])
        travelled = np.array([k.travelled_distance_m for k in kfs])
        aps = int(np.median([len(k.fingerprint) for k in kfs]))
        for v in variants:
            sims = variant_matrix(enc, v, rd.default_config(args.set)["similarity.sigma_db"])
            sep = separation(sims, gt, travelled)
            row = {
                "dataset": s.dataset,
                "session": s.label,
                "variant": v,
                "keyframes": len(kfs),
                "median_aps": aps,
                "separation": None if sep is None else asdict(sep),
            }
            if args.pipeline:
                row["pipeline"] = run_with_matrix(s, sims, kfs, args.set, args.funnel)
            rows.append(row)
            if sep is not None:
                line = (
                    f"{s.dataset}:{s.label} {v:18} pair AUC {sep.pair_auc:.3f}"
                    f"  window AUC {sep.window_auc:.3f}  match<3m {sep.match_within_3m:.2f}"
                )
                if args.pipeline:
                    line += "  pipeline " + _pipeline_cell(row["pipeline"])
                print(line, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    report = {
        "command": " ".join(
            ["python bench/ap_separability.py"] + (argv if argv is not None else sys.argv[1:])
        ),
        "variants": variants,
        "overrides": args.set,
        "rows": rows,
        "wall_s": time.perf_counter() - started,
    }
    if args.pipeline:
        report["totals"] = {v: totals(rows, v) for v in variants}
    (args.out / "ap_separability.json").write_text(json.dumps(report, indent=1))
    md = markdown(rows, variants, args.pipeline)
    (args.out / "ap_separability.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
