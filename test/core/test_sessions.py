"""Sessions: new odometry streams in one graph, relocalisation, maps rebuilt into the backend."""

from __future__ import annotations

import math

import numpy as np
from backend_testutil import keyframes, square_truth, true_closure
from map_testutil import fingerprint, small_map

from wifi_loop_closure.core.backend import (
    HELD,
    REJECTED_UNANCHORED,
    RELOCALISED,
    PoseGraphBackend,
)
from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.keyframer import Keyframer
from wifi_loop_closure.core.map_builder import build_map
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.planar import compose, inverse
from wifi_loop_closure.core.types import Keyframe, OdometrySample, Pose2

# where session 1's odometry frame is in the map frame (unknown to the backend)
OFFSET = Pose2(12.0, -7.0, 0.8)


def two_sessions(n0: int = 60, n1: int = 40):
    truth = square_truth(side_m=10.0, step_m=1.0, laps=2)
    kf0 = keyframes(truth[:n0], np.arange(n0, dtype=float))
    inv = inverse(OFFSET)
    odom1 = [compose(inv, Pose2(*p)) for p in truth[:n1]]
    kf1 = [Keyframe(n0 + m, 1000.0 + m, odom1[m], float(m), None, session=1) for m in range(n1)]
    return truth, kf0, kf1


def test_new_session_floats_until_a_closure_relocalises_it():
    truth, kf0, kf1 = two_sessions()
    b = PoseGraphBackend()
    for kf in kf0:
        b.add_keyframe(kf)
    for kf in kf1[:15]:
        b.add_keyframe(kf)
    assert b.floating_session == 1 and b.num_keyframes == len(kf0)
    assert b.latest_correction() == Pose2(0.0, 0.0, 0.0)  # unknown: report odometry as is
    assert b.optimized_poses()[kf1[5].id] == kf1[5].pose
    # a closure inside the floating session is held, not lost
    inner = true_closure(truth, 1, 12)
    inner.from_id, inner.to_id = kf1[1].id, kf1[12].id
    assert b.add_loop_closure(inner) == HELD
    # the relocalising closure: map keyframe 10 -> session keyframe 10 (same place)
    lc = true_closure(truth, 10, 10)
    lc.to_id = kf1[10].id
    assert b.add_loop_closure(lc) == RELOCALISED
    assert b.floating_session is None and b.is_anchored(1)
    (r,) = b.relocalisations
    assert r.session == 1 and r.keyframe_id == kf1[14].id and r.travelled_m == 14.0
    want = Pose2(*truth[14])
    assert math.hypot(r.pose.x - want.x, r.pose.y - want.y) < 0.05
    c = r.correction
    assert math.hypot(c.x - OFFSET.x, c.y - OFFSET.y) < 0.05 and abs(c.yaw - OFFSET.yaw) < 0.01
    assert r.covariance.shape == (3, 3) and np.all(np.linalg.eigvalsh(r.covariance) > 0)
    for kf in kf1[15:]:
        b.add_keyframe(kf)
    poses = b.optimized_poses()
    err = [
        math.hypot(poses[k.id].x - truth[m][0], poses[k.id].y - truth[m][1])
        for m, k in enumerate(kf1)
    ]
    assert max(err) < 0.1  # the whole session, before and after relocalising, in the map frame
    corr = b.latest_correction()
    assert math.hypot(corr.x - OFFSET.x, corr.y - OFFSET.y) < 0.1
    assert b.counters["loops_added_from_held"] == 1


def test_no_odometry_factor_across_sessions():
    _, kf0, kf1 = two_sessions()
    b = PoseGraphBackend()
    for kf in kf0 + kf1:
        b.add_keyframe(kf)
    assert all(
        b.session_of(f.from_id) == b.session_of(f.to_id)
        for f in b.map_factors()
        if f.kind == "odometry"
    )


def test_start_session_without_new_session_number():
    _, kf0, kf1 = two_sessions()
    b = PoseGraphBackend()
    for kf in kf0:
        b.add_keyframe(kf)
    b.start_session()
    same = Keyframe(kf1[0].id, 1000.0, kf1[0].pose, 0.0, None, session=0)
    b.add_keyframe(same)
    assert b.floating_session == 0 and b.num_keyframes == len(kf0)


def test_abandoned_session_stays_out_of_the_graph_and_the_map():
    truth, kf0, kf1 = two_sessions()
    b = PoseGraphBackend()
    for kf in kf0 + kf1[:10]:
        b.add_keyframe(kf)
    later = [
        Keyframe(
            kf1[-1].id + 1 + m, 5000.0 + m, Pose2(float(m), 0.0, 0.0), float(m), None, session=2
        )
        for m in range(5)
    ]
    for kf in later:
        b.add_keyframe(kf)
    assert b.counters["sessions_never_relocalised"] == 1
    lc = true_closure(truth, 3, 3)
    lc.to_id = kf1[3].id
    assert b.add_loop_closure(lc) == REJECTED_UNANCHORED
    lc2 = true_closure(truth, 0, 0)
    lc2.to_id = later[2].id
    assert b.add_loop_closure(lc2) == RELOCALISED
    assert b.anchored_ids() == [k.id for k in kf0] + [k.id for k in later]


