"""The all-in-one `wifi_slam` executable runs both nodes in one process; the launch file is
valid Python naming installed executables (launch_ros is not on PyPI, so it is only loaded
where it imports)."""

import ast
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
pytest.importorskip("wifi_loop_closure_msgs.msg")

import rclpy
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from node_testutil import domain_id, ros_context, spin_for, spin_until, start_node, stop
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import String
from timing import scaled

from wifi_loop_closure import topics
from wifi_loop_closure.core.messages import ns_from_stamp
from wifi_loop_closure.core.types import AccessPointReading, Pose2
from wifi_loop_closure.nodes import conversions as conv
from wifi_loop_closure.nodes import qos
from wifi_loop_closure_msgs.msg import WifiFingerprint

REPO = Path(__file__).resolve().parents[2]
LAUNCH = REPO / "launch" / "wifi_slam.launch.py"


def _entry_points() -> set[str]:
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "ENTRY_POINTS":
            return {e.split("=")[0].strip() for e in ast.literal_eval(node.value)}
    raise AssertionError("no ENTRY_POINTS in setup.py")


def test_launch_file_compiles_and_names_installed_executables():
    src = LAUNCH.read_text()
    compile(src, str(LAUNCH), "exec")
    executables = {
        n.value
        for n in ast.walk(ast.parse(src))
        if isinstance(n, ast.keyword) and n.arg == "executable"
        for n in [n.value]
    }
    assert executables == {"scanner_node", "loop_closure_node", "backend_node", "rviz2"}
    assert executables - {"rviz2"} <= _entry_points()
    assert "wifi_slam" in _entry_points()


class _Recorded:
    """Stands in for a launch / launch_ros class: keeps what the launch file passed."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _recording_launch_modules(monkeypatch):
    """launch and launch_ros are not on PyPI: where they do not import, put recording
    stand-ins in their place so the launch file's own logic still runs and is checked."""
    import types

    classes = {
        "launch": ["LaunchDescription"],
        "launch.actions": ["DeclareLaunchArgument", "OpaqueFunction"],
        "launch.substitutions": ["LaunchConfiguration"],
        "launch_ros.actions": ["Node"],
    }
    for module, names in classes.items():
        mod = types.ModuleType(module)
        for name in names:
            setattr(mod, name, type(name, (_Recorded,), {}))
        monkeypatch.setitem(sys.modules, module, mod)
    monkeypatch.setitem(sys.modules, "launch_ros", types.ModuleType("launch_ros"))


