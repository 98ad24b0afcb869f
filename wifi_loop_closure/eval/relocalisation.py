"""A session run against a prior map: relocalisation, inter-session closures, ATE in the map.

Ground truth of the map's keyframes is stored in the map (when its session had any), in the
same frame as this session's (one frame per floor and venue in MS ILC, IPIN and WiFine; the
world frame in the simulator). The map frame is tied to that frame once, by a rigid fit of
the map's optimised keyframe positions onto their ground truth; the new session is never
aligned to its own ground truth. So `ate_map_frame_m` is what a robot relocalised in the map
would get: its pose in the map frame against the truth, error of the map included.

summary.json keys (null without a map or without ground truth in both):
  map_keyframes, map_sessions, relocalised, relocalisation_stamp_s, relocalisation_after_s,
  relocalisation_travel_m, relocalisation_error_m, relocalisation_wrong,
  inter_session_closures, inter_session_true_positives, inter_session_false_positives,
  inter_session_precision, ate_map_frame_m, map_to_ground_truth_residual_m;
  and of the tentative placements before the confirmed one (core/relocaliser.Tentative):
  tentative_placements, first_tentative_travel_m, first_tentative_error_m,
  first_tentative_sigma_m, tentatives_beyond_3_sigma (error above 3 x its own sigma: the
  covariance a robot was given did not cover it).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from wifi_loop_closure.core.alignment import RigidFit, fit_rigid_2d
from wifi_loop_closure.core.relocaliser import TraceStep
from wifi_loop_closure.core.types import Pose2
from wifi_loop_closure.eval.closure_csv import CLOSURE_COLUMNS, closure_fields
from wifi_loop_closure.eval.loop_metrics import relative_pose_errors
from wifi_loop_closure.pipeline import PipelineResult

MAP_COLOR = "0.65"
SESSION_COLOR = "tab:blue"
INTER_COLOR = "tab:purple"
RELOC_COLOR = "tab:red"

CSV_COLUMNS = (*CLOSURE_COLUMNS, "translation_error_m", "yaw_error_rad", "is_true")
# the summary.json keys `evaluate_session` writes (see the module docstring)
SUMMARY_KEYS = (
    "map_keyframes",
    "map_sessions",
    "relocalised",
    "relocalisation_stamp_s",
    "relocalisation_after_s",
    "relocalisation_travel_m",
    "relocalisation_error_m",
    "relocalisation_wrong",
    "inter_session_closures",
    "inter_session_true_positives",
    "inter_session_false_positives",
    "inter_session_precision",
    "ate_map_frame_m",
    "map_to_ground_truth_residual_m",
    "tentative_placements",
    "first_tentative_travel_m",
    "first_tentative_error_m",
    "first_tentative_sigma_m",
    "tentatives_beyond_3_sigma",
)


@dataclass
class SessionEvaluation:
    summary: dict
    closure_errors: np.ndarray  # (M, 2) per inter-session closure: translation, yaw; NaN
    closure_true: np.ndarray  # (M,) bool
    map_to_gt: RigidFit | None


def map_to_ground_truth(result: PipelineResult) -> RigidFit | None:
    """Rigid fit of the map's optimised positions onto their ground truth (None without)."""
    m = result.prior_map
    if m is None or m.ground_truth is None:
        return None
    ok = np.isfinite(m.ground_truth).all(axis=1)
    if ok.sum() < 2:
        return None
    return fit_rigid_2d(m.poses[ok, :2], m.ground_truth[ok, :2])


def _to_gt_frame(fit: RigidFit, poses: np.ndarray) -> np.ndarray:
    xy = fit.apply(poses[:, :2])
    return np.column_stack([xy, poses[:, 2] + fit.angle])


def _limits(cfg) -> tuple[float, float]:
    """The true-closure criterion of the evaluation: position (m) and yaw (rad) errors."""
    return (
        float(cfg["evaluation.max_position_error_m"]),
        math.radians(float(cfg["evaluation.max_yaw_error_deg"])),
    )


