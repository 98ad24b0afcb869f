"""Offline re-solves of a finished pose graph that keep outlier closures out.

Two ways, compared against the online iSAM2 with a Cauchy kernel (core/backend.py) in
bench/robust_backends.py and docs/method.md:

- **PCM** (pairwise consistent measurement set maximisation, Mangelson et al. 2018): two
  closures a, b are consistent when the cycle  a, odometry b.to -> a.to, b^-1, odometry
  a.from -> b.from  closes within the chi-square bound of its covariance (both closures plus
  the odometry between their ends, compounded). The largest set of mutually consistent
  closures (a maximum clique, greedy here) is kept; the graph is then solved by batch
  Levenberg-Marquardt with Gaussian closures.
- **GNC** (graduated non-convexity, Yang et al. 2020; gtsam.GncLMOptimizer with a truncated
  least squares loss): odometry factors are known inliers, closures are weighted 0..1 by GNC.

Both need covariances that describe the real errors (docs/method.md "Honest uncertainty").
"""

from __future__ import annotations

import itertools
import math

import gtsam
import numpy as np

from .planar import wrap_angle
from .pose_graph import Edge, PoseGraph
from .types import Pose2

# chi-square 3 dof, 99 %: a pair of true closures fails the test 1 % of the time
CHI2_3DOF_99 = 11.345


def _g(p: Pose2) -> gtsam.Pose2:
    return gtsam.Pose2(p.x, p.y, p.yaw)


def _factors(
    graph: PoseGraph,
    loops: list[Edge],
    prior_sigmas: tuple[float, float, float] = (0.01, 0.01, 0.01),
) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    fg = gtsam.NonlinearFactorGraph()
    values = gtsam.Values()
    ids = graph.ids
    fg.add(
        gtsam.PriorFactorPose2(
            ids[0],
            _g(graph.poses[ids[0]]),
            gtsam.noiseModel.Diagonal.Sigmas(np.array(prior_sigmas)),
        )
    )
    for e in itertools.chain(graph.odometry, loops):
        fg.add(
            gtsam.BetweenFactorPose2(
                e.from_id,
                e.to_id,
                _g(e.relative),
                gtsam.noiseModel.Gaussian.Covariance(e.covariance),
            )
        )
    for i in ids:
        values.insert(i, _g(graph.poses[i]))
    return fg, values


def _poses(graph: PoseGraph, est: gtsam.Values) -> np.ndarray:
    return np.array(
        [[est.atPose2(i).x(), est.atPose2(i).y(), est.atPose2(i).theta()] for i in graph.ids]
    ).reshape(-1, 3)


def batch_solve(graph: PoseGraph, loops: list[Edge] | None = None) -> np.ndarray:
    """(N, 3) poses by id of a Levenberg-Marquardt solve with Gaussian closures."""
    fg, values = _factors(graph, graph.loops if loops is None else loops)
    return _poses(graph, gtsam.LevenbergMarquardtOptimizer(fg, values).optimize())


def gnc_solve(graph: PoseGraph) -> tuple[np.ndarray, np.ndarray]:
    """(poses (N, 3) by id, closure weights (L,)) of a GNC (TLS) solve."""
    fg, values = _factors(graph, graph.loops)
    if not graph.loops:
        return _poses(graph, values), np.zeros(0)
    params = gtsam.GncLMParams()
    params.setLossType(gtsam.GncLossType.TLS)
    n_known = 1 + len(graph.odometry)  # prior and odometry come first in _factors
    params.setKnownInliers(list(range(n_known)))
    opt = gtsam.GncLMOptimizer(fg, values, params)
    est = opt.optimize()
    weights = np.asarray(opt.getWeights())[n_known:]
    return _poses(graph, est), weights


