"""The nodes' own parameters (`ros.*`: their I/O), and which executable declares which
parameters of the other sections.

ROS-free, so that the offline pipeline reads a params file as the nodes do
(wifi_loop_closure.params.load_config_as_nodes). Topic names are not parameters: standard
ROS remapping renames them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from wifi_loop_closure.core.params import Param, Section, param
from wifi_loop_closure.scanner.params import ScannerParams

# The executables, by the name their node has.
SCANNER = "scanner"
LOOP = "loop_closure"
BACKEND = "backend"

# Which executables declare the parameters of a section, or one parameter (which then
# overrides its section). ros.* parameters name theirs where they are declared, below.
DECLARED_BY: dict[str, tuple[str, ...]] = {
    "fingerprint": (LOOP,),
    "fingerprint.min_rssi_dbm": (LOOP, SCANNER),
    "fingerprint.max_age_s": (LOOP, SCANNER),
    "similarity": (LOOP,),
    "keyframes": (LOOP,),
    "detection": (LOOP,),
    "verification": (LOOP,),
    "relocalisation": (LOOP,),
    "evaluation": (),
    "backend": (BACKEND,),
    "scanner": (SCANNER,),
}

# Offline, a parameter takes the value that the first of these that declares it reads from a
# params file; parameters no node declares (evaluation.*) are read as the loop-closure node
# would read them.
OFFLINE_READER_ORDER = (LOOP, BACKEND, SCANNER)


def declared_by(p: Param) -> tuple[str, ...]:
    """The executables that declare `p`."""
    if p.nodes:
        return p.nodes
    return DECLARED_BY.get(p.name, DECLARED_BY[p.section])


def reader_node(p: Param) -> str:
    """The node (named after its executable) whose value of `p` the offline pipeline uses."""
    return next((n for n in OFFLINE_READER_ORDER if n in p.nodes), LOOP)


@dataclass(frozen=True)
class RosParams(Section):
    NAME: ClassVar[str] = "ros"

    odom_type: str = param(
        "odometry",
        "Message type on the odometry topic (/odom): nav_msgs/Odometry, "
        "geometry_msgs/PoseStamped or geometry_msgs/PoseWithCovarianceStamped.",
        choices=("odometry", "pose_stamped", "pose_with_covariance_stamped"),
        nodes=(LOOP, BACKEND),
    )
    input_reliability: str = param(
        "reliable",
        "QoS reliability of the odometry and fingerprint subscriptions; best_effort also "
        "matches sensor-data publishers, but may lose messages.",
        choices=("reliable", "best_effort"),
        nodes=(LOOP, BACKEND),
    )
    odom_frame: str = param(
        "odom",
        "Odometry frame, used where an input message has an empty header.frame_id.",
        nodes=(LOOP, BACKEND),
    )
    map_frame: str = param(
        "map",
        "Frame of the corrected path and pose (parent of map->odom).",
        nodes=(BACKEND,),
    )
    publish_markers: bool = param(
        True,
        "Publish keyframes and loop-closure edges as a MarkerArray for RViz (at most 1 "
        "Hz): the loop-closure node in the odometry frame as detected, the backend the "
        "optimised ones in the map frame.",
        nodes=(LOOP, BACKEND),
    )
    publish_lio_sam: bool = param(
        False,
        "Also publish each closure as [t_current, t_previous] on "
        "lio_loop/loop_closure_detection (LIO-SAM's external loop-closure topic).",
        nodes=(LOOP,),
    )
    publish_tf: bool = param(
        True,
        "Broadcast map->odom on /tf (only where tf2_ros imports, i.e. a real ROS install).",
        nodes=(BACKEND,),
    )
    tf_rate_hz: float = param(
        20.0,
        "Rate at which map->odom is broadcast, whether or not odometry or keyframes "
        "arrive (as slam_toolbox does) (Hz).",
        0.1,
        1000.0,
        nodes=(BACKEND,),
    )
    path_period_s: float = param(
        1.0,
        "The optimised path (wifi_loop_closure/path) is republished at most this often "
        "after keyframes and closures change it, and then within this period of the latest "
        "change, and no sooner than 10x the time the last one took to build (it holds every "
        "keyframe). 0: after every change (s).",
        0.0,
        3600.0,
        nodes=(BACKEND,),
    )
    backend_flush_period_s: float = param(
        0.5,
        "The backend node hands iSAM2 a closure at once, unless its last update was less "
        "than this long ago (a backlog: closures then wait together for the next one), and "
        "what waits for the core's next update (backend.update_every_keyframes) at least "
        "this often: a closure reaches map->odom within this time (s).",
        0.01,
        3600.0,
        nodes=(BACKEND,),
    )
    tf_future_dating_s: float = param(
        0.2,
        "map->odom is stamped this far after the node clock's now, so that lookups of the"
        " latest sensor data between two broadcasts need no extrapolation (slam_toolbox's"
        " transform_timeout) (s).",
        0.0,
        10.0,
        nodes=(BACKEND,),
    )
    odom_timeout_s: float = param(
        1.0,
        "Odometry silent for longer than this is a condition on /diagnostics and in the "
        "status JSON: ERROR in the loop-closure node (no keyframes can be made), WARN in "
        "the backend (no corrected pose); OK again with the next message (s).",
        0.01,
        3600.0,
        nodes=(LOOP, BACKEND),
    )
    expected_scan_period_s: float = param(
        ScannerParams.period_s,  # the scanner's default period
        "How often fingerprints are expected (s): the scanner's scanner.period_s, or your"
        " source's period (nmcli rescans about every 10 s).",
        0.01,
        3600.0,
        nodes=(LOOP,),
    )
    fingerprint_timeout_periods: float = param(
        3.0,
        "Fingerprints silent for more than this many expected scan periods are a WARN "
        "condition on /diagnostics and in the status JSON; OK again with the next one.",
        1.0,
        1000.0,
        nodes=(LOOP,),
    )
    map_path: str = param(
        "",
        "Map file (SQLite, docs/maps.md): loaded at start if it exists (a new session "
        "relocalises in it by WiFi), written by ~/save_map. Empty: no map; ~/save_map "
        "refuses.",
        nodes=(LOOP, BACKEND),
    )
    status_period_s: float = param(
        1.0,
        "Period of the status (JSON) and /diagnostics messages with the skip counters (s).",
        0.1,
        3600.0,
        nodes=(LOOP, BACKEND, SCANNER),
    )
