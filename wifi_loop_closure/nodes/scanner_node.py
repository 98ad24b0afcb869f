"""scanner node: a WiFi scan back end (iw, airodump-ng, nmcli, iwlist) -> WifiFingerprint on
/wifi/fingerprint.

All the work (running and supervising the tool, parsing, stamps, backoff) is in
`wifi_loop_closure.scanner` (supervision.py, one module per back end); this node runs it on a
thread and publishes each scan. Every scan is published, even an empty one: the loop-closure
node filters and counts, so a scanner that hears nothing shows up there too. Parser skips and
tool failures are counted on wifi_loop_closure/scanner_status and /diagnostics, and the
condition `scanner tool` says whether the tool works (ERROR: missing or failing; WARN: silent
for 3 periods, or degraded; docs/scanner.md).

Before publishing, every reading is checked against the bounds a message holds
(scanner/bounds.py; the parsers already keep to them, so this only catches a bug): one out
of bounds is dropped and counted, the rest of its scan goes out. A scan whose publishing
still fails is counted as `publish_failed`, never as published, and logged once per kind of
error; the scanning goes on (an airodump-ng child is not restarted for it).
"""

from __future__ import annotations

import sys
import threading
import time
import traceback
from collections import Counter

from rclpy.node import Node

from wifi_loop_closure import topics
from wifi_loop_closure.core.messages import ns_from_stamp
from wifi_loop_closure.nodes.params import SCANNER
from wifi_loop_closure.scanner.backends import make_scanner
from wifi_loop_closure.scanner.bounds import split_by_bounds
from wifi_loop_closure.scanner.result import ScanResult
from wifi_loop_closure.scanner.supervision import run_scanner
from wifi_loop_closure_msgs.msg import WifiFingerprint

from . import qos, spin
from .conversions import ROS
from .health import Condition, Level
from .ros_params import declare_from_schema
from .status import StatusReporter

TOOL_CONDITION = "scanner tool"
THROUGHPUT = frozenset({"scans", "published", "access_points", "restarts", "busy"})


class ScannerNode(Node):
    def __init__(self, name: str = "scanner", **kwargs):
        super().__init__(name, **kwargs)
        self.cfg = declare_from_schema(self, SCANNER)
        s = self.cfg.section("scanner")
        self._frame_id = s.frame_id
        self._lock = threading.Lock()
        self._counts: Counter[str] = Counter()
        self._errors_logged: set[str] = set()
        self._warnings_logged: set[str] = set()
        self._parser_counts: Counter[str] = Counter()
        self._pub = self.create_publisher(
            WifiFingerprint,
            topics.relative(topics.FINGERPRINT),
            qos.input_qos(qos.FINGERPRINT_DEPTH),
        )
        self.source = make_scanner(self.cfg, log=self._log)
        self.status = StatusReporter(
            self,
            topics.relative(topics.SCANNER_STATUS),
            self.counter_groups,
            self.cfg["ros.status_period_s"],
            THROUGHPUT,
            # tool failures: the back end logs them itself
            skip_groups=frozenset({"node", "parser"}),
            conditions=self.conditions,
        )
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._supervise, name="wifi-scanner", daemon=True)
        self._thread.start()
        self.get_logger().info(
            f"scanning with {self.source.source} on "
            f"{getattr(self.source, 'interface', s.interface)}; publishing "
            f"{self.resolve_topic_name(topics.relative(topics.FINGERPRINT))}"
        )

    def _log(self, level: str, message: str) -> None:
        # One call site per severity: rclpy refuses a call site whose severity changes.
        logger = self.get_logger()
        if level == "debug":
            logger.debug(message)
        elif level in ("warn", "warning"):
            logger.warning(message)
        elif level == "error":
            logger.error(message)
        else:
            logger.info(message)

    def _count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._counts[key] += n

    def _error_once(self, kind: str, message: str) -> None:
        """Log an error the first time its kind occurs; later ones are only counted."""
        with self._lock:
            first = kind not in self._errors_logged
            self._errors_logged.add(kind)
        if first:
            self.get_logger().error(
                f"{message} (counted on "
                f"{self.resolve_topic_name(topics.relative(topics.SCANNER_STATUS))}; further "
                f"errors of this kind are not logged)"
            )

    def _warn_once(self, message: str) -> None:
        """A parser's warning, logged the first time its text occurs (a bounded set)."""
        with self._lock:
            first = message not in self._warnings_logged and len(self._warnings_logged) < 256
            if first:
                self._warnings_logged.add(message)
        if first:
            self.get_logger().warning(f"scanner: {message} (logged once)")

    def _on_error(self, exc: BaseException) -> None:
        """A bug in a back end or in publishing: count it, log it once per type, go on."""
        self._count("internal_error")
        self._error_once(
            f"internal:{type(exc).__name__}",
            f"scanner: {type(exc).__name__}: {exc}; the scan was lost, scanning "
            f"goes on:\n{traceback.format_exc()}",
        )

    def _supervise(self) -> None:
        run_scanner(self.source, self._on_scan, self._stop, on_error=self._on_error)

    def conditions(self) -> list[Condition]:
        """`scanner tool`: ERROR while the tool is missing or failing, WARN when no scan came
        for 3 expected periods or it works degraded (no root), OK once scans come again."""
        h = self.source.health()
        return [Condition(TOOL_CONDITION, Level[h.level], h.message, h.values)]

    def counter_groups(self) -> dict[str, dict[str, int]]:
        with self._lock:
            return {
                "node": dict(self._counts),
                "parser": dict(self._parser_counts),
                "tool": dict(getattr(self.source, "stats", {})),
            }

    def _on_scan(self, result: ScanResult) -> None:
        """Runs on the scanner thread; rclpy publishers are thread-safe. Never raises."""
        readings, dropped = split_by_bounds(result.readings)
        stamp = result.stamp
        with self._lock:
            for k, v in result.counters.items():
                self._parser_counts[k] += v
            for k, v in dropped.items():
                self._counts[f"reading_{k}"] += v
        if stamp is None:  # the tool did not say when: the time we got it
            stamp = time.time()
            self._count("stamp_from_receive_time")
        for w in result.warnings:
            self._warn_once(w)
        try:
            msg = ROS.fingerprint(ns_from_stamp(stamp), readings, result.source, self._frame_id)
        except (ValueError, OverflowError) as exc:  # a stamp no builtin_interfaces/Time holds
            self._count("stamp_unusable")
            self._error_once(
                "stamp_unusable", f"scanner: {exc}; stamped with the receive time instead"
            )
            msg = ROS.fingerprint(
                ns_from_stamp(time.time()), readings, result.source, self._frame_id
            )
        try:
            self._pub.publish(msg)
        except Exception as exc:  # noqa: BLE001 - the scanner keeps scanning; counted, logged
            self._count("publish_failed")
            self._error_once(
                f"publish:{type(exc).__name__}",
                f"scanner: publishing a fingerprint failed: {type(exc).__name__}: {exc}",
            )
            return
        with self._lock:
            self._counts["published"] += 1
            self._counts["access_points"] += len(readings)

    def finish(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.status.publish()


def main(argv: list[str] | None = None) -> int:
    return spin.main_for(lambda _args: [ScannerNode()], argv)


if __name__ == "__main__":
    sys.exit(main())
