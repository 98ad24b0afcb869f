"""Spin nodes until SIGINT/SIGTERM, then let each finish its work before ROS shuts down.

rclpy's own signal handler shuts the context down at once, so a node could no longer publish
what it still holds (the loop-closure node's last half-window). Here rclpy installs no
handler; SIGINT/SIGTERM set a flag, the spin loop (short timeouts, so it notices) stops,
each node's `finish()` runs while the context is still valid, and only then ROS shuts down.
The flag is set up before the nodes are built: building them can take seconds on a loaded
machine (imports, a scanner thread that already publishes), and a signal in that window must
also end in a clean finish, not a KeyboardInterrupt.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence

import rclpy
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from wifi_loop_closure.core.params import ParameterError


def init(argv: Sequence[str] | None = None) -> list[str]:
    """rclpy.init without its signal handlers; returns argv without the ROS arguments."""
    argv = list(sys.argv if argv is None else argv)
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    return remove_ros_args(argv)


@contextlib.contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[threading.Event]:
    """SIGINT/SIGTERM set `stop` while inside (main thread only: elsewhere Python has no
    signal handlers); the previous handlers come back at the end."""
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda *_: stop.set())
    try:
        yield stop
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def spin(
    nodes: Sequence[Node], multithreaded: bool = False, stop: threading.Event | None = None
) -> None:
    """Spin until a signal (or `stop`), then call each node's `finish()` and destroy it."""
    with stop_on_signals(stop or threading.Event()) as stop:
        _spin(nodes, multithreaded, stop)


def _spin(nodes: Sequence[Node], multithreaded: bool, stop: threading.Event) -> None:
    executor = MultiThreadedExecutor() if multithreaded else SingleThreadedExecutor()
    for n in nodes:
        executor.add_node(n)
    try:
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        for n in nodes:
            finish = getattr(n, "finish", None)
            if callable(finish):
                try:
                    finish()
                except Exception as exc:  # noqa: BLE001 - never lose the other nodes' finish
                    n.get_logger().error(f"finish failed: {exc!r}")
        executor.shutdown()
        for n in nodes:
            n.destroy_node()


def main_for(
    make_nodes: Callable[[list[str]], Sequence[Node]],
    argv: Sequence[str] | None = None,
    multithreaded: bool = False,
) -> int:
    """Console-script body: init, build nodes (a ParameterError is one clear line), spin."""
    with stop_on_signals(threading.Event()) as stop:
        args = init(argv)
        try:
            try:
                nodes = make_nodes(args)
            except ParameterError as exc:
                print(f"{args[0] if args else 'node'}: parameter error: {exc}", file=sys.stderr)
                return 2
            spin(nodes, multithreaded=multithreaded, stop=stop)  # at once if a signal came
            return 0
        finally:
            if rclpy.ok():
                rclpy.shutdown()
