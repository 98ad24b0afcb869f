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


def _imports(path):
    """The absolute module names `path` imports; a relative import that climbs out of the core
    (`from .. import x`) is given as written, dots first."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level > 1:
                yield "." * node.level + (node.module or "")
            elif node.level == 0 and node.module:
                yield node.module


def _offenders(bad):
    return [f"{p.name}: {n}" for p in sorted(CORE.glob("*.py")) for n in _imports(p) if bad(n)]


def test_core_modules_import_no_ros():
    offenders = _offenders(lambda n: n.split(".")[0] in ROS_MODULES)
    assert not offenders, offenders
    assert len(list(CORE.glob("*.py"))) > 10


def test_core_imports_nothing_above_it():
    # The import graph runs one way: the scanner, the nodes, the evaluation and the registry
    # (wifi_loop_closure/params.py) import the core, never the reverse.
    def upward(name):
        top = name.split(".")[0]
        return name.startswith(".") or (
            top == "wifi_loop_closure" and not name.startswith("wifi_loop_closure.core")
        )

    offenders = _offenders(upward)
    assert not offenders, offenders
