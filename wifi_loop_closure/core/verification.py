"""Sequence verification of a candidate pair (i earlier = `from`, j later = `to`).

Windows of w keyframes are centred on i and j ([c - w//2, c - w//2 + w), clipped at the ends
of the sequence; window i is also cut to end before window j starts, so that no keyframe is
matched with itself). Each node a of window i gets as correspondence q_a the similarity-
weighted mean odometry position of its k most similar nodes of window j (zero-similarity
nodes ignored; a node with none has no correspondence). The rigid T with T(q_a) ~= p_a
(weights: the mean similarity of a's matches) is fitted in closed form; the candidate is
accepted when the mean residual < max_mean_residual_m and there are >= min_matched_pairs.

Further checks (parameters in `verification.*`): the mean match similarity must reach
min_mean_match_similarity; with inlier_residual_m > 0 the worst pair is dropped and the fit
repeated while its residual exceeds that (partial overlaps), keeping >= min_matched_pairs;
with forward_backward the fit of window i onto window j (the transposed similarities) must
agree with T_ij (T_ij o T_ji ~= identity); the closure's yaw standard deviation (from its
covariance) must be at most max_yaw_sigma_rad; with yaw_budget_rad, that sigma plus the
disagreement between the fit's rotation and the rotation between the two tracks' walking
directions must stay within the budget.

T maps the second pass's odometry frame onto the first's: the corrected pose of j is
T o pose_j, so the constraint is  pose of j in frame of i = inv(pose_i) o T o pose_j.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .alignment import RigidFit, fit_rigid_2d_unchecked
from .params import VerificationParams
from .planar import compose_floats, inverse_floats, wrap_angle
from .similarity import Encoded, SimilarityModel
from .types import Keyframe, LoopClosure

# Rejection reasons (counter names).
WINDOW_TOO_SHORT = "rejected_window_too_short"
TOO_FEW_PAIRS = "rejected_too_few_pairs"
WEAK_MATCHES = "rejected_weak_matches"
DEGENERATE = "rejected_degenerate_track"
RESIDUAL = "rejected_residual"
FORWARD_BACKWARD = "rejected_forward_backward"
YAW_UNCERTAIN = "rejected_yaw_uncertain"


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """SE(2) a o b for (x, y, yaw) arrays."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array(
        [a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2])]
    )


def inverse(a: np.ndarray) -> np.ndarray:
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-c * a[0] - s * a[1], s * a[0] - c * a[1], wrap_angle(-a[2])])


@functools.lru_cache(maxsize=64)
def _row_index(n: int) -> np.ndarray:
    """np.arange(n)[:, None] (read-only, one per size): row indices for a gather per row."""
    idx = np.arange(n)[:, None]
    idx.flags.writeable = False
    return idx


def window(center: int, size: int, n: int) -> range:
    """Ids of the window of `size` centred on `center`, clipped to [0, n)."""
    start = center - size // 2
    return range(max(start, 0), min(start + size, n))


def _clip(win: range, span: range | None) -> range:
    return win if span is None else range(max(win.start, span.start), min(win.stop, span.stop))


@dataclass(frozen=True)
class Verification:
    accepted: bool
    reason: str  # "" when accepted
    closure: LoopClosure | None = None
    fit: RigidFit | None = None
    matched_pairs: int = 0
    mean_residual_m: float = math.nan
    # (d closure / d shift of every match along the other track per m (3,), the kept
    # pairs' rms k-best spread (m), the place spacing (m), the median step (m)) of an
    # accepted fit, when an option needs it or `SequenceVerifier.trace_along_track`
    along_track: tuple[np.ndarray, float, float, float] | None = None
    # rejected for its yaw sigma alone, within verification.yaw_anchor_max_sigma_rad: the
    # closure is carried, for a neighbour with a certain yaw to confirm (core/yaw_anchor.py)
    tentative: bool = False


@dataclass(frozen=True)
class _Alignment:
    """One direction's correspondences and fit: dst[a] ~= fit(src_match[a])."""

    reason: str  # "" when the fit passed pairs/weak/spread/residual
    fit: RigidFit | None = None
    q: np.ndarray | None = None  # kept correspondences (other window's odometry positions)
    p: np.ndarray | None = None  # kept nodes of this window
    wn: np.ndarray | None = None  # normalised weights of the kept pairs
    cols: np.ndarray | None = None  # per kept pair: its k matches in the other window
    s_cols: np.ndarray | None = None  # and their similarities
    m: int = 0
    mean_res: float = math.nan


