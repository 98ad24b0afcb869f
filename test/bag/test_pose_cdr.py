"""bag/pose_cdr.py: the fixed CDR fields of pose messages equal rosbags' full decode."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wifi_loop_closure.bag import pose_cdr
from wifi_loop_closure.bag import typestore as ts_mod
from wifi_loop_closure.core.messages import pose2_from_msg


def _messages(store, msgtype: str, frame: str, child: str, x: float, q: tuple):
    t = store.types
    header = t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=1700000123, nanosec=987654321),
        frame_id=frame,
    )
    pose = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=x, y=-2.5, z=0.25),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    cov = t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.arange(36.0))
    if msgtype == ts_mod.ODOMETRY:
        twist = t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=t["geometry_msgs/msg/Vector3"](x=1.0, y=0.0, z=0.0),
                angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.1),
            ),
            covariance=np.zeros(36),
        )
        return t[msgtype](header=header, child_frame_id=child, pose=cov, twist=twist)
    if msgtype == ts_mod.POSE_STAMPED:
        return t[msgtype](header=header, pose=pose)
    return t[msgtype](header=header, pose=cov)


@pytest.mark.parametrize("msgtype", ts_mod.POSE_TYPES)
@pytest.mark.parametrize(
    "frame,child", [("", ""), ("odom", "base_link"), ("map", "b"), ("abc", "abcdefg")]
)
def test_decode_equals_full_deserialisation(msgtype, frame, child):
    store = ts_mod.typestore()
    q = (0.0, 0.0, math.sin(0.6), math.cos(0.6))
    msg = _messages(store, msgtype, frame, child, 12.125, q)
    raw = store.serialize_cdr(msg, msgtype)
    quick = pose_cdr.decode_pose(raw, msgtype)
    full = store.deserialize_cdr(raw, msgtype)
    assert quick is not None and pose_cdr.same_pose(quick, full)
    assert pose2_from_msg(quick) == pose2_from_msg(full)


def test_what_it_cannot_read_gives_none():
    store = ts_mod.typestore()
    msg = _messages(store, ts_mod.ODOMETRY, "odom", "base", 1.0, (0.0, 0.0, 0.0, 1.0))
    raw = bytes(store.serialize_cdr(msg, ts_mod.ODOMETRY))
    assert pose_cdr.decode_pose(raw[:40], ts_mod.ODOMETRY) is None  # truncated
    assert pose_cdr.decode_pose(b"\x00\x00" + raw[2:], ts_mod.ODOMETRY) is None  # big-endian
    assert pose_cdr.decode_pose(raw, "std_msgs/msg/String") is None
    # a frame id length pointing past the end
    bad = raw[:12] + (10**6).to_bytes(4, "little") + raw[16:]
    assert pose_cdr.decode_pose(bad, ts_mod.ODOMETRY) is None
