"""Fingerprint similarity, eq. 3 (geometric, default) and eq. 2 (product).

With L_i, L_j visible APs, H in common and d_n the RSSI difference of common AP n:
  geometric: H/(L_i+L_j-H) * (prod_n exp(-d_n^2 / (2 sigma^2)))^(1/H)
           = H/(L_i+L_j-H) * exp(-sum_n d_n^2 / (2 sigma^2 H))
  product:   H/(L_i+L_j-H) * 1/H * exp(-sum_n d_n^2 / (2 sigma^2))
H = 0 gives 0. Both only need (H, sum d^2, L_i, L_j), which is what the inverted index and
the sparse matrix products below accumulate; the log form avoids underflow of the product.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from .fingerprint import Fingerprint
from .params import SimilarityParams

GEOMETRIC = "geometric"
PRODUCT = "product"
FORMULAS = (GEOMETRIC, PRODUCT)

# RSSI is shifted by this before the sparse products so that the expansion
# (a-b)^2 = a^2 + b^2 - 2ab works on values near 0, keeping cancellation error tiny.
_RSSI_CENTRE_DBM = -60.0


def similarity_from_stats(
    h: np.ndarray | float,
    sumsq: np.ndarray | float,
    li: np.ndarray | float,
    lj: np.ndarray | float,
    sigma: float,
    formula: str = GEOMETRIC,
) -> np.ndarray | float:
    """Vectorised similarity from common count h, sum of squared differences and the sizes;
    a float for scalar inputs, else an array of their broadcast shape."""
    h = np.asarray(h, dtype=float)
    sumsq = np.maximum(np.asarray(sumsq, dtype=float), 0.0)
    union = np.asarray(li, dtype=float) + np.asarray(lj, dtype=float) - h
    with np.errstate(divide="ignore", invalid="ignore"):
        jaccard = np.where(h > 0, h / np.where(union > 0, union, 1.0), 0.0)
        hs = np.where(h > 0, h, 1.0)
        if formula == GEOMETRIC:
            kernel = np.exp(-sumsq / (2.0 * sigma * sigma * hs))
        elif formula == PRODUCT:
            kernel = np.exp(-sumsq / (2.0 * sigma * sigma)) / hs
        else:
            raise ValueError(f"unknown similarity formula {formula!r}; use one of {FORMULAS}")
    out = np.where(h > 0, jaccard * kernel, 0.0)
    return out if out.ndim else float(out)


class SimilarityModel:
    """Sigma and formula from the similarity section; pairwise and matrix similarity."""

    def __init__(
        self,
        params: SimilarityParams = SimilarityParams(),
        *,
        sigma: float | None = None,
        formula: str | None = None,
    ):
        p = params
        self.sigma = float(sigma if sigma is not None else p.sigma_db)
        self.formula = formula if formula is not None else p.formula
        if self.formula not in FORMULAS:
            raise ValueError(f"unknown similarity formula {self.formula!r}; use one of {FORMULAS}")

    def from_stats(
        self,
        h: np.ndarray | float,
        sumsq: np.ndarray | float,
        li: np.ndarray | float,
        lj: np.ndarray | float,
    ) -> np.ndarray | float:
        return similarity_from_stats(h, sumsq, li, lj, self.sigma, self.formula)

    def from_shared_stats(
        self, h: np.ndarray, sumsq: np.ndarray, li: np.ndarray, lj: float
    ) -> np.ndarray:
        """`from_stats` for keyframes that share at least one AP (every h >= 1, so every
        union >= 1 and sum d^2 >= 0): the same operations on the same values, hence the same
        results, without the masks that guard h = 0 (a third of the candidate search's
        formula time at 100k keyframes)."""
        h = h.astype(float)
        union = li.astype(float) + float(lj) - h
        if self.formula == GEOMETRIC:
            kernel = np.exp(-sumsq / (2.0 * self.sigma * self.sigma * h))
        else:
            kernel = np.exp(-sumsq / (2.0 * self.sigma * self.sigma)) / h
        out: np.ndarray = (h / union) * kernel
        return out

    def pair(self, a: Fingerprint, b: Fingerprint) -> float:
        # common APs in a's (sorted) order, by a dict lookup: np.intersect1d on the BSSID
        # strings sorted ~260 of them per call and was the detector's slowest small step
        pos = {bssid: k for k, bssid in enumerate(b.bssids)}
        ia = [k for k, bssid in enumerate(a.bssids) if bssid in pos]
        ib = [pos[a.bssids[k]] for k in ia]
        d = a.rssi[ia] - b.rssi[ib]
        return float(self.from_stats(len(ia), float(d @ d), len(a), len(b)))

    def matrix(
        self, rows: Sequence[Fingerprint], cols: Sequence[Fingerprint] | None = None
    ) -> np.ndarray:
        """Dense len(rows) x len(cols) similarity matrix (cols = rows if omitted)."""
        vocab = Vocabulary()
        a = [vocab.encode(f) for f in rows]
        b = a if cols is None else [vocab.encode(f) for f in cols]
        return self.matrix_encoded(a, b, len(vocab))

    def matrix_encoded(
        self, rows: Sequence[Encoded], cols: Sequence[Encoded], vocab_size: int
    ) -> np.ndarray:
        """As `matrix`, for fingerprints already encoded against one `Vocabulary`."""
        if len(rows) == 0 or len(cols) == 0:
            return np.zeros((len(rows), len(cols)))
        if len(rows) * len(cols) <= _DENSE_MAX_PAIRS:
            return np.asarray(self.from_stats(*_dense_stats(rows, cols)))
        pa, ra = _sparse(rows, vocab_size)
        pb, rb = _sparse(cols, vocab_size)
        h = (pa @ pb.T).toarray()
        sumsq = (
            (ra.multiply(ra) @ pb.T).toarray()
            + (pa @ rb.multiply(rb).T).toarray()
            - 2.0 * (ra @ rb.T).toarray()
        )
        li = np.array([len(e[0]) for e in rows], dtype=float)[:, None]
        lj = np.array([len(e[0]) for e in cols], dtype=float)[None, :]
        return np.asarray(self.from_stats(h, sumsq, li, lj))


Encoded = tuple[np.ndarray, np.ndarray]  # (column ids, rssi - centre)


class Vocabulary:
    """BSSID -> column id, so fingerprints are encoded once and matrices built by numpy."""

    def __init__(self) -> None:
        self._ids: dict[str, int] = {}

    def __len__(self) -> int:
        return len(self._ids)

    def encode(self, fp: Fingerprint) -> Encoded:
        ids = self._ids
        cols = np.fromiter(
            (ids.setdefault(b, len(ids)) for b in fp.bssids), dtype=np.int64, count=len(fp)
        )
        return cols, fp.rssi - _RSSI_CENTRE_DBM


# Up to this many pairs (two 20-keyframe windows: 400) `matrix_encoded` works on dense
# arrays over the union of the two sides' APs only, which is far cheaper than building
# scipy.sparse matrices per call; larger matrices (plots) go the sparse way.
_DENSE_MAX_PAIRS = 4096


def _dense_stats(
    rows: Sequence[Encoded], cols: Sequence[Encoded]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(H, sum d^2, L_rows, L_cols) by dense products over the union vocabulary of both sides."""
    la = np.array([len(e[0]) for e in rows])
    lb = np.array([len(e[0]) for e in cols])
    ids = np.concatenate([e[0] for e in rows] + [e[0] for e in cols])
    vals = np.concatenate([e[1] for e in rows] + [e[1] for e in cols])
    uniq, local = np.unique(ids, return_inverse=True)
    n_a = len(rows)
    owner = np.repeat(np.arange(n_a + len(cols)), np.concatenate([la, lb]))
    pres = np.zeros((n_a + len(cols), len(uniq)))
    rssi = np.zeros_like(pres)
    pres[owner, local] = 1.0
    rssi[owner, local] = vals
    pa, pb, ra, rb = pres[:n_a], pres[n_a:], rssi[:n_a], rssi[n_a:]
    h = pa @ pb.T
    sumsq = (ra * ra) @ pb.T + pa @ (rb * rb).T - 2.0 * (ra @ rb.T)
    return h, sumsq, la[:, None].astype(float), lb[None, :].astype(float)


def _sparse(enc: Sequence[Encoded], vocab_size: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    indptr = np.zeros(len(enc) + 1, dtype=np.int64)
    indptr[1:] = np.cumsum([len(e[0]) for e in enc])
    idx = np.concatenate([e[0] for e in enc])
    data = np.concatenate([e[1] for e in enc])
    shape = (len(enc), max(vocab_size, 1))
    presence = sp.csr_matrix((np.ones(len(idx)), idx, indptr), shape=shape)
    rssi = sp.csr_matrix((data, idx, indptr), shape=shape)
    return presence, rssi
