"""How well the similarity separates true revisits from look-alikes, under AP weightings and
reading filters learned from the run's own keyframes (issue 10, buildings with many APs).

A weighting gives every AP a weight w_a >= 0; eq. 3 then counts weights instead of APs:

    H_w = sum of w_a over the common APs,  L_w = sum of w_a over a fingerprint's APs,
    sim = H_w / (L_i,w + L_j,w - H_w) * exp(-sum_common w_a d_a^2 / (2 sigma^2 H_w))

With every w_a = 1 this is eq. 3 exactly (`SimilarityModel`). The weightings, all from the
session's own keyframes (no ground truth), are in `WEIGHTINGS`; the reading filters (a floor
from the run's own RSSI distribution, the strongest N of a scan) in `FILTERS`.

Three figures per session, from the ground truth at the keyframes:
- pair AUC: true pairs (< 3 m, >= min travel apart) against far pairs (> 10 m);
- window AUC: the weak-match statistic of the verifier (mean over the rows of window i of the
  mean of their k best similarities in window j) of windows centred on true pairs, against
  windows centred on the *look-alikes*: far pairs in the top 1 % of the far pairs' similarity
  (the ones that become candidates);
- match accuracy: on true windows, for every row of window i whose place window j passes
  within 3 m, the distance from it to its most similar keyframe of window j (what the rigid
  fit is built from).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.stats import rankdata

from wifi_loop_closure.core.fingerprint import Fingerprint

_RSSI_CENTRE_DBM = -60.0


@dataclass(frozen=True)
class Encoded:
    """Keyframes as dense (n, V) arrays over the session's vocabulary."""

    presence: np.ndarray  # 1 where the keyframe hears the AP
    rssi: np.ndarray  # dBm - centre where heard, 0 elsewhere

    @property
    def heard_by(self) -> np.ndarray:
        """Keyframes hearing each AP (its document frequency)."""
        return self.presence.sum(axis=0)


def encode(fingerprints: Sequence[Fingerprint]) -> Encoded:
    vocab: dict[str, int] = {}
    rows, cols, vals = [], [], []
    for k, fp in enumerate(fingerprints):
        for b, r in zip(fp.bssids, fp.rssi.tolist()):
            rows.append(k)
            cols.append(vocab.setdefault(b, len(vocab)))
            vals.append(r)
    n, v = len(fingerprints), max(len(vocab), 1)
    presence, rssi = np.zeros((n, v)), np.zeros((n, v))
    presence[rows, cols] = 1.0
    rssi[rows, cols] = np.asarray(vals, dtype=float) - _RSSI_CENTRE_DBM
    return Encoded(presence, rssi)


def weighted_similarity(enc: Encoded, weights: np.ndarray, sigma: float = 8.0) -> np.ndarray:
    """(n, n) eq. 3 with AP weights (module doc); symmetric, in [0, 1]."""
    p, r = enc.presence, enc.rssi
    pw = p * weights
    h = pw @ p.T
    size = pw.sum(axis=1)
    sumsq = (r * r * weights) @ p.T + pw @ (r * r).T - 2.0 * (r * weights) @ r.T
    sumsq = np.maximum((sumsq + sumsq.T) / 2.0, 0.0)  # exact symmetry despite rounding
    h = (h + h.T) / 2.0
    shared = h > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        union = size[:, None] + size[None, :] - h
        jaccard = np.where(shared, h / np.where(union > 0, union, 1.0), 0.0)
        kernel = np.exp(-sumsq / (2.0 * sigma * sigma * np.where(shared, h, 1.0)))
    return np.clip(np.where(shared, jaccard * kernel, 0.0), 0.0, 1.0)


# ------------------------------------------------------------------ weightings and filters
def _uniform(enc: Encoded) -> np.ndarray:
    return np.ones(enc.presence.shape[1])