def evaluate_session(result: PipelineResult, gt_kf: np.ndarray) -> SessionEvaluation:
    """The map-related summary keys (see the module docstring)."""
    m = result.prior_map
    inter = [c for c, x in zip(result.closures, result.inter_session) if x]
    out: dict = dict.fromkeys(SUMMARY_KEYS)
    errors = np.full((len(inter), 2), np.nan)
    true = np.zeros(len(inter), dtype=bool)
    if m is None:
        return SessionEvaluation(out, errors, true, None)
    first_id = result.keyframes[0].id if result.keyframes else len(m)
    out.update(
        map_keyframes=len(m),
        map_sessions=len(m.sessions),
        relocalised=bool(result.relocalisations),
        inter_session_closures=len(inter),
    )
    tentatives = [t for t in result.relocalisation_tentatives if not t.confirmed]
    out["tentative_placements"] = len(tentatives)
    if tentatives and result.keyframes:
        out.update(
            first_tentative_travel_m=tentatives[0].travel_m
            - result.keyframes[0].travelled_distance_m,
            first_tentative_sigma_m=tentatives[0].sigma_m,
        )
    reloc = result.relocalisations[0] if result.relocalisations else None
    if reloc is not None:
        out.update(
            relocalisation_stamp_s=reloc.stamp,
            relocalisation_after_s=reloc.stamp - result.keyframes[0].stamp,
            relocalisation_travel_m=reloc.travelled_m,
        )
    fit = map_to_ground_truth(result)
    gt_kf = np.asarray(gt_kf, dtype=float).reshape(-1, 3)
    if fit is None or not np.isfinite(gt_kf).all(axis=1).any():
        return SessionEvaluation(out, errors, true, fit)
    out["map_to_ground_truth_residual_m"] = float(np.sqrt(np.mean(fit.residuals**2)))
    limit, yaw_limit = _limits(result.config)
    if inter:
        gfrom = m.ground_truth[[c.from_id for c in inter]]
        gto = gt_kf[[c.to_id - first_id for c in inter]]
        rel = np.array([[c.dx, c.dy, c.dyaw] for c in inter])
        known = np.isfinite(gfrom).all(axis=1) & np.isfinite(gto).all(axis=1)
        if known.any():
            t, y = relative_pose_errors(gfrom[known], gto[known], rel[known])
            errors[known] = np.column_stack([t, y])
            true[known] = (t <= limit) & (np.abs(y) <= yaw_limit)
            tp, fp = int(true.sum()), int((known & ~true).sum())
            out.update(
                inter_session_true_positives=tp,
                inter_session_false_positives=fp,
                inter_session_precision=tp / (tp + fp),
            )
    if reloc is not None:
        g = gt_kf[reloc.keyframe_id - first_id]
        if np.isfinite(g).all():
            p = _to_gt_frame(fit, reloc.pose.as_array()[None, :])[0]
            err = math.hypot(p[0] - g[0], p[1] - g[1])
            out.update(relocalisation_error_m=err, relocalisation_wrong=bool(err > limit))
    t_err = tentative_errors(result, tentatives, gt_kf, fit)
    if t_err and t_err[0] is not None:
        out["first_tentative_error_m"] = t_err[0]
    out["tentatives_beyond_3_sigma"] = sum(
        e is not None and e > 3.0 * t.sigma_m for t, e in zip(tentatives, t_err)
    )
    ok = np.isfinite(gt_kf).all(axis=1) & np.isfinite(result.optimized_poses).all(axis=1)
    if reloc is not None and ok.any():
        est = _to_gt_frame(fit, result.optimized_poses[ok])
        out["ate_map_frame_m"] = float(
            np.sqrt(np.mean(np.sum((est[:, :2] - gt_kf[ok, :2]) ** 2, axis=1)))
        )
    return SessionEvaluation(out, errors, true, fit)


