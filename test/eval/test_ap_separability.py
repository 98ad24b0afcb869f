import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.similarity import SimilarityModel
from wifi_loop_closure.eval.ap_separability import (
    FILTERS,
    WEIGHTINGS,
    encode,
    match_errors,
    separation,
    variant_matrix,
    weighted_similarity,
    window_match_similarity,
)

BSSIDS = [f"02:00:00:00:00:{k:02x}" for k in range(32)]


def fp(readings: dict[int, float]) -> Fingerprint:
    return Fingerprint.from_mapping(0.0, {BSSIDS[a]: r for a, r in readings.items()})


fingerprints = st.lists(
    st.dictionaries(
        st.integers(0, 23), st.integers(-95, -30).map(float), min_size=1, max_size=12
    ).map(fp),
    min_size=2,
    max_size=8,
)


@settings(max_examples=60, deadline=None)
@given(fingerprints)
def test_uniform_weights_are_eq3(fps):
    # the weighted form must reduce to the detector's similarity when every AP weighs 1
    got = weighted_similarity(encode(fps), np.ones(len({b for f in fps for b in f.bssids})))
    np.testing.assert_allclose(got, SimilarityModel().matrix(fps), atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(fingerprints, st.sampled_from(sorted(WEIGHTINGS) + sorted(FILTERS) + ["sigma=4"]))
def test_every_variant_is_symmetric_and_in_unit_interval(fps, variant):
    s = variant_matrix(encode(fps), variant)
    assert np.allclose(s, s.T)
    assert (s >= 0).all() and (s <= 1).all()


def test_idf_down_weights_an_ap_heard_everywhere():
    # 12 places along a corridor; one strong AP (0) is heard at every one of them, each place
    # also hears two local APs of its own. Places 0 and 6 are far apart and share only AP 0.
    fps = [fp({0: -40.0, 1 + 2 * k: -55.0, 2 + 2 * k: -60.0}) for k in range(12)]
    enc = encode(fps)
    plain = variant_matrix(enc, "none")
    idf = variant_matrix(enc, "idf")
    # eq. 3: one shared AP of three, equal RSSI: 1 / (3 + 3 - 1); far places look alike
    assert plain[0, 6] == pytest.approx(0.2)
    assert idf[0, 6] < 0.01  # its weight is log(13/13) = 0
    assert WEIGHTINGS["idf"](enc)[0] == pytest.approx(0.0)
    revisit = fp({0: -41.0, 1: -56.0, 2: -61.0})  # place 0 again
    both = encode(fps + [revisit])
    assert variant_matrix(both, "idf")[0, 12] > 0.5  # a true revisit keeps its similarity
    # and the contrast between the revisit and the look-alike grows
    assert variant_matrix(both, "idf")[0, 12] / max(variant_matrix(both, "idf")[0, 6], 1e-9) > (
        variant_matrix(both, "none")[0, 12] / variant_matrix(both, "none")[0, 6]
    )


def test_above_run_median_drops_the_weak_readings():
    fps = [fp({0: -40.0, 1: -90.0}), fp({0: -42.0, 2: -91.0}), fp({3: -45.0, 1: -89.0})]
    enc = FILTERS["above_run_median"](encode(fps))
    assert enc.presence.sum() == 3  # the three strong readings (median -89 dB) remain
    assert enc.presence[:, 0].sum() == 2


def test_window_statistic_is_the_verifiers_mean_of_k_best():
    s = np.zeros((6, 6))
    s[0, 4], s[0, 5] = 0.6, 0.2  # row 0: best two 0.6, 0.2 -> 0.4
    s[1, 4] = 0.5  # row 1: one non-zero -> 0.5
    # windows of 4 centred on 1 and 5: rows 0..2 (clipped before 3), columns 3..5
    assert window_match_similarity(s, 1, 5, size=4, k=2) == pytest.approx((0.4 + 0.5) / 2)


def test_match_errors_measure_the_best_match_against_ground_truth():
    # a path walked twice: the second pass is keyframes 10..19 at the places of 0..9
    xy = np.array([[k, 0.0] for k in range(10)] * 2, dtype=float)
    s = np.zeros((20, 20))
    for k in range(10):
        s[k, 10 + k] = s[10 + k, k] = 0.5  # exact matches
    s[4, 17] = 0.9  # row 4's best match is place 7: 3 m off
    err = match_errors(s, 4, 14, xy, size=10)
    # window i: rows 0..8 (clipped before window j's start, 9); every row has its place there
    assert sorted(err.tolist()) == [0.0] * 8 + [3.0]


def test_separation_of_a_clean_revisit():
    rng = np.random.default_rng(1)
    n = 60
    xy = np.array([[k * 2.5, 0.0] for k in range(30)] * 2)  # a 75 m corridor, walked twice
    travelled = np.arange(n) * 2.5
    place = np.arange(n) % 30
    s = np.exp(-np.abs(place[:, None] - place[None, :]) / 1.5) * 0.6 + rng.uniform(0, 0.05, (n, n))
    s = (s + s.T) / 2
    sep = separation(s, xy, travelled, min_travel_m=50.0, sample=50)
    assert sep is not None
    assert sep.pair_auc > 0.95
    assert sep.match_within_3m > 0.9
