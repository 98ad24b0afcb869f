"""ClosureGate: closures that contradict the odometry wait for a consistent partner."""

from __future__ import annotations

import math

import numpy as np

from wifi_loop_closure.core.closure_gate import ClosureGate
from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.params import BackendParams
from wifi_loop_closure.core.types import Keyframe, LoopClosure, Pose2
from wifi_loop_closure.core.verification import compose, inverse

FP = Fingerprint.from_mapping(0.0, {"aa:bb:cc:dd:ee:ff": -50.0})


def laps(n: int = 200) -> list[Keyframe]:
    """Odometry of laps of a 25 m x 25 m square, a keyframe per metre."""
    out = []
    for k in range(n):
        side, d = divmod(k % 100, 25)
        x, y = [(d, 0.0), (25.0, d), (25.0 - d, 25.0), (0.0, 25.0 - d)][side]
        out.append(Keyframe(k, float(k), Pose2(x, y, side * math.pi / 2), float(k), FP))
    return out


def closure(kfs: list[Keyframe], i: int, j: int, off=(0.0, 0.0)) -> LoopClosure:
    """The odometry's own relative pose of j in i's frame, moved by `off` (m, world frame)."""
    pi, pj = kfs[i].pose.as_array(), kfs[j].pose.as_array()
    pj = pj + np.array([off[0], off[1], 0.0])
    rel = compose(inverse(pi), pj)
    return LoopClosure(i, j, 0.0, 0.0, *rel.tolist(), covariance=np.diag([0.25, 0.25, 0.01]))


def gate(probability: float = 0.99) -> tuple[ClosureGate, list[Keyframe]]:
    g = ClosureGate(BackendParams(), probability)
    kfs = laps()
    for kf in kfs:
        g.add_keyframe(kf)
    return g, kfs


def test_consistent_closure_passes_a_lone_contradicting_one_waits():
    g, kfs = gate()
    ok = closure(kfs, 10, 110, (0.3, -0.2))
    assert g.admit([ok], kfs) == [ok]
    far = closure(kfs, 30, 130, (12.0, 0.0))  # 12 m where 100 m of odometry allow ~2
    assert g.admit([far], kfs) == []
    assert (g.held, g.waiting, g.released) == (1, 1, 0)


def test_two_held_closures_that_agree_confirm_each_other():
    g, kfs = gate()
    first = closure(kfs, 30, 130, (12.0, 0.0))
    assert g.admit([first], kfs) == []
    other_way = closure(kfs, 40, 140, (-12.0, 5.0))  # a different look-alike: no partner
    assert g.admit([other_way], kfs) == []
    second = closure(kfs, 45, 145, (12.2, 0.3))  # the same large correction, 15 m later
    assert g.admit([second], kfs) == [first, second]
    assert (g.held, g.released, g.waiting) == (2, 1, 1)


def test_gate_off_and_between_sessions_everything_passes():
    g, kfs = gate(probability=1.0)
    far = closure(kfs, 30, 130, (12.0, 0.0))
    assert g.admit([far], kfs) == [far]
    g2 = ClosureGate(BackendParams(), 0.99)
    two = laps()
    for kf in two[:100]:
        g2.add_keyframe(kf)
    for kf in two[100:]:
        kf.session = 1
        g2.add_keyframe(kf)
    across = closure(two, 30, 130, (12.0, 0.0))
    assert g2.admit([across], two) == [across]
