"""Closures whose yaw the fit leaves uncertain, confirmed by a neighbour whose yaw it does not.

A verified closure with a yaw sigma above `verification.max_yaw_sigma_rad` (but within
`yaw_anchor_max_sigma_rad`) is *tentative*: its position may be right, but its yaw is as
likely off by more than 10 deg as its sigma says. It is kept, and released to NMS only when an
*anchor* agrees with it: a verified closure of the same two passes with a yaw sigma within
`max_yaw_sigma_rad`, `yaw_anchor_min_offset_keyframes` to `yaw_anchor_max_offset_keyframes`
ids away at one end at least. Carried along the odometry to the tentative closure's two
keyframes (as NMS's agreement does), the anchor predicts its relative pose; it must agree in
yaw within `yaw_anchor_agreement_rad` and in position within `nms_agreement_m`.

Why the offset: neighbouring closures of one revisit share most of their window's scans,
so their yaw errors are shared too (their disagreement does not show how honest the yaw is,
docs/evaluation.md); an anchor whose windows overlap the tentative's by at most half brings
an independent yaw, and over <= 40 keyframes (2 w) the odometry's own yaw drift is small.

Online: a tentative closure waits until the frontier (the last keyframe whose candidates
are verified) is past its `to` + the maximum offset, which no later anchor can reach; an
anchor is kept as long as a waiting tentative closure may need it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .params import VerificationParams
from .planar import wrap_angle
from .types import Keyframe, LoopClosure
from .verification import compose, inverse


class YawAnchors:
    def __init__(self, params: VerificationParams, agreement_m: float):
        self.min_offset = params.yaw_anchor_min_offset_keyframes
        self.max_offset = params.yaw_anchor_max_offset_keyframes
        self.max_yaw = params.yaw_anchor_agreement_rad
        self.max_xy = agreement_m
        self.anchors: list[LoopClosure] = []
        self.waiting: list[LoopClosure] = []
        self.anchored = 0  # tentative closures released
        self.expired = 0  # tentative closures no anchor agreed with

    def _offset_ok(self, a: LoopClosure, b: LoopClosure, kf: Sequence[Keyframe]) -> bool:
        d_from, d_to = abs(a.from_id - b.from_id), abs(a.to_id - b.to_id)
        return (
            max(d_from, d_to) <= self.max_offset
            and max(d_from, d_to) >= self.min_offset
            # odometry carries a closure only within one session at each end
            and kf[a.from_id].session == kf[b.from_id].session
            and kf[a.to_id].session == kf[b.to_id].session
        )

    def _agrees(self, anchor: LoopClosure, c: LoopClosure, kf: Sequence[Keyframe]) -> bool:
        """The anchor, carried by odometry to c's keyframes: inv(P_cf) P_af Z_a inv(P_at) P_ct."""
        if not self._offset_ok(anchor, c, kf):
            return False
        z = np.array([anchor.dx, anchor.dy, anchor.dyaw])
        p_cf, p_af = kf[c.from_id].pose.as_array(), kf[anchor.from_id].pose.as_array()
        p_at, p_ct = kf[anchor.to_id].pose.as_array(), kf[c.to_id].pose.as_array()
        pred = compose(compose(compose(inverse(p_cf), p_af), z), compose(inverse(p_at), p_ct))
        return (
            abs(wrap_angle(c.dyaw - float(pred[2]))) <= self.max_yaw
            and math.hypot(c.dx - float(pred[0]), c.dy - float(pred[1])) <= self.max_xy
        )

    def add_anchor(self, anchor: LoopClosure, kf: Sequence[Keyframe]) -> list[LoopClosure]:
        """Keep a closure whose yaw is certain; return the waiting closures it confirms."""
        self.anchors.append(anchor)
        released = [c for c in self.waiting if self._agrees(anchor, c, kf)]
        if released:
            self.waiting = [c for c in self.waiting if all(c is not r for r in released)]
            self.anchored += len(released)
        return released

    def add_tentative(self, c: LoopClosure, kf: Sequence[Keyframe]) -> list[LoopClosure]:
        """[c] when a kept anchor confirms it now; else it waits (and [] is returned)."""
        if any(self._agrees(a, c, kf) for a in self.anchors):
            self.anchored += 1
            return [c]
        self.waiting.append(c)
        return []

    def expire(self, frontier: float) -> None:
        """Forget what no closure verified after `frontier` can confirm or need."""
        alive = [c for c in self.waiting if c.to_id + self.max_offset > frontier]
        self.expired += len(self.waiting) - len(alive)
        self.waiting = alive
        # a waiting closure has to_id > frontier - max_offset; an anchor serves it only
        # within max_offset of that
        self.anchors = [a for a in self.anchors if a.to_id + 2 * self.max_offset > frontier]
