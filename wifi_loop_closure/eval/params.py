"""The evaluation's parameters (`evaluation.*`): how closures and trajectories are scored
against ground truth. Offline only: no node declares them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from wifi_loop_closure.core.params import Section, param


@dataclass(frozen=True)
class EvaluationParams(Section):
    NAME: ClassVar[str] = "evaluation"

    max_position_error_m: float = param(
        3.0,
        "A loop closure is true when its relative pose (to in the frame of from) is "
        "within this distance of the ground-truth relative pose (m), and within "
        "evaluation.max_yaw_error_deg in yaw.",
        0.0,
        1000.0,
    )
    max_yaw_error_deg: float = param(
        10.0,
        "A loop closure is true only if its relative yaw is also within this angle of the"
        " ground truth's (deg): a closure right in position but 20 deg off in yaw bends "
        "the graph.",
        0.0,
        180.0,
    )
    revisit_radius_m: float = param(
        3.0,
        "A keyframe within this ground-truth distance of a keyframe at least "
        "detection.min_accumulated_distance_m of travel earlier is a revisit (m).",
        0.0,
        1000.0,
    )
    ate_alignment: str = param(
        "se2",
        "ATE alignment of each estimate to the ground truth: se2 (Umeyama rotation + "
        "translation, no scale), origin (first poses coincide) or none.",
        choices=("se2", "origin", "none"),
    )
    rpe_delta_m: float = param(
        10.0,
        "RPE pose pairs are this far apart along the ground-truth path (m).",
        0.1,
        1000000.0,
    )
    max_time_diff_s: float = param(
        0.1,
        "A keyframe is matched to ground truth only with a sample this close in time (s).",
        0.0,
        60.0,
    )
    gt_max_gap_s: float = param(
        1.0,
        "Ground truth is not interpolated across gaps longer than this (s): keyframes "
        "there have none.",
        0.0,
        3600.0,
    )
