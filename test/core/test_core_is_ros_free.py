"""The core imports no ROS: the nodes, the offline pipeline and the benchmarks share it, and it
must run where ROS is not installed."""

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[2] / "wifi_loop_closure" / "core"
ROS_MODULES = (
    "rclpy",
    "rosidl",
    "rcl_interfaces",
    "builtin_interfaces",
    "std_msgs",
    "geometry_msgs",
    "nav_msgs",
    "sensor_msgs",
    "visualization_msgs",
    "wifi_loop_closure_msgs",
    "tf2_ros",
    "launch",
    "rosbags",
)


def test_core_modules_import_no_ros():
    offenders = []
    for path in sorted(CORE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [f"{path.name}: {n}" for n in names if n.split(".")[0] in ROS_MODULES]
    assert not offenders, offenders
    assert len(list(CORE.glob("*.py"))) > 10


def test_core_imports_nothing_above_it():
    # The import graph runs one way: the scanner, the nodes, the evaluation and the registry
    # (wifi_loop_closure/params.py) import the core, never the reverse.
    offenders = []
    for path in sorted(CORE.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level > 1:
                    names = ["." * node.level + (node.module or "")]
                elif node.level == 0 and node.module:
                    names = [node.module]
            offenders += [
                f"{path.name}: {n}"
                for n in names
                if n.startswith(".")
                or (
                    n.split(".")[0] == "wifi_loop_closure"
                    and not n.startswith("wifi_loop_closure.core")
                )
            ]
    assert not offenders, offenders