def tentative_errors(
    result: PipelineResult, tentatives: list, gt_kf: np.ndarray, fit: RigidFit
) -> list[float | None]:
    """Per tentative placement, how far (m) it put its keyframe from the truth (None: no
    ground truth there)."""
    first_id = result.keyframes[0].id if result.keyframes else 0
    out: list[float | None] = []
    for t in tentatives:
        n = t.keyframe_id - first_id
        if not 0 <= n < len(gt_kf) or not np.isfinite(gt_kf[n]).all():
            out.append(None)
            continue
        p = _to_gt_frame(fit, t.pose.as_array()[None, :])[0]
        out.append(math.hypot(p[0] - gt_kf[n, 0], p[1] - gt_kf[n, 1]))
    return out


# the acceptance tests of core/relocaliser.py, in its order
TRACE_TESTS = ("inliers", "latest", "travel", "similarity", "spread", "residual", "ambiguity")


def _step_errors(
    result: PipelineResult,
    gt_kf: np.ndarray,
    where: Callable[[TraceStep, Pose2], tuple[float, float] | None],
) -> list[float | None]:
    """Per step of result.relocalisation_trace, how far (m) `where(step, latest keyframe's
    odometry pose)` (a point in the map frame, or None) lies from the latest keyframe's truth,
    in the ground truth's frame (None: no point or no ground truth there)."""
    fit = map_to_ground_truth(result)
    out: list[float | None] = [None] * len(result.relocalisation_trace)
    if fit is None or not result.keyframes:
        return out
    first_id = result.keyframes[0].id
    gt_kf = np.asarray(gt_kf, dtype=float).reshape(-1, 3)
    for k, step in enumerate(result.relocalisation_trace):
        n = step.keyframe_id - first_id
        if not 0 <= n < len(gt_kf) or not np.isfinite(gt_kf[n]).all():
            continue
        point = where(step, result.keyframes[n].pose)
        if point is None:
            continue
        at = fit.apply(np.array([point]))[0]
        out[k] = math.hypot(at[0] - gt_kf[n, 0], at[1] - gt_kf[n, 1])
    return out


def _best_fit_point(step: TraceStep, kf: Pose2) -> tuple[float, float] | None:
    if step.best is None:
        return None
    angle, tx, ty = step.best
    c, s = math.cos(angle), math.sin(angle)
    return c * kf.x - s * kf.y + tx, s * kf.x + c * kf.y + ty


def _sequence_mode(step: TraceStep, _kf: Pose2) -> tuple[float, float] | None:
    if "sequence_x" not in step.measures:
        return None
    return step.measures["sequence_x"], step.measures["sequence_y"]


def trace_errors(result: PipelineResult, gt_kf: np.ndarray) -> list[float | None]:
    """Per step of result.relocalisation_trace, how far (m) its best fit put the latest
    keyframe from the truth (None: no fit or no ground truth there)."""
    return _step_errors(result, gt_kf, _best_fit_point)


def sequence_errors(result: PipelineResult, gt_kf: np.ndarray) -> list[float | None]:
    """Per step of result.relocalisation_trace, how far (m) the sequence filter's mode
    (relocalisation.method sequence) lay from the truth of the latest keyframe (None: no
    filter or no ground truth there)."""
    return _step_errors(result, gt_kf, _sequence_mode)


