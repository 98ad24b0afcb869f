"""The QoS of each topic, in one place (topic names: wifi_loop_closure/topics.py).

Why these choices:
- Inputs (odometry, fingerprints): reliable by default, volatile. Every fingerprint is a
  possible keyframe and odometry gaps refuse interpolation, so losing messages changes the
  result; the depths absorb a callback that is busy verifying a candidate, or a node that
  falls behind for a while on a busy machine: odometry at 200 Hz for 100 s (a 10x replay on
  a 2-core machine at load 12 overflowed 5000, i.e. 25 s), ~15 MB at most and nothing
  allocated until a backlog exists; fingerprints 1000, as many as the keyframer lets wait for
  their odometry (keyframes.max_waiting_fingerprints). Latency grows, nothing is lost; what
  a longer stall still overflows is counted from the publishers' sequence numbers.
  `ros.input_reliability: best_effort` matches best-effort (sensor-data) publishers too, at
  the price of possible loss.
- Keyframes and loop closures: reliable + transient_local with a deep history, so a backend
  or another SLAM stack that starts late still receives what was published before it
  joined (closures are rare; keyframes come at the scan rate, ~1 Hz).
- Path and markers: reliable + transient_local, depth 1: only the latest state matters,
  and RViz opened later still shows it.
- Corrected odometry, LIO-SAM loop topic, /diagnostics: reliable, volatile, ordinary depth.
- Status: reliable + transient_local, depth 1 (a latched JSON string).
- /clock (replay): best effort, depth 1, as `ros2 bag play --clock` (rclpy's time source
  subscribes best effort).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

ODOM_DEPTH = 20000
FINGERPRINT_DEPTH = 1000
HISTORY_DEPTH = 1000  # keyframes, loop closures: late joiners get this many


def _profile(depth: int, reliable: bool = True, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def input_qos(depth: int, reliability: str = "reliable") -> QoSProfile:
    """Odometry and fingerprint subscriptions (and the scanner's publisher)."""
    return _profile(depth, reliable=(reliability != "best_effort"))


def history_qos() -> QoSProfile:
    """Keyframes and loop closures: every message matters, late joiners get the history."""
    return _profile(HISTORY_DEPTH, latched=True)


def latched_qos() -> QoSProfile:
    """Path, markers, status: the latest state, kept for late joiners."""
    return _profile(1, latched=True)


def default_qos(depth: int = 10) -> QoSProfile:
    return _profile(depth)


def clock_qos() -> QoSProfile:
    return _profile(1, reliable=False)


def replay_qos(depth: int) -> QoSProfile:
    """Replayed topics: reliable, so a subscriber that keeps up loses nothing."""
    return _profile(depth)
