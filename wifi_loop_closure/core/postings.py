"""The inverted index's storage: postings (keyframe id, rssi) by AP, and the compiled pass that
accumulates a query's per-keyframe statistics (H, sum d^2) from them.

Keyframes are sealed in blocks of `BLOCK` consecutive ids: a block keeps its postings sorted
by AP (then id), with one offset row over the vocabulary, so a query reads, per block, only
the segments of its own APs. The keyframes of the block still being filled (the tail) are
kept in arrival order and scanned against a lookup of the query's APs; the tail holds fewer
than BLOCK keyframes, so that scan is bounded. One numba kernel walks both: no per-AP Python
work and no copies of the postings per query (which, with numpy, cost half the search).

Each keyframe's sum d^2 is added up in the query's AP order, on both paths, as the numpy
version (a bincount over the query's postings concatenated AP by AP) did: the statistics,
hence similarities and candidates, are the same to the last bit.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache
from typing import Any

import numpy as np

from .fingerprint import Fingerprint

# Keyframes per sealed block: large enough that the per-block work of a query (one offset
# lookup per query AP) is small against the postings read, small enough that the tail scan
# (all postings of < BLOCK keyframes) stays a fraction of a dense query.
BLOCK = 256  # at most 256: ids within a block are stored as uint8


def _rssi_type(rssi: np.ndarray) -> type[np.generic]:
    """The narrowest of int8, float32, float64 that holds these values exactly."""
    if len(rssi) == 0 or (
        np.array_equal(np.round(rssi), rssi) and rssi.min() >= -128 and rssi.max() <= 127
    ):
        return np.int8
    return np.float32 if np.array_equal(rssi.astype(np.float32), rssi) else np.float64


def _grow(a: np.ndarray, need: int) -> np.ndarray:
    if need <= len(a):
        return a
    out = np.empty(max(need, 2 * len(a)), dtype=a.dtype)
    out[: len(a)] = a
    return out


class PostingStore:
    """Append-only postings of keyframes 0, 1, 2, ... with their fingerprints' APs and RSSI."""

    def __init__(self) -> None:
        compiled_pass()
        self.vocab: dict[str, int] = {}  # BSSID -> AP id
        # sealed blocks: postings AP-major within each block, as (id - block's first id, rssi).
        # The RSSI in the narrowest type that holds every value so far exactly: int8 for
        # integer dBm (what scanners report), else float32, else float64, widened (exactly)
        # from the first value that needs it. A query reads all its postings, so their size
        # is its memory traffic: 2 bytes a posting instead of int32 + float64's 12.
        self._ids = np.empty(1024, dtype=np.uint8)
        self._rssi: np.ndarray = np.empty(1024, dtype=np.int8)
        self._n = 0
        # per block: its AP offsets start at _ptr[_base[b]], for APs 0.._naps[b]-1 (the
        # vocabulary when it was sealed; later APs have no postings in it)
        self._ptr = np.empty(1024, dtype=np.int64)
        self._nptr = 0
        self._base = np.empty(16, dtype=np.int64)
        self._naps = np.empty(16, dtype=np.int64)
        self._blocks = 0
        # tail: keyframes _blocks * BLOCK .. in arrival order
        self._tail_ap = np.empty(BLOCK * 64, dtype=np.int64)
        self._tail_rssi = np.empty(BLOCK * 64)
        self._tail_off = np.zeros(BLOCK + 1, dtype=np.int64)
        self._tail_kf = 0
        self.keyframes = 0

    def add(self, fp: Fingerprint) -> None:
        vocab = self.vocab
        aps = np.fromiter(
            (vocab.setdefault(b, len(vocab)) for b in fp.bssids), dtype=np.int64, count=len(fp)
        )
        o = int(self._tail_off[self._tail_kf])
        self._tail_ap = _grow(self._tail_ap, o + len(aps))
        self._tail_rssi = _grow(self._tail_rssi, o + len(aps))
        self._tail_ap[o : o + len(aps)] = aps
        self._tail_rssi[o : o + len(aps)] = fp.rssi
        if self._rssi.dtype != np.float64:
            need = _rssi_type(fp.rssi)
            if np.dtype(need).itemsize > self._rssi.dtype.itemsize:
                self._rssi = self._rssi.astype(need)  # exact: widening loses nothing
        self._tail_kf += 1
        self._tail_off[self._tail_kf] = o + len(aps)
        self.keyframes += 1
        if self._tail_kf == BLOCK:
            self._seal()

    def _seal(self) -> None:
        m = int(self._tail_off[self._tail_kf])
        aps = self._tail_ap[:m]
        order = np.argsort(aps, kind="stable")  # AP-major, ids ascending within an AP
        ids = np.repeat(np.arange(self._tail_kf, dtype=np.uint8), np.diff(self._tail_off))
        self._ids = _grow(self._ids, self._n + m)
        self._rssi = _grow(self._rssi, self._n + m)
        self._ids[self._n : self._n + m] = ids[order]
        self._rssi[self._n : self._n + m] = self._tail_rssi[:m][order]
        naps = len(self.vocab)
        ptr = self._n + np.searchsorted(aps[order], np.arange(naps + 1), side="left")
        self._ptr = _grow(self._ptr, self._nptr + naps + 1)
        self._ptr[self._nptr : self._nptr + naps + 1] = ptr
        self._base = _grow(self._base, self._blocks + 1)
        self._naps = _grow(self._naps, self._blocks + 1)
        self._base[self._blocks] = self._nptr
        self._naps[self._blocks] = naps
        self._nptr += naps + 1
        self._n += m
        self._blocks += 1
        self._tail_kf = 0
        self._tail_off[0] = 0

    def accumulate(self, fp: Fingerprint, max_id: int) -> tuple[np.ndarray, np.ndarray, int]:
        """(H, sum d^2) per keyframe 0..max_id against fp (zeros where nothing is shared),
        and the number of postings of fp's APs that were accumulated."""
        n = max_id + 1
        h = np.zeros(n, dtype=np.int64)
        s = np.zeros(n)
        vocab = self.vocab
        known = [(vocab[b], r) for b, r in zip(fp.bssids, fp.rssi.tolist()) if b in vocab]
        if n <= 0 or not known:
            return h, s, 0
        q_ap = np.array([a for a, _ in known], dtype=np.int64)
        q_rssi = np.array([r for _, r in known])
        q_pos = np.full(len(vocab), -1, dtype=np.int64)
        q_pos[q_ap] = np.arange(len(q_ap))
        touched = compiled_pass()(
            q_ap,
            q_rssi,
            q_pos,
            max_id,
            self._blocks,
            self._base,
            self._naps,
            self._ptr,
            self._ids,
            self._rssi,
            self._tail_kf,
            self._tail_off,
            self._tail_ap,
            self._tail_rssi,
            h,
            s,
        )
        return h, s, int(touched)


