"""Namespaces (issue 12 §1): started under `-r __ns:=/tiago`, every topic and service of the
three nodes lies under /tiago, except the ROS-wide ones (rclpy's /rosout and /parameter_events,
/diagnostics, /tf, /clock), and the nodes still find each other there: the scanner's
fingerprints reach the loop-closure node, whose keyframes reach the backend, all over DDS."""

import json
import sys

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

import rclpy
from node_testutil import domain_id, ros_context, spin_until, start_node, stop
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String

from wifi_loop_closure import topics
from wifi_loop_closure.nodes import qos
from wifi_loop_closure.topics import relative

FIXTURES = __import__("pathlib").Path(__file__).resolve().parents[1] / "scanner" / "fixtures"
NS = "/tiago"
NODES = ("scanner", "loop_closure", "backend")
# Names that are one per ROS graph by convention (tf2, the time source, diagnostic_updater and
# rclpy itself use them absolute); remap them per robot if needed (docs/nodes.md).
ROS_WIDE = topics.ROS_WIDE


def _fake_iw(tmp_path):
    plan = tmp_path / "iw.plan.json"
    plan.write_text(json.dumps([{"stdout": "iw_new.txt"}]))
    exe = tmp_path / "iw"
    fake = FIXTURES / "fake_tool.py"
    exe.write_text(
        f"#!{sys.executable} -S\nimport runpy, sys\nsys.argv[0] = {str(fake)!r}\n"
        f"runpy.run_path({str(fake)!r}, run_name='__main__')\n"
    )
    exe.chmod(0o755)
    return exe, plan


def _names(node, name, ns):
    pubs = node.get_publisher_names_and_types_by_node(name, ns)
    subs = node.get_subscriber_names_and_types_by_node(name, ns)
    srvs = node.get_service_names_and_types_by_node(name, ns)
    return ({t for t, _ in pubs}, {t for t, _ in subs}, {s for s, _ in srvs})


@pytest.mark.timing
def test_every_topic_and_service_moves_under_the_namespace(tmp_path):
    exe, plan = _fake_iw(tmp_path)
    dom = domain_id(95)
    proc = start_node(
        "wifi_slam",
        dom,
        "-r",
        f"__ns:={NS}",
        params={
            "ros.publish_lio_sam": True,
            "ros.status_period_s": 0.2,
            "scanner.iw_executable": exe,
            "scanner.interface": "wlan9",
            "scanner.period_s": 0.3,
        },
        env={"FAKE_TOOL_PLAN": str(plan)},
        before_ros_args=("--scanner",),
    )
    status: dict = {}
    try:
        with ros_context(dom) as ctx:
            t = rclpy.create_node("namespace_tester", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(t)
            loop_status = f"{NS}/{relative(topics.LOOP_STATUS)}"
            t.create_subscription(
                String, loop_status, lambda m: status.update(json.loads(m.data)), qos.latched_qos()
            )

            def up():
                return set(NODES) <= {n for n, ns in t.get_node_names_and_namespaces() if ns == NS}

            assert spin_until(ex, up, 30), t.get_node_names_and_namespaces()
            # the scanner's fingerprints reach the loop-closure node inside the namespace
            assert spin_until(
                ex,
                lambda: status.get("counters", {}).get("keyframer", {}).get("scans_in", 0) > 0,
                30,
            ), status
            names = {n: _names(t, n, NS) for n in NODES}
            assert proc.poll() is None
            t.destroy_node()
            ex.shutdown()
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    everything = set()
    for node, (pubs, subs, srvs) in names.items():
        outside = {x for x in pubs | subs | srvs if not x.startswith(NS + "/")} - ROS_WIDE
        assert not outside, f"{node}: not under {NS}: {sorted(outside)}"
        assert srvs and all(s.startswith(f"{NS}/{node}/") for s in srvs), (node, srvs)
        everything |= pubs | subs
    for name in (
        topics.ODOM,
        topics.FINGERPRINT,
        topics.LOOP_CLOSURES,
        topics.KEYFRAMES,
        topics.LIO_SAM_LOOP,
        topics.PATH,
        topics.CORRECTED_ODOM,
        topics.FLUSH,
    ):
        assert f"{NS}/{relative(name)}" in everything, name
    # the package's own topics share one prefix
    own = {x[len(NS) + 1 :] for x in everything if x.startswith(NS + "/")} - {
        relative(n)
        for n in (topics.ODOM, topics.FINGERPRINT, topics.LOOP_CLOSURES, topics.LIO_SAM_LOOP)
    }
    assert {x.split("/")[0] for x in own} == {topics.PREFIX}, sorted(own)