class _Chain:
    """Odometry relative poses and their compounded covariances between any two ids."""

    def __init__(self, graph: PoseGraph):
        self.ids = graph.ids
        self.pos = {i: n for n, i in enumerate(self.ids)}
        # cumulative poses P_n (odometry chain from the first node) and, for the covariance,
        # the accumulated tangent covariance expressed at the origin frame: for a chain
        # between m < n, cov = sum_k Ad(P_n^-1 P_{k+1}) Q_k Ad(...)^T, done via prefix sums
        # of Ad(P_{k+1}) Q_k Ad(P_{k+1})^T (in the origin frame).
        by_pair = {(e.from_id, e.to_id): e for e in graph.odometry}
        n = len(self.ids)
        self.P = np.zeros((n, 3))
        self.S = np.zeros((n, 3, 3))
        cur = gtsam.Pose2(0.0, 0.0, 0.0)
        for k in range(1, n):
            e = by_pair.get((self.ids[k - 1], self.ids[k]))
            if e is None:
                raise ValueError(f"no odometry edge {self.ids[k - 1]}->{self.ids[k]}")
            cur = cur.compose(_g(e.relative))
            self.P[k] = (cur.x(), cur.y(), cur.theta())
            ad = cur.AdjointMap()
            self.S[k] = self.S[k - 1] + ad @ e.covariance @ ad.T

    def between(self, a: int, b: int) -> tuple[gtsam.Pose2, np.ndarray]:
        """Odometry pose of b in the frame of a and its covariance (tangent at the result)."""
        ia, ib = self.pos[a], self.pos[b]
        pa, pb = gtsam.Pose2(*self.P[ia]), gtsam.Pose2(*self.P[ib])
        rel = pa.between(pb)
        lo, hi = min(ia, ib), max(ia, ib)
        s = self.S[hi] - self.S[lo]  # origin-frame sum over the steps between them
        ad = pb.inverse().AdjointMap()  # to the tangent at b (right perturbation)
        return rel, ad @ s @ ad.T


def _tangent_cov(pose: gtsam.Pose2, cov: np.ndarray) -> np.ndarray:
    return cov


def pcm_consistent(graph: PoseGraph, threshold: float = CHI2_3DOF_99) -> np.ndarray:
    """Bool matrix (L, L): closures pairwise consistent (Mahalanobis cycle error <= threshold)."""
    loops = graph.loops
    n = len(loops)
    ok = np.eye(n, dtype=bool)
    if n < 2:
        return ok
    chain = _Chain(graph)
    z = [_g(e.relative) for e in loops]
    for a in range(n):
        for b in range(a + 1, n):
            ea, eb = loops[a], loops[b]
            # cycle: from_a -za-> to_a -odo-> to_b -zb^-1-> from_b -odo-> from_a
            o1, c1 = chain.between(ea.to_id, eb.to_id)
            o2, c2 = chain.between(eb.from_id, ea.from_id)
            cyc = z[a].compose(o1).compose(z[b].inverse()).compose(o2)
            # first-order covariance of the cycle: each term moved to the tangent at the end
            t1 = o1.compose(z[b].inverse()).compose(o2)
            t2 = z[b].inverse().compose(o2)
            t3 = o2
            ad1 = t1.inverse().AdjointMap()
            ad2 = t2.inverse().AdjointMap()
            ad3 = t3.inverse().AdjointMap()
            zb_inv_ad = z[b].AdjointMap()  # cov of zb^-1 = Ad(zb) cov Ad(zb)^T
            cov = (
                ad1 @ ea.covariance @ ad1.T
                + ad2 @ c1 @ ad2.T
                + ad3 @ (zb_inv_ad @ eb.covariance @ zb_inv_ad.T) @ ad3.T
                + c2
            )
            err = np.array([cyc.x(), cyc.y(), wrap_angle(cyc.theta())])
            try:
                d2 = float(err @ np.linalg.solve(cov, err))
            except np.linalg.LinAlgError:
                d2 = math.inf
            ok[a, b] = ok[b, a] = d2 <= threshold
    return ok


def greedy_max_clique(adj: np.ndarray) -> list[int]:
    """A large clique of the boolean adjacency matrix: repeatedly add the candidate with the
    most neighbours among the remaining candidates (exact maximum clique is NP-hard)."""
    n = len(adj)
    if n == 0:
        return []
    best: list[int] = []
    for seed in np.argsort(-adj.sum(axis=1))[: min(n, 20)]:
        clique = [int(seed)]
        cand = set(np.flatnonzero(adj[seed]).tolist()) - {int(seed)}
        while cand:
            c = max(cand, key=lambda v: (int(adj[v, list(cand)].sum()), -v))
            clique.append(c)
            cand &= set(np.flatnonzero(adj[c]).tolist())
            cand.discard(c)
        if len(clique) > len(best):
            best = sorted(clique)
    return best


def pcm_solve(graph: PoseGraph, threshold: float = CHI2_3DOF_99) -> tuple[np.ndarray, list[int]]:
    """(poses (N, 3) by id, indices of the kept closures) of PCM then batch LM."""
    keep = greedy_max_clique(pcm_consistent(graph, threshold))
    # a single closure has nothing to be consistent with: keep it only if it agrees with
    # odometry is not PCM's test; PCM keeps the largest set, and a set of one is kept
    return batch_solve(graph, [graph.loops[k] for k in keep]), keep
