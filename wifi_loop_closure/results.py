"""What `wifi-lc process` leaves in --out: evaluation, CSV, TUM files, summary.json, plots.

summary.json keys (documented in docs/offline.md):
  source, keyframes, loop_closures, true_positives, false_positives, precision, recall, f1,
  revisit_keyframes, covered_revisits, ate_odometry_m, ate_optimized_m, rpe_odometry_m,
  rpe_optimized_m, ate_alignment, rpe_delta_m, wall_time_s, data_duration_s,
  realtime_factor, events, closures_added_to_graph, counters, parameters, outputs.
Evaluation keys are null without ground truth. With a prior map (`process --map`) it also
has the keys of eval/relocalisation.py (relocalised, relocalisation_*, inter_session_*,
ate_map_frame_m, ...).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from wifi_loop_closure.core.graph_io import write_g2o
from wifi_loop_closure.core.tum import write_tum
from wifi_loop_closure.eval import plots
from wifi_loop_closure.eval.closure_csv import CLOSURE_COLUMNS, closure_fields
from wifi_loop_closure.eval.ground_truth import interpolate_poses
from wifi_loop_closure.eval.loop_metrics import (
    LoopEvaluation,
    evaluate_keyframe_closures,
    revisit_pair_blocks,
)
from wifi_loop_closure.eval.trajectory_metrics import aligned_position_errors, evaluate_trajectories
from wifi_loop_closure.pipeline import PipelineResult

CSV_COLUMNS = (*CLOSURE_COLUMNS, "position_error_m", "yaw_error_deg", "is_true")
# Every file `write_outputs` can write, with what it holds (`wifi-lc process --help`, `make demo`).
OUTPUT_FILES = {
    "loop_closures.csv": "one row per verified closure, with its evaluation",
    "odometry.tum": "keyframe odometry poses (TUM)",
    "optimized.tum": "keyframe poses after iSAM2 (TUM)",
    "ground_truth.tum": "ground truth at the keyframes (TUM; only with ground truth)",
    "graph.g2o": "the pose graph as built: poses, odometry and closure edges (g2o)",
    "trajectories.png": "odometry, optimised and ground-truth trajectories with closures",
    "similarity_matrix.png": "the fingerprint similarity matrix",
    "best_similarity.png": "each keyframe's best similarity, with the threshold",
    "error_over_time.png": "position error of odometry and optimised keyframes over time "
    "(only with ground truth)",
    "summary.json": "the results, counters and parameters",
}
# ... and with a prior map (`process --map`)
MAP_OUTPUT_FILES = {
    "inter_session_closures.csv": "closures to the prior map's keyframes, evaluated",
    "map_session.png": "the prior map in grey, this session in the map frame, inter-session "
    "closures",
}
# A dense similarity matrix beyond this many keyframes is subsampled for the plot.
MAX_MATRIX_KEYFRAMES = 4000


def _json_number(v) -> float | int | None:
    if v is None:
        return None
    if isinstance(v, (int, np.integer)):
        return int(v)
    v = float(v)
    return None if math.isnan(v) or math.isinf(v) else v


def ground_truth_at_keyframes(result: PipelineResult) -> np.ndarray:
    """(N, 3) ground truth at keyframe stamps; NaN where unknown (or no ground truth)."""
    if not result.has_ground_truth:
        return np.full((len(result.keyframes), 3), np.nan)
    return interpolate_poses(
        result.gt_stamps,
        result.gt_poses,
        result.keyframe_stamps,
        max_gap_s=result.config["evaluation.gt_max_gap_s"],
    )


def evaluate(result: PipelineResult, gt_kf: np.ndarray) -> tuple[dict, LoopEvaluation | None]:
    """summary.json's content; the loop evaluation too when ground truth is known."""
    cfg = result.config
    summary: dict = {
        "source": result.source,
        "keyframes": len(result.keyframes),
        "loop_closures": len(result.closures),
        "true_positives": None,
        "false_positives": None,
        "precision": None,
        "recall": None,
        "f1": None,
        "revisit_keyframes": None,
        "covered_revisits": None,
        "ate_odometry_m": None,
        "ate_optimized_m": None,
        "rpe_odometry_m": None,
        "rpe_optimized_m": None,
        "true_closure": {
            "max_position_error_m": cfg["evaluation.max_position_error_m"],
            "max_yaw_error_deg": cfg["evaluation.max_yaw_error_deg"],
        },
        "ate_alignment": cfg["evaluation.ate_alignment"],
        "rpe_delta_m": cfg["evaluation.rpe_delta_m"],
        "wall_time_s": result.wall_time_s,
        "data_duration_s": result.data_duration_s,
        "realtime_factor": _json_number(result.realtime_factor),
        "events": result.events,
        "closures_added_to_graph": sum(s == "added" for s in result.closure_status),
    }
    evaluation = None
    if result.has_ground_truth and np.isfinite(gt_kf).all(axis=1).any():
        evaluation = evaluate_keyframe_closures(
            result.keyframes,
            gt_kf,
            result.closures,
            window_size=cfg["verification.window_size"],
            max_position_error_m=cfg["evaluation.max_position_error_m"],
            max_yaw_error_deg=cfg["evaluation.max_yaw_error_deg"],
            revisit_radius_m=cfg["evaluation.revisit_radius_m"],
            min_accumulated_distance_m=cfg["detection.min_accumulated_distance_m"],
        )
        loops = evaluation.summary()
        for key in (
            "true_positives",
            "false_positives",
            "precision",
            "recall",
            "f1",
            "revisit_keyframes",
            "covered_revisits",
        ):
            summary[key] = loops[key]
        traj = evaluate_trajectories(
            result.keyframe_stamps,
            result.odometry_poses,
            result.optimized_poses,
            result.gt_stamps,
            result.gt_poses,
            alignment=cfg["evaluation.ate_alignment"],
            rpe_delta_m=cfg["evaluation.rpe_delta_m"],
            max_diff_s=cfg["evaluation.max_time_diff_s"],
        )
        for key in ("ate_odometry_m", "ate_optimized_m", "rpe_odometry_m", "rpe_optimized_m"):
            summary[key] = traj[key]
    summary = {
        k: (_json_number(v) if isinstance(v, (float, np.floating)) else v)
        for k, v in summary.items()
    }
    summary["thresholds"] = dict(result.thresholds)
    summary["counters"] = result.counters
    summary["parameters"] = cfg.as_dict()
    return summary, evaluation


