"""Shared workload of the benchmarks: a dense-AP simulated floor and long keyframe streams on it.

Realistic visibility (issue 7: 30-250 APs per scan) needs more APs than the simulator's
default office (~17-38 per scan): `dense_config` puts enterprise APs every 6 m of corridor,
40 room APs, 40 office routers and 60 neighbours (~480 BSSIDs, ~65-175 heard per scan).

Maps of 100k keyframes (~28 h at one scan per second) are too slow to simulate directly
(~45 s per simulated hour), so `LapStream` repeats one simulated session as laps over the
same floor: each lap after the first draws fresh scans (per-reading noise, misses) from the
simulator's mean RSSI at the same reading positions, the same model `sim.radio` applies, and
continues the odometry (the drift of all previous laps carries over as a rigid offset, and
the robot drives from the end back to the start between laps). This is long-term operation
in one building: every place is revisited once per lap, the hard case for candidate search
(postings per AP grow with the number of laps).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import platform
import resource
import signal
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.types import Keyframe, Pose2
from wifi_loop_closure.sim.config import SimConfig
from wifi_loop_closure.sim.simulate import SimRun, simulate

BENCH = Path(__file__).resolve().parent
RESULTS = BENCH / "results"
CACHE = RESULTS / "cache"

DENSE_APS = dict(corridor_ap_spacing_m=6.0, room_aps=40, office_routers=40, outside_aps=60)
LAP_GAP_S = 60.0  # time between laps (the drive back to the start, not scanned)


def dense_config(duration_s: float, seed: int = 0) -> SimConfig:
    return SimConfig(seed=seed, duration_s=float(duration_s), **DENSE_APS)


def load_run(cfg: SimConfig, cache: bool = True) -> SimRun:
    """simulate(cfg), cached in bench/results/cache (a dense hour takes ~45 s to simulate)."""
    key = hashlib.sha1(json.dumps(cfg.to_dict(), sort_keys=True, default=str).encode())
    path = CACHE / f"sim_{key.hexdigest()[:16]}.pkl"
    if cache and path.exists():
        try:
            with path.open("rb") as f:
                run = pickle.load(f)
            if isinstance(run, SimRun) and run.config == cfg:
                return run
        except Exception:  # noqa: BLE001 - stale or partial cache: simulate again
            pass
    run = simulate(cfg)
    if cache:
        CACHE.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        with tmp.open("wb") as f:
            pickle.dump(run, f, protocol=pickle.HIGHEST_PROTOCOL)
        tmp.replace(path)
    return run


# --- SE(2) on arrays ------------------------------------------------------------------------
def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a o b for (..., 3) arrays (broadcasting)."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    yaw = np.arctan2(np.sin(a[..., 2] + b[..., 2]), np.cos(a[..., 2] + b[..., 2]))
    return np.stack([x, y, yaw], axis=-1)


def _inverse(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [-c * a[..., 0] - s * a[..., 1], s * a[..., 0] - c * a[..., 1], -a[..., 2]], axis=-1
    )


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose of b in the frame of a, (x, y, yaw) arrays."""
    return _compose(_inverse(np.asarray(a, float)), np.asarray(b, float))


def _interp_poses(t_query: np.ndarray, t: np.ndarray, poses: np.ndarray) -> np.ndarray:
    yaw = np.unwrap(poses[:, 2])
    out = np.stack(
        [
            np.interp(t_query, t, poses[:, 0]),
            np.interp(t_query, t, poses[:, 1]),
            np.interp(t_query, t, yaw),
        ],
        axis=-1,
    )
    out[:, 2] = np.arctan2(np.sin(out[:, 2]), np.cos(out[:, 2]))
    return out


@dataclass
class Lap:
    """Per-scan data of one lap (M scans)."""

    stamps: np.ndarray  # (M,) s
    odom: np.ndarray  # (M, 3) odometry pose at each scan stamp
    gt: np.ndarray  # (M, 3) ground truth
    travelled: np.ndarray  # (M,) odometry path length since the stream's start


