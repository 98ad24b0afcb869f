"""Placing a new session in a loaded map from its whole track so far (issue 11 §4).

Loop-closure verification fits a window of w keyframes of one pass onto a window of another
pass, both in odometry, so a session needs w keyframes (20-50 m of walking) and the agreement
of several such closures before it knows where it is. Against a saved map the second side is
better than a window: the map's keyframes have optimised poses in one frame, so every
fingerprint of the session can be matched to map keyframes anywhere in the map, and the
session's track so far (from its first keyframe, the latest `max_track_m` of it) can be
fitted rigidly onto the positions of its matches.

The fit is a hypothesise-and-verify search, since a fingerprint's best map matches may lie
in several look-alike places:
- each keyframe of the track has up to `candidates_per_keyframe` map keyframes (the most
  similar, at least `detection.min_similarity`);
- a hypothesis is the rigid transform from two correspondences: one of the latest keyframes
  and one candidate, another keyframe of the track at least `inlier_m` away and one of its
  candidates, whose distances agree;
- its support is the summed similarity of the track's keyframes that have a candidate
  within `inlier_m` of where it puts them; the best is refitted (weighted least squares on
  the nearest candidates) and accepted when
  - at least `min_inliers` keyframes match, standing for `min_inlier_fraction` of the path
    of those with candidates,
  - the matched keyframes stand for `min_travel_m` of odometry path (each for half the way
    to its neighbours, a gap counting at most `inlier_m`) and have some spread,
  - the latest keyframe is one of them, and their mean similarity reaches
    `verification.min_mean_match_similarity`,
  - the mean residual is below `max_mean_residual_m`,
  - no hypothesis that places the latest keyframe elsewhere has more than
    1 / `min_ambiguity_ratio` of its support,
  - and accepted fits have agreed one after the other over `confirm_travel_m` of travel
    (a fit that fails a test restarts this; one that only disagrees starts a second chain
    beside the first, so one outlying fit does not restart the confirmation).
The best fits of the keyframe before join the hypotheses, so a placement does not depend
on the candidates of the latest keyframes alone.
The result is a `LoopClosure` from the map keyframe nearest to where the latest keyframe is
placed to that keyframe, so the backend relocalises on it like on any inter-session closure.

`relocalisation.method: sequence` (not the default; docs/maps.md has its measurement) feeds
every keyframe to a histogram filter over the map (core/sequence_filter.py) instead, and
takes the fit once the filter's posterior is concentrated where the fit puts the latest
keyframe and the fit passes its geometric tests (inliers, travel, spread, residual): the
filter stands in for the similarity bar, the ambiguity ratio, the latest keyframe's match
and the confirmation.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .alignment import RigidFit, fit_rigid_2d_unchecked
from .map_contrast import MapContrast
from .params import RelocalisationParams
from .planar import between
from .sequence_filter import Concentration, SequenceFilter
from .types import Keyframe, LoopClosure, Pose2
from .verification import SequenceVerifier, median_spacing, stop_places

# the latest keyframes (with candidates) that hypotheses are anchored on
_ANCHORS = 3
# best hypotheses carried to the next keyframe
_KEPT = 8
# rival hypotheses refitted before the ambiguity test
_RIVALS_REFITTED = 3
# a rival placement turns the track by more than this (rad)
_RIVAL_YAW = math.radians(45.0)
# refits of the best hypothesis (associate nearest candidates, fit again)
_REFITS = 3
# slides of a placement along its track whose support the trace records (m)
_SLIDES_M = (2.0, 3.0, 4.0, 5.0)
# chains of agreeing placements confirmed side by side (see Relocaliser._confirm)
_CHAINS = 2
# method sequence: the least evidence a fingerprint gives (one taken where the last was)
_SEQUENCE_MIN_WEIGHT = 0.1
# trace steps kept (the latest): a live session that never places keeps no more
_TRACE_KEPT = 10_000
# the counter of each acceptance test that fails
_FAILURE_COUNTER = {
    "inliers": "relocalisation_too_few_inliers",
    "latest": "relocalisation_latest_unmatched",
    "travel": "relocalisation_too_short",
    "similarity": "relocalisation_weak_matches",
    "spread": "relocalisation_degenerate",
    "residual": "relocalisation_residual",
    "ambiguity": "relocalisation_ambiguous",
}


@dataclass(frozen=True)
class Placement:
    """A fit of the session's track onto the map: map <- session odometry."""

    fit: RigidFit
    track: np.ndarray  # session keyframe ids used (inliers), ascending
    src: np.ndarray  # (m, 2) their odometry positions
    dst: np.ndarray  # (m, 2) the map positions they were matched to
    weights: np.ndarray  # (m,) similarities of those matches
    support: float
    rival_support: float
    candidates: int  # track keyframes with any candidate
    # of the latest keyframe's placed pose (x, y, yaw in the map frame), from the fit
    covariance: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((3, 3)))

    @property
    def sigma_m(self) -> float:
        return position_sigma(self.covariance)

    def apply(self, pose: Pose2) -> Pose2:
        x, y = self.fit.apply(np.array([[pose.x, pose.y]]))[0]
        return Pose2(float(x), float(y), math.remainder(pose.yaw + self.fit.angle, math.tau))


