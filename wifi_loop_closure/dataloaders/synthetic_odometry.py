"""Odometry made from a ground-truth path with a seeded drift model, shared by every loader
of a dataset that has no robot odometry (MS ILC, IPIN 2023, WiFine).

The path is piecewise linear in time between waypoints (``t, x, y``). It is sampled at
``drift.rate_hz`` plus every waypoint stamp, so no odometry step spans a corner. Yaw is the
direction of motion of each waypoint segment (optionally smoothed over neighbouring
segments), held through stops. Odometry integrates each step's true body-frame motion,
scaled by ``1 + scale_bias`` with Gaussian noise growing with the square root of the step
length, and the heading change plus a constant bias rate and random-walk noise. It starts at
the ground-truth pose of the first sample, so odometry and ground truth share a frame and
odometry drifts away from it; a chained session (several traces, repetitions or walks) is
one path, so odometry keeps drifting across the joins.

Ground truth is emitted only inside the given intervals (the recorded traces), not on the
straight bridges between them, where nothing was recorded.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from wifi_loop_closure.core.events import Event, FingerprintEvent, GroundTruthEvent, OdometryEvent
from wifi_loop_closure.core.types import OdometrySample, Pose2
from wifi_loop_closure.dataloaders.base import LoaderError, LoaderStats

MIN_SEGMENT_M = 0.01  # shorter waypoint segments have no direction of motion


@dataclass(frozen=True)
class DriftModel:
    """How synthetic odometry deviates from the ground truth (all per session, seeded)."""

    rate_hz: float = 20.0
    scale_bias: float = 0.02  # odometry distance = (1 + scale_bias) * true distance
    heading_drift_deg_per_s: float = 0.005  # constant gyro-like bias (18 deg/h)
    translation_noise_m_per_sqrt_m: float = 0.02  # per-step std = this * sqrt(step length)
    heading_noise_rad_per_sqrt_s: float = 0.002  # per-step std = this * sqrt(step duration)

    def __post_init__(self) -> None:
        if not (self.rate_hz > 0 and math.isfinite(self.rate_hz)):
            raise LoaderError(f"odometry rate must be > 0 Hz, got {self.rate_hz}")
        if self.scale_bias <= -1:
            raise LoaderError(f"scale_bias must be > -1, got {self.scale_bias}")
        if self.translation_noise_m_per_sqrt_m < 0 or self.heading_noise_rad_per_sqrt_s < 0:
            raise LoaderError("odometry noise levels must be >= 0")


# Odometry that is the ground truth resampled: for checking a loader's geometry and for tests.
NO_DRIFT = DriftModel(
    scale_bias=0.0,
    heading_drift_deg_per_s=0.0,
    translation_noise_m_per_sqrt_m=0.0,
    heading_noise_rad_per_sqrt_s=0.0,
)


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def motion_headings(
    wp_xy: np.ndarray, smooth_segments: int = 0, min_motion_m: float = MIN_SEGMENT_M
) -> np.ndarray:
    """Direction of motion of each waypoint segment, held through stops.

    With ``smooth_segments = h > 0`` a segment's heading is the direction of the chord over
    it and ``h`` segments either side (the summed displacement), which takes out the jitter
    of per-scan positions. A segment whose (chord) displacement is under `min_motion_m` is a
    stop: it keeps the heading before it (leading stops take the first heading)."""
    d = np.diff(np.asarray(wp_xy, dtype=float).reshape(-1, 2), axis=0)
    if smooth_segments > 0 and len(d):
        h = smooth_segments
        c = np.concatenate([np.zeros((1, 2)), np.cumsum(d, axis=0)])
        n = len(d)
        lo = np.clip(np.arange(n) - h, 0, n)
        hi = np.clip(np.arange(n) + h + 1, 0, n)
        chord = c[hi] - c[lo]
        # a stop stays a stop: its own (tiny) segment decides, not its neighbours
        moving = (np.hypot(d[:, 0], d[:, 1]) >= min_motion_m) & (
            np.hypot(chord[:, 0], chord[:, 1]) >= min_motion_m
        )
        d = chord
    else:
        moving = np.hypot(d[:, 0], d[:, 1]) >= min_motion_m
    heading = np.arctan2(d[:, 1], d[:, 0])
    if not moving.any():
        return np.zeros(len(d))
    idx = np.where(moving, np.arange(len(d)), -1)
    idx = np.maximum.accumulate(idx)  # forward fill
    idx[idx < 0] = np.flatnonzero(moving)[0]
    return heading[idx]


def integrate_odometry(
    t: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, drift: DriftModel, seed: int
) -> np.ndarray:
    """(N, 3) odometry poses along the sampled ground truth (t, x, y, yaw), from its first
    pose, with `drift`'s errors drawn from a generator seeded with `seed`."""
    m = drift
    rng = np.random.default_rng(seed)
    dx, dy, dt = np.diff(x), np.diff(y), np.diff(t)
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    body = np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)  # true step, body frame
    step = np.hypot(dx, dy)
    body = (1.0 + m.scale_bias) * body + rng.standard_normal(body.shape) * (
        m.translation_noise_m_per_sqrt_m * np.sqrt(step)
    )[:, None]
    dyaw = (
        wrap(np.diff(yaw))
        + math.radians(m.heading_drift_deg_per_s) * dt
        + rng.standard_normal(len(dt)) * m.heading_noise_rad_per_sqrt_s * np.sqrt(dt)
    )
    oyaw = yaw[0] + np.concatenate([[0.0], np.cumsum(dyaw)])
    oc, os_ = np.cos(oyaw[:-1]), np.sin(oyaw[:-1])
    wx = oc * body[:, 0] - os_ * body[:, 1]
    wy = os_ * body[:, 0] + oc * body[:, 1]
    ox = x[0] + np.concatenate([[0.0], np.cumsum(wx)])
    oy = y[0] + np.concatenate([[0.0], np.cumsum(wy)])
    return np.stack([ox, oy, wrap(oyaw)], axis=1)


