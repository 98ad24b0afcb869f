"""RosbagLoader and SimulationLoader: same events for the same seed, ordering, errors."""

import numpy as np
import pytest

from wifi_loop_closure.bag import typestore as T
from wifi_loop_closure.bag.writer import BagWriter
from wifi_loop_closure.core.events import FingerprintEvent, GroundTruthEvent, OdometryEvent
from wifi_loop_closure.core.planar import seconds_from_ns
from wifi_loop_closure.core.types import AccessPointReading, Pose2
from wifi_loop_closure.dataloaders.base import LoaderError
from wifi_loop_closure.dataloaders.rosbag import RosbagLoader
from wifi_loop_closure.dataloaders.simulation import SimulationLoader
from wifi_loop_closure.sim.config import SimConfig
from wifi_loop_closure.sim.output import write_bag

BAG = T.message_writer()
CFG = SimConfig(seed=7, duration_s=60.0)
T0 = 1_700_000_000 * 10**9
READINGS = (
    AccessPointReading("aa:bb:cc:dd:ee:01", -60.0, "x", 2412, 0.1),
    AccessPointReading("aa:bb:cc:dd:ee:02", -70.0, "y", 5180, 0.2),
)


@pytest.fixture(scope="module")
def sim_loader():
    return SimulationLoader(CFG)


@pytest.fixture(scope="module", params=["mcap", "sqlite3"])
def bag_path(request, tmp_path_factory, sim_loader):
    path = tmp_path_factory.mktemp("bags") / f"sim_{request.param}"
    write_bag(sim_loader.run, path, request.param)
    return path


def _assert_same_events(got, want):
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert type(a) is type(b) and a.stamp == b.stamp
        if isinstance(a, FingerprintEvent):
            assert a.readings == b.readings and a.source == b.source == "sim"
        elif isinstance(a, OdometryEvent):
            assert a.sample.stamp == b.sample.stamp
            np.testing.assert_allclose(
                [a.sample.x, a.sample.y], [b.sample.x, b.sample.y], atol=1e-12
            )
            assert abs(np.angle(np.exp(1j * (a.sample.yaw - b.sample.yaw)))) < 1e-12
        else:
            np.testing.assert_allclose([a.pose.x, a.pose.y], [b.pose.x, b.pose.y], atol=1e-12)
            assert abs(np.angle(np.exp(1j * (a.pose.yaw - b.pose.yaw)))) < 1e-12


def test_bag_and_direct_sim_give_the_same_events(bag_path, sim_loader):
    loader = RosbagLoader(bag_path)
    assert loader.has_ground_truth and loader.name == bag_path.name
    got = list(loader)
    _assert_same_events(got, list(sim_loader))
    assert len(loader) == len(sim_loader) == len(got)
    assert not loader.stats.skipped


def test_events_in_stamp_order(bag_path):
    events = list(RosbagLoader(bag_path))
    stamps = np.array([e.stamp for e in events])
    assert np.all(np.diff(stamps) >= 0)
    kinds = {type(e) for e in events}
    assert kinds == {OdometryEvent, GroundTruthEvent, FingerprintEvent}


def test_storage_file_inside_bag_dir_and_without_ground_truth(bag_path):
    f = next(p for p in bag_path.iterdir() if p.suffix in (".mcap", ".db3"))
    loader = RosbagLoader(f, ground_truth_topic=None)
    assert loader.path == bag_path and not loader.has_ground_truth
    assert not any(isinstance(e, GroundTruthEvent) for e in loader)


def _bag(path, entries, storage="mcap"):
    """entries: (topic, msgtype, log_ns, msg)."""
    with BagWriter(path, storage) as bag:
        for topic, msgtype in dict.fromkeys((t, m) for t, m, _, _ in entries):
            bag.add_topic(topic, msgtype)
        for topic, _, log_ns, msg in entries:
            bag.write(topic, log_ns, msg)
    return path


def _fp(ns):
    return ("/wifi/fingerprint", T.WIFI_FINGERPRINT, ns, BAG.fingerprint(ns, READINGS, "t"))


