"""The loop-closure node's own timing: a fingerprint waiting for its odometry expires only once
the odometry has gone quiet, which a busy node cannot see from the tick after a long callback.
The callbacks are called directly on a fake clock, so the result cannot depend on the load."""

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

from nav_msgs.msg import Odometry
from node_testutil import domain_id, ros_context
from rclpy.parameter import Parameter

from wifi_loop_closure.core.messages import ns_from_stamp
from wifi_loop_closure.core.types import AccessPointReading, Pose2
from wifi_loop_closure.nodes import conversions as conv
from wifi_loop_closure.nodes import loop_closure_node as lcn

READINGS = [AccessPointReading(f"aa:bb:cc:dd:ee:{i:02x}", -50.0 - i) for i in range(5)]


def _odom(stamp: float) -> Odometry:
    m = Odometry()
    m.header.stamp = conv.ROS.time_at(stamp)
    m.pose.pose = conv.ROS.pose(Pose2(stamp, 0.0, 0.0))
    return m


def test_a_tick_after_a_long_callback_does_not_expire_what_queued_odometry_covers(monkeypatch):
    clock = [1000.0]
    monkeypatch.setattr(lcn.time, "monotonic", lambda: clock[0])
    with ros_context(domain_id(95)) as ctx:
        node = lcn.LoopClosureNode(
            context=ctx, parameter_overrides=[Parameter("keyframes.max_wait_s", value=2.0)]
        )
        try:
            kfr = node.keyframer
            node._on_odom(_odom(10.0), None)
            node._on_fingerprint(conv.ROS.fingerprint(ns_from_stamp(12.0), READINGS, "t"), None)
            assert kfr.counters["fingerprints_waiting"] == 1
            # a callback busy for 5 s (or a starved process); then the overdue tick runs
            # first, before the odometry that queued meanwhile
            clock[0] += 5.0
            node._expire_waiting()
            assert kfr.counters["fingerprints_waiting"] == 1
            for t in (10.5, 11.0, 11.5, 12.5):
                node._on_odom(_odom(t), None)
            assert kfr.counters["keyframes_out"] == 1
            assert kfr.counters.get("skip_wait_expired", 0) == 0
            # odometry that really went quiet: the next fingerprint expires, after the ticks
            node._on_fingerprint(conv.ROS.fingerprint(ns_from_stamp(20.0), READINGS, "t"), None)
            for _ in range(lcn.EXPIRE_QUIET_TICKS - 1):
                clock[0] += lcn.EXPIRE_TICK_S * 5
                node._expire_waiting()
                assert kfr.counters["fingerprints_waiting"] == 1
            clock[0] += lcn.EXPIRE_TICK_S
            node._expire_waiting()
            assert kfr.counters["fingerprints_waiting"] == 0
            assert kfr.counters["skip_wait_expired"] == 1
        finally:
            node.destroy_node()


def test_under_sim_time_a_held_clock_holds_the_wait(monkeypatch):
    """A paced or paused replay holds /clock and the odometry back: the fingerprints that wait
    meanwhile are late, not lost. Their wait runs on the ROS clock, not the steady one."""
    from rclpy.time import Time

    steady = [1000.0]
    monkeypatch.setattr(lcn.time, "monotonic", lambda: steady[0])
    with ros_context(domain_id(96)) as ctx:
        node = lcn.LoopClosureNode(
            context=ctx,
            parameter_overrides=[
                Parameter("keyframes.max_wait_s", value=2.0),
                Parameter("use_sim_time", value=True),
            ],
        )
        try:
            clock = node.get_clock()
            assert clock.ros_time_is_active
            clock.set_ros_time_override(Time(seconds=100))
            kfr = node.keyframer
            node._on_odom(_odom(10.0), None)
            node._on_fingerprint(conv.ROS.fingerprint(ns_from_stamp(12.0), READINGS, "t"), None)
            for _ in range(40):  # 20 s of steady time, /clock held at 100 s
                steady[0] += lcn.EXPIRE_TICK_S
                node._expire_waiting()
            assert kfr.counters["fingerprints_waiting"] == 1
            for t in (10.5, 11.0, 11.5, 12.5):  # the replay goes on
                node._on_odom(_odom(t), None)
            assert kfr.counters["keyframes_out"] == 1
            assert kfr.counters.get("skip_wait_expired", 0) == 0
            # a sim clock that moves on with no odometry: the next one expires on it
            node._on_fingerprint(conv.ROS.fingerprint(ns_from_stamp(20.0), READINGS, "t"), None)
            clock.set_ros_time_override(Time(seconds=103))
            for _ in range(lcn.EXPIRE_QUIET_TICKS):
                node._expire_waiting()
            assert kfr.counters["fingerprints_waiting"] == 0
            assert kfr.counters["skip_wait_expired"] == 1
        finally:
            node.destroy_node()


@pytest.mark.parametrize("with_map", [False, True])
def test_a_pose_graph_is_kept_only_for_a_map(tmp_path, with_map):
    """The node's own iSAM2 graph exists to save a map and to relocalise in one; without
    ros.map_path it would only duplicate the backend node's, growing faster than the
    keyframes over a long session (figure 7), so none is kept."""
    params = [Parameter("keyframes.min_spacing_m", value=0.0)]
    if with_map:
        params.append(Parameter("ros.map_path", value=str(tmp_path / "map.db")))
    with ros_context(domain_id(97 if with_map else 98)) as ctx:
        node = lcn.LoopClosureNode(context=ctx, parameter_overrides=params)
        try:
            for n in range(4):
                fp = conv.ROS.fingerprint(ns_from_stamp(10.75 + 2 * n), READINGS, "t")
                node._on_fingerprint(fp, None)
            for k in range(21):
                node._on_odom(_odom(10.0 + 0.5 * k), None)
            assert node.keyframer.counters["keyframes_out"] == 4
            if with_map:
                assert node.maps.backend is not None
                assert len(node.maps.backend.pose_graph().poses) == 4
                assert node.maps.save()[0]
            else:
                assert node.maps.backend is None
                assert node.maps.save() == (False, "no map path: set ros.map_path")
        finally:
            node.destroy_node()
