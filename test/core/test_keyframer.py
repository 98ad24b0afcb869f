import pytest

from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.keyframer import Keyframer
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.types import AccessPointReading as R
from wifi_loop_closure.core.types import OdometrySample as S

READ = [R(f"00:11:22:33:44:{k:02x}", -50.0 - k) for k in range(5)]


def fp(t):
    return Fingerprint.from_mapping(t, {f"00:11:22:33:44:{k:02x}": -50.0 for k in range(5)})


def test_keyframe_interpolated_ids_consecutive():
    k = Keyframer()
    for t in range(5):
        k.add_odometry(S(float(t), 2.0 * t, 0.0, 0.0))
    a = k.add_scan(1.5, READ)
    b = k.add_fingerprint(fp(3.25))
    assert [kf.id for kf in a + b] == [0, 1]
    assert a[0].pose.x == pytest.approx(3.0) and a[0].travelled_distance_m == pytest.approx(3.0)
    assert b[0].pose.x == pytest.approx(6.5)


def test_fingerprint_waits_for_odometry_then_released():
    k = Keyframer(Config({"keyframes.max_wait_s": 2.0}).section("keyframes"))
    k.add_odometry(S(0.0, 0.0, 0.0, 0.0))
    assert k.add_fingerprint(fp(0.5)) == []
    assert k.counters["fingerprints_waiting"] == 1
    out = k.add_odometry(S(1.0, 1.0, 0.0, 0.0))
    assert len(out) == 1 and out[0].pose.x == pytest.approx(0.5)
    assert k.counters["fingerprints_waiting"] == 0


def test_odometry_taken_late_by_a_busy_node_only_delays_the_keyframes():
    """Live, a starved node takes odometry callbacks late (its odometry queue holds 5000
    messages, 250 s at 20 Hz) while fingerprints keep coming: each fingerprint waits, none is
    dropped, and the keyframes are those of the prompt case (the default wait queue)."""
    lag_s, n = 250, 300
    late, prompt = Keyframer(), Keyframer()
    got, want = [], []
    for k in range(n + lag_s + 10):
        now = 0.05 * k  # the node's steady clock: odometry keeps arriving, so nothing expires
        if k < n:
            got += late.add_fingerprint(fp(lag_s + k), now=now)
        for j in range(20):
            t = k + j / 20
            got += late.add_odometry(S(t, t, 0.0, 0.0), now=now)
            want += prompt.add_odometry(S(t, t, 0.0, 0.0))
            if lag_s <= t < lag_s + n and j == 0:
                want += prompt.add_fingerprint(fp(t))
    assert late.counters.get("skip_wait_queue_full", 0) == 0
    assert len(got) == len(want) == n
    assert [(kf.stamp, kf.pose) for kf in got] == [(kf.stamp, kf.pose) for kf in want]


def test_no_odometry_at_all_is_counted():
    k = Keyframer()
    assert k.add_fingerprint(fp(1.0)) == []
    assert k.add_fingerprint(fp(5.0)) == []  # expires the first (older than 5 - 2)
    assert k.flush() == 1
    c = k.counters
    assert c["skip_wait_expired"] == 1 and c["skip_wait_end_of_data"] == 1
    assert k.keyframes == []


def test_expire_against_now_and_queue_bound():
    k = Keyframer(Config({"keyframes.max_waiting_fingerprints": 2}).section("keyframes"))
    for t in (1.0, 1.1, 1.2):
        k.add_fingerprint(fp(t))
    assert k.counters["skip_wait_queue_full"] == 1
    assert k.expire(10.0) == 2
    assert k.counters["fingerprints_waiting"] == 0


def test_older_than_buffer_gap_and_out_of_order():
    k = Keyframer(
        Config({"keyframes.odom_buffer_s": 5.0, "keyframes.max_odom_gap_s": 1.0}).section(
            "keyframes"
        )
    )
    for t in range(20):
        k.add_odometry(S(float(t), float(t), 0.0, 0.0))
    k.add_odometry(S(25.0, 25.0, 0.0, 0.0))
    assert k.add_fingerprint(fp(10.0)) == []  # older than 25 - 5
    assert k.add_fingerprint(fp(22.0)) == []  # inside the 19..25 gap
    assert len(k.add_fingerprint(fp(24.9))) == 0  # gap as well
    k.add_odometry(S(25.5, 25.5, 0.0, 0.0))
    assert len(k.add_fingerprint(fp(25.2))) == 1
    assert k.add_fingerprint(fp(25.1)) == []  # earlier than the last keyframe
    c = k.counters
    assert c["skip_older_than_buffer"] == 1
    assert c["skip_odometry_gap"] == 2
    assert c["skip_fingerprint_out_of_order"] == 1


