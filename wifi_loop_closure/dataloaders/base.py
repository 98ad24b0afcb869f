"""The interface every data source implements for the offline pipeline.

A loader yields events (core/events.py) in non-decreasing stamp order. The pipeline feeds
them to the same core objects the ROS nodes use, so offline results equal live results on
the same data.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from wifi_loop_closure.core.events import Event


class LoaderError(ValueError):
    """A data source that cannot be opened or read (missing folder, wrong layout); the CLI
    reports the message as one line."""


class DataLoader(Protocol):
    """What the pipeline needs of a source."""

    name: str  # short label for tables and output names

    def __iter__(self) -> Iterator[Event]: ...

    def __len__(self) -> int:
        """Number of events (for progress bars); an estimate is fine."""
        ...


@dataclass
class LoaderStats:
    """Counts of what a loader skipped, reported in summary.json; never silent."""

    skipped: dict[str, int] = field(default_factory=dict)

    def skip(self, reason: str, n: int = 1) -> None:
        self.skipped[reason] = self.skipped.get(reason, 0) + n


def locates(find_dir: Callable[[Path], Path], path: Path) -> bool:
    """Whether `find_dir` (a loader's folder finder, LoaderError when it finds none) accepts
    `path`."""
    try:
        find_dir(path)
    except LoaderError:
        return False
    return True
