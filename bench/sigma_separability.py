"""How well does the fingerprint similarity separate same-place from far-place scans?

Real data: MS ILC 2020 site1_F1 / site2_F1 (ground truth interpolated between waypoints).
Pairs come from different traces only; "same place" = ground truth < --near m apart, "far" =
> --far m. For each sigma and formula it prints the AUC (probability that a same-place pair
scores higher than a far pair) and the share of same/far pairs at or above the candidate
threshold detection.min_similarity; also the spread of one AP's RSSI difference between
same-place scans, the quantity sigma models.

    .venv/bin/python bench/sigma_separability.py [--floor site1_F1] [--max-age 2.5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.stats import rankdata

from wifi_loop_closure.core.fingerprint import FingerprintFilter
from wifi_loop_closure.core.similarity import SimilarityModel
from wifi_loop_closure.core.types import AccessPointReading
from wifi_loop_closure.dataloaders.base import LoaderStats
from wifi_loop_closure.dataloaders.ms_ilc import floor_dir, read_trace
from wifi_loop_closure.params import Config

SHARED = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "ms_ilc2020"


def load(floor: str, max_age_s: float):
    filt = FingerprintFilter(Config({"fingerprint.max_age_s": max_age_s}).section("fingerprint"))
    stats = LoaderStats()
    fps, pos, trace = [], [], []
    for k, path in enumerate(sorted(floor_dir(SHARED, floor).glob("*.txt.gz"))):
        tr = read_trace(path, stats)
        if tr is None:
            continue
        wp = tr.waypoints
        for t in np.unique(tr.wifi_t_ms):
            if not wp[0, 0] <= t <= wp[-1, 0]:
                continue
            rows = np.flatnonzero(tr.wifi_t_ms == t)
            readings = [
                AccessPointReading(
                    tr.wifi_bssid[i],
                    float(tr.wifi_rssi[i]),
                    age_s=(t - tr.wifi_last_seen_ms[i]) / 1000.0,
                )
                for i in rows
            ]
            fp = filt.build(t / 1000.0, readings)
            if fp is None:
                continue
            fps.append(fp)
            pos.append((np.interp(t, wp[:, 0], wp[:, 1]), np.interp(t, wp[:, 0], wp[:, 2])))
            trace.append(k)
    return fps, np.array(pos), np.array(trace), filt.counters


def auc(pos_scores: np.ndarray, neg_scores: np.ndarray) -> float:
    r = rankdata(np.concatenate([pos_scores, neg_scores]))
    n1, n0 = len(pos_scores), len(neg_scores)
    return float((r[:n1].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--floor", default="site1_F1")
    ap.add_argument("--max-age", type=float, default=2.5)
    ap.add_argument("--near", type=float, default=3.0)
    ap.add_argument("--far", type=float, default=15.0)
    ap.add_argument("--threshold", type=float, default=Config()["detection.min_similarity"])
    args = ap.parse_args()
    fps, pos, trace, counters = load(args.floor, args.max_age)
    n = len(fps)
    dist = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    iu = np.triu_indices(n, 1)
    other = trace[iu[0]] != trace[iu[1]]
    d = dist[iu][other]
    near, far = d < args.near, d > args.far
    aps = np.array([len(f) for f in fps])
    print(
        f"{args.floor}: {n} fingerprints (max_age {args.max_age} s), median {np.median(aps):.0f} "
        f"APs; {near.sum()} same-place and {far.sum()} far pairs; "
        f"stale readings dropped: {counters.get('stale', 0)} of {counters['readings_in']}"
    )

    # spread of one AP's RSSI difference at one place (what sigma models)
    diffs = []
    pairs = np.flatnonzero(near)
    ii, jj = iu[0][other][pairs], iu[1][other][pairs]
    for a, b in zip(ii[:3000], jj[:3000]):
        _, ia, ib = np.intersect1d(fps[a].bssids, fps[b].bssids, return_indices=True)
        diffs.append(fps[a].rssi[ia] - fps[b].rssi[ib])
    diffs = np.concatenate(diffs)
    print(
        f"same-place RSSI difference of one AP: std {diffs.std():.1f} dB, "
        f"robust std (1.4826 MAD) {1.4826 * np.median(np.abs(diffs - np.median(diffs))):.1f} dB, "
        f"rms/sqrt2 {np.sqrt(np.mean(diffs**2) / 2):.1f} dB (n={len(diffs)})"
    )
    print(f"{'formula':9} {'sigma':>5} {'AUC':>6} {'near>=thr':>9} {'far>=thr':>9}")
    for formula in ("geometric", "product"):
        for sigma in (2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 16.0, 24.0, 1e6):
            m = SimilarityModel(sigma=sigma, formula=formula)
            s = m.matrix(fps)[iu][other]
            print(
                f"{formula:9} {sigma:5.0f} {auc(s[near], s[far]):6.3f} "
                f"{np.mean(s[near] >= args.threshold):9.3f} "
                f"{np.mean(s[far] >= args.threshold):9.4f}"
            )


if __name__ == "__main__":
    main()
