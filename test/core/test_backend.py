"""PoseGraphBackend: drift correction, robust kernel, iSAM2 vs batch, closure bookkeeping."""

from __future__ import annotations

import math

import gtsam
import numpy as np
import pytest
from backend_testutil import ate_rmse, drifting_odometry, keyframes, square_truth, true_closure

from wifi_loop_closure.core.backend import (
    CovarianceError,
    PoseGraphBackend,
    tangent_covariance,
    validated_covariance,
)
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.planar import between, compose
from wifi_loop_closure.core.types import LoopClosure, Pose2

TRUTH = square_truth()  # two laps of a 40 m square, a keyframe per metre: ids 0..320
CLOSURES = ((0, 160), (50, 210), (100, 260), (160, 320))
FALSE = (20, 300)  # claims kf 300 sits on kf 20; they are 20 m apart
# The drift fixture turns 0.004 rad per metre (four times the default odometry model) and
# over-counts distance by 3% (the default: 2%): the
# backend is told so, as a user would set it for such odometry (an honest noise model).
# Its closures are exact, so the backend may trust their yaw (the default floor is for WiFi).
HONEST = {
    "backend.odom_sigma_yaw_per_m": 0.004,
    "backend.odom_sigma_xy_per_m": 0.03,
    "backend.loop_sigma_yaw_min_rad": 0.02,
}


def run(cfg: Config, odom, trav, closures=CLOSURES, false=None) -> PoseGraphBackend:
    """Feed keyframes in order; each closure arrives with its later keyframe, as live."""
    backend = PoseGraphBackend(cfg.section("backend"))
    for kf in keyframes(odom, trav):
        assert backend.add_keyframe(kf)
        for i, j in closures:
            if kf.id == j:
                assert backend.add_loop_closure(true_closure(TRUTH, i, j)) == "added"
        if false and kf.id == false[1]:
            cov = true_closure(TRUTH, *false).covariance
            lc = LoopClosure(false[0], false[1], 0.0, 0.0, 0.0, 0.0, 0.0, covariance=cov)
            assert backend.add_loop_closure(lc) == "added"
    return backend


def ate(backend: PoseGraphBackend) -> float:
    return ate_rmse(TRUTH, backend.optimized_array()[1])


@pytest.fixture(scope="module")
def drift():
    return drifting_odometry(TRUTH, yaw_bias_per_m=0.004, scale=1.03)


def test_true_closures_correct_drift(drift):
    odom, trav = drift
    before = ate_rmse(TRUTH, odom)
    after = ate(run(Config(HONEST), odom, trav))
    assert before > 10.0  # the simulation really drifts
    assert after * 5 <= before, (before, after)  # measured: 16.1 m -> 1.03 m


def test_robust_kernel_downweights_false_closure(drift):
    odom, trav = drift
    clean = ate(run(Config(HONEST), odom, trav))
    plain = ate(run(Config({**HONEST, "backend.robust_kernel": "none"}), odom, trav, false=FALSE))
    robust = ate(run(Config(HONEST), odom, trav, false=FALSE))
    assert robust * 3 < plain, (robust, plain)  # measured: 0.98 m vs 9.3 m
    assert robust < 1.5 * clean, (robust, clean)


def test_too_tight_kernel_loses_true_closures_a_wider_one_does_not():
    # 30 m of drift: true closures start ~60 sigma off. Cauchy k=1 all but ignores them; so
    # does the default k=3 with honest (tight) odometry (a known limit, see the parameter's
    # description: on the real data k=10 let false closures bend the map), k=10 takes them.
    # The kernel alone: the odometry noise scale is held at 1.
    odom, trav = drifting_odometry(TRUTH, yaw_bias_per_m=0.01, scale=1.03)
    before = ate_rmse(TRUTH, odom)
    honest = {
        "backend.odom_sigma_yaw_per_m": 0.01,
        "backend.odom_sigma_xy_per_m": 0.03,
        "backend.loop_sigma_yaw_min_rad": 0.02,
        "backend.odom_noise_scale": "fixed",
    }
    tight = ate(run(Config({**honest, "backend.robust_kernel_scale": 1.0}), odom, trav))
    wide = ate(run(Config({**honest, "backend.robust_kernel_scale": 10.0}), odom, trav))
    assert tight > 0.5 * before, (tight, before)
    assert wide * 5 < before, (wide, before)


