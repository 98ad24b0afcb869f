"""Per closure, why a session is made worse (issue 10 §3): errors against ground truth, the
published sigmas and NEES, the odometry's own uncertainty between the two keyframes, and the
ATE without the closure (leave-one-out re-solve). wifi_loop_closure/eval/closure_diagnosis.py
says how each figure is made.

    python bench/closure_diagnosis.py --datasets ipin,ms_ilc [--sessions t26] [--all]
    python bench/closure_diagnosis.py --funnel --datasets ms_ilc,ipin,sim [--jobs 2]
    python bench/closure_diagnosis.py --verified --datasets ms_ilc,ipin,sim [--set NAME=VALUE]

Sessions as in bench/real_data.py, default parameters; by default only the sessions the
closures made worse are listed (`--all`: every session with a closure). Writes
OUT/closure_diagnosis.json and .md. `--funnel`: instead, where each dataset's ground-truth
revisits are lost (wifi_loop_closure/eval/closure_funnel.py), one row per session and the
dataset totals; writes OUT/closure_funnel.json and .md. `--verified`: every closure the
verifier accepts, with its error vector, covariance and slide along the path
(wifi_loop_closure/eval/verified_closures.py), and per dataset the NEES of the true ones;
`--set` overrides parameters as in bench/real_data.py; writes OUT/verified_closures.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import real_data as rd


def diagnose_session(s: rd.Session) -> dict:
    from wifi_loop_closure import pipeline, results
    from wifi_loop_closure.eval.closure_diagnosis import diagnose

    cfg = rd.default_config()
    result = pipeline.run(rd.open_loader(s), cfg, progress=False)
    gt_kf = results.ground_truth_at_keyframes(result)
    summary, ev = results.evaluate(result, gt_kf)
    row: dict = {
        "dataset": s.dataset,
        "session": s.label,
        "closures": len(result.closures),
        "ate_odometry_m": summary.get("ate_odometry_m"),
        "ate_optimized_m": summary.get("ate_optimized_m"),
        "rows": [],
    }
    if ev is None or not result.closures:
        return row
    session, rows = diagnose(
        cfg,
        result.keyframes,
        result.closures,
        ev.is_true,
        ev.position_error_m,
        ev.yaw_error_rad,
        result.gt_stamps,
        result.gt_poses,
    )
    row["ate_all_resolved_m"] = session["ate_all_m"]
    row["rows"] = [r.as_dict() for r in rows]
    return row


def funnel_session(s: rd.Session) -> dict:
    from wifi_loop_closure import pipeline, results
    from wifi_loop_closure.eval.closure_funnel import DetectorTrace, funnel_of_run

    cfg = rd.default_config()
    trace = DetectorTrace()
    result = pipeline.run(rd.open_loader(s), cfg, progress=False, observe=trace.attach)
    trace.finish()
    gt_kf = results.ground_truth_at_keyframes(result)
    _, ev = results.evaluate(result, gt_kf)
    row: dict = {"dataset": s.dataset, "session": s.label, "stages": {}}
    if ev is None:
        return row
    counts = funnel_of_run(trace, result.keyframes, result.closures, ev.is_true, gt_kf, cfg)
    row["stages"] = dict(counts)
    return row


def verified_session(s: rd.Session, overrides: list[str]) -> dict:
    from wifi_loop_closure import pipeline, results
    from wifi_loop_closure.eval.verified_closures import VerifiedTrace, rows

    cfg = rd.default_config(overrides)
    trace = VerifiedTrace()
    result = pipeline.run(rd.open_loader(s), cfg, progress=False, observe=trace.attach)
    gt_kf = results.ground_truth_at_keyframes(result)
    table = [] if gt_kf is None else rows(trace, gt_kf, result.closures)
    return {"dataset": s.dataset, "session": s.label, "closures": table}


def run_verified(args: argparse.Namespace, sessions: list[rd.Session]) -> int:
    from concurrent.futures import ProcessPoolExecutor
    from itertools import repeat

    from wifi_loop_closure.eval.verified_closures import nees_summary

    cfg = rd.default_config(args.set)
    limits = (cfg["evaluation.max_position_error_m"], cfg["evaluation.max_yaw_error_deg"])
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        out = list(pool.map(verified_session, sessions, repeat(args.set)))
    summary = {}
    for ds in dict.fromkeys(r["dataset"] for r in out):
        table = [c for r in out if r["dataset"] == ds for c in r["closures"]]
        summary[ds] = nees_summary(table, *limits)
        print(f"{ds}: {summary[ds]}")
    args.out.mkdir(parents=True, exist_ok=True)
    report = {"command": " ".join(sys.argv), "summary": summary, "sessions": out}
    (args.out / "verified_closures.json").write_text(json.dumps(report) + "\n")
    return 0


def funnel_markdown(rows: list[dict]) -> str:
    from wifi_loop_closure.eval.closure_funnel import STAGES

    used = [st for st in STAGES if any(r["stages"].get(st) for r in rows)]
    short = [st.removeprefix("rejected_") for st in used]
    head = "| session | revisits | " + " | ".join(short) + " |\n"
    head += "|---|---|" + "---|" * len(used) + "\n"
    lines = []
    totals: dict[str, dict[str, int]] = {}
    for r in rows:
        t = totals.setdefault(r["dataset"], {})
        for k, v in r["stages"].items():
            t[k] = t.get(k, 0) + v
    for name, st in [(f"{r['dataset']}:{r['session']}", r["stages"]) for r in rows] + [
        (f"**{d} (all)**", t) for d, t in totals.items()
    ]:
        n = sum(st.values())
        if not n:
            continue
        cells = [f"{st.get(k, 0)} ({100 * st.get(k, 0) / n:.0f} %)" for k in used]
        lines.append(f"| {name} | {n} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def run_funnel(args: argparse.Namespace, sessions: list[rd.Session]) -> int:
    from concurrent.futures import ProcessPoolExecutor

    started = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(funnel_session, sessions))
    args.out.mkdir(parents=True, exist_ok=True)
    report = {"command": " ".join(sys.argv), "sessions": rows}
    report["wall_time_s"] = time.perf_counter() - started
    (args.out / "closure_funnel.json").write_text(json.dumps(report, indent=1) + "\n")
    md = funnel_markdown(rows)
    (args.out / "closure_funnel.md").write_text(md)
    print(md)
    return 0


def markdown(sessions: list[dict]) -> str:
    head = (
        "| session | closure | true | pos err (m) | yaw err (°) | σxy (m) | σyaw (°) | NEES xy "
        "| odometry σxy (m) | odometry σyaw (°) | ATE all → without (m) |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for s in sessions:
        name = f"{s['dataset']}:{s['session']} (odometry {s['ate_odometry_m']:.2f} m)"
        for r in s["rows"]:
            lines.append(
                f"| {name} | {r['from_id']}→{r['to_id']} | {'yes' if r['is_true'] else 'no'} "
                f"| {r['position_error_m']:.2f} | {r['yaw_error_deg']:.1f} | {r['sigma_xy_m']:.2f} "
                f"| {r['sigma_yaw_deg']:.1f} | {r['nees_xy']:.1f} | {r['odometry_sigma_xy_m']:.2f} "
                f"| {r['odometry_sigma_yaw_deg']:.1f} "
                f"| {s['ate_all_resolved_m']:.2f} → {r['ate_without_m']:.2f} |"
            )
            name = ""
    return head + "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--datasets", default="ipin,ms_ilc")
    ap.add_argument("--sessions", default="")
    ap.add_argument("--all", action="store_true", help="every session with a closure")
    ap.add_argument("--funnel", action="store_true", help="where the revisits are lost")
    ap.add_argument("--verified", action="store_true", help="every verified closure, NEES")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--jobs", type=int, default=2, help="sessions in parallel (--funnel)")
    ap.add_argument("--out", type=Path, default=Path("bench/results/closure_diagnosis"))
    ap.add_argument("--data", type=Path, default=Path("../shared/datasets"))
    args = ap.parse_args(argv)
    sessions = rd.plan(args.datasets.split(","), args.data)
    if args.sessions:
        sessions = rd.select(sessions, args.sessions.split(","))
    if args.funnel:
        return run_funnel(args, sessions)
    if args.verified:
        return run_verified(args, sessions)
    started = time.perf_counter()
    out = []
    for s in sessions:
        row = diagnose_session(s)
        worse = rd.made_worse({**row, "loop_closures": row["closures"]})
        if row["rows"] and (args.all or worse):
            out.append(row)
            print(
                f"{s.dataset}:{s.label}: {row['closures']} closures, ATE "
                f"{row['ate_odometry_m']:.2f} -> {row['ate_optimized_m']:.2f} m",
                flush=True,
            )
    args.out.mkdir(parents=True, exist_ok=True)
    report = {
        "command": " ".join(sys.argv),
        "sessions": out,
        "wall_time_s": time.perf_counter() - started,
    }
    (args.out / "closure_diagnosis.json").write_text(json.dumps(report, indent=1) + "\n")
    md = markdown(out)
    (args.out / "closure_diagnosis.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
