"""ATE and RPE of planar keyframe trajectories against ground truth, computed with evo.

- Association: `evo.core.sync.associate_trajectories` with interpolation. The sparser
  trajectory (normally the keyframes, one every ~1-2 s) keeps its stamps; the denser one
  (ground truth) is interpolated there if it has a sample within `max_diff_s` (default 0.1 s).
- ATE: RMSE of the translation part of evo's APE after alignment. Default alignment
  "se2": Umeyama least-squares rotation about z plus x/y translation, no scale, computed by
  evo's `umeyama_alignment` on the x/y coordinates (a planar fit cannot pick a mirrored
  3D solution). The loaders start odometry at the ground-truth pose, so "none" is also
  meaningful; "origin" aligns the first matched poses. Odometry and optimised estimates
  are always aligned the same way, each against the ground truth.
- RPE: RMSE of the translation part of evo's RPE, for pose pairs `rpe_delta_m` metres
  apart along the ground-truth path (consecutive pairs, chosen on the reference so odometry
  and optimised use the same pairs). Relative errors need no alignment.
Undefined results (too few poses, a path shorter than the RPE delta) are None.
"""

from __future__ import annotations

import numpy as np
from evo.core import geometry, lie_algebra, metrics, sync
from evo.core.filters import FilterException
from evo.core.sync_method import SyncMethod
from evo.core.trajectory import PoseTrajectory3D

from wifi_loop_closure.eval.params import EvaluationParams

ALIGNMENTS = ("se2", "origin", "none")


def planar_trajectory(stamps: np.ndarray, poses: np.ndarray, name: str = "") -> PoseTrajectory3D:
    """An evo trajectory from stamps (N,) and planar poses (N, 3): x, y, yaw (z = 0)."""
    stamps = np.asarray(stamps, dtype=float)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    xyz = np.column_stack([poses[:, 0], poses[:, 1], np.zeros(len(poses))])
    half = poses[:, 2] / 2.0
    quat = np.column_stack([np.cos(half), np.zeros(len(poses)), np.zeros(len(poses)), np.sin(half)])
    return PoseTrajectory3D(
        positions_xyz=xyz, orientations_quat_wxyz=quat, timestamps=stamps, name=name
    )


def _align(est: PoseTrajectory3D, ref: PoseTrajectory3D, alignment: str) -> None:
    if alignment == "se2":
        r2, t2, _ = geometry.umeyama_alignment(
            est.positions_xyz[:, :2].T, ref.positions_xyz[:, :2].T, False
        )
        r3 = np.eye(3)
        r3[:2, :2] = r2
        est.transform(lie_algebra.se3(r3, np.array([t2[0], t2[1], 0.0])))
    elif alignment == "origin":
        est.align_origin(ref)


