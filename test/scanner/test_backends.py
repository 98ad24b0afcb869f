"""make_scanner: scanner.backend and the scanner.* values pick and build a back end."""

import pytest

from wifi_loop_closure.params import Config, ParameterError
from wifi_loop_closure.scanner.airodump_backend import AirodumpScanner
from wifi_loop_closure.scanner.backends import make_scanner
from wifi_loop_closure.scanner.iw_backend import IwScanner


def test_make_scanner_from_config():
    s = make_scanner(
        Config(
            {"scanner.backend": "iw", "scanner.interface": "wlp2s0", "scanner.iw_use_dump": True}
        )
    )
    assert isinstance(s, IwScanner) and s.command() == ["iw", "dev", "wlp2s0", "scan", "dump"]
    a = make_scanner(
        Config(
            {
                "scanner.backend": "airodump",
                "scanner.airodump_band": "a",
                "fingerprint.max_age_s": 4.0,
            }
        )
    )
    assert isinstance(a, AirodumpScanner) and a.max_age_s == 4.0
    assert a.command("/tmp/p")[-3:] == ["--band", "a", "wlan0"]
    with pytest.raises(ParameterError, match="scanner.tz"):
        make_scanner(Config({"scanner.tz": "Atlantis/Capital"}))
    with pytest.raises(ParameterError, match="backoff"):
        make_scanner(Config({"scanner.backoff_min_s": 10.0, "scanner.backoff_max_s": 1.0}))
    with pytest.raises(ParameterError, match="band"):
        make_scanner(Config({"scanner.backend": "airodump", "scanner.airodump_band": "6"}))


def test_make_scanner_nmcli_and_iwlist():
    from wifi_loop_closure.scanner.iwlist_backend import IwlistScanner
    from wifi_loop_closure.scanner.nmcli_backend import NmcliScanner

    n = make_scanner(
        Config(
            {
                "scanner.backend": "nmcli",
                "scanner.interface": "wlp1s0",
                "scanner.nmcli_executable": "/usr/bin/nmcli",
            }
        )
    )
    assert isinstance(n, NmcliScanner) and n.command()[0] == "/usr/bin/nmcli"
    assert n.command()[-4:] == ["ifname", "wlp1s0", "--rescan", "yes"]
    i = make_scanner(Config({"scanner.backend": "iwlist", "scanner.interface": "eth1"}))
    assert isinstance(i, IwlistScanner) and i.command() == ["iwlist", "eth1", "scan"]