def _idf(enc: Encoded) -> np.ndarray:
    """log((n + 1) / (df + 1)): an AP heard by every keyframe weighs ~0."""
    n = enc.presence.shape[0]
    return np.log((n + 1.0) / (enc.heard_by + 1.0))


def _idf2(enc: Encoded) -> np.ndarray:
    return _idf(enc) ** 2


def _not_ubiquitous(enc: Encoded) -> np.ndarray:
    """0 for APs heard by more than a quarter of the keyframes, else 1."""
    return (enc.heard_by <= 0.25 * enc.presence.shape[0]).astype(float)


WEIGHTINGS: dict[str, Callable[[Encoded], np.ndarray]] = {
    "none": _uniform,
    "idf": _idf,
    "idf2": _idf2,
    "not_ubiquitous": _not_ubiquitous,
}


def _keep(enc: Encoded, keep: np.ndarray) -> Encoded:
    keep = keep & (enc.presence > 0)
    return Encoded(enc.presence * keep, enc.rssi * keep)


def _dbm(enc: Encoded) -> np.ndarray:
    return np.where(enc.presence > 0, enc.rssi + _RSSI_CENTRE_DBM, -np.inf)


def _above_run_median(enc: Encoded) -> Encoded:
    """Readings weaker than the median reading of the whole run are dropped."""
    dbm = _dbm(enc)
    return _keep(enc, dbm >= np.median(dbm[enc.presence > 0]))


def _strongest(n: int) -> Callable[[Encoded], Encoded]:
    def cut(enc: Encoded) -> Encoded:
        dbm = _dbm(enc)
        k = min(n, dbm.shape[1])
        kth = -np.sort(-dbm, axis=1)[:, k - 1]
        return _keep(enc, dbm >= kth[:, None])

    return cut


FILTERS: dict[str, Callable[[Encoded], Encoded]] = {
    "above_run_median": _above_run_median,
    "strongest60": _strongest(60),
    "strongest30": _strongest(30),
}


def variant_matrix(enc: Encoded, variant: str, sigma: float = 8.0) -> np.ndarray:
    """The similarity matrix of a variant: a weighting, a filter, `filter+weighting`, or
    `sigma=S` (eq. 3 with another RSSI width)."""
    if variant.startswith("sigma="):
        return weighted_similarity(enc, _uniform(enc), float(variant.split("=", 1)[1]))
    weighting = "none"
    if "+" in variant:
        variant, weighting = variant.split("+", 1)
    if variant in FILTERS:
        enc = FILTERS[variant](enc)
    elif variant in WEIGHTINGS:
        weighting = variant if weighting == "none" else weighting
    else:
        raise ValueError(f"unknown variant {variant!r}; use {sorted(WEIGHTINGS) + sorted(FILTERS)}")
    return weighted_similarity(enc, WEIGHTINGS[weighting](enc), sigma)


