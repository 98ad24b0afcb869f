"""Helpers shared by the loader tests."""

import numpy as np

from wifi_loop_closure.core.events import FingerprintEvent, GroundTruthEvent, OdometryEvent


def split_events(loader):
    """A loader's events, and its odometry and ground truth as (stamp, x, y, yaw) rows, and
    its fingerprints."""
    ev = list(loader)
    odo = np.array(
        [
            [e.stamp, e.sample.x, e.sample.y, e.sample.yaw]
            for e in ev
            if isinstance(e, OdometryEvent)
        ]
    )
    gt = np.array(
        [[e.stamp, e.pose.x, e.pose.y, e.pose.yaw] for e in ev if isinstance(e, GroundTruthEvent)]
    )
    return ev, odo, gt, [e for e in ev if isinstance(e, FingerprintEvent)]
