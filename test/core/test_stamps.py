"""StampGuard: one far-off stamp is quarantined and counted; a confirmed jump is a session."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from wifi_loop_closure.core.stamps import QUARANTINE_LIMIT, StampGuard


def feed(guard, samples, clock=None):
    """samples: (stream, stamp); returns (accepted stamps, indices where sessions started)."""
    out, starts = [], []
    for stream, t in samples:
        a = guard.offer(stream, t, t, clock=clock)
        if a.new_session:
            starts.append(len(out))
        out.extend(a.items)
    return out, starts


def stream(t0, n, dt=0.1, kind="odometry"):
    return [(kind, t0 + k * dt) for k in range(n)]


@pytest.mark.parametrize("bad", [1e6, -1e6, 100.0 - 3600.0])
@pytest.mark.parametrize("kind", ["odometry", "fingerprint"])
def test_one_far_stamp_is_ignored_and_counted(bad, kind):
    g = StampGuard(max_jump_s=30.0, confirmations=5)
    good = stream(100.0, 50) + stream(105.0, 50)
    samples = good[:50] + [(kind, 100.0 + bad)] + good[50:]
    got, starts = feed(g, samples)
    assert got == [t for _, t in good] and starts == []
    way = "ahead" if bad > 0 else "behind"
    assert g.counters == {f"{kind}_stamp_{way}": 1}


def test_the_log_line_names_stream_offset_and_count():
    g = StampGuard()
    feed(g, stream(0.0, 3))
    a = g.offer("odometry", 1e6, None)
    assert a.items == [] and a.outlier == "odometry_stamp_ahead"
    assert StampGuard.describe("odometry", a.offset_s, 1).startswith(
        "odometry stamp +1e+06 s ahead of the stream: ignored (1)"
    )


@pytest.mark.parametrize("jump", [-5000.0, 5000.0])
def test_a_jump_that_persists_starts_a_session_and_loses_nothing(jump):
    g = StampGuard(max_jump_s=30.0, confirmations=5)
    first = stream(1000.0, 40)
    second = stream(1000.0 + jump, 40)
    got, starts = feed(g, first + second)
    assert got == [t for _, t in first + second]  # the quarantined ones are released
    assert starts == [40]
    assert g.counters == {"stamp_jumps_new_session": 1}  # none left counted as ignored


def test_outliers_between_good_samples_never_add_up_to_a_jump():
    """A stray publisher with a far clock, every few good samples: never a new session."""
    g = StampGuard(max_jump_s=30.0, confirmations=3)
    samples = []
    for k in range(40):
        samples += stream(100.0 + k, 5)
        samples.append(("fingerprint", 9e5 + k))
    got, starts = feed(g, samples)
    assert starts == [] and len(got) == 200
    assert g.counters == {"fingerprint_stamp_ahead": 40}


def test_both_streams_jump_together():
    g = StampGuard(max_jump_s=30.0, confirmations=5)
    before = stream(50.0, 20) + stream(50.05, 3, 1.0, "fingerprint")
    after = []
    for k in range(20):
        after.append(("odometry", 1e4 + 0.1 * k))
        if k % 5 == 0:
            after.append(("fingerprint", 1e4 + 0.1 * k))
    got, starts = feed(g, before + after)
    assert len(got) == len(before) + len(after) and len(starts) == 1


def test_live_the_nodes_clock_confirms_a_jump_at_once():
    g = StampGuard(max_jump_s=30.0, confirmations=5)
    feed(g, stream(100.0, 10))  # e.g. a replay, far from the wall clock
    a = g.offer("odometry", 5000.0, "x", clock=5000.2)
    assert a.new_session and a.items == ["x"]
    b = g.offer("odometry", 1e9, "y", clock=5000.3)  # far from both: an outlier
    assert not b.new_session and b.items == [] and b.outlier == "odometry_stamp_ahead"


def test_non_finite_stamps_pass_to_their_consumer():
    g = StampGuard()
    feed(g, stream(0.0, 3))
    assert g.offer("odometry", math.nan, "n").items == ["n"]


@given(st.lists(st.floats(-1e7, 1e7), max_size=4), st.integers(1, 199))
def test_a_few_outliers_anywhere_leave_a_clean_stream_intact(outliers, where):
    g = StampGuard(max_jump_s=30.0, confirmations=5)
    good = stream(1e6, 200)
    far = [t for t in outliers if abs(t - 1e6) > 60.0]
    samples = good[:where] + [("odometry", t) for t in far] + good[where:]
    got, starts = feed(g, samples)
    # fewer than `confirmations` stray samples in a row never become a session
    assert starts == [] and got == [t for _, t in good]


def test_what_lags_behind_a_jump_is_the_previous_sessions_not_a_jump_back():
    """Odometry loops back 20 s and is confirmed; fingerprints of the first pass still in
    flight are dropped as the previous session's, and never start a third session."""
    g = StampGuard(max_jump_s=10.0, confirmations=3)
    feed(g, stream(1000.0, 200))  # to 1019.9
    got, starts = feed(
        g, stream(1000.0, 10) + stream(1015.5, 5, 1.0, "fingerprint") + stream(1001.0, 10)
    )
    assert starts == [0] and len(got) == 20
    assert g.counters == {"stamp_jumps_new_session": 1, "fingerprint_stamp_previous_session": 5}


