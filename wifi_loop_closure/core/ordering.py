"""One ordering rule for every source: by stamp, and at equal stamps odometry, then ground
truth, then fingerprints (so a fingerprint at t finds the odometry sample at t already in).

`ReorderBuffer` restores that order from a stream whose arrival order differs from its
stamp order by at most a window (real bags: a scan is logged after the time it describes,
drivers buffer). With a `StampGuard` it first judges every stamp: a far-off one is held out
(and counted by the guard) instead of flushing the window and making everything after it
late; a confirmed jump releases all that is held, then a `SessionStartEvent`, then the new
timeline.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

from wifi_loop_closure.core.events import (
    Event,
    FingerprintEvent,
    GroundTruthEvent,
    OdometryEvent,
    SessionStartEvent,
)
from wifi_loop_closure.core.stamps import StampGuard

ODOMETRY, GROUND_TRUTH, FINGERPRINT = 0, 1, 2

_PRIORITY = {OdometryEvent: ODOMETRY, GroundTruthEvent: GROUND_TRUTH, FingerprintEvent: FINGERPRINT}


STREAM = {
    OdometryEvent: "odometry",
    GroundTruthEvent: "ground_truth",
    FingerprintEvent: "fingerprint",
}


def priority(event: Event) -> int:
    return _PRIORITY[type(event)]


@dataclass
class Offered:
    """What one offered event did: the events it released (in order), those that arrived
    too late to be put in order (the caller counts them), and whether the guard held it out
    (`outlier`: the guard's counter; `offset_s`: its stamp minus the stream's)."""

    released: list[Event] = field(default_factory=list)
    late: list[Event] = field(default_factory=list)
    outlier: str | None = None
    offset_s: float = 0.0


class ReorderBuffer:
    """Holds every event newer than (newest stamp seen - window_s); releases the rest in
    (stamp, priority, arrival) order. An event older than one already released cannot be
    put in order: `is_late` says so, and the caller skips and counts it."""

    def __init__(self, window_s: float, guard: StampGuard[Event] | None = None):
        if not (window_s >= 0 and math.isfinite(window_s)):
            raise ValueError(f"reorder window must be >= 0 s, got {window_s}")
        self.window_s = float(window_s)
        self._heap: list[tuple[float, int, int, Event]] = []
        self._seq = 0
        self.newest = -math.inf
        self.last_released = -math.inf
        self.guard = guard

    def offer(self, event: Event) -> Offered:
        """Judge (with the guard, if any), order and release; never raises on a late event."""
        # once per message of a bag (~40 per second of data): plain locals, one Offered
        items, new_session, offset_s = [event], False, 0.0
        if self.guard is not None:
            a = self.guard.offer(STREAM[type(event)], event.stamp, event)
            if a.outlier is not None:
                return Offered([], [], a.outlier, a.offset_s)
            items, new_session, offset_s = a.items, a.new_session, a.offset_s
        released: list[Event] = []
        late: list[Event] = []
        if new_session:
            released += self.flush()
            released.append(SessionStartEvent(min(e.stamp for e in items), offset_s))
            self.newest = self.last_released = -math.inf
        for e in items:
            if self.is_late(e):
                late.append(e)
            else:
                released += self._push(e)
        return Offered(released, late, None, offset_s)

    def is_late(self, event: Event) -> bool:
        return event.stamp < self.last_released

    def push(self, event: Event) -> list[Event]:
        """Add an event that is not late; return the events it releases, in order."""
        if self.is_late(event):
            raise ValueError(
                f"event at {event.stamp} is older than the last released ({self.last_released})"
            )
        return self._push(event)

    def _push(self, event: Event) -> list[Event]:
        stamp = event.stamp
        heap = self._heap
        heapq.heappush(heap, (stamp, _PRIORITY[type(event)], self._seq, event))
        self._seq += 1
        if stamp > self.newest:  # max(newest, stamp), NaN included
            self.newest = stamp
        until = self.newest - self.window_s
        out: list[Event] = []
        while heap and heap[0][0] <= until:
            item = heapq.heappop(heap)
            self.last_released = item[0]
            out.append(item[3])
        return out

    def flush(self) -> list[Event]:
        """Everything still held, in order (end of the stream)."""
        out = [heapq.heappop(self._heap)[3] for _ in range(len(self._heap))]
        if out:
            self.last_released = out[-1].stamp
        return out

    def __len__(self) -> int:
        return len(self._heap)