@dataclass(frozen=True)
class Tentative:
    """A placement that passed every test but is not yet confirmed (or the confirmed one,
    `confirmed`): where it puts the session's latest keyframe in the map frame, and how
    precisely (the fit's covariance, relocalisation.tentative_sigma_floor_m added)."""

    keyframe_id: int
    stamp: float
    travel_m: float  # the keyframe's odometry travel (Keyframe.travelled_distance_m)
    pose: Pose2
    covariance: np.ndarray  # (3, 3) over x, y, yaw
    confirmed: bool = False

    @property
    def sigma_m(self) -> float:
        return position_sigma(self.covariance)


@dataclass
class _Chain:
    """Accepted placements that agree one after the other."""

    start_m: float  # travel where the chain began
    latest: Placement


@dataclass(frozen=True)
class TraceStep:
    """What one keyframe of a session not yet placed did to its placement (for measuring
    where the travel goes: bench/relocalisation.py)."""

    keyframe_id: int
    travel_m: float
    best: tuple[float, float, float] | None  # refitted best fit: angle, tx, ty (map <- odom)
    tests: dict[str, bool]  # each acceptance test of that fit
    support: float = 0.0
    rival_support: float = 0.0
    chain_m: float = 0.0  # travel over which the accepted placements have agreed so far
    accepted: bool = False
    # what the tests compared: matched and fitted path (m), mean match similarity and its
    # bar, mean residual (m)
    measures: dict[str, float] = dataclasses.field(default_factory=dict)


