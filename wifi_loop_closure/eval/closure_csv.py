"""The columns a closures CSV starts with (loop_closures.csv, inter_session_closures.csv):
the closure as verified and what the backend did with it; each file adds its evaluation."""

from __future__ import annotations

from wifi_loop_closure.core.types import LoopClosure

CLOSURE_COLUMNS = (
    "from_id",
    "to_id",
    "from_stamp",
    "to_stamp",
    "dx",
    "dy",
    "dyaw",
    "similarity",
    "mean_residual_m",
    "matched_pairs",
    "backend_status",
)


def closure_fields(lc: LoopClosure, status: str) -> list:
    """The CLOSURE_COLUMNS of one closure, formatted as the CSVs write them."""
    return [
        lc.from_id,
        lc.to_id,
        f"{lc.from_stamp:.9f}",
        f"{lc.to_stamp:.9f}",
        f"{lc.dx:.4f}",
        f"{lc.dy:.4f}",
        f"{lc.dyaw:.5f}",
        f"{lc.similarity:.4f}",
        f"{lc.mean_residual_m:.4f}",
        lc.matched_pairs,
        status,
    ]
