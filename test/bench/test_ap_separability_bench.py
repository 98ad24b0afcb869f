"""bench/ap_separability.py: its pipeline mode must be the detector with another similarity
matrix and nothing else, or its upper bounds would measure the injection."""

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
DATASETS = REPO / ".." / "shared" / "datasets"
sys.path.insert(0, str(REPO / "bench"))


@pytest.mark.dataset
def test_eq3_matrix_through_the_pipeline_reproduces_the_default_run(tmp_path):
    if not (DATASETS / "ipin2023_track3").is_dir():
        pytest.skip(f"datasets not found at {DATASETS.resolve()}")
    import ap_separability as aps
    import real_data as rd

    from wifi_loop_closure.eval.ap_separability import encode, separation, variant_matrix

    (s,) = rd.select(rd.plan(["ipin"], DATASETS), ["ipin:t21"])
    kfs, gt = aps.session_keyframes(s, [])
    sims = variant_matrix(encode([k.fingerprint for k in kfs]), "none")
    injected = aps.run_with_matrix(s, sims, kfs, [], funnel=True)
    assert injected["funnel"]["covered"] == injected["covered_revisits"]
    assert sum(injected["funnel"].values()) == injected["revisit_keyframes"]
    default = rd.run_session(s)
    assert default["loop_closures"] >= 1
    for k in ("loop_closures", "true_positives", "false_positives", "covered_revisits"):
        assert injected[k] == default[k], k
    assert injected["ate_optimized_m"] == pytest.approx(default["ate_optimized_m"], rel=1e-6)
    sep = separation(sims, gt, np.array([k.travelled_distance_m for k in kfs]))
    assert sep is not None and 0.5 < sep.pair_auc <= 1.0

    # and the script end to end writes its report
    assert aps.main(["--datasets", "ipin", "--sessions", "ipin:t21", "--variants", "none,idf",
                     "--out", str(tmp_path)]) == 0  # fmt: skip
    assert "| t21 |" in (tmp_path / "ap_separability.md").read_text()
