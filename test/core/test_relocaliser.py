"""Placing a session in a map from its whole track (core/relocaliser.py)."""

from __future__ import annotations

import math

import numpy as np

from wifi_loop_closure.core.alignment import RigidFit
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.planar import compose, inverse
from wifi_loop_closure.core.relocaliser import Placement, Relocaliser
from wifi_loop_closure.core.types import Keyframe, Pose2
from wifi_loop_closure.core.verification import SequenceVerifier

# where the session's odometry frame lies in the map frame (only WiFi can tell)
OFFSET = Pose2(40.0, -25.0, 2.2)


def l_route(step: float = 1.0) -> np.ndarray:
    """x, y, yaw of a walk 30 m east then 30 m north."""
    east = [(x, 0.0, 0.0) for x in np.arange(0.0, 30.0, step)]
    north = [(30.0, y, math.pi / 2) for y in np.arange(0.0, 30.0, step)]
    return np.array(east + north)


def similarities(map_xy: np.ndarray, at: np.ndarray, scale_m: float = 2.0):
    """A fingerprint's similarity to each map keyframe: high where the map keyframe is near."""
    d = np.hypot(*(map_xy - at[:2]).T)
    sims = 0.9 * np.exp(-0.5 * (d / scale_m) ** 2)
    ids = np.flatnonzero(sims > 0.05)
    return ids, sims[ids]


def run_session(reloc: Relocaliser, map_xy: np.ndarray, truth: np.ndarray):
    """Feed the session walking `truth` (map frame); (keyframe index, placement) or None."""
    to_odom = inverse(OFFSET)
    travel = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(truth[:, :2], axis=0).T))])
    for m, t in enumerate(truth):
        odom = compose(to_odom, Pose2(*t))
        kf = Keyframe(1000 + m, float(m), odom, float(travel[m]), None, session=1)
        ids, sims = similarities(map_xy, t)
        placement = reloc.add(kf, ids, sims)
        if placement is not None:
            return m, placement, kf
    return None


def make(map_poses: np.ndarray, **overrides) -> Relocaliser:
    cfg = Config({f"relocalisation.{k}": v for k, v in overrides.items()})
    return Relocaliser(
        cfg.section("relocalisation"),
        map_poses,
        cfg["detection.min_similarity"],
        SequenceVerifier(cfg.section("verification")),
    )


def test_a_session_is_placed_once_its_track_has_matched_enough_path():
    route = l_route()
    reloc = make(route)
    got = run_session(reloc, route[:, :2], route)
    assert got is not None, reloc.counters
    m, placement, kf = got
    p = Config().section("relocalisation")
    # not before the matched path and the confirming travel, and well within 30 m
    assert p.min_travel_m <= m <= 30
    placed = placement.apply(kf.pose)
    assert math.hypot(placed.x - route[m, 0], placed.y - route[m, 1]) < 0.5
    assert abs(math.remainder(placed.yaw - route[m, 2], math.tau)) < 0.05


def test_two_look_alike_places_give_no_placement():
    """The map holds the route twice, 60 m apart, with the same fingerprints: the session
    matches both equally, so it must not be placed in either."""
    route = l_route()
    twin = route + np.array([60.0, 0.0, 0.0])
    map_poses = np.vstack([route, twin])
    reloc = make(map_poses)
    to_odom = inverse(OFFSET)
    placed = []
    for m, t in enumerate(route):
        kf = Keyframe(1000 + m, float(m), compose(to_odom, Pose2(*t)), float(m), None, session=1)
        ids, sims = similarities(route[:, :2], t)
        ids = np.concatenate([ids, ids + len(route)])
        sims = np.concatenate([sims, sims])
        if reloc.add(kf, ids, sims) is not None:
            placed.append(m)
    assert not placed
    assert reloc.counters.get("relocalisation_ambiguous", 0) > 0


def test_standing_still_does_not_confirm_a_placement():
    """Keyframes at one spot add no path: a session that stops before the matched path
    reaches min_travel_m is not placed however long it stands."""
    route = l_route()
    reloc = make(route)
    p = Config().section("relocalisation")
    stop = int(p.min_travel_m / 2)  # half the path needed, then standing
    truth = np.vstack([route[:stop], np.repeat(route[stop : stop + 1], 60, axis=0)])
    assert run_session(reloc, route[:, :2], truth) is None


def test_new_session_forgets_the_track():
    route = l_route()
    reloc = make(route)
    assert run_session(reloc, route[:, :2], route[:20]) is not None
    reloc.start_session()
    assert run_session(reloc, route[:, :2], route[:5]) is None


