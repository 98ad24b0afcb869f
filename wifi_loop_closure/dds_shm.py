"""Fast DDS shared-memory files left by ROS processes that died.

Fast DDS's shared-memory transport keeps its segments and ports as files in /dev/shm. A
process that is killed (SIGKILL, a crash, a hang guard) cannot remove its own. Fast DDS reopens
a dead port after a health check, but a segment whose creator died while initialising it makes
every later opener (boost's open of a managed segment) spin forever in `rclpy.create_node`,
with no error and no timeout that can interrupt it.

A stock Jazzy install has `fastdds shm clean` for this; the PyPI wheels have no fastdds
CLI, so this module applies Fast DDS's own rule: every segment and port has a lock file
(`<name>_el` or `<name>_sl`) that its live users hold with flock, so one that can be locked
exclusively has no live user, and the object, its lock file and (for a port) its named
mutex can go. A port or segment with no lock file at all has no user either (its last user
removed the lock file when it closed): with `unused_older_than_s`, those not modified for that
long go too. That is where half-initialised segments are, which `fastdds shm clean` leaves;
the age keeps safe a participant opening one right now (its lock file not yet created, for
microseconds). Files in use are never touched.
"""

from __future__ import annotations

import fcntl
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

SHM_DIR = Path("/dev/shm")

# Segment names are 16 hex digits, port names the port number (Fast DDS's SharedMem naming).
_OBJECT = r"fastrtps_(?:[0-9a-z]{16}|port\d{1,5})"
_LOCK_FILE = re.compile(rf"^({_OBJECT})_(?:el|sl)$")
_UNLOCKED = re.compile(rf"^(?:sem\.)?({_OBJECT})(?:_mutex)?$")


@dataclass
class CleanResult:
    removed: list[str] = field(default_factory=list)  # file names
    in_use: int = 0  # segments and ports with a live user

    unused: int = 0  # segments and ports without a lock file, removed for their age

    @property
    def stale_objects(self) -> int:
        return self.unused + sum(1 for name in self.removed if _LOCK_FILE.match(name))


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


def clean_stale(shm_dir: Path = SHM_DIR, unused_older_than_s: float | None = None) -> CleanResult:
    """Remove the Fast DDS segments and ports in `shm_dir` that no live process holds; with
    `unused_older_than_s`, also those without a lock file not modified for that long (s)."""
    result = CleanResult()
    try:
        names = sorted(os.listdir(shm_dir))
    except FileNotFoundError:
        return result
    if unused_older_than_s is not None:
        _clean_unused(shm_dir, names, unused_older_than_s, result)
        names = sorted(set(names) - set(result.removed))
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


def _clean_unused(
    shm_dir: Path, names: list[str], older_than_s: float, result: CleanResult
) -> None:
    present = set(names)
    objects = {m.group(1) for n in names if (m := _UNLOCKED.match(n))}
    now = time.time()
    for base in sorted(objects):
        if f"{base}_el" in present or f"{base}_sl" in present:
            continue  # judged by its lock
        files = [n for n in (base, f"sem.{base}_mutex") if n in present]
        try:
            newest = max((shm_dir / n).stat().st_mtime for n in files)
        except (OSError, ValueError):
            continue
        if now - newest < older_than_s:
            continue
        before = len(result.removed)
        for n in files:
            _remove(shm_dir / n, result.removed)
        result.unused += len(result.removed) > before
