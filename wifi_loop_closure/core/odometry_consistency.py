"""Is a loop closure consistent with the odometry, and how far off is the odometry's noise model?

A closure i->j says where keyframe j is relative to keyframe i. The odometry says it too, with
an uncertainty that the backend's noise model gives step by step (`sigma_xy`, `sigma_yaw` per
keyframe step). The difference of the two positions in the world (odometry) frame, the
*innovation*, is the drift the closure corrects plus the closure's own error; its expected
spread is the closure's covariance plus the odometry's, chained from i to j.

- **Gate**: a closure whose innovation is far outside that spread (chi-square, 2 degrees of
  freedom) claims a correction the odometry cannot have drifted by.
- **Pairs** (PCM): two closures whose innovations disagree by more than the odometry between
  their ends allows cannot both be true; two that agree support each other.
- **Scale**: the innovations of accepted closures measure how much the odometry really
  drifted; the odometry covariance is scaled by lambda, the maximum a posteriori value of
  sum log N(d; 0, S_c + lambda * O) under a log-normal prior around 1, so one closure barely
  moves it and many closures decide.

The odometry covariance between any keyframes comes in O(1) from prefix sums along the
session (first-order propagation): a step's translation noise adds `sigma_xy^2 I`, its yaw
noise rotates every later position about the step's end, adding `sigma_yaw^2 perp(p - q)
perp(p - q)^T` for a later position p and the step's end q. For a signed sum of keyframe
positions sum_k s_k p_k, the step m's yaw noise has lever sum_{k > m} s_k (p_k - q_m), so over
a run of steps with the same endpoints ahead it is a quadratic in q_m, summed from prefix
sums of w, w q and w q q^T.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .params import BackendParams
from .types import LoopClosure, Pose2

_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # perp(v) = J v


def chi2_2dof_quantile(p: float) -> float:
    """x with P(X <= x) = p for a chi-square variable of 2 degrees of freedom (inf for p = 1)."""
    return math.inf if p >= 1.0 else -2.0 * math.log(1.0 - p)


def odometry_sigmas(p: BackendParams, distance_m: float, turn_rad: float) -> tuple[float, float]:
    """(sigma_xy, sigma_yaw) of one odometry step of the backend's noise model: both grow
    with the distance travelled (heading and scale bias), the yaw also with the turn (a
    gyro scale error makes turns wrong in proportion)."""
    sxy = p.odom_sigma_xy_min_m + p.odom_sigma_xy_per_m * distance_m
    syaw = (
        p.odom_sigma_yaw_min_rad
        + p.odom_sigma_yaw_per_m * distance_m
        + p.odom_sigma_yaw_per_rad * abs(turn_rad)
    )
    return sxy, syaw


class _Chain:
    """Prefix sums of one session's odometry noise, one entry per keyframe."""

    def __init__(self) -> None:
        self.ids: list[int] = []
        self.pos: list[tuple[float, float]] = []
        # sums over the steps before keyframe n: sxy^2, w, w qx, w qy, w qx qx, w qx qy, w qy qy
        self.sums: list[tuple[float, float, float, float, float, float, float]] = []

    def add(self, kf_id: int, x: float, y: float, sxy: float, syaw: float) -> None:
        if not self.sums:
            self.sums.append((0.0,) * 7)
        else:
            a = self.sums[-1]
            w = syaw * syaw
            self.sums.append(
                (
                    a[0] + sxy * sxy,
                    a[1] + w,
                    a[2] + w * x,
                    a[3] + w * y,
                    a[4] + w * x * x,
                    a[5] + w * x * y,
                    a[6] + w * y * y,
                )
            )
        self.ids.append(kf_id)
        self.pos.append((x, y))

    def covariance(self, spans: Sequence[tuple[int, int, float]]) -> np.ndarray:
        """Odometry covariance (2x2, world frame) of sum s * (p_j - p_i) over the spans
        (index i, index j > i, sign s), each displacement seen from keyframe i's own frame:
        the steps of [i, j) count, and a step's yaw noise turns p_j about the step's end.
        Noise before i only turns the closure together with the odometry (second order)."""
        cov = np.zeros((2, 2))
        cuts = sorted({n for i, j, _ in spans for n in (i, j)})
        for lo, hi in zip(cuts, cuts[1:]):
            active = [(j, sign) for i, j, sign in spans if i <= lo and hi <= j]
            if not active:
                continue
            s = sum(sign for _, sign in active)
            c = np.zeros(2)
            for j, sign in active:
                c += sign * np.asarray(self.pos[j])
            a, b = self.sums[lo], self.sums[hi]
            d = [b[k] - a[k] for k in range(7)]
            cov += (s * s) * d[0] * np.eye(2)
            w, bq = d[1], np.array([d[2], d[3]])
            mq = np.array([[d[4], d[5]], [d[5], d[6]]])
            lever = w * np.outer(c, c) - s * (np.outer(c, bq) + np.outer(bq, c)) + s * s * mq
            cov += _J @ lever @ _J.T
        return cov