class LapStream:
    """Keyframes of `laps` repetitions of one simulated session (see the module docstring)."""

    def __init__(self, run: SimRun, seed: int = 1):
        self.run = run
        self.seed = seed
        t = (run.stamps_ns - run.stamps_ns[0]) * 1e-9
        ts = (run.scan_stamps_ns - run.stamps_ns[0]) * 1e-9
        self._t0 = run.stamps_ns[0] * 1e-9
        self._scan_t = ts
        self._odom = _interp_poses(ts, t, run.odometry)
        self._gt = _interp_poses(ts, t, run.ground_truth)
        step = np.hypot(*np.diff(run.odometry[:, :2], axis=0).T)
        odo_travel = np.concatenate([[0.0], np.cumsum(step)])
        self._travel = np.interp(ts, t, odo_travel)
        gt0, gt1 = run.ground_truth[0], run.ground_truth[-1]
        od0, od1 = run.odometry[0], run.odometry[-1]
        # odometry frame of lap k+1 = D o (frame of lap k): the true motion end -> start
        self._delta = _compose(_compose(od1, _compose(_inverse(gt1), gt0)), _inverse(od0))
        self._lap_travel = float(odo_travel[-1] + np.hypot(*(gt1[:2] - gt0[:2])))
        self._lap_time = float(t[-1] + LAP_GAP_S)
        order = np.argsort(np.array(run.bssids))
        self._order = order
        self._bssids = [run.bssids[k] for k in order]
        self._present = self._presence()

    @property
    def scans_per_lap(self) -> int:
        return len(self._scan_t)

    def _presence(self) -> np.ndarray:
        """(M, R) whether each radio exists when it is heard (phone hotspots come and go)."""
        radios = self.run.world.radios
        heard = self._scan_t[:, None] - self.run.scans.age_s.astype(float)
        lo = np.array([r.present_from_s for r in radios])
        hi = np.array([r.present_to_s for r in radios])
        return (heard >= lo) & (heard <= hi)

    def lap_rssi(self, lap: int) -> np.ndarray:
        """(M, R) RSSI of lap `lap`, NaN where not heard; columns in BSSID order."""
        if lap == 0:
            rssi = self.run.scans.rssi_dbm
        else:
            cfg = self.run.config
            rng = np.random.default_rng([self.seed, lap])
            mean = self.run.scans.true_mean_dbm
            # as sim.radio.simulate_scans: noise, soft detection floor, random misses
            measured = mean + rng.normal(0.0, cfg.scan_noise_sigma_db, mean.shape)
            margin = measured - cfg.detection_floor_dbm
            p = (1.0 - cfg.miss_probability) * (
                1.0 - np.exp(-np.maximum(margin, 0.0) / max(cfg.detection_soft_db, 1e-9))
            )
            heard = (margin >= 0) & (rng.random(mean.shape) < p) & self._present
            rssi = np.where(heard, np.minimum(np.round(measured), -10.0), np.nan)
        return rssi[:, self._order]

    def lap(self, lap: int) -> Lap:
        offset = np.zeros(3)
        for _ in range(lap):
            offset = _compose(self._delta, offset)
        odom = _compose(offset[None, :], self._odom)
        return Lap(
            self._t0 + self._scan_t + lap * self._lap_time,
            odom,
            self._gt.copy(),
            self._travel + lap * self._lap_travel,
        )

    def fingerprints(self, lap: int) -> list[Fingerprint]:
        rssi = self.lap_rssi(lap)
        stamps = self.lap(lap).stamps
        names = self._bssids
        out = []
        for m in range(len(rssi)):
            cols = np.flatnonzero(~np.isnan(rssi[m]))
            out.append(
                Fingerprint(
                    float(stamps[m]),
                    tuple(names[c] for c in cols),
                    rssi[m, cols].astype(float),
                    "sim",
                )
            )
        return out

    def keyframes(self, n: int) -> Iterator[tuple[Keyframe, np.ndarray]]:
        """The first n keyframes (ids 0..n-1) with their ground-truth poses, lap by lap."""
        kid = 0
        lap = 0
        while kid < n:
            data = self.lap(lap)
            fps = self.fingerprints(lap)
            for m, fp in enumerate(fps):
                if kid >= n:
                    return
                x, y, yaw = data.odom[m]
                yield (
                    Keyframe(
                        kid,
                        fp.stamp,
                        Pose2(float(x), float(y), float(yaw)),
                        float(data.travelled[m]),
                        fp,
                    ),
                    data.gt[m],
                )
                kid += 1
            lap += 1


