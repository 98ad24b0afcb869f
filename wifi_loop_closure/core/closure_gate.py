"""Closures that disagree with the odometry wait for a partner before they are published.

A closure whose correction is outside what the odometry can have drifted (its innovation's
chi-square against the closure's covariance plus the odometry's, with the run's odometry
scale lambda; core/odometry_consistency.py) is held. Two held closures whose corrections agree
through the odometry between their ends (pairwise consistency, as in PCM) confirm each other
and are both published: a real large drift is seen by every closure of the revisits after
it, a look-alike stays alone. Closures between sessions pass untouched (their odometry frames
are unrelated; the relocalisation consensus of the detector deals with them).

Published closures' innovations feed lambda, so the gate and the backend's odometry scale
(core/backend.py, same estimator and inputs) agree.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from .odometry_consistency import Innovation, OdometryConsistency, chi2_2dof_quantile
from .params import BackendParams
from .types import Keyframe, LoopClosure

log = logging.getLogger(__name__)


@dataclass
class _Held:
    closure: LoopClosure
    innovation: Innovation


class ClosureGate:
    """See the module docstring. `probability` 1 turns the gate off (lambda is still kept)."""

    def __init__(self, backend: BackendParams, probability: float, max_held: int = 256):
        self.consistency = OdometryConsistency(
            backend, backend.odom_noise_scale_prior, backend.odom_noise_scale == "adaptive"
        )
        self._threshold = chi2_2dof_quantile(probability)
        self._held: list[_Held] = []
        self._max_held = max_held
        self.held = 0  # closures held on arrival
        self.released = 0  # held closures published with a partner
        self.dropped = 0  # held closures dropped for room

    def add_keyframe(self, kf: Keyframe) -> None:
        self.consistency.add_keyframe(kf.id, kf.session, kf.pose, kf.travelled_distance_m)

    @property
    def waiting(self) -> int:
        return len(self._held)

    def admit(self, closures: list[LoopClosure], keyframes: list[Keyframe]) -> list[LoopClosure]:
        """The closures to publish now, of these new ones and of those held before."""
        out: list[LoopClosure] = []
        for c in closures:
            inn = self.consistency.innovation(c, keyframes[c.from_id].pose, keyframes[c.to_id].pose)
            if inn is None:
                out.append(c)
                continue
            lam = self.consistency.scale
            if inn.chi2(lam) <= self._threshold:
                self.consistency.accept(inn)
                out.append(c)
                continue
            partners = [
                h
                for h in self._held
                if self.consistency.pair_chi2(inn, h.innovation, lam) <= self._threshold
            ]
            if not partners:
                log.info(
                    "closure %d->%d held: %.1f m from the odometry, chi-square %.1f > %.1f "
                    "(odometry noise scale %.3g); published if a second one agrees",
                    c.from_id,
                    c.to_id,
                    float(np.hypot(*inn.d)),
                    inn.chi2(lam),
                    self._threshold,
                    lam,
                )
                self.held += 1
                self._held.append(_Held(c, inn))
                if len(self._held) > self._max_held:
                    self._held.pop(0)
                    self.dropped += 1
                continue
            log.info(
                "closure %d->%d confirms %d held closure(s): published together",
                c.from_id,
                c.to_id,
                len(partners),
            )
            for h in partners:
                self._held.remove(h)
                self.consistency.accept(h.innovation)
                out.append(h.closure)
                self.released += 1
            self.consistency.accept(inn)
            out.append(c)
        return out