def test_adaptive_odometry_scale_takes_closures_a_tight_kernel_would_lose():
    # The same 30 m of drift and k = 1: the closures' innovations show the odometry drifted
    # far more than its model says, so lambda grows and the closures are no longer outliers.
    odom, trav = drifting_odometry(TRUTH, yaw_bias_per_m=0.004, scale=1.03)
    before = ate_rmse(TRUTH, odom)
    model = {
        "backend.odom_sigma_yaw_per_m": 0.0005,  # eight times too confident
        "backend.odom_sigma_xy_per_m": 0.03,
        "backend.loop_sigma_yaw_min_rad": 0.02,
        "backend.robust_kernel_scale": 1.0,
    }
    fixed = run(Config({**model, "backend.odom_noise_scale": "fixed"}), odom, trav)
    adaptive = run(Config(model), odom, trav)
    assert fixed.odometry_noise_scale == 1.0
    assert adaptive.odometry_noise_scale > 4.0, adaptive.odometry_noise_scale
    assert ate(fixed) > 0.5 * before, (ate(fixed), before)
    assert ate(adaptive) * 4 < before, (ate(adaptive), before)  # measured: 16.1 -> 3.3 m
    assert ate(adaptive) * 3 < ate(fixed), (ate(adaptive), ate(fixed))


def test_odometry_scale_is_the_same_map_as_scaled_odometry_factors(drift):
    # lambda is applied to the loop factors (covariance / lambda, kernel scale * sqrt(lambda)),
    # which must give the optimum of the odometry factors scaled by lambda, with the Cauchy
    # kernel and with no loop factor left twice in the graph after a reweigh.
    odom, trav = drift
    exact = {**HONEST, "backend.relinearize_threshold": 1e-6, "backend.loop_extra_iterations": 4}
    adaptive = run(Config(exact), odom, trav, false=FALSE)
    adaptive.iterate(20)
    lam = adaptive.odometry_noise_scale
    assert lam > 2.0 and adaptive.counters["loops_reweighed"] >= 1, lam
    n_factors = 1 + len(adaptive.pose_graph().odometry) + len(adaptive.pose_graph().loops)
    assert adaptive.factor_graph().size() == n_factors
    s = math.sqrt(lam)
    scaled = {
        k: Config()[k] * s if k not in HONEST else HONEST[k] * s
        for k in (
            "backend.prior_sigma_xy_m",
            "backend.prior_sigma_yaw_rad",
            "backend.odom_sigma_xy_min_m",
            "backend.odom_sigma_xy_per_m",
            "backend.odom_sigma_yaw_min_rad",
            "backend.odom_sigma_yaw_per_m",
            "backend.odom_sigma_yaw_per_rad",
        )
    }
    fixed = run(
        Config({**exact, **scaled, "backend.odom_noise_scale": "fixed"}), odom, trav, false=FALSE
    )
    fixed.iterate(20)
    a, b = adaptive.optimized_array()[1], fixed.optimized_array()[1]
    assert np.max(np.abs(a - b)) < 1e-6
    # and the graph written out (odometry edges at lambda x the model) is that same graph
    assert np.allclose(
        adaptive.pose_graph().odometry[3].covariance, fixed.pose_graph().odometry[3].covariance
    )


def test_isam2_matches_batch_levenberg_marquardt(drift):
    # The default relinearisation threshold (0.1) leaves ~1e-2 m; 1e-6, with the robust
    # reweighting given a few more updates after each closure, makes iSAM2 exact.
    odom, trav = drift
    backend = run(
        Config(
            {**HONEST, "backend.relinearize_threshold": 1e-6, "backend.loop_extra_iterations": 4}
        ),
        odom,
        trav,
        false=FALSE,
    )
    backend.iterate(30)  # with tight odometry the robust reweighting settles slowly (~1e-4 after 8)
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-14)
    params.setAbsoluteErrorTol(1e-14)
    params.setMaxIterations(200)
    batch = gtsam.LevenbergMarquardtOptimizer(
        backend.factor_graph(), backend.initial_values(), params
    ).optimize()
    ids, inc = backend.optimized_array()
    ref = np.array(
        [
            [batch.atPose2(int(i)).x(), batch.atPose2(int(i)).y(), batch.atPose2(int(i)).theta()]
            for i in ids
        ]
    )
    diff = inc - ref
    diff[:, 2] = np.arctan2(np.sin(diff[:, 2]), np.cos(diff[:, 2]))
    assert np.max(np.abs(diff)) < 1e-6


