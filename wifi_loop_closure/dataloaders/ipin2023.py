"""IPIN 2023 Track 3 smartphone logs: one trial's repetitions chained into one session.

Layout (see ``shared/datasets/README.md``):
``<root>/logs/IPIN2023_T3_<kind>TrialNN_repetitionMM.txt[.gz]`` (the ``logs`` folder itself
is accepted too), ``;``-separated lines, ``%`` header lines:
``WIFI;AppTimestamp(s);SensorTimeStamp(s);SSID;BSSID;Frequency(MHz);RSS(dBm)`` and
``POSI;Timestamp(s);Counter;Latitude(deg);Longitude(deg);floorID;BuildingID``; any other
sensor line (ACCE, GYRO, ...) is counted and ignored.

- One scan = the WIFI lines sharing an AppTimestamp; a BSSID twice in one scan keeps the
  strongest (counted). A reading's ``age_s`` is how much older its SensorTimeStamp is than
  the newest of its scan (the sensor clock has another origin than the app clock).
- Ground truth is the POSI landmarks, interpolated linearly in time, in metres east/north of
  the session's first landmark (equirectangular projection; routes span < 100 m). It
  exists from the first to the last landmark of each repetition; scans outside are dropped
  (counted).
- Repetitions are chained in the order given (default 01-04): each log's clock starts near 0,
  so each is shifted to start where the previous one ends. Between two repetitions the path
  is a straight bridge from the last landmark to the next repetition's first (nothing was
  recorded there, so no ground truth and no scans); odometry, made from the ground truth by
  the shared seeded drift model (`synthetic_odometry`), keeps drifting across it.
Malformed lines are counted in `LoaderStats`, never raised; a log without two landmarks is
a LoaderError naming it.
"""

from __future__ import annotations

import gzip
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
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

EARTH_RADIUS_M = 6371008.8  # mean Earth radius (IUGG)
LOG_RE = re.compile(r"^IPIN2023_T3_\w*?Trial(\d+)_repetition(\d+)\.txt(\.gz)?$")
DEFAULT_REPETITIONS = (1, 2, 3, 4)
_SENSOR_TAGS = {
    "ACCE",
    "GYRO",
    "MAGN",
    "PRES",
    "LIGH",
    "PROX",
    "HUMI",
    "TEMP",
    "AHRS",
    "GNSS",
    "BLUE",
    "BLE4",
    "SOUN",
    "RFID",
    "IMUX",
    "IMUL",
    "IMUI",
}


@dataclass
class Repetition:
    """One log: its landmarks and its WiFi readings (one row per WIFI line kept)."""

    name: str
    landmarks: np.ndarray  # (L, 3): t_s, lat_deg, lon_deg, sorted by time, L >= 2
    floors: list[int]
    wifi_t: np.ndarray  # app stamp (s) per reading
    wifi_sensor_t: np.ndarray
    wifi_bssid: list[str]
    wifi_ssid: list[str]
    wifi_freq: np.ndarray
    wifi_rssi: np.ndarray
    last_stamp: float  # the log's last stamp of any kind

    @property
    def start(self) -> float:
        return float(self.landmarks[0, 0])

    @property
    def end(self) -> float:
        return float(self.landmarks[-1, 0])


def _open_text(path: Path) -> str:
    try:
        if path.name.endswith(".gz"):
            with gzip.open(path, "rb") as fh:
                raw = fh.read()
        else:
            raw = path.read_bytes()
    except (OSError, EOFError) as exc:
        raise LoaderError(f"cannot read IPIN log {path}: {exc}") from None
    return raw.decode("utf-8", errors="replace")


def _fields(line: str) -> list[str]:
    p = line.split(";")
    if p and p[-1].strip() == "":  # the app's header shows a trailing ';'
        p = p[:-1]
    return p


