"""A bounded odometry history: interpolated pose and travelled path length at a stamp."""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass

from .params import KeyframeParams
from .planar import wrap_angle
from .types import OdometrySample, Pose2

# Query outcomes.
OK = "ok"
EMPTY = "no_odometry"
TOO_OLD = "older_than_buffer"
TOO_NEW = "newer_than_odometry"
GAP = "odometry_gap"


@dataclass(frozen=True)
class OdomQuery:
    status: str
    pose: Pose2 | None = None
    travelled_m: float = math.nan


class OdometryBuffer:
    """Samples within `span_s` of the newest one.

    NaN/inf and non-increasing stamps are rejected and counted. Travelled distance is the
    cumulative path length over all accepted samples (it survives trimming).
    """

    def __init__(
        self,
        span_s: float = KeyframeParams.odom_buffer_s,
        max_gap_s: float = KeyframeParams.max_odom_gap_s,
    ):
        self.span_s = float(span_s)
        self.max_gap_s = float(max_gap_s)
        self._t: list[float] = []
        self._x: list[float] = []
        self._y: list[float] = []
        self._yaw: list[float] = []
        self._d: list[float] = []
        self._start = 0  # index of the oldest sample still inside the span
        self.counters: dict[str, int] = {}

    def _count(self, reason: str) -> None:
        self.counters[reason] = self.counters.get(reason, 0) + 1

    def __len__(self) -> int:
        return len(self._t) - self._start

    @property
    def latest_stamp(self) -> float | None:
        return self._t[-1] if self._t else None

    @property
    def oldest_stamp(self) -> float | None:
        return self._t[self._start] if len(self) else None

    @property
    def travelled_m(self) -> float:
        return self._d[-1] if self._d else 0.0

    def add(self, s: OdometrySample) -> bool:
        try:  # once per sample (50-100 Hz): no generator expressions
            vals: tuple[float, ...] = (float(s.stamp), float(s.x), float(s.y), float(s.yaw))
        except (TypeError, ValueError):
            vals = (math.nan,)
        if not all(map(math.isfinite, vals)):
            self._count("odom_not_finite")
            return False
        if self._t and s.stamp <= self._t[-1]:
            self._count("odom_out_of_order" if s.stamp < self._t[-1] else "odom_duplicate_stamp")
            return False
        d = self._d[-1] + math.hypot(s.x - self._x[-1], s.y - self._y[-1]) if self._t else 0.0
        self._t.append(float(s.stamp))
        self._x.append(float(s.x))
        self._y.append(float(s.y))
        self._yaw.append(float(s.yaw))
        self._d.append(d)
        self._count("odom_in")
        self._trim()
        return True

    def _trim(self) -> None:
        # Keep one sample at or before the span start so a stamp right at the edge interpolates.
        cut = bisect_left(self._t, self._t[-1] - self.span_s, lo=self._start)
        self._start = max(self._start, cut - 1, 0)
        # Physically drop the old part in chunks so that each add is O(1) amortised.
        if self._start > 1024 and self._start > len(self._t) // 2:
            for lst in (self._t, self._x, self._y, self._yaw, self._d):
                del lst[: self._start]
            self._start = 0

    def query(self, stamp: float) -> OdomQuery:
        """Interpolated pose and travelled distance at `stamp`, or why there is none."""
        if not self._t:
            return OdomQuery(EMPTY)
        if stamp > self._t[-1]:
            return OdomQuery(TOO_NEW)
        if stamp < self._t[-1] - self.span_s or stamp < self._t[self._start]:
            return OdomQuery(TOO_OLD)
        k = bisect_left(self._t, stamp, lo=self._start)
        if self._t[k] == stamp:
            return OdomQuery(
                OK, Pose2(self._x[k], self._y[k], wrap_angle(self._yaw[k])), self._d[k]
            )
        a = k - 1
        t0, t1 = self._t[a], self._t[k]
        if t1 - t0 > self.max_gap_s:
            return OdomQuery(GAP)
        f = (stamp - t0) / (t1 - t0)
        x = self._x[a] + f * (self._x[k] - self._x[a])
        y = self._y[a] + f * (self._y[k] - self._y[a])
        yaw = wrap_angle(self._yaw[a] + f * wrap_angle(self._yaw[k] - self._yaw[a]))
        d = self._d[a] + f * (self._d[k] - self._d[a])
        return OdomQuery(OK, Pose2(x, y, yaw), d)
