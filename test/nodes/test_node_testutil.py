"""The test harness itself: what it promises about the processes it starts."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

import pytest
from node_testutil import dies_with_test
from timing import scaled

# the parent prints its child's pid, then waits; the child would sleep far longer than the test
CHILD = "import time; print('ready', flush=True); time.sleep(600)"
PARENT = """
import subprocess, sys, time
child = subprocess.Popen(sys.argv[1:])
print(child.pid, flush=True)
time.sleep(600)
"""


def _alive(pid: int) -> bool:
    """Running, not a zombie: an orphan's zombie waits for init to reap it, and some inits
    (containers, VMs) never do."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
    except FileNotFoundError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(
    shutil.which("setpriv") is None or not os.path.isdir("/proc"),
    reason="needs util-linux setpriv and /proc (Linux)",
)
def test_a_started_process_dies_when_the_test_process_is_killed():
    """A pytest killed from outside must not leave its nodes running on their domain."""
    child_cmd = dies_with_test([sys.executable, "-c", CHILD])
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT, *child_cmd], stdout=subprocess.PIPE, text=True
    )
    assert parent.stdout is not None
    # the pid (from the parent) and "ready" (from the child, so setpriv has armed the signal
    # and exec'd), in either order
    lines = {parent.stdout.readline().strip() for _ in range(2)}
    assert "ready" in lines, lines
    child = int(next(x for x in lines if x != "ready"))
    assert _alive(child)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + scaled(10)
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    try:
        assert not _alive(child), "the child outlived its killed parent"
    finally:
        if _alive(child):
            os.kill(child, signal.SIGKILL)


def test_the_guard_keeps_the_command_and_its_pid():
    """setpriv execs the command: the pid a test signals is the node's own."""
    cmd = [sys.executable, "-c", "import os; print(os.getpid())"]
    proc = subprocess.Popen(dies_with_test(cmd), stdout=subprocess.PIPE, text=True)
    out, _ = proc.communicate(timeout=scaled(20))
    assert int(out) == proc.pid
