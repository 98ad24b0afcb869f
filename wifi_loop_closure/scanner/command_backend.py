"""A back end that runs a scan command every period and parses its output (iw, nmcli, iwlist).

Subclasses say what to run (`command()`), how to read its output (`parse()`) and what a
failed run means (`classify()`); the running, the timeout, the backoff and the reporting are
here, so the three tools fail, recover and count alike.

Stamp: the wall-clock time at which the process finished (the tool answered just before).
"""

from __future__ import annotations

import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass

from wifi_loop_closure.scanner.params import ScannerParams
from wifi_loop_closure.scanner.result import ScanResult
from wifi_loop_closure.scanner.supervision import (
    Backoff,
    Health,
    LogFn,
    Reporter,
    boottime,
    null_log,
    tail,
)


@dataclass(frozen=True)
class Failure:
    """A failed run: counted as failure_<kind>, logged once per kind, retried with backoff."""

    kind: str
    message: str


class RetryNow:
    """The back end changed how it runs the tool (e.g. a fallback): run again at once."""


class NextPeriod:
    """Not a failure (another program is scanning): count it, try again in one period."""

    def __init__(self, counter: str, message: str):
        self.counter = counter
        self.message = message


Outcome = Failure | RetryNow | NextPeriod | None  # None: the output is a scan


class CommandScanner:
    """Runs `command()` every `period_s`; see the module doc."""

    source = ""
    name = ""  # for the log: "iw scanner"
    install_hint = ""  # "install iw or set scanner.iw_executable"

    def __init__(
        self,
        settings: ScannerParams,
        executable: str,
        *,
        max_age_s: float | None,
        log: LogFn | None = None,
        wall_clock: Callable[[], float] = time.time,
        boottime: Callable[[], float | None] = boottime,
    ):
        self.settings = settings
        self.interface = settings.interface
        self.period_s = settings.period_s
        self.executable = executable
        self.timeout_s = settings.scan_timeout_s
        self.max_age_s = max_age_s
        self.backoff = Backoff(settings.backoff_min_s, settings.backoff_max_s)
        self._report = Reporter(log or null_log, self.name)
        self.stats = self._report.stats
        self._wall_clock = wall_clock
        self._boottime = boottime
        self._due = time.monotonic()
        self._last_duration_s = 0.0

    @property
    def reporter(self) -> Reporter:
        return self._report

    def command(self) -> list[str]:
        raise NotImplementedError

    def parse(self, stdout: bytes, stamp: float, boottime_now: float | None) -> ScanResult:
        raise NotImplementedError

    def classify(self, proc: subprocess.CompletedProcess, cmd: list[str]) -> Outcome:
        """What the finished run means; the default: exit code 0 is a scan."""
        if proc.returncode == 0:
            return None
        said = tail(proc.stderr.decode("utf-8", "replace")) or f"exit code {proc.returncode}"
        return Failure(f"{self.source}_failed", f"'{' '.join(cmd)}' failed: {said}")

    def next_due(self) -> float:
        return self._due

    @property
    def expected_period_s(self) -> float:
        """The time between two scans: the period, or a scan's own duration if longer."""
        return max(self.period_s, self._last_duration_s)

    def health(self) -> Health:
        return self._report.health(self.expected_period_s)

    def close(self) -> None:
        pass  # every run is waited for inside step()

    def _fail(self, failure: Failure) -> None:
        # the backoff counts from the end of the failed attempt
        delay = self.backoff.failure()
        self._due = time.monotonic() + delay
        self._report.failure(failure.kind, failure.message, delay)

    def step(self) -> ScanResult | None:
        started = time.monotonic()
        if started < self._due:
            return None
        cmd = self.command()
        try:
            proc = subprocess.run(
                cmd, stdin=subprocess.DEVNULL, capture_output=True, timeout=self.timeout_s
            )
        except FileNotFoundError:
            self._fail(
                Failure("missing_tool", f"'{self.executable}' not found: {self.install_hint}")
            )
            return None
        except PermissionError:
            self._fail(Failure("not_executable", f"'{self.executable}' is not executable"))
            return None
        except subprocess.TimeoutExpired:
            self._fail(
                Failure(
                    "timeout",
                    f"'{' '.join(cmd)}' took longer than "
                    f"{self.timeout_s:g} s (scanner.scan_timeout_s) and "
                    f"was killed",
                )
            )
            return None
        except OSError as exc:
            self._fail(Failure("os_error", f"cannot run '{' '.join(cmd)}': {exc}"))
            return None
        stamp = self._wall_clock()
        boottime_now = self._boottime()
        self._last_duration_s = time.monotonic() - started
        outcome = self.classify(proc, cmd)
        if isinstance(outcome, Failure):
            self._fail(outcome)
            return None
        if isinstance(outcome, RetryNow):
            self._due = time.monotonic()
            return None
        if isinstance(outcome, NextPeriod):
            self._report.count(outcome.counter)
            self._report.log("debug", f"{self.name}: {outcome.message}; next try in one period")
            self._due = started + self.period_s
            return None
        result = self.parse(proc.stdout, stamp, boottime_now)
        self.backoff.reset()
        self._report.ok()
        self._due = max(started + self.period_s, time.monotonic())
        return result