def test_min_spacing():
    k = Keyframer(Config({"keyframes.min_spacing_m": 1.5}).section("keyframes"))
    for t in range(11):
        k.add_odometry(S(float(t), float(t), 0.0, 0.0))
    kfs = [kf for t in range(11) for kf in k.add_fingerprint(fp(float(t)))]
    assert [kf.pose.x for kf in kfs] == [0, 2, 4, 6, 8, 10]
    assert k.counters["skip_min_spacing"] == 5


def test_bad_scan_counted():
    k = Keyframer()
    k.add_odometry(S(0.0, 0.0, 0.0, 0.0))
    assert k.add_scan(0.0, []) == []
    assert k.add_scan(0.0, [R("bad", -50)] * 10) == []
    c = k.counters
    assert c["scan_empty"] == 1 and c["bad_bssid"] == 10 and c["scan_too_few_access_points"] == 1


def test_waiting_is_timed_on_the_callers_clock():
    """A live node passes arrival times of a steady clock: a fingerprint whose odometry lags
    in the callback queue waits max_wait_s of that clock, whatever the stamps say (here the
    odometry's arrival is its stamp, long before: only the fingerprints' arrivals count)."""
    k = Keyframer(Config({"keyframes.max_wait_s": 2.0}).section("keyframes"))
    k.add_odometry(S(0.0, 0.0, 0.0, 0.0))
    # a burst: scans 1 s apart in stamps, arriving 0.1 s apart on the clock
    for n in range(1, 6):
        assert k.add_scan(float(n), READ, now=100.0 + 0.1 * n) == []
    assert k.counters["fingerprints_waiting"] == 5  # stamps alone would have expired three
    kfs = [kf for t in range(1, 12) for kf in k.add_odometry(S(0.5 * t, 0.5 * t, 0.0, 0.0))]
    assert [kf.stamp for kf in kfs] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert k.add_scan(9.0, READ, now=101.0) == []
    assert k.expire(102.9) == 0 and k.expire(103.1) == 1
    assert k.counters["skip_wait_expired"] == 1


def test_keyframes_carry_session_zero_by_default():
    from wifi_loop_closure.core.types import Keyframe, Pose2

    kf = Keyframe(0, 1.0, Pose2(0.0, 0.0, 0.0), 0.0, None)
    assert kf.session == 0
    assert Keyframe(1, 2.0, Pose2(0.0, 0.0, 0.0), 0.0, None, session=3).session == 3


def test_a_lagging_odometry_stream_keeps_a_fingerprint_waiting():
    """On a busy machine the odometry callbacks lag behind the fingerprint's: while odometry
    keeps arriving the fingerprint waits (longer than max_wait_s) and becomes its keyframe;
    once the stream goes quiet for max_wait_s, what still waits expires."""
    k = Keyframer(Config({"keyframes.max_wait_s": 2.0}).section("keyframes"))
    k.add_odometry(S(0.0, 0.0, 0.0, 0.0), now=100.0)
    assert k.add_scan(10.0, READ, now=100.0) == []
    for n in range(1, 100):  # stamps 0.1..9.9 s arrive over 5 s of the clock
        now = 100.0 + 0.05 * n
        assert k.expire(now) == 0
        assert k.add_odometry(S(0.1 * n, 0.1 * n, 0.0, 0.0), now=now) == []
    assert k.expire(106.0) == 0  # 6 s after it arrived, 1 s after the last odometry
    kfs = k.add_odometry(S(10.5, 10.5, 0.0, 0.0), now=106.0)
    assert [kf.stamp for kf in kfs] == [10.0]
    # the stream goes quiet: a newer fingerprint waits max_wait_s, then expires
    assert k.add_scan(20.0, READ, now=106.5) == []
    assert k.expire(108.4) == 0 and k.expire(108.6) == 1
    assert k.counters["skip_wait_expired"] == 1