@dataclass(frozen=True)
class Innovation:
    """A closure against the odometry, in the world (odometry) frame of its session."""

    session: int
    from_index: int
    to_index: int
    d: np.ndarray  # closure's position of `to` minus the odometry's (2,)
    closure_cov: np.ndarray  # (2, 2), the closure's x/y covariance rotated into the world
    odometry_cov: np.ndarray  # (2, 2), the noise model from `from` to `to` (lambda = 1)

    def chi2(self, lam: float) -> float:
        s = self.closure_cov + lam * self.odometry_cov
        return float(self.d @ np.linalg.solve(s, self.d))


class OdometryConsistency:
    """Keyframe poses per session and the closures' innovations (see the module docstring).

    The odometry noise model of one step is the backend's (`odometry_sigmas`); closures'
    x/y sigmas are floored as the backend floors them (`loop_sigma_xy_min_m`).
    `scale_prior` is the factor within which lambda lies with probability ~0.68 before any
    closure (the sigma of the log-normal prior is its log).
    """

    def __init__(self, params: BackendParams, scale_prior: float = 4.0, adaptive: bool = True):
        self._params = params
        self._adaptive = adaptive
        self._floor = params.loop_sigma_xy_min_m
        self._prior = math.log(max(scale_prior, 1.0 + 1e-9))
        self._chains: dict[int, _Chain] = {}
        self._where: dict[int, tuple[int, int]] = {}  # keyframe id -> (session, index)
        self._last: dict[int, tuple[Pose2, float]] = {}  # session -> latest pose, travelled
        # lambda's negative log posterior on a log grid, one term added per accepted closure
        # (O(grid) each, whatever the number of closures)
        self._grid = np.exp(np.linspace(math.log(1e-2), math.log(1e2), 161))
        self._cost = 0.5 * (np.log(self._grid) / self._prior) ** 2
        self._lam = 1.0

    def add_keyframe(self, kf_id: int, session: int, pose: Pose2, travelled_m: float) -> None:
        chain = self._chains.setdefault(session, _Chain())
        sxy = syaw = 0.0
        last = self._last.get(session)
        if last is not None:
            prev, prev_travelled = last
            dist = travelled_m - prev_travelled
            if not (math.isfinite(dist) and dist >= 0.0):
                dist = math.hypot(pose.x - prev.x, pose.y - prev.y)
            turn = math.remainder(pose.yaw - prev.yaw, math.tau)
            sxy, syaw = odometry_sigmas(self._params, dist, turn)
        self._where[kf_id] = (session, len(chain.ids))
        chain.add(kf_id, pose.x, pose.y, sxy, syaw)
        self._last[session] = (pose, travelled_m)

    def innovation(self, lc: LoopClosure, from_pose: Pose2, to_pose: Pose2) -> Innovation | None:
        """None for a closure between sessions or to a keyframe not seen."""
        a, b = self._where.get(lc.from_id), self._where.get(lc.to_id)
        if a is None or b is None or a[0] != b[0]:
            return None
        c, s = math.cos(from_pose.yaw), math.sin(from_pose.yaw)
        rot = np.array([[c, -s], [s, c]])
        claimed = np.array([from_pose.x, from_pose.y]) + rot @ np.array([lc.dx, lc.dy])
        d = claimed - np.array([to_pose.x, to_pose.y])
        cov = np.asarray(lc.covariance, dtype=float)[:2, :2]
        cov = 0.5 * (cov + cov.T)
        floor = self._floor * self._floor
        cov = cov + np.diag(np.maximum(floor - np.diag(cov), 0.0))
        chain = self._chains[a[0]]
        odo = chain.covariance([(a[1], b[1], 1.0)])
        return Innovation(a[0], a[1], b[1], d, rot @ cov @ rot.T, odo)

    def pair_chi2(self, p: Innovation, q: Innovation, lam: float) -> float:
        """How far apart the corrections of two closures of one session are, against the
        odometry between their ends and both closures' errors (inf across sessions)."""
        if p.session != q.session:
            return math.inf
        chain = self._chains[p.session]
        odo = chain.covariance([(p.from_index, p.to_index, 1.0), (q.from_index, q.to_index, -1.0)])
        s = p.closure_cov + q.closure_cov + lam * odo
        diff = p.d - q.d
        return float(diff @ np.linalg.solve(s, diff))

    # ------------------------------------------------------------------ odometry scale
    @property
    def scale(self) -> float:
        """lambda, the factor on the odometry noise model's covariance (1 until closures)."""
        return self._lam

    def accept(self, inn: Innovation) -> float:
        """An accepted closure's innovation enters the estimate; returns the new lambda."""
        if not self._adaptive:
            return self._lam
        # eigen-decomposition of O in the closure covariance's metric: log det (up to a
        # constant) and chi-square of S_c + lam O for every lam of the grid at once
        lc = np.linalg.cholesky(inn.closure_cov)
        li = np.linalg.inv(lc)
        m = li @ inn.odometry_cov @ li.T
        ev, vec = np.linalg.eigh(0.5 * (m + m.T))
        ev = np.maximum(ev, 0.0)
        z = vec.T @ (li @ inn.d)
        den = 1.0 + np.outer(self._grid, ev)  # (G, 2)
        self._cost += 0.5 * (np.sum(np.log(den), axis=1) + np.sum(z * z / den, axis=1))
        self._lam = float(self._grid[int(np.argmin(self._cost))])
        return self._lam
