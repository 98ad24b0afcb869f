"""`scanner.backend: auto`: pick the back end that works on this machine, and say why.

In order: airodump-ng if an interface is in monitor mode (scanner.interface if it is, else
the first one) and airodump-ng is installed; else iw if we may trigger scans (root, or
CAP_NET_ADMIN); else nmcli if NetworkManager's nmcli is installed; else iw anyway (its scan
dump needs no root); else iwlist; if nothing is installed, iw, which then reports the
missing tool like any back end does.

A machine is read through `Machine` (sysfs, PATH, capabilities), so tests can fake one.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, replace
from pathlib import Path

from wifi_loop_closure.scanner.params import ScannerParams

# /sys/class/net/<if>/type of a monitor-mode interface: ARPHRD_IEEE80211_RADIOTAP.
ARPHRD_IEEE80211_RADIOTAP = 803
CAP_NET_ADMIN = 12


class Machine:
    """What `auto` looks at; the default reads the real machine."""

    def __init__(
        self,
        sys_class_net: Path = Path("/sys/class/net"),
        proc_status: Path = Path("/proc/self/status"),
    ):
        self._net = sys_class_net
        self._status = proc_status

    def interfaces(self) -> dict[str, bool]:
        """Wireless interfaces -> in monitor mode."""
        out: dict[str, bool] = {}
        try:
            entries = sorted(self._net.iterdir())
        except OSError:
            return out
        for d in entries:
            if not ((d / "wireless").exists() or (d / "phy80211").exists()):
                continue
            try:
                kind = int((d / "type").read_text().strip())
            except (OSError, ValueError):
                kind = -1
            out[d.name] = kind == ARPHRD_IEEE80211_RADIOTAP
        return out

    def has(self, executable: str) -> bool:
        return shutil.which(executable) is not None

    def may_scan(self) -> bool:
        """Root, or CAP_NET_ADMIN in the effective set: what triggering a scan needs."""
        if hasattr(os, "geteuid") and os.geteuid() == 0:
            return True
        try:
            for line in self._status.read_text().splitlines():
                if line.startswith("CapEff:"):
                    return bool(int(line.split()[1], 16) >> CAP_NET_ADMIN & 1)
        except (OSError, ValueError, IndexError):
            pass
        return False


@dataclass(frozen=True)
class Choice:
    settings: ScannerParams  # backend (and maybe interface) filled in
    reason: str


def choose(settings: ScannerParams, machine: Machine | None = None) -> Choice:
    """The back end (and interface) `auto` stands for on `machine`, with the reason."""
    m = machine or Machine()
    ifaces = m.interfaces()
    monitor = [name for name, mon in ifaces.items() if mon]
    managed = [name for name, mon in ifaces.items() if not mon]
    iface = settings.interface
    if monitor and m.has(settings.airodump_executable):
        use = iface if iface in monitor else monitor[0]
        return Choice(
            replace(settings, backend="airodump", interface=use),
            f"'{use}' is in monitor mode and {settings.airodump_executable} is installed",
        )
    why_not = (
        "no interface is in monitor mode"
        if not monitor
        else f"{settings.airodump_executable} is not installed"
    )
    # iw and nmcli scan with a managed interface: keep the configured one if it is one
    if iface not in managed and managed:
        moved = (
            f"; scanner.interface '{iface}' is not a managed wireless interface, using "
            f"'{managed[0]}'"
        )
        iface = managed[0]
    else:
        moved = ""
    if m.has(settings.iw_executable) and m.may_scan():
        return Choice(
            replace(settings, backend="iw", interface=iface),
            f"{why_not}; running as root / with CAP_NET_ADMIN and iw is installed" + moved,
        )
    no_root = "not root (no CAP_NET_ADMIN)" if m.has(settings.iw_executable) else "iw is missing"
    if m.has(settings.nmcli_executable):
        return Choice(
            replace(settings, backend="nmcli", interface=iface),
            f"{why_not}; {no_root}; nmcli is installed (NetworkManager: ~0.1 Hz, "
            f"signal in 0.6 dB steps)" + moved,
        )
    if m.has(settings.iw_executable):
        return Choice(
            replace(settings, backend="iw", interface=iface),
            f"{why_not}; {no_root}; no nmcli: iw, whose scan dump (cached results) "
            f"needs no root" + moved,
        )
    if m.has(settings.iwlist_executable):
        return Choice(
            replace(settings, backend="iwlist", interface=iface),
            f"{why_not}; neither iw nor nmcli is installed; iwlist is" + moved,
        )
    return Choice(
        replace(settings, backend="iw", interface=iface),
        f"{why_not}; none of iw, nmcli, iwlist is installed: trying iw, which will "
        f"report it" + moved,
    )
