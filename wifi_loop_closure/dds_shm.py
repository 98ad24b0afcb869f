"""Fast DDS shared-memory files left by ROS processes that died.

Fast DDS's shared-memory transport keeps its segments and ports as files in /dev/shm. A
process that is killed (SIGKILL, a crash, a hang guard) cannot remove its own; every later
participant then opens the dead ports, and a port mutex left held by the dead process makes
`rclpy.create_node` spin forever, with no error and no timeout that can interrupt it.

A stock Jazzy install has `fastdds shm clean` for this; the PyPI wheels have no fastdds
CLI, so this module applies Fast DDS's own rule: every segment and port has a lock file
(`<name>_el` or `<name>_sl`) that its live users hold with flock, so one that can be locked
exclusively has no live user, and the object, its lock file and (for a port) its named
mutex can go. Files in use are never touched.
"""

from __future__ import annotations

import fcntl
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

SHM_DIR = Path("/dev/shm")

# Segment names are 16 hex digits, port names the port number (Fast DDS's SharedMem naming).
_LOCK_FILE = re.compile(r"^(fastrtps_(?:[0-9a-z]{16}|port\d{1,5}))_(?:el|sl)$")


@dataclass
class CleanResult:
    removed: list[str] = field(default_factory=list)  # file names
    in_use: int = 0  # segments and ports with a live user

    @property
    def stale_objects(self) -> int:
        return sum(1 for name in self.removed if _LOCK_FILE.match(name))


def has_live_user(lock_file: Path) -> bool:
    try:
        fd = os.open(lock_file, os.O_RDONLY)
    except FileNotFoundError:
        return True  # gone meanwhile: its owner removed it, nothing for us to do
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # also drops the lock if it was taken
    return False


def _remove(path: Path, removed: list[str]) -> None:
    try:
        path.unlink()
    except OSError:  # removed meanwhile, or not ours to remove (a directory)
        return
    removed.append(path.name)


def clean_stale(shm_dir: Path = SHM_DIR) -> CleanResult:
    """Remove the Fast DDS segments and ports in `shm_dir` that no live process holds."""
    result = CleanResult()
    try:
        names = sorted(os.listdir(shm_dir))
    except FileNotFoundError:
        return result
    for name in names:
        match = _LOCK_FILE.match(name)
        if match is None:
            continue
        if has_live_user(shm_dir / name):
            result.in_use += 1
            continue
        base = match.group(1)
        for victim in (base, f"sem.{base}_mutex", name):
            _remove(shm_dir / victim, result.removed)
    return result
