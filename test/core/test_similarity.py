import math

import numpy as np
import pytest

from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.reference import similarity_literal
from wifi_loop_closure.core.similarity import SimilarityModel, similarity_from_stats

A = {"00:00:00:00:00:0a": -50.0, "00:00:00:00:00:0b": -60.0, "00:00:00:00:00:0c": -70.0}
B = {"00:00:00:00:00:0a": -54.0, "00:00:00:00:00:0c": -70.0, "00:00:00:00:00:0d": -40.0}
FA, FB = Fingerprint.from_mapping(0, A), Fingerprint.from_mapping(1, B)


def test_geometric_by_hand():
    # H = 2, L = 3 + 3 -> Jaccard 2/4; d = (4, 0); sigma 8:
    # 0.5 * exp(-(16 + 0) / (2 * 64 * 2)) = 0.5 * exp(-0.0625) = 0.5 * 0.9394130628
    m = SimilarityModel(sigma=8.0, formula="geometric")
    assert m.pair(FA, FB) == pytest.approx(0.4697065314, abs=1e-9)
    assert similarity_literal(A, B, 8.0, "geometric") == pytest.approx(0.4697065314, abs=1e-9)


def test_product_by_hand():
    # 0.5 * (1/2) * exp(-16 / 128) = 0.25 * 0.8824969026
    m = SimilarityModel(sigma=8.0, formula="product")
    assert m.pair(FA, FB) == pytest.approx(0.2206242257, abs=1e-9)
    assert similarity_literal(A, B, 8.0, "product") == pytest.approx(0.2206242257, abs=1e-9)


def test_sigma_changes_value_by_hand():
    # sigma 2: 0.5 * exp(-16 / (2 * 4 * 2)) = 0.5 * exp(-1) = 0.1839397206
    assert SimilarityModel(sigma=2.0).pair(FA, FB) == pytest.approx(0.1839397206, abs=1e-9)


def test_no_common_ap_is_zero():
    c = Fingerprint.from_mapping(2, {"00:00:00:00:00:ee": -40.0})
    for formula in ("geometric", "product"):
        m = SimilarityModel(sigma=8.0, formula=formula)
        assert m.pair(FA, c) == 0.0
        assert similarity_literal(A, c.as_dict(), 8.0, formula) == 0.0
        assert m.matrix([FA], [c])[0, 0] == 0.0
    assert similarity_from_stats(0, 0.0, 0, 0, 8.0) == 0.0


def test_identical_fingerprints():
    assert SimilarityModel(sigma=8.0).pair(FA, FA) == pytest.approx(1.0)
    # eq. 2 collapses with H: 1/H for identical scans
    assert SimilarityModel(sigma=8.0, formula="product").pair(FA, FA) == pytest.approx(1 / 3)


def test_matrix_equals_pairs_and_literal():
    rng = np.random.default_rng(3)
    names = [f"00:00:00:00:01:{k:02x}" for k in range(30)]
    fps = []
    for t in range(12):
        keys = rng.choice(names, size=rng.integers(1, 20), replace=False)
        fps.append(Fingerprint.from_mapping(t, {k: float(rng.uniform(-100, -30)) for k in keys}))
    for formula in ("geometric", "product"):
        m = SimilarityModel(sigma=6.0, formula=formula)
        mat = m.matrix(fps)
        for i, a in enumerate(fps):
            for j, b in enumerate(fps):
                lit = similarity_literal(a.as_dict(), b.as_dict(), 6.0, formula)
                assert abs(mat[i, j] - lit) < 1e-9
                assert abs(m.pair(a, b) - lit) < 1e-9


def test_model_reads_config():
    m = SimilarityModel(
        Config({"similarity.sigma_db": 2.0, "similarity.formula": "product"}).section("similarity")
    )
    assert (m.sigma, m.formula) == (2.0, "product")
    assert math.isclose(m.pair(FA, FB), 0.5 * 0.5 * math.exp(-16 / 8))


@pytest.mark.parametrize("formula", ["geometric", "product"])
def test_from_shared_stats_equals_from_stats_exactly(formula):
    # the candidate search's unmasked formula must give from_stats' values to the last bit
    rng = np.random.default_rng(3)
    h = rng.integers(1, 130, size=5000)
    li = (h + rng.integers(0, 60, size=5000)).astype(float)
    lj = 140
    sumsq = rng.uniform(0, 30, size=5000) ** 2 * h
    sumsq[:10] = 0.0
    model = SimilarityModel(sigma=float(rng.uniform(3, 12)), formula=formula)
    want = np.asarray(model.from_stats(h, sumsq, li, lj))
    assert np.array_equal(model.from_shared_stats(h, sumsq, li, lj), want)