def read_repetition(path: Path, stats: LoaderStats) -> Repetition:
    """Parse one log; LoaderError if it has fewer than two usable landmarks."""
    wifi: list[tuple[float, float, str, str, int, float]] = []
    landmarks: list[tuple[float, float, float]] = []
    floors: list[int] = []
    last = -math.inf
    for line in _open_text(path).splitlines():
        line = line.strip()
        if not line or line[0] == "%":
            continue
        p = _fields(line)
        tag = p[0]
        try:
            if tag == "WIFI":
                if len(p) != 7 or not p[4].strip():
                    raise ValueError
                row = (float(p[1]), float(p[2]), p[4].strip().lower(), p[3], int(p[5]), float(p[6]))
                if not (math.isfinite(row[0]) and math.isfinite(row[1]) and math.isfinite(row[5])):
                    raise ValueError
                wifi.append(row)
                last = max(last, row[0])
            elif tag == "POSI":
                if len(p) != 7:
                    raise ValueError
                lm = (float(p[1]), float(p[3]), float(p[4]))
                if not (
                    all(math.isfinite(v) for v in lm) and abs(lm[1]) <= 90 and abs(lm[2]) <= 180
                ):
                    raise ValueError
                landmarks.append(lm)
                floors.append(int(float(p[5])))
                last = max(last, lm[0])
            elif tag in _SENSOR_TAGS:
                stats.skip("other_line_type")
                try:
                    last = max(last, float(p[1]))
                except (ValueError, IndexError):
                    pass
            else:
                raise ValueError
        except (ValueError, IndexError, OverflowError):
            stats.skip("malformed_line")
    if len(landmarks) < 2:
        raise LoaderError(
            f"IPIN log {path} has {len(landmarks)} usable POSI landmark(s); "
            f"ground truth needs two or more"
        )
    lm = np.array(landmarks, dtype=float)
    order = np.argsort(lm[:, 0], kind="stable")
    lm = lm[order]
    same = np.diff(lm[:, 0]) == 0
    if same.any():
        stats.skip("duplicate_landmark_stamp", int(same.sum()))
        lm = lm[np.r_[~same, True]]  # keep the last of equal stamps
        if len(lm) < 2:
            raise LoaderError(f"IPIN log {path}: all landmarks share one stamp")
    wifi.sort(key=lambda r: r[0])
    cols = list(zip(*wifi)) or [()] * 6
    return Repetition(
        name=path.name.split(".")[0],
        landmarks=lm,
        floors=sorted(set(floors)),
        wifi_t=np.array(cols[0], dtype=float),
        wifi_sensor_t=np.array(cols[1], dtype=float),
        wifi_bssid=list(cols[2]),
        wifi_ssid=list(cols[3]),
        wifi_freq=np.array(cols[4], dtype=np.int64),
        wifi_rssi=np.array(cols[5], dtype=float),
        last_stamp=float(last),
    )


def logs_dir(root: str | Path) -> Path:
    """The folder holding the logs: `root/logs` or `root` itself."""
    root = Path(root)
    if not root.is_dir():
        raise LoaderError(f"IPIN 2023 dataset folder not found: {root}")
    for d in (root / "logs", root):
        if d.is_dir() and any(LOG_RE.match(p.name) for p in d.iterdir()):
            return d
    raise LoaderError(
        f"{root} is not an IPIN 2023 Track 3 folder: expected "
        f"logs/IPIN2023_T3_*TrialNN_repetitionMM.txt[.gz]"
    )


def is_ipin2023(path: Path) -> bool:
    return locates(logs_dir, path)


def available_logs(root: str | Path) -> dict[int, dict[int, Path]]:
    """{trial: {repetition: path}}; a .txt beats a .txt.gz of the same log."""
    out: dict[int, dict[int, Path]] = {}
    for p in sorted(logs_dir(root).iterdir(), key=lambda p: (p.name.endswith(".gz"), p.name)):
        m = LOG_RE.match(p.name)
        if m:
            out.setdefault(int(m.group(1)), {}).setdefault(int(m.group(2)), p)
    return out


def trials(root: str | Path) -> list[int]:
    return sorted(available_logs(root))


def to_local_metres(lat: np.ndarray, lon: np.ndarray, lat0: float, lon0: float) -> np.ndarray:
    """(N, 2) east, north metres about (lat0, lon0), equirectangular."""
    x = np.radians(np.asarray(lon) - lon0) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
    y = np.radians(np.asarray(lat) - lat0) * EARTH_RADIUS_M
    return np.column_stack([x, y])


@dataclass
class _Scan:
    stamp: float  # chained session time (s)
    source: str
    rep: Repetition
    rows: np.ndarray
    ages: np.ndarray = field(repr=False)