def trajectory_errors(
    stamps: np.ndarray,
    poses: np.ndarray,
    ref_stamps: np.ndarray,
    ref_poses: np.ndarray,
    *,
    alignment: str = EvaluationParams.ate_alignment,
    max_diff_s: float = EvaluationParams.max_time_diff_s,
    rpe_delta_m: float = EvaluationParams.rpe_delta_m,
) -> dict:
    """ATE/RPE (RMSE, metres) of one estimate against a reference; NaN reference rows
    (unknown ground truth) are ignored."""
    if alignment not in ALIGNMENTS:
        raise ValueError(f"alignment must be one of {', '.join(ALIGNMENTS)}; got {alignment!r}")
    out: dict = {
        "ate_m": None,
        "ate_max_m": None,
        "rpe_m": None,
        "matched_poses": 0,
        "rpe_pairs": 0,
        "alignment": alignment,
        "rpe_delta_m": rpe_delta_m,
    }
    ref_stamps = np.asarray(ref_stamps, dtype=float)
    ref_poses = np.asarray(ref_poses, dtype=float).reshape(-1, 3)
    known = np.isfinite(ref_poses).all(axis=1) & np.isfinite(ref_stamps)
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    stamps = np.asarray(stamps, dtype=float)
    good = np.isfinite(poses).all(axis=1) & np.isfinite(stamps)
    if known.sum() < 2 or good.sum() < 2:
        return out
    est = planar_trajectory(stamps[good], poses[good], "estimate")
    ref = planar_trajectory(ref_stamps[known], ref_poses[known], "ground truth")
    try:
        ref, est = sync.associate_trajectories(
            ref, est, sync_method=SyncMethod.interpolation, max_diff=max_diff_s
        )
    except sync.SyncException:
        return out
    out["matched_poses"] = int(est.num_poses)
    if est.num_poses < 2:
        return out
    try:
        _align(est, ref, alignment)
    except geometry.GeometryException:
        return out  # all matched poses at one point: no alignment, no ATE
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    out["ate_m"] = float(ape.get_statistic(metrics.StatisticsType.rmse))
    out["ate_max_m"] = float(ape.get_statistic(metrics.StatisticsType.max))
    rpe = metrics.RPE(
        metrics.PoseRelation.translation_part,
        delta=rpe_delta_m,
        delta_unit=metrics.Unit.meters,
        all_pairs=False,
        pairs_from_reference=True,
    )
    try:
        rpe.process_data((ref, est))
    except FilterException:
        return out  # the path is shorter than one delta
    out["rpe_m"] = float(rpe.get_statistic(metrics.StatisticsType.rmse))
    out["rpe_pairs"] = int(len(rpe.error))
    return out


def evaluate_trajectories(
    stamps: np.ndarray,
    odometry_poses: np.ndarray,
    optimized_poses: np.ndarray,
    gt_stamps: np.ndarray,
    gt_poses: np.ndarray,
    **kwargs,
) -> dict:
    """summary.json keys for the keyframes' odometry and optimised poses (same stamps)."""
    odo = trajectory_errors(stamps, odometry_poses, gt_stamps, gt_poses, **kwargs)
    opt = trajectory_errors(stamps, optimized_poses, gt_stamps, gt_poses, **kwargs)
    return {
        "ate_odometry_m": odo["ate_m"],
        "ate_optimized_m": opt["ate_m"],
        "rpe_odometry_m": odo["rpe_m"],
        "rpe_optimized_m": opt["rpe_m"],
        "ate_alignment": odo["alignment"],
        "rpe_delta_m": odo["rpe_delta_m"],
        "trajectory_matched_poses": opt["matched_poses"],
        "rpe_pairs": opt["rpe_pairs"],
    }


def aligned_position_errors(
    poses: np.ndarray, gt_poses: np.ndarray, alignment: str = EvaluationParams.ate_alignment
) -> np.ndarray:
    """Per-pose position error (m) of an estimate against ground truth at the same stamps
    (both (N, 3); NaN rows unknown), after the same alignment as the ATE; NaN where either is
    unknown. The error-over-time plot shows these; their RMSE is the ATE up to evo's
    time association."""
    if alignment not in ALIGNMENTS:
        raise ValueError(f"alignment must be one of {', '.join(ALIGNMENTS)}; got {alignment!r}")
    est = np.asarray(poses, dtype=float).reshape(-1, 3)[:, :2].copy()
    ref = np.asarray(gt_poses, dtype=float).reshape(-1, 3)[:, :2]
    ok = np.isfinite(est).all(axis=1) & np.isfinite(ref).all(axis=1)
    out = np.full(len(est), np.nan)
    if ok.sum() < 2:
        return out
    if alignment == "se2":
        try:
            r, t, _ = geometry.umeyama_alignment(est[ok].T, ref[ok].T, False)
        except geometry.GeometryException:
            return out
        est = est @ r.T + t
    elif alignment == "origin":
        k = np.flatnonzero(ok)[0]
        po, pr = np.asarray(poses, float)[k], np.asarray(gt_poses, float)[k]
        rot = pr[2] - po[2]
        c, s = np.cos(rot), np.sin(rot)
        est = (est - po[:2]) @ np.array([[c, s], [-s, c]]) + pr[:2]
    out[ok] = np.hypot(*(est[ok] - ref[ok]).T)
    return out
