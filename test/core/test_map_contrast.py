"""The map's own similarity levels, measured at load (core/map_contrast.py)."""

from __future__ import annotations

import numpy as np

from wifi_loop_closure.core.map_contrast import measure_map_contrast
from wifi_loop_closure.core.types import Keyframe, Pose2


def corridor(n: int, step: float = 2.0, session_break: int | None = None):
    xy = np.column_stack([np.arange(n) * step, np.zeros(n)])
    kfs = [
        Keyframe(
            i, float(i), Pose2(*xy[i], 0.0), i * step, None, session=int(i >= (session_break or n))
        )
        for i in range(n)
    ]
    return kfs, xy


def measure(kfs, xy, place_of=lambda i: i, decay_m: float = 5.0, **kw):
    """Similarity from the distance between the places the keyframes were scanned at."""
    places = xy[[place_of(i) for i in range(len(kfs))]]

    def sim(i: int, j: int) -> float:
        return float(0.8 * np.exp(-np.hypot(*(places[i] - places[j])) / decay_m))

    def scores(kf):
        sims = np.array([sim(kf.id, j) for j in range(len(kfs))])
        ids = np.flatnonzero(sims > 1e-3)
        return ids, sims[ids]

    return measure_map_contrast(kfs, xy, scores, lambda a, b: sim(a.id, b.id), 20.0, 0.01, **kw)


def test_a_distinct_corridor_has_a_low_look_alike_level():
    kfs, xy = corridor(60)
    c = measure(kfs, xy)
    assert c is not None
    assert abs(c.s_near - 0.8 * np.exp(-2.0 / 5.0)) < 1e-9
    assert c.s_far < 0.8 * np.exp(-20.0 / 5.0) + 1e-9  # no far pair is more similar than 20 m
    assert c.s_far < c.level(0.5) < c.s_near


def test_a_repeating_corridor_raises_the_look_alike_level():
    """The second half repeats the first half's fingerprints 60 m on: look-alikes."""
    kfs, xy = corridor(60)
    c = measure(kfs, xy, place_of=lambda i: i % 30)
    distinct = measure(kfs, xy)
    assert c is not None and distinct is not None
    assert c.s_far > 0.7 > distinct.s_far


def test_a_map_too_small_for_far_pairs_gives_none():
    kfs, xy = corridor(8)  # 14 m long
    assert measure(kfs, xy) is None


def test_near_pairs_stay_within_a_session_and_queries_are_bounded():
    kfs, xy = corridor(200, session_break=100)
    calls = []
    places = xy

    def scores(kf):
        calls.append(kf.id)
        return np.arange(len(kfs)), np.full(len(kfs), 0.1)

    def pair(a, b):
        assert a.session == b.session
        return 0.5

    c = measure_map_contrast(kfs, places, scores, pair, 20.0, 0.01, max_queries=50)
    assert c is not None and c.near_pairs <= 50 and len(calls) <= 50
    assert c.s_near == 0.5 and c.s_far == 0.1