def _near_any(a: np.ndarray, sorted_b: np.ndarray, tol: float) -> np.ndarray:
    j = np.searchsorted(sorted_b, a)
    lo = np.abs(a - sorted_b[np.clip(j - 1, 0, len(sorted_b) - 1)])
    hi = np.abs(a - sorted_b[np.clip(j, 0, len(sorted_b) - 1)])
    return np.minimum(lo, hi) < tol


@dataclass
class SampledPath:
    """The path sampled for odometry: times relative to the first waypoint (s)."""

    t: np.ndarray  # (N,)
    gt: np.ndarray  # (N, 3) x, y, yaw
    gt_mask: np.ndarray  # (N,) bool: inside a recorded interval
    odom: np.ndarray  # (N, 3)
    path_length_m: float


def sample_path(
    t_wp: np.ndarray,
    xy_wp: np.ndarray,
    intervals: Sequence[tuple[float, float]],
    drift: DriftModel,
    seed: int,
    *,
    smooth_segments: int = 0,
    min_motion_m: float = MIN_SEGMENT_M,
) -> SampledPath:
    """Sample the waypoint path (t_wp (W,) strictly increasing, relative seconds; xy_wp
    (W, 2)) and make its odometry. `intervals` (relative seconds) are where ground truth
    exists."""
    t_wp = np.asarray(t_wp, dtype=float)
    xy_wp = np.asarray(xy_wp, dtype=float).reshape(-1, 2)
    if len(t_wp) < 2 or len(t_wp) != len(xy_wp) or (np.diff(t_wp) <= 0).any():
        raise LoaderError("a path needs two or more waypoints with increasing stamps")
    dt = 1.0 / drift.rate_hz
    grid = np.arange(0.0, t_wp[-1], dt)
    t = np.union1d(grid[~_near_any(grid, t_wp, 1e-3)], t_wp)
    x = np.interp(t, t_wp, xy_wp[:, 0])
    y = np.interp(t, t_wp, xy_wp[:, 1])
    seg = np.clip(np.searchsorted(t_wp, t, side="right") - 1, 0, len(t_wp) - 2)
    yaw = motion_headings(xy_wp, smooth_segments, min_motion_m)[seg]
    mask = np.zeros(len(t), dtype=bool)
    for lo, hi in intervals:
        mask |= (t >= lo - 1e-9) & (t <= hi + 1e-9)
    odom = integrate_odometry(t, x, y, yaw, drift, seed)
    return SampledPath(
        t, np.stack([x, y, yaw], axis=1), mask, odom, float(np.hypot(np.diff(x), np.diff(y)).sum())
    )


