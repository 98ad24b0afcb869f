"""How well a loaded map's fingerprints tell its places apart, measured once at load.

A session that relocalises has few statistics of its own (core/thresholds.py adapts from
pairs >= 50 m apart in one session, and the defaults use fixed values), but the map has
them, with better geometry than odometry: its keyframes have optimised positions in one
frame. So, as core/thresholds.py does for a run:

- *near* pairs: consecutive keyframes of one map session (the same place, a keyframe
  spacing apart); their median similarity s_near is what a true match scores here;
- *far* pairs: map keyframes more than `far_m` apart in the map frame; the
  (1 - far_quantile) quantile s_far is the level a look-alike reaches here.

The relocaliser's bar on the mean similarity of a placement's matches then sits a fraction
of the way from s_far to s_near, as the adaptive thresholds do, so a building whose true
matches score 0.35 and look-alikes 0.1 gets another bar than one where they score 0.8 and
0.4. The cost is bounded: at most `max_queries` keyframes (strided) are scored against the
whole map through the inverted index, and as many consecutive pairs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .types import Keyframe


@dataclass(frozen=True)
class MapContrast:
    s_near: float  # median similarity of consecutive keyframes
    s_far: float  # high quantile of the similarity of far-apart keyframes
    near_pairs: int
    far_pairs: int
    # robust spread (1.4826 x MAD) of the consecutive keyframes' similarities: how much one
    # true match's score varies here (relocalisation.method sequence's emission)
    near_spread: float = 0.0

    def level(self, fraction: float) -> float:
        """s_far + fraction x (s_near - s_far)."""
        return self.s_far + fraction * (self.s_near - self.s_far)


def measure_map_contrast(
    keyframes: Sequence[Keyframe],
    xy: np.ndarray,
    scores: Callable[[Keyframe], tuple[np.ndarray, np.ndarray]],
    pair: Callable[[Keyframe, Keyframe], float],
    far_m: float,
    far_quantile: float,
    max_queries: int = 300,
) -> MapContrast | None:
    """The map's contrast (see the module docstring); None when it has no far or no near
    pairs to measure. `scores(kf)`: (ids, similarities) of kf to the map's keyframes (all
    that share an AP); `pair(a, b)`: one similarity; `xy`: (N, 2) optimised positions."""
    n = len(keyframes)
    if n < 2:
        return None
    stride = max(1, -(-n // max_queries))
    near = [
        pair(keyframes[i - 1], keyframes[i])
        for i in range(1, n, stride)
        if keyframes[i - 1].session == keyframes[i].session
    ]
    far_vals: list[np.ndarray] = []
    far_n = 0
    for i in range(0, n, stride):
        d = np.hypot(*(xy - xy[i]).T)
        far = d > far_m
        count = int(far.sum())
        if not count:
            continue
        ids, sims = scores(keyframes[i])
        keep = far[ids]
        far_vals.append(sims[keep])
        far_n += count
    if not near or not far_n:
        return None
    vals = np.concatenate(far_vals) if far_vals else np.zeros(0)
    # the pairs sharing no AP are zeros: the quantile over all far pairs
    rank = int(np.ceil((1.0 - far_quantile) * far_n))  # 1-based rank from the bottom
    zeros = far_n - len(vals)
    s_far = 0.0 if rank <= zeros else float(np.sort(vals)[rank - zeros - 1])
    med = float(np.median(near))
    spread = 1.4826 * float(np.median(np.abs(np.asarray(near) - med)))
    return MapContrast(med, s_far, len(near), far_n, spread)
