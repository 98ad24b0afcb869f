"""Pose-graph backend: keyframes and loop closures into a GTSAM iSAM2 Pose2 graph.

Each keyframe id is a Pose2 variable (the GTSAM key is the id itself). The first keyframe gets a
prior; each further one a BetweenFactorPose2 to the previous keyframe from the odometry poses,
whose sigmas grow with the distance travelled between them. Loop closures are BetweenFactorPose2
with their own covariance under a robust kernel. Every update hands iSAM2 only the new factors
and values, and new factors wait to be handed over together: one update per
`backend.update_every_keyframes` keyframes, closures included, since a closure re-eliminates
the loop it closes and the closures of neighbouring keyframes close nearly the same loop.
A closure that the current estimate already satisfies within its covariance waits longer, up
to `backend.loop_update_every_keyframes` keyframes, while the odometry goes on.
Whatever reads the optimised poses (and a relocalisation) applies what waits first; map->odom
is iSAM2's as it is (`flush` to include what waits).

Frames: keyframe poses are odometry (`odom`) poses; optimised poses live in `map`. The correction
map->odom is T = optimised(latest) ∘ odom(latest)^-1, and newer odometry p maps to T ∘ p.

Sessions (one continuous odometry stream each; `Keyframe.session`, or `start_session()`): the
first keyframe of a new session gets no odometry factor to the previous one, since the two
odometry frames are unrelated. Until a loop closure ties it to an earlier session, the new
session "floats": its keyframes and its own closures are held outside iSAM2 and reported in
their odometry frame (map->odom = identity, the best guess without a map). The first closure
to an earlier (anchored) session relocalises it: map<-odom of the session follows from that
closure, every held keyframe enters the graph at that guess with its odometry factors, the
held closures and the relocalising one (so the initial error is small and the robust kernel
does not discount it), and `relocalisations` records where the session is in the map.
`from_map` rebuilds the graph of a saved map (core/map_store), after which every new keyframe
starts a new session.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import gtsam
import numpy as np

from .map_store import MapFactor, WifiMap
from .odometry_consistency import OdometryConsistency, odometry_sigmas
from .params import BackendParams
from .planar import between, compose, inverse, wrap_angle
from .pose_graph import Edge, PoseGraph
from .types import Keyframe, LoopClosure, Pose2

log = logging.getLogger(__name__)

ADDED = "added"
DUPLICATE = "duplicate"
PENDING = "pending"
REJECTED_BAD_COVARIANCE = "rejected_bad_covariance"
REJECTED_NON_FINITE = "rejected_non_finite"
REJECTED_SELF_LOOP = "rejected_self_loop"
REJECTED_UNKNOWN_KEYFRAME = "rejected_unknown_keyframe"
REJECTED_QUEUE_FULL = "rejected_queue_full"
# a closure inside a session that has not relocalised yet: it enters the graph with the session
HELD = "held_until_relocalised"
# a closure that relocalised its session (it is in the graph)
RELOCALISED = "relocalised"
# a closure touching an earlier session that never relocalised: nowhere to put it
REJECTED_UNANCHORED = "rejected_unanchored_session"
# a closure that the map already satisfies, from a stretch of a pass that a loop factor ties
# already (backend.loop_spacing_m): it adds no factor (it is still published and counted)
THINNED = "thinned"


class CovarianceError(ValueError):
    """A covariance that is not a finite, symmetric, positive (semi-)definite 3x3 matrix."""


def validated_covariance(cov: np.ndarray, floor_sigmas: tuple[float, float, float]) -> np.ndarray:
    """`cov` symmetrised, checked and floored so no axis is more certain than `floor_sigmas`.

    Positive semi-definite input is accepted: adding the (positive) floor makes it definite.
    """
    c: np.ndarray = np.asarray(cov, dtype=float)
    if c.shape != (3, 3):
        raise CovarianceError(f"covariance must be 3x3, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise CovarianceError("covariance has non-finite entries")
    scale = max(float(np.max(np.abs(c))), 1e-300)
    if np.max(np.abs(c - c.T)) > 1e-9 * scale:
        raise CovarianceError("covariance is not symmetric")
    c = 0.5 * (c + c.T)
    if np.min(np.linalg.eigvalsh(c)) < -1e-9 * scale:
        raise CovarianceError("covariance is not positive semi-definite")
    floor = np.square(np.asarray(floor_sigmas, dtype=float))
    c = c + np.diag(np.maximum(floor - np.diag(c), 0.0))
    try:
        np.linalg.cholesky(c)
    except np.linalg.LinAlgError:
        raise CovarianceError("covariance is singular even after the floor") from None
    return c


def tangent_covariance(cov_xyyaw: np.ndarray, dyaw: float) -> np.ndarray:
    """Covariance of (dx, dy, dyaw) in the `from` frame -> Pose2 tangent space at the measurement.

    GTSAM (and g2o) perturb a relative pose z as z·Exp(xi), whose translation part is xi rotated
    by z's yaw; to first order J = blockdiag(R(dyaw), 1) and cov_xi = J^T cov J.
    A no-op when the x/y block is isotropic.
    """
    c, s = math.cos(dyaw), math.sin(dyaw)
    j = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    out: np.ndarray = j.T @ cov_xyyaw @ j
    return out


def _gtsam_pose(p: Pose2) -> gtsam.Pose2:
    return gtsam.Pose2(p.x, p.y, p.yaw)


def _pose(p: gtsam.Pose2) -> Pose2:
    return Pose2(float(p.x()), float(p.y()), float(p.theta()))


@dataclass
class _Pending:
    closure: LoopClosure
    covariance: np.ndarray  # tangent space, floored


@dataclass(frozen=True)
class Relocalisation:
    """Where a new session turned out to be in the map frame, when its first closure to an
    earlier session arrived."""

    session: int
    closure: LoopClosure
    keyframe_id: int  # the session's latest keyframe when it relocalised
    stamp: float  # that keyframe's stamp
    travelled_m: float  # distance driven in the session until then
    pose: Pose2  # that keyframe's pose in the map frame, right after relocalising
    covariance: np.ndarray  # 3x3 marginal of that pose (x, y, yaw)
    correction: Pose2  # map <- the session's odometry frame


@dataclass
class _Floating:
    """A session not yet tied to the map: its keyframes, odometry edges and closures."""

    session: int
    ids: list[int] = field(default_factory=list)
    poses: dict[int, Pose2] = field(default_factory=dict)
    stamps: dict[int, float] = field(default_factory=dict)
    travelled: dict[int, float] = field(default_factory=dict)
    odometry: list[Edge] = field(default_factory=list)
    loops: list[_Pending] = field(default_factory=list)


# A closure that the current estimate satisfies within this Mahalanobis distance squared
# (the chi-square median for 3 dof) barely moves the map: it may wait
# (loop_update_every_keyframes). At the 99 % bound (11.34) more waited (re-eliminated -17 %
# instead of -14 % on the simulated 4 h session) but sim seed 0's ATE rose 2.3 %.
_AGREES_CHI2 = 2.37


class PoseGraphBackend:
    """Incremental pose graph over keyframes (see the module docstring)."""

    def __init__(self, params: BackendParams = BackendParams()):
        self._p = params
        isam_params = gtsam.ISAM2Params()
        isam_params.setRelinearizeThreshold(self._p.relinearize_threshold)
        isam_params.relinearizeSkip = self._p.relinearize_skip  # no setter in gtsam 4.3.0
        self._isam = gtsam.ISAM2(isam_params)
        # iterate() relinearises whatever moved, whatever relinearize_skip says: it exists to
        # settle the map after a closure (the robust kernel's weights) or before a save.
        self._settle = gtsam.ISAM2UpdateParams()
        self._settle.force_relinearize = True
        self._graph = PoseGraph()
        self._travelled: dict[int, float] = {}
        self._last_id: int | None = None
        # The latest keyframe's optimised pose, fetched from iSAM2 only when asked for
        # (latest_correction, a new node after a closure): None = stale since the last update.
        self._latest_estimate: Pose2 | None = None
        # The guess the next keyframe chains from: its predecessor's initial pose, which
        # equals the estimate until a closure or relinearisation moves the chain (then the
        # estimate is fetched again).
        self._chain_pose: Pose2 | None = None
        self._chain_fresh = False  # _chain_pose is still valid (no loop factor since)
        # Settling iterations owed after an update that closed loops: made when the estimate
        # is next read (_pay_settling), unless later updates come first, which relinearise what
        # moved just as a settling iteration would (an offline run reads only at its end).
        self._unsettled = 0
        self._pairs: set[tuple[int, int]] = set()  # loop pairs added or pending, unordered
        # Each keyframe's partners in the loop factors of the graph (backend.loop_spacing_m).
        self._loop_partners: dict[int, list[int]] = {}
        self._pending: list[_Pending] = []
        # The odometry noise scale lambda (backend.odom_noise_scale): estimated from the
        # closures' innovations; applied by weighing every loop factor by 1/lambda (and its
        # kernel scale by sqrt(lambda)), which gives the same optimum as scaling every
        # odometry factor by lambda but touches only the few loop factors when it changes.
        self._odo = OdometryConsistency(
            params, params.odom_noise_scale_prior, params.odom_noise_scale == "adaptive"
        )
        self._lam = 1.0  # the lambda the loop factors in iSAM2 carry
        self._robust = self._make_kernel()
        self.counters: Counter[str] = Counter()
        self._est_id: int | None = None  # latest keyframe in the graph (held or in iSAM2)
        self._applied_id: int | None = None  # latest keyframe in iSAM2 (its estimate is cached)
        # What waits for the next update (backend.update_every_keyframes): one update for the
        # keyframes and closures of several keyframes re-eliminates what they touch once.
        self._held_graph = gtsam.NonlinearFactorGraph()
        self._held_values = gtsam.Values()
        self._held_keyframes = 0
        self._held_loops = 0
        # Closures that wait apart from the keyframes (backend.loop_update_every_keyframes),
        # and how many keyframes have come since the first of them.
        self._held_loop_graph = gtsam.NonlinearFactorGraph()
        self._loops_in_held_graph = 0
        self._loop_wait = 0
        self._moving_loop = False  # a loop factor since the last hold disagrees with the map
        self._session: int | None = None  # session of the latest keyframe
        self._new_session = False  # start_session() called: the next keyframe starts one
        self._session_of: dict[int, int] = {}
        self._anchored: set[int] = set()  # sessions tied to the map frame
        self._floating: _Floating | None = None
        self._batch: gtsam.NonlinearFactorGraph | None = None  # add_loop_closures collecting
        self._abandoned: dict[int, tuple[Pose2, float]] = {}  # never relocalised: odom pose
        self._priors: list[MapFactor] = []
        self.closures_in_graph: list[LoopClosure] = []  # what map_factors' loops came from
        self.relocalisations: list[Relocalisation] = []

    # ------------------------------------------------------------------ sessions
    def start_session(self) -> None:
        """The next keyframe starts a new session (also implied by a new `Keyframe.session`)."""
        self._new_session = True

    @property
    def session(self) -> int | None:
        return self._session

    def is_anchored(self, session: int) -> bool:
        return session in self._anchored

    @property
    def floating_session(self) -> int | None:
        """The current session while it has not relocalised, else None."""
        return None if self._floating is None else self._floating.session

    def session_of(self, kf_id: int) -> int | None:
        return self._session_of.get(kf_id)

    def _known(self, kf_id: int) -> bool:
        return kf_id in self._session_of

    # ------------------------------------------------------------------ keyframes
    def add_keyframe(self, kf: Keyframe) -> bool:
        """Add a keyframe; False (logged, counted) when it is skipped. Ids must increase."""
        pose = kf.pose
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.yaw)):
            self._skip("keyframes_skipped_non_finite", "keyframe %d: non-finite pose", kf.id)
            return False
        if self._last_id is not None and kf.id <= self._last_id:
            self._skip(
                "keyframes_skipped_out_of_order",
                "keyframe %d: not after the latest keyframe %d (repeat or out of order)",
                kf.id,
                self._last_id,
            )
            return False
        travelled = kf.travelled_distance_m
        new_session = self._last_id is not None and (
            self._new_session or kf.session != self._session
        )
        self._new_session = False
        if new_session or self._floating is not None:
            self._add_floating(kf, new_session)
            return True
        self._session = kf.session
        if self._last_id is None:
            cov = np.diag(
                np.square(
                    [
                        self._p.prior_sigma_xy_m,
                        self._p.prior_sigma_xy_m,
                        self._p.prior_sigma_yaw_rad,
                    ]
                )
            )
            factors = self._new_node(kf.id, kf.stamp, pose, travelled, prior_cov=cov)
        else:
            if kf.id != self._last_id + 1:
                self.counters["keyframe_id_gaps"] += 1
                log.warning(
                    "keyframes %d..%d missing; chaining %d to %d by odometry",
                    self._last_id + 1,
                    kf.id - 1,
                    self._last_id,
                    kf.id,
                )
            prev = self._last_id
            travelled, dist = self._odometry_distance(
                self._travelled[prev], self._graph.poses[prev], pose, travelled
            )
            turn = between(self._graph.poses[prev], pose).yaw
            factors = self._new_node(
                kf.id, kf.stamp, pose, travelled, odom_cov=self.odometry_covariance(dist, turn)
            )
        factors, added_loops, routed = self._take_ready_pending(factors)
        self._hold(factors[0], factors[1], keyframes=1, loops=added_loops)
        self.counters["keyframes_added"] += 1
        self._route_ready(routed)
        return True

    def _odometry_distance(
        self, prev_travelled: float, prev_pose: Pose2, pose: Pose2, travelled: float
    ) -> tuple[float, float]:
        """(travelled, distance since the previous keyframe), with a fallback for a broken
        odometer."""
        dist = travelled - prev_travelled
        if not (math.isfinite(dist) and dist >= 0.0):
            # A reset or broken odometer; the straight line is a lower bound on the path.
            self.counters["odom_distance_fallbacks"] += 1
            d = between(prev_pose, pose)
            dist = math.hypot(d.x, d.y)
            travelled = prev_travelled + dist
        return travelled, dist

    def _add_floating(self, kf: Keyframe, new_session: bool) -> None:
        """A keyframe of a session that has not relocalised (see the module docstring)."""
        if new_session:
            if self._floating is not None:
                self._abandon()
            fl = self._floating = _Floating(kf.session)
            self.counters["sessions_started"] += 1
            log.info("keyframe %d starts session %d: held until it relocalises", kf.id, kf.session)
            travelled = kf.travelled_distance_m
        else:
            # add_keyframe sends a continuing session here only while it floats
            assert self._floating is not None
            fl = self._floating
            prev = fl.ids[-1]
            travelled, dist = self._odometry_distance(
                fl.travelled[prev], fl.poses[prev], kf.pose, kf.travelled_distance_m
            )
            rel = between(fl.poses[prev], kf.pose)
            fl.odometry.append(Edge(prev, kf.id, rel, self.odometry_covariance(dist, rel.yaw)))
        fl.ids.append(kf.id)
        fl.poses[kf.id] = kf.pose
        fl.stamps[kf.id] = kf.stamp
        fl.travelled[kf.id] = travelled
        self._odo.add_keyframe(kf.id, kf.session, kf.pose, travelled)
        self._last_id = kf.id
        self._session = kf.session
        self._session_of[kf.id] = kf.session
        self.counters["keyframes_held"] += 1
        _, _, routed = self._take_ready_pending((gtsam.NonlinearFactorGraph(), gtsam.Values()))
        self._route_ready(routed)

    def _abandon(self) -> None:
        fl = self._floating
        assert fl is not None  # only a floating session is abandoned
        self._floating = None
        self.counters["sessions_never_relocalised"] += 1
        log.warning(
            "session %d ends without relocalising: its %d keyframes stay in their "
            "odometry frame, outside the graph",
            fl.session,
            len(fl.ids),
        )
        for i in fl.ids:
            self._abandoned[i] = (fl.poses[i], fl.stamps[i])

    def _relocalise(self, lc: LoopClosure, cov: np.ndarray) -> None:
        """`lc` ties the floating session to an anchored one: insert the session there."""
        fl = self._floating
        assert fl is not None  # _route relocalises only with a floating keyframe
        self._apply_held()  # the anchor's estimate must include everything before
        self._pay_settling()
        est = self._isam.calculateEstimate()
        z = lc.relative_pose
        if lc.from_id in fl.poses:  # the floating keyframe is `from`
            anchor, moving = lc.to_id, lc.from_id
            moved = compose(_pose(est.atPose2(anchor)), inverse(z))
        else:
            anchor, moving = lc.from_id, lc.to_id
            moved = compose(_pose(est.atPose2(anchor)), z)
        correction = compose(moved, inverse(fl.poses[moving]))  # map <- session odom
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        for i in fl.ids:
            values.insert(i, _gtsam_pose(compose(correction, fl.poses[i])))
            self._graph.poses[i] = fl.poses[i]
            self._graph.stamps[i] = fl.stamps[i]
            self._travelled[i] = fl.travelled[i]
        for e in fl.odometry:
            graph.add(
                gtsam.BetweenFactorPose2(
                    e.from_id,
                    e.to_id,
                    _gtsam_pose(e.relative),
                    gtsam.noiseModel.Gaussian.Covariance(e.covariance),
                )
            )
            self._graph.odometry.append(e)
        for item in fl.loops:
            self._add_loop_factor(graph, item.closure, item.covariance)
            self.counters["loops_added_from_held"] += 1
        self._add_loop_factor(graph, lc, cov)
        self._floating = None
        self._anchored.add(fl.session)
        last = fl.ids[-1]
        self._est_id = self._applied_id = last
        self._isam.update(graph, values)
        self.counters["isam_updates"] += 1
        self._latest_estimate = None
        self._chain_fresh = False
        self._extra_iterations()
        latest = self._latest()
        try:
            marginal = np.asarray(self._isam.marginalCovariance(last), dtype=float)
        except RuntimeError:  # pragma: no cover - a singular system; keep the closure's
            marginal = np.asarray(cov, dtype=float)
        first = fl.ids[0]
        r = Relocalisation(
            fl.session,
            lc,
            last,
            fl.stamps[last],
            fl.travelled[last] - fl.travelled[first],
            latest,
            marginal,
            compose(latest, inverse(fl.poses[last])),
        )
        self.relocalisations.append(r)
        self.counters["relocalisations"] += 1
        log.info(
            "session %d relocalised by closure %d->%d after %.1f m: keyframe %d at "
            "(%.2f, %.2f, %.1f deg) in the map frame",
            fl.session,
            lc.from_id,
            lc.to_id,
            r.travelled_m,
            last,
            r.pose.x,
            r.pose.y,
            math.degrees(r.pose.yaw),
        )

    def odometry_covariance(self, distance_m: float, turn_rad: float = 0.0) -> np.ndarray:
        """Diagonal covariance of one odometry factor spanning `distance_m` of travel and
        turning by `turn_rad`.

        Sigmas grow linearly with distance: heading and scale bias, the dominant drift of
        wheel and LiDAR odometry alike, produce errors proportional to the path length; the
        yaw sigma also grows with the turn (gyro scale error).
        """
        sxy, syaw = odometry_sigmas(self._p, distance_m, turn_rad)
        return np.diag([sxy * sxy, sxy * sxy, syaw * syaw])

    def _new_node(
        self,
        kid: int,
        stamp: float,
        pose: Pose2,
        travelled: float,
        *,
        prior_cov: np.ndarray | None = None,
        odom_cov: np.ndarray | None = None,
        rel: Pose2 | None = None,
    ) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        if prior_cov is not None:
            graph.add(
                gtsam.PriorFactorPose2(
                    kid, _gtsam_pose(pose), gtsam.noiseModel.Gaussian.Covariance(prior_cov)
                )
            )
            self._priors.append(MapFactor("prior", kid, kid, pose, np.asarray(prior_cov)))
            initial = pose
        else:
            prev = self._est_id
            # a chained node follows one already in iSAM2
            assert prev is not None and odom_cov is not None
            if rel is None:
                rel = between(self._graph.poses[prev], pose)
            graph.add(
                gtsam.BetweenFactorPose2(
                    prev, kid, _gtsam_pose(rel), gtsam.noiseModel.Gaussian.Covariance(odom_cov)
                )
            )
            self._graph.odometry.append(Edge(prev, kid, rel, odom_cov))
            # Start from the corrected chain, not raw odometry: after a loop closure the raw
            # pose can be metres off and would force needless relinearisation. Between
            # closures the chained guess is the estimate (an odometry factor alone does not
            # move the newest pose), so iSAM2 is asked only after a closure.
            if not self._chain_fresh or self._chain_pose is None:
                self._apply_held()  # the estimate is read from iSAM2: nothing may wait
                self._chain_pose = self._latest()
            initial = compose(self._chain_pose, rel)
        values.insert(kid, _gtsam_pose(initial))
        self._chain_pose = initial
        self._chain_fresh = True
        self._graph.poses[kid] = pose
        self._graph.stamps[kid] = stamp
        self._travelled[kid] = travelled
        self._last_id = kid
        self._est_id = kid
        session = 0 if self._session is None else self._session
        self._odo.add_keyframe(kid, session, pose, travelled)
        self._session_of[kid] = session
        self._anchored.add(session)
        return graph, values

    # ------------------------------------------------------------------ loop closures
    def add_loop_closures(self, closures: Sequence[LoopClosure]) -> list[str]:
        """Several closures that arrive together (what one keyframe's detection published)
        in one iSAM2 update, plus backend.loop_extra_iterations: the same statuses and the
        same graph as `add_loop_closure` one by one, at the cost of one closure. A closure
        that relocalises a session first applies the ones before it."""
        if len(closures) <= 1:
            return [self.add_loop_closure(lc) for lc in closures]
        self._batch = gtsam.NonlinearFactorGraph()
        try:
            statuses = [self.add_loop_closure(lc) for lc in closures]
        finally:
            self._flush_batch()
        return statuses

    def _flush_batch(self) -> None:
        batch, self._batch = self._batch, None
        if batch is not None and batch.size():
            self.counters["loop_batches"] += 1
            self._hold(batch, gtsam.Values(), loops=batch.size())
            self.counters["loops_batched"] += batch.size()

    def add_loop_closure(self, lc: LoopClosure) -> str:
        """Add (or hold, or reject) a loop closure; returns its status, also counted."""
        status = self._add_loop_closure(lc)
        self.counters[f"loops_{status}"] += 1
        if status.startswith("rejected"):
            log.warning("loop closure %d->%d %s", lc.from_id, lc.to_id, status)
        return status

    def _add_loop_closure(self, lc: LoopClosure) -> str:
        if not all(math.isfinite(v) for v in (lc.dx, lc.dy, lc.dyaw)):
            return REJECTED_NON_FINITE
        if lc.from_id == lc.to_id:
            return REJECTED_SELF_LOOP
        try:
            cov = validated_covariance(
                tangent_covariance(np.asarray(lc.covariance, dtype=float), lc.dyaw)
                if np.shape(lc.covariance) == (3, 3)
                else lc.covariance,
                (
                    self._p.loop_sigma_xy_min_m,
                    self._p.loop_sigma_xy_min_m,
                    self._p.loop_sigma_yaw_min_rad,
                ),
            )
        except CovarianceError as exc:
            log.warning("loop closure %d->%d: %s", lc.from_id, lc.to_id, exc)
            return REJECTED_BAD_COVARIANCE
        pair = (min(lc.from_id, lc.to_id), max(lc.from_id, lc.to_id))
        if pair in self._pairs:
            return DUPLICATE
        if self._known(lc.from_id) and self._known(lc.to_id):
            status = self._route(lc, cov)
            if not status.startswith("rejected"):
                self._pairs.add(pair)
            return status
        last = -math.inf if self._last_id is None else self._last_id
        if any(not self._known(i) and i <= last for i in (lc.from_id, lc.to_id)):
            return REJECTED_UNKNOWN_KEYFRAME  # in a gap or skipped: it will never arrive
        if len(self._pending) >= self._p.max_pending_closures:
            return REJECTED_QUEUE_FULL
        self._pending.append(_Pending(lc, cov))
        self._pairs.add(pair)
        return PENDING

    def _route(self, lc: LoopClosure, cov: np.ndarray) -> str:
        """A closure between two known keyframes: into the graph, held with its floating
        session, relocalising that session, or rejected."""
        ids = (lc.from_id, lc.to_id)
        if any(i in self._abandoned for i in ids):
            return REJECTED_UNANCHORED
        fl = self._floating
        floating = [fl is not None and i in fl.poses for i in ids]
        if all(floating):
            assert fl is not None
            fl.loops.append(_Pending(lc, cov))
            return HELD
        if any(floating):
            pending = self._batch is not None
            self._flush_batch()  # relocalising reads the anchor's estimate: apply what came first
            self._relocalise(lc, cov)
            if pending:
                self._batch = gtsam.NonlinearFactorGraph()
            return RELOCALISED
        agrees = self._agrees_with_estimate(lc, cov) if self._checks_agreement() else None
        if agrees and self._next_to_a_loop(lc.from_id, lc.to_id):
            self._observe_innovation(lc)  # the odometry's noise scale still learns from it
            return THINNED
        if self._batch is not None:  # add_loop_closures: one update for all of them
            self._add_loop_factor(self._batch, lc, cov, agrees)
            return ADDED
        graph = gtsam.NonlinearFactorGraph()
        self._add_loop_factor(graph, lc, cov, agrees)
        self._hold(graph, gtsam.Values(), loops=1)
        return ADDED

    @property
    def _loop_wait_keyframes(self) -> int:
        """How long closures the estimate already satisfies may wait (keyframes; 0: never).
        With update_every_keyframes 1 every closure goes at once, as that setting says."""
        return self._p.loop_update_every_keyframes if self._p.update_every_keyframes > 1 else 0

    def _checks_agreement(self) -> bool:
        return bool(self._loop_wait_keyframes or self._p.loop_spacing_m > 0.0)

    def _next_to_a_loop(self, a: int, b: int) -> bool:
        """A loop factor in the graph already ties a keyframe within backend.loop_spacing_m
        travelled of the newer of `a` and `b` (its own session): this stretch of the pass is
        in the map already."""
        spacing = self._p.loop_spacing_m
        if spacing <= 0.0:
            return False
        return any(self._loop_partners.get(k) for k in self._near(max(a, b), spacing))

    def _near(self, kf_id: int, spacing: float) -> list[int]:
        """Keyframes of kf_id's session in the graph within `spacing` travelled of it, by the
        ids around it (a session's ids are consecutive, up to gaps)."""
        travelled, session = self._travelled, self._session_of
        if kf_id not in travelled:
            return []
        t0, s0 = travelled[kf_id], session[kf_id]
        out = [kf_id]
        for step in (-1, 1):
            k = kf_id + step
            while k in travelled and session[k] == s0 and abs(travelled[k] - t0) <= spacing:
                out.append(k)
                k += step
        return out

    def _route_ready(self, items: list[_Pending]) -> None:
        for item in items:
            status = self._route(item.closure, item.covariance)
            self.counters[f"loops_{status}_from_pending"] += 1
            if status.startswith("rejected"):
                c = item.closure
                self._pairs.discard((min(c.from_id, c.to_id), max(c.from_id, c.to_id)))

    def _add_loop_factor(
        self,
        graph: gtsam.NonlinearFactorGraph,
        lc: LoopClosure,
        cov: np.ndarray,
        agrees: bool | None = None,
    ) -> None:
        """`agrees`: _agrees_with_estimate's answer when the caller has it already."""
        rel = lc.relative_pose
        graph.add(
            gtsam.BetweenFactorPose2(lc.from_id, lc.to_id, _gtsam_pose(rel), self._loop_noise(cov))
        )
        if self._loop_wait_keyframes:
            if agrees is None:
                agrees = self._agrees_with_estimate(lc, cov)
            if not agrees:
                self._moving_loop = True
        self._loop_partners.setdefault(lc.from_id, []).append(lc.to_id)
        self._loop_partners.setdefault(lc.to_id, []).append(lc.from_id)
        # The chain stays fresh until the closure reaches iSAM2 (iterate() then marks it).
        self._graph.loops.append(Edge(lc.from_id, lc.to_id, rel, cov))
        self.closures_in_graph.append(lc)
        self._observe_innovation(lc)

    def _estimate_now(self, kf_id: int) -> Pose2 | None:
        """The keyframe's pose as the graph has it now: iSAM2's estimate, or the initial
        guess of a keyframe that waits for the next update."""
        if self._held_values.exists(kf_id):
            return _pose(self._held_values.atPose2(kf_id))
        if self._applied_id is None or not self._isam.valueExists(kf_id):
            return None
        return _pose(self._isam.calculateEstimatePose2(kf_id))

    def _agrees_with_estimate(self, lc: LoopClosure, cov: np.ndarray) -> bool:
        """The closure holds within its own covariance (_AGREES_CHI2, 3 dof) on the
        current estimate: the map already satisfies it as well as the closure can tell, so it
        can wait (loop_update_every_keyframes). Its factor is weighed by 1 / lambda against
        the odometry (_loop_noise), but that says how the graph trusts it, not how far the
        closure can be from the truth."""
        a, b = self._estimate_now(lc.from_id), self._estimate_now(lc.to_id)
        if a is None or b is None:
            return False
        e = between(lc.relative_pose, between(a, b))
        v = np.array([e.x, e.y, wrap_angle(e.yaw)])
        try:
            d2 = float(v @ np.linalg.solve(np.asarray(cov, dtype=float), v))
        except np.linalg.LinAlgError:
            return False
        return d2 <= _AGREES_CHI2

    def _observe_innovation(self, lc: LoopClosure) -> None:
        poses = self._graph.poses
        if lc.from_id in poses and lc.to_id in poses:
            inn = self._odo.innovation(lc, poses[lc.from_id], poses[lc.to_id])
            if inn is not None:  # within one session
                self._odo.accept(inn)

    def _loop_noise(self, cov: np.ndarray) -> gtsam.noiseModel.Base:
        lam = self._lam
        gauss = gtsam.noiseModel.Gaussian.Covariance(np.asarray(cov, dtype=float) / lam)
        kernel = self._make_kernel(math.sqrt(lam))
        return gauss if kernel is None else gtsam.noiseModel.Robust.Create(kernel, gauss)

    @property
    def odometry_noise_scale(self) -> float:
        """lambda: the factor on the odometry model's covariance the graph uses now."""
        return self._lam

    def _reweigh_loops(self) -> None:
        """When the run's lambda has moved by more than 25 % from the one the loop factors
        carry, swap every loop factor for one weighed with the new lambda (one update)."""
        lam = self._odo.scale
        if abs(math.log(lam / self._lam)) <= math.log(1.25) or self._est_id is None:
            return
        self._lam = lam
        loops = {(e.from_id, e.to_id) for e in self._graph.loops}
        factors = self._isam.getFactorsUnsafe()
        remove = []
        for i in range(factors.size()):
            if not factors.exists(i):
                continue
            f = factors.at(i)
            keys = tuple(f.keys())
            if len(keys) == 2 and keys in loops and isinstance(f, gtsam.BetweenFactorPose2):
                remove.append(i)
        graph = gtsam.NonlinearFactorGraph()
        for e in self._graph.loops:
            graph.add(
                gtsam.BetweenFactorPose2(
                    e.from_id, e.to_id, _gtsam_pose(e.relative), self._loop_noise(e.covariance)
                )
            )
        self._isam.update(graph, gtsam.Values(), remove)
        self.counters["isam_updates"] += 1
        self.counters["loops_reweighed"] += 1
        self._latest_estimate = None
        self._chain_fresh = False
        log.info("odometry noise scale now %.3g: %d loop factors reweighed", lam, len(remove))

    def _take_ready_pending(
        self, factors: tuple[gtsam.NonlinearFactorGraph, gtsam.Values]
    ) -> tuple[tuple[gtsam.NonlinearFactorGraph, gtsam.Values], int, list[_Pending]]:
        """Move pending closures whose keyframes now all exist into this update's factors."""
        graph, values = factors
        keep: list[_Pending] = []
        routed: list[_Pending] = []  # ready, but touching a floating or abandoned session
        added = 0
        known = self._graph.poses
        last = self._last_id
        assert last is not None  # called after a keyframe was added
        for item in self._pending:
            ids = (item.closure.from_id, item.closure.to_id)
            if all(i in known for i in ids):
                self._add_loop_factor(graph, item.closure, item.covariance)
                self.counters["loops_added_from_pending"] += 1
                added += 1
            elif all(self._known(i) for i in ids):
                routed.append(item)
            elif any(not self._known(i) and i <= last for i in ids):
                self.counters["loops_pending_dropped_unknown_keyframe"] += 1
                log.warning("pending loop closure %d->%d dropped: keyframe never arrived", *ids)
                self._pairs.discard((min(ids), max(ids)))
            else:
                keep.append(item)
        self._pending = keep
        return (graph, values), added, routed

    def _make_kernel(self, factor: float = 1.0) -> gtsam.noiseModel.mEstimator.Base | None:
        kind, k = self._p.robust_kernel, self._p.robust_kernel_scale * factor
        if kind == "cauchy":
            return gtsam.noiseModel.mEstimator.Cauchy.Create(k)
        if kind == "huber":
            return gtsam.noiseModel.mEstimator.Huber.Create(k)
        return None

    # ------------------------------------------------------------------ optimisation
    def _hold(
        self,
        graph: gtsam.NonlinearFactorGraph,
        values: gtsam.Values,
        *,
        keyframes: int = 0,
        loops: int = 0,
    ) -> None:
        """Keep new factors for the next update, which comes once `update_every_keyframes`
        keyframes wait, or N - 1 with a closure among them (N = 1: every keyframe and every
        closure at once). With `loop_update_every_keyframes` L > 0, closures that the current
        estimate already satisfies (_agrees_with_estimate) wait on their own until L keyframes
        have come since the first of them (their update takes what waits with them), and the
        keyframes in between go to iSAM2 every N as odometry."""
        n = self._p.update_every_keyframes
        every_loops = self._loop_wait_keyframes
        agreeing, self._moving_loop = not self._moving_loop, False
        if every_loops and loops and not keyframes and not values.size() and agreeing:
            if not self._held_loop_graph.size():
                self._loop_wait = 0
            self._held_loop_graph.push_back(graph)
            self._held_loops += loops
            return
        self._held_graph.push_back(graph)
        self._held_values.insert(values)
        self._held_keyframes += keyframes
        self._held_loops += loops
        if not every_loops:
            if self._held_keyframes >= n or (self._held_loops and self._held_keyframes >= n - 1):
                self._apply_held()
            return
        self._loops_in_held_graph += loops
        if self._held_loop_graph.size():
            self._loop_wait += keyframes
            if self._loop_wait >= every_loops:
                self._apply_held()
                return
        if self._loops_in_held_graph and self._held_keyframes >= n - 1:  # closures that move it
            self._apply_held()
            return
        if self._held_keyframes >= n:
            graph, values = self._held_graph, self._held_values
            self._held_graph, self._held_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
            self._held_keyframes = 0
            self._update(graph, values)

    def _apply_held(self) -> None:
        """One iSAM2 update with every held factor; the settling iterations if it closes loops."""
        if self._held_loop_graph.size():
            self._held_graph.push_back(self._held_loop_graph)
            self._held_loop_graph = gtsam.NonlinearFactorGraph()
        if not self._held_graph.size() and not self._held_values.size():
            return
        graph, values, loops = self._held_graph, self._held_values, self._held_loops
        self._held_graph, self._held_values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        self._held_keyframes = self._held_loops = self._loops_in_held_graph = 0
        self._loop_wait = 0
        self._update(graph, values)
        if loops:
            self._reweigh_loops()
            self._unsettled = self._p.loop_extra_iterations
            self._chain_fresh = False  # the closures moved the chain

    @property
    def held_closures(self) -> int:
        """Closures in the graph that wait for the next iSAM2 update."""
        return self._held_loops

    def flush(self) -> None:
        """Hand iSAM2 every keyframe and closure that waits for the next update (see
        backend.update_every_keyframes); the optimised poses read below include them anyway,
        but `latest_correction` reads iSAM2 as it is."""
        self._apply_held()

    def _update(
        self, graph: gtsam.NonlinearFactorGraph, values: gtsam.Values, settle: bool = False
    ) -> None:
        assert self._est_id is not None  # the graph has a keyframe
        # An update owed a settling iteration is one: it relinearises what moved, whatever
        # relinearize_skip says (the robust kernel's weights move with the linearisation).
        if settle or self._unsettled:
            res = self._isam.update(graph, values, self._settle)
        else:
            res = self._isam.update(graph, values)
        self.counters["isam_updates"] += 1
        # the work of an update, whatever the machine's load: what the benches compare
        self.counters["isam_variables_reeliminated"] += res.getVariablesReeliminated()
        self.counters["isam_variables_relinearized"] += res.getVariablesRelinearized()
        self._applied_id = self._est_id  # nothing held: the caller passes what waits
        self._latest_estimate = None  # fetched lazily (latest_estimate): most updates never ask
        self._unsettled = max(0, self._unsettled - 1)  # an update settles as an iteration does

    def _latest(self) -> Pose2:
        """The optimised pose of the latest keyframe in iSAM2 (one back-substitution when
        stale)."""
        assert self._applied_id is not None  # iSAM2 has a keyframe
        if self._latest_estimate is None:
            self._latest_estimate = _pose(self._isam.calculateEstimatePose2(self._applied_id))
            self.counters["estimates_fetched"] += 1
        return self._latest_estimate

    def _extra_iterations(self) -> None:
        self._reweigh_loops()
        self.iterate(self._p.loop_extra_iterations)

    def _pay_settling(self) -> None:
        """The settling iterations still owed, before the estimate is read."""
        if self._unsettled:
            self.iterate(self._unsettled)

    def iterate(self, n: int = 1) -> None:
        """n more iSAM2 updates without new factors, e.g. to settle the map before saving it."""
        if self._est_id is None:
            return
        self._apply_held()
        for _ in range(n):
            self._update(gtsam.NonlinearFactorGraph(), gtsam.Values(), settle=True)
        self._chain_fresh = False  # relinearisation may have moved the chain

    # ------------------------------------------------------------------ outputs
    @property
    def num_keyframes(self) -> int:
        """Keyframes in the graph (a floating session's keyframes are not, yet)."""
        return len(self._graph.poses)

    @property
    def latest_id(self) -> int | None:
        return self._last_id

    @property
    def pending_closures(self) -> int:
        return len(self._pending)

    def optimized_poses(self) -> dict[int, Pose2]:
        """Optimised pose of every keyframe, by id (ascending); keyframes of sessions that
        have not relocalised keep their odometry pose."""
        out: dict[int, Pose2] = {}
        if self._est_id is not None:
            self._apply_held()
            self._pay_settling()
            est = self._isam.calculateEstimate()
            out = {i: _pose(est.atPose2(i)) for i in self._graph.ids}
        if self._abandoned or self._floating is not None:
            out.update({i: p for i, (p, _) in self._abandoned.items()})
            if self._floating is not None:
                out.update(self._floating.poses)
            out = dict(sorted(out.items()))
        return out

    def _stamp(self, kf_id: int) -> float:
        if kf_id in self._graph.stamps:
            return self._graph.stamps[kf_id]
        if kf_id in self._abandoned:
            return self._abandoned[kf_id][1]
        assert self._floating is not None  # a known keyframe is anchored, abandoned or floating
        return self._floating.stamps[kf_id]

    def optimized_array(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids (N,), poses (N, 3) as x, y, yaw), ordered by id."""
        poses = self.optimized_poses()
        ids = np.fromiter(poses, dtype=np.int64, count=len(poses))
        arr = np.array([p.as_array() for p in poses.values()]).reshape(-1, 3)
        return ids, arr

    def optimized_trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """(stamps (N,), poses (N, 3)) ordered by id, ready for `tum.write_tum`."""
        ids, arr = self.optimized_array()
        stamps = np.array([self._stamp(int(i)) for i in ids], dtype=float)
        return stamps, arr

    def latest_correction(self) -> Pose2:
        """map->odom: optimised(latest) ∘ odom(latest)^-1 for the latest keyframe in iSAM2
        (keyframes and closures that wait for the next update, backend.update_every_keyframes,
        are not in it yet: `flush` first to include them); identity before any keyframe and
        while the current session has not relocalised (where it is in the map is unknown)."""
        if self._applied_id is None or self._floating is not None:
            return Pose2(0.0, 0.0, 0.0)
        self._pay_settling()
        return compose(self._latest(), inverse(self._graph.poses[self._applied_id]))

    def corrected_pose(self, odom_pose: Pose2) -> Pose2:
        """An odometry pose (newer than the latest keyframe) in the map frame."""
        return compose(self.latest_correction(), odom_pose)

    # ------------------------------------------------------------------ graph access
    def pose_graph(self) -> PoseGraph:
        """The graph as built (odometry poses, odometry and loop edges), for writing as g2o.
        Odometry edges carry the noise the graph weighs them with: the model times lambda."""
        self._apply_held()  # lambda moves when held closures reach iSAM2
        g = self._graph
        return PoseGraph(dict(g.poses), dict(g.stamps), self._scaled_odometry(), list(g.loops))

    def _scaled_odometry(self) -> list[Edge]:
        lam = self._lam
        if lam == 1.0:
            return list(self._graph.odometry)
        return [
            Edge(e.from_id, e.to_id, e.relative, e.covariance * lam) for e in self._graph.odometry
        ]

    def factor_graph(self) -> gtsam.NonlinearFactorGraph:
        """All factors given to iSAM2 so far (a copy of its nonlinear graph)."""
        self._apply_held()
        out = gtsam.NonlinearFactorGraph()
        factors = self._isam.getFactorsUnsafe()
        for i in range(factors.size()):
            if factors.exists(i):
                out.add(factors.at(i))
        return out

    def initial_values(self) -> gtsam.Values:
        """Raw odometry poses of all keyframes, the usual starting point of a batch solve."""
        values = gtsam.Values()
        for i, p in self._graph.poses.items():
            values.insert(i, _gtsam_pose(p))
        return values

    def robust_text(self) -> str:
        """The loop factors' kernel as a map stores it ('cauchy:3', '' = none)."""
        kind = self._p.robust_kernel
        return "" if kind not in ("cauchy", "huber") else f"{kind}:{self._p.robust_kernel_scale!r}"

    def map_factors(self) -> list[MapFactor]:
        """Every factor in the graph (priors, odometry, loops) with its noise (odometry: the
        model times lambda, as in `pose_graph`)."""
        self._apply_held()
        robust = self.robust_text()
        out = list(self._priors)
        out += [
            MapFactor("odometry", e.from_id, e.to_id, e.relative, e.covariance)
            for e in self._scaled_odometry()
        ]
        out += [
            MapFactor("loop", e.from_id, e.to_id, e.relative, e.covariance, robust)
            for e in self._graph.loops
        ]
        return out

    def anchored_ids(self) -> list[int]:
        """Keyframes in the graph (in the map frame), ascending."""
        return self._graph.ids

    @classmethod
    def from_map(cls, params: BackendParams, wmap: WifiMap) -> PoseGraphBackend:
        """The graph of a saved map, started at its optimised poses; every keyframe given
        afterwards starts a new session (its own odometry frame)."""
        backend = cls(params)
        # The map's odometry factors carry the scale it was built with; the sessions on top of
        # it keep the model as configured (lambda = 1), so the two stay comparable.
        backend._odo = OdometryConsistency(params, adaptive=False)
        graph = gtsam.NonlinearFactorGraph()
        values = gtsam.Values()
        g = backend._graph
        for n, kf in enumerate(wmap.keyframes):
            values.insert(kf.id, gtsam.Pose2(*wmap.poses[n].tolist()))
            g.poses[kf.id] = kf.pose
            g.stamps[kf.id] = kf.stamp
            backend._travelled[kf.id] = kf.travelled_distance_m
            backend._session_of[kf.id] = kf.session
            backend._anchored.add(kf.session)
        for f in wmap.factors:
            gauss = gtsam.noiseModel.Gaussian.Covariance(np.asarray(f.covariance, dtype=float))
            if f.kind == "prior":
                graph.add(gtsam.PriorFactorPose2(f.from_id, _gtsam_pose(f.measurement), gauss))
                backend._priors.append(f)
                continue
            noise: gtsam.noiseModel.Base = gauss
            if f.robust:
                kind, _, scale = f.robust.partition(":")
                kernel = {
                    "cauchy": gtsam.noiseModel.mEstimator.Cauchy.Create,
                    "huber": gtsam.noiseModel.mEstimator.Huber.Create,
                }.get(kind)
                if kernel is None:
                    raise ValueError(f"unknown robust kernel {f.robust!r}")
                noise = gtsam.noiseModel.Robust.Create(kernel(float(scale)), gauss)
            graph.add(
                gtsam.BetweenFactorPose2(f.from_id, f.to_id, _gtsam_pose(f.measurement), noise)
            )
            edge = Edge(f.from_id, f.to_id, f.measurement, np.asarray(f.covariance))
            if f.kind == "odometry":
                g.odometry.append(edge)
            else:
                g.loops.append(edge)
                backend._pairs.add((min(f.from_id, f.to_id), max(f.from_id, f.to_id)))
        backend.closures_in_graph = list(wmap.closures)
        last = wmap.keyframes[-1]
        backend._last_id = backend._est_id = last.id
        backend._session = last.session
        backend._new_session = True
        backend._update(graph, values)
        backend.iterate(2)
        backend.counters["map_keyframes_loaded"] = len(wmap)
        return backend

    @classmethod
    def from_pose_graph(cls, params: BackendParams, graph: PoseGraph) -> PoseGraphBackend:
        """Rebuild a backend from a stored graph (e.g. read from g2o), keeping its covariances.

        Loop edges get the robust kernel of `params`; g2o files do not store one. The odometry
        noise scale stays 1: the edges carry their own covariances, not the noise model's.
        """
        backend = cls(params)
        backend._odo = OdometryConsistency(params, adaptive=False)
        ids = graph.ids
        if not ids:
            return backend
        odom = {(e.from_id, e.to_id): e for e in graph.odometry}
        prior = np.diag(
            np.square(
                [
                    backend._p.prior_sigma_xy_m,
                    backend._p.prior_sigma_xy_m,
                    backend._p.prior_sigma_yaw_rad,
                ]
            )
        )
        first = ids[0]
        fg, vals = backend._new_node(
            first, graph.stamps.get(first, 0.0), graph.poses[first], 0.0, prior_cov=prior
        )
        backend._update(fg, vals)
        for prev, kid in zip(ids, ids[1:]):
            edge = odom.get((prev, kid))
            if edge is None:
                raise ValueError(f"pose graph has no odometry edge {prev}->{kid}")
            # The edge's own measurement, even where a foreign file's vertices disagree with it.
            fg, vals = backend._new_node(
                kid,
                graph.stamps.get(kid, 0.0),
                graph.poses[kid],
                0.0,
                odom_cov=edge.covariance,
                rel=edge.relative,
            )
            backend._update(fg, vals)
            backend.counters["keyframes_added"] += 1
        backend.counters["keyframes_added"] += 1
        for e in graph.loops:
            lc = LoopClosure(
                e.from_id,
                e.to_id,
                graph.stamps.get(e.from_id, 0.0),
                graph.stamps.get(e.to_id, 0.0),
                e.relative.x,
                e.relative.y,
                e.relative.yaw,
            )
            pair = (min(e.from_id, e.to_id), max(e.from_id, e.to_id))
            if e.from_id not in backend._graph.poses or e.to_id not in backend._graph.poses:
                raise ValueError(f"loop edge {e.from_id}->{e.to_id} names an unknown vertex")
            fg = gtsam.NonlinearFactorGraph()
            backend._add_loop_factor(fg, lc, e.covariance)  # already tangent-space, floored
            backend._pairs.add(pair)
            backend._update(fg, gtsam.Values())
            backend._extra_iterations()
            backend.counters["loops_added"] += 1
        return backend

    def _skip(self, counter: str, msg: str, *args: object) -> None:
        self.counters[counter] += 1
        log.warning(msg, *args)