class SequenceVerifier:
    def __init__(
        self,
        params: VerificationParams = VerificationParams(),
        similarity: SimilarityModel | None = None,
    ):
        p = params
        self.window_size: int = p.window_size
        self.k = p.k_nearest
        self.max_residual = p.max_mean_residual_m
        self.min_pairs = p.min_matched_pairs
        self.min_spread = p.min_track_spread_m
        self.min_node_sim = p.min_node_similarity
        self.min_mean_match_sim = p.min_mean_match_similarity
        self.inlier_residual = p.inlier_residual_m
        self.forward_backward = p.forward_backward
        self.max_fb_translation: float = p.max_fb_translation_m
        self.max_fb_yaw: float = p.max_fb_yaw_rad
        self.floor_xy = p.cov_floor_xy_m
        self.floor_yaw = p.cov_floor_yaw_rad
        self.spacing_factor = p.cov_spacing_factor
        self.spacing_along_track = p.cov_spacing_mode == "along_track"
        self.spacing_per_place = p.spacing_per_place
        self.slide_spread_factor = p.cov_slide_spread_factor
        # measure the slide on every verified closure even with the options off (the
        # evaluation's traces set it; it costs two refits per closure)
        self.trace_along_track = False
        self.max_yaw_sigma = p.max_yaw_sigma_rad
        self.yaw_budget = p.yaw_budget_rad
        self.anchored_max_yaw_sigma = p.yaw_anchor_max_sigma_rad
        self.anchored_skip_fb = p.yaw_anchor_skip_forward_backward
        self.min_overlap_m = p.min_overlap_m
        self.min_overlap_pairs = p.min_overlap_pairs
        self.overlap_fraction = p.min_overlap_window_fraction
        self.similarity = similarity or SimilarityModel()

    @property
    def keyframes_after(self) -> int:
        """How many keyframes after j its window needs (w - 1 - w//2; 9 for w = 20)."""
        return self.window_size - 1 - self.window_size // 2

    def verify(
        self,
        keyframes: Sequence[Keyframe],
        i: int,
        j: int,
        similarity: float = 0.0,
        encoded: Sequence[Encoded] | None = None,
        vocab_size: int = 0,
        window_matrix: Callable[[range, range], np.ndarray] | None = None,
        span_i: range | None = None,
        span_j: range | None = None,
        positions: np.ndarray | None = None,
    ) -> Verification:
        """Verify candidate (i, j) against the keyframes known now (windows clip at the end).

        `window_matrix(win_i, win_j)`: the window similarity matrix from a cache (the
        detector's similarity rows). Else `encoded`/`vocab_size`: fingerprints pre-encoded by
        a `Vocabulary`; without either the window fingerprints are encoded here.
        `span_i`/`span_j`: the ids of i's and j's sessions; windows are clipped to them.
        `positions`: (>= n, 2) odometry x, y by keyframe id, when the caller keeps them.
        """
        n = len(keyframes)
        win_j = _clip(window(j, self.window_size, n), span_j)
        win_i = _clip(window(i, self.window_size, n), span_i)
        win_i = range(win_i.start, min(win_i.stop, win_j.start))
        if len(win_i) < self.min_pairs or len(win_j) == 0:
            return Verification(False, WINDOW_TOO_SHORT)
        if window_matrix is not None:
            sims = window_matrix(win_i, win_j)
        elif encoded is None:
            sims = self.similarity.matrix(
                [keyframes[a].fingerprint for a in win_i], [keyframes[b].fingerprint for b in win_j]
            )
        else:
            sims = self.similarity.matrix_encoded(
                [encoded[a] for a in win_i], [encoded[b] for b in win_j], vocab_size
            )
        if positions is not None:
            pi, pj = positions[win_i.start : win_i.stop], positions[win_j.start : win_j.stop]
        else:
            pi = np.array([[keyframes[a].pose.x, keyframes[a].pose.y] for a in win_i])
            pj = np.array([[keyframes[b].pose.x, keyframes[b].pose.y] for b in win_j])
        sims = np.where(sims >= self.min_node_sim, sims, 0.0)  # weak (or zero): unused

        fwd = self._align(sims, pi, pj)  # T_ij: window j's odometry frame -> window i's
        if fwd.reason:
            return Verification(
                False, fwd.reason, fit=fwd.fit, matched_pairs=fwd.m, mean_residual_m=fwd.mean_res
            )
        # a passed alignment carries all of them
        assert fwd.fit is not None and fwd.q is not None and fwd.p is not None
        assert fwd.wn is not None
        along = (
            self._along_track(keyframes[i], keyframes[j], fwd, pi, pj)
            if self.trace_along_track
            or self.spacing_per_place
            or self.spacing_along_track
            or self.slide_spread_factor > 0
            else None
        )
        closure = self._closure(
            keyframes[i],
            keyframes[j],
            fwd.fit,
            fwd.q,
            fwd.p,
            _per_place(fwd.p, fwd.wn) if self.spacing_per_place else fwd.wn,
            similarity,
            fwd.m,
            fwd.mean_res,
            along[2] if along is not None and self.spacing_per_place else median_spacing(pi, pj),
            along,
        )
        # the yaw check needs only the forward fit, and fails more often than the
        # forward-backward check that would need a second alignment: it goes first
        yaw_sigma = math.sqrt(closure.covariance[2, 2])
        # between max_yaw_sigma and the anchored cap: held until a neighbour's yaw agrees
        tentative = not yaw_sigma <= self.max_yaw_sigma
        if (tentative and not yaw_sigma <= self.anchored_max_yaw_sigma) or (
            self.yaw_budget > 0
            and not yaw_sigma + _direction_disagreement(fwd.fit, fwd.q, fwd.p, yaw_sigma)
            <= self.yaw_budget
        ):
            return Verification(
                False, YAW_UNCERTAIN, fit=fwd.fit, matched_pairs=fwd.m, mean_residual_m=fwd.mean_res
            )
        # a held closure gets its consistency check from an anchor's independent windows
        if self.forward_backward and not (tentative and self.anchored_skip_fb):
            bwd = self._align(sims.T, pj, pi)  # T_ji, fitted from window j's side
            if bwd.reason or not self._consistent(fwd, bwd):
                return Verification(
                    False,
                    FORWARD_BACKWARD,
                    fit=fwd.fit,
                    matched_pairs=fwd.m,
                    mean_residual_m=fwd.mean_res,
                )
        if tentative:
            return Verification(
                False, YAW_UNCERTAIN, closure, fwd.fit, fwd.m, fwd.mean_res, along, tentative=True
            )
        return Verification(True, "", closure, fwd.fit, fwd.m, fwd.mean_res, along)

    def _align(self, sims: np.ndarray, dst_xy: np.ndarray, src_xy: np.ndarray) -> _Alignment:
        """Rows of `sims` are the nodes at `dst_xy`; each gets the similarity-weighted mean of
        its k most similar columns' `src_xy`; fit T(src) ~= dst, with inlier refits."""
        # Runs ~5 times per keyframe on arrays of ~20 x 20: numpy's cost per call, not the
        # arithmetic, is what it spends, so each selection is made once and reused (the
        # same operations on the same values as before: closures are identical bit for bit)
        k = min(self.k, sims.shape[1])
        top = np.argsort(-sims, axis=1, kind="stable")[:, :k]
        s_top = sims[_row_index(len(sims)), top]  # np.take_along_axis, without its checks
        s_sum = s_top.sum(axis=1)
        has = s_sum > 0
        m = int(np.count_nonzero(has))
        min_pairs, min_path = self._overlap_needed(dst_xy)
        if m < min_pairs:
            return _Alignment(TOO_FEW_PAIRS, m=m)
        cols, s_cols, s_sum = top[has], s_top[has], s_sum[has]
        q = (s_cols[:, :, None] * src_xy[cols]).sum(axis=1) / s_sum[:, None]
        w = s_sum / np.count_nonzero(s_cols > 0, axis=1)  # mean similarity used
        p = dst_xy[has]
        if (float(w.sum()) / m if m else math.nan) < self.min_mean_match_sim:  # w.mean()
            return _Alignment(WEAK_MATCHES, m=m)
        fit = fit_rigid_2d_unchecked(q, p, w)
        if self.inlier_residual > 0:
            # drop the worst pair and refit while it is off by more than the limit: one at a
            # time, because a fit pulled by several outliers misjudges the inliers too
            worst = int(fit.residuals.argmax())
            while float(fit.residuals[worst]) > self.inlier_residual:
                if len(q) - 1 < min_pairs:
                    return _Alignment(TOO_FEW_PAIRS, fit=fit, m=len(q) - 1)
                keep = np.ones(len(q), dtype=bool)
                keep[worst] = False
                q, p, w = q[keep], p[keep], w[keep]
                cols, s_cols = cols[keep], s_cols[keep]
                fit = fit_rigid_2d_unchecked(q, p, w)
                worst = int(fit.residuals.argmax())
        m = len(q)
        if min_path > 0 and _path_length(p) < min_path:
            return _Alignment(TOO_FEW_PAIRS, fit=fit, m=m)
        wn = w / w.sum()
        # fit.src_centroid is wn @ q, computed the same way by the fit
        spread = math.sqrt(float(wn @ ((q - fit.src_centroid) ** 2).sum(axis=1)))
        if spread < self.min_spread:
            return _Alignment(DEGENERATE, m=m)
        mean_res = float(fit.residuals.sum()) / m if m else math.nan  # .mean()
        if not mean_res < self.max_residual:
            return _Alignment(RESIDUAL, fit=fit, m=m, mean_res=mean_res)
        return _Alignment("", fit, q, p, wn, cols, s_cols, m, mean_res)

    def _overlap_needed(self, track: np.ndarray) -> tuple[int, float]:
        """(pairs, path length in m) the kept pairs of a window with this track must reach.

        Without min_overlap_m: min_matched_pairs, no length. With it, a revisit may share
        only part of the window: the kept pairs must cover min_overlap_m of the window's
        path (or min_overlap_window_fraction of the whole window where that is shorter, as
        with closely spaced keyframes), and as many pairs as that takes at the window's
        keyframe spacing, at least min_overlap_pairs and at most min_matched_pairs."""
        if self.min_overlap_m <= 0 or len(track) < 2:
            return self.min_pairs, 0.0
        window_path = _path_length(track)
        path = min(self.min_overlap_m, self.overlap_fraction * window_path)
        spacing = window_path / (len(track) - 1)
        pairs = math.ceil(path / spacing) + 1 if spacing > 0 else self.min_pairs
        return int(min(self.min_pairs, max(self.min_overlap_pairs, pairs))), path

    def _along_track(
        self, kf_i: Keyframe, kf_j: Keyframe, fwd: _Alignment, pi: np.ndarray, pj: np.ndarray
    ) -> tuple[np.ndarray, float, float, float]:
        """How the closure moves when every match slides along window j's track, and by how
        much the matches may have slid.

        (1) d(dx, dy, dyaw)/ds: every correspondence q moved s metres of path along window
        j's track (a stop has no length, so standing still moves nothing), the fit redone
        (central difference, s = +-0.25 m). On a straight window that is a shift along the
        path; where the track turns, the shifted matches also turn the fit: the lever arm
        of a match a few metres further on, which the residuals cannot show because it is
        common to all pairs.
        (2) the kept pairs' weighted rms distance of their k best matches from q: how far
        apart along the track scans still look alike (a flat similarity profile spreads them).
        (3) the place spacing of the two windows (`_place_spacing`)."""
        assert fwd.q is not None and fwd.p is not None and fwd.wn is not None
        assert fwd.cols is not None and fwd.s_cols is not None
        inv_i = tuple(float(v) for v in inverse(kf_i.pose.as_array()))
        pose_j = (kf_j.pose.x, kf_j.pose.y, kf_j.pose.yaw)
        h = 0.25
        rel = []
        arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pj, axis=0).T))])
        s_sum = fwd.s_cols.sum(axis=1)
        at = (fwd.s_cols * arc[fwd.cols]).sum(axis=1) / s_sum  # path position of each q
        here = np.column_stack([np.interp(at, arc, pj[:, 0]), np.interp(at, arc, pj[:, 1])])
        for sgn in (1.0, -1.0):
            a = at + sgn * h
            there = np.column_stack([np.interp(a, arc, pj[:, 0]), np.interp(a, arc, pj[:, 1])])
            f = fit_rigid_2d_unchecked(fwd.q + there - here, fwd.p, fwd.wn)
            t = (float(f.translation[0]), float(f.translation[1]), f.angle)
            rel.append(np.array(compose_floats(inv_i, compose_floats(t, pose_j))))
        d = rel[0] - rel[1]
        d[2] = wrap_angle(d[2])
        off2 = ((pj[fwd.cols] - fwd.q[:, None, :]) ** 2).sum(axis=2)
        spread = math.sqrt(float(fwd.wn @ ((fwd.s_cols * off2).sum(axis=1) / s_sum)))
        return d / (2 * h), spread, _place_spacing(pi, pj), median_spacing(pi, pj)

    def _consistent(self, fwd: _Alignment, bwd: _Alignment) -> bool:
        """T_ij o T_ji ~= identity on window i's matched track."""
        assert fwd.fit is not None and bwd.fit is not None and fwd.p is not None  # both passed
        rot = fwd.fit.rotation @ bwd.fit.rotation
        t = fwd.fit.rotation @ bwd.fit.translation + fwd.fit.translation
        moved = fwd.p @ rot.T + t - fwd.p
        rms = math.sqrt(float((moved**2).sum(axis=1).mean()))
        yaw = abs(wrap_angle(fwd.fit.angle + bwd.fit.angle))
        return rms <= self.max_fb_translation and yaw <= self.max_fb_yaw

    def _closure(
        self,
        kf_i: Keyframe,
        kf_j: Keyframe,
        fit: RigidFit,
        src: np.ndarray,
        dst: np.ndarray,
        wn: np.ndarray,
        similarity: float,
        m: int,
        mean_res: float,
        spacing_m: float,
        along: tuple[np.ndarray, float, float, float] | None = None,
    ) -> LoopClosure:
        pi = kf_i.pose
        inv_i = inverse_floats((float(pi.x), float(pi.y), float(pi.yaw)))
        pose_j = (kf_j.pose.x, kf_j.pose.y, kf_j.pose.yaw)
        sc0, sc1 = float(fit.src_centroid[0]), float(fit.src_centroid[1])

        ix, iy, iyaw = inv_i
        ci, si = math.cos(iyaw), math.sin(iyaw)
        xj, yj, yawj = pose_j

        def relative(theta: float, c0: float, c1: float) -> tuple[float, float, float]:
            # T(x) = R(theta)(x - sc) + c: parameters whose errors are uncorrelated. In
            # floats: the numeric Jacobian calls this 7 times per candidate, so the two
            # compositions inv_i o (T o pose_j) are written out (compose_floats' operations in
            # its order; T's yaw is theta, inv_i's cos/sin are the same every time)
            ct, st = math.cos(theta), math.sin(theta)
            tx, ty = c0 - (ct * sc0 - st * sc1), c1 - (st * sc0 + ct * sc1)
            ux, uy = tx + ct * xj - st * yj, ty + st * xj + ct * yj
            uyaw = wrap_angle(theta + yawj)
            return (ix + ci * ux - si * uy, iy + si * ux + ci * uy, wrap_angle(iyaw + uyaw))

        theta0, c0 = fit.angle, fit.dst_centroid
        rel = relative(theta0, c0[0], c0[1])
        cov = self._covariance(
            fit,
            src,
            dst,
            wn,
            lambda v: relative(v[0], v[1], v[2]),
            np.array([theta0, c0[0], c0[1]]),
            spacing_m,
            None if along is None else along[0],
            0.0 if along is None else along[1],
        )
        return LoopClosure(
            from_id=kf_i.id,
            to_id=kf_j.id,
            from_stamp=kf_i.stamp,
            to_stamp=kf_j.stamp,
            dx=float(rel[0]),
            dy=float(rel[1]),
            dyaw=float(rel[2]),
            covariance=cov,
            similarity=float(similarity),
            mean_residual_m=mean_res,
            matched_pairs=m,
        )

    def _covariance(
        self,
        fit: RigidFit,
        src: np.ndarray,
        dst: np.ndarray,
        wn: np.ndarray,
        f: Callable[[list[float]], Sequence[float] | np.ndarray],
        x0: np.ndarray,
        spacing_m: float,
        slide: np.ndarray | None = None,
        slide_spread: float = 0.0,
    ) -> np.ndarray:
        """Residual variance propagated through the fit and the pose composition.

        Per-axis point noise sigma^2 = weighted mean of |e|^2 / 2, corrected for the 3 fitted
        parameters (2n observations). For the weighted least-squares fit:
        var(centroid) = sigma^2 * sum w^2 (= sigma^2 / effective pairs) per axis and
        var(theta) = sigma^2 * sum w^2 r^2 / (sum w r^2)^2, r = distance to the centroid.
        Both assume independent pair errors; neighbouring pairs share scans and walking
        direction, so their errors are correlated. With the lag-1 autocorrelation rho of the
        signed residuals along the track (AR(1)), the variance of a mean grows by
        (1 + rho) / (1 - rho). A numeric Jacobian carries these to (dx, dy, dyaw). Then the
        x/y sigma `cov_spacing_factor` x keyframe spacing is added in quadrature: a scan
        only says which keyframe matches, not where between two keyframes the place lies
        (uniform over one spacing: sd spacing / sqrt(12) per end, sqrt(1/6) for both), and
        this error is common to every pair, so the residuals cannot show it. Last the
        floors, also in quadrature. On the real data (MS ILC dev floors) the NEES of the
        true closures was 26 without the last two terms (sim 4.7), see docs/method.md.
        """
        n = len(wn)
        e2 = fit.residuals**2
        sigma2 = float(wn @ e2) / 2.0 * (2 * n / max(2 * n - 3, 1))
        r2 = ((src - fit.src_centroid) ** 2).sum(axis=1)
        var_c = sigma2 * float(wn @ wn)
        var_t = sigma2 * float((wn**2) @ r2) / max(float(wn @ r2) ** 2, 1e-12)
        inflation = _ar1_inflation(fit.apply(src) - dst)
        param_cov = _diag3(var_t, var_c, var_c) * inflation
        # central differences in floats (x0 +- eps e_col, element by element as numpy would
        # add them, so the same values): arrays of 3 cost more to make than to compute
        x = [float(v) for v in x0]
        cols = []
        for col, eps in enumerate((1e-6, 1e-4, 1e-4)):
            a = f([v + eps if n == col else v + 0.0 for n, v in enumerate(x)])
            b = f([v - eps if n == col else v - 0.0 for n, v in enumerate(x)])
            h = 2 * eps
            cols.append(((a[0] - b[0]) / h, (a[1] - b[1]) / h, wrap_angle(a[2] - b[2]) / h))
        jac = np.array([[c[r] for c in cols] for r in range(3)])
        cov = jac @ param_cov @ jac.T
        var_s = (self.spacing_factor * spacing_m) ** 2
        if slide is not None:
            var_slide = (self.slide_spread_factor * slide_spread) ** 2
            if self.spacing_along_track:
                var_slide, var_s = var_slide + var_s, 0.0
            cov += var_slide * np.outer(slide, slide)
        var_xy = self.floor_xy**2 + var_s
        cov += _diag3(var_xy, var_xy, self.floor_yaw**2)
        out: np.ndarray = 0.5 * (cov + cov.T)
        return out


