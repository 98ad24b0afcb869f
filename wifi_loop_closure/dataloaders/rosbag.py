"""rosbag2 bags (MCAP or sqlite3) with our WifiFingerprint and any common pose message.

Odometry and ground truth come from nav_msgs/Odometry, geometry_msgs/PoseStamped or
geometry_msgs/PoseWithCovarianceStamped (detected per connection). Messages are decoded
with the definitions stored in the bag, or with our typestore when the bag stores none.

Ordering. Events carry their header stamps, not the bag's log times, and are yielded in
(stamp, odometry < ground truth < fingerprint) order. Log order and header order differ in
real bags (a scan is published after the time it describes, drivers buffer), so events
pass through a reorder buffer that holds everything newer than (newest stamp seen -
reorder_window_s). An event whose stamp is older than one already yielded would break the
order: it is skipped, counted in `stats` and logged. A zero header stamp (an unset header)
is replaced by the log time, counted.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from rosbags.highlevel import AnyReader, AnyReaderError

from wifi_loop_closure import topics
from wifi_loop_closure.bag import pose_cdr
from wifi_loop_closure.bag import typestore as ts_mod
from wifi_loop_closure.bag.salvage import RECOVER_HINT, McapSalvage
from wifi_loop_closure.core.events import (
    Event,
    FingerprintEvent,
    GroundTruthEvent,
    OdometryEvent,
    SessionStartEvent,
)
from wifi_loop_closure.core.messages import (
    pose2_from_msg,
    readings_from_fingerprint_msg,
    stamp_seconds,
)
from wifi_loop_closure.core.ordering import (
    FINGERPRINT,
    GROUND_TRUTH,
    ODOMETRY,
    STREAM,
    ReorderBuffer,
)
from wifi_loop_closure.core.params import KeyframeParams
from wifi_loop_closure.core.planar import seconds_from_ns, yaw_from_xyzw
from wifi_loop_closure.core.stamps import NEW_SESSION, StampGuard
from wifi_loop_closure.core.types import OdometrySample, Pose2
from wifi_loop_closure.dataloaders.base import LoaderError, LoaderStats

log = logging.getLogger(__name__)

POSE_TYPES = ts_mod.POSE_TYPES
FINGERPRINT_TYPES = (ts_mod.WIFI_FINGERPRINT,)
STORAGE_SUFFIXES = (".mcap", ".db3")


def one_line(exc: BaseException) -> str:
    """An exception's text on one line (YAML and rosbags errors span several)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _metadata_message_count(meta: Path | None) -> int | None:
    """The bag's message count per its metadata.yaml, or None if it has none readable."""
    if meta is None or not meta.is_file():
        return None
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        return int(info["message_count"])
    except Exception:  # noqa: BLE001 - only a figure for the report
        return None


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    msgtypes: tuple[str, ...]
    count: int


def resolve_bag_path(path: str | Path) -> Path:
    """The path to hand to AnyReader, or LoaderError saying what is wrong with it."""
    p = Path(path)
    if not p.exists():
        raise LoaderError(f"bag not found: {p}")
    if p.is_file():
        if p.suffix == ".bag":
            raise LoaderError(
                f"{p} is a ROS 1 bag; only rosbag2 (MCAP, sqlite3) is read "
                f"(convert it with `rosbags-convert`)"
            )
        if p.suffix not in STORAGE_SUFFIXES:
            raise LoaderError(
                f"{p} is not a rosbag2 bag: expected a bag directory with "
                f"metadata.yaml, or a .mcap / .db3 file"
            )
        # A storage file inside a bag directory: read the directory (metadata, QoS, splits).
        return p.parent if (p.parent / "metadata.yaml").is_file() else p
    if not (p / "metadata.yaml").is_file():
        storage = sorted(x.name for x in p.iterdir() if x.suffix in STORAGE_SUFFIXES)
        hint = (
            f"; it holds {', '.join(storage)}: pass that file, or run `ros2 bag reindex`"
            if storage
            else ""
        )
        raise LoaderError(f"{p} is not a rosbag2 bag (no metadata.yaml){hint}")
    if p.suffix == ".bag":
        raise LoaderError(
            f"{p}: a rosbag2 directory must not be named '*.bag' (readers take "
            f"it for a ROS 1 bag); rename it"
        )
    return p


