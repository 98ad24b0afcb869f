"""Where in a loaded map a session is, from every fingerprint so far (a histogram filter).

The fit-based relocaliser (core/relocaliser.py) needs a fitted window of matched path and
then a confirmation over more travel before it trusts a placement. This filter instead
accumulates evidence from each fingerprint as it comes, weak matches included, as a discrete
Bayes filter over the session's pose in the map frame:

- **states**: a raster of `cell_m` cells over the map's keyframes (with a margin) times
  `headings` heading bins; the session may be anywhere in it, at any heading, at first;
- **motion**: the session's odometry step between keyframes (body frame) moves every heading
  plane by that step turned by the plane's heading; sub-cell remainders are carried per
  plane, so the steps add up exactly, and the odometry's noise (and the heading bins' width)
  is added as a blur whenever it has grown to a cell;
- **emission**: eq. 3 similarity of the fingerprint to the map keyframes near each cell
  (their Gaussian-weighted mean within `radius_m`, a cell beside the map's path weighing
  its keyframes less, the rest taken as s_far), turned into a log-likelihood linear in it
  by the map's own levels (core/map_contrast.py): the log-likelihood ratio of a true match
  (s_near, what the same place scores in this building, with the spread of those scores)
  against a look-alike (s_far) for Gaussians of equal spread, tempered by `evidence` (one
  fingerprint is not independent of the next), capped one such gap above s_near. So the
  evidence a similarity gives adapts to the building. A cell with no map keyframe near it
  scores s_far: a place the map has not seen cannot be scored, and is taken as no better
  than a look-alike;
- a small uniform share is mixed in at every step, so one misleading stretch cannot
  remove the true place for good.

`concentration()` says how much of the posterior lies within `radius_m` of its mode: the
relocaliser places a session only when nearly all of it does (no look-alike place, nowhere
along a straight, holds a rival share).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage, sparse

from .types import Pose2

# the part of the posterior mixed with a uniform one at every step
_UNIFORM_SHARE = 1e-3
# the least spread of a true match's similarity taken from a map (a map's few near pairs
# may agree closely by chance)
_MIN_SPREAD = 0.05
# odometry noise blurred in per step: sigma of the position (m) per metre travelled and its
# floor, of the heading (rad) per metre and per radian turned
_POS_PER_M = 0.05
_POS_MIN_M = 0.05
_YAW_PER_M = math.radians(1.0)
_YAW_PER_RAD = 0.05


@dataclass(frozen=True)
class Concentration:
    mass: float  # of the posterior within radius_m of the mode
    x: float  # the mode (map frame)
    y: float
    yaw: float  # the mean heading there


class SequenceFilter:
    """A histogram filter over (heading, y, x) cells of a map (see the module docstring)."""

    def __init__(
        self,
        map_xy: np.ndarray,
        s_near: float,
        s_far: float,
        spread: float,
        *,
        cell_m: float = 1.0,
        headings: int = 36,
        radius_m: float = 3.0,
        evidence: float = 0.6,
        margin_m: float = 10.0,
        rival_m: float | None = None,
    ):
        xy = np.asarray(map_xy, dtype=float).reshape(-1, 2)
        self.cell = cell_m
        self.headings = headings
        self.radius_m = radius_m
        self.origin = xy.min(axis=0) - margin_m
        span = xy.max(axis=0) + margin_m - self.origin
        self.nx, self.ny = (int(math.ceil(s / cell_m)) + 1 for s in span)
        # log-likelihood linear in the similarity: that of a true match (s_near, spread
        # `spread`) against a look-alike's level (s_far) for equal spreads,
        # (s_near - s_far) / spread^2 per unit of similarity, tempered by `evidence` since
        # consecutive fingerprints are not independent; a cell the map has not seen scores
        # as a look-alike would (s_far)
        gap = max(s_near - s_far, 1e-3)
        self.slope = evidence * gap / max(spread, _MIN_SPREAD) ** 2
        self.off_level = s_far
        self.top = s_near + (s_near - s_far)
        # cells x map keyframes: Gaussian weights of the keyframes within radius_m of a cell
        self._weights = self._near_weights(xy)
        total = np.asarray(self._weights.sum(axis=1)).ravel()
        self._covered = total > 0
        self._norm = np.maximum(total, 1.0)
        self._missing = np.maximum(1.0 - total, 0.0)
        self.theta = np.arange(headings) * (math.tau / headings)
        # the posterior's mass is counted within rival_m of its mode (1.5 x radius_m: the
        # emission's own blur is radius_m, so a place within it is the same place)
        self.rival_m = 1.5 * radius_m if rival_m is None else rival_m
        r = int(math.ceil(self.rival_m / cell_m))
        yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
        self._disc = ((np.hypot(yy, xx) * cell_m) <= self.rival_m).astype(float)
        self.reset()

    def _near_weights(self, xy: np.ndarray) -> sparse.csr_matrix:
        r = int(math.ceil(self.radius_m / self.cell))
        sigma = 0.5 * self.radius_m
        rows, cols, vals = [], [], []
        cx = (xy[:, 0] - self.origin[0]) / self.cell
        cy = (xy[:, 1] - self.origin[1]) / self.cell
        for dy in range(-r, r + 1):
            for dx in range(-r, r + 1):
                ix = np.round(cx).astype(int) + dx
                iy = np.round(cy).astype(int) + dy
                ok = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
                d = np.hypot(
                    ix * self.cell + self.origin[0] - xy[:, 0],
                    iy * self.cell + self.origin[1] - xy[:, 1],
                )
                ok &= d <= self.radius_m
                k = np.flatnonzero(ok)
                rows.append(iy[k] * self.nx + ix[k])
                cols.append(k)
                vals.append(np.exp(-0.5 * (d[k] / sigma) ** 2))
        w = sparse.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(self.nx * self.ny, len(xy)),
        )
        return w.tocsr()

    def reset(self) -> None:
        """Anywhere, any heading: a session starting."""
        # float32: the step is a few passes over this array, bound by memory (5 ms at 10k
        # keyframes, bench/bench_maps.py)
        self.p = np.full(
            (self.headings, self.ny, self.nx),
            1.0 / (self.headings * self.ny * self.nx),
            dtype=np.float32,
        )
        self._offset = np.zeros((self.headings, 2))  # sub-cell remainder per plane (cells)
        self._yaw = 0.0  # turn of every plane since the start (rad): plane h heads theta_h + it
        self._pos_var = 0.0  # odometry noise not yet blurred in (cells^2)
        self._yaw_var = 0.0  # (rad^2)
        self.steps = 0

    def predict(self, step: Pose2) -> None:
        """Move by one odometry step (`step`: the new keyframe in the previous one's frame)."""
        dist = math.hypot(step.x, step.y)
        theta = self.theta + self._yaw
        c, s = np.cos(theta), np.sin(theta)
        self._offset[:, 0] += (c * step.x - s * step.y) / self.cell
        self._offset[:, 1] += (s * step.x + c * step.y) / self.cell
        shift = np.round(self._offset).astype(int)
        self._offset -= shift
        for h in range(self.headings):
            kx, ky = int(shift[h, 0]), int(shift[h, 1])
            if not kx and not ky:
                continue
            plane = self.p[h].copy()
            self.p[h] = 0.0
            if abs(kx) >= self.nx or abs(ky) >= self.ny:
                continue
            src = plane[max(0, -ky) : self.ny - max(0, ky), max(0, -kx) : self.nx - max(0, kx)]
            self.p[h, max(0, ky) : self.ny - max(0, -ky), max(0, kx) : self.nx - max(0, -kx)] = src
        # every plane turns with the odometry: the planes stay evenly spaced in heading
        self._yaw += step.yaw
        bin_w = math.tau / self.headings
        # the heading bins' width turns into a position error along the step
        lateral = dist * math.sin(0.5 * bin_w)
        self._pos_var += ((_POS_MIN_M + _POS_PER_M * dist) ** 2 + lateral**2 / 3) / self.cell**2
        self._yaw_var += (_YAW_PER_M * dist + _YAW_PER_RAD * abs(step.yaw)) ** 2
        if self._pos_var >= 1.0:
            self.p = ndimage.gaussian_filter(
                self.p,
                sigma=(0.0, math.sqrt(self._pos_var), math.sqrt(self._pos_var)),
                mode="constant",
                truncate=3.0,
            )
            self._pos_var = 0.0
        if self._yaw_var >= (0.5 * bin_w) ** 2:
            self.p = ndimage.gaussian_filter1d(
                self.p, math.sqrt(self._yaw_var) / bin_w, axis=0, mode="wrap", truncate=3.0
            )
            self._yaw_var = 0.0

    def update(self, map_ids: np.ndarray, map_sims: np.ndarray, weight: float = 1.0) -> None:
        """Weigh every cell by the fingerprint's similarities to the map keyframes near it
        (`map_ids` with `map_sims`; map keyframes not given score 0), the evidence scaled by
        `weight` (less for a fingerprint taken where the one before was)."""
        ids = np.asarray(map_ids, dtype=np.int64)
        sims = np.asarray(map_sims, dtype=float)
        full = np.zeros(self._weights.shape[1])
        full[ids] = sims
        expected = self._weights @ full
        # a cell's level: its near keyframes' similarities by their weights, the weight
        # they lack (up to one keyframe right there) filled with the unknown level s_far
        level = (expected + self._missing * self.off_level) / self._norm
        llr = weight * self.slope * (np.minimum(level, self.top) - self.off_level)
        self.p *= np.exp(llr - llr.max()).astype(np.float32).reshape(self.ny, self.nx)[None, :, :]
        self._normalise()
        self.steps += 1

    def _normalise(self) -> None:
        total = float(self.p.sum())
        if not total > 0 or not math.isfinite(total):
            self.reset()
            return
        self.p *= (1.0 - _UNIFORM_SHARE) / total
        self.p += _UNIFORM_SHARE / self.p.size

    def _per_heading_near(self, iy: int, ix: int) -> np.ndarray:
        """Per heading plane, the posterior within rival_m of cell (iy, ix) (which may lie
        outside the raster)."""
        r = self._disc.shape[0] // 2
        y0, y1 = max(0, iy - r), min(self.ny, iy + r + 1)
        x0, x1 = max(0, ix - r), min(self.nx, ix + r + 1)
        if y0 >= y1 or x0 >= x1:
            return np.zeros(self.headings)
        disc = self._disc[y0 - iy + r : y1 - iy + r, x0 - ix + r : x1 - ix + r]
        out: np.ndarray = (self.p[:, y0:y1, x0:x1] * disc[None]).sum(axis=(1, 2))
        return out

    def mass_near(self, x: float, y: float) -> float:
        """The share of the posterior within rival_m of (x, y) (map frame)."""
        ix = int(round((x - self.origin[0]) / self.cell))
        iy = int(round((y - self.origin[1]) / self.cell))
        return float(self._per_heading_near(iy, ix).sum())

    def concentration(self) -> Concentration:
        """The posterior's mode (its densest cell, smoothed over a metre) and the mass, and
        mean heading, within rival_m of it."""
        pxy = self.p.sum(axis=0)
        dense = ndimage.gaussian_filter(pxy, 1.0 / self.cell, mode="constant")
        iy, ix = (int(v) for v in np.unravel_index(int(np.argmax(dense)), dense.shape))
        per_heading = self._per_heading_near(iy, ix)
        theta = self.theta + self._yaw
        yaw = math.atan2(float(per_heading @ np.sin(theta)), float(per_heading @ np.cos(theta)))
        return Concentration(
            float(per_heading.sum()),
            float(self.origin[0] + ix * self.cell),
            float(self.origin[1] + iy * self.cell),
            yaw,
        )