def test_pose_stamped_odometry_and_reordering(tmp_path):
    entries = []
    for k in range(50):
        ns = T0 + k * 100_000_000
        entries.append(
            ("/pose", T.POSE_STAMPED, ns, BAG.pose_stamped(ns, Pose2(0.1 * k, 0.0, 0.0), "odom"))
        )
    # A scan stamped 0.5 s before it was logged, and one with an unset header stamp.
    entries.append(
        (
            "/wifi/fingerprint",
            T.WIFI_FINGERPRINT,
            T0 + 2_500_000_000,
            BAG.fingerprint(T0 + 2_000_000_000, READINGS, "t"),
        )
    )
    entries.append(
        (
            "/wifi/fingerprint",
            T.WIFI_FINGERPRINT,
            T0 + 4_000_000_000,
            BAG.fingerprint(0, READINGS, "t"),
        )
    )
    entries.sort(key=lambda e: e[2])
    loader = RosbagLoader(_bag(tmp_path / "b", entries), odom_topic="/pose")
    events = list(loader)
    stamps = [e.stamp for e in events]
    assert stamps == sorted(stamps) and len(events) == 52 == len(loader)
    fps = [e for e in events if isinstance(e, FingerprintEvent)]
    assert [f.stamp for f in fps] == [
        seconds_from_ns(T0 + 2_000_000_000),
        seconds_from_ns(T0 + 4_000_000_000),
    ]
    assert loader.stats.skipped == {"zero header stamp on /wifi/fingerprint (log time used)": 1}
    odo = [e for e in events if isinstance(e, OdometryEvent)]
    assert odo[10].sample.x == pytest.approx(1.0)


def test_late_beyond_reorder_window_is_counted(tmp_path):
    entries = [
        (
            "/odom",
            T.ODOMETRY,
            T0 + k * 10**9,
            BAG.odometry(T0 + k * 10**9, Pose2(k, 0, 0), "odom", "base_link"),
        )
        for k in range(30)
    ]
    entries.append(
        (
            "/wifi/fingerprint",
            T.WIFI_FINGERPRINT,
            T0 + 29 * 10**9 + 1,
            BAG.fingerprint(T0 + 3 * 10**9, READINGS, "t"),
        )
    )  # 26 s late
    entries.append(_fp(T0 + 29 * 10**9 + 2))
    loader = RosbagLoader(_bag(tmp_path / "b", entries), reorder_window_s=5.0)
    events = list(loader)
    assert sum(isinstance(e, FingerprintEvent) for e in events) == 1
    assert loader.stats.skipped == {"out of order beyond reorder window on /wifi/fingerprint": 1}
    # With a window long enough it is put in its place.
    events = list(RosbagLoader(tmp_path / "b", reorder_window_s=60.0))
    fp = [k for k, e in enumerate(events) if isinstance(e, FingerprintEvent)]
    assert fp[0] == 4  # after odometry at 0..3 s (odometry first at equal stamps)


def test_missing_path(tmp_path):
    with pytest.raises(LoaderError, match="bag not found"):
        RosbagLoader(tmp_path / "nope")


