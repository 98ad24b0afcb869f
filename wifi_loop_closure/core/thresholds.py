"""Similarity thresholds that adapt to the building, from the run's own statistics.

One fixed similarity threshold does not serve every building: with ~25 APs per scan (the
simulator) a place matches itself at ~0.5 and look-alikes stay below ~0.15, with ~200 (MS
ILC) the same place scores ~0.35 and look-alikes reach ~0.25. What separates them is known
online without ground truth:

- *near* pairs: consecutive keyframes, which odometry says are one keyframe spacing apart.
  Their similarity is what "the same place" scores in this building (median s_near).
- *far* pairs: a keyframe against earlier ones that are >= min_accumulated_distance_m behind
  along the path AND more than `adaptive_far_m` away in odometry. Nearly all are different
  places (a loop closure is rare among them, and drift moves few into the set), so their
  high quantile s_far (1 - `adaptive_far_quantile`, e.g. the 99th percentile) is the level
  look-alikes reach: a false-alarm rate of 1% per pair.

Thresholds then sit a fixed fraction of the way from s_far up to s_near:
  candidate   min_similarity            = s_far + candidate_fraction (s_near - s_far)
  weak match  min_mean_match_similarity = s_far + match_fraction     (s_near - s_far)
so they scale with the building's contrast instead of with a number tuned for one dataset.
Until `adaptive_min_near_pairs` near and `adaptive_min_far_pairs` far pairs have been seen
the fixed values are used. Both counts are histograms (0.005 wide), so the cost per keyframe
is one vectorised distance test over the eligible keyframes.
"""

from __future__ import annotations

import numpy as np

from .params import DetectionParams, VerificationParams

FIXED = "fixed"
ADAPTIVE = "adaptive"
MODES = (FIXED, ADAPTIVE)

_BINS = 200  # histogram bins over [0, 1]


def _quantile(hist: np.ndarray, total: int, q: float) -> float:
    """q-quantile of values whose histogram (bins over [0, 1]) is `hist`; `total` - sum(hist)
    further values are 0 (pairs that share no AP). Upper bin edge, so never optimistic."""
    if total <= 0:
        return 0.0
    zeros = total - int(hist.sum())
    rank = q * total
    if rank <= zeros:
        return 0.0
    cum = zeros + np.cumsum(hist)
    b = int(np.searchsorted(cum, rank, side="left"))
    return min(b + 1, _BINS) / _BINS


class AdaptiveThresholds:
    """Running near/far similarity statistics and the thresholds derived from them."""

    def __init__(
        self,
        detection: DetectionParams = DetectionParams(),
        verification: VerificationParams = VerificationParams(),
    ):
        d, v = detection, verification
        self.mode = d.threshold_mode
        if self.mode not in MODES:
            raise ValueError(f"unknown threshold mode {self.mode!r}; use one of {MODES}")
        self.fixed_similarity = d.min_similarity
        self.fixed_match = v.min_mean_match_similarity
        self.far_m = d.adaptive_far_m
        self.far_q = 1.0 - d.adaptive_far_quantile
        self.cand_frac = d.adaptive_candidate_fraction
        self.match_frac = v.adaptive_match_fraction
        self.min_near = d.adaptive_min_near_pairs
        self.min_far = d.adaptive_min_far_pairs
        self._near = np.zeros(_BINS, dtype=np.int64)
        self._near_n = 0
        self._far = np.zeros(_BINS, dtype=np.int64)
        self._far_n = 0
        self._aps: list[int] = []
        self._steps: list[float] = []
        self.min_similarity = self.fixed_similarity
        self.min_mean_match_similarity = self.fixed_match
        self._state = "fixed" if self.mode == FIXED else "warming up (fixed values)"

    @staticmethod
    def _bins(sims: np.ndarray) -> np.ndarray:
        b = np.clip((np.asarray(sims, dtype=float) * _BINS).astype(np.int64), 0, _BINS - 1)
        return np.bincount(b, minlength=_BINS)

    def observe(
        self,
        num_aps: int,
        step_m: float | None,
        near_similarity: float | None,
        far_similarities: np.ndarray,
        far_pairs: int,
    ) -> None:
        """One keyframe: its AP count, odometry step and similarity to the previous keyframe
        (None for the first), and the similarities of its far pairs (nonzero ones only;
        `far_pairs` counts all, zeros included)."""
        self._aps.append(int(num_aps))
        if step_m is not None:
            self._steps.append(float(step_m))
        if near_similarity is not None:
            self._near[min(int(near_similarity * _BINS), _BINS - 1)] += 1
            self._near_n += 1
        if far_pairs:
            self._far += self._bins(far_similarities)
            self._far_n += int(far_pairs)
        if self.mode == ADAPTIVE:
            self._update()

    @property
    def keyframe_spacing_m(self) -> float:
        """Median odometry step between consecutive keyframes of a session so far (m)."""
        return float(np.median(self._steps)) if self._steps else 0.0

    @property
    def s_near(self) -> float:
        return _quantile(self._near, self._near_n, 0.5)

    @property
    def s_far(self) -> float:
        return _quantile(self._far, self._far_n, self.far_q)

    def _update(self) -> None:
        if self._near_n < self.min_near or self._far_n < self.min_far:
            return
        lo, hi = self.s_far, self.s_near
        if hi <= lo:
            # no contrast between a place and its look-alikes: keep the fixed values
            self._state = "no contrast (s_near <= s_far): fixed values"
            self.min_similarity, self.min_mean_match_similarity = (
                self.fixed_similarity,
                self.fixed_match,
            )
            return
        self._state = "adaptive"
        self.min_similarity = lo + self.cand_frac * (hi - lo)
        self.min_mean_match_similarity = lo + self.match_frac * (hi - lo)

    def report(self) -> dict[str, float | int | str]:
        """What the run chose and why (summary.json "thresholds")."""
        return {
            "mode": self.mode,
            "state": self._state,
            "min_similarity": round(float(self.min_similarity), 4),
            "min_mean_match_similarity": round(float(self.min_mean_match_similarity), 4),
            "s_near_median": round(self.s_near, 4),
            "s_far_quantile": round(self.s_far, 4),
            "far_quantile": self.far_q,
            "near_pairs": self._near_n,
            "far_pairs": self._far_n,
            "aps_per_scan_median": float(np.median(self._aps)) if self._aps else 0.0,
            "keyframe_spacing_m": round(self.keyframe_spacing_m, 3),
            "fixed_min_similarity": self.fixed_similarity,
            "fixed_min_mean_match_similarity": self.fixed_match,
        }
