"""A small synthetic world for the engine tests: a rectangular lap plus a short re-walk.

Routers stand in a grid beside the corridors; RSSI follows a log-distance path-loss model
with Gaussian noise. Odometry = ground truth integrated with a constant heading drift, so
a loop closure's relative pose (from ground truth) differs from the odometry's.
"""

from __future__ import annotations

import math

import numpy as np

from wifi_loop_closure.core.planar import wrap_angle
from wifi_loop_closure.core.types import AccessPointReading, OdometrySample

W, H = 60.0, 30.0  # rectangle, perimeter 180 m
START_M = 20.0  # the walk starts mid-way along the first side
SPEED = 1.0  # m/s
ODOM_DT = 0.1
SCAN_DT = 2.0

# The odometry's heading drifts at a constant 0.002 rad/m, a bias 5 sigma beyond the default
# (white-noise) odometry model after one lap, and the one revisit gives one closure: the
# odometry gate would hold that lone closure for a partner (test_closure_gate.py covers the
# gate). Tests of detection and verification on this world turn the gate off.
NO_GATE = {"verification.odometry_gate_probability": 1.0}


def gt_at(d: float) -> tuple[float, float, float]:
    """Ground-truth pose after d metres along the (repeated) rectangle, counter-clockwise."""
    d = (d + START_M) % (2 * (W + H))
    for x0, y0, yaw, length in (
        (0, 0, 0.0, W),
        (W, 0, math.pi / 2, H),
        (W, H, math.pi, W),
        (0, H, -math.pi / 2, H),
    ):
        if d <= length:
            return x0 + d * math.cos(yaw), y0 + d * math.sin(yaw), yaw
        d -= length
    return 0.0, 0.0, -math.pi / 2


def routers() -> np.ndarray:
    xs = np.arange(-4.0, W + 5.0, 8.0)
    ys = np.arange(-4.0, H + 5.0, 8.0)
    return np.array([(x, y) for x in xs for y in ys])


def scan(
    pos: tuple[float, float], rng: np.random.Generator, aps: np.ndarray, noise_db: float = 2.0
) -> list[AccessPointReading]:
    d = np.hypot(aps[:, 0] - pos[0], aps[:, 1] - pos[1])
    # free-space term plus 1.5 dB/m of walls and shelves: routers are heard to ~20 m
    rssi = -30.0 - 20.0 * np.log10(np.maximum(d, 1.0)) - 1.5 * d + rng.normal(0, noise_db, len(aps))
    return [
        AccessPointReading(f"00:11:22:33:{k // 256:02x}:{k % 256:02x}", float(r), "sim", 2412, 0.1)
        for k, r in enumerate(rssi)
        if r > -85.0
    ]


def run(total_m: float = 200.0, yaw_drift_per_m: float = 0.002, seed: int = 1):
    """Yields ("odom", OdometrySample) and ("scan", stamp, readings); also returns gt poses."""
    rng = np.random.default_rng(seed)
    aps = routers()
    events = []
    gt = {}
    x = y = 0.0
    prev = gt_at(0.0)
    yaw_o = prev[2]
    t = 0.0
    next_scan = SCAN_DT / 2
    while t * SPEED <= total_m + 1e-9:
        g = gt_at(t * SPEED)
        if t > 0:
            # odometry increment = ground-truth increment in the body frame, heading drifting
            dxw, dyw = g[0] - prev[0], g[1] - prev[1]
            c, s = math.cos(prev[2]), math.sin(prev[2])
            bx, by = c * dxw + s * dyw, -s * dxw + c * dyw
            dyaw = wrap_angle(g[2] - prev[2]) + yaw_drift_per_m * math.hypot(dxw, dyw)
            co, so = math.cos(yaw_o), math.sin(yaw_o)
            x, y = x + co * bx - so * by, y + so * bx + co * by
            yaw_o = wrap_angle(yaw_o + dyaw)
        events.append(("odom", OdometrySample(round(t, 6), x, y, yaw_o)))
        prev = g
        t += ODOM_DT
        if t >= next_scan - 1e-9 and t * SPEED <= total_m:
            ts = round(next_scan, 6)
            gs = gt_at(ts * SPEED)
            gt[ts] = gs
            events.append(("scan", ts, scan(gs[:2], rng, aps)))
            next_scan += SCAN_DT
    return events, gt
