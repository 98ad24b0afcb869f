"""Which back end `scanner.backend` names, built from the scanner's parameters (ScannerParams)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from wifi_loop_closure.scanner.airodump_backend import AirodumpScanner
from wifi_loop_closure.scanner.auto import Machine, choose
from wifi_loop_closure.scanner.iw_backend import IwScanner
from wifi_loop_closure.scanner.iwlist_backend import IwlistScanner
from wifi_loop_closure.scanner.nmcli_backend import NmcliScanner
from wifi_loop_closure.scanner.params import ScannerParams
from wifi_loop_closure.scanner.supervision import LogFn, ScanSource

BACKENDS = {
    "iw": IwScanner,
    "airodump": AirodumpScanner,
    "nmcli": NmcliScanner,
    "iwlist": IwlistScanner,
}


def make_scanner(
    config: Mapping[str, Any], log: LogFn | None = None, machine: Machine | None = None
) -> ScanSource:
    """The back end `config` (wifi_loop_closure.params.Config) selects, built from its
    scanner.* values;
    for `auto`, the one `machine` (default: this one) supports, with the choice logged."""
    from wifi_loop_closure.core.params import ParameterError

    settings = ScannerParams.from_config(config)
    try:
        settings.check()
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    if settings.backend == "auto":
        choice = choose(settings, machine)
        settings = choice.settings
        if log is not None:
            log(
                "info",
                f"scanner.backend auto: using {settings.backend} on "
                f"{settings.interface}: {choice.reason}",
            )
    cls = BACKENDS[settings.backend]
    return cls(settings, max_age_s=config["fingerprint.max_age_s"], log=log)