@cache
def compiled_pass() -> Callable[..., Any]:
    """The compiled `_accumulate`, for the three RSSI layouts. Compiled (or, after the first run of
    an install, loaded from numba's cache) once per process, when the first store is made:
    a live node pays it at start, not at its first eligible keyframe; numba is imported only
    then, so processes that never search (the CLI's help, the tools) do not load it."""
    from numba import njit

    kernel = njit(cache=True, nogil=True)(_accumulate)
    for rssi_type in (np.int8, np.float32, np.float64):
        one, two = np.zeros(1, dtype=np.int64), np.zeros(2, dtype=np.int64)
        kernel(
            one, np.zeros(1), one, 0, 0, one, one, two, np.zeros(1, dtype=np.uint8),
            np.zeros(1, dtype=rssi_type), 0, two, one, np.zeros(1), one.copy(), np.zeros(1),
        )  # fmt: skip
    return kernel


def _accumulate(
    q_ap: np.ndarray,
    q_rssi: np.ndarray,
    q_pos: np.ndarray,
    max_id: int,
    blocks: int,
    base: np.ndarray,
    naps: np.ndarray,
    ptr: np.ndarray,
    ids: np.ndarray,
    rssi: np.ndarray,
    tail_kf: int,
    tail_off: np.ndarray,
    tail_ap: np.ndarray,
    tail_rssi: np.ndarray,
    h: np.ndarray,
    s: np.ndarray,
) -> int:  # pragma: no cover - compiled; its results are tested against the literal search
    touched = 0
    nq = q_ap.shape[0]
    # unsigned indices in the inner loops: numba then skips the negative-index wraparound
    # on every access (a quarter of the pass)
    last = np.uint64(max_id)
    for b in range(blocks):
        if b * BLOCK > max_id:
            return touched
        row = base[b]
        first = np.uint64(b * BLOCK)
        clipped = (b + 1) * BLOCK - 1 > max_id  # only the last block may reach past max_id
        for p in range(nq):
            a = q_ap[p]
            if a >= naps[b]:
                continue
            r = q_rssi[p]
            lo, hi = np.uint64(ptr[row + a]), np.uint64(ptr[row + a + 1])
            if clipped:
                for k in range(lo, hi):
                    i = first + np.uint64(ids[k])
                    if i > last:
                        break
                    d = rssi[k] - r
                    h[i] += 1
                    s[i] += d * d
                    touched += 1
            else:
                for k in range(lo, hi):
                    i = first + np.uint64(ids[k])
                    d = rssi[k] - r
                    h[i] += 1
                    s[i] += d * d
                touched += ptr[row + a + 1] - ptr[row + a]
    scratch = np.zeros(nq)
    tail_first = blocks * BLOCK
    for t in range(tail_kf):
        j = tail_first + t
        if j > max_id:
            break
        found = 0
        for k in range(tail_off[t], tail_off[t + 1]):
            a = tail_ap[k]
            if a < q_pos.shape[0]:
                p = q_pos[a]
                if p >= 0:
                    d = tail_rssi[k] - q_rssi[p]
                    scratch[p] = d * d
                    found += 1
        if found:
            # summed in the query's AP order as on the block path (adding 0.0 is exact)
            acc = 0.0
            for p in range(nq):
                acc += scratch[p]
                scratch[p] = 0.0
            h[j] = found
            s[j] = acc
            touched += found
    return touched