def test_the_trace_records_every_keyframe_and_the_tests_of_its_best_fit():
    route = l_route()
    reloc = make(route)
    got = run_session(reloc, route[:, :2], route)
    assert got is not None
    m, _, kf = got
    assert [s.keyframe_id for s in reloc.trace] == list(range(1000, 1000 + m + 1))
    last = reloc.trace[-1]
    assert last.accepted and all(last.tests.values())
    assert last.chain_m >= Config().section("relocalisation").confirm_travel_m
    assert not any(s.accepted for s in list(reloc.trace)[:-1])
    # no fit is tried before the track with candidates spans min_travel_m
    early = [s for s in reloc.trace if s.best is not None][0]
    assert early.travel_m >= Config().section("relocalisation").min_travel_m
    assert early.tests and not early.accepted
    reloc.start_session()
    assert len(reloc.trace) == 0


def test_the_map_own_level_lowers_the_match_similarity_bar_only():
    """True matches that score 0.38 (a building with few APs) stay below the verifier's bar
    (0.4) but pass the map's own level when that is lower; a higher level changes nothing."""
    route = l_route()

    def weak(map_xy, at):
        ids, sims = similarities(map_xy, at)
        return ids, sims * 0.38 / 0.9

    def placed(bar, **overrides):
        reloc = make(route, **overrides)
        reloc.map_similarity_bar = bar
        to_odom = inverse(OFFSET)
        for m, t in enumerate(route):
            kf = Keyframe(1000 + m, float(m), compose(to_odom, Pose2(*t)), float(m), None, 1)
            if reloc.add(kf, *weak(route[:, :2], t)) is not None:
                return reloc
        return None

    assert placed(None) is None
    assert placed(0.6) is None  # never above the verifier's bar
    got = placed(0.3)
    assert got is not None and got.similarity_bar == 0.3
    assert placed(0.3, similarity_bar_from_map=False) is None


def _placement_at(tx: float) -> Placement:
    fit = RigidFit(0.0, np.array([tx, 0.0]), np.zeros(1), np.zeros(2), np.zeros(2))
    z = np.zeros((1, 2))
    return Placement(fit, np.zeros(1, dtype=np.int64), z, z, np.ones(1), 1.0, 0.0, 1)


def test_one_outlying_placement_does_not_restart_the_confirmation():
    """Placements at 0 m, then one 5 m off, then at 0 m again: the chain at 0 m carries on
    (confirmed once 6 m have passed since it began); two fits that fail a test in a row
    still end every chain."""
    reloc = make(l_route())
    p = Config().section("relocalisation")
    confirmed = []
    for travel, tx in [(0.0, 0.0), (2.0, 0.0), (3.0, 5.0), (4.5, 0.0), (6.0, 0.0)]:
        reloc._xy.append((travel, 0.0))
        kf = Keyframe(len(reloc._xy), travel, Pose2(travel, 0.0, 0.0), travel, None, 1)
        confirmed.append(reloc._confirm(kf, _placement_at(tx)) is not None)
    assert confirmed == [False, False, False, False, True]
    assert p.confirm_travel_m == 6.0
    assert reloc.counters["relocalisation_disagreed"] == 1
    # a failing fit ends the chains: the confirmation starts again
    assert reloc._confirm(kf, None) is None
    kf = Keyframe(99, 7.0, Pose2(7.0, 0.0, 0.0), 7.0, None, 1)
    reloc._xy.append((7.0, 0.0))
    assert reloc._confirm(kf, _placement_at(0.0)) is None


def test_a_placement_is_less_precise_at_the_end_of_a_short_track():
    """The covariance of where a fit puts the latest keyframe carries the heading's lever
    arm: the same match noise on a short track gives a larger sigma at its end than on a
    long one, and the end of a track is less precise than its middle."""
    from wifi_loop_closure.core.alignment import fit_rigid_2d
    from wifi_loop_closure.core.relocaliser import placement_covariance, position_sigma

    verifier = SequenceVerifier(Config().section("verification"))
    rng = np.random.default_rng(3)

    def sigma(length: int, at: int) -> tuple[float, float]:
        src = np.column_stack([np.arange(length, dtype=float) * 2.0, np.zeros(length)])
        dst = src + rng.normal(0.0, 0.8, src.shape)
        w = np.ones(length)
        fit = fit_rigid_2d(src, dst, w)
        cov = placement_covariance(fit, src, dst, w, src[at], verifier)
        return position_sigma(cov), math.sqrt(cov[2, 2])

    short_end, short_yaw = sigma(7, 6)
    long_end, long_yaw = sigma(30, 29)
    middle, _ = sigma(7, 3)
    assert short_end > long_end
    assert short_yaw > long_yaw
    assert short_end > middle


