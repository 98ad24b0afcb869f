"""The airodump-ng back end: reads its CSV each time it is rewritten (one it starts, or one
it watches).

Stamp: the CSV's modification time (when airodump-ng wrote that snapshot); per-AP ages are
that time minus "Last time seen" (local time of the airodump-ng host, converted with `tz`).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from wifi_loop_closure.scanner.airodump_csv import NO_AP_SECTION, parse_airodump_csv
from wifi_loop_closure.scanner.params import ScannerParams
from wifi_loop_closure.scanner.result import AIRODUMP, ScanResult
from wifi_loop_closure.scanner.supervision import (
    Backoff,
    Health,
    LogFn,
    Reporter,
    newest,
    null_log,
    tail,
)

# A CSV caught in the middle of a rewrite is read again this soon. Only once it has stayed the
# same, still incomplete, for a whole write interval (the writer stopped mid-file) is what is
# complete taken: so a slow writer or a slow machine delays the scan, never cuts it short.
REREAD_DELAY_S = 0.05
# airodump-ng's output log is cut when it grows past this (its screen output can be large).
_MAX_TOOL_LOG_BYTES = 1 << 20


class AirodumpScanner:
    """Reads airodump-ng's CSV each time it is rewritten: one it starts, or one it watches."""

    source = AIRODUMP

    def __init__(
        self, settings: ScannerParams, *, max_age_s: float | None, log: LogFn | None = None
    ):
        settings.check()
        self.settings = settings
        self.interface = settings.interface
        self.csv_path = settings.airodump_csv_path
        self.watch = bool(self.csv_path)
        self.executable = settings.airodump_executable
        self.poll_s = settings.airodump_poll_s
        self.stale_after_s = settings.airodump_stale_after_s
        self.max_age_s = max_age_s
        self.backoff = Backoff(settings.backoff_min_s, settings.backoff_max_s)
        name = "airodump-ng watcher" if self.watch else "airodump-ng scanner"
        self._report = Reporter(log or null_log, name)
        self.stats = self._report.stats
        self._due = time.monotonic()
        self._proc: subprocess.Popen | None = None
        self._workdir: Path | None = None
        self._tool_log: Path | None = None
        self._started_at = 0.0
        self._starts = 0
        self._last_key: tuple[str, int, int] | None = None
        self._last_change = time.monotonic()
        self._partial: tuple[tuple[str, int, int], float] | None = None  # (key, first seen)

    # - process --------------------------------------------------------------------------
    def command(self, prefix: str) -> list[str]:
        cmd = [
            self.executable,
            *self.settings.airodump_extra_args,
            "--write",
            prefix,
            "--output-format",
            "csv",
            "--write-interval",
            str(self.settings.airodump_write_interval_s),
        ]
        if self.settings.airodump_channels:
            cmd += ["--channel", self.settings.airodump_channels]
        elif self.settings.airodump_band:
            cmd += ["--band", self.settings.airodump_band]
        return cmd + [self.interface]

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None and self._proc.poll() is None else None

    def _fail(self, kind: str, message: str) -> None:
        delay = self.backoff.failure()
        self._due = time.monotonic() + delay
        self._report.failure(kind, message, delay)

    def _monitor_mode(self) -> bool:
        steps = [
            [self.settings.ip_executable, "link", "set", self.interface, "down"],
            [self.settings.iw_executable, "dev", self.interface, "set", "type", "monitor"],
            [self.settings.ip_executable, "link", "set", self.interface, "up"],
        ]
        for cmd in steps:
            try:
                proc = subprocess.run(
                    cmd, stdin=subprocess.DEVNULL, capture_output=True, timeout=10.0
                )
            except (OSError, subprocess.TimeoutExpired) as exc:
                self._fail("monitor_mode", f"cannot set monitor mode: '{' '.join(cmd)}': {exc}")
                return False
            if proc.returncode != 0:
                said = tail(proc.stderr.decode("utf-8", "replace")) or f"exit {proc.returncode}"
                self._fail("monitor_mode", f"cannot set monitor mode: '{' '.join(cmd)}': {said}")
                return False
        return True

    def _start(self) -> bool:
        if self.settings.set_monitor_mode and not self._monitor_mode():
            return False
        self._cleanup_workdir()
        self._workdir = Path(tempfile.mkdtemp(prefix="wifi_lc_airodump_"))
        self._tool_log = self._workdir / "airodump-ng.log"
        prefix = str(self._workdir / "scan")
        cmd = self.command(prefix)
        try:
            with open(self._tool_log, "ab") as out:
                self._proc = subprocess.Popen(
                    cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT
                )
        except FileNotFoundError:
            self._fail(
                "missing_tool",
                f"'{self.executable}' not found: install aircrack-ng "
                f"or set scanner.airodump_executable",
            )
            return False
        except PermissionError:
            self._fail("not_executable", f"'{self.executable}' is not executable")
            return False
        except OSError as exc:
            self._fail("os_error", f"cannot run '{' '.join(cmd)}': {exc}")
            return False
        self._started_at = time.monotonic()
        self._last_change = self._started_at
        self._starts += 1
        if self._starts > 1:
            self._report.count("restarts")  # whatever ended the previous one
        self._report.log(
            "info", f"{self._report.name}: started '{' '.join(cmd)}' (pid {self._proc.pid})"
        )
        return True

    def _tool_output(self) -> str:
        if self._tool_log is None or not self._tool_log.exists():
            return ""
        with open(self._tool_log, "rb") as f:
            f.seek(max(0, self._tool_log.stat().st_size - 4096))
            return f.read().decode("utf-8", "replace")

    def _check_process(self) -> bool:
        """True when a live airodump-ng is running; otherwise (re)start it or back off."""
        if self._proc is None:
            return self._start()
        code = self._proc.poll()
        if code is None:
            if (
                self._tool_log is not None
                and self._tool_log.exists()
                and self._tool_log.stat().st_size > _MAX_TOOL_LOG_BYTES
            ):
                os.truncate(self._tool_log, 0)  # it writes with O_APPEND, so this is safe
            return True
        said = tail(self._tool_output()) or "no output"
        self._proc = None
        low = said.lower()
        if "root" in low or "permission" in low or "not permitted" in low:
            kind, hint = "permission", "airodump-ng needs root"
        elif "no such device" in low or "failed initializing" in low:
            kind, hint = (
                "no_interface",
                (
                    f"is '{self.interface}' present and in monitor mode? "
                    f"(scanner.interface, scanner.set_monitor_mode)"
                ),
            )
        else:
            kind, hint = "died", "restarting it"
        self._fail(kind, f"airodump-ng exited with code {code} ({said}); {hint}")
        return False

    # - CSV ------------------------------------------------------------------------------
    def _csv_file(self) -> Path | None:
        if self.watch:
            p = Path(self.csv_path)
            if p.suffix == ".csv":
                return p
            return newest(p.parent.glob(p.name + "-*.csv"))
        if self._workdir is None:
            return None
        return newest(self._workdir.glob("scan-*.csv"))

    def next_due(self) -> float:
        return self._due

    @property
    def expected_period_s(self) -> float:
        """airodump-ng rewrites its CSV every write interval."""
        return float(self.settings.airodump_write_interval_s)

    def health(self) -> Health:
        return self._report.health(self.expected_period_s)

    def step(self) -> ScanResult | None:
        now = time.monotonic()
        if now < self._due:
            return None
        if not self.watch and not self._check_process():
            return None
        self._due = now + self.poll_s
        path = self._csv_file()
        try:
            st = path.stat() if path is not None else None
        except OSError:
            st = None
        if st is None:
            self._check_stale(now, f"no CSV yet at {path or self._csv_hint()}")
            return None
        key = (str(path), st.st_mtime_ns, st.st_size)
        if key == self._last_key:
            self._check_stale(now, f"{path} has not changed for {now - self._last_change:.0f} s")
            return None
        try:
            data = path.read_bytes()
        except OSError as exc:
            self._check_stale(now, f"cannot read {path}: {exc}")
            return None
        result = parse_airodump_csv(
            data,
            max_age_s=self.max_age_s,
            write_time=st.st_mtime_ns / 1e9,
            tz=self.settings.tz,
            channel_numbering=self.settings.channel_numbering,
        )
        if not result.complete:
            if self._partial is None or self._partial[0] != key:
                self._partial = (key, now)  # caught mid-rewrite: read it again in a moment
            if now - self._partial[1] < self.expected_period_s:
                self._due = now + min(REREAD_DELAY_S, self.poll_s)
                return None
            self._report.count("partial_csv")  # unchanged for a write interval: take it
        self._partial = None
        self._last_key = key
        self._last_change = now
        if NO_AP_SECTION in result.warnings:
            self._report.count("empty_csv")
            return None  # no AP section yet (airodump-ng just created the file)
        for w in result.warnings:
            self._report.warn_once(w, f"{path}: {w}")
        self.backoff.reset()
        self._report.ok()
        return result

    def _csv_hint(self) -> str:
        if self.watch:
            return self.csv_path
        return str(self._workdir / "scan-NN.csv") if self._workdir else "(not started)"

    def _check_stale(self, now: float, message: str) -> None:
        if now - self._last_change > self.stale_after_s:
            hint = (
                "is airodump-ng running and writing it (--output-format csv)?"
                if self.watch
                else "is the interface in monitor mode?"
            )
            self._report.warn_once(f"stale:{message.split(' ')[0]}", f"{message}; {hint}")

    # - shutdown ----------------------------------------------------------------------------
    def close(self) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=3.0)
        self._cleanup_workdir()

    def _cleanup_workdir(self) -> None:
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None
            self._tool_log = None
