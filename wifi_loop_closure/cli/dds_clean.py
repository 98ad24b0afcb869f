"""`wifi-lc dds-clean`: remove Fast DDS shared-memory files of dead ROS processes.

What `fastdds shm clean` does on a stock install (that CLI is not on PyPI): when nodes hang
at start after a node was killed, run this with no ROS process of yours running.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from wifi_loop_closure.dds_shm import SHM_DIR, clean_stale


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "dds-clean",
        help="remove Fast DDS shared-memory files left by killed ROS processes",
        description="Remove the Fast DDS shared-memory segments and ports that no live process "
        "holds (what `fastdds shm clean` does; a killed node can leave them, and the next "
        "node then hangs at start). Files in use are left alone.",
    )
    p.add_argument("--dir", type=Path, default=SHM_DIR, help=f"shared-memory directory ({SHM_DIR})")
    p.add_argument(
        "--unused-older-than",
        type=float,
        default=10.0,
        metavar="S",
        help="also remove ports and segments without a lock file (no user) not modified for S "
        "seconds (default 10; negative: never)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    older = args.unused_older_than
    result = clean_stale(args.dir, unused_older_than_s=older if older >= 0 else None)
    print(
        f"dds-clean: {result.stale_objects} stale segments/ports removed "
        f"({len(result.removed)} files), {result.in_use} in use"
    )
    return 0
