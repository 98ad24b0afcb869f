"""Odometry + fingerprints -> keyframes (the odometry pose at each fingerprint's stamp).

A fingerprint newer than the latest odometry waits (in a queue of at most
`keyframes.max_waiting_fingerprints`) and is evaluated again as odometry arrives; it expires
when `keyframes.max_wait_s` have passed since it arrived with no odometry arriving either.
Anything that cannot become a keyframe is counted by reason in `counters`.

Waiting is measured on the caller's clock: offline, where events come in stamp order, an
arrival time is the message's own stamp (the default); a live node passes a steady clock.
While odometry keeps arriving, a waiting fingerprint keeps waiting: on a busy machine (or in a
replay at 10x) the odometry callbacks lag behind the fingerprint's, and the odometry already
queued will cover it. Only a stream that has gone quiet expires fingerprints, so a slow
machine delays keyframes but does not lose them.
"""

from __future__ import annotations

import math
from bisect import bisect_right, insort
from collections.abc import Iterable

from .fingerprint import Fingerprint, FingerprintFilter
from .odometry import OK, TOO_NEW, OdometryBuffer
from .params import Config, KeyframeParams
from .types import AccessPointReading, Keyframe, OdometrySample


class Keyframer:
    """`first_id`/`session`: where numbering starts, e.g. after the keyframes and sessions of
    a loaded map (ids continue the map's, so one id names one keyframe in the merged graph)."""

    def __init__(
        self,
        params: KeyframeParams = KeyframeParams(),
        fingerprints: FingerprintFilter | None = None,
        *,
        first_id: int = 0,
        session: int = 0,
    ):
        p = params
        self.filter = FingerprintFilter() if fingerprints is None else fingerprints
        self.odometry = OdometryBuffer(p.odom_buffer_s, p.max_odom_gap_s)
        self.max_wait_s = p.max_wait_s
        self.max_waiting = p.max_waiting_fingerprints
        self.min_spacing_m = p.min_spacing_m
        self.keyframes: list[Keyframe] = []
        self.first_id = first_id
        self.session = session
        self._session_first = 0  # index into self.keyframes of the current session's first
        self._waiting: list[tuple[Fingerprint, float]] = []  # (fp, arrival), by stamp
        self._odom_arrival = -math.inf  # when the latest odometry sample arrived
        self._counters: dict[str, int] = {}

    @classmethod
    def from_config(cls, cfg: Config, *, first_id: int = 0, session: int = 0) -> Keyframer:
        """With the keyframes and fingerprint sections of `cfg`."""
        fingerprints = FingerprintFilter(cfg.section("fingerprint"))
        return cls(cfg.section("keyframes"), fingerprints, first_id=first_id, session=session)

    @property
    def counters(self) -> dict[str, int]:
        """Own counts merged with the fingerprint filter's and the odometry buffer's."""
        out = dict(self.filter.counters)
        out.update(self.odometry.counters)
        out.update(self._counters)
        out["fingerprints_waiting"] = len(self._waiting)
        return out

    def _count(self, reason: str, n: int = 1) -> None:
        self._counters[reason] = self._counters.get(reason, 0) + n

    # --- input ----------------------------------------------------------------------------
    def add_odometry(self, sample: OdometrySample, now: float | None = None) -> list[Keyframe]:
        """Add one sample; returns keyframes of waiting fingerprints it now covers.

        `now` is the arrival time on the caller's clock (default: the sample's stamp); it
        restarts the wait of the fingerprints still waiting.
        """
        if not self.odometry.add(sample):
            return []
        self._odom_arrival = sample.stamp if now is None else now
        if not self._waiting:
            return []
        latest = self.odometry.latest_stamp
        assert latest is not None  # add() has just stored a sample
        # _waiting is sorted by stamp, so the covered ones are a prefix: a busy node can hold
        # hundreds waiting, and this runs for every odometry sample
        n = bisect_right(self._waiting, latest, key=lambda w: w[0].stamp)
        if not n:
            return []
        ready, self._waiting = self._waiting[:n], self._waiting[n:]
        return [kf for f, _ in ready if (kf := self._make(f)) is not None]

    def add_scan(
        self,
        stamp: float,
        readings: Iterable[AccessPointReading],
        source: str = "",
        now: float | None = None,
    ) -> list[Keyframe]:
        """Filter a raw scan into a fingerprint and add it (`now`: see add_fingerprint)."""
        fp = self.filter.build(stamp, readings, source)
        return [] if fp is None else self.add_fingerprint(fp, now)

    def add_fingerprint(self, fp: Fingerprint, now: float | None = None) -> list[Keyframe]:
        """A keyframe now, or [] if it waits for odometry or is skipped (counted).

        `now` is the arrival time on the caller's clock (default: the fingerprint's stamp);
        waiting fingerprints whose wait ran out by then are expired first.
        """
        now = fp.stamp if now is None else now
        self._count("fingerprints_in")
        self.expire(now)
        latest = self.odometry.latest_stamp
        if latest is not None and fp.stamp <= latest:
            kf = self._make(fp)
            return [] if kf is None else [kf]
        if self.max_wait_s <= 0.0:
            self._count("skip_no_odometry_yet")
            return []
        if len(self._waiting) >= self.max_waiting:
            self._waiting.pop(0)
            self._count("skip_wait_queue_full")
        insort(self._waiting, (fp, now), key=lambda w: w[0].stamp)  # after equal stamps
        return []

    def expire(self, now: float) -> int:
        """Drop (and count) waiting fingerprints whose wait ran out before `now`: max_wait_s
        since they arrived and since the latest odometry did; how many."""
        quiet_since = self._odom_arrival
        keep = [w for w in self._waiting if max(w[1], quiet_since) + self.max_wait_s >= now]
        n = len(self._waiting) - len(keep)
        if n:
            self._count("skip_wait_expired", n)
        self._waiting = keep
        return n

    def flush(self) -> int:
        """End of data: waiting fingerprints never got odometry; counted as skipped."""
        n = len(self._waiting)
        if n:
            self._count("skip_wait_end_of_data", n)
        self._waiting = []
        return n

    def start_session(self) -> int:
        """A new continuous odometry stream begins (a reset, a replay from the start): the
        odometry buffer is emptied, waiting fingerprints are dropped (counted), and the next
        keyframes carry the next session number. Returns that number."""
        n = len(self._waiting)
        if n:
            self._count("skip_session_ended", n)
        self._waiting = []
        self._odom_arrival = -math.inf  # the old stream's arrivals say nothing about the new one
        counters = self.odometry.counters  # counts survive the new stream
        self.odometry = OdometryBuffer(self.odometry.span_s, self.odometry.max_gap_s)
        self.odometry.counters = counters
        self.session += 1
        self._session_first = len(self.keyframes)
        self._count("sessions_started")
        return self.session

    # --- keyframe creation ------------------------------------------------------------------
    def _make(self, fp: Fingerprint) -> Keyframe | None:
        prev = self.keyframes[-1] if len(self.keyframes) > self._session_first else None
        if prev is not None and fp.stamp <= prev.stamp:
            self._count("skip_fingerprint_out_of_order")
            return None
        q = self.odometry.query(fp.stamp)
        if q.status != OK:
            # TOO_NEW cannot happen here: callers only pass covered fingerprints
            self._count("skip_" + (q.status if q.status != TOO_NEW else "no_odometry_yet"))
            return None
        assert q.pose is not None  # an OK query always carries its pose
        if (
            prev is not None
            and self.min_spacing_m > 0.0
            and q.travelled_m - prev.travelled_distance_m < self.min_spacing_m
        ):
            self._count("skip_min_spacing")
            return None
        kf = Keyframe(
            self.first_id + len(self.keyframes),
            fp.stamp,
            q.pose,
            q.travelled_m,
            fp,
            session=self.session,
        )
        self.keyframes.append(kf)
        self._count("keyframes_out")
        return kf
