import numpy as np
import pytest

from wifi_loop_closure.core.candidates import CandidateIndex
from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.params import Config
from wifi_loop_closure.core.reference import candidates_literal
from wifi_loop_closure.core.similarity import SimilarityModel


def random_sequence(rng, n=120, vocab=60):
    names = [f"00:00:00:00:02:{k:02x}" for k in range(vocab)]
    fps, dist, d = [], [], 0.0
    for t in range(n):
        # a random walk over "places" so that similar fingerprints recur
        centre = int(rng.integers(0, vocab))
        size = int(rng.integers(1, 15))
        keys = {names[(centre + int(o)) % vocab] for o in rng.integers(-6, 7, size)}
        fps.append(Fingerprint.from_mapping(t, {k: float(rng.integers(-95, -35)) for k in keys}))
        d += float(rng.uniform(0.0, 3.0))
        dist.append(d)
    return fps, dist


@pytest.mark.parametrize("formula", ["geometric", "product"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_equals_literal(formula, seed):
    rng = np.random.default_rng(seed)
    fps, dist = random_sequence(rng)
    cfg = Config(
        {
            "similarity.formula": formula,
            "similarity.sigma_db": float(rng.uniform(3, 12)),
            "detection.min_accumulated_distance_m": 20.0,
            "detection.min_similarity": 0.05 if formula == "geometric" else 0.01,
            "detection.max_candidates": 7,
        }
    )
    index = CandidateIndex(cfg.section("detection"), SimilarityModel(cfg.section("similarity")))
    dicts = [f.as_dict() for f in fps]
    total = 0
    for n, (fp, d) in enumerate(zip(fps, dist)):
        got = index.query(fp, d)
        want = candidates_literal(
            dicts[:n],
            dist[:n],
            dicts[n],
            d,
            sigma=cfg["similarity.sigma_db"],
            formula=formula,
            min_distance_m=20.0,
            min_similarity=cfg["detection.min_similarity"],
            max_candidates=7,
        )
        assert got.ids.tolist() == [i for i, _ in want]
        assert np.all(np.abs(got.similarities - np.array([s for _, s in want])) < 1e-9)
        total += len(want)
        index.add(n, d, fp)
    assert total > 50  # the comparison saw real candidates


def test_eligibility_by_travelled_distance():
    cfg = Config({"detection.min_accumulated_distance_m": 50.0})
    index = CandidateIndex(cfg.section("detection"))
    fp = Fingerprint.from_mapping(0, {"00:00:00:00:00:01": -50.0, "00:00:00:00:00:02": -60.0})
    for n, d in enumerate([0.0, 10.0, 49.0, 60.0]):
        index.add(n, d, fp)
    assert index.query(fp, 98.9).ids.tolist() == [0, 1]  # 49.9 m behind: not eligible yet
    assert index.query(fp, 99.0).ids.tolist() == [0, 1, 2]  # exactly 50 m: eligible
    assert index.query(fp, 110.0).ids.tolist() == [0, 1, 2, 3]
    assert len(index.query(fp, 10.0)) == 0


def test_out_of_sequence_add_raises():
    index = CandidateIndex()
    fp = Fingerprint.from_mapping(0, {"00:00:00:00:00:01": -50.0})
    with pytest.raises(ValueError):
        index.add(1, 0.0, fp)


def test_cost_grows_with_postings_not_keyframes():
    # 2000 keyframes that share nothing with the query: no posting touched
    index = CandidateIndex(
        Config({"detection.min_accumulated_distance_m": 0.0}).section("detection")
    )
    for n in range(2000):
        bssid = f"00:00:00:01:{n // 256:02x}:{n % 256:02x}"
        index.add(n, float(n), Fingerprint.from_mapping(n, {bssid: -50.0}))
    q = Fingerprint.from_mapping(0, {"00:00:00:02:00:00": -50.0, "00:00:00:01:00:05": -50.0})
    assert index.query(q, 5000.0).ids.tolist() == [5]
    assert index.postings_touched == 1
