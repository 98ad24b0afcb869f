"""Every closure the verifier accepts (before NMS and the gate), with its error vector against
ground truth, its covariance, and the slide along the path that the verifier measures
(`SequenceVerifier.trace_along_track`): the data behind the NEES tables of docs/evaluation.md
(an along-track uncertainty per closure).

The error vector is (dx, dy, dyaw) of the closure minus the ground-truth relative pose
inv(gt_from) o gt_to, in the frame of the `from` keyframe, the frame of the covariance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.types import LoopClosure


@dataclass
class VerifiedTrace:
    """Closures accepted by the verifier, with its slide measurement (filled by `attach`)."""

    closures: list[LoopClosure] = field(default_factory=list)
    along: list[tuple[np.ndarray, float, float, float] | None] = field(default_factory=list)

    def attach(self, det: LoopClosureDetector) -> None:
        det.verifier.trace_along_track = True
        verify = det.verifier.verify

        def traced(*args, **kwargs):  # type: ignore[no-untyped-def]
            v = verify(*args, **kwargs)
            if v.accepted and v.closure is not None:
                self.closures.append(v.closure)
                self.along.append(v.along_track)
            return v

        det.verifier.verify = traced  # type: ignore[method-assign]


def error_vector(c: LoopClosure, gt_from: np.ndarray, gt_to: np.ndarray) -> np.ndarray:
    """The closure's (dx, dy, dyaw) minus the ground-truth relative pose (frame of `from`)."""
    co, si = math.cos(gt_from[2]), math.sin(gt_from[2])
    dx, dy = gt_to[0] - gt_from[0], gt_to[1] - gt_from[1]
    rel = (co * dx + si * dy, -si * dx + co * dy, gt_to[2] - gt_from[2])
    yaw = math.remainder(c.dyaw - rel[2], 2 * math.pi)
    return np.array([c.dx - rel[0], c.dy - rel[1], yaw])


def rows(trace: VerifiedTrace, gt: np.ndarray, published: list[LoopClosure]) -> list[dict]:
    """One row per verified closure whose two keyframes have ground truth (`gt`: poses by
    keyframe id, NaN where unknown)."""
    pub = {(c.from_id, c.to_id) for c in published}
    out = []
    for c, al in zip(trace.closures, trace.along):
        g0, g1 = gt[c.from_id], gt[c.to_id]
        if not (np.all(np.isfinite(g0)) and np.all(np.isfinite(g1))):
            continue
        row = {
            "from_id": c.from_id,
            "to_id": c.to_id,
            "published": (c.from_id, c.to_id) in pub,
            "error": error_vector(c, g0, g1).tolist(),
            "covariance": np.asarray(c.covariance).tolist(),
        }
        if al is not None:
            row |= {
                "slide": al[0].tolist(),
                "kbest_spread_m": al[1],
                "place_spacing_m": al[2],
                "median_step_m": al[3],
            }
        out.append(row)
    return out


def nees_summary(table: list[dict], max_position_m: float, max_yaw_deg: float) -> dict:
    """Mean NEES of the true rows (within max_position_m and max_yaw_deg): full (3 when
    honest), x/y (2) and yaw (1); and how many rows there are and are true."""
    true = [
        r
        for r in table
        if math.hypot(*r["error"][:2]) <= max_position_m
        and math.degrees(abs(r["error"][2])) <= max_yaw_deg
    ]
    out: dict = {"verified": len(table), "true": len(true)}
    if not true:
        return out | {"nees": None, "nees_xy": None, "nees_yaw": None}
    e = np.array([r["error"] for r in true])
    cov = np.array([r["covariance"] for r in true])
    full = [float(x @ np.linalg.solve(s, x)) for x, s in zip(e, cov)]
    xy = [float(x[:2] @ np.linalg.solve(s[:2, :2], x[:2])) for x, s in zip(e, cov)]
    yaw = e[:, 2] ** 2 / cov[:, 2, 2]
    return out | {
        "nees": float(np.mean(full)),
        "nees_xy": float(np.mean(xy)),
        "nees_yaw": float(np.mean(yaw)),
    }
