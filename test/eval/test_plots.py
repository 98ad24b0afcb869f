"""The plots write readable, non-empty PNGs from plain arrays (dense and sparse input)."""

import numpy as np
import pytest
from scipy import sparse

from wifi_loop_closure.eval import plots

PNG = b"\x89PNG\r\n\x1a\n"


def _is_png(path):
    data = path.read_bytes()
    return data[:8] == PNG and len(data) > 5000


def test_trajectories(tmp_path):
    a = np.linspace(0, 2 * np.pi, 100)
    gt = np.column_stack([10 * np.cos(a), 10 * np.sin(a)])
    odom = gt * 1.05
    edges = np.array([[0, 99], [10, 60]])
    out = plots.plot_trajectories(
        tmp_path / "t.png", odom, gt + 0.1, gt, edges, np.array([True, False]), title="loop"
    )
    assert _is_png(out)
    # Without ground truth, optimised poses or truth labels.
    assert _is_png(
        plots.plot_trajectories(tmp_path / "sub" / "u.png", odom, None, None, edges, None)
    )


def test_similarity_matrix_dense_sparse_and_pooled(tmp_path):
    rng = np.random.default_rng(0)
    m = rng.random((50, 50))
    assert _is_png(plots.plot_similarity_matrix(tmp_path / "d.png", m))
    s = sparse.random(3000, 3000, density=1e-4, random_state=1, format="csr")
    assert _is_png(plots.plot_similarity_matrix(tmp_path / "s.png", s))
    img, block = plots._pooled(s, 1200)
    assert block == 3 and img.shape == (1000, 1000)
    assert img.max() == pytest.approx(s.max())
    dense_img, _ = plots._pooled(s.toarray(), 1200)
    assert np.allclose(img, dense_img)
    with pytest.raises(ValueError, match="square"):
        plots.plot_similarity_matrix(tmp_path / "x.png", np.zeros((3, 4)))


def test_best_similarity(tmp_path):
    t = 1.6e9 + np.arange(200) * 2.0
    best = np.r_[np.full(20, np.nan), np.linspace(0, 0.8, 180)]
    acc = best > 0.6
    assert _is_png(plots.plot_best_similarity(tmp_path / "b.png", t, best, 0.3, acc))


def test_trace_breaks():
    t = np.array([0.0, 1.0, 2.0, 50.0, 51.0, 52.0])
    gt = np.r_[np.arange(0.0, 2.05, 0.05), np.arange(50.0, 52.05, 0.05)]  # a gap 2 -> 50 s
    assert plots.trace_breaks(t, gt, 1.0).tolist() == [False, False, False, True, False, False]
    # continuous ground truth: no break, however long the keyframe gap
    assert not plots.trace_breaks(t, np.arange(0.0, 52.05, 0.05), 1.0).any()
    # a new session breaks; without ground truth a gap 10x the median does
    assert plots.trace_breaks(t, None, sessions=np.array([0, 0, 1, 1, 1, 1])).tolist() == [
        False,
        False,
        True,
        True,
        False,
        False,
    ]
    broken = plots._broken(np.arange(12.0).reshape(6, 2), plots.trace_breaks(t, gt, 1.0))
    assert broken.shape == (7, 2) and np.isnan(broken[3]).all()


def test_both_panels_share_limits():
    (x0, x1), (y0, y1) = plots._limits(
        np.array([[0.0, 0.0], [10.0, 2.0]]), np.array([[np.nan, np.nan], [-4.0, 1.0]])
    )
    assert x0 < -4.0 and x1 > 10.0 and y0 < 0.0 and y1 > 2.0
    assert (x1 - x0) == pytest.approx(y1 - y0)  # equal aspect without squeezing a panel


def test_similarity_overlays_and_error_over_time(tmp_path):
    rng = np.random.default_rng(0)
    m = rng.random((60, 60))
    assert _is_png(
        plots.plot_similarity_matrix(
            tmp_path / "o.png",
            m,
            closures=np.array([[5, 40], [7, 50]]),
            closure_is_true=np.array([True, False]),
            revisits=np.array([[5, 41], [6, 42]]),
        )
    )
    t = np.arange(100.0)
    err = np.abs(np.sin(t / 10)) * 3
    err[40:45] = np.nan
    assert _is_png(
        plots.plot_error_over_time(
            tmp_path / "e.png",
            t,
            err,
            err / 2,
            2.1,
            1.0,
            t[[20, 70]],
            np.r_[[False] * 60, True, [False] * 39],
        )
    )


def test_pooled_similarity_equals_the_pooled_full_matrix():
    """Band by band (issue 15 §5: memory) gives the image the full matrix gives."""
    from wifi_loop_closure.core.detector import similarity_matrix
    from wifi_loop_closure.core.fingerprint import Fingerprint

    rng = np.random.default_rng(3)
    aps = [f"aa:bb:cc:00:00:{i:02x}" for i in range(40)]
    fps = []
    for _ in range(157):
        pick = np.sort(rng.choice(len(aps), size=12, replace=False))
        fps.append(Fingerprint(0.0, tuple(aps[i] for i in pick), rng.uniform(-90, -30, size=12)))
    full = similarity_matrix(fps)
    for max_pixels, chunk in ((1200, 256), (40, 7), (23, 50)):
        got = plots.pooled_similarity(fps, max_pixels=max_pixels, chunk_rows=chunk)
        want, block = plots._pooled(full, max_pixels)
        assert got.block == block and got.n == len(fps)
        np.testing.assert_allclose(got.image, want, atol=1e-12)
