"""The fixed parts of a pose message's CDR bytes, read without building message objects.

Odometry and ground truth are most of a bag's messages (20 Hz each against ~1 Hz scans), and
rosbags' generic deserialiser builds every field of them (covariances, twist) to give us a
stamp, x, y and a quaternion. Those sit at offsets that depend only on the frame id strings:

    encapsulation (4 bytes) | header.stamp (int32 sec, uint32 nanosec) | frame_id (uint32
    length, bytes) | [Odometry: child_frame_id] | pose.position (3 float64, 8-aligned) |
    pose.orientation (4 float64)

CDR aligns relative to the byte after the encapsulation header. Only little-endian CDR is
read here; anything else (or bytes too short) gives None and the caller deserialises in full.
`RosbagLoader` also checks the first message of each connection against the full
deserialiser before trusting this reader with it (a bag may store another definition under
the same type name).
"""

from __future__ import annotations

import struct
from typing import NamedTuple

from wifi_loop_closure.bag.typestore import ODOMETRY, POSE_STAMPED, POSE_WITH_COVARIANCE_STAMPED

_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_POSE = struct.Struct("<7d")
_CDR_LE = 0x01
# strings between the stamp and the pose
_STRINGS = {ODOMETRY: 2, POSE_STAMPED: 1, POSE_WITH_COVARIANCE_STAMPED: 1}


class Stamp(NamedTuple):
    sec: int
    nanosec: int


class Point(NamedTuple):
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    x: float
    y: float
    z: float
    w: float


class Pose(NamedTuple):
    position: Point
    orientation: Quaternion


class Header(NamedTuple):
    stamp: Stamp


class PoseMessage(NamedTuple):
    """What the loader reads of a pose message (the same attribute paths as the full one)."""

    header: Header
    pose: Pose


class PoseFields(NamedTuple):
    """The same, flat: one object per message instead of six (the loader reads ~40 poses
    per second of data). `sec`/`nanosec` make it usable as a stamp."""

    sec: int
    nanosec: int
    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float

    def message(self) -> PoseMessage:
        return PoseMessage(
            Header(Stamp(self.sec, self.nanosec)),
            Pose(Point(self.x, self.y, self.z), Quaternion(self.qx, self.qy, self.qz, self.qw)),
        )


def decodable(msgtype: str) -> bool:
    return msgtype in _STRINGS


def _align(off: int, n: int) -> int:
    return 4 + ((off - 4 + n - 1) & ~(n - 1))


def decode_pose(raw: bytes | memoryview, msgtype: str) -> PoseMessage | None:
    """The stamp and pose of one serialised pose message, or None (see the module doc)."""
    fields = decode_fields(raw, msgtype)
    return None if fields is None else fields.message()


def decode_fields(raw: bytes | memoryview, msgtype: str) -> PoseFields | None:
    """`decode_pose` as `PoseFields`."""
    try:
        if len(raw) < 12 or raw[0] != 0 or raw[1] != _CDR_LE:
            return None
        sec, nanosec = _STAMP.unpack_from(raw, 4)
        off = 12
        for _ in range(_STRINGS[msgtype]):
            off = _align(off, 4)
            (n,) = _U32.unpack_from(raw, off)
            off += 4 + n
        x, y, z, qx, qy, qz, qw = _POSE.unpack_from(raw, _align(off, 8))
    except (struct.error, KeyError):
        return None
    return PoseFields(sec, nanosec, x, y, z, qx, qy, qz, qw)


def same_pose(a: object, b: object) -> bool:
    """`a` (decode_pose) carries the stamp and pose of the fully deserialised `b`."""
    try:
        pb = b.pose.pose if hasattr(b.pose, "covariance") else b.pose  # type: ignore[attr-defined]
        sa, sb = a.header.stamp, b.header.stamp  # type: ignore[attr-defined]
        pa = a.pose  # type: ignore[attr-defined]
        return (
            (sa.sec, sa.nanosec) == (sb.sec, sb.nanosec)
            and tuple(pa.position) == (pb.position.x, pb.position.y, pb.position.z)
            and tuple(pa.orientation)
            == (pb.orientation.x, pb.orientation.y, pb.orientation.z, pb.orientation.w)
        )
    except AttributeError:
        return False
