"""Parse `iwlist <iface> scan` (wireless-tools iwlist.c, print_scanning_info/_token).

One block per interface, then one cell per BSS, each field on its own line:

    wlan0     Scan completed :
              Cell 01 - Address: 00:1C:10:41:57:FF
                        Channel:6
                        Frequency:2.437 GHz (Channel 6)
                        Quality=70/70  Signal level=-35 dBm
                        Encryption key:on
                        ESSID:"linksys"
                        Extra: Last beacon: 40ms ago       (cfg80211 drivers)
                        IE: ...
    lo        Interface doesn't support scanning.         (stderr; no wireless extensions)
    eth1      No scan results

Signal: "Signal level=-35 dBm" or "Signal level:-81 dBm"; a driver without dBm prints
"Signal level=57/100", which is skipped and counted (`signal_not_dbm`). Frequency: "%g GHz"
(or MHz); without it the channel gives it. ESSID: iw_essid_escape(): non-ASCII and control
bytes as \\xNN, so UTF-8 names arrive as escaped bytes; a hidden network is `ESSID:""`, a run
of \\x00 or `ESSID:off/any/hidden`.

Age: "Last beacon: N ms ago" when the driver gives it (cfg80211 does), relative to the
moment the list was read; else -1 (unknown). The stamp is given by the caller (the back end
passes the time iwlist finished). An interface line that says it cannot scan, or failed, is
kept as a warning (`iwlist scan` without an interface names every interface, lo too).
"""

from __future__ import annotations

import re

from wifi_loop_closure.core.params import default_of
from wifi_loop_closure.scanner.bss_blocks import Block, output_lines, readings, unescape_ssid
from wifi_loop_closure.scanner.frequency import channel_to_frequency_mhz
from wifi_loop_closure.scanner.result import IWLIST, ScanResult

# iwlist escapes an ESSID as iw escapes an SSID (iw_essid_escape: \xNN)
unescape_essid = unescape_ssid

_IFACE = re.compile(
    r"^(\S{1,16})\s+(Scan completed :|No scan results|Interface doesn't support "
    r"scanning.*|Failed to read scan data.*)$"
)
_CELL = re.compile(r"^Cell \d{1,4} - Address: ([0-9A-Fa-f]{2}(?::[0-9A-Fa-f]{2}){5})$")
_FREQ = re.compile(r"^Frequency[:=](\d{1,6}(?:\.\d{1,9})?) ?([GMk]Hz)(?: \(Channel \d{1,4}\))?$")
_CHANNEL = re.compile(r"^Channel[:=](\d{1,4})$")
_SIGNAL_DBM = re.compile(r"Signal level[:=](-?\d{1,9}(?:\.\d{1,9})?) ?dBm")
_SIGNAL_OTHER = re.compile(r"Signal level[:=]")
_ESSID = re.compile(r'^ESSID:"(.*)"(?: \[\d{1,4}\])?$')
_LAST_BEACON = re.compile(r"^Extra: ?Last beacon: ?(\d{1,15}) ?ms ago$")
_SCALE = {"GHz": 1000.0, "MHz": 1.0, "kHz": 0.001}


class _Cell(Block):
    def __init__(self, bssid: str):
        super().__init__(bssid)
        self.freq: int | None = None
        self.channel: int | None = None


def parse_iwlist_scan(
    text: str | bytes,
    *,
    stamp: float | None = None,
    max_age_s: float | None = default_of("fingerprint.max_age_s"),
) -> ScanResult:
    """The cells of iwlist scan output as a ScanResult (see the module doc)."""
    result = ScanResult(source=IWLIST, stamp=stamp)
    lines = output_lines(text, result)

    cells: list[_Cell] = []
    current: _Cell | None = None
    for raw in lines:
        line = raw.rstrip("\r")
        if not line.strip():
            continue
        if not line[0].isspace():
            m = _IFACE.match(line.rstrip())
            current = None
            if m is None:
                result.count("garbage_line")
            elif not m.group(2).startswith(("Scan completed", "No scan results")):
                result.warnings.append(f"{m.group(1)}: {m.group(2)}")
            continue
        field = line.strip()
        m = _CELL.match(field)
        if m:
            current = _Cell(m.group(1))
            cells.append(current)
            continue
        if current is None:
            result.count("garbage_line")
            continue
        _read_field(current, field)

    def frequency(c: _Cell) -> int:
        if c.freq is not None:
            return c.freq
        return channel_to_frequency_mhz(c.channel) if c.channel is not None else 0

    def age(c: _Cell) -> float:
        return c.ms_ago / 1000.0 if c.ms_ago is not None else -1.0

    result.readings = readings(cells, result, max_age_s, frequency, age)
    return result


def _read_field(cell: _Cell, field: str) -> None:
    if field.startswith("Frequency"):
        m = _FREQ.match(field)
        if m:
            cell.freq = int(round(float(m.group(1)) * _SCALE[m.group(2)]))
        else:
            cell.bad_field = "bad_freq"
    elif field.startswith("Channel"):
        m = _CHANNEL.match(field)
        if m:
            cell.channel = int(m.group(1))
        else:
            cell.bad_field = "bad_channel"
    elif "Signal level" in field:
        m = _SIGNAL_DBM.search(field)
        if m:
            cell.signal = float(m.group(1))
        elif _SIGNAL_OTHER.search(field):
            cell.signal_not_dbm = True
    elif field.startswith("ESSID:"):
        if cell.ssid is not None:
            return
        if field == "ESSID:off/any/hidden" or field == "ESSID:off/any":
            cell.ssid = ""
            return
        m = _ESSID.match(field)
        name = unescape_ssid(m.group(1)) if m else None
        if name is None:
            cell.bad_field = "bad_ssid"
        else:
            cell.ssid = name
    elif field.startswith("Extra:") and "Last beacon" in field:
        m = _LAST_BEACON.match(field)
        if m:
            cell.ms_ago = int(m.group(1))
        else:
            cell.bad_field = "bad_last_seen"
