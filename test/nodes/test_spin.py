"""nodes/spin.py: a signal while the nodes are still being built (seconds on a loaded machine,
with a scanner thread already publishing) ends in the same clean finish as one while they
spin, never in a KeyboardInterrupt."""

import os
import signal

import pytest

pytest.importorskip("rclpy")

import rclpy

from wifi_loop_closure.nodes import spin


class _Node(rclpy.node.Node):
    def __init__(self):
        super().__init__("spin_tester")
        self.finished = False

    def finish(self):
        self.finished = True


def test_a_signal_while_the_nodes_are_built_finishes_them_cleanly():
    built = []

    def make_nodes(_args):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C before the spin loop exists
        built.append(_Node())
        return built

    before = signal.getsignal(signal.SIGINT)
    assert spin.main_for(make_nodes, ["spin_tester"]) == 0
    assert built and built[0].finished
    assert not rclpy.ok()
    assert signal.getsignal(signal.SIGINT) is before  # the caller's handler is back