def test_only_new_factors_reach_isam2(drift):
    odom, trav = drift
    backend = run(Config(), odom, trav, false=FALSE)
    n = len(TRUTH)
    assert backend.factor_graph().size() == 1 + (n - 1) + len(CLOSURES) + 1
    assert backend.counters["keyframes_added"] == n
    assert backend.counters["loops_added"] == len(CLOSURES) + 1


def _small_backend(n: int = 10, **overrides) -> tuple[PoseGraphBackend, list]:
    odom, trav = drifting_odometry(TRUTH[: n + 1])
    kfs = keyframes(odom, trav)
    return PoseGraphBackend(
        Config({f"backend.{k}": v for k, v in overrides.items()}).section("backend")
    ), kfs


def _closure(i: int, j: int, cov=None) -> LoopClosure:
    return LoopClosure(
        i,
        j,
        0.0,
        0.0,
        0.5,
        0.0,
        0.0,
        covariance=np.diag([0.25, 0.25, 0.01]) if cov is None else cov,
    )


def test_duplicate_closure_ignored_either_direction():
    backend, kfs = _small_backend()
    for kf in kfs:
        backend.add_keyframe(kf)
    assert backend.add_loop_closure(_closure(1, 8)) == "added"
    size = backend.factor_graph().size()
    assert backend.add_loop_closure(_closure(1, 8)) == "duplicate"
    assert backend.add_loop_closure(_closure(8, 1)) == "duplicate"
    assert backend.factor_graph().size() == size
    assert backend.counters["loops_duplicate"] == 2


def test_closure_to_future_keyframe_waits_then_applies():
    # odometry loose enough that a closure between its ends visibly moves them
    exact = dict(robust_kernel="none", relinearize_threshold=1e-6, odom_sigma_xy_min_m=0.3)
    backend, kfs = _small_backend(**exact)
    for kf in kfs[:6]:
        backend.add_keyframe(kf)
    lc = LoopClosure(1, 8, 0.0, 0.0, 0.0, 0.0, 0.0, covariance=np.diag([0.25, 0.25, 0.01]))
    assert backend.add_loop_closure(lc) == "pending"
    assert backend.add_loop_closure(lc) == "duplicate"  # the held one counts as known
    assert backend.pending_closures == 1
    size = backend.factor_graph().size()
    backend.add_keyframe(kfs[6])
    backend.add_keyframe(kfs[7])
    assert backend.pending_closures == 1
    backend.add_keyframe(kfs[8])
    assert backend.pending_closures == 0
    assert backend.counters["loops_added_from_pending"] == 1
    assert backend.factor_graph().size() == size + 3 + 1
    poses = backend.optimized_poses()
    # The closure says kf 8 sits on kf 1; odometry put them 7 m apart. It must pull them in,
    # just as if it had arrived after kf 8.
    d0 = math.dist(kfs[1].pose.as_array()[:2], kfs[8].pose.as_array()[:2])
    d1 = math.dist(poses[1].as_array()[:2], poses[8].as_array()[:2])
    assert d1 < d0 - 1.0
    direct, _ = _small_backend(**exact)
    for kf in kfs[:9]:
        direct.add_keyframe(kf)
    assert direct.add_loop_closure(lc) == "added"
    ref = direct.optimized_poses()
    assert all(np.allclose(poses[i].as_array(), ref[i].as_array(), atol=1e-6) for i in ref)


def test_pending_queue_is_bounded():
    backend, kfs = _small_backend(max_pending_closures=1)
    backend.add_keyframe(kfs[0])
    assert backend.add_loop_closure(_closure(0, 5)) == "pending"
    assert backend.add_loop_closure(_closure(0, 6)) == "rejected_queue_full"
    assert backend.counters["loops_rejected_queue_full"] == 1
    none, _ = _small_backend(max_pending_closures=0)
    none.add_keyframe(kfs[0])
    assert none.add_loop_closure(_closure(0, 5)) == "rejected_queue_full"


