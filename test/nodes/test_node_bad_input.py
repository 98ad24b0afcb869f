"""Bad input to the loop-closure node (a separate process): counted, logged once per kind,
and the node keeps running and keyframing."""

import math
import signal

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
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
from wifi_loop_closure.core.types import AccessPointReading
from wifi_loop_closure.nodes import qos
from wifi_loop_closure_msgs.msg import Keyframe

GOOD = READINGS


def _fp(stamp, readings):
    return fingerprint_msg(stamp, readings)


_odom = odom_msg


@pytest.mark.timing
def test_bad_input_is_counted_logged_once_and_survived():
    dom = domain_id(20)
    proc = start_node(
        "loop_closure_node",
        dom,
        params={
            "ros.status_period_s": 0.2,
            "ros.publish_lio_sam": True,
            "keyframes.max_wait_s": 0.5,
        },
    )
    diag_levels: list = []
    diag_messages: list = []
    try:
        with probe(dom, "bad_input_tester") as pr:
            odom, fp, status = connect_to_loop_closure_node(pr)
            keyframes = pr.collect(Keyframe, topics.KEYFRAMES, qos.history_qos())
            pr.node.create_subscription(
                DiagnosticArray,
                topics.DIAGNOSTICS,
                lambda m: [
                    (diag_levels.append(s.level), diag_messages.append(s.message))
                    for s in m.status
                    if "loop_closure" in s.name
                ],
                10,
            )

            def kfr():
                return status.get("counters", {}).get("keyframer", {})

            # A: fingerprints with no odometry at all
            fp.publish(_fp(100.0, GOOD))
            fp.publish(_fp(103.0, GOOD))  # both wait max_wait_s of the node's clock, then go
            assert pr.spin_until(
                lambda: kfr().get("fingerprints_in") == 2 and kfr().get("skip_wait_expired") == 2,
                15,
            ), kfr()
            # B: good odometry 110..130 s
            for k in range(201):
                odom.publish(_odom(110.0 + 0.1 * k, 0.5 * 0.1 * k))
            assert pr.spin_until(lambda: kfr().get("odom_in") == 201, 15), kfr()
            # C: odometry back in time, NaN position, NaN orientation, then good again
            odom.publish(_odom(115.0, 2.5))
            odom.publish(_odom(130.5, math.nan))
            bad_q = _odom(130.6, 10.3)
            bad_q.pose.pose.orientation.z = math.nan
            odom.publish(bad_q)
            odom.publish(_odom(130.7, 10.35))
            # D: fingerprints: empty (twice), NaN RSSI, duplicate BSSID, then good ones
            fp.publish(_fp(105.0, GOOD))  # before the odometry buffer begins
            fp.publish(_fp(111.0, []))
            fp.publish(_fp(111.5, []))
            fp.publish(_fp(112.0, GOOD + [AccessPointReading("aa:bb:cc:dd:ee:10", math.nan)]))
            fp.publish(_fp(113.0, GOOD + [AccessPointReading("AA:BB:CC:DD:EE:00", -70.0)]))
            for t in (114.0, 115.0, 116.0):
                fp.publish(_fp(t, GOOD))
            assert pr.spin_until(
                lambda: (
                    kfr().get("scans_in") == 10
                    and kfr().get("odom_in") == 202
                    and len(keyframes) == 5
                ),
                20,
            ), kfr()
            assert proc.poll() is None, "the node died"
            pr.spin_until(
                lambda: (
                    DiagnosticStatus.WARN in diag_levels
                    and any("readings dropped" in m for m in diag_messages)
                ),
                5,
            )
        c = kfr()
        assert c["scan_empty"] == 2
        assert c["bad_rssi"] == 1
        assert c["duplicate_bssid"] == 1
        assert c["odom_out_of_order"] == 1
        assert c["odom_not_finite"] == 2
        assert c["skip_wait_expired"] == 2
        assert c["skip_older_than_buffer"] == 1
        assert c["keyframes_out"] == 5
        assert status["skips"]["scan_empty"] == 2
        # one unit per total: the NaN-RSSI and the duplicate reading are readings, not messages
        assert status["dropped_readings"] == c["bad_rssi"] + c["duplicate_bssid"] == 2
        assert status["skipped_messages"] == sum(status["skips"].values()) - 2
        assert any("messages skipped, 2 readings dropped" in m for m in diag_messages), (
            diag_messages[-3:]
        )
        assert [k.id for k in keyframes] == [0, 1, 2, 3, 4]
        assert [k.num_access_points for k in keyframes] == [4, 4, 4, 4, 4]
        assert DiagnosticStatus.WARN in diag_levels
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    for kind in ("scan_empty", "bad_rssi", "odom_not_finite", "odom_out_of_order"):
        assert out.count(f"[{kind}]") == 1, (kind, out)
    assert "flushed: 0 more closures" in out


@pytest.mark.timing
def test_a_burst_that_overflows_the_queue_is_counted():
    """A burst the callback cannot follow: what the queues overwrote is counted from the
    publisher's sequence numbers, so received + lost = sent."""
    dom = domain_id(21)
    proc = start_node("loop_closure_node", dom, params={"ros.status_period_s": 0.2})
    burst = 3000
    try:
        with probe(dom, "burst_tester") as pr:
            _odom_pub, fp, status = connect_to_loop_closure_node(pr)

            def seen():
                c = status.get("counters", {})
                return (
                    c.get("keyframer", {}).get("scans_in", 0),
                    c.get("node", {}).get("fingerprints_lost_before_callback", 0),
                )

            msg = _fp(100.0, GOOD)
            fp.publish(msg)  # the node knows the stream before the burst
            assert pr.spin_until(lambda: seen()[0] == 1, 15), seen()
            # The node stands still during the burst (as a callback busy for seconds would),
            # so the queues must overflow whatever the machine's load.
            proc.send_signal(signal.SIGSTOP)
            try:
                for _ in range(burst):
                    fp.publish(msg)
            finally:
                proc.send_signal(signal.SIGCONT)
            # A gap shows when a later message arrives: a few paced ones after the burst.
            for _ in range(5):
                pr.spin_for(0.2)
                fp.publish(msg)
            sent = 1 + burst + 5
            assert pr.spin_until(lambda: sum(seen()) >= sent, 30), seen()
            pr.spin_for(1.0)  # a chance for anything more (nothing should come)
        received, lost = seen()
        assert received + lost == sent, (received, lost)
        assert lost > 0, "the burst did not overflow the queue; the test proves nothing"
    finally:
        out = stop(proc)
    assert "[fingerprints_lost_before_callback]" in out
