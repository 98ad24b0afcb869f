"""The histogram filter over a map's cells and headings (core/sequence_filter.py)."""

from __future__ import annotations

import math

import numpy as np

from wifi_loop_closure.core.planar import between, compose, inverse
from wifi_loop_closure.core.sequence_filter import SequenceFilter
from wifi_loop_closure.core.types import Pose2

OFFSET = Pose2(40.0, -25.0, 2.2)  # the session's odometry frame in the map frame


def l_route(step: float = 1.5) -> np.ndarray:
    east = [(x, 0.0, 0.0) for x in np.arange(0.0, 30.0, step)]
    north = [(30.0, y, math.pi / 2) for y in np.arange(step, 30.0, step)]
    return np.array(east + north)


def fingerprint(map_xy: np.ndarray, at: np.ndarray, scale_m: float = 2.0):
    d = np.hypot(*(map_xy - at[:2]).T)
    sims = 0.7 * np.exp(-0.5 * (d / scale_m) ** 2)
    ids = np.flatnonzero(sims > 0.05)
    return ids, sims[ids]


def walk(flt: SequenceFilter, map_xy: np.ndarray, truth: np.ndarray, copies: int = 1):
    """Feed the walk (map frame truth, seen in a shifted odometry frame); per step the
    concentration."""
    to_odom = inverse(OFFSET)
    last = None
    out = []
    n = len(map_xy) // copies
    for t in truth:
        pose = compose(to_odom, Pose2(*t))
        if last is not None:
            flt.predict(between(last, pose))
        last = pose
        ids, sims = fingerprint(map_xy[:n], t)
        ids = np.concatenate([ids + k * n for k in range(copies)])
        sims = np.tile(sims, copies)
        flt.update(ids, sims)
        out.append(flt.concentration())
    return out


def test_a_walk_concentrates_the_posterior_where_it_is():
    route = l_route()
    flt = SequenceFilter(route[:, :2], s_near=0.6, s_far=0.1, spread=0.1)
    got = walk(flt, route[:, :2], route)
    first = next(n for n, c in enumerate(got) if c.mass >= 0.9)
    assert first < len(route) - 5  # placed, with its heading unknown at the start
    for n, (t, c) in enumerate(zip(route[first:], got[first:], strict=True)):
        assert math.hypot(c.x - t[0], c.y - t[1]) <= 2.5  # a cell, and the emission's blur
        # the place is known before the heading: a few steps tell the heading
        if n >= 5:
            assert abs(math.remainder(c.yaw - t[2], math.tau)) < math.radians(15)
    assert flt.mass_near(*route[-1, :2]) >= 0.9
    assert flt.mass_near(route[-1, 0] + 15.0, route[-1, 1]) < 0.05


def test_look_alike_copies_of_the_map_never_concentrate():
    """The map holds the route twice, 60 m apart, with the same fingerprints."""
    route = l_route()
    twin = np.vstack([route[:, :2], route[:, :2] + [60.0, 0.0]])
    flt = SequenceFilter(twin, s_near=0.6, s_far=0.1, spread=0.1)
    got = walk(flt, twin, route, copies=2)
    assert max(c.mass for c in got) < 0.6
    # both places hold about half of it
    end = route[-1, :2]
    assert 0.3 < flt.mass_near(*end) < 0.7
    assert 0.3 < flt.mass_near(*(end + [60.0, 0.0])) < 0.7


def test_odometry_steps_add_up_below_a_cell():
    """Steps shorter than a cell move the posterior by their sum, not by rounding each."""
    xy = np.array([(x, 0.0) for x in np.arange(0.0, 20.0, 1.0)])
    flt = SequenceFilter(xy, s_near=0.6, s_far=0.1, spread=0.1)
    flt.p[:] = 0.0
    ix = int(round((2.0 - flt.origin[0]) / flt.cell))
    iy = int(round((0.0 - flt.origin[1]) / flt.cell))
    flt.p[0, iy, ix] = 1.0  # at (2, 0), heading east
    for _ in range(20):
        flt.predict(Pose2(0.3, 0.0, 0.0))  # 6 m in all
    c = flt.concentration()
    assert abs(c.x - 8.0) <= flt.cell and abs(c.y) <= flt.cell


def test_the_evidence_scales_with_the_maps_own_levels():
    """Two buildings whose similarities differ by a constant offset and scale, with levels
    measured accordingly, give the same posterior."""
    route = l_route()
    a = SequenceFilter(route[:, :2], s_near=0.6, s_far=0.1, spread=0.12)
    b = SequenceFilter(route[:, :2], s_near=0.3 + 0.5 * 0.6, s_far=0.3 + 0.5 * 0.1, spread=0.06)
    for t in route[:10]:
        ids, sims = fingerprint(route[:, :2], t)
        a.update(ids, sims)
        b.update(ids, 0.3 + 0.5 * sims)
    # map keyframes not given score 0 in a, 0 in b too: compare where every cell is scored
    assert math.isclose(a.concentration().mass, b.concentration().mass, rel_tol=0.2)
