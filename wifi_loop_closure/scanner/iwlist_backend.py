"""The iwlist back end: `iwlist <iface> scan` (wireless-tools) every period, parsed.

For old drivers and systems without iw. Without root iwlist cannot trigger a scan and prints
the driver's cached results instead (wireless-tools does that by itself). Ages come from
"Last beacon: N ms ago" where the driver gives it (cfg80211 does), else unknown.
"""

from __future__ import annotations

import subprocess

from wifi_loop_closure.scanner.command_backend import CommandScanner, Failure, NextPeriod, Outcome
from wifi_loop_closure.scanner.iwlist_scan import parse_iwlist_scan
from wifi_loop_closure.scanner.params import ScannerParams
from wifi_loop_closure.scanner.result import IWLIST, ScanResult
from wifi_loop_closure.scanner.supervision import tail


class IwlistScanner(CommandScanner):
    source = IWLIST
    name = "iwlist scanner"
    install_hint = "install wireless-tools (iwlist) or set scanner.iwlist_executable"

    def __init__(self, settings: ScannerParams, **kwargs):
        super().__init__(settings, settings.iwlist_executable, **kwargs)

    def command(self) -> list[str]:
        return [self.executable, self.interface, "scan"]

    def parse(self, stdout: bytes, stamp: float, boottime_now: float | None) -> ScanResult:
        return parse_iwlist_scan(stdout, stamp=stamp, max_age_s=self.max_age_s)

    def classify(self, proc: subprocess.CompletedProcess, cmd: list[str]) -> Outcome:
        # iwlist writes its per-interface errors to stderr; its exit code is not reliable
        err = proc.stderr.decode("utf-8", "replace")
        out = proc.stdout.decode("utf-8", "replace")
        if "Scan completed" in out or "No scan results" in out:
            return None
        said = tail(err) or tail(out) or f"exit code {proc.returncode}"
        if "busy" in err or "temporarily unavailable" in err:
            return NextPeriod("busy", f"busy ({said})")
        if "No such device" in err:
            return Failure(
                "no_interface",
                f"interface '{self.interface}' does not exist ({said}); check scanner.interface",
            )
        if "Network is down" in err:
            return Failure(
                "interface_down",
                f"interface '{self.interface}' is down ({said}): 'ip link set {self.interface} up'",
            )
        if "not permitted" in err:
            return Failure(
                "permission", f"'{' '.join(cmd)}' is not permitted ({said}): run as root"
            )
        if "doesn't support scanning" in err:
            return Failure(
                "no_scan_support",
                f"interface '{self.interface}' cannot scan "
                f"({said}); is it a wireless interface? "
                f"(scanner.interface)",
            )
        return Failure("iwlist_failed", f"'{' '.join(cmd)}' failed: {said}")
