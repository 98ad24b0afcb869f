"""A fake iw / airodump-ng for runner tests (see fixtures/fake_tool.py)."""

import json
import sys
import time
from pathlib import Path

from timing import scaled

FIX = Path(__file__).resolve().parent / "fixtures"
FAKE = FIX / "fake_tool.py"


class FakeTool:
    """An executable in tmp_path that runs fixtures/fake_tool.py with a JSON plan."""

    def __init__(self, tmp_path: Path, monkeypatch, plan: list[dict], name: str = "fake-tool"):
        self.plan_path = tmp_path / f"{name}.plan.json"
        self.plan_path.write_text(json.dumps(plan))
        self.exe = tmp_path / name
        # the interpreter itself, not a PATH shim, keeps each run fast
        self.exe.write_text(
            f"#!{sys.executable} -S\nimport runpy, sys\n"
            f"sys.argv[0] = {str(FAKE)!r}\n"
            f"runpy.run_path({str(FAKE)!r}, run_name='__main__')\n"
        )
        self.exe.chmod(0o755)
        monkeypatch.setenv("FAKE_TOOL_PLAN", str(self.plan_path))

    @property
    def calls(self) -> list[list[str]]:
        log = self.plan_path.with_name(self.plan_path.name + ".log")
        if not log.exists():
            return []
        return [json.loads(line) for line in log.read_text().splitlines()]


class LogCapture:
    def __init__(self):
        self.lines: list[tuple[str, str]] = []

    def __call__(self, level: str, message: str) -> None:
        self.lines.append((level, message))

    def at(self, level: str) -> list[str]:
        return [m for lv, m in self.lines if lv == level]


def settings(**overrides):
    """The default scanner parameters with some fields changed (no range check: tests go fast)."""
    from dataclasses import replace

    from wifi_loop_closure.params import Config
    from wifi_loop_closure.scanner.params import ScannerParams

    return replace(ScannerParams.from_config(Config()), **overrides)


def step_until(scanner, predicate, timeout_s=10.0):
    """Step like run_scanner does until predicate(results) holds; returns the results.

    `timeout_s` is only an upper bound (scaled by WLC_TIMEOUT_SCALE): the wait ends with the
    event, so a slow machine makes it longer, never red."""
    results = []
    deadline = time.monotonic() + scaled(timeout_s)
    while time.monotonic() < deadline:
        r = scanner.step()
        if r is not None:
            results.append(r)
        if predicate(results):
            return results
        time.sleep(max(0.0, min(scanner.next_due() - time.monotonic(), 0.02)))
    raise AssertionError(f"timed out; got {len(results)} result(s), stats {scanner.stats}")
