"""Offline re-solves (PCM, GNC) keep a false closure out and use the true ones."""

import numpy as np
from backend_testutil import ate_rmse, drifting_odometry, keyframes, square_truth, true_closure

from wifi_loop_closure.core import robust_solve as rs
from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.types import LoopClosure

TRUTH = square_truth()
HONEST = Config(
    {
        "backend.odom_sigma_yaw_per_m": 0.004,
        "backend.odom_sigma_xy_per_m": 0.03,
        "backend.loop_sigma_yaw_min_rad": 0.02,
    }
)


def graph_with(false: bool, yaw_bias_per_m: float = 0.004, cfg: Config = HONEST):
    odom, trav = drifting_odometry(TRUTH, yaw_bias_per_m=yaw_bias_per_m, scale=1.03)
    backend = PoseGraphBackend(cfg.section("backend"))
    for kf in keyframes(odom, trav):
        backend.add_keyframe(kf)
    for i, j in ((0, 160), (50, 210), (100, 260), (160, 320)):
        backend.add_loop_closure(true_closure(TRUTH, i, j))
    if false:  # kf 300 "sits on" kf 20; they are 20 m apart
        cov = true_closure(TRUTH, 20, 300).covariance
        backend.add_loop_closure(LoopClosure(20, 300, 0.0, 0.0, 0.0, 0.0, 0.0, covariance=cov))
    return backend.pose_graph(), odom


def test_pcm_keeps_the_consistent_closures_and_drops_the_false_one():
    graph, odom = graph_with(false=True)
    ok = rs.pcm_consistent(graph)
    assert ok[:4, :4].all()  # the true closures agree pairwise
    assert not ok[4, :4].any()  # the false one agrees with none
    poses, keep = rs.pcm_solve(graph)
    assert keep == [0, 1, 2, 3]
    assert ate_rmse(TRUTH, poses) * 5 < ate_rmse(TRUTH, odom)


def test_gnc_weights_the_false_closure_out_when_drift_is_small():
    graph, odom = graph_with(false=True, yaw_bias_per_m=0.0005)
    poses, w = rs.gnc_solve(graph)
    assert np.all(w[:4] > 0.9) and w[4] < 0.1, w
    clean, _ = graph_with(false=False, yaw_bias_per_m=0.0005)
    assert abs(ate_rmse(TRUTH, poses) - ate_rmse(TRUTH, rs.batch_solve(clean))) < 0.05
    # a Gaussian solve with the false closure is bent by it
    assert ate_rmse(TRUTH, rs.batch_solve(graph)) > 2 * ate_rmse(TRUTH, poses)


def test_gnc_from_odometry_drops_true_closures_far_off():
    # GNC starts from the odometry guess: with 16 m of drift every closure, true ones too,
    # is far outside the TLS bound and weighted out, at the odometry model's own scale.
    fixed = Config({**dict(HONEST), "backend.odom_noise_scale": "fixed"})
    graph, odom = graph_with(false=True, cfg=fixed)
    _, w = rs.gnc_solve(graph)
    assert np.all(w < 0.5), w
    # The drift is a bias, which the white-noise model under-states over long spans; with
    # the scale the run estimates from its closures (the graph's odometry edges carry it)
    # the true closures are within the bound and the false one is not.
    graph, odom = graph_with(false=True)
    assert (
        graph.odometry[5].covariance[0, 0] > 4 * fixed.section("backend").odom_sigma_xy_per_m ** 2
    )
    _, w = rs.gnc_solve(graph)
    assert np.all(w[:4] > 0.9) and w[4] < 0.1, w


def test_greedy_max_clique():
    adj = np.eye(5, dtype=bool)
    for a, b in ((0, 1), (0, 2), (1, 2), (3, 4)):
        adj[a, b] = adj[b, a] = True
    assert rs.greedy_max_clique(adj) == [0, 1, 2]
    assert rs.greedy_max_clique(np.zeros((0, 0), dtype=bool)) == []
