"""Where the ground-truth revisits are lost: one stage per revisit keyframe that no true
closure covers (issue 10 §2 of the method's work).

Recall counts revisit keyframes (eval/loop_metrics.py): a keyframe within revisit_radius_m
(ground truth) of one >= min_accumulated_distance_m of travel behind it, covered when a true
closure's `to` lies within w//2 ids. For an uncovered revisit j, the *true pairs* near it are
the ground-truth revisit pairs (i, j') with |j' - j| <= w//2 (those that could have covered
it). The stage is the furthest any of them got through the detector, in this order:

    below_threshold   no true pair reached the similarity threshold in force at j'
    not_in_top_k      some did, but the detector's k best candidates of j' were others
    <rejection>       candidates, all rejected by verification; the furthest reason
                      (window too short < too few pairs < weak matches < degenerate track
                      < residual < yaw uncertain < forward-backward)
    verified_inaccurate  verified, but its pose is off by more than the true-closure limits
    no_consensus      verified and accurate, but its NMS stretch had fewer than
                      min_agreeing_closures agreeing closures: none published
    lost_to_neighbour verified and accurate, but NMS published (or the gate holds) a
                      neighbour instead, which is false or does not cover j
    held_by_gate      verified and accurate, held by the odometry gate, no partner came
    published_elsewhere  an accurate closure of a true pair was published but it does not
                      cover j (cannot happen with the coverage rule; kept as a check)

The detector is traced through the hook of `pipeline.run(..., observe=...)`: the candidates
it selects, every verification's outcome, and the threshold in force at each keyframe.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from wifi_loop_closure.core import verification as ver
from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.similarity import SimilarityModel
from wifi_loop_closure.core.types import Keyframe, LoopClosure
from wifi_loop_closure.eval.loop_metrics import relative_pose_errors, revisit_pairs
from wifi_loop_closure.params import Config

STAGES = (
    "covered",
    "below_threshold",
    "not_in_top_k",
    ver.WINDOW_TOO_SHORT,
    ver.TOO_FEW_PAIRS,
    ver.WEAK_MATCHES,
    ver.DEGENERATE,
    ver.RESIDUAL,
    ver.YAW_UNCERTAIN,
    ver.FORWARD_BACKWARD,
    "verified_inaccurate",
    "no_consensus",
    "lost_to_neighbour",
    "held_by_gate",
    "published_elsewhere",
)
_RANK = {s: n for n, s in enumerate(STAGES)}


@dataclass
class DetectorTrace:
    """What the detector did with each keyframe and candidate (filled by `attach`)."""

    threshold: dict[int, float] = field(default_factory=dict)  # j -> min_similarity used
    selected: dict[int, set[int]] = field(default_factory=dict)  # j -> candidate ids i
    outcome: dict[tuple[int, int], str] = field(default_factory=dict)  # (i, j) -> reason/""
    verified: dict[tuple[int, int], LoopClosure] = field(default_factory=dict)
    held: list[LoopClosure] = field(default_factory=list)  # still held by the gate at the end
    detector: LoopClosureDetector | None = None

    def attach(self, det: LoopClosureDetector) -> None:
        """Wrap the detector's instance methods to record into this trace."""
        self.detector = det
        select, verify, add = det.index.select, det.verifier.verify, det.add_keyframe

        def traced_select(ids, sims):  # type: ignore[no-untyped-def]
            cand = select(ids, sims)
            j = len(det.keyframes)  # select runs before the keyframe is appended
            self.threshold[j] = float(det.index.min_similarity)
            self.selected[j] = set(int(i) for i in cand.ids)
            return cand

        def traced_verify(keyframes, i, j, *args, **kwargs):  # type: ignore[no-untyped-def]
            v = verify(keyframes, i, j, *args, **kwargs)
            self.outcome[(int(i), int(j))] = v.reason
            if v.accepted and v.closure is not None:
                self.verified[(int(i), int(j))] = v.closure
            return v

        def traced_add(kf):  # type: ignore[no-untyped-def]
            out = add(kf)
            self.threshold.setdefault(kf.id, float(det.index.min_similarity))
            return out

        det.index.select = traced_select  # type: ignore[method-assign]
        det.verifier.verify = traced_verify  # type: ignore[method-assign]
        det.add_keyframe = traced_add  # type: ignore[method-assign]

    def finish(self) -> None:
        if self.detector is not None:
            self.held = [h.closure for h in self.detector.gate._held]