def test_backend_from_map_keeps_the_map_and_starts_a_new_session():
    wmap = small_map()
    b = PoseGraphBackend.from_map(Config().section("backend"), wmap)
    poses = b.optimized_poses()
    assert len(poses) == 24
    assert (
        max(math.hypot(poses[k].x - wmap.poses[k][0], poses[k].y - wmap.poses[k][1]) for k in poses)
        < 0.2
    )
    nxt = Keyframe(24, 500.0, Pose2(0.0, 0.0, 0.0), 0.0, None, session=2)
    b.add_keyframe(nxt)
    assert b.floating_session == 2
    kinds = sorted(f.kind for f in b.map_factors())
    assert kinds.count("prior") == 1 and kinds.count("loop") == 1


def test_build_map_renumbers_without_unrelocalised_sessions():
    _, kf0, kf1 = two_sessions(30, 10)
    for kf in kf0:
        kf.fingerprint = fingerprint(kf.id, kf.stamp)
    for kf in kf1:
        kf.fingerprint = fingerprint(kf.id, kf.stamp)
    b = PoseGraphBackend()
    for kf in kf0 + kf1:
        b.add_keyframe(kf)
    wmap = build_map(kf0 + kf1, b, Config().as_dict())
    assert len(wmap) == 30 and wmap.sessions == [0]


def test_keyframer_sessions_continue_ids_and_allow_time_to_jump_back():
    kfr = Keyframer(first_id=100, session=3)

    def feed(t0: float) -> list:
        out = []
        for m in range(30):
            out += kfr.add_odometry(OdometrySample(t0 + 0.5 * m, 0.5 * m, 0.0, 0.0))
            if m % 4 == 2:
                out += kfr.add_fingerprint(fingerprint(m, t0 + 0.5 * m - 0.2))
        return out

    first = feed(50.0)
    assert first[0].id == 100 and {k.session for k in first} == {3}
    assert kfr.start_session() == 4
    second = feed(10.0)  # the same stamps again: a bag replayed from the start
    assert second and {k.session for k in second} == {4}
    assert second[0].id == first[-1].id + 1
    assert "skip_fingerprint_out_of_order" not in kfr.counters


def test_detector_windows_stay_inside_their_session_and_skip_the_distance_gate():
    cfg = Config()
    det = LoopClosureDetector(cfg)
    wmap = small_map(sessions=1, per_session=40)
    det.load_map(wmap)
    assert det.session_span(5) == range(0, 40)
    # a new session revisits the map's keyframes 0..39 from its first keyframe on
    out = []
    for m in range(40):
        fp = wmap.keyframes[m].fingerprint
        out += det.add_keyframe(
            Keyframe(40 + m, 1000.0 + m, Pose2(0.0, float(m), 1.5), float(m), fp, session=1)
        )
    out += det.flush()
    assert det.session_span(45) == range(40, 80)
    assert out, det.counters
    assert all(det.is_inter_session(c) for c in out)
    assert min(c.to_id for c in out) < 40 + 20  # searched from the start, no 50 m gate
    assert det.counters["inter_session_closures"] == len(out)
    # the first closure to the map went out as soon as enough agreed, the rest as usual
    assert det.counters["published_early_relocalising"] == 1


def test_a_bag_replayed_twice_relocalises_against_its_first_pass():
    """What the loop-closure node does when its stamp guard confirms a jump back in time:
    Keyframer.start_session(), and the same data again. The second pass relocalises against
    the first and lands on the first pass's optimised poses (same place, same odometry)."""
    from wifi_loop_closure.core.events import FingerprintEvent, OdometryEvent
    from wifi_loop_closure.sim.config import SimConfig
    from wifi_loop_closure.sim.simulate import simulate

    events = simulate(SimConfig(duration_s=300.0)).events()
    cfg = Config()
    kfr, det, b = (
        Keyframer.from_config(cfg),
        LoopClosureDetector(cfg),
        PoseGraphBackend(cfg.section("backend")),
    )

    def feed():
        for ev in events:
            new = (
                kfr.add_odometry(ev.sample)
                if isinstance(ev, OdometryEvent)
                else kfr.add_scan(ev.stamp, ev.readings, ev.source)
                if isinstance(ev, FingerprintEvent)
                else []
            )
            for kf in new:
                b.add_keyframe(kf)
                for lc in det.add_keyframe(kf):
                    b.add_loop_closure(lc)

    feed()
    n_first = len(kfr.keyframes)
    for lc in det.start_session():
        b.add_loop_closure(lc)
    assert kfr.start_session() == 1
    feed()
    for lc in det.flush():
        b.add_loop_closure(lc)
    assert len(kfr.keyframes) == 2 * n_first
    assert b.relocalisations and b.relocalisations[0].session == 1
    poses = b.optimized_poses()
    second = [k for k in kfr.keyframes if k.session == 1]
    err = [
        math.hypot(poses[k.id].x - poses[k.id - n_first].x, poses[k.id].y - poses[k.id - n_first].y)
        for k in second
    ]
    assert np.median(err) < 0.5 and max(err) < 2.0, (np.median(err), max(err))