def placement_trace(result: PipelineResult, gt_kf: np.ndarray) -> dict[str, float | None]:
    """Where a session's travel went before it was placed (from result.relocalisation_trace):
    the travel (m) at which the relocaliser's best fit first put the latest keyframe within
    evaluation.max_position_error_m of the truth (`lead_m`), at which such a true best fit
    first passed each acceptance test (`<test>_m`) and all of them (`all_m`), and at which
    the session was placed (`accepted_m`); `false_all_m` is the first travel at which a
    wrong best fit passed every test (the margin of the safety). Travel counts from the
    session's first keyframe, as relocalisation_travel_m does. None: never."""
    out: dict[str, float | None] = dict.fromkeys(
        ["lead_m", *(f"{t}_m" for t in TRACE_TESTS), "all_m", "accepted_m", "false_all_m"]
    )
    trace = result.relocalisation_trace
    if not trace or not result.keyframes:
        return out
    errors = trace_errors(result, gt_kf)
    limit, _ = _limits(result.config)
    start = result.keyframes[0].travelled_distance_m  # travel counts from there (summary)

    def first(key: str, travel: float) -> None:
        if out[key] is None:
            out[key] = travel - start

    for step, err in zip(trace, errors):
        if step.accepted:
            first("accepted_m", step.travel_m)
        if err is None:
            continue
        passed = all(step.tests.values()) and bool(step.tests)
        if err > limit:
            if passed:
                first("false_all_m", step.travel_m)
            continue
        first("lead_m", step.travel_m)
        for t in TRACE_TESTS:
            if step.tests.get(t):
                first(f"{t}_m", step.travel_m)
        if passed:
            first("all_m", step.travel_m)
    return out


def write_inter_session_csv(path: Path, result: PipelineResult, ev: SessionEvaluation) -> None:
    """inter_session_closures.csv: the closures from this session to the map's keyframes."""
    rows = [
        (c, s) for c, s, x in zip(result.closures, result.closure_status, result.inter_session) if x
    ]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for n, (c, status) in enumerate(rows):
            t, y = ev.closure_errors[n]
            known = math.isfinite(t)
            w.writerow(
                [
                    *closure_fields(c, status),
                    f"{t:.4f}" if known else "",
                    f"{y:.5f}" if known else "",
                    int(ev.closure_true[n]) if known else "",
                ]
            )


def plot_map_session(out_png: Path, result: PipelineResult, ev: SessionEvaluation) -> Path:
    """The prior map in grey, this session in the map frame, inter-session closures in their
    own colour, and where the session relocalised."""
    m = result.prior_map
    fig = Figure(figsize=(7.5, 7.0))
    ax = fig.add_subplot(1, 1, 1)
    sess = np.asarray([k.session for k in m.keyframes])
    for s in m.sessions:
        xy = m.poses[sess == s, :2]
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color=MAP_COLOR,
            lw=1.6,
            label="prior map" if s == m.sessions[0] else None,
        )
    opt = result.optimized_poses
    first_id = result.keyframes[0].id if result.keyframes else len(m)
    label = (
        "this session (map frame)"
        if result.relocalisations
        else "this session (odometry, not relocalised)"
    )
    ax.plot(opt[:, 0], opt[:, 1], color=SESSION_COLOR, lw=1.0, label=label)
    if len(opt):
        ax.plot(*opt[0, :2], "k^", ms=7, label="session start")
    inter = [c for c, x in zip(result.closures, result.inter_session) if x]
    if inter:
        lines = np.array([[m.poses[c.from_id, :2], opt[c.to_id - first_id, :2]] for c in inter])
        ax.add_collection(LineCollection(lines, colors=INTER_COLOR, lw=1.2, zorder=3))
        ax.plot([], [], color=INTER_COLOR, label=f"{len(inter)} inter-session closures")
    if result.relocalisations:
        r = result.relocalisations[0]
        ax.plot(
            r.pose.x,
            r.pose.y,
            "o",
            color=RELOC_COLOR,
            ms=9,
            mfc="none",
            mew=2,
            label=f"relocalised after {r.travelled_m:.0f} m",
        )
    if ev.map_to_gt is not None:
        # ground truth drawn in the map frame (the inverse of the map's fit)
        gt = ground_truth_in_map_frame(result, ev.map_to_gt)
        ax.plot(gt[:, 0], gt[:, 1], color="k", lw=0.8, ls=":", label="ground truth")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"{result.source} against a map of {len(m)} keyframes")
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=110)
    return out_png


def ground_truth_in_map_frame(result: PipelineResult, fit: RigidFit) -> np.ndarray:
    from wifi_loop_closure.results import ground_truth_at_keyframes

    gt = ground_truth_at_keyframes(result)[:, :2]
    return (gt - fit.translation) @ fit.rotation
