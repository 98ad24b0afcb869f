"""The registry (wifi_loop_closure/params.py) and the sections it assembles run without ROS:
`wifi-lc process` reads params files through them where ROS is not installed."""

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROS = ("rclpy", "rcl_interfaces", "std_msgs", "nav_msgs", "geometry_msgs", "tf2_ros", "rosbags")

# Every ROS module made unimportable, then the registry loaded and one section of each owner
# built; the modules it pulled in are printed.
SCRIPT = f"""
import sys
for name in {ROS!r}:
    sys.modules[name] = None  # import raises ImportError
from wifi_loop_closure.params import Config, load_config
cfg = load_config("config/wifi_loop_closure.yaml")
for s in ("backend", "scanner", "ros", "evaluation"):
    cfg.section(s)
print(" ".join(sorted(m for m in sys.modules if m.startswith("wifi_loop_closure"))))
"""


def test_the_registry_loads_without_ros():
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    loaded = out.stdout.split()
    assert "wifi_loop_closure.nodes.params" in loaded
    # of the nodes, only their ROS-free parameter module
    assert [m for m in loaded if m.startswith("wifi_loop_closure.nodes.")] == [
        "wifi_loop_closure.nodes.params"
    ]