class Ipin2023Loader(SyntheticSession[_Scan]):
    """One trial of IPIN 2023 Track 3, its repetitions chained, as base.py events (seconds)."""

    def __init__(
        self,
        root: str | Path,
        trial: int | str = 2,
        repetitions: Sequence[int] | None = None,
        *,
        drift: DriftModel = DriftModel(),
        seed: int = 0,
    ):
        self.stats = LoaderStats()
        self.drift = drift
        self.seed = seed
        logs = available_logs(root)
        try:
            trial = int(trial)
        except ValueError:
            raise LoaderError(f"--trial expects a number, got {trial!r}") from None
        if trial not in logs:
            raise LoaderError(
                f"trial {trial:02d} not in {logs_dir(root)}; available: "
                f"{', '.join(f'{t:02d}' for t in sorted(logs))}"
            )
        self.trial = trial
        reps = (
            list(repetitions)
            if repetitions is not None
            else [r for r in DEFAULT_REPETITIONS if r in logs[trial]] or sorted(logs[trial])
        )
        missing = [r for r in reps if r not in logs[trial]]
        if missing or not reps:
            raise LoaderError(
                f"trial {trial:02d}: repetition(s) "
                f"{', '.join(f'{r:02d}' for r in missing) or '(none)'} not found; "
                f"available: {', '.join(f'{r:02d}' for r in sorted(logs[trial]))}"
            )
        self.repetitions = reps
        self.reps = [read_repetition(logs[trial][r], self.stats) for r in reps]
        self.name = f"ipin2023_t{trial:02d}_r" + "".join(f"{r:02d}" for r in reps)
        self._build()

    def _build(self) -> None:
        # Chain the clocks: each log starts where the previous one ended.
        offsets, t_wp, lat, lon, intervals = [], [], [], [], []
        shift = 0.0
        for k, rep in enumerate(self.reps):
            if k:
                shift = (
                    offsets[-1]
                    + self.reps[k - 1].last_stamp
                    + 1.0
                    - min(rep.wifi_t.min(initial=rep.start), rep.start)
                )
            offsets.append(shift)
            t_wp.append(rep.landmarks[:, 0] + shift)
            lat.append(rep.landmarks[:, 1])
            lon.append(rep.landmarks[:, 2])
            intervals.append((rep.start + shift, rep.end + shift))
        t_abs = np.concatenate(t_wp)
        first = self.reps[0].landmarks[0]
        xy = to_local_metres(np.concatenate(lat), np.concatenate(lon), first[1], first[2])
        self._t0 = float(t_abs[0])
        self._offsets = offsets
        self._path = sample_path(
            t_abs - self._t0,
            xy,
            [(a - self._t0, b - self._t0) for a, b in intervals],
            self.drift,
            self.seed,
        )
        self._select_scans()

    def _select_scans(self) -> None:
        self._scans: list[_Scan] = []
        outside = dup = readings = 0
        for rep, shift in zip(self.reps, self._offsets):
            t = rep.wifi_t
            if not len(t):
                continue
            inside = (t >= rep.start) & (t <= rep.end)
            outside += len(np.unique(t[~inside]))
            idx = np.flatnonzero(inside)
            bssid = np.asarray(rep.wifi_bssid, dtype=object)[idx].astype(str)
            order = np.lexsort((-rep.wifi_rssi[idx], bssid, t[idx]))
            idx, bssid = idx[order], bssid[order]
            first = np.r_[True, (t[idx][1:] != t[idx][:-1]) | (bssid[1:] != bssid[:-1])]
            dup += int((~first).sum())
            idx = idx[first]
            stamps, starts = np.unique(t[idx], return_index=True)
            for stamp, rows in zip(stamps, np.split(idx, starts[1:])):
                sensor = rep.wifi_sensor_t[rows]
                self._scans.append(
                    _Scan(
                        float(stamp + shift),
                        rep.name,
                        rep,
                        rows,
                        np.maximum(0.0, sensor.max() - sensor),
                    )
                )
                readings += len(rows)
        for reason, n in (("scan_outside_landmarks", outside), ("duplicate_bssid_in_scan", dup)):
            if n:
                self.stats.skip(reason, n)
        self._scans.sort(key=lambda s: s.stamp)
        self.scans_kept = len(self._scans)
        self.readings_kept = readings

    @staticmethod
    def _fingerprint(s: _Scan) -> FingerprintEvent:
        rep = s.rep
        return FingerprintEvent(
            s.stamp,
            tuple(
                AccessPointReading(
                    bssid=rep.wifi_bssid[i],
                    rssi_dbm=float(rep.wifi_rssi[i]),
                    ssid=rep.wifi_ssid[i],
                    frequency_mhz=int(rep.wifi_freq[i]),
                    age_s=float(a),
                )
                for i, a in zip(s.rows.tolist(), s.ages.tolist())
            ),
            source=s.source,
        )

    @staticmethod
    def _scan_stamp(s: _Scan) -> float:
        return s.stamp

    def summary(self) -> dict:
        """Counts for reports and summary.json."""
        return {
            "trial": self.trial,
            "repetitions": list(self.repetitions),
            "floors": sorted({f for r in self.reps for f in r.floors}),
            "landmarks": int(sum(len(r.landmarks) for r in self.reps)),
            **self._session_summary(),
        }
