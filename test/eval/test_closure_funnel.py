"""closure_funnel: every revisit keyframe of a run gets exactly one stage, the covered ones are
the recall's covered revisits, and the stages follow what the detector did (a run whose
verification rejects everything loses its revisits there, not elsewhere)."""

from __future__ import annotations

from wifi_loop_closure import pipeline, results
from wifi_loop_closure.dataloaders.simulation import SimulationLoader
from wifi_loop_closure.eval.closure_funnel import DetectorTrace, funnel_of_run
from wifi_loop_closure.params import Config
from wifi_loop_closure.sim.config import SimConfig


def _funnel(cfg: Config):
    trace = DetectorTrace()
    loader = SimulationLoader(SimConfig(seed=0, duration_s=500.0))
    result = pipeline.run(loader, cfg, progress=False, observe=trace.attach)
    trace.finish()
    gt = results.ground_truth_at_keyframes(result)
    summary, ev = results.evaluate(result, gt)
    counts = funnel_of_run(trace, result.keyframes, result.closures, ev.is_true, gt, cfg)
    return summary, trace, counts


def test_every_revisit_gets_one_stage_and_covered_is_the_recall():
    summary, trace, counts = _funnel(Config())
    assert summary["covered_revisits"] > 0  # the run closes loops
    assert sum(counts.values()) == summary["revisit_keyframes"]
    assert counts["covered"] == summary["covered_revisits"]
    assert counts["published_elsewhere"] == 0  # an accurate published pair covers its revisit
    assert trace.verified and trace.selected and trace.threshold


def test_a_residual_limit_nothing_passes_loses_the_revisits_at_the_residual():
    summary, trace, counts = _funnel(Config({"verification.max_mean_residual_m": 1e-6}))
    assert summary["loop_closures"] == 0 and not trace.verified
    assert counts["covered"] == 0
    stages = {k for k, v in counts.items() if v}
    assert "rejected_residual" in stages
    assert stages <= {
        "rejected_residual",
        "below_threshold",
        "not_in_top_k",
        "rejected_too_few_pairs",
        "rejected_weak_matches",
        "rejected_window_too_short",
        "rejected_degenerate_track",
    }