# --- statistics, output ---------------------------------------------------------------------
def stats_ms(seconds: Sequence[float]) -> dict:
    """Median, p95, mean, max (ms) and count of a list of durations in seconds."""
    if not seconds:
        return {"n": 0, "median_ms": None, "p95_ms": None, "mean_ms": None, "max_ms": None}
    a = np.asarray(seconds, dtype=float) * 1e3
    return {
        "n": int(len(a)),
        "median_ms": float(np.median(a)),
        "p95_ms": float(np.percentile(a, 95)),
        "mean_ms": float(a.mean()),
        "max_ms": float(a.max()),
    }


def rss_mb() -> float:
    """Current resident set size (MB)."""
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def stop_process(proc: subprocess.Popen, timeout: float) -> int | None:
    """SIGINT (a node flushes and exits 0), wait at most `timeout` s, kill if it hangs; its exit
    code, None when it had to be killed."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


def machine() -> dict:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    mem_gb = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem_gb = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return {
        "nproc": os.cpu_count(),
        "cpu": model,
        "ram_gb": mem_gb,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }


def fmt(v, nd: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        if abs(v) >= 1000:
            return f"{v:,.0f}"
        return f"{v:.{nd}f}"
    return str(v)


def table_cell(v, nd: int = 3) -> str:
    """A value in the real-data and relocalisation reports: "—" for missing (None, NaN),
    yes/no for a flag, floats to `nd` decimals."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "—" if math.isnan(v) else f"{v:.{nd}f}"
    return str(v)


def print_table(title: str, header: Sequence[str], rows: Sequence[Sequence]) -> None:
    cells = [[str(h) for h in header]] + [[fmt(c) for c in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(header))]
    print(f"\n{title}")
    line = "  ".join("-" * w for w in widths)
    print("  ".join(c.rjust(w) for c, w in zip(cells[0], widths)))
    print(line)
    for r in cells[1:]:
        print("  ".join(c.rjust(w) for c, w in zip(r, widths)))


def finish_profiled_run(name: str, res: dict, args, report) -> int:
    """The end of a bench script that can run under a profiler: mark the run, print its table
    (`report`), write its JSON (`<name>_profiled.json` for a profiled run); main's exit code."""
    res["smoke"] = args.smoke
    res["profiled"] = bool(args.profile)
    report(res)
    print(f"wrote {write_json(name + ('_profiled' if args.profile else ''), res, args.out)}")
    return 0


def write_json(name: str, data: dict, out_dir: Path | None = None) -> Path:
    out_dir = out_dir or RESULTS
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{name}.json"
    data = dict(data)
    data.setdefault("machine", machine())
    data.setdefault("written_at", time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    path.write_text(json.dumps(data, indent=2, default=float) + "\n")
    return path


def visibility(run: SimRun) -> dict:
    v = run.visible_per_scan()
    return {
        "bssids": len(run.bssids),
        "p5": float(np.percentile(v, 5)),
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "min": int(v.min()),
        "max": int(v.max()),
    }


def median(xs: Sequence[float]) -> float | None:
    return statistics.median(xs) if xs else None
