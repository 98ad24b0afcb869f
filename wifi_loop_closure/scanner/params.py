"""The scanner node's parameters (`scanner.*`): one typed, frozen section that every back end
is built from (`config.section("scanner")`, or `ScannerParams.from_config(config)`).

Defaults, ranges and descriptions are declared once, here; `check()` adds the rules that span
fields or need more than a range (a known time zone, backoff min <= max).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from wifi_loop_closure.core.params import Section, param
from wifi_loop_closure.scanner.frequency import NUMBERINGS
from wifi_loop_closure.scanner.localtime import check_tz


@dataclass(frozen=True)
class ScannerParams(Section):
    NAME: ClassVar[str] = "scanner"

    backend: str = param(
        "iw",
        "iw: runs 'iw dev <interface> scan' every period_s (managed mode); airodump: "
        "reads airodump-ng's CSV (monitor mode; started by the node or watched); nmcli: "
        "NetworkManager's list (no root; ~0.1 Hz, signal in 0.6 dB steps); iwlist: "
        "'iwlist <interface> scan' (wireless-tools); auto: airodump if an interface is in"
        " monitor mode, else iw as root, else nmcli (the choice is logged).",
        choices=("iw", "airodump", "nmcli", "iwlist", "auto"),
    )
    interface: str = param(
        "wlan0",
        "Wireless interface given to iw or airodump-ng (e.g. wlan0, wlan0mon).",
    )
    frame_id: str = param(
        "wifi",
        "header.frame_id of the published fingerprints.",
    )
    period_s: float = param(
        5.0,
        "iw, nmcli, iwlist: time from the start of one scan to the start of the next (s);"
        " a full scan of 2.4+5 GHz takes 2-4 s, NetworkManager rescans at most every ~10 "
        "s.",
        0.1,
        3600.0,
    )
    scan_timeout_s: float = param(
        30.0,
        "An iw, nmcli or iwlist run taking longer than this is killed and counted as a "
        "failure (s).",
        0.1,
        600.0,
    )
    iw_use_dump: bool = param(
        False,
        "Run 'iw dev <interface> scan dump' (the kernel's cached results; no root needed,"
        " no new scan) instead of triggering a scan.",
    )
    iw_dump_fallback: bool = param(
        True,
        "When triggering a scan is not permitted, fall back to 'scan dump' (logged once).",
    )
    iw_executable: str = param(
        "iw",
        "The iw command (a name on PATH or a path).",
    )
    nmcli_executable: str = param(
        "nmcli",
        "The nmcli command (a name on PATH or a path).",
    )
    iwlist_executable: str = param(
        "iwlist",
        "The iwlist command (a name on PATH or a path).",
    )
    airodump_executable: str = param(
        "airodump-ng",
        "The airodump-ng command (a name on PATH or a path).",
    )
    airodump_csv_path: str = param(
        "",
        "If set, watch this CSV of an airodump-ng started elsewhere ('--output-format csv"
        " --write-interval 1'); a path without .csv is a -w prefix and its newest "
        "<prefix>-NN.csv is read. If empty, the node starts airodump-ng itself.",
    )
    airodump_channels: str = param(
        "",
        "airodump-ng -c: channels to hop, e.g. '1,6,11' (empty: hop over airodump_band).",
    )
    airodump_band: str = param(
        "bg",
        "airodump-ng --band when no channels are given: letters of a (5 GHz), b, g (2.4 "
        "GHz). More channels means each is heard less often: keep fingerprint.max_age_s "
        "above one hop cycle.",
    )
    airodump_write_interval_s: int = param(
        1,
        "airodump-ng --write-interval: CSV rewrite period (s).",
        1,
        3600,
    )
    airodump_extra_args: tuple[str, ...] = param(
        (),
        "Extra arguments passed to airodump-ng before the interface (e.g. ['--background', '1']).",
    )
    airodump_poll_s: float = param(
        0.2,
        "How often the CSV's modification time is checked (s).",
        0.01,
        60.0,
    )
    airodump_stale_after_s: float = param(
        10.0,
        "A warning is logged when the CSV has not changed for this long (s).",
        0.1,
        3600.0,
    )
    set_monitor_mode: bool = param(
        False,
        "Opt-in: before starting airodump-ng, put the interface in monitor mode with 'ip "
        "link set <if> down; iw dev <if> set type monitor; ip link set <if> up' (root). "
        "Otherwise monitor mode is the user's job (e.g. airmon-ng start).",
    )
    ip_executable: str = param(
        "ip",
        "The ip command, for set_monitor_mode.",
    )
    tz: str = param(
        "local",
        "Time zone of airodump-ng's 'Last time seen' (it writes the local time of its "
        "host): 'local', 'UTC', '+02:00' or an IANA name like 'Europe/Madrid'.",
    )
    channel_numbering: str = param(
        "auto",
        "airodump-ng channel -> frequency. auto: 1-14 2.4 GHz, 32-177 5 GHz, 181-233 6 "
        "GHz; 6ghz: every channel number is a 6 GHz one.",
        choices=("auto", "6ghz"),
    )
    backoff_min_s: float = param(
        1.0,
        "First retry delay after a failure (missing tool, no permission, no interface, "
        "dead airodump-ng) (s); doubles per failure.",
        0.001,
        3600.0,
    )
    backoff_max_s: float = param(
        60.0,
        "Longest retry delay (s).",
        0.001,
        86400.0,
    )

    def check(self) -> None:
        """ValueError naming the parameter, for values no single range can rule out."""
        if self.backoff_min_s > self.backoff_max_s:
            raise ValueError(
                f"parameter 'scanner.backoff_min_s' = {self.backoff_min_s} exceeds "
                f"'scanner.backoff_max_s' = {self.backoff_max_s}"
            )
        try:
            check_tz(self.tz)
        except ValueError as exc:
            raise ValueError(f"parameter 'scanner.tz': {exc}") from None
        if self.channel_numbering not in NUMBERINGS:
            raise ValueError(
                f"parameter 'scanner.channel_numbering' must be one of "
                f"{', '.join(NUMBERINGS)}, got {self.channel_numbering!r}"
            )
        if self.airodump_band and set(self.airodump_band) - set("abg"):
            raise ValueError(
                f"parameter 'scanner.airodump_band': airodump-ng band must be "
                f"letters of 'abg', got {self.airodump_band!r}"
            )
