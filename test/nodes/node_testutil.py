"""Helpers for the node tests: a private rclpy context on its own domain, bounded spinning.

Every deadline here is scaled (test/timing.py): a test spins until the event it needs, and the
deadline only bounds how long a broken run takes to fail."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import rclpy
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from std_msgs.msg import String
from timing import scaled

from wifi_loop_closure import topics
from wifi_loop_closure.core.messages import ns_from_stamp
from wifi_loop_closure.core.types import AccessPointReading, Pose2
from wifi_loop_closure.nodes.conversions import ROS
from wifi_loop_closure.nodes.qos import FINGERPRINT_DEPTH, ODOM_DEPTH, input_qos, latched_qos

_HELD: dict[int, tuple[int, int]] = {}  # offset -> (domain, fd of its lock)


def domain_id(offset: int) -> int:
    """A ROS_DOMAIN_ID for one test: 110..209, clear of the run-wide ids 1..100 that
    conftest/Makefile use (Fast DDS allows up to 232). It starts from a guess from the pid and
    a per-test offset and is claimed with an flock on /tmp/wlc-ros-domain-N.lock until the
    test ends (test/conftest.py releases it), so test runs of other checkouts on the same
    machine never share it: under load a guess alone collided, and one test received another
    run's fingerprints."""
    if offset in _HELD:
        return _HELD[offset][0]
    taken = {d for d, _fd in _HELD.values()}
    start = (os.getpid() * 7 + offset) % 100
    for k in range(100):
        d = 110 + (start + k) % 100
        if d in taken:
            continue
        fd = os.open(f"/tmp/wlc-ros-domain-{d}.lock", os.O_CREAT | os.O_RDWR, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        _HELD[offset] = (d, fd)
        return d
    raise RuntimeError("no free ROS domain id in 110..209: too many test runs at once")


def release_domains() -> None:
    """End of a test: its domains are free for other runs again."""
    for _d, fd in _HELD.values():
        os.close(fd)  # closing drops the flock
    _HELD.clear()


@contextlib.contextmanager
def ros_context(domain: int, args: list[str] | None = None) -> Iterator[Context]:
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain, args=args)
    try:
        yield ctx
    finally:
        rclpy.shutdown(context=ctx)


def spin_until(
    executor: SingleThreadedExecutor, done: Callable[[], bool], timeout_s: float
) -> bool:
    """Spin until `done()`, at most scaled(timeout_s); whether it became true."""
    deadline = time.monotonic() + scaled(timeout_s)
    while time.monotonic() < deadline:
        if done():
            return True
        executor.spin_once(timeout_sec=0.05)
    return done()


def spin_while_progressing(
    executor: SingleThreadedExecutor,
    done: Callable[[], bool],
    progress: Callable[[], object],
    stall_s: float,
) -> bool:
    """Spin until `done()`, for as long as `progress()` keeps changing: fail only after
    scaled(stall_s) without any change. A consumer that works through a backlog slowly (a
    starved node) is waited for; one that stopped is not."""
    last = progress()
    deadline = time.monotonic() + scaled(stall_s)
    while time.monotonic() < deadline:
        if done():
            return True
        executor.spin_once(timeout_sec=0.05)
        now = progress()
        if now != last:
            last, deadline = now, time.monotonic() + scaled(stall_s)
    return done()


