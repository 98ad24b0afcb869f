"""The nmcli back end: NetworkManager's AP list, `nmcli -t -f BSSID,SSID,CHAN,FREQ,SIGNAL
dev wifi list ifname <iface> --rescan yes`, every period. No root, no monitor mode.

Rate: NetworkManager scans at most about every 10 s (its list is refreshed about 0.1 Hz,
whatever the period), and SIGNAL is a 0-100 % strength converted back to dBm
(nmcli_scan.quality_to_dbm), 0.6 dB a step; ages are unknown. A slower, coarser source than
iw or airodump-ng: fine for loop closure at walking speed, not for fast motion.

When NetworkManager refuses the rescan (not authorized by polkit, or "not allowed" right
after another scan), the back end falls back once to `--rescan no`, NetworkManager's current
list, and says so.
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
from wifi_loop_closure.scanner.nmcli_scan import FIELDS, parse_nmcli
from wifi_loop_closure.scanner.params import ScannerParams
from wifi_loop_closure.scanner.result import NMCLI, ScanResult
from wifi_loop_closure.scanner.supervision import tail

# NetworkManager's own scan interval is about 10 s at best: a shorter period re-reads a list.
NM_SCAN_PERIOD_S = 10.0


class NmcliScanner(CommandScanner):
    source = NMCLI
    name = "nmcli scanner"
    install_hint = "install NetworkManager (nmcli) or set scanner.nmcli_executable"

    def __init__(self, settings: ScannerParams, **kwargs):
        super().__init__(settings, settings.nmcli_executable, **kwargs)
        self.rescan = "yes"
        if self.period_s < NM_SCAN_PERIOD_S:
            self._report.log(
                "info",
                f"{self.name}: NetworkManager refreshes its scan list "
                f"about every {NM_SCAN_PERIOD_S:g} s (~0.1 Hz); with "
                f"scanner.period_s = {self.period_s:g} s some "
                f"fingerprints repeat the previous list",
            )

    def command(self) -> list[str]:
        cmd = [self.executable, "-t", "-f", ",".join(FIELDS), "dev", "wifi", "list"]
        if self.interface:
            cmd += ["ifname", self.interface]
        return cmd + ["--rescan", self.rescan]

    def parse(self, stdout: bytes, stamp: float, boottime_now: float | None) -> ScanResult:
        return parse_nmcli(stdout, stamp=stamp)

    def classify(self, proc: subprocess.CompletedProcess, cmd: list[str]) -> Outcome:
        if proc.returncode == 0:
            return None
        err = proc.stderr.decode("utf-8", "replace")
        said = tail(err) or f"exit code {proc.returncode}"
        low = err.lower()
        if "not authorized" in low or "not allowed" in low or "permission" in low:
            if self.rescan == "yes" and "immediately" not in low:
                self.rescan = "no"
                self._report.degrade(
                    "no_rescan",
                    f"NetworkManager refused the rescan ({said}); falling back to "
                    f"'{' '.join(self.command())}', its current list (its own scans keep it "
                    f"fresh only every few minutes when connected; allow the rescan in polkit "
                    f"for fresh scans)",
                    "NetworkManager refused the rescan: reading its current list",
                )
                return RetryNow()
            if "immediately" in low:  # "Scanning not allowed immediately following previous"
                return NextPeriod("busy", f"busy ({said})")
            return Failure("permission", f"'{' '.join(cmd)}' is not permitted ({said})")
        if "networkmanager is not running" in low or proc.returncode == 8:
            return Failure(
                "nm_not_running",
                f"NetworkManager is not running ({said}); start it "
                f"or choose another scanner.backend",
            )
        if "not found" in low or "no wi-fi device" in low or proc.returncode == 10:
            return Failure(
                "no_interface",
                f"interface '{self.interface}' is not a Wi-Fi device "
                f"NetworkManager knows ({said}); check "
                f"scanner.interface ('nmcli device' lists them)",
            )
        return Failure("nmcli_failed", f"'{' '.join(cmd)}' failed: {said}")