def _diag3(a: float, b: float, c: float) -> np.ndarray:
    """np.diag([a, b, c]) (the same matrix, without its generic code)."""
    return np.array([[a, 0.0, 0.0], [0.0, b, 0.0], [0.0, 0.0, c]])


# AR(1) variance inflation is capped: with rho near 1 a window is one long correlated error
# whose size the residuals cannot tell, and (1 + rho) / (1 - rho) would explode.
_MAX_RHO = 0.9


def _ar1_inflation(res: np.ndarray) -> float:
    """(1 + rho) / (1 - rho) for the lag-1 autocorrelation rho (clipped to [0, 0.9]) of the
    residual vectors `res` (n, 2) in track order."""
    if len(res) < 3:
        return 1.0
    den = float((res * res).sum())
    rho = float((res[1:] * res[:-1]).sum()) / den if den > 0 else 0.0
    rho = min(max(rho, 0.0), _MAX_RHO)
    return (1.0 + rho) / (1.0 - rho)


def _direction_disagreement(
    fit: RigidFit, src: np.ndarray, dst: np.ndarray, default: float
) -> float:
    """|rotation between the walking directions of the matched tracks - the fit's rotation|
    (rad), `default` where fewer than 3 pairs move at both ends.

    The fit's rotation comes from where the matched points lie; on a track with turns a
    match shifted along the path rotates it, while the direction of travel at a pair does not
    depend on where along the path the match fell. Directions are central differences along
    window i's order of the kept pairs (dst) and of their correspondences (src), a pair
    counting where both move by at least half the track's median step (a robot standing
    still has no direction). Modulo pi, so that a pair where a pass turns back (a U-turn
    inside the window) cannot count as a half-turn of disagreement.
    """
    if len(dst) < 3:
        return default
    tp, tq = np.gradient(dst, axis=0), np.gradient(src, axis=0)
    np_, nq = np.hypot(tp[:, 0], tp[:, 1]), np.hypot(tq[:, 0], tq[:, 1])
    step = float(np.median(np.hypot(*np.diff(dst, axis=0).T)))
    moving = (np_ > 0.5 * step) & (nq > 0.5 * step) & (np_ > 0) & (nq > 0)
    if int(moving.sum()) < 3:
        return default
    d = np.arctan2(tp[moving, 1], tp[moving, 0]) - np.arctan2(tq[moving, 1], tq[moving, 0])
    d = (d - fit.angle + math.pi / 2) % math.pi - math.pi / 2
    return abs(float(np.median(d)))


