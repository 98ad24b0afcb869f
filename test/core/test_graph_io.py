"""g2o write/read of the backend's pose graph, and re-optimisation of what was read."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from backend_testutil import drifting_odometry, keyframes, square_truth, true_closure

from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.core.graph_io import GraphFormatError, read_g2o, write_g2o
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.types import LoopClosure

TRUTH = square_truth(side_m=10.0, laps=2)  # ids 0..80
# One update per keyframe and closure, as from_pose_graph rebuilds it: the Cauchy kernel on
# this drift has more than one optimum, and the order of updates picks one.
EXACT = Config({"backend.relinearize_threshold": 1e-6, "backend.update_every_keyframes": 1})


def build(cfg: Config = EXACT) -> PoseGraphBackend:
    odom, trav = drifting_odometry(TRUTH, yaw_bias_per_m=0.01)
    backend = PoseGraphBackend(cfg.section("backend"))
    for kf in keyframes(odom, trav):
        kf.stamp = 1000.0 + 0.5 * kf.id
        backend.add_keyframe(kf)
    for i, j in ((0, 40), (20, 60), (0, 80)):
        assert backend.add_loop_closure(true_closure(TRUTH, i, j)) == "added"
    # A closure between consecutive keyframes must still read back as a loop closure.
    cov = np.array([[0.3, 0.05, 0.0], [0.05, 0.4, 0.01], [0.0, 0.01, 0.02]])
    assert backend.add_loop_closure(LoopClosure(5, 6, 0, 0, 1.0, 0.1, 0.0, cov)) == "added"
    return backend


def test_g2o_round_trip(tmp_path):
    backend = build()
    graph = backend.pose_graph()
    path = tmp_path / "graph.g2o"
    write_g2o(path, graph)
    back = read_g2o(path)
    assert back.poses == graph.poses  # exact: floats are written as repr
    assert back.stamps == graph.stamps
    assert len(back.odometry) == len(graph.odometry) == len(TRUTH) - 1
    assert len(back.loops) == len(graph.loops) == 4
    for a, b in zip(graph.odometry + graph.loops, back.odometry + back.loops):
        assert (a.from_id, a.to_id, a.relative) == (b.from_id, b.to_id, b.relative)
        assert np.allclose(a.covariance, b.covariance, rtol=1e-10, atol=1e-15)


def test_g2o_is_what_gtsam_reads(tmp_path):
    backend = build()
    graph = backend.pose_graph()
    path = tmp_path / "graph.g2o"
    write_g2o(path, graph)
    factors, values = gtsam.readG2o(str(path))
    assert values.size() == len(graph.poses)
    edges = graph.odometry + graph.loops
    assert factors.size() == len(edges)
    for k, e in enumerate(edges):
        f = factors.at(k)
        assert tuple(f.keys()) == (e.from_id, e.to_id)
        m = f.measured()
        assert np.allclose([m.x(), m.y(), m.theta()], e.relative.as_array())
        # gtsam builds the noise model from the information matrix in the same (x, y, theta).
        r = f.noiseModel().R()
        assert np.allclose(r.T @ r, np.linalg.inv(e.covariance))
    p0 = values.atPose2(7)
    assert np.allclose([p0.x(), p0.y(), p0.theta()], graph.poses[7].as_array())


def test_read_graph_reoptimises_to_the_same_map(tmp_path):
    backend = build()
    backend.iterate(3)
    path = tmp_path / "graph.g2o"
    write_g2o(path, backend.pose_graph())
    again = PoseGraphBackend.from_pose_graph(EXACT.section("backend"), read_g2o(path))
    again.iterate(3)
    assert again.counters["loops_added"] == 4
    a, b = backend.optimized_poses(), again.optimized_poses()
    assert a.keys() == b.keys()
    assert all(np.allclose(a[i].as_array(), b[i].as_array(), atol=1e-6) for i in a)
    stamps, _ = again.optimized_trajectory()
    assert np.allclose(stamps, 1000.0 + 0.5 * np.arange(len(TRUTH)))


def test_foreign_style_file_with_interleaved_edges(tmp_path):
    text = "\n".join(
        [
            "VERTEX_SE2 0 0 0 0",
            "VERTEX_SE2 1 1 0 0",
            "VERTEX_SE2 2 2 0 0",
            "EDGE_SE2 0 2 2 0 0 1 0 0 1 0 1",  # not to the next id: a loop
            "EDGE_SE2 1 2 1 0 0 1 0 0 1 0 1",
            "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1",
            "FIX 0",
        ]
    )
    path = tmp_path / "f.g2o"
    path.write_text(text + "\n")
    g = read_g2o(path)
    assert [(e.from_id, e.to_id) for e in g.odometry] == [(1, 2), (0, 1)]
    assert [(e.from_id, e.to_id) for e in g.loops] == [(0, 2)]
    backend = PoseGraphBackend.from_pose_graph(Config().section("backend"), g)
    assert backend.num_keyframes == 3


@pytest.mark.parametrize(
    "text, match",
    [
        ("VERTEX_SE2 0 0 0\n", "needs 4 fields"),
        ("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 0 1 0 0\n", "defined twice"),
        (
            "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nEDGE_SE2 0 1 1 0 0 1 0 0 -1 0 1\n",
            "not positive definite",
        ),
        ("VERTEX_SE2 0 0 0 0\nEDGE_SE2 0 9 1 0 0 1 0 0 1 0 1\n", "unknown vertex"),
        ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n", "unsupported"),
        ("VERTEX_SE2 0 x 0 0\n", "not a number"),
        ("VERTEX_SE2 0 nan 0 0\n", "non-finite"),
    ],
)
def test_bad_g2o_is_a_clear_error(tmp_path, text, match):
    path = tmp_path / "bad.g2o"
    path.write_text(text)
    with pytest.raises(GraphFormatError, match=match):
        read_g2o(path)


def test_missing_file_and_broken_chain(tmp_path):
    with pytest.raises(GraphFormatError, match="not found"):
        read_g2o(tmp_path / "nope.g2o")
    path = tmp_path / "gap.g2o"
    path.write_text(
        "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\nVERTEX_SE2 2 2 0 0\n"
        "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 1\n"
    )
    with pytest.raises(ValueError, match="no odometry edge 1->2"):
        PoseGraphBackend.from_pose_graph(Config().section("backend"), read_g2o(path))
