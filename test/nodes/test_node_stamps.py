"""Far-off stamps sent to the loop-closure node over DDS: one bad stamp (future or past, on
odometry or on a fingerprint) is ignored and counted, and the keyframes are those of the
clean stream; a stream that really jumps back (a replay that looped) starts a new session."""

import time

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

from node_testutil import (
    READINGS,
    connect_to_loop_closure_node,
    domain_id,
    fingerprint_msg,
    odom_msg,
    probe,
    start_node,
    stop,
)

from wifi_loop_closure import topics
from wifi_loop_closure.core.keyframer import Keyframer
from wifi_loop_closure.core.messages import stamp_seconds
from wifi_loop_closure.core.types import OdometrySample
from wifi_loop_closure.nodes import qos
from wifi_loop_closure_msgs.msg import Keyframe

GOOD = READINGS
_odom = odom_msg


def _clean(t0):
    """20 s of odometry at 10 Hz and a fingerprint every second, in arrival order."""
    out = []
    for k in range(201):
        t = t0 + 0.1 * k
        out.append(("odom", t, 0.05 * k))
        if k % 10 == 5:
            out.append(("fp", t, None))
    return out


def _expected_stamps(stream):
    kfr = Keyframer()
    stamps = []
    for kind, t, x in stream:
        new = (
            kfr.add_odometry(OdometrySample(t, x, 0.0, 0.0))
            if kind == "odom"
            else kfr.add_scan(t, GOOD, "test")
        )
        stamps += [round(k.stamp, 6) for k in new]
    return stamps


BAD = {
    "odometry_future": ("odom", 1e6, 3.0),
    "odometry_past": ("odom", -1e6, 3.0),
    "fingerprint_future": ("fp", 1e6, None),
    "fingerprint_past": ("fp", -1e6, None),
}


@pytest.mark.timing
def test_one_far_stamp_each_way_on_each_stream_is_ignored_live():
    t0 = 2_000_000.0  # the past outlier must still be a valid ROS time
    clean = _clean(t0)
    want = _expected_stamps(clean)
    # each bad sample goes in a quarter of the way further on, with its offset from t0
    stream = list(clean)
    for n, (kind, offset, x) in enumerate(BAD.values()):
        stream.insert(len(clean) * (n + 1) // 5 + n, (kind, t0 + offset, x))
    dom = domain_id(30)
    proc = start_node("loop_closure_node", dom, params={"ros.status_period_s": 0.2})
    try:
        with probe(dom, "stamp_tester") as pr:
            odom, fp, status = connect_to_loop_closure_node(pr)
            keyframes = pr.collect(Keyframe, topics.KEYFRAMES, qos.history_qos())

            def counters(group):
                return status.get("counters", {}).get(group, {})

            for kind, t, x in stream:
                if kind == "odom":
                    odom.publish(_odom(t, x))
                else:
                    fp.publish(fingerprint_msg(t))
                time.sleep(0.001)  # well inside the queue depths either way
            assert pr.spin_until(
                lambda: len(keyframes) >= len(want) and sum(counters("stamps").values()) == 4,
                20,
            ), (len(keyframes), len(want), status.get("counters"))
            pr.spin_for(0.5)  # nothing more may come
        assert [round(stamp_seconds(k.header.stamp), 6) for k in keyframes] == want
        assert counters("stamps") == {
            "odometry_stamp_ahead": 1,
            "odometry_stamp_behind": 1,
            "fingerprint_stamp_ahead": 1,
            "fingerprint_stamp_behind": 1,
        }
        assert counters("keyframer").get("odom_out_of_order", 0) == 0
        assert status["skips"]["odometry_stamp_ahead"] == 1
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    assert "odometry stamp +1e+06 s ahead of the stream: ignored (1)" in out
    assert "fingerprint stamp -1e+06 s behind the stream: ignored (1)" in out


@pytest.mark.timing
def test_a_stream_that_jumps_back_for_good_starts_a_new_session_live():
    """A replay that loops: the same 20 s again, 20 s earlier than the newest stamp seen."""
    first, again = _clean(1000.0), _clean(1000.0)
    want = len(_expected_stamps(first))
    dom = domain_id(31)
    proc = start_node(
        "loop_closure_node",
        dom,
        params={"ros.status_period_s": 0.2, "keyframes.max_stamp_jump_s": 10.0},
    )
    try:
        with probe(dom, "jump_tester") as pr:
            odom, fp, status = connect_to_loop_closure_node(pr)
            keyframes = pr.collect(Keyframe, topics.KEYFRAMES, qos.history_qos())
            for n, part in enumerate((first, again)):
                # the whole first pass is in before the loop (what lags behind a jump is
                # dropped as the previous session's: core/stamps.py)
                for kind, t, x in part:
                    if kind == "odom":
                        odom.publish(_odom(t, x))
                    else:
                        fp.publish(fingerprint_msg(t))
                    time.sleep(0.001)
                assert pr.spin_until(lambda n=n: len(keyframes) >= (n + 1) * want, 20), (
                    len(keyframes),
                    want,
                    status.get("counters"),
                )
            assert pr.spin_until(lambda: len(keyframes) >= 2 * want, 20), (
                len(keyframes),
                want,
                status.get("counters"),
            )
            pr.spin_for(0.5)  # nothing more may come
        stamps = [round(stamp_seconds(k.header.stamp), 6) for k in keyframes]
        assert len(stamps) == 2 * want and stamps[:want] == stamps[want:]
        assert [k.session for k in keyframes] == [0] * want + [1] * want  # the backend's cue
        assert status["counters"]["stamps"] == {"stamp_jumps_new_session": 1}
        assert status["counters"]["keyframer"]["sessions_started"] == 1
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    assert "session 1 starts" in out
