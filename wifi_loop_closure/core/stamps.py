"""One bad stamp must not become the new "now": outliers quarantined, real jumps confirmed.

Every input sample (odometry, fingerprint, ground truth) passes a `StampGuard` before it
reaches the reorder buffer (offline) or the Keyframer (live). Its reference is the newest
stamp accepted on any stream of the run, so each stream is judged against the others too (a
scanner quiet for minutes is not a jump while odometry keeps the reference moving).

- Within `max_jump_s` of the reference (either way): accepted.
- Further: quarantined, not used, counted per stream and direction (`odometry_stamp_ahead`,
  `fingerprint_stamp_behind`, ...), and the caller logs it once per cause ("odometry stamp
  +1e+06 s ahead of the stream: ignored (1)").
- If `confirmations` quarantined samples in a row agree with each other (within
  `max_jump_s`), the stream really jumped (a new bag, a clock reset, a replay that looped):
  the guard says so, the caller starts a new session, and the quarantined samples are
  released to it (not lost, and no longer counted as ignored). An accepted sample in
  between restarts the count (an old stream still alive beside stray samples is no jump) but
  keeps what is quarantined, the newest `QUARANTINE_LIMIT`: under load a topic's last samples
  of the old session arrive after the first ones of the new, and a confirmation that
  follows still releases those first ones (a looped replay lost its first scan). After a
  jump, samples that still belong to the session that ended (a topic that lagged behind the
  jump) are dropped and counted (`fingerprint_stamp_previous_session`): they can neither join
  the new session nor be taken for a jump back.
- A stream that lags behind the others but moves on smoothly by itself is no jump: a busy
  node takes one topic's callbacks late (a 10x replay on a loaded machine puts its odometry
  tens of seconds of stamps behind its fingerprints), so a sample behind the reference but
  within `max_jump_s` of its own stream's newest accepted stamp is accepted (the reference
  stays where it is). A slow machine then only delays; a real jump back moves each stream
  away from its own past too, and is judged as above.
- Live, a node passes its clock: a sample far from the reference but within `max_jump_s` of
  the clock needs no confirmation (the stream came back to the node's time, e.g. a robot
  live again after a replay), and one far from both is an outlier as above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Generic, Self, TypeVar

from .params import KeyframeParams

T = TypeVar("T")

# Counted when a confirmed jump starts a session: an event of the stream, not a skipped input.
NEW_SESSION = "stamp_jumps_new_session"

# Quarantined samples kept for a jump that may still be confirmed; older ones stay ignored.
QUARANTINE_LIMIT = 256


@dataclass
class Admitted(Generic[T]):
    """What the caller does with one offered sample: start a new session first if asked,
    then process `items` (the sample itself, or the confirmed quarantine in arrival order)."""

    items: list[T] = field(default_factory=list)
    new_session: bool = False
    outlier: str | None = None  # the counter a quarantined sample went to
    offset_s: float = 0.0  # its stamp minus the reference (for the log line)


class StampGuard(Generic[T]):
    def __init__(
        self,
        max_jump_s: float = KeyframeParams.max_stamp_jump_s,
        confirmations: int = KeyframeParams.stamp_jump_confirmations,
    ):
        if not (max_jump_s > 0 and math.isfinite(max_jump_s)):
            raise ValueError(f"max_jump_s must be > 0, got {max_jump_s}")
        if confirmations < 1:
            raise ValueError(f"confirmations must be >= 1, got {confirmations}")
        self.max_jump_s = float(max_jump_s)
        self.confirmations = int(confirmations)
        self.reference: float | None = None
        self._newest: dict[str, float] = {}  # per stream, its newest accepted stamp
        self._previous: float | None = None  # the reference when the last session ended
        self._quarantine: list[tuple[str, str, float, T]] = []  # (stream, counter, stamp, item)
        self._in_a_row = 0  # quarantined since the last accepted sample: the jump's evidence
        self.counters: dict[str, int] = {}
        self.sessions_started = 0

    @classmethod
    def from_params(cls, params: KeyframeParams) -> Self:
        return cls(params.max_stamp_jump_s, params.stamp_jump_confirmations)

    def _count(self, key: str, n: int) -> None:
        v = self.counters.get(key, 0) + n
        if v:
            self.counters[key] = v
        else:
            self.counters.pop(key, None)

    def offer(self, stream: str, stamp: float, item: T, clock: float | None = None) -> Admitted[T]:
        """Judge one sample of `stream` stamped `stamp` (s); `clock`: the node's time, live."""
        if not math.isfinite(stamp):  # not ours to judge: the consumers count non-finite
            return Admitted([item])
        if self.reference is None:
            self.reference = stamp
            self._newest[stream] = stamp
            return Admitted([item])
        offset = stamp - self.reference
        own = self._newest.get(stream)
        if abs(offset) <= self.max_jump_s or (
            offset < 0 and own is not None and stamp >= own - self.max_jump_s
        ):
            self.reference = max(self.reference, stamp)
            self._newest[stream] = max(own, stamp) if own is not None else stamp
            self._in_a_row = 0  # the old stream is alive: no jump yet
            return Admitted([item])
        if clock is not None and math.isfinite(clock) and abs(stamp - clock) <= self.max_jump_s:
            return self._new_session(stamp, [item])
        if self._previous is not None and abs(stamp - self._previous) <= self.max_jump_s:
            # In flight from the session that just ended (another topic lagged behind the
            # jump): too late for it, and no evidence of a jump back either.
            counter = f"{stream}_stamp_previous_session"
            self._count(counter, 1)
            return Admitted([], outlier=counter, offset_s=offset)
        counter = f"{stream}_stamp_{'ahead' if offset > 0 else 'behind'}"
        if self._quarantine and abs(stamp - self._quarantine[-1][2]) > self.max_jump_s:
            self._quarantine.clear()  # not the same new timeline as the ones before
            self._in_a_row = 0
        self._quarantine.append((stream, counter, stamp, item))
        del self._quarantine[:-QUARANTINE_LIMIT]
        self._in_a_row += 1
        self._count(counter, 1)
        if self._in_a_row >= self.confirmations:
            for _, c, _, _ in self._quarantine:
                self._count(c, -1)
            items = [q[3] for q in self._quarantine]
            newest = max(q[2] for q in self._quarantine)
            self._quarantine.clear()
            out = self._new_session(newest, items)
            out.offset_s = offset
            return out
        return Admitted([], outlier=counter, offset_s=offset)

    def _new_session(self, reference: float, items: list[T]) -> Admitted[T]:
        self._previous = self.reference
        self.reference = reference
        self._newest.clear()  # the streams' own pasts belong to the session that ended
        self._quarantine.clear()
        self._in_a_row = 0
        self.sessions_started += 1
        self._count(NEW_SESSION, 1)
        return Admitted(items, new_session=True)

    @staticmethod
    def describe(stream: str, offset_s: float, count: int) -> str:
        """The one log line for a quarantined sample."""
        way = "ahead of" if offset_s > 0 else "behind"
        return (
            f"{stream} stamp {offset_s:+.3g} s {way} the stream: ignored ({count}); a "
            f"jump that persists starts a new session"
        )
