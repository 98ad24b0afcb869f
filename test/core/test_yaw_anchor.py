"""Closures whose yaw the fit leaves uncertain, released only when an anchor agrees
(core/yaw_anchor.py, verification.yaw_anchor_max_sigma_rad)."""

import numpy as np
import pytest
from engine_synth import NO_GATE, run
from test_verification_checks import (
    I,
    J,
    _closure,
    _line_keyframes,
    diagonal_sims,
    keyframes,
    straight,
    verifier,
)

from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.keyframer import Keyframer
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.types import Keyframe
from wifi_loop_closure.core.verification import FORWARD_BACKWARD, YAW_UNCERTAIN
from wifi_loop_closure.core.yaw_anchor import YawAnchors

CORRECTION = np.array([3.0, -2.0, 0.2])  # the drift every closure of the revisit undoes


def anchors(**params) -> YawAnchors:
    cfg = Config({f"verification.{k}": v for k, v in params.items()})
    return YawAnchors(cfg.section("verification"), cfg["verification.nms_agreement_m"])


def test_the_verifier_carries_a_closure_rejected_for_its_yaw_alone():
    kfs = keyframes(straight())
    off = verifier(diagonal_sims(), max_yaw_sigma_rad=1e-6, yaw_anchor_max_sigma_rad=0.0)
    off = off.verify(kfs, I, J)
    assert (off.accepted, off.reason, off.tentative, off.closure) == (
        False,
        YAW_UNCERTAIN,
        False,
        None,
    )
    on = verifier(diagonal_sims(), max_yaw_sigma_rad=1e-6, yaw_anchor_max_sigma_rad=1.0)
    v = on.verify(kfs, I, J)
    assert not v.accepted and v.reason == YAW_UNCERTAIN and v.tentative
    accepted = verifier(diagonal_sims()).verify(kfs, I, J)
    assert v.closure is not None and accepted.closure is not None
    assert v.closure.dyaw == accepted.closure.dyaw  # the same fit, only held
    # above the anchored cap, or failing a later check, it is rejected as before
    capped = verifier(diagonal_sims(), max_yaw_sigma_rad=1e-6, yaw_anchor_max_sigma_rad=2e-6)
    assert not capped.verify(kfs, I, J).tentative
    # the forward-backward check: an anchor's agreement stands in for it by default
    for skip, tentative in ((True, True), (False, False)):
        fb = verifier(
            diagonal_sims(),
            max_yaw_sigma_rad=1e-6,
            yaw_anchor_max_sigma_rad=1.0,
            yaw_anchor_skip_forward_backward=skip,
            max_fb_translation_m=0.0,
        ).verify(kfs, I, J)
        assert fb.tentative is tentative
        assert fb.reason == (YAW_UNCERTAIN if skip else FORWARD_BACKWARD)


def test_an_anchor_of_the_same_revisit_releases_a_tentative_closure():
    kfs = _line_keyframes()
    a = anchors()
    tentative = _closure(kfs, 50, 150, CORRECTION, 1.0)
    assert a.add_tentative(tentative, kfs) == []  # nothing to agree with yet: it waits
    assert a.add_anchor(_closure(kfs, 65, 163, CORRECTION, 1.0), kfs) == [tentative]
    assert a.anchored == 1 and a.waiting == []
    # a later tentative closure finds the kept anchor at once
    later = _closure(kfs, 55, 178, CORRECTION, 1.0)
    assert a.add_tentative(later, kfs) == [later]


@pytest.mark.parametrize(
    "anchor_ids, yaw_off, released",
    [
        ((65, 163), 0.0, True),
        ((65, 163), 0.03, True),  # 1.7 deg: within the 2 deg agreement
        ((65, 163), 0.05, False),  # 2.9 deg: a different yaw
        ((54, 155), 0.0, False),  # 5 ids away: windows share most scans, not independent
        ((95, 195), 0.0, False),  # 45 ids away: beyond the odometry it may be carried over
    ],
)
def test_the_anchor_must_agree_in_yaw_and_lie_at_an_independent_offset(
    anchor_ids, yaw_off, released
):
    kfs = _line_keyframes()
    a = anchors()
    tentative = _closure(kfs, 50, 150, CORRECTION, 1.0)
    a.add_tentative(tentative, kfs)
    anchor = _closure(kfs, *anchor_ids, CORRECTION, 1.0)
    anchor.dyaw += yaw_off  # the anchor's own yaw off by yaw_off, its position not
    assert (a.add_anchor(anchor, kfs) == [tentative]) is released