S = TypeVar("S")


def interleave(
    t0: float,
    path: SampledPath,
    scans: Sequence[S],
    scan_stamp: Callable[[S], float],
    fingerprint: Callable[[S], FingerprintEvent],
) -> Iterator[Event]:
    """Odometry (then ground truth) at each sample (stamp ``t0 + t``); a scan after the
    samples before it, so odometry on both sides of a scan is available when it arrives.
    `scans` are sorted by their absolute stamp."""
    t, odom, gt, mask = path.t, path.odom, path.gt, path.gt_mask
    k = 0
    for i in range(len(t)):
        stamp = t0 + float(t[i])
        while k < len(scans) and scan_stamp(scans[k]) < stamp:
            yield fingerprint(scans[k])
            k += 1
        yield OdometryEvent(
            stamp, OdometrySample(stamp, float(odom[i, 0]), float(odom[i, 1]), float(odom[i, 2]))
        )
        if mask[i]:
            yield GroundTruthEvent(stamp, Pose2(float(gt[i, 0]), float(gt[i, 1]), float(gt[i, 2])))
    for scan in scans[k:]:
        yield fingerprint(scan)


def parse_index_list(text: str, what: str = "number") -> list[int]:
    """``"1,2,5-9"`` -> [1, 2, 5, 6, 7, 8, 9] (order kept, duplicates dropped); LoaderError
    on anything else."""
    out: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise LoaderError(f"bad {what} list {text!r}: expected e.g. 1,2,5-9") from None
        if a < 0 or b < a:
            raise LoaderError(f"bad {what} range {part!r} in {text!r}")
        out.extend(n for n in range(a, b + 1) if n not in out)
    if not out:
        raise LoaderError(f"empty {what} list {text!r}")
    return out


class SyntheticSession(Generic[S]):
    """The part of a loader built on `sample_path` that does not depend on its dataset: the
    event count, the event stream and the session half of its summary. A subclass sets
    `stats`, `drift`, `seed`, `_t0`, `_path`, `_scans` (sorted by stamp), `scans_kept` and
    `readings_kept`, and says how to stamp and turn a scan into a fingerprint."""

    stats: LoaderStats
    drift: DriftModel
    seed: int
    _t0: float
    _path: SampledPath
    _scans: list[S]
    scans_kept: int
    readings_kept: int

    @staticmethod
    def _scan_stamp(scan: S) -> float:
        raise NotImplementedError

    @staticmethod
    def _fingerprint(scan: S) -> FingerprintEvent:
        raise NotImplementedError

    def __len__(self) -> int:
        return len(self._path.t) + int(self._path.gt_mask.sum()) + len(self._scans)

    def __iter__(self) -> Iterator[Event]:
        return interleave(self._t0, self._path, self._scans, self._scan_stamp, self._fingerprint)

    def _session_summary(self) -> dict:
        """The summary keys every such loader reports, after its own."""
        return {
            "scans": self.scans_kept,
            "readings": self.readings_kept,
            "mean_access_points_per_scan": self.readings_kept / max(1, self.scans_kept),
            "duration_s": float(self._path.t[-1]),
            "path_length_m": self._path.path_length_m,
            "odometry_samples": len(self._path.t),
            "skipped": dict(self.stats.skipped),
            "drift_model": dict(vars(self.drift)),
            "seed": self.seed,
        }
