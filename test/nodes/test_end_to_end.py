"""End to end over DDS (issue 6 §7): a simulated bag replayed into the running loop-closure and
backend nodes (separate processes, own domain id, loopback, use_sim_time) gives the same loop
closures as the offline pipeline on the same bag, and the same corrected path within tolerance.
"""

import json

import numpy as np
import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

import rclpy
from nav_msgs.msg import Odometry, Path
from node_testutil import (
    domain_id,
    log_tails,
    ros_context,
    spin_until,
    spin_while_progressing,
    start_nodes_with_params_file,
    start_replay,
    stop_nodes,
    wifi_lc,
)
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Empty, Float64MultiArray, String
from timing import scaled

from wifi_loop_closure import (
    pipeline,
    topics,
)
from wifi_loop_closure.core.messages import loop_closure_from_msg, stamp_seconds
from wifi_loop_closure.dataloaders.rosbag import RosbagLoader
from wifi_loop_closure.nodes import qos
from wifi_loop_closure.params import load_config
from wifi_loop_closure_msgs.msg import LoopClosure

SIM_DURATION_S = 600  # ~590 keyframes, 5 loop closures; 60 s of replay at --rate 10
RATE = 10.0
# Both sides read this file; everything else is the default (in the node a fingerprint waits
# for its odometry as long as odometry keeps arriving, so neither the 10x replay nor a busy
# machine needs a wider keyframes.max_wait_s).
PARAMS = """/**:
  ros__parameters:
    ros: {status_period_s: 0.5, publish_lio_sam: true}
"""


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e")
    wifi_lc(
        "simulate",
        "--out",
        str(out),
        "--name",
        "run",
        "--seed",
        "0",
        "--duration-s",
        str(SIM_DURATION_S),
        "--quiet",
    )
    params = out / "params.yaml"
    params.write_text(PARAMS)
    return out / "run", params


def _path_error(path, ref) -> np.ndarray:
    """Per keyframe, how far the node's corrected path is from the pipeline's."""
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in path.poses])
    return np.linalg.norm(xy - ref.optimized_poses[:, :2], axis=1)