def test_not_a_bag(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(LoaderError, match="no metadata.yaml"):
        RosbagLoader(tmp_path / "d")
    (tmp_path / "f.txt").write_text("hello")
    with pytest.raises(LoaderError, match="not a rosbag2 bag"):
        RosbagLoader(tmp_path / "f.txt")
    (tmp_path / "old.bag").write_bytes(b"#ROSBAG V2.0\n")
    with pytest.raises(LoaderError, match="ROS 1"):
        RosbagLoader(tmp_path / "old.bag")
    (tmp_path / "garbage.mcap").write_bytes(b"not mcap at all")
    with pytest.raises(LoaderError, match="cannot read bag"):
        RosbagLoader(tmp_path / "garbage.mcap")


def test_rosbag2_dir_named_bag(tmp_path):
    _bag(tmp_path / "x", [_fp(T0)])
    (tmp_path / "x").rename(tmp_path / "x.bag")
    with pytest.raises(LoaderError, match=r"must not be named '\*\.bag'"):
        RosbagLoader(tmp_path / "x.bag")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_empty_bag(tmp_path, storage):
    with BagWriter(tmp_path / "e", storage) as bag:
        bag.add_topic("/odom", T.ODOMETRY)
    with pytest.raises(LoaderError, match="empty"):
        RosbagLoader(tmp_path / "e")


def test_missing_topic_lists_available(tmp_path):
    _bag(
        tmp_path / "b",
        [
            _fp(T0),
            ("/clins/odom", T.ODOMETRY, T0, BAG.odometry(T0, Pose2(0, 0, 0), "odom", "base_link")),
        ],
    )
    with pytest.raises(LoaderError) as err:
        RosbagLoader(tmp_path / "b")
    msg = str(err.value)
    assert "odometry topic /odom is not in bag" in msg
    assert "/clins/odom (nav_msgs/msg/Odometry, 1 msgs)" in msg and "/wifi/fingerprint" in msg
    assert len(list(RosbagLoader(tmp_path / "b", odom_topic="/clins/odom"))) == 2
    with pytest.raises(LoaderError, match="ground truth topic /ground_truth is not in bag"):
        RosbagLoader(tmp_path / "b", odom_topic="/clins/odom", require_ground_truth=True)


def test_unknown_message_type_on_topic(tmp_path):
    t = T.typestore().types
    z9 = np.zeros(9)
    vec = t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    imu = t["sensor_msgs/msg/Imu"](
        header=BAG.header(T0, "imu"),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=z9,
        angular_velocity=vec,
        angular_velocity_covariance=z9,
        linear_acceleration=vec,
        linear_acceleration_covariance=z9,
    )
    _bag(
        tmp_path / "b",
        [
            _fp(T0),
            ("/odom", "sensor_msgs/msg/Imu", T0, imu),
            ("/odom2", T.ODOMETRY, T0, BAG.odometry(T0, Pose2(0, 0, 0), "odom", "base_link")),
        ],
    )
    with pytest.raises(
        LoaderError,
        match="odometry topic /odom has message type "
        "sensor_msgs/msg/Imu; expected nav_msgs/msg/Odometry",
    ):
        RosbagLoader(tmp_path / "b")
    with pytest.raises(
        LoaderError,
        match="fingerprint topic /odom has message type "
        "sensor_msgs/msg/Imu; expected wifi_loop_closure",
    ):
        RosbagLoader(tmp_path / "b", odom_topic="/odom2", fingerprint_topic="/odom")


def test_topics_must_differ(tmp_path):
    _bag(tmp_path / "b", [_fp(T0)])
    with pytest.raises(LoaderError, match="must differ"):
        RosbagLoader(tmp_path / "b", odom_topic="/wifi/fingerprint")


def test_simulation_loader_bad_config():
    with pytest.raises(LoaderError, match="duration_s"):
        SimulationLoader(SimConfig(duration_s=-1.0))


def test_simulation_loader_basics(sim_loader):
    assert sim_loader.name == "sim_seed7" and sim_loader.has_ground_truth
    events = list(sim_loader)
    assert len(events) == len(sim_loader)
    assert sim_loader.summary()["fingerprints"] == sum(
        isinstance(e, FingerprintEvent) for e in events
    )


def test_undecodable_message_is_counted_not_fatal(tmp_path):
    path = tmp_path / "b"
    with BagWriter(path) as bag:
        bag.add_topic("/odom", T.ODOMETRY)
        bag.add_topic("/wifi/fingerprint", T.WIFI_FINGERPRINT)
        bag.write("/odom", T0, BAG.odometry(T0, Pose2(0, 0, 0), "odom", "base_link"))
        bag.write("/wifi/fingerprint", T0 + 1, BAG.fingerprint(T0 + 1, READINGS, "t"))
        bag._writer.write(bag._connections["/wifi/fingerprint"], T0 + 2, b"\x00\x01\x00\x00\x05")
    loader = RosbagLoader(path)
    assert len(list(loader)) == 2
    assert loader.stats.skipped == {"undecodable message on /wifi/fingerprint": 1}


def test_bag_with_other_definition_of_our_type(tmp_path):
    """A bag recorded with an older WifiFingerprint definition: clear error, not a crash."""
    msg_dir = tmp_path / "msg"
    msg_dir.mkdir()
    for f in T.find_msg_dir().glob("*.msg"):
        text = f.read_text()
        if f.name == "AccessPoint.msg":
            text = "\n".join(line for line in text.splitlines() if "age_s" not in line)
        (msg_dir / f.name).write_text(text)
    old = T.build_typestore(msg_dir)
    ap = old.types[T.ACCESS_POINT](
        bssid="aa:bb:cc:dd:ee:ff", ssid="", rssi_dbm=-50.0, frequency_mhz=2412
    )
    fp = old.types[T.WIFI_FINGERPRINT](
        header=T.message_writer(old).header(T0, "x"), source="old", access_points=[ap]
    )
    path = tmp_path / "b"
    with BagWriter(path, store=old) as bag:
        bag.add_topic("/odom", T.ODOMETRY)
        bag.add_topic("/wifi/fingerprint", T.WIFI_FINGERPRINT)
        bag.write(
            "/odom", T0, T.message_writer(old).odometry(T0, Pose2(0, 0, 0), "odom", "base_link")
        )
        bag.write("/wifi/fingerprint", T0, fp)
    with pytest.raises(LoaderError, match="different definition"):
        list(RosbagLoader(path))


def test_pose_fields_read_from_cdr_equal_the_full_decode(bag_path, monkeypatch):
    """Issue 14 §4: odometry and ground truth come from their fixed CDR fields
    (bag/pose_cdr.py); the events are exactly those of rosbags' full deserialisation."""
    from wifi_loop_closure.bag import pose_cdr

    calls = []
    decode = pose_cdr.decode_fields
    monkeypatch.setattr(pose_cdr, "decode_fields", lambda *a: calls.append(1) or decode(*a))
    fast = list(RosbagLoader(bag_path))
    n_pose = sum(not isinstance(e, FingerprintEvent) for e in fast)
    assert len(calls) >= n_pose > 100  # the fast path did read them
    monkeypatch.setattr(pose_cdr, "decodable", lambda msgtype: False)
    full = list(RosbagLoader(bag_path))
    assert len(fast) == len(full) > 100 and fast == full