def spin_for(executor: SingleThreadedExecutor, seconds: float) -> None:
    """Spin for `seconds` (not scaled): pacing, never a wait for a result."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)


def dies_with_test(cmd: list[str]) -> list[str]:
    """`cmd` under `setpriv --pdeathsig TERM` where util-linux has it: if pytest itself is
    killed (CI's timeout, a Ctrl-C in the wrong place), its nodes get SIGTERM instead of living
    on as orphans on a domain whose lock is already released, where a later test would meet
    them. setpriv execs the command, so the pid (and every signal a test sends) is the node's.
    The signal is armed once setpriv runs, a few milliseconds after the start."""
    setpriv = shutil.which("setpriv")
    if setpriv is None or not sys.platform.startswith("linux"):
        return cmd
    return [setpriv, "--pdeathsig", "TERM", "--", *cmd]


def stop(proc: subprocess.Popen, timeout_s: float = 20.0) -> str | None:
    """SIGINT (a node then flushes and exits 0), wait at most scaled(timeout_s), kill if it
    hangs; its output, if piped."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=scaled(timeout_s))
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


def start_node(
    executable: str,
    domain: int,
    *ros_args: str,
    params: Mapping[str, object] | None = None,
    env: Mapping[str, str] | None = None,
    log: IO[str] | None = None,
    before_ros_args: tuple[str, ...] = (),
) -> subprocess.Popen:
    """`python -m wifi_loop_closure.nodes.<executable> <before_ros_args> --ros-args <ros_args>
    -p k:=v ...` on its own domain. The -p come last because a -p before --params-file is
    overridden by the file. Output (unbuffered) goes to `log`, else to a text pipe that `stop`
    returns."""
    cmd = [sys.executable, "-m", f"wifi_loop_closure.nodes.{executable}", *before_ros_args]
    cmd += ["--ros-args", *ros_args]
    for name, value in (params or {}).items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        cmd += ["-p", f"{name}:={text}"]
    full_env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1", **(env or {}))
    return subprocess.Popen(
        dies_with_test(cmd),
        env=full_env,
        stdout=log if log is not None else subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


@dataclass
class Probe:
    """The test's own node on the domain of the node under test, and its executor."""

    node: Node
    ex: SingleThreadedExecutor

    def collect(self, msg_type: type, topic: str, qos: QoSProfile | int) -> list:
        """Every message on `topic`, in arrival order."""
        got: list = []
        self.node.create_subscription(msg_type, topic, got.append, qos)
        return got

    def status(self, topic: str) -> dict:
        """The newest JSON status (std_msgs/String, latched) on `topic`, kept up to date."""
        latest: dict = {}
        self.node.create_subscription(
            String, topic, lambda m: latest.update(json.loads(m.data)), latched_qos()
        )
        return latest

    def spin_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        return spin_until(self.ex, done, timeout_s)

    def spin_for(self, seconds: float) -> None:
        spin_for(self.ex, seconds)


@contextlib.contextmanager
def probe(domain: int, name: str) -> Iterator[Probe]:
    """A private context on `domain` with one node `name`, torn down at the end."""
    with ros_context(domain) as ctx:
        node = rclpy.create_node(name, context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        try:
            yield Probe(node, ex)
        finally:
            node.destroy_node()
            ex.shutdown()


def loop_closure_inputs(t: Probe, odom_topic: str = topics.ODOM) -> tuple[Publisher, Publisher]:
    """Publishers of the loop-closure node's inputs (odometry, fingerprints), with its QoS."""
    from wifi_loop_closure_msgs.msg import WifiFingerprint  # built by colcon; tests skip without

    odom = t.node.create_publisher(Odometry, odom_topic, input_qos(ODOM_DEPTH))
    fp = t.node.create_publisher(WifiFingerprint, topics.FINGERPRINT, input_qos(FINGERPRINT_DEPTH))
    return odom, fp


# four access points, for tests that need a valid fingerprint and don't care which
READINGS = [AccessPointReading(f"aa:bb:cc:dd:ee:{i:02x}", -45.0 - 5 * i) for i in range(4)]


def odom_msg(stamp: float, x: float, yaw: float = 0.0) -> Odometry:
    """nav_msgs/Odometry at (x, 0, yaw) in frame odom, stamped `stamp` (s)."""
    m = Odometry()
    m.header.stamp = ROS.time_at(stamp)
    m.header.frame_id = "odom"
    m.pose.pose = ROS.pose(Pose2(x, 0.0, yaw))
    return m


def fingerprint_msg(stamp: float, readings=READINGS):
    """A WifiFingerprint of `readings` stamped `stamp` (s), source "test", frame "wifi"."""
    return ROS.fingerprint(ns_from_stamp(stamp), readings, "test", "wifi")


def connect_to_loop_closure_node(
    pr: Probe, timeout_s: float = 30.0
) -> tuple[Publisher, Publisher, dict]:
    """Publishers of the loop-closure node's inputs and its status (kept up to date), once
    the node has subscribed to both inputs and reported (it is up)."""
    odom, fp = loop_closure_inputs(pr)
    status = pr.status(topics.LOOP_STATUS)
    up = pr.spin_until(
        lambda: odom.get_subscription_count() > 0 and fp.get_subscription_count() > 0 and status,
        timeout_s,
    )
    assert up, "loop_closure_node did not come up"
    return odom, fp, status


def wifi_lc(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """`wifi-lc ARGS` (the CLI, as a module), checked, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "wifi_loop_closure.cli.main", *args],
        check=True,
        timeout=scaled(timeout_s),
        capture_output=True,
    )


def start_nodes_with_params_file(
    domain: int, params_file: Path, log_dir: Path
) -> tuple[dict[str, subprocess.Popen], dict[str, IO[str]]]:
    """The loop-closure and backend nodes on `domain`, reading `params_file`, with sim time;
    each one's output in log_dir/<loop|backend>.log (see `stop_nodes`)."""
    logs = {name: open(log_dir / f"{name}.log", "w+") for name in ("loop", "backend")}
    procs = {
        name: start_node(
            module,
            domain,
            "--params-file",
            str(params_file),
            params={"use_sim_time": True},
            log=logs[name],
        )
        for name, module in (("loop", "loop_closure_node"), ("backend", "backend_node"))
    }
    return procs, logs


def stop_nodes(
    procs: Mapping[str, subprocess.Popen], logs: Mapping[str, IO[str]]
) -> tuple[dict[str, int | None], dict[str, str]]:
    """Stop every node (as `stop`); their exit codes and their whole logs, by name."""
    for p in procs.values():
        stop(p)
    text = {}
    for name, f in logs.items():
        f.seek(0)
        text[name] = f.read()
        f.close()
    return {name: p.returncode for name, p in procs.items()}, text


def log_tails(logs: Mapping[str, IO[str]], n: int = 40) -> dict[str, list[str]]:
    """The last lines of each node's log so far, for a failure message."""
    out = {}
    for name, f in logs.items():
        f.flush()
        f.seek(0)
        out[name] = f.read().splitlines()[-n:]
        f.seek(0, 2)
    return out


def start_wifi_lc(domain: int, *args: str) -> subprocess.Popen:
    """`wifi-lc ARGS` in the background on `domain`, stdout and stderr piped (text)."""
    return subprocess.Popen(
        dies_with_test([sys.executable, "-m", "wifi_loop_closure.cli.main", *args]),
        env=dict(os.environ, ROS_DOMAIN_ID=str(domain)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def start_replay(bag: Path, domain: int, rate: float, wait_s: float = 30.0) -> subprocess.Popen:
    """`wifi-lc replay BAG` of odometry and fingerprints onto `domain` at `rate`, once the
    nodes subscribe (at most scaled(wait_s)); its JSON summary is the last stderr line."""
    return start_wifi_lc(
        domain,
        "replay",
        str(bag),
        "--rate",
        str(rate),
        "--topics",
        topics.ODOM,
        topics.FINGERPRINT,
        "--wait-for-subscribers",
        str(scaled(wait_s)),
        # both inputs matched (not only the first: under strace the fingerprints' subscriber
        # came later and the replay started without it), then time for the nodes to discover
        # the replay's writers in turn
        "--wait-topics",
        topics.ODOM,
        topics.FINGERPRINT,
        "--settle",
        str(scaled(2)),
        "--drain-timeout",
        str(scaled(60)),
    )