class Relocaliser:
    """Fits one session's track onto a map's keyframe positions (see the module docstring)."""

    def __init__(
        self,
        params: RelocalisationParams,
        map_poses: np.ndarray,
        min_similarity: float,
        verifier: SequenceVerifier,
    ):
        self.p = params
        self.map_xy = np.asarray(map_poses, dtype=float).reshape(-1, 3)[:, :2]
        self.map_poses = np.asarray(map_poses, dtype=float).reshape(-1, 3)
        self.min_similarity = min_similarity
        self.verifier = verifier
        # the map's own level for the match-similarity bar (core/map_contrast.py), if any
        self.map_similarity_bar: float | None = None
        # the map's similarity levels, for method sequence's emission (set before the first add)
        self.map_contrast: MapContrast | None = None
        self._filter: SequenceFilter | None = None
        self.counters: dict[str, int] = {}
        self.start_session()

    def start_session(self) -> None:
        """Forget the track: the next keyframe starts another session."""
        self._ids: list[int] = []
        self._xy: list[tuple[float, float]] = []
        self._travel: list[float] = []
        self._cand_ids: list[np.ndarray] = []
        self._cand_sims: list[np.ndarray] = []
        self._chains: list[_Chain] = []  # of agreeing accepted placements
        self._kept = (np.zeros(0), np.zeros((0, 2)))  # best hypotheses of the last keyframe
        # per keyframe of the session so far (the latest _TRACE_KEPT)
        self.trace: deque[TraceStep] = deque(maxlen=_TRACE_KEPT)
        self._step: TraceStep | None = None  # the latest keyframe's, set by _place
        # every tentative placement of the session (the latest _TRACE_KEPT), the confirmed
        # one last; `tentative` is the latest
        self.tentatives: deque[Tentative] = deque(maxlen=_TRACE_KEPT)
        self.tentative: Tentative | None = None
        # method sequence: the latest keyframe's best fit and which of its tests failed
        self._fit: Placement | None = None
        self._failed: set[str] = set()
        self._last_pose: Pose2 | None = None
        if self._filter is not None:
            self._filter.reset()

    def _count(self, reason: str) -> None:
        self.counters[reason] = self.counters.get(reason, 0) + 1

    def add(self, kf: Keyframe, map_ids: np.ndarray, map_sims: np.ndarray) -> Placement | None:
        """Add the session's next keyframe with its similarities to map keyframes `map_ids`;
        the placement when the track now places the session (see the module docstring)."""
        keep = map_sims >= self.min_similarity
        ids, sims = map_ids[keep], map_sims[keep]
        if len(ids) > self.p.candidates_per_keyframe:
            top = np.argsort(-sims, kind="stable")[: self.p.candidates_per_keyframe]
            ids, sims = ids[top], sims[top]
        self._ids.append(kf.id)
        self._xy.append((kf.pose.x, kf.pose.y))
        self._travel.append(kf.travelled_distance_m)
        self._cand_ids.append(np.asarray(ids, dtype=np.int64))
        self._cand_sims.append(np.asarray(sims, dtype=float))
        self._step = None
        self._fit = None
        self._failed = set()
        sequence = self.p.method == "sequence"
        concentration = self._sequence(kf, map_ids, map_sims) if sequence else None
        placement = self._place() if len(ids) else None
        if concentration is None:
            out = self._confirm(kf, placement) if len(ids) else None
        else:
            out = self._sequence_accept(kf, concentration)
        if placement is not None or out is not None:
            self._tentative(kf, out or placement, confirmed=out is not None)  # type: ignore[arg-type]
        step = self._step or TraceStep(kf.id, kf.travelled_distance_m, None, {})
        if concentration is not None:
            step = dataclasses.replace(
                step,
                measures={
                    **step.measures,
                    "sequence_mass": concentration.mass,
                    "sequence_x": concentration.x,
                    "sequence_y": concentration.y,
                    "sequence_slope": self._filter.slope if self._filter else 0.0,
                },
            )
        self.trace.append(
            dataclasses.replace(
                step,
                chain_m=max(
                    (kf.travelled_distance_m - c.start_m for c in self._chains), default=0.0
                ),
                accepted=out is not None,
            )
        )
        return out

    def _sequence(self, kf: Keyframe, map_ids: np.ndarray, map_sims: np.ndarray) -> Concentration:
        """Feed the keyframe to the histogram filter (core/sequence_filter.py); its
        concentration after this fingerprint."""
        if self._filter is None:
            mc = self.map_contrast
            # a map without far pairs to measure: about the verifier's bar as the midway level
            bar = self.verifier.min_mean_match_sim
            near, far, spread = (
                (mc.s_near, mc.s_far, mc.near_spread)
                if mc is not None and mc.s_near > mc.s_far
                else (bar + 0.2, bar - 0.2, 0.1)
            )
            self._filter = SequenceFilter(self.map_xy, near, far, spread, radius_m=self.p.inlier_m)
        weight = 1.0
        if self._last_pose is not None:
            step = between(self._last_pose, kf.pose)
            self._filter.predict(step)
            # fingerprints of a robot standing still are one place's, not new evidence
            weight = min(
                1.0, max(_SEQUENCE_MIN_WEIGHT, math.hypot(step.x, step.y) / self.p.inlier_m)
            )
        self._last_pose = kf.pose
        self._filter.update(map_ids, map_sims, weight)
        return self._filter.concentration()

    def _sequence_accept(self, kf: Keyframe, conc: Concentration) -> Placement | None:
        """Method sequence: the latest fit, once the filter's posterior is concentrated and
        the fit passes its geometric tests and puts the latest keyframe near the mode."""
        fit = self._fit
        if conc.mass < self.p.sequence_min_mass or fit is None or self._filter is None:
            return None
        if self._failed & {"inliers", "travel", "spread", "residual"}:
            self._count("relocalisation_sequence_fit_failed")
            return None
        at = fit.apply(kf.pose)
        if self._filter.mass_near(at.x, at.y) < self.p.sequence_min_mass:
            self._count("relocalisation_sequence_disagreed")
            return None
        return fit

    def _tentative(self, kf: Keyframe, placement: Placement, confirmed: bool) -> None:
        floor = self.p.tentative_sigma_floor_m
        cov = placement.covariance + np.diag([floor**2, floor**2, 0.0])
        self.tentative = Tentative(
            kf.id, kf.stamp, kf.travelled_distance_m, placement.apply(kf.pose), cov, confirmed
        )
        self.tentatives.append(self.tentative)
        self._count("relocalisation_tentative")

    def _confirm(self, kf: Keyframe, placement: Placement | None) -> Placement | None:
        """The placement once the accepted placements have agreed over confirm_travel_m.

        A placement joins every chain whose latest placement it agrees with (puts the latest
        keyframe within agreement_m of where that one does), or starts a chain; the latest
        _CHAINS chains are kept, so one outlying fit between agreeing ones does not restart
        the confirmation of the placement it interrupted. A keyframe whose best fit fails a
        test ends every chain."""
        if placement is None:
            self._chains = []
            return None
        latest = np.array([self._xy[-1]])
        now = placement.fit.apply(latest)[0]
        travel = kf.travelled_distance_m
        joined = []
        for chain in self._chains:
            prev = chain.latest.fit.apply(latest)[0]
            if math.hypot(*(prev - now)) <= self.p.agreement_m:
                chain.latest = placement
                joined.append(chain)
        if not joined:
            if self._chains:
                self._count("relocalisation_disagreed")
            joined = [_Chain(travel, placement)]
            self._chains = (self._chains + joined)[-_CHAINS:]
        if travel - min(c.start_m for c in joined) < self.p.confirm_travel_m:
            return None
        return placement

    @property
    def similarity_bar(self) -> float:
        """The mean match similarity a placement needs: the verifier's, or the map's own
        level where that is lower (a building whose true matches score low)."""
        bar = float(self.verifier.min_mean_match_sim)
        if self.p.similarity_bar_from_map and self.map_similarity_bar is not None:
            bar = min(bar, self.map_similarity_bar)
        return bar

    def _track(self) -> range:
        """Positions in the session lists of the latest max_track_m of path."""
        last = self._travel[-1]
        start = int(np.searchsorted(np.asarray(self._travel), last - self.p.max_track_m))
        return range(start, len(self._ids))

    def _place(self) -> Placement | None:
        p = self.p
        track = self._track()
        with_cand = [n for n in track if len(self._cand_ids[n])]
        if len(with_cand) < p.min_inliers:
            return None
        travel = np.asarray(self._travel)
        if travel[with_cand[-1]] - travel[with_cand[0]] < p.min_travel_m:
            return None
        xy = np.asarray([self._xy[n] for n in with_cand])
        m = p.candidates_per_keyframe
        cand = np.full((len(with_cand), m, 2), np.nan)
        csim = np.zeros((len(with_cand), m))
        for r, n in enumerate(with_cand):
            k = len(self._cand_ids[n])
            cand[r, :k] = self.map_xy[self._cand_ids[n]]
            csim[r, :k] = self._cand_sims[n]
        hyp = self._hypotheses(xy, cand)
        if hyp is not None:
            angles = np.concatenate([hyp[0], self._kept[0]])
            trans = np.concatenate([hyp[1], self._kept[1]])
        else:
            angles, trans = self._kept
        if not len(angles):
            return None
        # a keyframe supports a placement with the path it stands for (half the way to each
        # neighbour, a gap counting at most inlier_m): keyframes of a robot standing still
        # would otherwise back any placement turned about where it stands, and one after a
        # gap in the scans would outweigh all others
        idx = np.asarray(with_cand)
        lo, hi = np.maximum(idx - 1, track.start), np.minimum(idx + 1, track.stop - 1)
        cap = p.inlier_m
        path = 0.5 * (
            np.minimum(travel[idx] - travel[lo], cap) + np.minimum(travel[hi] - travel[idx], cap)
        )
        weight = csim * path[:, None]
        support, _ = self._support(angles, trans, xy, cand, weight)
        order = np.argsort(-support, kind="stable")
        self._kept = (angles[order[:_KEPT]], trans[order[:_KEPT]])
        best = int(order[0])
        fit, inl, dst, w = self._refit(float(angles[best]), trans[best], xy, cand, csim)
        if fit is None:
            self._count("relocalisation_too_few_inliers")
            return None
        self._kept = (
            np.append(self._kept[0], fit.angle),
            np.vstack([self._kept[1], fit.translation]),
        )
        best_support = float(
            self._support(np.array([fit.angle]), fit.translation[None], xy, cand, weight)[0][0]
        )
        rival_support = self._rival_support(fit, angles, trans, support, xy, cand, csim, weight)
        used = np.flatnonzero(inl)
        w_sum = float(w.sum())
        src = xy[used]
        spread = 0.0
        if len(used) and w_sum > 0:
            wn = w / w_sum
            spread = math.sqrt(float(wn @ ((src - wn @ src) ** 2).sum(axis=1)))
        cov = (
            placement_covariance(fit, src, dst, w, self._xy[-1], self.verifier)
            if len(used) >= 2
            else np.full((3, 3), np.inf)
        )
        # every test, in the order failures are counted; the trace (bench/relocalisation.py)
        # records them all, so one can see which test holds a true placement back
        tests: dict[str, bool | np.bool_] = {
            # fractions of path, not of keyframes: a robot standing still adds no evidence
            "inliers": len(used) >= p.min_inliers
            and path[used].sum() >= p.min_inlier_fraction * path.sum(),
            # the newest fingerprint must confirm the placement, not merely not contradict it
            "latest": bool(inl[-1]),
            "travel": float(path[used].sum()) >= p.min_travel_m,
            # as in verification: a real revisit matches well, a look-alike only just
            "similarity": len(w) > 0 and float(w.mean()) >= self.similarity_bar,
            "spread": spread >= self.verifier.min_spread,
            "residual": len(used) > 0 and float(fit.residuals.mean()) < p.max_mean_residual_m,
            "ambiguity": rival_support * p.min_ambiguity_ratio <= best_support,
        }
        self._step = TraceStep(
            self._ids[-1],
            self._travel[-1],
            (float(fit.angle), float(fit.translation[0]), float(fit.translation[1])),
            {name: bool(ok) for name, ok in tests.items()},
            best_support,
            rival_support,
            measures={
                "matched_path_m": float(path[used].sum()),
                "path_m": float(path.sum()),
                "mean_similarity": float(w.mean()) if len(w) else 0.0,
                "similarity_bar": self.similarity_bar,
                "residual_m": float(fit.residuals.mean()) if len(used) else math.inf,
                "sigma_m": position_sigma(cov),
                "sigma_yaw_deg": math.degrees(math.sqrt(cov[2, 2])),
                **self._slide(fit, src, xy, cand, weight, best_support),
            },
        )
        ids = np.asarray(with_cand)[used]
        session_ids = np.asarray([self._ids[n] for n in ids])
        placement = Placement(
            fit, session_ids, src, dst, w, best_support, rival_support, len(with_cand), cov
        )
        self._fit = placement
        self._failed = {name for name, ok in tests.items() if not ok}
        failed = next((name for name, ok in tests.items() if not ok), None)
        if failed is not None:
            self._count(_FAILURE_COUNTER[failed])
            return None
        return placement

    def _slide(
        self,
        fit: RigidFit,
        src: np.ndarray,
        xy: np.ndarray,
        cand: np.ndarray,
        weight: np.ndarray,
        best: float,
    ) -> dict[str, float]:
        """The support of the fit slid along its matched track's main direction (map frame)
        by 2-5 m, the better side, as a fraction of its own: how well the matches pin the
        placement along a straight stretch, which the residuals cannot show (measured in
        the trace only: docs/maps.md)."""
        if len(src) < 2 or best <= 0:
            return {}
        centred = src - src.mean(axis=0)
        _, vecs = np.linalg.eigh(centred.T @ centred)
        u = fit.rotation @ vecs[:, -1]
        shifts = np.array([d * sign for d in _SLIDES_M for sign in (-1.0, 1.0)])
        trans = fit.translation[None, :] + shifts[:, None] * u[None, :]
        got = self._support(np.full(len(shifts), fit.angle), trans, xy, cand, weight)[0]
        return {
            f"slide_{d:.0f}m": float(max(got[2 * n], got[2 * n + 1]) / best)
            for n, d in enumerate(_SLIDES_M)
        }

    def _rival_support(
        self,
        fit: RigidFit,
        angles: np.ndarray,
        trans: np.ndarray,
        support: np.ndarray,
        xy: np.ndarray,
        cand: np.ndarray,
        csim: np.ndarray,
        weight: np.ndarray,
    ) -> float:
        """The best support of a placement that puts the latest keyframe more than
        2 x inlier_m away from `fit`, or turns the track by more than _RIVAL_YAW: the best
        few such hypotheses are refitted first (one that converges onto `fit` is no rival)."""
        best_at = fit.apply(xy[-1:])[0]

        def rival(angle: np.ndarray, at: np.ndarray) -> np.ndarray:
            far = np.hypot(at[:, 0] - best_at[0], at[:, 1] - best_at[1]) > 2 * self.p.inlier_m
            turn = np.abs(np.remainder(angle - fit.angle + math.pi, math.tau) - math.pi)
            out: np.ndarray = far | (turn > _RIVAL_YAW)
            return out

        c, s = np.cos(angles), np.sin(angles)
        at = np.column_stack([c * xy[-1, 0] - s * xy[-1, 1], s * xy[-1, 0] + c * xy[-1, 1]]) + trans
        candidates = np.flatnonzero(rival(angles, at))
        out = 0.0
        for h in candidates[np.argsort(-support[candidates], kind="stable")][:_RIVALS_REFITTED]:
            rf = self._refit(float(angles[h]), trans[h], xy, cand, csim)[0]
            if rf is None:
                continue
            if not rival(np.array([rf.angle]), rf.apply(xy[-1:]))[0]:
                continue
            a, t = np.array([rf.angle]), rf.translation[None]
            out = max(out, float(self._support(a, t, xy, cand, weight)[0][0]))
        return out

    def _hypotheses(self, xy: np.ndarray, cand: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """(angles, translations) of every two-correspondence transform: one of the latest
        keyframes with one candidate, another keyframe >= inlier_m away with one of its,
        the two distances agreeing within inlier_m."""
        tol = self.p.inlier_m
        angles, trans = [], []
        for a in range(len(xy) - 1, max(len(xy) - 1 - _ANCHORS, -1), -1):
            d_odom = xy - xy[a]
            far = np.hypot(*d_odom.T) >= tol
            if not far.any():
                continue
            ca = cand[a][np.isfinite(cand[a, :, 0])]  # (ka, 2)
            cb = cand[far]  # (nb, m, 2)
            pb = d_odom[far]  # (nb, 2)
            d_map = cb[None, :, :, :] - ca[:, None, None, :]  # (ka, nb, m, 2)
            len_map = np.hypot(d_map[..., 0], d_map[..., 1])
            len_odom = np.hypot(*pb.T)[None, :, None]
            ok = np.isfinite(len_map) & (np.abs(len_map - len_odom) <= tol)
            if not ok.any():
                continue
            ang = (
                np.arctan2(d_map[..., 1], d_map[..., 0])
                - np.arctan2(pb[:, 1], pb[:, 0])[None, :, None]
            )
            ang = ang[ok]
            ka_idx = np.nonzero(ok)[0]
            c, s = np.cos(ang), np.sin(ang)
            pa = xy[a]
            t = ca[ka_idx] - np.column_stack([c * pa[0] - s * pa[1], s * pa[0] + c * pa[1]])
            angles.append(ang)
            trans.append(t)
        if not angles:
            return None
        return np.concatenate(angles), np.concatenate(trans)

    def _support(
        self,
        angles: np.ndarray,
        trans: np.ndarray,
        xy: np.ndarray,
        cand: np.ndarray,
        csim: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per hypothesis, the summed similarity of the keyframes it matches, and per
        hypothesis and keyframe the candidate nearest to where it puts the keyframe."""
        c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
        px = c * xy[:, 0] - s * xy[:, 1] + trans[:, :1]  # (H, n)
        py = s * xy[:, 0] + c * xy[:, 1] + trans[:, 1:]
        dx = px[:, :, None] - cand[None, :, :, 0]
        dy = py[:, :, None] - cand[None, :, :, 1]
        d = np.hypot(dx, dy)  # (H, n, m), NaN for missing candidates
        d = np.where(np.isfinite(d), d, np.inf)
        near = np.argmin(d, axis=2)
        dmin = np.take_along_axis(d, near[..., None], axis=2)[..., 0]
        sim = csim[np.arange(len(xy))[None, :], near]
        # a placement that puts keyframes right onto their matches scores more than one
        # that only passes near them (a neighbouring placement along the same corridor)
        sigma = 0.5 * self.p.inlier_m
        soft = np.exp(-0.5 * (dmin / sigma) ** 2)
        return np.where(dmin <= self.p.inlier_m, sim * soft, 0.0).sum(axis=1), near

    def _refit(
        self, angle: float, trans: np.ndarray, xy: np.ndarray, cand: np.ndarray, csim: np.ndarray
    ) -> tuple[RigidFit | None, np.ndarray, np.ndarray, np.ndarray]:
        """Least-squares refits of a hypothesis on its nearest candidates within inlier_m."""
        a, t = np.array([angle]), trans[None, :]
        fit = None
        inl = np.zeros(len(xy), dtype=bool)
        dst, w = np.zeros((0, 2)), np.zeros(0)
        for _ in range(_REFITS):
            _, near = self._support(a, t, xy, cand, csim)
            idx = near[0]
            c, s = math.cos(float(a[0])), math.sin(float(a[0]))
            placed = xy @ np.array([[c, s], [-s, c]]) + t[0]
            chosen = cand[np.arange(len(xy)), idx]
            d = np.hypot(*(placed - chosen).T)
            inl = np.isfinite(d) & (d <= self.p.inlier_m)
            if inl.sum() < 2:
                return None, inl, dst, w
            # weight: the best similarity among the keyframe's candidates near the placement
            near_all = np.hypot(*(placed[:, None, :] - cand).transpose(2, 0, 1)) <= self.p.inlier_m
            best_sim = np.where(near_all, csim, 0.0).max(axis=1)
            dst, w = chosen[inl], best_sim[inl]
            fit = fit_rigid_2d_unchecked(xy[inl], dst, w)
            a, t = np.array([fit.angle]), fit.translation[None, :]
        return fit, inl, dst, w


def placement_closure(
    placement: Placement,
    latest: Keyframe,
    map_keyframe: Keyframe,
    map_pose: np.ndarray,
    verifier: SequenceVerifier,
) -> LoopClosure:
    """The closure from `map_keyframe` (optimised pose `map_pose` in the map frame) to the
    session's `latest` keyframe that the placement implies, with the covariance of its fit
    (the verifier's: residual spread, track geometry, keyframe spacing, floors)."""
    anchor = Keyframe(
        map_keyframe.id,
        map_keyframe.stamp,
        Pose2(float(map_pose[0]), float(map_pose[1]), float(map_pose[2])),
        map_keyframe.travelled_distance_m,
        map_keyframe.fingerprint,
        session=map_keyframe.session,
    )
    w = placement.weights
    return verifier._closure(
        anchor,
        latest,
        placement.fit,
        placement.src,
        placement.dst,
        w / w.sum(),
        float(w.max()),
        len(w),
        float(placement.fit.residuals.mean()),
        median_spacing(placement.src),
    )


def placement_covariance(
    fit: RigidFit,
    src: np.ndarray,
    dst: np.ndarray,
    weights: np.ndarray,
    latest_xy: Sequence[float],
    verifier: SequenceVerifier,
) -> np.ndarray:
    """Covariance of where the fit puts the track's latest keyframe (x, y and the turn of
    the track, map frame), by the verifier's model of a fit's error (residual spread with
    its correlation along the track, the heading's lever arm from the track's centroid to
    its end, keyframe spacing, floors). On a short or straight track the heading is weakly
    determined and its lever arm long, so the latest keyframe's sigma is large though the
    residuals are small: that is the error of an early placement.

    Keyframes of a robot standing still (a step shorter than a tenth of the mean step)
    count as one place: each of them has its share of the place's weight, and the spacing
    is the path per place. Counted as independent matches, with a median step of 0, they
    made a fit look ten times as precise as it was (IPIN, where the surveyor stops at
    landmarks: sigma 0.15 m from 7 places)."""
    sc = fit.src_centroid
    px, py = float(latest_xy[0]) - float(sc[0]), float(latest_xy[1]) - float(sc[1])

    def placed(v: Sequence[float]) -> np.ndarray:
        c, s = math.cos(v[0]), math.sin(v[0])
        return np.array([c * px - s * py + v[1], s * px + c * py + v[2], v[0]])

    x0 = np.array([fit.angle, fit.dst_centroid[0], fit.dst_centroid[1]])
    steps = np.hypot(*np.diff(src, axis=0).T)
    moving, place = stop_places(steps)
    per_place = np.bincount(place)[place]
    w = np.asarray(weights, dtype=float) / per_place
    spacing = float(steps.sum()) / max(int(moving.sum()), 1)
    return verifier._covariance(fit, src, dst, w / w.sum(), placed, x0, spacing)


def position_sigma(cov: np.ndarray) -> float:
    """The standard deviation along the worst direction of a pose covariance's x/y block."""
    xy = np.asarray(cov, dtype=float)[:2, :2]
    if not np.isfinite(xy).all():
        return math.inf
    return math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (xy + xy.T))[-1]), 0.0))


def nearest_map_keyframe(map_xy: np.ndarray, xy: Sequence[float]) -> int:
    return int(np.argmin(np.hypot(map_xy[:, 0] - xy[0], map_xy[:, 1] - xy[1])))