def test_keyframe_gap_chains_and_rejects_closures_into_it():
    backend, kfs = _small_backend()
    backend.add_keyframe(kfs[0])
    backend.add_keyframe(kfs[1])
    assert backend.add_loop_closure(_closure(0, 3)) == "pending"
    backend.add_keyframe(kfs[4])  # 2 and 3 never come
    assert backend.counters["keyframe_id_gaps"] == 1
    assert backend.counters["loops_pending_dropped_unknown_keyframe"] == 1
    assert backend.pending_closures == 0
    assert backend.add_loop_closure(_closure(0, 2)) == "rejected_unknown_keyframe"
    assert sorted(backend.optimized_poses()) == [0, 1, 4]
    # The chained factor spans the odometry from 1 to 4.
    rel = backend.pose_graph().odometry[-1]
    assert (rel.from_id, rel.to_id) == (1, 4)
    assert rel.relative == between(kfs[1].pose, kfs[4].pose)


def test_repeated_out_of_order_and_non_finite_keyframes_skipped():
    backend, kfs = _small_backend()
    for kf in kfs[:4]:
        assert backend.add_keyframe(kf)
    assert not backend.add_keyframe(kfs[3])
    assert not backend.add_keyframe(kfs[1])
    bad = keyframes(np.array([[math.nan, 0.0, 0.0]]), np.array([0.0]))[0]
    bad.id = 4
    assert not backend.add_keyframe(bad)
    assert backend.counters["keyframes_skipped_out_of_order"] == 2
    assert backend.counters["keyframes_skipped_non_finite"] == 1
    assert backend.num_keyframes == 4 and backend.latest_id == 3


