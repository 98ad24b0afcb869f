"""Loop-closure precision, recall and F1 against ground truth (issue 5, section 5).

- A closure (from_id -> to_id, with the estimated pose of `to` in the frame of `from`) is
  *true* when that relative pose is within `max_position_error_m` (3 m) in position AND
  `max_yaw_error_deg` (10 deg) in yaw of the ground-truth relative pose ``T_from^-1 T_to``:
  a constraint right in position but 20 deg off in yaw bends the graph as much as a wrong one.
  Two keyframes metres apart can carry a true closure.
- Precision = true closures / closures with ground truth at both ends.
- A *revisit* keyframe lies within `revisit_radius_m` (ground truth) of an earlier keyframe
  that is at least `min_accumulated_distance_m` of travel (keyframe travelled distance, from
  odometry) behind it. It is *covered* when the `to` of some true closure lies within
  ``window_size // 2`` keyframe ids of it. Recall = covered revisits / revisits.
- F1 = 2 P R / (P + R), 0 when R = 0. Undefined values (precision without closures, recall
  without revisits) are NaN, None in `summary()`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from wifi_loop_closure.core.params import DetectionParams, VerificationParams
from wifi_loop_closure.core.types import Keyframe, LoopClosure
from wifi_loop_closure.eval.params import EvaluationParams


@dataclass
class LoopEvaluation:
    # Per closure, in input order.
    position_error_m: np.ndarray  # NaN without ground truth
    yaw_error_rad: np.ndarray  # signed, wrapped to [-pi, pi); NaN without ground truth
    is_true: np.ndarray  # bool
    has_ground_truth: np.ndarray  # bool
    # Per keyframe, in input order.
    is_revisit: np.ndarray  # bool
    is_covered: np.ndarray  # bool (only revisits can be covered)
    true_positives: int
    false_positives: int
    closures_without_ground_truth: int
    revisit_keyframes: int
    covered_revisits: int
    precision: float
    recall: float
    f1: float

    @property
    def yaw_error_deg(self) -> np.ndarray:
        """Absolute yaw error per closure (deg); NaN without ground truth."""
        return np.degrees(np.abs(self.yaw_error_rad))

    def summary(self) -> dict:
        """JSON-ready counts and rates (NaN becomes None)."""

        def num(v: float) -> float | None:
            return None if math.isnan(v) else float(v)

        return {
            "loop_closures": int(len(self.is_true)),
            "true_positives": self.true_positives,
            "false_positives": self.false_positives,
            "closures_without_ground_truth": self.closures_without_ground_truth,
            "revisit_keyframes": self.revisit_keyframes,
            "covered_revisits": self.covered_revisits,
            "precision": num(self.precision),
            "recall": num(self.recall),
            "f1": num(self.f1),
        }


def relative_pose_errors(
    gt_from: np.ndarray, gt_to: np.ndarray, estimated: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Translation (m) and yaw (rad) error of estimated relative poses (M, 3) against
    ``T_from^-1 T_to`` of the ground-truth poses (M, 3) each."""
    c, s = np.cos(gt_from[:, 2]), np.sin(gt_from[:, 2])
    d = gt_to[:, :2] - gt_from[:, :2]
    gt_rel = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    trans = np.hypot(*(estimated[:, :2] - gt_rel).T)
    yaw = np.angle(np.exp(1j * (estimated[:, 2] - (gt_to[:, 2] - gt_from[:, 2]))))
    return trans, yaw


