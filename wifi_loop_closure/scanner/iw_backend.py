"""The iw back end: `iw dev <iface> scan` (or `scan dump`) every period, parsed.

Stamp: the wall-clock time at which the iw process finished (the kernel answered the dump
just before); per-AP ages come from "last seen: N ms ago", else from the boottime form
against CLOCK_BOOTTIME read at the same moment.
"""

from __future__ import annotations

import subprocess

from wifi_loop_closure.scanner.command_backend import (
    CommandScanner,
    Failure,
    NextPeriod,
    Outcome,
    RetryNow,
)
from wifi_loop_closure.scanner.iw_scan import parse_iw_scan
from wifi_loop_closure.scanner.params import ScannerParams
from wifi_loop_closure.scanner.result import IW, ScanResult
from wifi_loop_closure.scanner.supervision import tail


class IwScanner(CommandScanner):
    """`iw dev <iface> scan` (or `scan dump`) every `period_s`, parsed into ScanResults."""

    source = IW
    name = "iw scanner"
    install_hint = "install iw or set scanner.iw_executable"

    def __init__(self, settings: ScannerParams, **kwargs):
        super().__init__(settings, settings.iw_executable, **kwargs)
        self.use_dump = settings.iw_use_dump  # turns True on the dump fallback

    def command(self) -> list[str]:
        cmd = [self.executable, "dev", self.interface, "scan"]
        return cmd + ["dump"] if self.use_dump else cmd

    def parse(self, stdout: bytes, stamp: float, boottime_now: float | None) -> ScanResult:
        return parse_iw_scan(
            stdout, stamp=stamp, boottime_now=boottime_now, max_age_s=self.max_age_s
        )

    def classify(self, proc: subprocess.CompletedProcess, cmd: list[str]) -> Outcome:
        if proc.returncode == 0:
            return None
        err = proc.stderr.decode("utf-8", "replace")
        said = tail(err) or f"exit code {proc.returncode}"
        if "Operation not permitted" in err or "(-1)" in err:
            if not self.use_dump and self.settings.iw_dump_fallback:
                self.use_dump = True
                self._report.degrade(
                    "dump_fallback",
                    f"triggering a scan is not permitted ({said}); falling back to "
                    f"'{' '.join(self.command())}', which returns the kernel's cached results "
                    f"(run as root or give iw CAP_NET_ADMIN for fresh scans)",
                    "not permitted to trigger scans (needs root or CAP_NET_ADMIN): reading "
                    "the kernel's cached results (scan dump)",
                )
                return RetryNow()
            return Failure(
                "permission",
                f"'{' '.join(cmd)}' is not permitted ({said}): run as "
                f"root / with CAP_NET_ADMIN, or set scanner.iw_use_dump",
            )
        if "No such device" in err or "(-19)" in err:
            return Failure(
                "no_interface",
                f"interface '{self.interface}' does not exist "
                f"({said}); check scanner.interface ('iw dev' lists "
                f"them)",
            )
        if "Network is down" in err or "(-100)" in err:
            return Failure(
                "interface_down",
                f"interface '{self.interface}' is down ({said}): 'ip link set {self.interface} up'",
            )
        if "Device or resource busy" in err or "(-16)" in err:
            # Another scan (NetworkManager, wpa_supplicant) is running: try again next period.
            return NextPeriod("busy", f"busy ({said})")
        return Failure("iw_failed", f"'{' '.join(cmd)}' failed: {said}")