def _path_length(track: np.ndarray) -> float:
    """Length of the polyline through the points of `track` (n, 2), in order (m)."""
    return float(np.linalg.norm(np.diff(track, axis=0), axis=1).sum()) if len(track) > 1 else 0.0


def stop_places(steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which of a track's steps move, and each of its points' place index: a step shorter than
    a tenth of the mean step is a robot standing still, and the keyframes of a stop are one
    place (here and in relocaliser.placement_covariance)."""
    moving = steps > 0.1 * float(steps.mean()) if len(steps) else np.zeros(0, dtype=bool)
    return moving, np.concatenate([[0], np.cumsum(moving)])


def _place_spacing(*tracks: np.ndarray) -> float:
    """Odometry path per place over the given tracks (m): the path over the steps of at
    least a tenth of the mean step. Keyframes of a robot standing still are one place (as
    in relocaliser.placement_covariance); their near-zero steps made the median step, and
    with it the spacing term, vanish on windows with a stop (IPIN's 30-51 s stops)."""
    steps = np.concatenate(
        [np.hypot(*np.diff(t, axis=0).T) for t in tracks if len(t) > 1] or [np.zeros(0)]
    )
    if not len(steps):
        return 0.0
    moving, _ = stop_places(steps)
    return float(steps.sum()) / max(int(moving.sum()), 1)


def _per_place(track: np.ndarray, wn: np.ndarray) -> np.ndarray:
    """Normalised weights `wn` of the points of `track` (in order), each point's weight
    divided among the keyframes of its place (`_place_spacing`'s stops): a robot standing
    still matches the same place many times over, which are not independent pairs."""
    if len(track) < 2:
        return wn
    _, place = stop_places(np.hypot(*np.diff(track, axis=0).T))
    w: np.ndarray = wn / np.bincount(place)[place]
    out: np.ndarray = w / w.sum()
    return out


def median_spacing(*tracks: np.ndarray) -> float:
    """Median odometry distance between consecutive keyframes over the given tracks (m)."""
    diffs = [np.diff(t, axis=0) for t in tracks if len(t) > 1]
    steps = [np.sqrt((d * d).sum(axis=1)) for d in diffs]  # np.linalg.norm(d, axis=1)
    if not steps:
        return 0.0
    # np.median's value (the middle one, or the mean of the middle two; NaN if any is NaN)
    # from one sort: its partition and mean cost ~10x that on ~40 steps
    s = np.sort(np.concatenate(steps))  # NaN sorts last
    n = len(s)
    if math.isnan(s[-1]):
        return math.nan
    half = n // 2
    return float(s[half]) if n % 2 else (float(s[half - 1]) + float(s[half])) / 2
