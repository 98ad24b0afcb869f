"""PNG plots of a processed run: trajectories with closures, similarity matrix with the
closures and ground-truth revisits, best similarity over time, position error over time.
Inputs are plain arrays; figures are drawn with matplotlib's Agg canvas directly (no pyplot
state, so it works headless and inside other programs).

Separate traces (a new session, or a stretch without ground truth between two keyframes,
such as the unrecorded gap between two dataset traces) are never joined by a line: see
`trace_breaks`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from scipy import sparse

from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.similarity import SimilarityModel, Vocabulary
from wifi_loop_closure.eval.params import EvaluationParams

TRUE_COLOR, FALSE_COLOR, UNKNOWN_COLOR = "#2ca02c", "#d62728", "#ff7f0e"
GT_COLOR, ODOM_COLOR, OPT_COLOR = "0.6", "#1f77b4", "#9467bd"
MAX_MATRIX_PIXELS = 1200  # larger matrices are shown block-max pooled
MAX_REVISIT_DOTS = 20000  # ground-truth revisit pairs drawn on the matrix (evenly thinned)
GAP_FACTOR = 10.0  # without ground truth: a keyframe gap this many times the median breaks


def trace_breaks(
    stamps: np.ndarray,
    gt_stamps: np.ndarray | None = None,
    gt_max_gap_s: float = EvaluationParams.gt_max_gap_s,
    sessions: np.ndarray | None = None,
) -> np.ndarray:
    """Bool per keyframe: a new trace starts here (never at 0). A trace ends where the session
    changes, or where the ground truth has a gap longer than `gt_max_gap_s` between two
    keyframes (nothing was recorded there); without ground truth, at a keyframe gap more than
    GAP_FACTOR times the median one."""
    t = np.asarray(stamps, dtype=float)
    out = np.zeros(len(t), dtype=bool)
    if len(t) < 2:
        return out
    if sessions is not None:
        sess = np.asarray(sessions)
        out[1:] |= sess[1:] != sess[:-1]
    g = None if gt_stamps is None else np.asarray(gt_stamps, dtype=float)
    if g is not None and len(g) > 1:
        starts = g[:-1][np.diff(g) > gt_max_gap_s]  # last sample before each gap
        n_before = np.searchsorted(starts, t, side="left")
        out[1:] |= n_before[1:] > n_before[:-1]
        outside = (t < g[0] - gt_max_gap_s) | (t > g[-1] + gt_max_gap_s)
        out[1:] |= outside[1:] != outside[:-1]
    else:
        dt = np.diff(t)
        med = float(np.median(dt)) if len(dt) else 0.0
        out[1:] |= dt > GAP_FACTOR * max(med, 1e-9)
    return out


def _broken(values: np.ndarray, breaks: np.ndarray | None) -> np.ndarray:
    """`values` (N, ...) with a NaN row inserted before each break, so a line stops there."""
    v = np.asarray(values, dtype=float)
    if breaks is None or not np.any(breaks):
        return v
    idx = np.flatnonzero(breaks)
    return np.insert(v, idx, np.nan, axis=0)


def _limits(*arrays: np.ndarray | None) -> tuple[tuple[float, float], tuple[float, float]]:
    """Equal-aspect-friendly x/y limits covering every finite point, 5% margin."""
    pts = np.concatenate(
        [np.asarray(a, dtype=float).reshape(-1, 2) for a in arrays if a is not None]
        or [np.zeros((0, 2))]
    )
    pts = pts[np.isfinite(pts).all(axis=1)]
    if not len(pts):
        return (-1.0, 1.0), (-1.0, 1.0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    half = max(float((hi - lo).max()) / 2 * 1.05, 1.0)
    mid = (lo + hi) / 2
    return (mid[0] - half, mid[0] + half), (mid[1] - half, mid[1] + half)


def _save(fig: Figure, out_png: str | Path) -> Path:
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(out, dpi=110)
    return out


def _edge_lines(xy: np.ndarray, edges: np.ndarray) -> np.ndarray:
    return np.stack([xy[edges[:, 0], :2], xy[edges[:, 1], :2]], axis=1)


def plot_trajectories(
    out_png: str | Path,
    odom_xy: np.ndarray,
    opt_xy: np.ndarray | None,
    gt_xy: np.ndarray | None = None,
    edges: np.ndarray | None = None,
    edge_is_true: np.ndarray | None = None,
    title: str = "",
    breaks: np.ndarray | None = None,
) -> Path:
    """Two panels with the same axes: odometry (before) and optimised (after) keyframe
    positions, ground truth (NaN rows skipped) in grey, and loop-closure edges drawn above the
    paths between the keyframes' positions of that panel. `edges` (M, 2) are row indices into
    the keyframe arrays; edges are green when true, red when false, orange when unknown
    (`edge_is_true` None). `breaks` (bool per keyframe, see `trace_breaks`): no line joins
    a keyframe to the one before it there."""
    odom_xy = np.asarray(odom_xy, dtype=float).reshape(-1, 2)
    panels = [("before: odometry", odom_xy, ODOM_COLOR)]
    if opt_xy is not None:
        panels.append(
            ("after: optimised", np.asarray(opt_xy, dtype=float).reshape(-1, 2), OPT_COLOR)
        )
    edges = (
        np.zeros((0, 2), dtype=int)
        if edges is None
        else np.asarray(edges, dtype=int).reshape(-1, 2)
    )
    if edge_is_true is None:
        colors = [UNKNOWN_COLOR] * len(edges)
    else:
        colors = np.where(np.asarray(edge_is_true, dtype=bool), TRUE_COLOR, FALSE_COLOR).tolist()
    fig = Figure(figsize=(6.2 * len(panels), 6.0))
    xlim, ylim = _limits(gt_xy, *(xy for _, xy, _ in panels))
    for k, (name, xy, color) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), k + 1)
        if gt_xy is not None:
            g = _broken(np.asarray(gt_xy, dtype=float).reshape(-1, 2), breaks)
            ax.plot(
                g[:, 0], g[:, 1], color=GT_COLOR, lw=2.2, alpha=0.6, label="ground truth", zorder=1
            )
        b = _broken(xy, breaks)
        ax.plot(b[:, 0], b[:, 1], color=color, lw=1.0, label=name.split(": ")[1], zorder=2)
        if len(xy):
            ax.plot(*xy[0], "k^", ms=7, label="start", zorder=5)
        if len(edges):
            ax.add_collection(
                LineCollection(_edge_lines(xy, edges), colors=colors, lw=1.4, alpha=0.95, zorder=4)
            )
        if edge_is_true is None:
            ax.plot([], [], color=UNKNOWN_COLOR, label=f"{len(edges)} loop closures")
        else:
            n_true = int(np.sum(edge_is_true))
            ax.plot([], [], color=TRUE_COLOR, label=f"{n_true} true loop closures")
            ax.plot([], [], color=FALSE_COLOR, label=f"{len(edges) - n_true} false loop closures")
        ax.set_title(name)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, lw=0.3)
        ax.legend(loc="best", fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, out_png)


def _pooled(matrix, max_pixels: int) -> tuple[np.ndarray, int]:
    """Block-max pooled dense image of a dense or scipy.sparse square matrix."""
    n = matrix.shape[0]
    block = max(1, int(np.ceil(n / max_pixels)))
    m = -(-n // block)
    if sparse.issparse(matrix):
        coo = matrix.tocoo()
        img = np.zeros((m, m))
        np.maximum.at(img, (coo.row // block, coo.col // block), coo.data)
        return img, block
    dense = np.nan_to_num(np.asarray(matrix, dtype=float), nan=0.0)
    if block == 1:
        return dense, 1
    pad = m * block - n
    dense = np.pad(dense, ((0, pad), (0, pad)))
    return dense.reshape(m, block, m, block).max(axis=(1, 3)), block


@dataclass(frozen=True)
class PooledMatrix:
    """A square n x n matrix already block-max pooled into `image` (blocks of `block`)."""

    image: np.ndarray
    block: int
    n: int


def pooled_similarity(
    fingerprints: Sequence[Fingerprint],
    cfg: Config | None = None,
    max_pixels: int = MAX_MATRIX_PIXELS,
    chunk_rows: int = 256,
) -> PooledMatrix:
    """The fingerprints' pairwise similarity matrix, block-max pooled as `plot_similarity_matrix`
    shows it, computed a band of rows at a time over the lower triangle: memory grows with
    n x chunk_rows, not n^2 (the full matrix at 4 000 keyframes took ~880 MB with its
    temporaries), and half the pairs are computed."""
    n = len(fingerprints)
    block = max(1, int(np.ceil(n / max_pixels)))
    m = -(-n // block)
    model = SimilarityModel((cfg or Config()).section("similarity"))
    vocab = Vocabulary()
    enc = [vocab.encode(f) for f in fingerprints]
    img = np.zeros((m, m))
    step = block * max(1, chunk_rows // block)  # bands aligned with the pooling blocks
    for start in range(0, n, step):
        # The similarity is symmetric: each band needs the columns up to its own end only
        # (half the pairs); the upper triangle is mirrored below.
        end = min(start + step, n)
        band = model.matrix_encoded(enc[start:end], enc[:end], len(vocab))
        band = np.nan_to_num(band, nan=0.0)
        rb, cb = -(-(end - start) // block), -(-end // block)
        band = np.pad(band, ((0, rb * block - (end - start)), (0, cb * block - end)))
        r0 = start // block
        img[r0 : r0 + rb, :cb] = band.reshape(rb, block, cb, block).max(axis=(1, 3))
    return PooledMatrix(np.maximum(img, img.T), block, n)


def plot_similarity_matrix(
    out_png: str | Path,
    similarity,
    title: str = "",
    closures: np.ndarray | None = None,
    closure_is_true: np.ndarray | None = None,
    revisits: np.ndarray | None = None,
) -> Path:
    """Keyframe x keyframe similarity (dense array or scipy.sparse; missing = 0), with, in
    the lower triangle (row = the later keyframe), the ground-truth revisit pairs
    (`revisits` (K, 2) earlier, later) as small cyan dots and the accepted closures
    (`closures` (M, 2) from, to) as rings, green/red when `closure_is_true` says true/false,
    orange when unknown. Pair coordinates are in matrix index units. `similarity` may also
    be a `PooledMatrix` (`pooled_similarity`), which long runs use to bound memory."""
    if isinstance(similarity, PooledMatrix):
        img, block, n = similarity.image, similarity.block, similarity.n
    else:
        if similarity.ndim != 2 or similarity.shape[0] != similarity.shape[1]:
            raise ValueError(f"similarity must be a square matrix, got shape {similarity.shape}")
        img, block = _pooled(similarity, MAX_MATRIX_PIXELS)
        n = similarity.shape[0]
    fig = Figure(figsize=(6.6, 5.6))
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(
        img,
        origin="upper",
        cmap="magma",
        vmin=0.0,
        vmax=1.0,
        extent=(-0.5, n - 0.5, n - 0.5, -0.5),
        interpolation="nearest",
    )
    fig.colorbar(im, ax=ax, label="similarity")
    if revisits is not None and len(revisits):
        r = np.asarray(revisits, dtype=float).reshape(-1, 2)
        r = r[np.linspace(0, len(r) - 1, min(len(r), MAX_REVISIT_DOTS)).astype(int)]
        ax.plot(r[:, 0], r[:, 1], ".", ms=1.5, color="#17becf", alpha=0.7, zorder=2)
        ax.plot([], [], "s", ms=4, color="#17becf", label="ground-truth revisits")
    if closures is not None and len(closures):
        c = np.asarray(closures, dtype=float).reshape(-1, 2)
        if closure_is_true is None:
            ax.plot(
                c[:, 0],
                c[:, 1],
                "o",
                mfc="none",
                ms=6,
                color=UNKNOWN_COLOR,
                zorder=3,
                label=f"{len(c)} closures",
            )
        else:
            t = np.asarray(closure_is_true, dtype=bool)
            for mask, color, what in ((t, TRUE_COLOR, "true"), (~t, FALSE_COLOR, "false")):
                ax.plot(
                    c[mask, 0],
                    c[mask, 1],
                    "o",
                    mfc="none",
                    ms=6,
                    mew=1.3,
                    color=color,
                    zorder=3,
                    label=f"{int(mask.sum())} {what} closures",
                )
    if (revisits is not None and len(revisits)) or (closures is not None and len(closures)):
        ax.set_xlim(-0.5, n - 0.5)
        ax.set_ylim(n - 0.5, -0.5)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
    ax.set_xlabel("keyframe")
    ax.set_ylabel("keyframe")
    ax.set_title(
        title
        or "fingerprint similarity" + (f" (max over {block}x{block} blocks)" if block > 1 else "")
    )
    fig.tight_layout()
    return _save(fig, out_png)


def plot_best_similarity(
    out_png: str | Path,
    stamps: np.ndarray,
    best_similarity: np.ndarray,
    threshold: float,
    accepted: np.ndarray | None = None,
    title: str = "",
) -> Path:
    """Each keyframe's best similarity to earlier eligible keyframes (NaN: none eligible)
    against time since the first keyframe, with the candidate threshold; keyframes with an
    accepted closure are marked when `accepted` (bool per keyframe) is given."""
    t = np.asarray(stamps, dtype=float)
    s = np.asarray(best_similarity, dtype=float)
    t = t - t[0] if len(t) else t
    fig = Figure(figsize=(9.0, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    above = s >= threshold
    ax.plot(t[~above], s[~above], ".", ms=3, color="0.5", label="below threshold")
    ax.plot(t[above], s[above], ".", ms=4, color=ODOM_COLOR, label="candidate")
    if accepted is not None:
        acc = np.asarray(accepted, dtype=bool)
        ax.plot(
            t[acc], s[acc], "o", ms=5, mfc="none", color=TRUE_COLOR, label="loop closure accepted"
        )
    ax.axhline(threshold, color=FALSE_COLOR, lw=1.0, ls="--", label=f"threshold {threshold:g}")
    ax.set_ylim(0.0, 1.0)
    ax.set_xlabel("time since first keyframe [s]")
    ax.set_ylabel("best similarity")
    ax.set_title(title or "best similarity to earlier eligible keyframes")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=8, ncol=4)
    fig.tight_layout()
    return _save(fig, out_png)


def plot_error_over_time(
    out_png: str | Path,
    stamps: np.ndarray,
    odom_error_m: np.ndarray,
    opt_error_m: np.ndarray,
    ate_odom_m: float | None = None,
    ate_opt_m: float | None = None,
    closure_stamps: np.ndarray | None = None,
    breaks: np.ndarray | None = None,
    title: str = "",
) -> Path:
    """Position error of the odometry and of the optimised keyframes against time since the
    first keyframe (NaN: no ground truth), their ATE in the legend, a tick at the time of
    each closure's later keyframe; lines stop at `breaks`."""
    t = np.asarray(stamps, dtype=float)
    t0 = t[0] if len(t) else 0.0
    fig = Figure(figsize=(9.0, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    for err, color, name, ate in (
        (odom_error_m, ODOM_COLOR, "odometry", ate_odom_m),
        (opt_error_m, OPT_COLOR, "optimised", ate_opt_m),
    ):
        e = np.column_stack([t - t0, np.asarray(err, dtype=float)])
        e = _broken(e, breaks)
        label = name if ate is None else f"{name} (ATE {ate:.2f} m)"
        ax.plot(e[:, 0], e[:, 1], color=color, lw=1.0, label=label)
    if closure_stamps is not None and len(closure_stamps):
        ax.plot(
            np.asarray(closure_stamps, dtype=float) - t0,
            np.zeros(len(closure_stamps)),
            "|",
            ms=10,
            color=TRUE_COLOR,
            label="loop closure",
        )
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("time since first keyframe [s]")
    ax.set_ylabel("position error [m]")
    ax.set_title(title or "position error over time (after the ATE alignment)")
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return _save(fig, out_png)