@pytest.mark.parametrize(
    "cov, reason",
    [
        (np.array([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "not symmetric"),
        (np.diag([1.0, -1.0, 1.0]), "positive semi-definite"),
        (np.diag([1.0, math.nan, 1.0]), "non-finite"),
        (np.eye(2), "3x3"),
        (np.eye(6), "3x3"),
    ],
)
def test_bad_covariance_rejected_and_counted(cov, reason):
    with pytest.raises(CovarianceError, match=reason):
        validated_covariance(cov, (0.5, 0.5, 0.02))
    backend, kfs = _small_backend()
    for kf in kfs:
        backend.add_keyframe(kf)
    size = backend.factor_graph().size()
    assert backend.add_loop_closure(_closure(1, 8, cov)) == "rejected_bad_covariance"
    assert backend.counters["loops_rejected_bad_covariance"] == 1
    assert backend.factor_graph().size() == size


def test_other_bad_closures_rejected():
    backend, kfs = _small_backend()
    for kf in kfs:
        backend.add_keyframe(kf)
    nan = LoopClosure(1, 8, 0.0, 0.0, math.nan, 0.0, 0.0)
    assert backend.add_loop_closure(nan) == "rejected_non_finite"
    assert backend.add_loop_closure(_closure(3, 3)) == "rejected_self_loop"


def test_covariance_floor_and_semi_definite_input():
    zero_yaw = np.diag([0.01, 0.01, 0.0])  # PSD, singular: the floor makes it usable
    c = validated_covariance(zero_yaw, (0.5, 0.5, 0.02))
    assert np.allclose(np.diag(c), [0.25, 0.25, 0.0004])
    big = np.diag([4.0, 9.0, 1.0])
    assert np.allclose(validated_covariance(big, (0.5, 0.5, 0.02)), big)


def test_tangent_covariance_rotates_xy_block():
    cov = np.diag([4.0, 1.0, 0.1])  # uncertain along the from-frame x axis
    t = tangent_covariance(cov, math.pi / 2)  # the `to` frame's y axis is that x axis
    assert np.allclose(t, np.diag([1.0, 4.0, 0.1]))
    iso = np.diag([2.0, 2.0, 0.1])
    assert np.allclose(tangent_covariance(iso, 0.7), iso)


def test_odometry_noise_grows_with_travelled_distance():
    backend, kfs = _small_backend(
        odom_sigma_xy_min_m=0.1,
        odom_sigma_xy_per_m=0.02,
        odom_sigma_yaw_min_rad=0.01,
        odom_sigma_yaw_per_m=0.005,
    )
    c = backend.odometry_covariance(10.0)
    assert np.allclose(np.sqrt(np.diag(c)), [0.3, 0.3, 0.06])
    assert np.all(np.diag(backend.odometry_covariance(20.0)) > np.diag(c))
    # A travelled distance that runs backwards falls back to the straight line, counted.
    backend.add_keyframe(kfs[0])
    kfs[1].travelled_distance_m = -5.0
    backend.add_keyframe(kfs[1])
    assert backend.counters["odom_distance_fallbacks"] == 1
    edge = backend.pose_graph().odometry[0]
    step = math.hypot(edge.relative.x, edge.relative.y)
    assert np.allclose(np.sqrt(edge.covariance[0, 0]), 0.1 + 0.02 * step)


def test_correction_maps_newer_odometry_into_the_map(drift):
    empty = PoseGraphBackend()
    assert empty.latest_correction() == Pose2(0.0, 0.0, 0.0)
    assert empty.optimized_poses() == {}
    odom, trav = drift
    backend = run(Config(), odom, trav, closures=CLOSURES[:3])
    latest = backend.latest_id
    opt = backend.optimized_poses()[latest]
    odom_latest = Pose2(*odom[latest])
    corr = backend.latest_correction()
    assert abs(corr.x) + abs(corr.y) > 1.0  # drift was corrected, so map != odom
    at = backend.corrected_pose(odom_latest)
    assert np.allclose(at.as_array(), opt.as_array(), atol=1e-9)
    step = Pose2(2.0, 0.5, 0.1)  # odometry moved on after the latest keyframe
    newer = backend.corrected_pose(compose(odom_latest, step))
    assert np.allclose(newer.as_array(), compose(opt, step).as_array(), atol=1e-9)


def test_default_yaw_floor_keeps_a_closure_heading_error_out_of_the_map():
    # A WiFi closure right in position but 15 deg off in yaw while claiming 3 deg (as on the
    # real data): with the default floor it acts as a position constraint, so its yaw error
    # barely moves the map; with the earlier 0.15 rad floor it undid a third of the gain
    # (measured: ATE 1.72 m exact, 2.06 m at 15 deg; default: 1.75 / 1.76; odometry 2.16).
    odom, trav = drifting_odometry(TRUTH, yaw_bias_per_m=0.0005, scale=1.01)

    def run_with_yaw_error(cfg: Config, deg: float) -> float:
        backend = PoseGraphBackend(cfg.section("backend"))
        for kf in keyframes(odom, trav):
            backend.add_keyframe(kf)
            if kf.id == 200:
                t = true_closure(TRUTH, 40, 200, sigma_yaw=math.radians(3.0))
                lc = LoopClosure(
                    40, 200, 40.0, 200.0, t.dx, t.dy, t.dyaw + math.radians(deg), t.covariance
                )
                assert backend.add_loop_closure(lc) == "added"
        return ate(backend)

    before = ate_rmse(TRUTH, odom)
    fixed = {"backend.odom_noise_scale": "fixed"}  # the floor alone, at the model's odometry
    default = Config(fixed)
    exact, off = run_with_yaw_error(default, 0.0), run_with_yaw_error(default, 15.0)
    assert exact < 0.9 * before, (exact, before)  # the closure does correct the drift
    assert off < 1.05 * exact, (off, exact)
    tight = Config({**fixed, "backend.loop_sigma_yaw_min_rad": 0.15})
    assert run_with_yaw_error(tight, 15.0) > 1.1 * run_with_yaw_error(tight, 0.0)


def _closures_together(cfg: Config, odom, trav, together: bool) -> PoseGraphBackend:
    """All of CLOSURES and a pending one (to a keyframe not yet seen) handed over at keyframe
    320, one by one or in one add_loop_closures call."""
    backend = PoseGraphBackend(cfg.section("backend"))
    lcs = [true_closure(TRUTH, i, j) for i, j in CLOSURES]
    for kf in keyframes(odom, trav):
        assert backend.add_keyframe(kf)
        if kf.id == 300:
            batch = [*lcs[:3], lcs[0], true_closure(TRUTH, 160, 310)]
            want = ["added", "added", "added", "duplicate", "pending"]
            got = (
                backend.add_loop_closures(batch)
                if together
                else [backend.add_loop_closure(lc) for lc in batch]
            )
            assert got == want
    return backend


def test_closures_added_together_equal_one_by_one(drift):
    """One iSAM2 update for closures that arrive together (issue 14 §3): the same statuses,
    the same graph, and the same estimate (within a millimetre) as one update each."""
    odom, trav = drift
    each = Config({**HONEST, "backend.update_every_keyframes": 1})  # no batching otherwise
    seq = _closures_together(each, odom, trav, together=False)
    bat = _closures_together(each, odom, trav, together=True)
    assert bat.counters["loop_batches"] == 1 and bat.counters["loops_batched"] == 3

    # not counting the updates that reweigh the loops when the odometry scale moves
    def updates(b: PoseGraphBackend) -> int:
        return b.counters["isam_updates"] - b.counters["loops_reweighed"]

    # 3 closures' updates collapse into one; the settling iteration each owes is paid by the
    # next update (the next closure's, or the next keyframe's), so none is made here
    assert updates(seq) - updates(bat) == 2
    assert [(e.from_id, e.to_id) for e in bat.pose_graph().loops] == [
        (e.from_id, e.to_id) for e in seq.pose_graph().loops
    ]
    # iSAM2 stops relinearising below its threshold, so the two orders of updates settle
    # a little apart (measured 1.4 cm, closures 140 keyframes late on 16 m of drift).
    for b in (seq, bat):
        b.iterate(3)
    a, b = seq.optimized_array()[1], bat.optimized_array()[1]
    assert np.max(np.hypot(*(a[:, :2] - b[:, :2]).T)) < 0.03
    assert ate(bat) < 0.2 * ate_rmse(TRUTH, odom)


def _max_from_lm(backend: PoseGraphBackend) -> float:
    lm = gtsam.LevenbergMarquardtOptimizer(
        backend.factor_graph(), backend.initial_values()
    ).optimize()
    ids, est = backend.optimized_array()
    ref = np.array([[lm.atPose2(int(i)).x(), lm.atPose2(int(i)).y()] for i in ids])
    return float(np.max(np.hypot(*(est[:, :2] - ref).T)))


def test_estimate_fetched_lazily_equals_a_fresh_one(drift):
    """The backend asks iSAM2 for the latest pose only after a closure (or when the
    correction is read): the correction it reports is the one a fresh estimate gives, and
    odometry-only keyframes do not fetch it."""
    odom, trav = drift
    cfg = Config({**HONEST, "backend.update_every_keyframes": 1})  # every keyframe in iSAM2
    backend = PoseGraphBackend(cfg.section("backend"))
    for kf in keyframes(odom, trav):
        backend.add_keyframe(kf)
        if kf.id == 160:
            backend.add_loop_closure(true_closure(TRUTH, 0, 160))
        if kf.id in (5, 159, 160, 161, 250):
            c = backend.latest_correction()  # settles first what a closure still owes
            fresh = backend._isam.calculateEstimatePose2(kf.id)
            p = compose(c, kf.pose)
            assert math.hypot(p.x - fresh.x(), p.y - fresh.y()) < 1e-9
            assert abs(p.yaw - fresh.theta()) < 1e-9
    # one fetch per closure and per correction read above, not one per keyframe
    assert backend.counters["estimates_fetched"] <= 8
    assert backend.counters["isam_updates"] > 300


def test_updates_over_n_keyframes_delay_a_closure_at_most_n_minus_1(drift):
    """backend.update_every_keyframes (issue 15 §5): one iSAM2 update per N keyframes, with
    the closures that came with them. A closure reaches iSAM2 (and map->odom) at most N - 1
    keyframes later, at once on flush(), and the map is the one of an update per keyframe."""
    odom, trav = drift
    each = run(Config({**HONEST, "backend.update_every_keyframes": 1}), odom, trav)
    backend = PoseGraphBackend(
        Config({**HONEST, "backend.update_every_keyframes": 10}).section("backend")
    )
    corrections = {}
    for kf in keyframes(odom, trav):
        backend.add_keyframe(kf)
        for i, j in CLOSURES:
            if kf.id == j:
                assert backend.add_loop_closure(true_closure(TRUTH, i, j)) == "added"
        corrections[kf.id] = backend.latest_correction()
        if kf.id == 168:  # map->odom is iSAM2's: it maps the keyframe onto its estimate
            fresh = backend._isam.calculateEstimatePose2(168)
            p = compose(corrections[168], kf.pose)
            assert math.hypot(p.x - fresh.x(), p.y - fresh.y()) < 1e-9
    # updates at keyframes 9, 19, ...: the closure that came with 160 waits for 168
    assert all(corrections[k] == corrections[159] for k in range(160, 168))
    moved = between(corrections[167], corrections[168])
    assert math.hypot(moved.x, moved.y) > 0.5
    # the last closure (160, 320) came with the last keyframe: held until flushed
    assert corrections[320] == corrections[319]
    backend.flush()
    assert backend.latest_correction() != corrections[320]
    assert backend.counters["isam_updates"] * 5 < each.counters["isam_updates"]
    for b in (each, backend):
        b.iterate(3)
    a, b = each.optimized_array()[1], backend.optimized_array()[1]
    assert np.max(np.hypot(*(a[:, :2] - b[:, :2]).T)) < 0.01  # measured 0.2 mm


def test_chained_initial_guess_matches_eager_estimate(drift):
    """Chaining new keyframes from the previous initial guess between closures (instead of
    a fresh estimate after every update) leaves the map where batch LM puts it. Gaussian
    loop noise, so that there is one optimum (measured 0.7 mm; with the Cauchy kernel on
    this 16 m drift iSAM2 settles ~1 m from LM's optimum, before and after this change)."""
    odom, trav = drift
    backend = run(Config({**HONEST, "backend.robust_kernel": "none"}), odom, trav)
    backend.iterate(2)
    assert _max_from_lm(backend) < 0.01  # issue 14 §3 asks for 5 cm


def test_settling_is_paid_when_the_estimate_is_read_or_by_the_next_update(drift):
    """backend.loop_extra_iterations: the settling iteration after an update that closes
    loops is made when the estimate is next read (map->odom, the poses), once; if another
    update comes first it relinearises what moved itself, and none is made (offline, where
    nothing reads until the end, that saves one update per closure)."""
    odom, trav = drift
    cfg = Config({**HONEST, "backend.update_every_keyframes": 1})
    kfs = keyframes(odom, trav)[:162]

    def upto_closure() -> PoseGraphBackend:
        b = PoseGraphBackend(cfg.section("backend"))
        for kf in kfs[:161]:
            b.add_keyframe(kf)
        assert b.add_loop_closure(true_closure(TRUTH, 0, 160)) == "added"
        return b

    read = upto_closure()
    n = read.counters["isam_updates"]
    corr = read.latest_correction()
    assert read.counters["isam_updates"] == n + 1  # the settling iteration, on the read
    assert read.latest_correction() == corr and read.counters["isam_updates"] == n + 1
    # the same as settling at once
    eager = PoseGraphBackend(
        Config(
            {**HONEST, "backend.update_every_keyframes": 1, "backend.loop_extra_iterations": 0}
        ).section("backend")
    )
    for kf in kfs[:161]:
        eager.add_keyframe(kf)
    eager.add_loop_closure(true_closure(TRUTH, 0, 160))
    eager.iterate(1)
    assert math.dist(corr.as_array(), eager.latest_correction().as_array()) < 1e-12

    unread = upto_closure()
    unread.add_keyframe(kfs[161])  # its update pays the debt
    assert unread.counters["isam_updates"] == n + 1
    unread.latest_correction()
    assert unread.counters["isam_updates"] == n + 1


def test_closures_the_estimate_satisfies_wait_for_loop_update_every_keyframes(drift):
    """backend.loop_update_every_keyframes (issue 15 §5): a closure that moves the map goes
    with the keyframes' next update (N - 1 at most); one that the current estimate already
    satisfies within its covariance waits for L keyframes while the odometry goes on every
    N, then goes in; flush() applies it at once. The map ends where an update per keyframe
    puts it."""
    odom, trav = drift
    kfs = keyframes(odom, trav)

    def loose(i: int, j: int) -> LoopClosure:
        return true_closure(TRUTH, i, j, sigma_xy=3.0, sigma_yaw=0.3)

    cfg = {
        **HONEST,
        "backend.update_every_keyframes": 10,
        "backend.loop_update_every_keyframes": 50,
    }
    backend = PoseGraphBackend(Config(cfg).section("backend"))
    for kf in kfs[:161]:
        backend.add_keyframe(kf)
    assert backend.add_loop_closure(true_closure(TRUTH, 0, 160)) == "added"  # metres off
    for kf in kfs[161:170]:
        backend.add_keyframe(kf)
    assert backend.held_closures == 0  # in iSAM2 with keyframe 169
    backend.add_keyframe(kfs[170])
    # a loose closure (3 m, 0.3 rad) that the corrected map meets within its covariance
    assert backend.add_loop_closure(loose(10, 170)) == "added"
    updates = backend.counters["isam_updates"]
    for kf in kfs[171:220]:  # 49 keyframes: odometry updates, the closure waits
        backend.add_keyframe(kf)
    assert backend.held_closures == 1
    assert backend.counters["isam_updates"] >= updates + 4
    backend.add_keyframe(kfs[220])  # the 50th
    assert backend.held_closures == 0
    # a third one waits again until flush()
    backend.add_keyframe(kfs[221])
    assert backend.add_loop_closure(loose(61, 221)) == "added"
    assert backend.held_closures == 1
    backend.flush()
    assert backend.held_closures == 0
    for kf in kfs[222:]:
        backend.add_keyframe(kf)
    each = PoseGraphBackend(
        Config({**HONEST, "backend.update_every_keyframes": 1}).section("backend")
    )
    for kf in kfs:
        each.add_keyframe(kf)
        for i, j in ((10, 170), (61, 221)):
            if kf.id == j:
                assert each.add_loop_closure(loose(i, j)) == "added"
        if kf.id == 160:
            assert each.add_loop_closure(true_closure(TRUTH, 0, 160)) == "added"
    for b in (each, backend):
        b.iterate(3)
    a, b = each.optimized_array()[1], backend.optimized_array()[1]
    assert np.max(np.hypot(*(a[:, :2] - b[:, :2]).T)) < 0.01


def test_closures_of_a_stretch_already_tied_are_thinned_unless_they_disagree(drift):
    """backend.loop_spacing_m (issue 15 §5): once a loop factor ties a stretch of the pass, a
    closure from within that distance of its newer keyframe that the map already satisfies
    adds no factor ('thinned': not in the graph, still a known pair); one that disagrees, or
    one beyond the spacing, is added. Off (0), every closure is added."""
    odom, trav = drift
    kfs = keyframes(odom, trav)

    def loose(i: int, j: int) -> LoopClosure:
        return true_closure(TRUTH, i, j, sigma_xy=5.0, sigma_yaw=0.3)

    def fed(spacing: float) -> tuple[PoseGraphBackend, list[str]]:
        cfg = {**HONEST, "backend.loop_spacing_m": spacing}
        backend = PoseGraphBackend(Config(cfg).section("backend"))
        statuses = []
        for kf in kfs[:200]:
            backend.add_keyframe(kf)
            if kf.id == 160:
                statuses.append(backend.add_loop_closure(true_closure(TRUTH, 0, 160)))
            if kf.id == 180:
                backend.flush()  # the first closure in the map: the next ones agree with it
            if kf.id in (182, 186, 195):
                statuses.append(backend.add_loop_closure(loose(kf.id - 160, kf.id)))
            if kf.id == 184:  # 2 m from keyframe 182's factor, but 15 m off the map
                lc = loose(24, 184)
                wrong = LoopClosure(24, 184, 0.0, 0.0, lc.dx + 15.0, lc.dy, lc.dyaw, lc.covariance)
                statuses.append(backend.add_loop_closure(wrong))
        return backend, statuses

    backend, statuses = fed(5.0)
    assert statuses == ["added", "added", "added", "thinned", "added"]
    assert backend.counters["loops_thinned"] == 1
    assert [(c.from_id, c.to_id) for c in backend.closures_in_graph] == [
        (0, 160),
        (22, 182),
        (24, 184),
        (35, 195),
    ]
    assert backend.add_loop_closure(loose(26, 186)) == "duplicate"
    off, statuses = fed(0.0)
    assert statuses == ["added"] * 5
    assert len(off.closures_in_graph) == 5
