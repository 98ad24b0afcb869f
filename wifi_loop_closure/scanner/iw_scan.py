"""Parse the text of `iw dev <iface> scan` and `iw dev <iface> scan dump` (iw scan.c).

One block per BSS, as print_bss_handler() writes it; field lines are indented one tab:

    BSS 70:f0:96:d2:e0:62(on wlan0) -- associated      (iw >= 3.x; old: "BSS <mac> (on wlan0)")
        last seen: 710.456s [boottime]                  (newer kernels and iw)
        TSF: 0 usec (0d, 00:00:00)
        freq: 2412                                      (iw >= 5.9 on newer kernels: 2412.0)
        beacon interval: 100 TUs                        (old: "beacon interval: 100")
        capability: ESS Privacy ShortSlotTime (0x0411)  (old: "capability: 0x0411")
        signal: -64.00 dBm                              (or "signal: 60/100": not dBm, skipped)
        last seen: 0 ms ago
        SSID: WIFI_IUTB_IOT

The SSID is print_ssid_escaped(): printable ASCII as is, every other byte as `\\xNN`
(UTF-8 names arrive as escaped bytes), and since iw 3.x also a space at either end
(`\\x20`) and the backslash (`\\x5c`). A hidden network has an empty SSID or NUL bytes.

Age: "N ms ago" is relative to the moment the kernel answered the dump, so it is used as is.
The boottime form is the CLOCK_BOOTTIME of the last frame; its age needs the CLOCK_BOOTTIME
at the dump (`boottime_now`), else it is unknown (-1). The stamp is given by the caller:
the iw back end passes the wall-clock time at which the iw process finished.

Bounds (scanner/bounds.py): a field with too many digits, a signal outside the fingerprint
filter's RSSI range, a frequency outside 2400-7125 MHz or an age beyond a day makes its BSS a
counted skip (`bad_freq`, `freq_out_of_range`, `signal_out_of_range`, `bad_last_seen`, ...).
"""

from __future__ import annotations

import re

from wifi_loop_closure.core.params import default_of
from wifi_loop_closure.scanner.bss_blocks import Block, output_lines, readings, unescape_ssid
from wifi_loop_closure.scanner.result import IW, ScanResult

__all__ = ["parse_iw_scan", "unescape_ssid"]

_BSS = re.compile(
    r"^BSS\s+([0-9A-Fa-f]{2}(?::[0-9A-Fa-f]{2}){5})\s*(?:\(on\s+[^)]*\))?"
    r"\s*(?:--.*)?$"
)
# Digit counts are bounded so that no number reaches int()'s 4300-digit limit or float's range.
_FREQ = re.compile(r"^freq:\s*(\d{1,12}(?:\.\d{1,9})?)\s*$")
_SIGNAL_DBM = re.compile(r"^signal:\s*(-?\d{1,9}(?:\.\d{1,9})?)\s*dBm\s*$")
_SIGNAL_UNSPEC = re.compile(r"^signal:\s*\d{1,9}/100\s*$")
_SEEN_MS = re.compile(r"^last seen:\s*(\d{1,15})\s*ms ago\s*$")
_SEEN_BOOTTIME = re.compile(r"^last seen:\s*(\d{1,15}(?:\.\d{1,9})?)s\s*\[boottime\]\s*$")


class _Block(Block):
    def __init__(self, bssid: str):
        super().__init__(bssid)
        self.freq = 0
        self.boottime_s: float | None = None


def parse_iw_scan(
    text: str | bytes,
    *,
    stamp: float | None = None,
    boottime_now: float | None = None,
    max_age_s: float | None = default_of("fingerprint.max_age_s"),
) -> ScanResult:
    """BSS blocks of iw scan output as a ScanResult (see the module doc).

    `stamp`: epoch s the scan describes (the caller knows it; iw does not print it).
    `boottime_now`: CLOCK_BOOTTIME (s) when the output was produced, for boottime ages.
    """
    result = ScanResult(source=IW, stamp=stamp)
    lines = output_lines(text, result)
    blocks: list[_Block] = []
    current: _Block | None = None
    in_bad_block = False
    for raw in lines:
        line = raw[:-1] if raw.endswith("\r") else raw
        if not line.strip():
            continue
        if line.startswith("BSS"):
            m = _BSS.match(line)
            if m:
                current = _Block(m.group(1))
                blocks.append(current)
                in_bad_block = False
            else:
                result.count("bad_bss_header")
                current = None
                in_bad_block = True
            continue
        if not line.startswith("\t"):
            result.count("garbage_line")
            current = None
            continue
        if current is None:
            if not in_bad_block:
                result.count("garbage_line")
            continue
        if line.startswith("\t\t"):
            continue  # nested detail of an information element
        _read_field(current, line[1:])

    def age(b: _Block) -> float:
        if b.ms_ago is not None:
            return b.ms_ago / 1000.0
        if b.boottime_s is not None and boottime_now is not None:
            return max(boottime_now - b.boottime_s, 0.0)
        return -1.0

    result.readings = readings(blocks, result, max_age_s, lambda b: b.freq, age)
    return result


def _read_field(block: _Block, field: str) -> None:
    if field.startswith("SSID:"):
        if block.ssid is None:  # the first SSID element; later ones belong to other IEs
            value = field[len("SSID:") :]
            ssid = unescape_ssid(value[1:] if value.startswith(" ") else value)
            if ssid is None:
                block.bad_field = "bad_ssid"
            else:
                block.ssid = ssid
        return
    if field.startswith("freq:"):
        m = _FREQ.match(field)
        if m:
            block.freq = int(round(float(m.group(1))))
        else:
            block.bad_field = "bad_freq"
        return
    if field.startswith("signal:"):
        m = _SIGNAL_DBM.match(field)
        if m:
            block.signal = float(m.group(1))
        elif _SIGNAL_UNSPEC.match(field):
            block.signal_not_dbm = True
        else:
            block.bad_field = "bad_signal"
        return
    if field.startswith("last seen:"):
        m = _SEEN_MS.match(field)
        if m:
            block.ms_ago = int(m.group(1))
            return
        m = _SEEN_BOOTTIME.match(field)
        if m:
            block.boottime_s = float(m.group(1))
            return
        block.bad_field = "bad_last_seen"
