"""`wifi-lc process` on bags with far-off stamps: one future or past stamp on odometry or on a
fingerprint changes nothing but a counter; a bag whose stamps jump back for good (a replay
recorded twice into one bag) is two sessions, not one poisoned run."""

import csv
import json

import pytest
from rosbags.highlevel import AnyReader

from wifi_loop_closure.bag import typestore as T
from wifi_loop_closure.bag.writer import BagWriter
from wifi_loop_closure.cli.main import main

NS = 10**9


@pytest.fixture(scope="module")
def clean(tmp_path_factory, simulated_bag):
    bag = simulated_bag(300)
    res = tmp_path_factory.mktemp("clean") / "res"
    assert main(["process", str(bag), "--out", str(res), "--quiet"]) == 0
    return bag, _results(res)


def _messages(bag):
    with AnyReader([bag], default_typestore=T.typestore()) as r:
        return [
            (c.topic, c.msgtype, t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages()
        ]


def _write(path, messages):
    with BagWriter(path) as w:
        for topic, msgtype in dict.fromkeys((m[0], m[1]) for m in messages):
            w.add_topic(topic, msgtype)
        for topic, _, t, msg in messages:
            w.write(topic, t, msg)
    return path


def _restamped(msg, offset_s):
    ns = msg.header.stamp.sec * NS + msg.header.stamp.nanosec + int(offset_s * NS)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS)
    return msg


def _results(out):
    summary = json.loads((out / "summary.json").read_text())
    with (out / "loop_closures.csv").open() as f:
        closures = [(r["from_stamp"], r["to_stamp"]) for r in csv.DictReader(f)]
    keyframes = [
        line.split()[0]
        for line in (out / "odometry.tum").read_text().splitlines()
        if not line.startswith("#")
    ]
    return summary, keyframes, closures


@pytest.mark.parametrize("topic", ["/odom", "/wifi/fingerprint"])
@pytest.mark.parametrize("offset_s", [1e6, -1e6])
def test_one_far_stamp_changes_nothing_but_a_counter(clean, tmp_path, topic, offset_s, caplog):
    bag, (summary, keyframes, closures) = clean
    messages = _messages(bag)
    # an extra copy of a message a third of the way in, stamped 10^6 s off
    on_topic = [i for i, m in enumerate(messages) if m[0] == topic]
    k = on_topic[len(on_topic) // 3]
    topic_, msgtype, t, _ = messages[k]
    copy = _restamped(_messages(bag)[k][3], offset_s)
    bad = _write(
        tmp_path / "bad", messages[: k + 1] + [(topic_, msgtype, t, copy)] + messages[k + 1 :]
    )
    assert main(["process", str(bad), "--out", str(tmp_path / "res"), "--quiet"]) == 0
    got_summary, got_keyframes, got_closures = _results(tmp_path / "res")
    assert got_keyframes == keyframes
    assert got_closures == closures and len(closures) > 0
    stream = "odometry" if topic == "/odom" else "fingerprint"
    way = "ahead" if offset_s > 0 else "behind"
    assert got_summary["counters"]["loader"] == {f"{stream}_stamp_{way}": 1}, got_summary[
        "counters"
    ]
    assert (
        f"{stream} stamp {offset_s:+.3g} s {way.replace('ahead', 'ahead of')} the stream: "
        f"ignored (1)" in caplog.text
    )


def test_stamps_that_jump_back_for_good_are_a_second_session(clean, tmp_path, caplog):
    """The same recording twice in one bag, the second time with the clock reset by 300 s."""
    bag, (summary, keyframes, _) = clean
    first = _messages(bag)
    end = max(m[2] for m in first)
    again = [
        (topic, msgtype, t + end - first[0][2] + NS, _restamped(msg, -300.0))
        for topic, msgtype, t, msg in _messages(bag)
    ]
    twice = _write(tmp_path / "twice", first + again)
    assert main(["process", str(twice), "--out", str(tmp_path / "res"), "--quiet"]) == 0
    got_summary, got_keyframes, _ = _results(tmp_path / "res")
    assert len(got_keyframes) == 2 * len(keyframes)
    assert got_summary["keyframes"] == 2 * summary["keyframes"]
    assert "a new session starts" in caplog.text
    assert not any("out of order" in k for k in got_summary["counters"]["loader"])