def revisit_pairs(
    gt_xy: np.ndarray,
    travelled_m: np.ndarray,
    radius_m: float = EvaluationParams.revisit_radius_m,
    min_accumulated_distance_m: float = DetectionParams.min_accumulated_distance_m,
) -> np.ndarray:
    """(K, 2) keyframe row pairs (earlier, later), in travel order, within `radius_m` of each
    other (ground truth) and at least `min_accumulated_distance_m` of travel apart: the
    ground-truth revisits. NaN positions are never in a pair."""
    gt_xy = np.asarray(gt_xy, dtype=float).reshape(-1, 2)
    travelled_m = np.asarray(travelled_m, dtype=float)
    valid = np.flatnonzero(np.isfinite(gt_xy).all(axis=1))
    if len(valid) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    pairs = cKDTree(gt_xy[valid]).query_pairs(radius_m, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    i, j = valid[pairs[:, 0]], valid[pairs[:, 1]]
    early, late = np.minimum(i, j), np.maximum(i, j)
    far = travelled_m[late] - travelled_m[early] >= min_accumulated_distance_m
    return np.column_stack([early[far], late[far]]).astype(np.int64)


def revisit_pair_blocks(
    gt_xy: np.ndarray,
    travelled_m: np.ndarray,
    radius_m: float = EvaluationParams.revisit_radius_m,
    min_accumulated_distance_m: float = DetectionParams.min_accumulated_distance_m,
    rows: int = 1024,
) -> Iterator[np.ndarray]:
    """The pairs of `revisit_pairs`, in blocks of `rows` later keyframes: memory is one
    block's pairs, while all of them at once grow with the square of the revisits (472k
    pairs on a simulated 2 h session, 1.9M at 4 h)."""
    gt_xy = np.asarray(gt_xy, dtype=float).reshape(-1, 2)
    travelled_m = np.asarray(travelled_m, dtype=float)
    valid = np.flatnonzero(np.isfinite(gt_xy).all(axis=1))
    if len(valid) < 2:
        return
    pts = gt_xy[valid]
    tree = cKDTree(pts)
    for a in range(0, len(valid), rows):
        near = cKDTree(pts[a : a + rows]).sparse_distance_matrix(
            tree, radius_m, output_type="ndarray"
        )
        later, earlier = near["i"] + a, near["j"]
        keep = earlier < later  # each pair once, from the block of its later keyframe
        early, late = valid[earlier[keep]], valid[later[keep]]
        far = travelled_m[late] - travelled_m[early] >= min_accumulated_distance_m
        yield np.column_stack([early[far], late[far]]).astype(np.int64)


def revisit_keyframes(
    gt_xy: np.ndarray,
    travelled_m: np.ndarray,
    radius_m: float = EvaluationParams.revisit_radius_m,
    min_accumulated_distance_m: float = DetectionParams.min_accumulated_distance_m,
) -> np.ndarray:
    """Bool per keyframe (in travel order): within `radius_m` of an earlier keyframe that is
    at least `min_accumulated_distance_m` of travel behind. NaN positions are never revisits."""
    out = np.zeros(len(np.asarray(gt_xy).reshape(-1, 2)), dtype=bool)
    for pairs in revisit_pair_blocks(gt_xy, travelled_m, radius_m, min_accumulated_distance_m):
        out[pairs[:, 1]] = True
    return out


def evaluate_loop_closures(
    keyframe_ids: np.ndarray,
    gt_poses: np.ndarray,
    travelled_m: np.ndarray,
    from_ids: np.ndarray,
    to_ids: np.ndarray,
    relative_poses: np.ndarray,
    *,
    window_size: int = VerificationParams.window_size,
    max_position_error_m: float = EvaluationParams.max_position_error_m,
    max_yaw_error_deg: float = EvaluationParams.max_yaw_error_deg,
    revisit_radius_m: float = EvaluationParams.revisit_radius_m,
    min_accumulated_distance_m: float = DetectionParams.min_accumulated_distance_m,
) -> LoopEvaluation:
    """Score closures (from_ids, to_ids, relative_poses (M, 3): dx, dy, dyaw) against
    ground-truth keyframe poses (N, 3; NaN rows where unknown), keyframes in travel order."""
    ids = np.asarray(keyframe_ids, dtype=np.int64)
    gt = np.asarray(gt_poses, dtype=float).reshape(-1, 3)
    travelled = np.asarray(travelled_m, dtype=float)
    if not (len(ids) == len(gt) == len(travelled)):
        raise ValueError("keyframe_ids, gt_poses and travelled_m must have the same length")
    from_ids = np.asarray(from_ids, dtype=np.int64).ravel()
    to_ids = np.asarray(to_ids, dtype=np.int64).ravel()
    rel = np.asarray(relative_poses, dtype=float).reshape(-1, 3)
    if not (len(from_ids) == len(to_ids) == len(rel)):
        raise ValueError("from_ids, to_ids and relative_poses must have the same length")

    order = np.argsort(ids, kind="stable")

    def lookup(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if len(ids) == 0:
            return np.zeros(len(q), dtype=np.int64), np.zeros(len(q), dtype=bool)
        k = np.clip(np.searchsorted(ids[order], q), 0, len(ids) - 1)
        return order[k], ids[order[k]] == q

    fi, f_ok = lookup(from_ids)
    ti, t_ok = lookup(to_ids)
    has_gt = f_ok & t_ok
    if len(ids):
        has_gt &= np.isfinite(gt[fi]).all(axis=1) & np.isfinite(gt[ti]).all(axis=1)
    trans = np.full(len(rel), np.nan)
    yaw = np.full(len(rel), np.nan)
    if has_gt.any():
        trans[has_gt], yaw[has_gt] = relative_pose_errors(
            gt[fi[has_gt]], gt[ti[has_gt]], rel[has_gt]
        )
    is_true = (
        has_gt
        & (np.nan_to_num(trans, nan=np.inf) <= max_position_error_m)
        & (np.degrees(np.abs(np.nan_to_num(yaw, nan=np.inf))) <= max_yaw_error_deg)
    )

    revisit = revisit_keyframes(gt[:, :2], travelled, revisit_radius_m, min_accumulated_distance_m)
    half = window_size // 2
    true_to = np.sort(to_ids[is_true])
    if len(true_to):
        lo = np.searchsorted(true_to, ids - half, side="left")
        hi = np.searchsorted(true_to, ids + half, side="right")
        covered = revisit & (hi > lo)
    else:
        covered = np.zeros(len(ids), dtype=bool)

    tp = int(is_true.sum())
    fp = int((has_gt & ~is_true).sum())
    n_rev, n_cov = int(revisit.sum()), int(covered.sum())
    precision = tp / (tp + fp) if tp + fp else math.nan
    recall = n_cov / n_rev if n_rev else math.nan
    if recall == 0.0:
        f1 = 0.0  # nothing found, whatever the (maybe undefined) precision
    elif math.isnan(precision) or math.isnan(recall):
        f1 = math.nan
    else:
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return LoopEvaluation(
        trans,
        yaw,
        is_true,
        has_gt,
        revisit,
        covered,
        tp,
        fp,
        int((~has_gt).sum()),
        n_rev,
        n_cov,
        precision,
        recall,
        f1,
    )


def evaluate_keyframe_closures(
    keyframes: Sequence[Keyframe], gt_poses: np.ndarray, closures: Sequence[LoopClosure], **kwargs
) -> LoopEvaluation:
    """`evaluate_loop_closures` from core objects; `gt_poses` (N, 3) aligned with `keyframes`."""
    return evaluate_loop_closures(
        np.array([k.id for k in keyframes], dtype=np.int64),
        gt_poses,
        np.array([k.travelled_distance_m for k in keyframes], dtype=float),
        np.array([c.from_id for c in closures], dtype=np.int64),
        np.array([c.to_id for c in closures], dtype=np.int64),
        np.array([[c.dx, c.dy, c.dyaw] for c in closures], dtype=float).reshape(-1, 3),
        **kwargs,
    )