class RosbagLoader:
    """Events from a rosbag2 bag; see the module docstring for ordering rules."""

    def __init__(
        self,
        path: str | Path,
        odom_topic: str = topics.ODOM,
        fingerprint_topic: str = topics.FINGERPRINT,
        ground_truth_topic: str | None = topics.GROUND_TRUTH,
        *,
        require_ground_truth: bool = False,
        reorder_window_s: float = 10.0,
        max_stamp_jump_s: float = KeyframeParams.max_stamp_jump_s,
        stamp_jump_confirmations: int = KeyframeParams.stamp_jump_confirmations,
    ):
        """ground_truth_topic: used when the bag has it; None never reads ground truth;
        require_ground_truth makes a missing ground-truth topic an error."""
        self.path = resolve_bag_path(path)
        self.name = Path(path).name if Path(path).is_dir() else Path(path).stem
        self.stats = LoaderStats()
        if not (reorder_window_s >= 0 and math.isfinite(reorder_window_s)):
            raise LoaderError(f"reorder_window_s must be >= 0, got {reorder_window_s}")
        self.reorder_window_s = float(reorder_window_s)
        # keyframes.max_stamp_jump_s / stamp_jump_confirmations (core/stamps.py)
        self.max_stamp_jump_s = float(max_stamp_jump_s)
        self.stamp_jump_confirmations = int(stamp_jump_confirmations)
        self.stamp_guard = StampGuard(self.max_stamp_jump_s, self.stamp_jump_confirmations)
        roles = {"odometry": odom_topic, "fingerprint": fingerprint_topic}
        if ground_truth_topic is not None:
            roles["ground truth"] = ground_truth_topic
        names = list(roles.values())
        if len(set(names)) != len(names):
            raise LoaderError(
                f"the odometry, fingerprint and ground-truth topics must differ: {roles}"
            )

        self.salvage: list[McapSalvage] = []  # set when rosbags refuses a damaged MCAP bag
        self.expected_messages: int | None = None  # what metadata.yaml says, if readable
        self.topics = self._read_topics()
        if sum(t.count for t in self.topics.values()) == 0:
            raise LoaderError(f"bag {self.path} is empty (no messages)")
        listing = ", ".join(
            f"{t.topic} ({'/'.join(t.msgtypes)}, {t.count} msgs)"
            for t in sorted(self.topics.values(), key=lambda t: t.topic)
        )
        accepted = {
            "odometry": POSE_TYPES,
            "ground truth": POSE_TYPES,
            "fingerprint": FINGERPRINT_TYPES,
        }
        self._role_of: dict[str, int] = {}
        for role, topic in roles.items():
            info = self.topics.get(topic)
            if info is None:
                if role == "ground truth" and not require_ground_truth:
                    log.info(
                        "%s: no ground-truth topic %s; running without ground truth",
                        self.name,
                        topic,
                    )
                    continue
                raise LoaderError(
                    f"{role} topic {topic} is not in bag {self.path}; the bag has: {listing}"
                )
            bad = [m for m in info.msgtypes if m not in accepted[role]]
            if bad:
                raise LoaderError(
                    f"{role} topic {topic} has message type {', '.join(bad)}; "
                    f"expected {' or '.join(accepted[role])}"
                )
            if info.count == 0:
                raise LoaderError(f"{role} topic {topic} has no messages in bag {self.path}")
            self._role_of[topic] = {
                "odometry": ODOMETRY,
                "ground truth": GROUND_TRUTH,
                "fingerprint": FINGERPRINT,
            }[role]
        self.odom_topic, self.fingerprint_topic = odom_topic, fingerprint_topic
        self.ground_truth_topic = (
            ground_truth_topic if ground_truth_topic in self._role_of else None
        )

    def _topic_of(self, event: Event) -> str:
        return {
            OdometryEvent: self.odom_topic,
            FingerprintEvent: self.fingerprint_topic,
            GroundTruthEvent: self.ground_truth_topic,
        }[type(event)] or "?"

    @property
    def has_ground_truth(self) -> bool:
        return self.ground_truth_topic is not None

    def _raw_messages(self, reader: AnyReader | None) -> Iterator[tuple[str, str, int, Any]]:
        """(topic, msgtype, log ns, decoded message or the decoding error) of our topics."""
        if reader is not None:
            conns = [c for c in reader.connections if c.topic in self._role_of]
            # Pose messages are read from their fixed CDR fields (bag/pose_cdr.py), once the
            # connection's first message decoded that way equals the full deserialisation.
            fast: dict[int, bool] = {}
            for conn, log_ns, raw in reader.messages(connections=conns):
                ok = fast.get(conn.id)
                if ok is not False and pose_cdr.decodable(conn.msgtype):
                    quick = pose_cdr.decode_fields(raw, conn.msgtype)
                    if ok and quick is not None:
                        yield conn.topic, conn.msgtype, log_ns, quick
                        continue
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except AnyReaderError as exc:
                    msg = exc
                if ok is None and pose_cdr.decodable(conn.msgtype):
                    fast[conn.id] = quick is not None and pose_cdr.same_pose(quick.message(), msg)
                yield conn.topic, conn.msgtype, log_ns, msg
            return
        store = ts_mod.typestore()
        for part in self.salvage:
            for topic, msgtype, log_ns, raw in part:
                if topic not in self._role_of:
                    continue
                try:
                    msg = store.deserialize_cdr(raw, msgtype)
                except Exception as exc:  # noqa: BLE001 - bytes of a damaged file
                    msg = AnyReaderError(f"{type(exc).__name__}: {exc}")
                yield topic, msgtype, log_ns, msg

    def _open(self) -> AnyReader:
        return AnyReader([self.path], default_typestore=ts_mod.typestore())

    def _read_topics(self) -> dict[str, TopicInfo]:
        try:
            with self._open() as reader:
                by_topic: dict[str, list] = {}
                for c in reader.connections:
                    by_topic.setdefault(c.topic, []).append(c)
                return {
                    t: TopicInfo(
                        t, tuple(sorted({c.msgtype for c in cs})), sum(c.msgcount for c in cs)
                    )
                    for t, cs in by_topic.items()
                }
        except LoaderError:
            raise
        except Exception as exc:  # noqa: BLE001 - a damaged bag may raise anything
            problem = one_line(exc)
        return self._salvage_topics(problem)

    def _salvage_topics(self, problem: str) -> dict[str, TopicInfo]:
        """rosbags refused the bag: read what the MCAP storage still holds, or say why not."""
        files = [self.path] if self.path.is_file() else sorted(self.path.glob("*.mcap"))
        meta = self.path / "metadata.yaml" if self.path.is_dir() else None
        if meta is not None and meta.is_file() and "metadata" in problem.lower():
            single = f"; its storage can be read on its own: pass {files[0]}" if files else ""
            raise LoaderError(
                f"cannot read bag {self.path}: metadata.yaml is broken ({problem}){single}"
            )
        if not files or any(f.suffix != ".mcap" for f in files):
            raise LoaderError(f"cannot read bag {self.path}: {problem}")
        self.salvage = [McapSalvage(f) for f in files]
        topics: dict[str, tuple[set[str], int]] = {}
        for part in self.salvage:
            for _ in part:
                pass
            for topic, (msgtype, n) in part.topics.items():
                types, count = topics.get(topic, (set(), 0))
                topics[topic] = (types | {msgtype}, count + n)
        if not any(p.messages for p in self.salvage):
            errors = "; ".join(f"{p.path.name}: {p.error}" for p in self.salvage if p.error)
            errors = errors or "no messages"
            raise LoaderError(
                f"cannot read bag {self.path}: {problem} ({errors}); nothing is "
                f"readable; {RECOVER_HINT}"
            )
        self.expected_messages = _metadata_message_count(meta)
        log.warning("%s: %s", self.name, self.damage_report())
        return {t: TopicInfo(t, tuple(sorted(types)), n) for t, (types, n) in topics.items()}

    @property
    def damaged(self) -> bool:
        """Read from a damaged bag: some of it is lost (`damage_report` says how much)."""
        return bool(self.salvage)

    def damage_report(self) -> str:
        """One line: what was read of the damaged bag and what was lost."""
        parts = [p for p in self.salvage if p.error] or self.salvage
        if len(self.salvage) == 1:
            return self.salvage[0].report(self.expected_messages)
        got = sum(p.messages for p in self.salvage)
        total = f" of {self.expected_messages}" if self.expected_messages is not None else ""
        return (
            f"read {got}{total} messages of {len(self.salvage)} storage files; damaged: "
            + "; ".join(p.report() for p in parts)
        )

    def __len__(self) -> int:
        return sum(self.topics[t].count for t in self._role_of)

    # --- decoding ---------------------------------------------------------------------------
    def _stamp(self, header_stamp: Any, log_ns: int, topic: str) -> float:
        if header_stamp.sec == 0 and header_stamp.nanosec == 0:
            self.stats.skip(f"zero header stamp on {topic} (log time used)")
            return seconds_from_ns(log_ns)
        return stamp_seconds(header_stamp)

    def _event(self, role: int, msg: Any, msgtype: str, log_ns: int, topic: str) -> Event | None:
        flat = type(msg) is pose_cdr.PoseFields  # read from its CDR fields (_raw_messages)
        stamp = self._stamp(msg if flat else msg.header.stamp, log_ns, topic)
        if role == FINGERPRINT:
            readings = readings_from_fingerprint_msg(msg)
            kept = tuple(r for r in readings if math.isfinite(r.rssi_dbm))
            if len(kept) != len(readings):
                self.stats.skip(f"non-finite RSSI on {topic}", len(readings) - len(kept))
            return FingerprintEvent(stamp, kept, msg.source)
        if flat:  # pose2_from_msg's floats, without its six objects per message
            x, y, yaw = msg.x, msg.y, yaw_from_xyzw(msg.qx, msg.qy, msg.qz, msg.qw)
        else:
            pose = pose2_from_msg(msg)
            x, y, yaw = pose.x, pose.y, pose.yaw
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            self.stats.skip(f"non-finite pose on {topic}")
            return None
        if role == ODOMETRY:
            return OdometryEvent(stamp, OdometrySample(stamp, x, y, yaw))
        return GroundTruthEvent(stamp, Pose2(x, y, yaw))

    def __iter__(self) -> Iterator[Event]:
        self.stamp_guard = StampGuard(self.max_stamp_jump_s, self.stamp_jump_confirmations)
        buffer = ReorderBuffer(self.reorder_window_s, self.stamp_guard)
        warned: set[str] = set()
        try:
            with contextlib.ExitStack() as stack:
                reader = None if self.salvage else stack.enter_context(self._open())
                for topic, msgtype, log_ns, msg in self._raw_messages(reader):
                    try:
                        if isinstance(msg, AnyReaderError):
                            raise msg
                        event = self._event(self._role_of[topic], msg, msgtype, log_ns, topic)
                    except AnyReaderError as exc:
                        self.stats.skip(f"undecodable message on {topic}")
                        if topic not in warned:
                            warned.add(topic)
                            log.warning("%s: undecodable message on %s: %s", self.name, topic, exc)
                        continue
                    except AttributeError as exc:
                        raise LoaderError(
                            f"messages on {topic} ({msgtype}) do not have the fields "
                            f"this loader reads ({exc}); the bag stores a different "
                            f"definition of that type"
                        ) from None
                    if event is None:
                        continue
                    offered = buffer.offer(event)
                    for late in offered.late:
                        late_topic = self._topic_of(late)
                        key = f"out of order beyond reorder window on {late_topic}"
                        self.stats.skip(key)
                        if key not in warned:
                            warned.add(key)
                            log.warning(
                                "%s: %s: stamp %.3f after %.3f was yielded; raise reorder_window_s",
                                self.name,
                                key,
                                late.stamp,
                                buffer.last_released,
                            )
                    if offered.outlier is not None and offered.outlier not in warned:
                        warned.add(offered.outlier)
                        log.warning(
                            "%s: %s on %s",
                            self.name,
                            StampGuard.describe(
                                STREAM[type(event)],
                                offered.offset_s,
                                self.stamp_guard.counters.get(offered.outlier, 0),
                            ),
                            topic,
                        )
                    for e in offered.released:
                        if isinstance(e, SessionStartEvent):
                            log.warning(
                                "%s: stamps jumped %+.3g s and stayed there (a new "
                                "recording?): a new session starts at %.3f",
                                self.name,
                                e.jump_s,
                                e.stamp,
                            )
                    yield from offered.released
        except (AnyReaderError, OSError) as exc:
            raise LoaderError(f"cannot read bag {self.path}: {one_line(exc)}") from None
        yield from buffer.flush()
        # What the guard finally ignored (released quarantine is no longer counted).
        for key, n in self.stamp_guard.counters.items():
            if key != NEW_SESSION:
                self.stats.skipped[key] = n

    def summary(self) -> dict:
        return {
            "path": str(self.path),
            "topics": {
                t: {"types": list(i.msgtypes), "messages": i.count} for t, i in self.topics.items()
            },
            "odometry_topic": self.odom_topic,
            "fingerprint_topic": self.fingerprint_topic,
            "ground_truth_topic": self.ground_truth_topic,
            "skipped": dict(self.stats.skipped),
        }