def write_closures_csv(path: Path, result: PipelineResult, ev: LoopEvaluation | None) -> None:
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for n, (lc, status) in enumerate(zip(result.closures, result.closure_status)):
            if ev is not None and ev.has_ground_truth[n]:
                terr, yerr, true = (
                    f"{ev.position_error_m[n]:.4f}",
                    f"{ev.yaw_error_deg[n]:.3f}",
                    int(ev.is_true[n]),
                )
            else:
                terr = yerr = true = ""
            w.writerow([*closure_fields(lc, status), terr, yerr, true])


def ground_truth_in_odometry_frame(gt_kf: np.ndarray, odom: np.ndarray) -> np.ndarray:
    """Ground truth moved rigidly so that it coincides with odometry at the first keyframe
    that has ground truth: odometry starts wherever the robot's odom frame does, and the
    backend's map frame is anchored to the first keyframe's odometry pose."""
    known = np.flatnonzero(np.isfinite(gt_kf).all(axis=1))
    if not len(known):
        return gt_kf
    k = known[0]
    rot = odom[k, 2] - gt_kf[k, 2]
    c, s = np.cos(rot), np.sin(rot)
    xy = (gt_kf[:, :2] - gt_kf[k, :2]) @ np.array([[c, s], [-s, c]]) + odom[k, :2]
    return np.column_stack([xy, gt_kf[:, 2] + rot])


