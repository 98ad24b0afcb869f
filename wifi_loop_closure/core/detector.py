"""The online loop-closure detector: the one code path of the node, the pipeline and benchmarks.

    kfr = Keyframer.from_config(cfg); det = LoopClosureDetector(cfg)
    for each odometry sample:  for kf in kfr.add_odometry(s): closures += det.add_keyframe(kf)
    for each scan:             for kf in kfr.add_scan(t, readings): closures += det.add_keyframe(kf)
    at the end:                kfr.flush(); closures += det.flush()

Timing. Candidates of keyframe j are searched when j arrives, but j's window needs the
w - 1 - w//2 keyframes after it (9 for w = 20), so they are verified once those have arrived.
Verified closures then pass non-maximum suppression (NMS) with radius r: two closures are
neighbours when both their `to` ids and their `from` ids differ by <= r (so a third pass can
close to the first and to the second pass). Going along `to`, the earliest undecided closure
c0 waits until every closure with `to` <= c0.to + r is verified; then the best of its
neighbours with `to` in [c0.to, c0.to + r] is published and all its neighbours (later ones
too, as they arrive) are suppressed. "Best" = lowest mean residual (ties: higher similarity),
because the constraint is T, and the residual measures how well T fits the two tracks; with
verification.nms_rank "uncertainty", the smallest determinant of the closure's covariance
(ties: the residual), the constraint the fit itself predicts to be the most precise.
Published closures are > r apart in `to` and at most 2r + 1 apart along a continuous revisit,
so with r = w/2 one closure covers each ~w/2 keyframes. Total delay: w - 1 - w//2 + r
keyframes (19 by default); `flush()` verifies the rest with windows clipped at the end.

Sessions (`Keyframe.session`: one continuous odometry stream each, e.g. the sessions of a
loaded map and the run against it): from its first keyframe on, a session searches every
keyframe of earlier sessions without the accumulated-distance gate (the drift between two sessions
is unknown), and its own session's keyframes behind the gate as usual. Verification windows
never cross a session boundary, since two sessions' odometry frames are unrelated; so an
inter-session closure still needs a whole sequence to match. `load_map` indexes a map's
keyframes as earlier sessions; `start_session()` ends the current one.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Sequence

import numpy as np

from .candidates import CandidateIndex, dense_row
from .closure_gate import ClosureGate
from .fingerprint import Fingerprint
from .map_contrast import MapContrast, measure_map_contrast
from .map_store import WifiMap
from .params import Config
from .planar import compose_floats, inverse_floats
from .relocaliser import Placement, Relocaliser, nearest_map_keyframe, placement_closure
from .similarity import SimilarityModel
from .thresholds import ADAPTIVE, AdaptiveThresholds
from .types import Keyframe, LoopClosure
from .verification import SequenceVerifier, compose
from .yaw_anchor import YawAnchors

# Sessions are laid end to end on the candidate index's travel axis with this gap between
# them, so that every keyframe of an earlier session lies behind any distance gate.
SESSION_GAP_M = 1.0e7


class _Suppressor:
    def __init__(
        self,
        radius: int,
        agreement_m: float = 0.0,
        min_agreeing: int = 0,
        poses: Sequence[Keyframe] | None = None,
        rank: str = "residual",
    ):
        self.radius = radius
        self.by_uncertainty = rank == "uncertainty"
        self.agreement_m = agreement_m
        self.min_agreeing = min_agreeing
        self.keyframes = poses if poses is not None else []
        self.undecided: list[LoopClosure] = []
        self.published: list[LoopClosure] = []
        self.suppressed = 0
        self.unsupported = 0
        # closures that may be decided before their whole NMS stretch is verified, as soon
        # as enough of them agree (a session relocalising: see LoopClosureDetector)
        self.eager: Callable[[LoopClosure], bool] = lambda c: False
        self.eager_published = 0

    def _near(self, a: LoopClosure, b: LoopClosure) -> bool:
        return abs(a.to_id - b.to_id) <= self.radius and abs(a.from_id - b.from_id) <= self.radius

    def _rank(self, c: LoopClosure) -> tuple[float, float, float, int, int]:
        # The covariance's determinant (the volume of its (x, y, yaw) error ellipsoid) needs
        # no constant to weigh metres against radians: a closure's yaw error moves the graph
        # by yaw times a lever arm that the closure cannot know, its position error directly.
        volume = float(np.linalg.slogdet(c.covariance)[1]) if self.by_uncertainty else 0.0
        return (volume, c.mean_residual_m, -c.similarity, c.to_id, c.from_id)

    def _agreeing(self, group: list[LoopClosure]) -> np.ndarray:
        """Per member, how many members (itself included) predict its relative pose within
        agreement_m: closure g, carried by odometry from (g.from, g.to) to (c.from, c.to),
        predicts c as inv(P_cf) P_gf Z_g inv(P_gt) P_ct. Over <= r keyframes odometry is
        precise, so the closures of one true revisit agree; a look-alike stands alone."""
        kf = self.keyframes
        pose = {
            k: (float(kf[k].pose.x), float(kf[k].pose.y), float(kf[k].pose.yaw))
            for c in group
            for k in (c.from_id, c.to_id)
        }
        n = len(group)
        # each closure as a map-free "pose of to in the frame of from", moved to a common
        # reference: A_g = P_gf Z_g inv(P_gt) is the frame correction it implies (T in
        # verification); two closures agree when their corrections move c.to alike.
        # (SE(2) on float tuples: the arithmetic of compose/inverse, n^2 times per group)
        corr = [
            compose_floats(
                compose_floats(pose[c.from_id], (float(c.dx), float(c.dy), float(c.dyaw))),
                inverse_floats(pose[c.to_id]),
            )
            for c in group
        ]
        out = np.zeros(n, dtype=int)
        for a, c in enumerate(group):
            pt = pose[c.to_id]
            moved = np.array([compose_floats(corr[g], pt)[:2] for g in range(n)])
            out[a] = int((np.linalg.norm(moved - moved[a], axis=1) <= self.agreement_m).sum())
        return out

    def near_published(self, c: LoopClosure, radius: int) -> bool:
        """Whether a published closure lies within `radius` ids of c at both ends."""
        for p in reversed(self.published):
            if c.to_id - p.to_id > radius:
                break
            if abs(c.to_id - p.to_id) <= radius and abs(c.from_id - p.from_id) <= radius:
                return True
        return False

    def drop_near(self, c: LoopClosure, radius: int) -> None:
        """Forget the undecided closures within `radius` ids of c at both ends."""
        self.undecided = [
            u
            for u in self.undecided
            if not (abs(u.to_id - c.to_id) <= radius and abs(u.from_id - c.from_id) <= radius)
        ]

    def add(self, c: LoopClosure) -> None:
        # published ones are sorted by to_id; only the last few can be within the radius
        for p in reversed(self.published):
            if c.to_id - p.to_id > self.radius:
                break
            if self._near(c, p):
                self.suppressed += 1
                return
        self.undecided.append(c)

    def decide(self, frontier: float) -> list[LoopClosure]:
        """Publish what is final once all closures with to_id <= frontier are verified."""
        out = []
        while self.undecided:
            c0 = min(self.undecided, key=lambda c: (c.to_id, c.from_id))
            early = c0.to_id + self.radius > frontier
            if early and not (self.eager(c0) and self.agreement_m > 0 and self.radius > 0):
                break
            group = [
                c for c in self.undecided if c.to_id - c0.to_id <= self.radius and self._near(c, c0)
            ]
            if early:
                # only what already agrees is published now; the rest waits as usual
                agree = (
                    self._agreeing(group)
                    if len(group) >= self.min_agreeing
                    else np.zeros(0, dtype=int)
                )
                if not len(agree) or int(max(agree)) < self.min_agreeing:
                    break
            if self.radius == 0:  # no suppression, so no stretch to agree over
                best, support = group[0], self.min_agreeing
            elif self.agreement_m > 0:
                agree = self._agreeing(group)
                a = max(
                    range(len(group)),
                    key=lambda m: (agree[m], tuple(-x for x in self._rank(group[m]))),
                )
                best, support = group[a], int(agree[a])
            else:
                best, support = min(group, key=self._rank), len(group)
            if support < self.min_agreeing:
                # no consensus: drop this stretch's closures, publish none
                self.unsupported += len(group)
                self.undecided = [c for c in self.undecided if all(c is not g for g in group)]
                continue
            rest = [c for c in self.undecided if c is not best and not self._near(c, best)]
            self.suppressed += len(self.undecided) - len(rest) - 1
            self.undecided = rest
            # kept sorted by to_id (after equal ones, as a stable sort of the appended list
            # would): sorting the whole list per decision cost O(n log n) each on long runs
            bisect.insort(self.published, best, key=_to_id)
            out.append(best)
            if early:
                self.eager_published += 1
        return out


def _to_id(c: LoopClosure) -> int:
    return c.to_id


class LoopClosureDetector:
    def __init__(self, cfg: Config | None = None):
        cfg = cfg or Config()
        self.cfg = cfg
        self.similarity = SimilarityModel(cfg.section("similarity"))
        self.index = CandidateIndex(cfg.section("detection"), self.similarity)
        self.verifier = SequenceVerifier(cfg.section("verification"), self.similarity)
        self.keyframes: list[Keyframe] = []
        self.best_similarity: list[float] = []  # per keyframe, to earlier eligible ones
        self._pending: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # j -> candidate (ids, sims)
        # Similarity rows of the recent keyframes: _rows[m][a] = sim(a, m) for all a < m. The
        # search computes each new keyframe's row over ALL earlier keyframes anyway (one
        # bincount pass; the eligibility cut is applied afterwards), and window i always ends
        # before window j starts, so the window matrix of any candidate is a gather from the
        # rows of window j: no per-verification similarity computation. Only the rows of
        # keyframes that can still be in a window j are kept (~w + delay = 30 rows): 30 x N
        # float64, e.g. ~24 MB at 100k keyframes.
        self._rows: dict[int, np.ndarray] = {}
        self._nms = _Suppressor(
            cfg["verification.nms_radius_keyframes"],
            cfg["verification.nms_agreement_m"],
            cfg["verification.min_agreeing_closures"],
            self.keyframes,
            cfg["verification.nms_rank"],
        )
        self._counters: dict[str, int] = {}
        self._last_stamp = 0.0
        # A session that has not yet closed to an earlier one publishes its first
        # inter-session closure as soon as verification.min_agreeing_closures of them agree,
        # without waiting for the rest of the NMS stretch: the same consensus, ~r keyframes
        # (and metres of driving) sooner, when a robot most needs to know where it is.
        self._nms.eager = self._relocalising
        self._located_sessions: set[int] = set()
        self._session_starts: list[int] = []  # first keyframe id of each session, ascending
        self._travel_offset = 0.0  # of the current session on the index's travel axis
        self._new_session = False
        self.map_keyframes = 0  # how many keyframes came from a loaded map
        # With a loaded map, a session is placed in it by core/relocaliser.py; its verified
        # inter-session closures wait here until then and go out only if they agree.
        self.relocaliser: Relocaliser | None = None
        self._map_poses = np.zeros((0, 3))
        self.map_contrast: MapContrast | None = None
        self._held: list[LoopClosure] = []
        self.thresholds = AdaptiveThresholds(cfg.section("detection"), cfg.section("verification"))
        self._xy = np.zeros((64, 2))  # odometry positions by id, grown by doubling
        self.gate = ClosureGate(
            cfg.section("backend"), cfg["verification.odometry_gate_probability"]
        )
        self._anchors = YawAnchors(cfg.section("verification"), cfg["verification.nms_agreement_m"])
        self._anchors_on = (
            cfg["verification.yaw_anchor_max_sigma_rad"] > cfg["verification.max_yaw_sigma_rad"]
        )
        self._tentative_nms = _Suppressor(
            cfg["verification.nms_radius_keyframes"],
            cfg["verification.nms_agreement_m"],
            cfg["verification.yaw_anchor_min_agreeing"],
            self.keyframes,
            cfg["verification.nms_rank"],
        )
        self._window_length_m = cfg["verification.window_length_m"]
        self._window_chosen = self._window_length_m <= 0

    # --- sessions -------------------------------------------------------------------------
    def start_session(self) -> list[LoopClosure]:
        """End the current session: verify what it still has pending (its windows cannot
        grow any more) and return the closures that became final; the next keyframe starts
        a new session, which searches all earlier ones without the distance gate."""
        out = self._verify_upto(math.inf) if self.keyframes else []
        self._new_session = True
        return out

    def load_map(self, wmap: WifiMap) -> None:
        """Index a saved map's keyframes as earlier sessions (they are not searched again);
        new keyframes then continue at id len(wmap)."""
        if self.keyframes:
            raise ValueError("load_map needs an empty detector")
        for kf in wmap.keyframes:
            self._begin(kf)
            self.index.add(kf.id, kf.travelled_distance_m + self._travel_offset, kf.fingerprint)
            self._remember_xy(kf)
            self.gate.add_keyframe(kf)
            self.keyframes.append(kf)
            self.best_similarity.append(0.0)
        self.map_keyframes = len(wmap.keyframes)
        self._new_session = True
        reloc = self.cfg.section("relocalisation")
        if reloc.enabled and len(wmap.keyframes):
            self._map_poses = np.asarray(wmap.poses, dtype=float).reshape(-1, 3)
            self.relocaliser = Relocaliser(
                reloc, self._map_poses, self.index.min_similarity, self.verifier
            )
            if reloc.similarity_bar_from_map:
                self._measure_map_contrast(wmap)
        self._count("map_keyframes", len(wmap.keyframes))

    def _measure_map_contrast(self, wmap: WifiMap) -> None:
        """The map's own similarity levels (core/map_contrast.py) for the relocaliser."""
        assert self.relocaliser is not None
        det = self.cfg.section("detection")
        n = len(wmap.keyframes)
        self.map_contrast = measure_map_contrast(
            wmap.keyframes,
            self._map_poses[:, :2],
            lambda kf: self.index.scores(kf.fingerprint, n - 1),
            lambda a, b: float(self.similarity.pair(a.fingerprint, b.fingerprint)),
            det.adaptive_far_m,
            det.adaptive_far_quantile,
        )
        if self.map_contrast is not None:
            frac = self.cfg["verification.adaptive_match_fraction"]
            self.relocaliser.map_similarity_bar = self.map_contrast.level(frac)
            self.relocaliser.map_contrast = self.map_contrast

    def _begin(self, kf: Keyframe) -> bool:
        """Bookkeeping of session boundaries; True when kf starts a session."""
        if self.keyframes and not self._new_session and kf.session == self.keyframes[-1].session:
            return False
        self._new_session = False
        if self.keyframes:
            self._travel_offset = self.index._travelled[-1] + SESSION_GAP_M
        self._session_starts.append(kf.id)
        if self.relocaliser is not None:
            self.relocaliser.start_session()
            if self._held:
                self._count("held_closures_dropped_unplaced", len(self._held))
                self._held = []
        return True

    def session_span(self, kf_id: int) -> range:
        """Ids of the session that keyframe `kf_id` belongs to (known so far)."""
        s = int(np.searchsorted(self._session_starts, kf_id, side="right")) - 1
        stop = (
            self._session_starts[s + 1]
            if s + 1 < len(self._session_starts)
            else len(self.keyframes)
        )
        return range(self._session_starts[s], stop)

    def _placing(self, kf: Keyframe) -> bool:
        """Whether the relocaliser is placing kf's session in the loaded map now."""
        return (
            self.relocaliser is not None
            and kf.id >= self.map_keyframes
            and kf.session not in self._located_sessions
        )

    def _relocalise(self, kf: Keyframe, ids: np.ndarray, sims: np.ndarray) -> list[LoopClosure]:
        """Feed kf (and its similarities to the map's keyframes) to the relocaliser; the
        relocalising closure and the held closures that agree with it once it places kf's
        session."""
        if not self._placing(kf):
            return []
        assert self.relocaliser is not None  # _placing says so
        on_map = ids < self.map_keyframes
        self.relocaliser.min_similarity = self.index.min_similarity
        placement = self.relocaliser.add(kf, ids[on_map], sims[on_map])
        if placement is None:
            return []
        at = placement.apply(kf.pose)
        anchor = nearest_map_keyframe(self._map_poses[:, :2], (at.x, at.y))
        closure = placement_closure(
            placement, kf, self.keyframes[anchor], self._map_poses[anchor], self.verifier
        )
        closure.detected_stamp = kf.stamp
        self._located_sessions.add(kf.session)
        self._count("relocalised_by_track")
        self._count("inter_session_closures")
        self._count("published")
        out = [closure]
        for c in self._held:
            if self._agrees(c, placement):
                out.append(c)
                self._count("held_closures_published")
                self._count("inter_session_closures")
                self._count("published")
            else:
                self._count("held_closures_dropped_disagreeing")
        self._held = []
        return out

    def _agrees(self, c: LoopClosure, placement: Placement) -> bool:
        """A held closure from a map keyframe agrees with the placement when it puts its `to`
        keyframe within inlier_m of where the placement does."""
        if c.from_id >= self.map_keyframes:
            return False
        assert self.relocaliser is not None  # closures are held only while placing
        via = compose(self._map_poses[c.from_id], np.array([c.dx, c.dy, c.dyaw]))
        at = placement.apply(self.keyframes[c.to_id].pose)
        return math.hypot(via[0] - at.x, via[1] - at.y) <= self.relocaliser.p.inlier_m

    def _relocalising(self, c: LoopClosure) -> bool:
        s = self.keyframes[c.to_id].session
        return self.keyframes[c.from_id].session != s and s not in self._located_sessions

    def is_inter_session(self, lc: LoopClosure) -> bool:
        return self.keyframes[lc.from_id].session != self.keyframes[lc.to_id].session

    @property
    def counters(self) -> dict[str, int]:
        out = dict(self._counters)
        out["suppressed"] = self._nms.suppressed
        if self._anchors_on:
            out["yaw_anchored"] = self._anchors.anchored
            out["yaw_tentative_unanchored"] = self._anchors.expired
            out["yaw_anchored_published"] = len(self._tentative_nms.published)
        out["unsupported"] = self._nms.unsupported
        if self._nms.eager_published:
            out["published_early_relocalising"] = self._nms.eager_published
        if self.relocaliser is not None:
            out.update(self.relocaliser.counters)
        out["keyframes"] = len(self.keyframes)
        if self.gate.held:
            out["held_inconsistent_with_odometry"] = self.gate.held
            out["released_with_a_partner"] = self.gate.released
        return out

    def _count(self, reason: str, n: int = 1) -> None:
        self._counters[reason] = self._counters.get(reason, 0) + n

    def add_keyframe(self, kf: Keyframe) -> list[LoopClosure]:
        """Index one keyframe; returns closures that became final with it (usually none)."""
        if kf.id != len(self.keyframes):
            raise ValueError(
                f"keyframe id {kf.id} out of sequence (expected "
                f"{len(self.keyframes)}); feed keyframes from one Keyframer"
            )
        out: list[LoopClosure] = []
        if self.keyframes and not self._new_session and kf.session != self.keyframes[-1].session:
            out = self.start_session()
        if self._begin(kf) and len(self.keyframes) > self.map_keyframes:
            self._count("sessions_started")
        travelled = kf.travelled_distance_m + self._travel_offset
        last_eligible = self.index.last_eligible_id(travelled)
        # full row over every earlier keyframe (kept for verification), then the eligible part
        ids, sims = self.index.scores(kf.fingerprint, kf.id - 1 if last_eligible >= 0 else -1)
        if last_eligible >= 0:
            self._rows[kf.id] = dense_row(ids, sims, kf.id)
            cut = int(np.searchsorted(ids, last_eligible, side="right"))
            ids, sims = ids[:cut], sims[:cut]
        self.best_similarity.append(float(sims.max()) if len(sims) else 0.0)
        self._observe(kf, last_eligible)
        self.index.min_similarity = self.thresholds.min_similarity
        self.verifier.min_mean_match_sim = self.thresholds.min_mean_match_similarity
        cand = self.index.select(ids, sims)
        self.index.add(kf.id, travelled, kf.fingerprint)
        self.gate.add_keyframe(kf)
        self.keyframes.append(kf)
        self._last_stamp = kf.stamp
        out += self._relocalise(kf, ids, sims)
        if len(cand):
            if not self._window_chosen:
                self._choose_window()
            self._count("keyframes_with_candidates")
            self._count("candidates", len(cand))
            self._pending[kf.id] = (cand.ids, cand.similarities)
        ready = kf.id - self.verifier.keyframes_after
        return out + self._verify_upto(ready)

    # At most this many eligible keyframes per query feed the far-pair statistics (strided),
    # so their cost stays bounded on long runs.
    _FAR_SAMPLE = 2000

    def _observe(self, kf: Keyframe, last_eligible: int) -> None:
        """Near/far similarity statistics of the new keyframe (core/thresholds.py). Near:
        the previous keyframe of the same session; far: eligible keyframes of this session
        more than adaptive_far_m away in odometry (other sessions' odometry frames differ)."""
        self._remember_xy(kf)
        near = step = None
        span = self.session_span(kf.id) if self.keyframes else range(kf.id, kf.id)
        if kf.id > 0 and kf.id - 1 in span:
            prev = self.keyframes[kf.id - 1]
            near = float(self.similarity.pair(prev.fingerprint, kf.fingerprint))
            step = kf.travelled_distance_m - prev.travelled_distance_m
        far_sims, far_n = np.zeros(0), 0
        first, last = max(span.start, 0), min(last_eligible, kf.id - 1)
        if last >= first and self.thresholds.mode == ADAPTIVE and kf.id in self._rows:
            idx = np.arange(first, last + 1, max(1, (last + 1 - first) // self._FAR_SAMPLE))
            d = np.hypot(*(self._xy[idx] - self._xy[kf.id]).T)
            far = idx[d > self.thresholds.far_m]
            far_n = len(far)
            vals = self._rows[kf.id][far]
            far_sims = vals[vals > 0]
        self.thresholds.observe(kf.num_access_points, step, near, far_sims, far_n)

    def _choose_window(self) -> None:
        """Windows of window_length_m of travel where keyframes are close together: the
        rigid fit's rotation is fixed by the track's extent in metres, not by its keyframe
        count (20 keyframes 1 m apart leave the yaw of a straight stretch uncertain). Chosen
        once, before anything is verified, so that every closure of a run uses one window."""
        self._window_chosen = True
        base = self.cfg["verification.window_size"]
        spacing = self.thresholds.keyframe_spacing_m
        if spacing <= 0:
            return
        w = min(max(round(self._window_length_m / spacing), base), 2 * base)
        self.verifier.window_size = w

    def _remember_xy(self, kf: Keyframe) -> None:
        """Odometry position by id: far pairs here, verification windows (no per-candidate
        gathering from the keyframes)."""
        if kf.id >= len(self._xy):
            self._xy = np.resize(self._xy, (2 * kf.id + 2, 2))
        self._xy[kf.id] = (kf.pose.x, kf.pose.y)

    def threshold_report(self) -> dict[str, float | int | str]:
        """What the run chose for its similarity thresholds, and why (core/thresholds.py), and
        its odometry noise scale and the closures the odometry gate holds
        (core/closure_gate.py)."""
        out = self.thresholds.report()
        out["odometry_noise_scale"] = round(self.gate.consistency.scale, 4)
        out["window_keyframes"] = self.verifier.window_size
        if self.map_contrast is not None and self.relocaliser is not None:
            out["map_s_near_median"] = round(self.map_contrast.s_near, 4)
            out["map_s_far_quantile"] = round(self.map_contrast.s_far, 4)
            out["relocalisation_similarity_bar"] = round(self.relocaliser.similarity_bar, 4)
        out["closures_held"] = self.gate.waiting
        return out

    def flush(self) -> list[LoopClosure]:
        """End of data: verify everything pending (windows clipped) and decide all closures."""
        return self._verify_upto(math.inf)

    def _verify_upto(self, frontier: float) -> list[LoopClosure]:
        for j in sorted(j for j in self._pending if j <= frontier):
            ids, sims = self._pending.pop(j)
            block = self._window_block(ids)
            span_j = self.session_span(j)
            for i, s in zip(ids.tolist(), sims.tolist()):
                v = self.verifier.verify(
                    self.keyframes,
                    i,
                    j,
                    s,
                    window_matrix=block,
                    # sessions are consecutive ids: an i at or after j's start is in j's
                    span_i=span_j if i >= span_j.start else self.session_span(i),
                    span_j=span_j,
                    positions=self._xy,
                )
                if v.accepted:
                    assert v.closure is not None  # an accepted verification carries it
                    self._count("verified")
                    self._nms.add(v.closure)
                    if self._anchors_on:
                        self._add_anchored(self._anchors.add_anchor(v.closure, self.keyframes))
                else:
                    self._count(v.reason)
                    if v.tentative:
                        assert v.closure is not None  # a tentative verification carries it
                        # between sessions the map side's poses are the map's estimates, not
                        # odometry, and relocalisation has its own consensus: no anchoring
                        if not self.is_inter_session(v.closure):
                            self._add_anchored(
                                self._anchors.add_tentative(v.closure, self.keyframes)
                            )
        decided = self._nms.decide(frontier)
        if self._anchors_on:
            self._anchors.expire(frontier)
            for c in decided:
                self._tentative_nms.drop_near(c, self.verifier.window_size)
            decided = sorted(decided + self._tentative_nms.decide(frontier), key=_to_id)
        self._drop_rows()
        out = []
        for c in self.gate.admit(decided, self.keyframes):
            c.detected_stamp = self._last_stamp
            if self.is_inter_session(c):
                if self._placing(self.keyframes[c.to_id]):
                    self._held.append(c)
                    self._count("held_until_placed")
                    continue
                self._count("inter_session_closures")
                self._located_sessions.add(self.keyframes[c.to_id].session)
            out.append(c)
        self._count("published", len(out))
        return out

    def _add_anchored(self, released: list[LoopClosure]) -> None:
        """Anchored tentative closures fill the gaps that the certain ones leave: one whose
        NMS neighbour is a published closure is dropped, and the NMS of the certain closures
        never sees them (its stretches are decided as without anchoring); the others pass
        their own NMS, and a published closure removes its undecided neighbours there."""
        for c in released:
            if self._nms.near_published(c, self.verifier.window_size):
                self._count("yaw_anchored_dropped_near_published")
            else:
                self._tentative_nms.add(c)

    def _row(self, m: int) -> np.ndarray:
        row = self._rows.get(m)
        if row is None:  # keyframe searched before anything was eligible: compute it now
            row = self._rows[m] = self.index.row(self.keyframes[m].fingerprint, m - 1)
        return row

    def _window_matrix(self, win_i: range, win_j: range) -> np.ndarray:
        """sims[a, b] = sim(win_i[a], win_j[b]); needs win_i.stop <= win_j.start."""
        # np.stack(..., axis=1) (the same C-ordered array), for half of its cost
        rows = [self._row(b)[win_i.start : win_i.stop] for b in win_j]
        return np.array(rows).T.copy() if rows else np.zeros((len(win_i), 0))

    def _window_block(self, ids: np.ndarray) -> Callable[[range, range], np.ndarray]:
        """`_window_matrix` for the candidates `ids` of one keyframe j: they share window j,
        so the rows of window j are gathered once per stretch of overlapping windows i (the
        candidates of one revisit) and each candidate's matrix is a slice of its stretch.
        One block over all of them would span every lap between the oldest candidate and j
        (the whole map on a long session) to use a few windows of it."""
        half, w = self.verifier.window_size // 2, self.verifier.window_size
        spans: list[tuple[int, int]] = []  # disjoint [lo, hi) covering every window i
        for i in np.unique(ids).tolist():
            lo, hi = max(i - half, 0), i - half + w
            if spans and lo <= spans[-1][1]:
                spans[-1] = (spans[-1][0], max(spans[-1][1], hi))
            else:
                spans.append((lo, hi))
        starts = [lo for lo, _ in spans]
        cache: dict[tuple[range, int], np.ndarray] = {}

        def matrix(win_i: range, win_j: range) -> np.ndarray:
            k = bisect.bisect_right(starts, win_i.start) - 1
            if k < 0:
                return self._window_matrix(win_i, win_j)
            lo, hi = spans[k]
            stop = min(hi, win_j.start)
            if not win_i.stop <= stop:
                return self._window_matrix(win_i, win_j)
            key = (win_j, k)
            block = cache.get(key)
            if block is None or len(block) < stop - lo:
                block = cache[key] = self._window_matrix(range(lo, stop), win_j)
            return block[win_i.start - lo : win_i.stop - lo]

        return matrix

    def _drop_rows(self) -> None:
        """Forget rows no window j can include any more (pending or future candidates)."""
        first_j = min(self._pending) if self._pending else len(self.keyframes)
        oldest = first_j - self.verifier.window_size // 2
        for m in [m for m in self._rows if m < oldest]:
            del self._rows[m]

    @property
    def closures(self) -> list[LoopClosure]:
        """All closures published so far, by `to` id."""
        return sorted(self._nms.published + self._tentative_nms.published, key=_to_id)


def similarity_matrix(fingerprints: Sequence[Fingerprint], cfg: Config | None = None) -> np.ndarray:
    """Full pairwise similarity matrix (offline plots)."""
    cfg = cfg or Config()
    return SimilarityModel(cfg.section("similarity")).matrix(fingerprints)


def best_earlier_similarity(keyframes: Sequence[Keyframe], cfg: Config | None = None) -> np.ndarray:
    """Each keyframe's best similarity to earlier eligible keyframes (offline plots)."""
    cfg = cfg or Config()
    index = CandidateIndex(cfg.section("detection"), SimilarityModel(cfg.section("similarity")))
    out = np.zeros(len(keyframes))
    for n, kf in enumerate(keyframes):
        _, sims = index.scores(kf.fingerprint, index.last_eligible_id(kf.travelled_distance_m))
        out[n] = sims.max() if len(sims) else 0.0
        index.add(n, kf.travelled_distance_m, kf.fingerprint)
    return out
