"""Why a session's closures make its trajectory worse: one row per published closure.

Per closure: its errors against ground truth, its published sigmas and NEES, the odometry's
own uncertainty between its two keyframes (the backend's noise model chained from `from` to
`to`), and the ATE of the session re-solved without it (leave-one-out). A closure whose
removal lowers the ATE hurt the map; its errors against its sigmas tell whether it is false,
or true but over-confident, or true but no more precise than the odometry it replaces.

The re-solve feeds the keyframes and closures through a fresh `PoseGraphBackend` as the
pipeline does (each closure once the keyframes `delay` after its `to` exist), so it matches
the online result to within iSAM2's relinearisation (centimetres; `ate_all_m` is the
re-solve with every closure, the reference for the leave-one-out figures).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.core.types import Keyframe, LoopClosure
from wifi_loop_closure.core.verification import compose, inverse
from wifi_loop_closure.eval.trajectory_metrics import trajectory_errors
from wifi_loop_closure.params import Config


@dataclass(frozen=True)
class ClosureDiagnosis:
    from_id: int
    to_id: int
    is_true: bool
    position_error_m: float
    yaw_error_deg: float
    sigma_xy_m: float  # published, sqrt of the mean x/y variance
    sigma_yaw_deg: float
    nees_xy: float  # position error squared over the published x/y covariance (mean 2)
    odometry_sigma_xy_m: float  # the odometry model chained from `from` to `to`
    odometry_sigma_yaw_deg: float
    ate_without_m: float | None  # the session re-solved without this closure

    def as_dict(self) -> dict:
        return asdict(self)


def odometry_relative_covariance(
    keyframes: Sequence[Keyframe], i: int, j: int, backend: PoseGraphBackend
) -> np.ndarray:
    """Covariance (x, y, yaw) of keyframe j's pose in keyframe i's frame from the odometry
    factors alone (first-order propagation of the backend's noise model along i..j)."""
    cov = np.zeros((3, 3))
    rel = np.zeros(3)
    for k in range(i, j):
        a, b = keyframes[k].pose.as_array(), keyframes[k + 1].pose.as_array()
        step = compose(inverse(a), b)
        dist = max(keyframes[k + 1].travelled_distance_m - keyframes[k].travelled_distance_m, 0.0)
        q = backend.odometry_covariance(dist, float(step[2]))
        c, s = math.cos(rel[2]), math.sin(rel[2])
        # d(rel o step)/d rel, and the rotation of the step's noise into i's frame
        j1 = np.array(
            [
                [1.0, 0.0, -s * step[0] - c * step[1]],
                [0.0, 1.0, c * step[0] - s * step[1]],
                [0, 0, 1],
            ]
        )
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        cov = j1 @ cov @ j1.T + rot @ q @ rot.T
        rel = compose(rel, step)
    return cov


def resolve(
    cfg: Config,
    keyframes: Sequence[Keyframe],
    closures: Sequence[LoopClosure],
    delay: int,
) -> np.ndarray:
    """Optimised (N, 3) poses of the keyframes with these closures, fed as live."""
    backend = PoseGraphBackend(cfg.section("backend"))
    fed = 0
    for c in sorted(closures, key=lambda c: c.to_id):
        ready = min(len(keyframes), c.to_id + delay + 1)
        while fed < ready:
            backend.add_keyframe(keyframes[fed])
            fed += 1
        backend.add_loop_closure(c)
    while fed < len(keyframes):
        backend.add_keyframe(keyframes[fed])
        fed += 1
    backend.iterate(2)
    poses = backend.optimized_poses()
    nan = (math.nan,) * 3
    return np.array([poses[k.id].as_array() if k.id in poses else nan for k in keyframes])


def diagnose(
    cfg: Config,
    keyframes: Sequence[Keyframe],
    closures: Sequence[LoopClosure],
    is_true: Sequence[bool],
    position_error_m: Sequence[float],
    yaw_error_rad: Sequence[float],
    gt_stamps: np.ndarray,
    gt_poses: np.ndarray,
) -> tuple[dict, list[ClosureDiagnosis]]:
    """(session figures, one row per closure); see the module docstring."""
    ev = cfg.section("evaluation")
    delay = cfg["verification.window_size"] - 1 - cfg["verification.window_size"] // 2
    delay += cfg["verification.nms_radius_keyframes"]
    stamps = np.array([k.stamp for k in keyframes], dtype=float)

    def ate(poses: np.ndarray) -> float | None:
        out = trajectory_errors(
            stamps,
            poses,
            gt_stamps,
            gt_poses,
            alignment=ev.ate_alignment,
            max_diff_s=ev.max_time_diff_s,
            rpe_delta_m=ev.rpe_delta_m,
        )
        return out["ate_m"]

    odometry = np.array([k.pose.as_array() for k in keyframes]).reshape(-1, 3)
    session = {
        "ate_odometry_m": ate(odometry),
        "ate_all_m": ate(resolve(cfg, keyframes, closures, delay)) if closures else None,
    }
    model = PoseGraphBackend(cfg.section("backend"))  # only for its odometry noise model
    rows = []
    for n, c in enumerate(closures):
        cov = np.asarray(c.covariance, dtype=float)
        odo = odometry_relative_covariance(keyframes, c.from_id, c.to_id, model)
        pe, ye = float(position_error_m[n]), float(yaw_error_rad[n])
        # the position error's direction is unknown here: its NEES against the mean x/y
        # variance (2 degrees of freedom)
        var_xy = 0.5 * (cov[0, 0] + cov[1, 1])
        others = [x for m, x in enumerate(closures) if m != n]
        rows.append(
            ClosureDiagnosis(
                from_id=c.from_id,
                to_id=c.to_id,
                is_true=bool(is_true[n]),
                position_error_m=pe,
                yaw_error_deg=math.degrees(ye),
                sigma_xy_m=math.sqrt(var_xy),
                sigma_yaw_deg=math.degrees(math.sqrt(cov[2, 2])),
                nees_xy=pe * pe / var_xy if var_xy > 0 else math.inf,
                odometry_sigma_xy_m=math.sqrt(0.5 * (odo[0, 0] + odo[1, 1])),
                odometry_sigma_yaw_deg=math.degrees(math.sqrt(odo[2, 2])),
                ate_without_m=ate(resolve(cfg, keyframes, others, delay)),
            )
        )
    return session, rows
