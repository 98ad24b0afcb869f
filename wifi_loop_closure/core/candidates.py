"""Candidate search over an inverted index AP -> postings (keyframe id, rssi).

For a query fingerprint only the postings of its own APs are touched: they are sliced to the
eligible keyframes, concatenated, and reduced per keyframe id with `np.bincount` into H and
sum d^2, from which both similarity formulas follow. The cost is O(P) in the postings touched
P, plus a zero-filled array over the eligible ids (a memset, no per-keyframe Python work);
no sort, which (as np.unique) was 75 % of the query on a dense floor.
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass

import numpy as np

from .fingerprint import Fingerprint
from .params import DetectionParams
from .similarity import SimilarityModel

# Candidates are ranked by similarity rounded to this many decimals, ties going to the older
# keyframe. Equal scores computed along different paths (numpy's vectorised exp vs the scalar
# one, which can differ in the last bit depending on an element's SIMD lane) then rank alike.
RANK_DECIMALS = 12


class _Postings:
    """Growable (id, rssi) arrays; ids are appended in increasing order."""

    __slots__ = ("ids", "rssi", "n")

    def __init__(self) -> None:
        self.ids = np.empty(4, dtype=np.int64)
        self.rssi = np.empty(4, dtype=float)
        self.n = 0

    def append(self, kf_id: int, rssi: float) -> None:
        if self.n == len(self.ids):
            self.ids = np.resize(self.ids, 2 * self.n)
            self.rssi = np.resize(self.rssi, 2 * self.n)
        self.ids[self.n] = kf_id
        self.rssi[self.n] = rssi
        self.n += 1

    def upto(self, max_id: int) -> tuple[np.ndarray, np.ndarray]:
        if self.n == 0 or self.ids[self.n - 1] <= max_id:  # all of it (a full row)
            return self.ids[: self.n], self.rssi[: self.n]
        m = int(np.searchsorted(self.ids[: self.n], max_id, side="right"))
        return self.ids[:m], self.rssi[:m]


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
        self._postings: dict[str, _Postings] = {}
        self._travelled: list[float] = []
        self._sizes = np.zeros(64, dtype=float)  # L per keyframe, grown by doubling
        self.postings_touched = 0  # running total, for benchmarks
        self._buf_ids = np.empty(0, dtype=np.int64)  # scratch of _scores, grown as needed
        self._buf_d2 = np.empty(0)

    def __len__(self) -> int:
        return len(self._travelled)

    def add(self, kf_id: int, travelled_m: float, fp: Fingerprint) -> None:
        if kf_id != len(self._travelled):
            raise ValueError(
                f"keyframe id {kf_id} added out of sequence (expected {len(self._travelled)})"
            )
        if self._travelled and travelled_m < self._travelled[-1]:
            raise ValueError("travelled distance must not decrease between keyframes")
        for b, r in zip(fp.bssids, fp.rssi.tolist()):
            post = self._postings.get(b)
            if post is None:
                post = self._postings[b] = _Postings()
            post.append(kf_id, r)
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
        parts, total = [], 0
        for b, r in zip(fp.bssids, fp.rssi.tolist()):
            post = self._postings.get(b)
            if post is None:
                continue
            ids, rssi = post.upto(max_id)
            if len(ids):
                parts.append((ids, rssi, r))
                total += len(ids)
        if not parts:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        if total > len(self._buf_ids):
            self._buf_ids = np.empty(2 * total, dtype=np.int64)
            self._buf_d2 = np.empty(2 * total)
        # copied into reused buffers (no fresh multi-MB arrays and their page faults per
        # query), the differences squared in one pass: half the cost of concatenating parts
        ids, d2 = self._buf_ids[:total], self._buf_d2[:total]
        o = 0
        for part_ids, rssi, r in parts:
            e = o + len(part_ids)
            ids[o:e] = part_ids
            np.subtract(rssi, r, out=d2[o:e])
            o = e
        np.square(d2, out=d2)
        self.postings_touched += total
        h_all = np.bincount(ids, minlength=max_id + 1)
        owners = np.flatnonzero(h_all)
        h = h_all[owners]
        sumsq = np.bincount(ids, weights=d2, minlength=max_id + 1)[owners]
        sims = self.similarity.from_stats(h, sumsq, self._sizes[owners], len(fp))
        return owners, np.asarray(sims, dtype=float)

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