def test_a_stream_that_lags_behind_the_others_is_no_jump():
    """A busy node takes its odometry callbacks late (a 10x replay on a loaded machine): the
    odometry it processes falls further and further behind the fingerprints, beyond
    max_jump_s, while each stream on its own moves on smoothly. Nothing is quarantined and no
    session starts: a slow machine only delays."""
    g = StampGuard(max_jump_s=30.0, confirmations=5)
    # arrival order: fingerprint stamp s arrives at s, odometry stamp s at 1000 + 2 (s - 1000)
    fps = [(1000.0 + k, "fingerprint", 1000.0 + k) for k in range(200)]
    odom = [(1000.0 + 2 * 0.1 * k, "odometry", 1000.0 + 0.1 * k) for k in range(1000)]
    samples = [(kind, t) for _arrival, kind, t in sorted(fps + odom)]
    got, starts = feed(g, samples)
    assert starts == [] and len(got) == len(samples)
    assert g.counters == {}


def test_a_jump_back_whose_first_sample_overtook_the_old_sessions_last_loses_nothing():
    """A looped replay on a loaded node: the new pass's first scan arrives before the old
    pass's last odometry. The confirmation that follows still releases that scan."""
    g = StampGuard(max_jump_s=10.0, confirmations=5)
    feed(g, stream(1000.0, 195))  # odometry to 1019.4
    late = stream(1019.5, 5)  # the old pass's last odometry, behind the new pass's first scan
    new = stream(1000.0, 20)
    got, starts = feed(g, [("fingerprint", 1000.5)] + late + new)
    assert starts == [5] and got[:5] == [t for _, t in late]
    assert sorted(got[5:]) == sorted([1000.5] + [t for _, t in new])
    assert g.counters == {"stamp_jumps_new_session": 1}


def test_stray_samples_kept_for_a_jump_are_bounded():
    g = StampGuard(max_jump_s=30.0, confirmations=3)
    samples = []
    for k in range(2 * QUARANTINE_LIMIT):
        samples += stream(100.0 + 0.5 * k, 2)
        samples.append(("fingerprint", 9e5))  # a source stuck on one far stamp
    got, starts = feed(g, samples)
    assert starts == [] and len(got) == 4 * QUARANTINE_LIMIT
    assert len(g._quarantine) == QUARANTINE_LIMIT
    assert g.counters == {"fingerprint_stamp_ahead": 2 * QUARANTINE_LIMIT}