def _launch_module(monkeypatch):
    """The launch file as a module, with the real launch packages where they import."""
    import importlib.util

    try:
        import launch_ros  # noqa: F401  (a real install: test the real thing)

        real = True
    except ImportError:
        _recording_launch_modules(monkeypatch)
        real = False
    spec = importlib.util.spec_from_file_location("wifi_slam_launch", LAUNCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod, real


def _defaults(mod) -> dict[str, str]:
    config = {"params_file": ""}
    config.update({n: d for n, d, _ in mod.OTHER_ARGS})
    config.update({n: t for n, t, _ in mod.TOPIC_ARGS})
    return config


SHARE = str(REPO / "install" / "wifi_loop_closure" / "share" / "wifi_loop_closure")


def test_launch_description_declares_every_argument(monkeypatch):
    mod, real = _launch_module(monkeypatch)
    ld = mod.generate_launch_description()
    if real:
        assert len(ld.entities) > 3
        return
    (entities,) = ld.args
    declared = {
        e.args[0]: e.kwargs for e in entities if type(e).__name__ == "DeclareLaunchArgument"
    }
    assert {
        "params_file",
        "use_sim_time",
        "with_scanner",
        "odom_topic",
        "namespace",
        "log_level",
        "rviz",
        "lio_sam",
    } <= set(declared)
    assert declared["params_file"]["default_value"].endswith(
        "share/wifi_loop_closure/config/wifi_loop_closure.yaml"
    )
    assert Path(declared["params_file"]["default_value"]).is_file()
    # relative defaults: they resolve in the namespace (in the root one: /odom)
    assert declared["odom_topic"]["default_value"] == "odom"
    assert declared["namespace"]["default_value"] == ""
    assert type(entities[-1]).__name__ == "OpaqueFunction"


def test_launch_nodes_with_params_remappings_namespace_and_log_level(monkeypatch):
    mod, real = _launch_module(monkeypatch)
    if real:
        pytest.skip("launch_ros installed: its Node hides its arguments; covered above")
    config = dict(
        _defaults(mod),
        namespace="tiago",
        log_level="debug",
        odom_topic="/clins/odom",
        with_scanner="true",
    )
    nodes = mod.nodes(config, SHARE)
    assert [n.kwargs["executable"] for n in nodes] == [
        "scanner_node",
        "loop_closure_node",
        "backend_node",
    ]
    assert [n.kwargs["name"] for n in nodes] == ["scanner", "loop_closure", "backend"]
    for n in nodes:
        assert n.kwargs["namespace"] == "tiago"
        assert n.kwargs["ros_arguments"] == ["--log-level", "debug"]
        remapped = dict(n.kwargs["remappings"])
        assert remapped["odom"] == "/clins/odom"
        assert remapped["wifi_loop_closures"] == "wifi_loop_closures"
        # every remapped name is the one the nodes use (topics.relative), so the rule applies
        from wifi_loop_closure import topics

        used = {
            topics.relative(getattr(topics, n))
            for n in dir(topics)
            if n.isupper() and isinstance(getattr(topics, n), str)
        }
        assert set(remapped) <= used
        params_file, extra = n.kwargs["parameters"]
        assert Path(params_file).is_file()
        assert extra == {"use_sim_time": False}  # lio_sam empty: the params file decides
    # without with_scanner, no scanner; a bad flag or level is refused with its name
    assert "scanner_node" not in [n.kwargs["executable"] for n in mod.nodes(_defaults(mod), SHARE)]
    with pytest.raises(ValueError, match="rviz"):
        mod.nodes(dict(_defaults(mod), rviz="maybe"), SHARE)
    with pytest.raises(ValueError, match="log_level"):
        mod.nodes(dict(_defaults(mod), log_level="loud"), SHARE)


def test_launch_lio_sam_switch_comes_after_the_params_file(monkeypatch):
    """`lio_sam:=true` must win over the params file's ros.publish_lio_sam: false, so it is
    the last parameter source (ROS applies them in order, later ones override)."""
    mod, real = _launch_module(monkeypatch)
    if real:
        pytest.skip("launch_ros installed: its Node hides its arguments")
    for value, expected in (("true", True), ("false", False)):
        for n in mod.nodes(dict(_defaults(mod), lio_sam=value), SHARE):
            params_file, extra = n.kwargs["parameters"]
            assert extra["ros.publish_lio_sam"] is expected


def test_launch_rviz_opens_the_installed_config_in_the_namespace(monkeypatch):
    mod, real = _launch_module(monkeypatch)
    if real:
        pytest.skip("launch_ros installed: its Node hides its arguments")
    nodes = mod.nodes(dict(_defaults(mod), rviz="true", namespace="tiago"), SHARE)
    rviz = nodes[-1]
    assert rviz.kwargs["package"] == "rviz2" and rviz.kwargs["namespace"] == "tiago"
    flag, path = rviz.kwargs["arguments"]
    assert flag == "-d" and Path(path).is_file() and path.endswith("config/wifi_slam.rviz")
    assert "rviz2" not in [n.kwargs["package"] for n in mod.nodes(_defaults(mod), SHARE)]


@pytest.mark.timing
def test_all_in_one_runs_both_nodes_and_shuts_down_cleanly():
    dom = domain_id(50)
    proc = start_node(
        "wifi_slam", dom, "-r", "/odom:=/robot/odom", params={"ros.status_period_s": 0.2}
    )
    statuses: dict = {}
    paths: list = []
    try:
        with ros_context(dom) as ctx:
            node = rclpy.create_node("all_in_one_tester", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            odom = node.create_publisher(Odometry, "/robot/odom", qos.input_qos(500))
            fp = node.create_publisher(WifiFingerprint, topics.FINGERPRINT, qos.input_qos(100))
            for topic in (topics.LOOP_STATUS, topics.BACKEND_STATUS):
                node.create_subscription(
                    String,
                    topic,
                    lambda m: statuses.update({json.loads(m.data)["node"]: json.loads(m.data)}),
                    qos.latched_qos(),
                )
            node.create_subscription(PathMsg, topics.PATH, paths.append, qos.latched_qos())
            assert spin_until(
                ex,
                lambda: (
                    odom.get_subscription_count() >= 2  # both nodes
                    and fp.get_subscription_count() >= 1
                ),
                30,
            ), proc.stdout
            aps = [AccessPointReading(f"aa:bb:cc:dd:ee:{i:02x}", -50.0 - i) for i in range(5)]
            for k in range(101):
                m = Odometry()
                m.header.stamp = conv.ROS.time_at(10.0 + 0.1 * k)
                m.pose.pose = conv.ROS.pose(Pose2(0.1 * k, 0.0, math.radians(k)))
                odom.publish(m)
                if k % 20 == 10:
                    fp.publish(conv.ROS.fingerprint(ns_from_stamp(10.0 + 0.1 * k), aps, "test"))
                # paced like a sensor (the result must not depend on it: a fingerprint
                # taken before the odometry queued ahead of it waits for it)
                spin_for(ex, 0.01)
            assert spin_until(ex, lambda: paths and len(paths[-1].poses) == 5, 20), statuses
            assert spin_until(ex, lambda: {"/loop_closure", "/backend"} <= set(statuses), 10)
            last = paths[-1].poses[-1].pose.position
            assert (last.x, last.y) == pytest.approx((9.0, 0.0), abs=1e-6)  # no closure here
            node.destroy_node()
            ex.shutdown()
    finally:
        out = stop(proc)
    assert proc.returncode == 0, out
    assert "flushed: 0 more closures, 0 in total from 5 keyframes" in out


def test_all_in_one_help_needs_no_ros():
    out = subprocess.run(
        [sys.executable, "-m", "wifi_loop_closure.nodes.wifi_slam", "--help"],
        capture_output=True,
        text=True,
        timeout=scaled(30),
    )
    assert out.returncode == 0 and "--scanner" in out.stdout