def test_the_anchor_must_agree_in_position():
    kfs = _line_keyframes()
    a = anchors()
    tentative = _closure(kfs, 50, 150, CORRECTION, 1.0)
    a.add_tentative(tentative, kfs)
    assert a.add_anchor(_closure(kfs, 65, 163, CORRECTION + [2.0, 0.0, 0.0], 1.0), kfs) == []


def test_an_anchor_in_another_session_does_not_count():
    kfs = _line_keyframes()
    kfs = [
        Keyframe(k.id, k.stamp, k.pose, k.travelled_distance_m, k.fingerprint, int(k.id >= 160))
        for k in kfs
    ]
    a = anchors()
    a.add_tentative(_closure(kfs, 50, 150, CORRECTION, 1.0), kfs)
    assert a.add_anchor(_closure(kfs, 65, 163, CORRECTION, 1.0), kfs) == []


def test_waiting_closures_expire_once_no_anchor_can_reach_them():
    kfs = _line_keyframes()
    a = anchors(yaw_anchor_max_offset_keyframes=30)
    a.add_tentative(_closure(kfs, 50, 150, CORRECTION, 1.0), kfs)
    a.expire(179)
    assert len(a.waiting) == 1
    a.expire(180)
    assert a.waiting == [] and a.expired == 1
    a.add_anchor(_closure(kfs, 65, 163, CORRECTION, 1.0), kfs)
    a.expire(163 + 60)
    assert a.anchors == []


def _detect(cfg: dict, total_m: float = 320.0):
    events, gt = run(total_m=total_m)
    c = Config({**cfg, **NO_GATE})
    kfr, det = Keyframer.from_config(c), LoopClosureDetector(c)
    out = []
    for e in events:
        for kf in kfr.add_odometry(e[1]) if e[0] == "odom" else kfr.add_scan(e[1], e[2]):
            out += det.add_keyframe(kf)
    kfr.flush()
    return det, out + det.flush()


def test_without_anchors_uncertain_closures_never_publish():
    # every verified closure is made tentative: with no certain closure to anchor them,
    # nothing is published and every one of them is counted as unanchored
    det, closures = _detect(
        {"verification.max_yaw_sigma_rad": 1e-6, "verification.yaw_anchor_max_sigma_rad": 1.0}
    )
    assert closures == []
    assert det.counters["yaw_tentative_unanchored"] > 5
    assert det.counters["yaw_anchored"] == 0


def test_anchoring_leaves_the_certain_closures_as_they_were():
    _, plain = _detect({"verification.yaw_anchor_max_sigma_rad": 0.0})
    det, anchored = _detect({"verification.yaw_anchor_max_sigma_rad": 0.14})
    assert "yaw_anchored" in det.counters
    key = [(c.from_id, c.to_id) for c in plain]
    got = [(c.from_id, c.to_id) for c in anchored]
    assert set(key) <= set(got)
    w = Config()["verification.window_size"]
    for c in anchored:
        if (c.from_id, c.to_id) not in key:  # a filled gap: windows apart from the others
            assert all(abs(c.to_id - t) > w or abs(c.from_id - f) > w for f, t in key)
    assert plain  # the world has a revisit


@pytest.mark.parametrize("sessions, held", [((0, 0), True), ((0, 1), False)])
def test_closures_between_sessions_are_not_held_for_an_anchor(monkeypatch, sessions, held):
    # between sessions the map side's poses are the map's estimates and relocalisation has
    # its own consensus: a yaw-uncertain closure there is rejected as without anchoring
    from wifi_loop_closure.core.verification import Verification

    det = LoopClosureDetector(Config())
    kfs = _line_keyframes(100)
    for k in kfs:
        k.session = sessions[0] if k.id < 50 else sessions[1]
    det.keyframes.extend(kfs)
    c = _closure(kfs, 10, 80, CORRECTION, 1.0)
    monkeypatch.setattr(det, "_window_block", lambda ids: None)
    monkeypatch.setattr(det, "session_span", lambda k: range(0, 100))
    monkeypatch.setattr(
        det.verifier,
        "verify",
        lambda *a, **k: Verification(False, YAW_UNCERTAIN, c, tentative=True),
    )
    det._pending[80] = (np.array([10]), np.array([0.5]))
    det._verify_upto(80)
    assert (det._anchors.waiting == [c]) is held