@pytest.mark.timing
@pytest.mark.timeout(scaled(400))  # the deadlines below add up to more than the default guard
def test_nodes_over_dds_match_the_offline_pipeline(sim_bag, tmp_path):
    bag, params = sim_bag
    ref = pipeline.run(
        RosbagLoader(bag, ground_truth_topic=None), load_config(params), progress=False
    )
    assert len(ref.closures) >= 3, "the simulated run should close some loops"
    n_odom = ref.counters["keyframer"]["odom_in"]
    n_scans = ref.counters["keyframer"]["scans_in"]

    dom = domain_id(40)
    procs, logs = start_nodes_with_params_file(dom, params, tmp_path)
    got = {"closures": [], "lio": [], "path": None, "odom": 0, "loop": {}, "backend": {}}
    replay = None
    try:
        with ros_context(dom) as ctx:
            node = rclpy.create_node("e2e_listener", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            node.create_subscription(
                LoopClosure, topics.LOOP_CLOSURES, got["closures"].append, qos.history_qos()
            )
            node.create_subscription(
                Float64MultiArray,
                topics.LIO_SAM_LOOP,
                lambda m: got["lio"].append(list(m.data)),
                100,
            )
            node.create_subscription(
                Path, topics.PATH, lambda m: got.__setitem__("path", m), qos.latched_qos()
            )
            node.create_subscription(
                Odometry,
                topics.CORRECTED_ODOM,
                lambda m: got.__setitem__("odom", got["odom"] + 1),
                100,
            )
            node.create_subscription(
                String,
                topics.LOOP_STATUS,
                lambda m: got.__setitem__("loop", json.loads(m.data)),
                qos.latched_qos(),
            )
            node.create_subscription(
                String,
                topics.BACKEND_STATUS,
                lambda m: got.__setitem__("backend", json.loads(m.data)),
                qos.latched_qos(),
            )
            flush = node.create_publisher(Empty, topics.FLUSH, qos.default_qos())

            def loop_node():
                return got["loop"].get("counters", {}).get("node", {})

            def backend():
                return got["backend"].get("counters", {}).get("backend", {})

            assert spin_until(ex, lambda: got["loop"] and got["backend"], 60), (
                "the nodes did not come up"
            )
            replay = start_replay(bag, dom, RATE)
            assert spin_until(
                ex, lambda: replay.poll() is not None, 30 + SIM_DURATION_S / RATE * 2.5
            ), "replay did not finish"
            _, err = replay.communicate()
            assert replay.returncode == 0, err
            summary = json.loads(err.strip().splitlines()[-1])
            assert summary["published"] == {"/odom": n_odom, "/wifi/fingerprint": n_scans}
            # the nodes acknowledged every message before the replay left (it could resend),
            # and both inputs were subscribed before it began (what a subscriber not yet
            # matched misses is not a gap it could count)
            assert summary["unacknowledged"] == [], err
            assert "starting without subscribers" not in err, err
            # every message consumed before the end-of-run flush (nothing dropped)
            consumed = spin_while_progressing(
                ex,
                lambda: loop_node().get("messages_in") == n_odom + n_scans,
                lambda: loop_node().get("messages_in"),
                30,
            )
            if not consumed:
                print("REPLAY STDERR:\n" + err)
                for name, lines in log_tails(logs, 200).items():
                    print(f"LOG {name}:\n" + "\n".join(lines))
            assert consumed, (loop_node(), n_odom + n_scans)
            flush.publish(Empty())
            n_ref = len(ref.closures)
            assert spin_until(
                ex, lambda: loop_node().get("flushes") == 1 and len(got["closures"]) >= n_ref, 30
            ), (got["loop"].get("counters"), ref.counters)
            # the backend works through its backlog (an iSAM2 update and a path per keyframe)
            # at the pace the machine allows: wait as long as it makes progress
            assert spin_while_progressing(
                ex,
                lambda: (
                    backend().get("keyframes_added") == len(ref.keyframes)
                    and backend().get("loops_added", 0)
                    + backend().get("loops_added_from_pending", 0)
                    >= sum(s == "added" for s in ref.closure_status)
                    and got["path"] is not None
                    and len(got["path"].poses) == len(ref.keyframes)
                ),
                lambda: (backend().get("isam_updates"), got["path"] and len(got["path"].poses)),
                30,
            ), (
                backend(),
                got["backend"].get("counters"),
                got["loop"].get("counters"),
                log_tails(logs),
            )
            # the path published after the last closure may still be on its way (checked below)
            spin_until(ex, lambda: _path_error(got["path"], ref).max() < 0.05, 10)
            sim_stamp = got["loop"]["stamp"]
            node.destroy_node()
            ex.shutdown()
    finally:
        if replay is not None and replay.poll() is None:
            replay.kill()
        codes, text = stop_nodes(procs, logs)
    assert codes == {"loop": 0, "backend": 0}, text

    # the same closures, with the same constraints
    closures = [loop_closure_from_msg(m) for m in got["closures"]]
    assert [(c.from_id, c.to_id) for c in closures] == [(c.from_id, c.to_id) for c in ref.closures]
    for c, r in zip(closures, ref.closures):
        np.testing.assert_allclose([c.dx, c.dy, c.dyaw], [r.dx, r.dy, r.dyaw], atol=1e-9)
        np.testing.assert_allclose(c.covariance, r.covariance, rtol=1e-9, atol=1e-12)
        # stamps cross DDS as integer nanoseconds; a float64 near 1.7e9 s resolves only 2.4e-7 s
        assert (c.from_stamp, c.to_stamp) == pytest.approx((r.from_stamp, r.to_stamp), abs=1e-6)
    assert np.asarray(got["lio"]).shape == (len(closures), 2)
    np.testing.assert_allclose(
        got["lio"], [[c.to_stamp, c.from_stamp] for c in closures], rtol=0, atol=1e-6
    )

    # the same corrected path, within tolerance (iSAM2 is incremental: the node sees closures
    # a few keyframes later than the pipeline, and the pipeline iterates twice at the end)
    path = got["path"]
    stamps = np.array([stamp_seconds(p.header.stamp) for p in path.poses])
    np.testing.assert_allclose(stamps, ref.keyframe_stamps, atol=1e-9)
    err = _path_error(path, ref)
    correction = np.linalg.norm(ref.optimized_poses[:, :2] - ref.odometry_poses[:, :2], axis=1)
    print(
        f"e2e: {len(ref.keyframes)} keyframes, {len(closures)} closures; path vs pipeline: "
        f"max {err.max():.2e} m, mean {err.mean():.2e} m; loop corrections up to "
        f"{correction.max():.2f} m"
    )
    assert correction.max() > 0.2  # the closures did move the path
    assert err.max() < 0.05, err.max()
    assert path.header.frame_id == "map"
    assert got["odom"] > 0  # corrected odometry flowed
    # use_sim_time: the nodes' clock followed /clock (bag time 1.7e9 s, not today's wall time)
    assert abs(sim_stamp - (1_700_000_000 + SIM_DURATION_S / 2)) < SIM_DURATION_S
