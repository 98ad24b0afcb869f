"""WiFine walks (sequential WiFi RSS with a position per scan): one floor's walks chained.

Layout (see ``shared/datasets/README.md``): a folder of ``<prefix>_<F>_<N>.csv[.gz]`` files,
whatever the prefix (``train_4_1.csv.gz``, upstream ``test_5_12.csv``), or a dataset folder
whose ``train/`` subfolder (else its only such subfolder) holds them. Each file is a CSV with
a header row: columns ``0`` ... ``435`` are the RSSI (dBm) of access point number k (the same
index in every file), ``-100`` = not heard; then ``num_visible_APs``, ``timestamp`` (s, from 0
per file), ``x``, ``y`` (m, one frame per floor), ``z``, ``floorID`` (0, 1, 2 = floors 4, 5, 6).

- Keys: there are no BSSIDs, so a reading's key is its AP column number k, written as the
  pseudo-BSSID ``00:00:00:00:HH:LL`` (k in the last two bytes; the SSID says ``AP<k>``).
- Ground truth is the given position per scan, linear in time between scans; its heading is
  the direction of motion, smoothed over the neighbouring scans and held through stops.
- Walks are chained in the order given (default: every walk of the floor, in number order).
  Each file's clock starts at 0, so a walk starts after the previous one ended, with a
  straight bridge between the last position of one and the first of the next, walked at the
  previous walk's mean speed; nothing was recorded there (no ground truth, no scans) and the
  odometry (the shared seeded drift model, `synthetic_odometry`) keeps drifting across it.
- Walks that change floor (several floor digits in the name, e.g. ``test_45_e_2``) are listed
  in `skipped_walks` with the reason and left out, unless ``include_floor_changes``: planar
  SLAM is per floor.
- A row with a non-numeric or out-of-range value, a repeated or decreasing timestamp or
  another floor's floorID is dropped and counted; a file without the timestamp/x/y columns
  or without AP columns, or with no usable row, is a LoaderError naming it.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wifi_loop_closure.core.events import FingerprintEvent
from wifi_loop_closure.core.types import AccessPointReading
from wifi_loop_closure.dataloaders.base import LoaderError, LoaderStats, locates
from wifi_loop_closure.dataloaders.synthetic_odometry import (
    DriftModel,
    SyntheticSession,
    sample_path,
)

NAME_RE = re.compile(
    r"^(?P<prefix>.+)_(?P<floors>\d+)_(?:(?P<tag>[A-Za-z]\w*?)_)?"
    r"(?P<num>\d+)\.csv(?:\.gz)?$"
)
NOT_HEARD_DBM = -100.0
FLOOR_IDS = {4: 0, 5: 1, 6: 2}  # floor -> floorID in the files (floor_layouts/README.md)
REQUIRED = ("timestamp", "x", "y")
HEADING_SMOOTH_SCANS = 1  # heading: the chord over one scan either side
STOP_M = 0.3  # a scan-to-scan step shorter than this is standing still (position jitter ~0.1 m)


def ap_bssid(k: int) -> str:
    return f"00:00:00:00:{(k >> 8) & 0xFF:02x}:{k & 0xFF:02x}"


@dataclass(frozen=True)
class WalkFile:
    path: Path
    prefix: str
    floors: str  # the floor digits of the name: "4", or "45" for a walk from 4 to 5
    number: int

    @property
    def name(self) -> str:
        return self.path.name.split(".")[0]

    @property
    def changes_floor(self) -> bool:
        return len(self.floors) > 1

    @property
    def floor(self) -> int:
        return int(self.floors[0])


@dataclass
class Walk:
    name: str
    t: np.ndarray  # (S,) s, strictly increasing
    xy: np.ndarray  # (S, 2)
    ap: np.ndarray  # (A,) AP column numbers
    rssi: np.ndarray  # (S, A), NaN where not heard


def walk_files(folder: Path) -> list[WalkFile]:
    out = {}
    for p in sorted(folder.iterdir()):
        m = NAME_RE.match(p.name)
        if m and p.is_file():
            wf = WalkFile(p, m["prefix"], m["floors"], int(m["num"]))
            if wf.name not in out or p.suffix == ".csv":  # a .csv beats its .csv.gz
                out[wf.name] = wf
    return list(out.values())


def walks_dir(root: str | Path) -> Path:
    """The folder holding the walk files: `root`, its train/, or its only such subfolder."""
    root = Path(root)
    if not root.is_dir():
        raise LoaderError(f"WiFine folder not found: {root}")
    if walk_files(root):
        return root
    if (root / "train").is_dir() and walk_files(root / "train"):
        return root / "train"
    subs = [d for d in sorted(root.iterdir()) if d.is_dir() and walk_files(d)]
    if len(subs) == 1:
        return subs[0]
    if subs:
        raise LoaderError(
            f"{root} has several WiFine folders ({', '.join(d.name for d in subs)}); "
            f"give one of them"
        )
    raise LoaderError(
        f"{root} is not a WiFine folder: expected <prefix>_<floor>_<N>.csv[.gz]"
        f" files, or a train/ folder of them"
    )


def is_wifine(path: Path) -> bool:
    return locates(walks_dir, path)


def available_walks(root: str | Path) -> dict[int, list[int]]:
    """{floor: [walk numbers]} of the single-floor walks."""
    out: dict[int, list[int]] = {}
    for wf in walk_files(walks_dir(root)):
        if not wf.changes_floor:
            out.setdefault(wf.floor, []).append(wf.number)
    return {f: sorted(set(n)) for f, n in sorted(out.items())}


def _read_text(path: Path) -> str:
    try:
        raw = gzip.open(path, "rb").read() if path.name.endswith(".gz") else path.read_bytes()
    except (OSError, EOFError) as exc:
        raise LoaderError(f"cannot read WiFine file {path}: {exc}") from None
    return raw.decode("utf-8", errors="replace")


def read_walk(path: Path, stats: LoaderStats, floor: int | None = None) -> Walk:
    """Parse one file; rows it cannot use are dropped and counted."""
    rows = list(csv.reader(io.StringIO(_read_text(path))))
    if not rows or not any(c.strip() for c in rows[0]):
        raise LoaderError(f"WiFine file {path} is empty (no header row)")
    header = [c.strip() for c in rows[0]]
    col = {h: i for i, h in enumerate(header)}
    missing = [c for c in REQUIRED if c not in col]
    ap_cols = [(int(h), i) for i, h in enumerate(header) if h.isdigit()]
    if missing or not ap_cols:
        what = (
            ", ".join(missing)
            + (" and " if missing and not ap_cols else "")
            + ("" if ap_cols else "AP columns 0, 1, ...")
        )
        raise LoaderError(f"WiFine file {path}: missing column(s) {what}")
    ap = np.array([k for k, _ in ap_cols], dtype=np.int64)
    ap_idx = [i for _, i in ap_cols]
    want = [col[c] for c in REQUIRED]
    fid_col = col.get("floorID")
    expect_fid = FLOOR_IDS.get(floor) if floor is not None else None
    ts, xys, rss = [], [], []
    width = len(header)
    for r in rows[1:]:
        if not r or not any(c.strip() for c in r):
            continue
        try:
            if len(r) != width:
                raise ValueError
            t, x, y = (float(r[i]) for i in want)
            v = np.array([r[i] for i in ap_idx], dtype=float)
            if not (
                math.isfinite(t)
                and math.isfinite(x)
                and math.isfinite(y)
                and np.isfinite(v).all()
                and (v <= 0).all()
                and (v >= -200).all()
            ):
                raise ValueError
            if (
                fid_col is not None
                and expect_fid is not None
                and int(float(r[fid_col])) != expect_fid
            ):
                stats.skip("row_on_other_floor")
                continue
        except (ValueError, IndexError, OverflowError):
            stats.skip("malformed_row")
            continue
        if ts and t <= ts[-1]:
            stats.skip("non_increasing_timestamp")
            continue
        ts.append(t)
        xys.append((x, y))
        rss.append(v)
    if not ts:
        raise LoaderError(f"WiFine file {path} has no usable row")
    rssi = np.array(rss, dtype=float)
    rssi[rssi <= NOT_HEARD_DBM] = np.nan
    return Walk(path.name.split(".")[0], np.array(ts), np.array(xys, dtype=float), ap, rssi)


class WifineLoader(SyntheticSession[tuple[float, Walk, int]]):
    """One floor of WiFine, its walks chained, as base.py events (seconds)."""

    def __init__(
        self,
        root: str | Path,
        floor: int | str = 4,
        trajectories: Sequence[int] | None = None,
        *,
        include_floor_changes: bool = False,
        drift: DriftModel = DriftModel(),
        seed: int = 0,
    ):
        self.stats = LoaderStats()
        self.drift = drift
        self.seed = seed
        folder = walks_dir(root)
        try:
            self.floor = int(floor)
        except ValueError:
            raise LoaderError(f"WiFine --floor expects a floor number, got {floor!r}") from None
        files = walk_files(folder)
        single = {wf.number: wf for wf in files if not wf.changes_floor and wf.floor == self.floor}
        changing = [wf for wf in files if wf.changes_floor and str(self.floor) in wf.floors]
        floors = sorted({wf.floor for wf in files if not wf.changes_floor})
        if not single and not (include_floor_changes and changing):
            raise LoaderError(
                f"no walks of floor {self.floor} in {folder}; floors: "
                f"{', '.join(map(str, floors)) or 'none'}"
            )
        numbers = list(trajectories) if trajectories is not None else sorted(single)
        missing = [n for n in numbers if n not in single]
        if missing:
            raise LoaderError(
                f"floor {self.floor}: walk(s) {', '.join(map(str, missing))} not "
                f"in {folder}; available: {_ranges(sorted(single))}"
            )
        chosen = [single[n] for n in numbers]
        self.skipped_walks: list[dict] = []
        for wf in sorted(changing, key=lambda w: w.name):
            if include_floor_changes:
                chosen.append(wf)
            else:
                self.skipped_walks.append(
                    {
                        "walk": wf.name,
                        "reason": f"changes floor ({' -> '.join(wf.floors)}); "
                        "planar SLAM is per floor (include_floor_changes to load it)",
                    }
                )
        if self.skipped_walks:
            self.stats.skip("walk_changes_floor", len(self.skipped_walks))
        self.trajectories = numbers
        self.walks = [
            read_walk(wf.path, self.stats, None if wf.changes_floor else self.floor)
            for wf in chosen
        ]
        label = "all" if trajectories is None else _ranges(numbers).replace(",", "_")
        self.name = f"wifine_F{self.floor}_{label}"
        self._build()

    def _build(self) -> None:
        t_wp, xy_wp, intervals, offsets = [], [], [], []
        end = None
        for k, w in enumerate(self.walks):
            if end is None:
                shift = -float(w.t[0])
            else:
                prev = self.walks[k - 1]
                gap_m = float(np.hypot(*(w.xy[0] - prev.xy[-1])))
                dur = float(prev.t[-1] - prev.t[0])
                length = float(np.hypot(*np.diff(prev.xy, axis=0).T).sum())
                speed = length / dur if dur > 0 and length > 0 else 1.0
                shift = end + max(1.0, gap_m / speed) - float(w.t[0])
            offsets.append(shift)
            t_wp.append(w.t + shift)
            xy_wp.append(w.xy)
            intervals.append((float(w.t[0] + shift), float(w.t[-1] + shift)))
            end = float(w.t[-1] + shift)
        self._offsets = offsets
        self._t0 = 0.0
        self._path = sample_path(
            np.concatenate(t_wp),
            np.concatenate(xy_wp),
            intervals,
            self.drift,
            self.seed,
            smooth_segments=HEADING_SMOOTH_SCANS,
            min_motion_m=STOP_M,
        )
        self._scans: list[tuple[float, Walk, int]] = []
        for w, shift in zip(self.walks, offsets):
            heard = np.isfinite(w.rssi).any(axis=1)
            if (~heard).any():
                self.stats.skip("scan_without_access_points", int((~heard).sum()))
            self._scans += [(float(w.t[i] + shift), w, i) for i in np.flatnonzero(heard)]
        self.scans_kept = len(self._scans)
        self.readings_kept = int(sum(np.isfinite(w.rssi[i]).sum() for _, w, i in self._scans))

    @staticmethod
    def _fingerprint(scan: tuple[float, Walk, int]) -> FingerprintEvent:
        stamp, w, i = scan
        row = w.rssi[i]
        heard = np.flatnonzero(np.isfinite(row))
        return FingerprintEvent(
            stamp,
            tuple(
                AccessPointReading(
                    bssid=ap_bssid(int(w.ap[j])),
                    rssi_dbm=float(row[j]),
                    ssid=f"AP{int(w.ap[j])}",
                    age_s=0.0,
                )
                for j in heard.tolist()
            ),
            source=w.name,
        )

    @staticmethod
    def _scan_stamp(scan: tuple[float, Walk, int]) -> float:
        return scan[0]

    def summary(self) -> dict:
        return {
            "floor": self.floor,
            "walks": [w.name for w in self.walks],
            "skipped_walks": self.skipped_walks,
            **self._session_summary(),
        }


def _ranges(numbers: Sequence[int]) -> str:
    """[1, 2, 3, 5] -> "1-3,5"."""
    out, run = [], []
    for n in numbers:
        if run and n == run[-1] + 1:
            run.append(n)
            continue
        if run:
            out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [n]
    if run:
        out.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(out)
