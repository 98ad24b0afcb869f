"""`scanner.backend: auto` on faked machines: monitor mode, root, nmcli, nothing."""

import pytest
from scanner_testutil import settings

from wifi_loop_closure.params import Config
from wifi_loop_closure.scanner.airodump_backend import AirodumpScanner
from wifi_loop_closure.scanner.auto import Machine, choose
from wifi_loop_closure.scanner.backends import make_scanner
from wifi_loop_closure.scanner.nmcli_backend import NmcliScanner


class FakeMachine(Machine):
    def __init__(self, tmp_path, interfaces, tools, root):
        net = tmp_path / "net"
        for name, kind in interfaces.items():  # kind: 1 managed (ARPHRD_ETHER), 803 monitor
            (net / name / "wireless").mkdir(parents=True)
            (net / name / "type").write_text(f"{kind}\n")
        (net / "lo").mkdir(parents=True)
        (net / "lo" / "type").write_text("772\n")
        status = tmp_path / "status"
        status.write_text("Name:\tpython\nCapEff:\t0000000000000000\n")
        super().__init__(net, status)
        self.tools = set(tools)
        self.root = root

    def has(self, executable):
        return executable in self.tools

    def may_scan(self):
        return self.root


ALL = {"airodump-ng", "iw", "nmcli", "iwlist"}


@pytest.mark.parametrize(
    "ifaces,tools,root,backend,iface",
    [
        ({"wlan0": 1, "wlan0mon": 803}, ALL, True, "airodump", "wlan0mon"),
        ({"wlan0": 803}, ALL, False, "airodump", "wlan0"),
        ({"wlan0": 803}, ALL - {"airodump-ng"}, True, "iw", "wlan0"),
        ({"wlan0": 1}, ALL, True, "iw", "wlan0"),
        ({"wlan0": 1}, ALL, False, "nmcli", "wlan0"),
        ({"wlp2s0": 1}, ALL, False, "nmcli", "wlp2s0"),  # scanner.interface wlan0 does not exist
        ({"wlan0": 1}, {"iw", "iwlist"}, False, "iw", "wlan0"),
        ({"wlan0": 1}, {"iwlist"}, False, "iwlist", "wlan0"),
        ({}, set(), False, "iw", "wlan0"),
    ],
)
def test_choice(tmp_path, ifaces, tools, root, backend, iface):
    c = choose(settings(backend="auto"), FakeMachine(tmp_path, ifaces, tools, root))
    assert (c.settings.backend, c.settings.interface) == (backend, iface), c.reason
    assert c.reason


def test_make_scanner_logs_the_choice(tmp_path):
    lines = []
    s = make_scanner(
        Config({"scanner.backend": "auto"}),
        log=lambda lv, m: lines.append(m),
        machine=FakeMachine(tmp_path, {"wlan0": 1}, ALL, False),
    )
    assert isinstance(s, NmcliScanner)
    assert any("auto: using nmcli on wlan0" in m and "not root" in m for m in lines)
    s = make_scanner(
        Config({"scanner.backend": "auto"}),
        machine=FakeMachine(tmp_path / "b", {"mon0": 803}, ALL, True),
    )
    assert isinstance(s, AirodumpScanner) and s.interface == "mon0"


def test_the_real_machine_is_read_without_error():
    m = Machine()
    assert isinstance(m.interfaces(), dict) and isinstance(m.may_scan(), bool)