def funnel(
    trace: DetectorTrace,
    similarity: Callable[[int, int], float],
    gt: np.ndarray,
    travelled: np.ndarray,
    published: list[LoopClosure],
    is_true: np.ndarray,
    window_size: int,
    revisit_radius_m: float,
    min_accumulated_distance_m: float,
    max_position_error_m: float,
    max_yaw_error_deg: float,
    nms_radius: int,
) -> Counter[str]:
    """Stage per revisit keyframe (see the module docstring), counted. `similarity(i, j)`
    is the fingerprint similarity of keyframes i and j (ids = rows of gt, one session)."""
    half = window_size // 2
    pairs = revisit_pairs(gt[:, :2], travelled, revisit_radius_m, min_accumulated_distance_m)
    n = len(gt)
    revisit = np.zeros(n, dtype=bool)
    revisit[pairs[:, 1]] = True

    def accurate(c: LoopClosure) -> bool:
        t, y = relative_pose_errors(
            gt[[c.from_id]], gt[[c.to_id]], np.array([[c.dx, c.dy, c.dyaw]])
        )
        return bool(t[0] <= max_position_error_m and np.degrees(abs(y[0])) <= max_yaw_error_deg)

    true_to = np.array(sorted(c.to_id for c, t in zip(published, is_true) if t), dtype=int)
    pub = {(c.from_id, c.to_id) for c in published}
    held = {(c.from_id, c.to_id) for c in trace.held}
    radius = nms_radius
    decided = list(published) + list(trace.held)

    def beaten(c: LoopClosure) -> bool:
        return any(
            abs(c.to_id - d.to_id) <= radius and abs(c.from_id - d.from_id) <= radius
            for d in decided
        )

    by_to: dict[int, list[int]] = {}
    for i, j in pairs.tolist():
        by_to.setdefault(j, []).append(i)
    stage_of_pair: dict[tuple[int, int], str] = {}

    def pair_stage(i: int, j: int) -> str:
        key = (i, j)
        if key in stage_of_pair:
            return stage_of_pair[key]
        if key in trace.verified:
            c = trace.verified[key]
            if not accurate(c):
                s = "verified_inaccurate"
            elif key in pub:
                s = "published_elsewhere"
            elif key in held:
                s = "held_by_gate"
            else:
                s = "lost_to_neighbour" if beaten(c) else "no_consensus"
        elif key in trace.outcome:
            s = trace.outcome[key]
        elif i in trace.selected.get(j, ()):  # selected, never verified (cannot happen)
            s = ver.WINDOW_TOO_SHORT
        elif similarity(i, j) >= trace.threshold.get(j, np.inf):
            s = "not_in_top_k"
        else:
            s = "below_threshold"
        stage_of_pair[key] = s
        return s

    out: Counter[str] = Counter()
    for j in np.flatnonzero(revisit).tolist():
        lo, hi = np.searchsorted(true_to, [j - half, j + half + 1])
        if hi > lo:
            out["covered"] += 1
            continue
        best = "below_threshold"
        for jj in range(max(j - half, 0), min(j + half + 1, n)):
            for i in by_to.get(jj, ()):
                s = pair_stage(i, jj)
                if _RANK[s] > _RANK[best]:
                    best = s
        out[best] += 1
    return out


def funnel_of_run(
    trace: DetectorTrace,
    keyframes: Sequence[Keyframe],
    published: list[LoopClosure],
    is_true: np.ndarray,
    gt: np.ndarray,
    cfg: Config,
) -> Counter[str]:
    """`funnel` of one traced run, with the run's own similarity and parameters."""
    model = SimilarityModel(cfg.section("similarity"))
    fps = [k.fingerprint for k in keyframes]
    return funnel(
        trace,
        lambda i, j: float(model.pair(fps[i], fps[j])),
        gt,
        np.array([k.travelled_distance_m for k in keyframes]),
        published,
        is_true,
        cfg["verification.window_size"],
        cfg["evaluation.revisit_radius_m"],
        cfg["detection.min_accumulated_distance_m"],
        cfg["evaluation.max_position_error_m"],
        cfg["evaluation.max_yaw_error_deg"],
        cfg["verification.nms_radius_keyframes"],
    )
