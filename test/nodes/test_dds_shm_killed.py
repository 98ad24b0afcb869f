"""A killed ROS process's Fast DDS shared-memory files: left behind, then removed by
wifi_loop_closure.dds_shm (the harness's guard against nodes that hang at start)."""

import os
import signal
import subprocess
import sys

from node_testutil import domain_id
from timing import scaled

from wifi_loop_closure.dds_shm import SHM_DIR, clean_stale, has_live_user

VICTIM = (
    "import rclpy, sys; rclpy.init(); node = rclpy.create_node('dds_shm_victim'); "
    "print('up', flush=True); sys.stdin.read()"
)


def _segments() -> set[str]:
    # A participant's own segment (16 hex digits); ports are shared with other live tests.
    return {n for n in os.listdir(SHM_DIR) if n.startswith("fastrtps_") and len(n) == 25}


def test_a_killed_participants_segment_is_removed():
    before = _segments()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id(0)))
    with subprocess.Popen(
        [sys.executable, "-c", VICTIM],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    ) as victim:
        assert victim.stdout is not None and victim.stdout.readline() == "up\n"
        mine = _segments() - before
        assert mine, "the participant made no shared-memory segment (transport off?)"
        assert all(has_live_user(SHM_DIR / f"{s}_el") for s in mine)
        clean_stale()
        assert mine & _segments(), "a live participant's segment was removed"
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=scaled(10))
    # Other tests' participants may have come and gone meanwhile: the victim's is the one
    # of those new segments that is still there with no live user.
    dead = {s for s in mine & _segments() if not has_live_user(SHM_DIR / f"{s}_el")}
    assert dead, "SIGKILL left nothing behind: the test shows nothing"
    clean_stale()
    assert not (dead & _segments())
