import numpy as np
import pytest

from wifi_loop_closure.core.fingerprint import Fingerprint
from wifi_loop_closure.core.postings import BLOCK, PostingStore


def _fp(rng, names, k, t, kind="integer"):
    keys = rng.choice(names, size=k, replace=False)
    rssi = rng.integers(-95, -30, size=k).astype(float)
    if kind == "half":  # a float32 exactly, not an integer
        rssi += 0.5
    elif kind == "fractional":  # a float64 only
        rssi = rng.uniform(-95, -30, size=k)
    return Fingerprint.from_mapping(t, {str(b): float(r) for b, r in zip(keys, rssi)})


def _exhaustive(fps, q, max_id):
    """H and sum d^2 per keyframe, summed in the query's AP order (as the store must)."""
    h, s = np.zeros(max_id + 1, dtype=np.int64), np.zeros(max_id + 1)
    for i, fp in enumerate(fps[: max_id + 1]):
        own = dict(zip(fp.bssids, fp.rssi.tolist()))
        acc = 0.0
        for b, r in zip(q.bssids, q.rssi.tolist()):
            if b in own:
                d = own[b] - r
                acc += d * d
                h[i] += 1
        s[i] = acc
    return h, s


# RSSI in integer dBm are stored as int8, exactly; from the first keyframe (`wider_from`) with
# an RSSI that needs more (`wider`: a float32, or a float64 only), all of them in that type
@pytest.mark.parametrize(
    "wider, wider_from, stored",
    [
        (None, None, np.int8),
        ("half", BLOCK + 5, np.float32),
        ("fractional", 0, np.float64),
        ("fractional", BLOCK + 5, np.float64),
    ],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_statistics_equal_the_exhaustive_pass_bit_for_bit(seed, wider, wider_from, stored):
    rng = np.random.default_rng(seed)
    # the vocabulary grows over time: APs first seen after a block was sealed must still be
    # found in the tail and in later blocks, and ignored in the earlier ones
    names = [f"00:00:00:00:{k // 256:02x}:{k % 256:02x}" for k in range(400)]
    n = 2 * BLOCK + 37
    fps = [
        _fp(
            rng,
            names[: 60 + (340 * t) // n],
            int(rng.integers(1, 40)),
            t,
            kind="integer" if wider is None or t < wider_from else wider,
        )
        for t in range(n)
    ]
    store = PostingStore()
    for fp in fps:
        store.add(fp)
    assert store._rssi.dtype == stored
    kinds = ["integer", "half", "fractional", "integer"]
    queries = [_fp(rng, names, 50, 0, kind=k) for k in kinds] + [fps[5], fps[-1]]
    for q in queries:
        for max_id in (0, BLOCK - 1, BLOCK, 2 * BLOCK + 3, n - 1):
            h, s, touched = store.accumulate(q, max_id)
            want_h, want_s = _exhaustive(fps, q, max_id)
            assert np.array_equal(h, want_h)
            assert np.array_equal(s, want_s)  # exact: same additions in the same order
            assert touched == int(want_h.sum())


def test_unknown_aps_and_empty_store():
    store = PostingStore()
    q = Fingerprint.from_mapping(0, {"00:00:00:00:00:01": -50.0})
    h, s, touched = store.accumulate(q, -1)
    assert len(h) == 0 and touched == 0
    store.add(Fingerprint.from_mapping(0, {"00:00:00:00:00:02": -40.0}))
    h, s, touched = store.accumulate(q, 0)
    assert h.tolist() == [0] and s.tolist() == [0.0] and touched == 0
