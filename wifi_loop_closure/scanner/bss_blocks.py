"""What the parsers of `iw ... scan` and `iwlist ... scan` share: the output as lines, the
`\\xNN` escapes of network names, and the checks that turn one parsed BSS block into a
reading or a counted skip. Each parser reads its own field syntax into a Block."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from typing import TypeVar

from wifi_loop_closure.core.types import AccessPointReading
from wifi_loop_closure.scanner.bounds import MAX_AGE_S, frequency_ok, rssi_ok, ssid_text
from wifi_loop_closure.scanner.result import ScanResult, dedupe_readings

_ESCAPE = re.compile(r"\\x([0-9A-Fa-f]{2})")


def output_lines(text: str | bytes, result: ScanResult) -> list[str]:
    """The lines of a tool's output. Bytes are decoded as UTF-8 and lone surrogates (a str
    from surrogateescape or worse) become U+FFFD. The tools end every line with \\n, so a
    last line without one was cut (the tool was killed or timed out): it is dropped, and
    counted (`truncated_line`, result incomplete) unless blank."""
    if isinstance(text, bytes):
        text = text.decode("utf-8", "replace")
    else:
        text = text.encode("utf-8", "surrogatepass").decode("utf-8", "replace")
    lines = text.split("\n")
    if not text.endswith("\n"):
        if lines.pop().strip():
            result.count("truncated_line")
            result.complete = False
    return lines


def unescape_ssid(text: str) -> str | None:
    """A name escaped as iw and iwlist print it (non-printable bytes as `\\xNN`, so UTF-8
    names arrive as escaped bytes) -> the name ('' for a hidden network, None if over 32
    bytes)."""
    raw = bytearray()
    pos = 0
    for m in _ESCAPE.finditer(text):
        raw += text[pos : m.start()].encode("utf-8")
        raw.append(int(m.group(1), 16))
        pos = m.end()
    raw += text[pos:].encode("utf-8")
    return ssid_text(bytes(raw))


class Block:
    """One BSS as a parser read it: what both tools print; a parser adds its own fields."""

    def __init__(self, bssid: str):
        self.bssid = bssid.lower()
        self.signal: float | None = None  # dBm
        self.signal_not_dbm = False  # a signal was printed, but not in dBm
        self.ms_ago: int | None = None
        self.ssid: str | None = None
        self.bad_field: str | None = None  # the counter of the first unreadable field


B = TypeVar("B", bound=Block)


def readings(
    blocks: Iterable[B],
    result: ScanResult,
    max_age_s: float | None,
    frequency: Callable[[B], int],
    age: Callable[[B], float],
) -> list[AccessPointReading]:
    """The blocks that pass the checks, as readings (duplicates merged); each other block is
    counted in `result` by its first failed check: an unreadable field, no dBm signal, a
    signal or `frequency(block)` (MHz) out of range, `age(block)` (s, -1 unknown) beyond a
    day or beyond `max_age_s` (`stale`)."""
    out: list[AccessPointReading] = []
    for b in blocks:
        if b.bad_field is not None:
            result.count(b.bad_field)
            continue
        if b.signal is None:
            result.count("signal_not_dbm" if b.signal_not_dbm else "missing_signal")
            continue
        if not rssi_ok(b.signal):
            result.count("signal_out_of_range")
            continue
        freq = frequency(b)
        if not frequency_ok(freq):
            result.count("freq_out_of_range")
            continue
        seen = age(b)
        if seen > MAX_AGE_S:
            result.count("bad_last_seen")
            continue
        if max_age_s is not None and seen > max_age_s:
            result.count("stale")
            continue
        out.append(AccessPointReading(b.bssid, b.signal, b.ssid or "", freq, seen))
    return dedupe_readings(out, result)
