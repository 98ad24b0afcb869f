"""The loop-closure node's map: loaded at start, relocalisation, and the services.

`ros.map_path` names a map file (core/map_store). At start, if it exists, its keyframes are
indexed by the detector as earlier sessions and its graph rebuilt, so this run is a new
session that relocalises by WiFi from its first keyframe on; if not, the run starts a new
map there. A map that cannot be used (corrupt, another version, incompatible parameters) is
logged as one error line and counted (`map_load_failed`); the node runs on without it.

The map needs the fingerprints (here) and the optimised graph (the backend's) together, so
this node keeps its own `PoseGraphBackend` over the same keyframes and closures as the
backend node: the same core code on the same input, so both place a new session alike. It is
also what tells this node that the session relocalised. Without `ros.map_path` there is no
map to save or relocalise in, and no such graph is kept: a second iSAM2 beside the backend
node's was most of this node's memory growth over a long session (its Bayes tree fills in
faster than the keyframes come).

Services (std_srvs/Trigger), relative to the node (`/loop_closure/save_map` by default):
  ~/save_map  write the map (all sessions that relocalised, one graph) to ros.map_path
  ~/flush     verify what still waits and publish it (as a message on the flush topic does)
  ~/reset     start a new session and keep the map: the next keyframes have no odometry link
              to the previous ones and relocalise like a robot switched on again
Topic: wifi_loop_closure/relocalisation (geometry_msgs/PoseWithCovarianceStamped, the shape
of /initialpose), the session's latest keyframe in the map frame when it relocalised.
Topic: wifi_loop_closure/relocalisation_tentative (the same type, not latched), each placement
that passes every test before it is confirmed, with the fit's covariance widened by
relocalisation.tentative_sigma_floor_m: a robot may use it as a wide prior early, but it is
not confirmed (a building's look-alike places can put it far off; docs/maps.md). Kept off
the relocalisation topic, so a consumer wired to /initialpose gets confirmed poses only.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from std_srvs.srv import Trigger

from wifi_loop_closure import topics
from wifi_loop_closure.core.backend import PoseGraphBackend, Relocalisation
from wifi_loop_closure.core.detector import LoopClosureDetector
from wifi_loop_closure.core.keyframer import Keyframer
from wifi_loop_closure.core.map_builder import build_map
from wifi_loop_closure.core.map_store import MapError, WifiMap, load_map, save_map
from wifi_loop_closure.core.planar import covariance6_from_3
from wifi_loop_closure.core.relocaliser import Tentative
from wifi_loop_closure.core.types import Keyframe, LoopClosure
from wifi_loop_closure.params import Config

from . import qos
from .conversions import ROS

if TYPE_CHECKING:  # pragma: no cover
    from rclpy.node import Node


class MapServices:
    def __init__(self, node: Node, cfg: Config):
        self.node = node
        self.cfg = cfg
        self.path = cfg["ros.map_path"]
        self.counts: dict[str, int] = {}
        self.prior: WifiMap | None = None
        log = node.get_logger()
        if self.path and Path(self.path).exists():
            try:
                self.prior = load_map(self.path, cfg)
                log.info(
                    f"map {self.path}: {len(self.prior)} keyframes in "
                    f"{len(self.prior.sessions)} sessions; this run is session "
                    f"{self.prior.next_session} and relocalises in it"
                )
                self.counts["map_keyframes"] = len(self.prior)
            except MapError as exc:
                log.error(f"{exc}; running without it")
                self.counts["map_load_failed"] = 1
        elif self.path:
            log.info(f"map {self.path} does not exist yet: a new map, written by ~/save_map")
        self.backend: PoseGraphBackend | None = None
        if self.prior is not None:
            self.backend = PoseGraphBackend.from_map(cfg.section("backend"), self.prior)
        elif self.path:
            self.backend = PoseGraphBackend(cfg.section("backend"))
        self._seen_relocalisations = 0
        self.relocalisations: list[Relocalisation] = []
        self._pub = node.create_publisher(
            PoseWithCovarianceStamped, topics.relative(topics.RELOCALISATION), qos.latched_qos()
        )
        self._tentative_pub = node.create_publisher(
            PoseWithCovarianceStamped,
            topics.relative(topics.RELOCALISATION_TENTATIVE),
            qos.default_qos(),
        )
        self._callbacks: dict[str, object] = {}
        for name in ("save_map", "flush", "reset"):
            node.create_service(Trigger, f"~/{name}", getattr(self, f"_srv_{name}"))

    # --- what the node builds with the map --------------------------------------------------
    def keyframer(self) -> Keyframer:
        if self.prior is None:
            return Keyframer.from_config(self.cfg)
        return Keyframer.from_config(
            self.cfg, first_id=len(self.prior), session=self.prior.next_session
        )

    def detector(self) -> LoopClosureDetector:
        det = LoopClosureDetector(self.cfg)
        if self.prior is not None:
            det.load_map(self.prior)
        return det

    def on_keyframe(self, kf: Keyframe) -> None:
        if self.backend is not None:
            self.backend.add_keyframe(kf)

    def on_closure(self, lc: LoopClosure) -> None:
        if self.backend is None:
            return
        self.backend.add_loop_closure(lc)
        new = self.backend.relocalisations[self._seen_relocalisations :]
        self._seen_relocalisations = len(self.backend.relocalisations)
        for r in new:
            self._announce(r)

    def _announce(self, r: Relocalisation) -> None:
        self.relocalisations.append(r)
        self.counts["relocalisations"] = self.counts.get("relocalisations", 0) + 1
        msg = PoseWithCovarianceStamped()
        msg.header.stamp = ROS.time_at(r.stamp)
        msg.header.frame_id = self.cfg["ros.map_frame"]
        msg.pose.pose = ROS.pose(r.pose)
        cov = np.asarray(r.covariance, dtype=float)
        msg.pose.covariance = [float(v) for v in covariance6_from_3(cov).ravel()]
        self._pub.publish(msg)
        self.node.get_logger().info(
            f"relocalised: session {r.session} is at ({r.pose.x:.2f}, {r.pose.y:.2f}) m, "
            f"{math.degrees(r.pose.yaw):.1f} deg in the map frame after {r.travelled_m:.1f} m "
            f"(closure {r.closure.from_id} -> {r.closure.to_id}, sigma_xy "
            f"{math.sqrt(max(cov[0, 0], cov[1, 1])):.2f} m)"
        )

    def on_tentative(self, t: Tentative) -> None:
        """Publish a placement not yet confirmed (see the module docstring)."""
        self.counts["tentative_placements"] = self.counts.get("tentative_placements", 0) + 1
        msg = PoseWithCovarianceStamped()
        msg.header.stamp = ROS.time_at(t.stamp)
        msg.header.frame_id = self.cfg["ros.map_frame"]
        msg.pose.pose = ROS.pose(t.pose)
        msg.pose.covariance = [float(v) for v in covariance6_from_3(t.covariance).ravel()]
        self._tentative_pub.publish(msg)
        if self.counts["tentative_placements"] == 1:
            self.node.get_logger().info(
                f"tentative placement: ({t.pose.x:.2f}, {t.pose.y:.2f}) m, "
                f"{math.degrees(t.pose.yaw):.1f} deg in the map frame, sigma "
                f"{t.sigma_m:.2f} m (not yet confirmed)"
            )

    # --- services ---------------------------------------------------------------------------
    def set_handlers(self, flush, reset, keyframes) -> None:
        """The node's flush() and reset(), and a callable returning this run's keyframes."""
        self._callbacks = {"flush": flush, "reset": reset, "keyframes": keyframes}

    def save(self) -> tuple[bool, str]:
        if not self.path:
            return False, "no map path: set ros.map_path"
        kfs = (list(self.prior.keyframes) if self.prior else []) + list(
            self._callbacks["keyframes"]()
        )
        if not kfs:
            return False, "nothing to save: no keyframes yet"
        n_prior = len(self.prior) if self.prior else 0
        gt = None
        if self.prior is not None and self.prior.ground_truth is not None:
            gt = np.full((len(kfs), 3), np.nan)  # live sessions have no ground truth
            gt[:n_prior] = self.prior.ground_truth
        sources = {
            **(self.prior.sources if self.prior else {}),
            **{k.session: "live" for k in kfs[n_prior:]},
        }
        assert self.backend is not None  # kept whenever there is a map path
        try:
            wmap = build_map(kfs, self.backend, self.cfg.as_dict(), gt, sources)
            save_map(self.path, wmap)
        except (MapError, OSError) as exc:
            self.counts["map_save_failed"] = self.counts.get("map_save_failed", 0) + 1
            return False, f"map not saved: {exc}"
        self.counts["map_saves"] = self.counts.get("map_saves", 0) + 1
        left = len(kfs) - len(wmap)
        note = f"; {left} keyframes of sessions that never relocalised left out" if left else ""
        return (
            True,
            f"saved {len(wmap)} keyframes in {len(wmap.sessions)} sessions to {self.path}{note}",
        )

    def _srv_save_map(self, _req, resp):
        resp.success, resp.message = self.save()
        log = self.node.get_logger()
        (log.info if resp.success else log.error)(f"~/save_map: {resp.message}")
        return resp

    def _srv_flush(self, _req, resp):
        out = self._callbacks["flush"]()
        resp.success, resp.message = True, f"flushed: {len(out)} more closures"
        return resp

    def _srv_reset(self, _req, resp):
        session = self._callbacks["reset"]()
        resp.success = True
        resp.message = f"session {session} started; the map is kept"
        self.node.get_logger().info(f"~/reset: {resp.message}")
        return resp