# ------------------------------------------------------------------ the figures
def auc(positive: np.ndarray, negative: np.ndarray) -> float:
    """P(a positive scores above a negative), ties half."""
    if len(positive) == 0 or len(negative) == 0:
        return float("nan")
    r = rankdata(np.concatenate([positive, negative]))
    n1, n0 = len(positive), len(negative)
    return float((r[:n1].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def _windows(i: int, j: int, n: int, size: int) -> tuple[range, range]:
    wj = range(max(j - size // 2, 0), min(j - size // 2 + size, n))
    wi = range(max(i - size // 2, 0), min(i - size // 2 + size, n))
    return range(wi.start, min(wi.stop, wj.start)), wj


def window_match_similarity(s: np.ndarray, i: int, j: int, size: int = 20, k: int = 2) -> float:
    """The verifier's weak-match statistic for the windows centred on i < j (NaN when window
    i is empty): mean over its rows of the mean of their k best similarities in window j."""
    wi, wj = _windows(i, j, len(s), size)
    if len(wi) == 0 or len(wj) == 0:
        return float("nan")
    block = s[wi.start : wi.stop, wj.start : wj.stop]
    top = -np.sort(-block, axis=1)[:, : min(k, block.shape[1])]
    used = np.count_nonzero(top > 0, axis=1)
    has = used > 0
    if not has.any():
        return 0.0
    return float((top[has].sum(axis=1) / used[has]).mean())


def match_errors(s: np.ndarray, i: int, j: int, gt_xy: np.ndarray, size: int = 20) -> np.ndarray:
    """Ground-truth distance from each overlapping row of window i to its most similar
    keyframe of window j (rows whose place window j does not pass within 3 m are left out)."""
    wi, wj = _windows(i, j, len(s), size)
    if len(wi) == 0:
        return np.zeros(0)
    rows = np.arange(wi.start, wi.stop)
    best = wj.start + np.argmax(s[wi.start : wi.stop, wj.start : wj.stop], axis=1)
    d = np.linalg.norm(gt_xy[rows][:, None, :] - gt_xy[wj.start : wj.stop][None, :, :], axis=2)
    overlapping = d.min(axis=1) < 3.0
    return np.linalg.norm(gt_xy[rows] - gt_xy[best], axis=1)[overlapping]


@dataclass(frozen=True)
class Separation:
    true_pairs: int
    far_pairs: int
    pair_auc: float
    window_auc: float  # true windows against look-alike windows
    window_true_median: float
    window_lookalike_median: float
    match_error_median_m: float
    match_within_3m: float  # share of overlapping rows matched within 3 m


def separation(
    s: np.ndarray,
    gt_xy: np.ndarray,
    travelled_m: np.ndarray,
    *,
    min_travel_m: float = 50.0,
    near_m: float = 3.0,
    far_m: float = 10.0,
    window: int = 20,
    k: int = 2,
    sample: int = 300,
    seed: int = 0,
) -> Separation | None:
    """The three figures of the module doc for one session's similarity matrix; None when
    the session has no true pair. At most `sample` windows of each kind (seeded)."""
    n = len(s)
    ok = np.isfinite(gt_xy).all(axis=1)
    iu, ju = np.triu_indices(n, 1)
    eligible = (travelled_m[ju] - travelled_m[iu] >= min_travel_m) & ok[iu] & ok[ju]
    dist = np.full(len(iu), np.nan)
    dist[eligible] = np.linalg.norm(gt_xy[iu[eligible]] - gt_xy[ju[eligible]], axis=1)
    true_pairs = np.flatnonzero(eligible & (dist < near_m))
    far_pairs = np.flatnonzero(eligible & (dist > far_m))
    if len(true_pairs) == 0 or len(far_pairs) == 0:
        return None
    pair_s = s[iu, ju]
    lookalike = far_pairs[pair_s[far_pairs] >= np.quantile(pair_s[far_pairs], 0.99)]
    rng = np.random.default_rng(seed)
    tw = rng.choice(true_pairs, min(sample, len(true_pairs)), replace=False)
    fw = rng.choice(lookalike, min(sample, len(lookalike)), replace=False)

    def stats(pairs: np.ndarray) -> np.ndarray:
        v = np.array([window_match_similarity(s, iu[p], ju[p], window, k) for p in pairs])
        return v[np.isfinite(v)]

    wt, wf = stats(tw), stats(fw)
    errs = np.concatenate([match_errors(s, iu[p], ju[p], gt_xy, window) for p in tw])
    return Separation(
        true_pairs=len(true_pairs),
        far_pairs=len(far_pairs),
        pair_auc=auc(pair_s[true_pairs], pair_s[far_pairs]),
        window_auc=auc(wt, wf),
        window_true_median=float(np.median(wt)) if len(wt) else float("nan"),
        window_lookalike_median=float(np.median(wf)) if len(wf) else float("nan"),
        match_error_median_m=float(np.median(errs)) if len(errs) else float("nan"),
        match_within_3m=float(np.mean(errs < 3.0)) if len(errs) else float("nan"),
    )