def revisit_cells(
    gt_xy: np.ndarray, travelled_m: np.ndarray, radius_m: float, min_travel_m: float, step: int
) -> np.ndarray:
    """The ground-truth revisit pairs in the similarity matrix's (every `step`th keyframe)
    cells, each cell once and at most plots.MAX_REVISIT_DOTS per block of pairs (the plot
    thins them anyway): all pairs at once grow with the square of the revisits."""
    cells = []
    for pairs in revisit_pair_blocks(gt_xy, travelled_m, radius_m, min_travel_m):
        c = np.unique(pairs // step, axis=0)
        cells.append(c[np.linspace(0, len(c) - 1, min(len(c), plots.MAX_REVISIT_DOTS)).astype(int)])
    return np.concatenate(cells).astype(float) if cells else np.zeros((0, 2))


def write_plots(
    out: Path,
    result: PipelineResult,
    gt_kf: np.ndarray,
    ev: LoopEvaluation | None,
    summary: dict | None = None,
) -> list[Path]:
    cfg = result.config
    kfs = result.keyframes
    kf_id_index = {k.id: n for n, k in enumerate(kfs)}
    # closures to a prior map's keyframes are drawn in map_session.png
    own = np.array([c.from_id in kf_id_index for c in result.closures], dtype=bool)
    edges = np.array(
        [[kf_id_index[c.from_id], kf_id_index[c.to_id]] for c, o in zip(result.closures, own) if o],
        dtype=int,
    ).reshape(-1, 2)
    has_gt = np.isfinite(gt_kf).all(axis=1).any()
    stamps = result.keyframe_stamps
    breaks = plots.trace_breaks(
        stamps,
        result.gt_stamps if result.has_ground_truth else None,
        cfg["evaluation.gt_max_gap_s"],
        np.array([getattr(k, "session", 0) for k in kfs]),
    )
    gt_odom = ground_truth_in_odometry_frame(gt_kf, result.odometry_poses)
    title = f"{result.source}: {len(kfs)} keyframes, {len(result.closures)} closures"
    is_true = None if ev is None else ev.is_true[own]
    paths = [
        plots.plot_trajectories(
            out / "trajectories.png",
            result.odometry_poses[:, :2],
            result.optimized_poses[:, :2],
            gt_odom[:, :2] if has_gt else None,
            edges,
            is_true,
            title=title,
            breaks=breaks,
        )
    ]
    step = max(1, math.ceil(len(kfs) / MAX_MATRIX_KEYFRAMES))
    if kfs:
        sub = [k.fingerprint for k in kfs[::step]]
        note = f" (every {step}th keyframe)" if step > 1 else ""
        revisits = None
        if has_gt:
            revisits = revisit_cells(
                gt_kf[:, :2],
                np.array([k.travelled_distance_m for k in kfs]),
                cfg["evaluation.revisit_radius_m"],
                cfg["detection.min_accumulated_distance_m"],
                step,
            )
        paths.append(
            plots.plot_similarity_matrix(
                out / "similarity_matrix.png",
                plots.pooled_similarity(sub, cfg),
                title=f"{result.source}: fingerprint similarity{note}",
                closures=edges / step,
                closure_is_true=is_true,
                revisits=revisits,
            )
        )
        accepted = np.zeros(len(kfs), dtype=bool)
        accepted[[kf_id_index[c.to_id] for c in result.closures]] = True
        paths.append(
            plots.plot_best_similarity(
                out / "best_similarity.png",
                stamps - kfs[0].stamp,
                result.best_similarity,
                cfg["detection.min_similarity"],
                accepted,
                title=f"{result.source}: best similarity to keyframes >= "
                f"{cfg['detection.min_accumulated_distance_m']:g} m behind",
            )
        )
    if kfs and has_gt:
        alignment = cfg["evaluation.ate_alignment"]
        summary = summary or {}
        paths.append(
            plots.plot_error_over_time(
                out / "error_over_time.png",
                stamps,
                aligned_position_errors(result.odometry_poses, gt_kf, alignment),
                aligned_position_errors(result.optimized_poses, gt_kf, alignment),
                summary.get("ate_odometry_m"),
                summary.get("ate_optimized_m"),
                stamps[edges[:, 1]] if len(edges) else None,
                breaks,
                title=f"{result.source}: position error over time ({alignment} alignment)",
            )
        )
    return paths


def write_outputs(result: PipelineResult, out: str | Path, extra: dict | None = None) -> dict:
    """Everything into `out`; returns summary.json's content (`extra` keys added to it)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    gt_kf = ground_truth_at_keyframes(result)
    summary, ev = evaluate(result, gt_kf)
    write_closures_csv(out / "loop_closures.csv", result, ev)
    written = [out / "loop_closures.csv"]
    stamps = result.keyframe_stamps
    write_tum(out / "odometry.tum", stamps, result.odometry_poses)
    write_tum(out / "optimized.tum", stamps, result.optimized_poses)
    written += [out / "odometry.tum", out / "optimized.tum"]
    known = np.isfinite(gt_kf).all(axis=1)
    if known.any():
        write_tum(out / "ground_truth.tum", stamps[known], gt_kf[known])
        written.append(out / "ground_truth.tum")
    if result.graph is not None:
        write_g2o(out / "graph.g2o", result.graph)
        written.append(out / "graph.g2o")
    written += write_plots(out, result, gt_kf, ev, summary)
    if result.prior_map is not None:
        from wifi_loop_closure.eval import relocalisation

        sev = relocalisation.evaluate_session(result, gt_kf)
        summary.update(
            {
                k: (_json_number(v) if isinstance(v, (float, np.floating)) else v)
                for k, v in sev.summary.items()
            }
        )
        relocalisation.write_inter_session_csv(out / "inter_session_closures.csv", result, sev)
        written.append(out / "inter_session_closures.csv")
        written.append(relocalisation.plot_map_session(out / "map_session.png", result, sev))
    summary["outputs"] = [p.name for p in written] + ["summary.json"]
    summary.update(extra or {})
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_number) + "\n")
    return summary


def _fmt(v, unit: str = "", digits: int = 3) -> str:
    if v is None:
        return "—"
    if isinstance(v, int):
        return f"{v}{unit}"
    return f"{v:.{digits}f}{unit}"


def _criterion(summary: dict) -> str:
    c = summary.get("true_closure") or {}
    if c.get("max_position_error_m") is None:
        return "?"
    return f"{c['max_position_error_m']:g} m, {c['max_yaw_error_deg']:g} deg"


def results_table(summary: dict) -> Table:
    t = Table(title=f"wifi_loop_closure: {summary['source']}", show_header=True)
    t.add_column("metric")
    t.add_column("value", justify="right")
    rows = [
        ("keyframes", _fmt(summary["keyframes"])),
        ("loop closures", _fmt(summary["loop_closures"])),
        (
            f"true / false positives ({_criterion(summary)})",
            f"{_fmt(summary['true_positives'])} / {_fmt(summary['false_positives'])}",
        ),
        ("precision", _fmt(summary["precision"])),
        ("recall", _fmt(summary["recall"])),
        ("F1", _fmt(summary["f1"])),
        (f"ATE odometry ({summary['ate_alignment']})", _fmt(summary["ate_odometry_m"], " m")),
        (f"ATE optimised ({summary['ate_alignment']})", _fmt(summary["ate_optimized_m"], " m")),
        (f"RPE odometry ({summary['rpe_delta_m']:g} m)", _fmt(summary["rpe_odometry_m"], " m")),
        (f"RPE optimised ({summary['rpe_delta_m']:g} m)", _fmt(summary["rpe_optimized_m"], " m")),
        ("data duration", _fmt(summary["data_duration_s"], " s", 1)),
        ("wall time", _fmt(summary["wall_time_s"], " s", 2)),
        ("real-time factor", _fmt(summary["realtime_factor"], "x", 0)),
    ]
    if summary.get("map_keyframes") is not None:
        reloc = (
            "no"
            if not summary["relocalised"]
            else (
                f"after {_fmt(summary['relocalisation_travel_m'], ' m', 1)}, "
                f"{_fmt(summary['relocalisation_after_s'], ' s', 1)}"
            )
        )
        rows += [
            ("map keyframes", _fmt(summary["map_keyframes"])),
            ("relocalised", reloc),
            ("relocalisation error", _fmt(summary["relocalisation_error_m"], " m")),
            (
                "inter-session closures (precision)",
                f"{_fmt(summary['inter_session_closures'])} "
                f"({_fmt(summary['inter_session_precision'])})",
            ),
            ("ATE in the map frame (no alignment)", _fmt(summary["ate_map_frame_m"], " m")),
        ]
    for name, value in rows:
        t.add_row(name, value)
    return t


def print_results(summary: dict, console: Console | None = None) -> None:
    (console or Console()).print(results_table(summary))
