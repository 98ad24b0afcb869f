"""Candidate search over an inverted index AP -> postings (keyframe id, rssi).

For a query fingerprint only the postings of its own APs are touched: a compiled pass
(core/postings.py) reduces them per keyframe id into H and sum d^2, from which both
similarity formulas follow. The cost is O(P) in the postings touched P, plus zero-filled
arrays over the eligible ids (a memset, no per-keyframe Python work); the result is the
exhaustive search's, exactly (no posting is skipped).
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from .fingerprint import Fingerprint
from .params import DetectionParams
from .postings import PostingStore
from .similarity import SimilarityModel

# Candidates are ranked by similarity rounded to this many decimals, ties going to the older
# keyframe. Equal scores computed along different paths (numpy's vectorised exp vs the scalar
# one, which can differ in the last bit depending on an element's SIMD lane) then rank alike.
RANK_DECIMALS = 12


@dataclass(frozen=True)
class Candidates:
    ids: np.ndarray  # keyframe ids, best first
    similarities: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


class CandidateIndex:
    """Keyframe fingerprints indexed by AP; keyframes must be added with ids 0, 1, 2, ..."""

    def __init__(
        self, params: DetectionParams = DetectionParams(), similarity: SimilarityModel | None = None
    ):
        p = params
        self.min_distance_m = p.min_accumulated_distance_m
        self.min_similarity = p.min_similarity
        self.max_candidates = p.max_candidates
        self.similarity = similarity or SimilarityModel()
        self._postings = PostingStore()
        self._travelled: list[float] = []
        self._sizes = np.zeros(64, dtype=float)  # L per keyframe, grown by doubling
        self.postings_touched = 0  # running total, for benchmarks

    def __len__(self) -> int:
        return len(self._travelled)

    def add(self, kf_id: int, travelled_m: float, fp: Fingerprint) -> None:
        if kf_id != len(self._travelled):
            raise ValueError(
                f"keyframe id {kf_id} added out of sequence (expected {len(self._travelled)})"
            )
        if self._travelled and travelled_m < self._travelled[-1]:
            raise ValueError("travelled distance must not decrease between keyframes")
        self._postings.add(fp)
        if kf_id == len(self._sizes):
            self._sizes = np.resize(self._sizes, 2 * len(self._sizes))
        self._sizes[kf_id] = len(fp)
        self._travelled.append(float(travelled_m))

    def last_eligible_id(self, travelled_m: float) -> int:
        """Highest id with travelled distance <= travelled_m - min distance (-1 if none)."""
        return bisect_right(self._travelled, travelled_m - self.min_distance_m) - 1

    def scores(self, fp: Fingerprint, max_id: int) -> tuple[np.ndarray, np.ndarray]:
        """(ids, similarities) of every keyframe <= max_id sharing an AP with fp (ids sorted)."""
        return self._scores(fp, max_id)

    def row(self, fp: Fingerprint, max_id: int) -> np.ndarray:
        """Dense similarities of fp to keyframes 0..max_id (a row of the similarity matrix)."""
        return dense_row(*self._scores(fp, max_id), max_id + 1)

    def _scores(self, fp: Fingerprint, max_id: int) -> tuple[np.ndarray, np.ndarray]:
        if max_id < 0 or len(fp) == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        h_all, sumsq_all, touched = self._postings.accumulate(fp, max_id)
        self.postings_touched += touched
        owners = np.flatnonzero(h_all)
        h, sumsq = h_all[owners], sumsq_all[owners]
        sims = self.similarity.from_shared_stats(h, sumsq, self._sizes[owners], len(fp))
        return owners, sims

    def query(self, fp: Fingerprint, travelled_m: float) -> Candidates:
        """Eligible keyframes with similarity >= min_similarity, best first, capped."""
        return self.select(*self.scores(fp, self.last_eligible_id(travelled_m)))

    def select(self, ids: np.ndarray, sims: np.ndarray) -> Candidates:
        """The candidates among scored keyframes: >= min_similarity, best first, capped."""
        keep = sims >= self.min_similarity
        ids, sims = ids[keep], sims[keep]
        order = np.lexsort((ids, -np.round(sims, RANK_DECIMALS)))[: self.max_candidates]
        return Candidates(ids[order], sims[order])

    def best_similarity(self, fp: Fingerprint, travelled_m: float) -> float:
        """Highest similarity to any eligible keyframe (0 if none): for offline plots."""
        _, sims = self.scores(fp, self.last_eligible_id(travelled_m))
        return float(sims.max()) if len(sims) else 0.0


def dense_row(ids: np.ndarray, sims: np.ndarray, n: int) -> np.ndarray:
    """Scatter sparse (ids, similarities) into a dense row of length n (zeros elsewhere)."""
    out = np.zeros(n)
    out[ids] = sims
    return out