def test_tentative_placements_come_before_the_confirmed_one_and_tighten():
    """Every placement that passes the tests is reported at once as tentative, with the
    fit's covariance widened by the floor; the confirmed one comes last, flagged. The map's
    keyframes lie 0.5 m off their places, so the fit has residuals."""
    route = l_route()
    noisy = route + np.column_stack(
        [np.random.default_rng(1).normal(0, 0.5, (len(route), 2)), 0 * route[:, 2]]
    )
    reloc = make(noisy)
    got = run_session(reloc, route[:, :2], route)
    assert got is not None, reloc.counters
    m, placement, kf = got
    tentatives = list(reloc.tentatives)
    assert tentatives[-1].confirmed and tentatives[-1].keyframe_id == kf.id
    early = [t for t in tentatives if not t.confirmed]
    assert early, "no tentative placement before the confirmed one"
    assert early[0].travel_m < tentatives[-1].travel_m
    floor = Config()["relocalisation.tentative_sigma_floor_m"]
    assert all(t.sigma_m >= floor for t in tentatives)
    assert early[0].sigma_m > tentatives[-1].sigma_m
    for t in early:  # where it put the latest keyframe: on the route (simulated matches)
        n = t.keyframe_id - 1000
        assert math.hypot(t.pose.x - route[n, 0], t.pose.y - route[n, 1]) < 3 * t.sigma_m
    reloc.start_session()
    assert reloc.tentative is None and not reloc.tentatives


def test_keyframes_of_a_robot_standing_still_do_not_make_a_placement_precise():
    """The same track with every keyframe repeated (stops at each place) is as precise as
    without the repeats: a repeated keyframe is the same place, not another match."""
    from wifi_loop_closure.core.alignment import fit_rigid_2d
    from wifi_loop_closure.core.relocaliser import placement_covariance, position_sigma

    verifier = SequenceVerifier(Config().section("verification"))
    src = np.column_stack([np.arange(8, dtype=float) * 3.0, np.zeros(8)])
    dst = src + np.random.default_rng(5).normal(0.0, 0.8, src.shape)

    def sigma(s: np.ndarray, d: np.ndarray) -> float:
        w = np.ones(len(s))
        return position_sigma(placement_covariance(fit_rigid_2d(s, d, w), s, d, w, s[-1], verifier))

    once = sigma(src, dst)
    twice = sigma(np.repeat(src, 2, axis=0), np.repeat(dst, 2, axis=0))
    assert twice > 0.9 * once


def test_the_trace_says_how_well_the_matches_pin_a_placement_along_its_track():
    """A placement slid along its track keeps less of its support the further it slides."""
    route = l_route()
    reloc = make(route)
    assert run_session(reloc, route[:, :2], route) is not None
    step = [st for st in reloc.trace if st.tests and all(st.tests.values())][-1]
    slides = [step.measures[f"slide_{d}m"] for d in (2, 3, 4, 5)]
    assert all(0.0 <= v < 1.0 for v in slides)
    assert slides == sorted(slides, reverse=True) and slides[-1] < slides[0]


def test_method_sequence_places_a_session_where_the_filter_and_the_fit_agree():
    route = l_route()
    reloc = make(route, method="sequence")
    got = run_session(reloc, route[:, :2], route)
    assert got is not None, reloc.counters
    m, placement, kf = got
    p = Config().section("relocalisation")
    assert p.min_travel_m <= m <= 30
    placed = placement.apply(kf.pose)
    assert math.hypot(placed.x - route[m, 0], placed.y - route[m, 1]) < 0.5
    # the trace records the filter's concentration at every keyframe
    assert all("sequence_mass" in s.measures for s in reloc.trace)
    assert reloc.trace[-1].measures["sequence_mass"] >= p.sequence_min_mass


def test_method_sequence_places_no_session_between_look_alike_places():
    route = l_route()
    twin = route + np.array([60.0, 0.0, 0.0])
    reloc = make(np.vstack([route, twin]), method="sequence")
    to_odom = inverse(OFFSET)
    for m, t in enumerate(route):
        kf = Keyframe(1000 + m, float(m), compose(to_odom, Pose2(*t)), float(m), None, session=1)
        ids, sims = similarities(route[:, :2], t)
        assert reloc.add(kf, np.concatenate([ids, ids + len(route)]), np.tile(sims, 2)) is None
    assert max(s.measures["sequence_mass"] for s in reloc.trace) < 0.6


def test_method_sequence_forgets_the_session_on_a_new_one():
    route = l_route()
    reloc = make(route, method="sequence")
    assert run_session(reloc, route[:, :2], route[:25]) is not None
    reloc.start_session()
    # the filter starts again (a fingerprint can concentrate it, but the fit's tests still
    # need min_travel_m of matched path)
    assert run_session(reloc, route[:, :2], route[:5]) is None
    assert len(reloc.trace) == 5
