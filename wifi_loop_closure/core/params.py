"""The core's parameters, one typed frozen section per object that reads them, and the
machinery every package's parameters share.

A section is a frozen dataclass (`VerificationParams`, `BackendParams`, ...) whose fields are
its parameters: a field's default is the parameter's default, written once, and `param()`
adds the description and the valid range. Names are dotted (`section.name`); in a ROS 2
params file a section is a nested mapping. The scanner, the nodes and the evaluation declare
their sections the same way, next to their code (`scanner/params.py`, `nodes/params.py`,
`eval/params.py`); `wifi_loop_closure/params.py` assembles all of them into the one registry
that the nodes declare, the CLI reads params files with and docs/parameters.md is rendered
from. The core knows only its own sections: `Config()` here holds the core's parameters.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar, Literal, Self, TypeVar, get_origin, get_type_hints, overload

T = TypeVar("T")

_SPEC = "wifi_loop_closure.param"


@dataclass(frozen=True)
class Param:
    name: str
    type: type  # float, int, bool, str or list (of str)
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None
    nodes: tuple[str, ...] = ()  # the executables that declare it (nodes/params.py)

    @property
    def section(self) -> str:
        return self.name.split(".", 1)[0]

    @property
    def key(self) -> str:
        return self.name.split(".", 1)[1]

    def range_text(self) -> str:
        if self.choices:
            return ", ".join(self.choices)
        if self.min is None and self.max is None:
            return ""
        lo = "-inf" if self.min is None else f"{self.min:g}"
        hi = "inf" if self.max is None else f"{self.max:g}"
        return f"[{lo}, {hi}]"

    def validate(self, value: Any) -> Any:
        """`value` coerced to the parameter's type, or ParameterError naming it."""
        name = self.name
        if self.type is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"parameter '{name}' must be true or false, got {value!r}")
            return value
        if self.type is list:
            if isinstance(value, (str, bytes)) or not isinstance(value, Iterable):
                raise ParameterError(f"parameter '{name}' must be a list of strings, got {value!r}")
            items = list(value)
            if not all(isinstance(v, str) for v in items):
                raise ParameterError(f"parameter '{name}' must be a list of strings, got {value!r}")
            return items
        if self.type is str:
            if not isinstance(value, str):
                raise ParameterError(f"parameter '{name}' must be a string, got {value!r}")
            if self.choices and value not in self.choices:
                raise ParameterError(
                    f"parameter '{name}' must be one of {', '.join(self.choices)}; got {value!r}"
                )
            return value
        # numeric
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
        if self.type is int:
            if isinstance(value, float) and not value.is_integer():
                raise ParameterError(f"parameter '{name}' must be an integer, got {value!r}")
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(f"parameter '{name}' must be finite, got {value!r}")
        if (self.min is not None and value < self.min) or (
            self.max is not None and value > self.max
        ):
            raise ParameterError(f"parameter '{name}' = {value!r} is outside {self.range_text()}")
        return value


class ParameterError(ValueError):
    """A parameter value that the schema does not accept; the message names the parameter."""


@dataclass(frozen=True)
class _Spec:
    description: str
    min: float | None
    max: float | None
    choices: tuple[str, ...] | None
    nodes: tuple[str, ...]


def param(
    default: T,
    description: str,
    min: float | None = None,
    max: float | None = None,
    *,
    choices: tuple[str, ...] | None = None,
    nodes: tuple[str, ...] = (),
) -> T:
    """A section field: its default is the parameter's default; the rest describes it.

    `nodes` names the executables that declare it, for sections whose owner is the nodes
    (the others get theirs from nodes/params.py)."""
    spec = _Spec(description, min, max, choices, nodes)
    return field(default=default, metadata={_SPEC: spec})


_PARAM_TYPES: dict[Any, type] = {float: float, int: int, bool: bool, str: str, tuple: list}


@dataclass(frozen=True)
class Section:
    """Base of the typed sections: a frozen dataclass of one section's parameters."""

    NAME: ClassVar[str]

    @classmethod
    def params(cls) -> tuple[Param, ...]:
        """The section's parameters, in field order, as the registry lists them."""
        cached = _PARAMS.get(cls)
        if cached is None:
            hints = get_type_hints(cls)
            rows = []
            for f in fields(cls):
                spec = f.metadata.get(_SPEC)
                if spec is None or f.default is MISSING:
                    raise TypeError(f"{cls.__name__}.{f.name} must be declared with param()")
                hint = hints[f.name]
                ptype = _PARAM_TYPES[get_origin(hint) or hint]
                default = list(f.default) if ptype is list else f.default
                rows.append(
                    Param(
                        f"{cls.NAME}.{f.name}",
                        ptype,
                        default,
                        spec.description,
                        spec.min,
                        spec.max,
                        spec.choices,
                        spec.nodes,
                    )
                )
            cached = _PARAMS[cls] = tuple(rows)
        return cached

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> Self:
        """From a Config (or any mapping of dotted names holding every value of the section)."""
        values: dict[str, Any] = {}
        for p in cls.params():
            value = config[p.name]
            values[p.key] = tuple(value) if p.type is list else value
        return cls(**values)


_PARAMS: dict[type[Section], tuple[Param, ...]] = {}


def params_of(sections: Iterable[type[Section]]) -> tuple[Param, ...]:
    return tuple(p for s in sections for p in s.params())


# --- fingerprint: what a scan keeps (FingerprintFilter) ---
@dataclass(frozen=True)
class FingerprintParams(Section):
    NAME: ClassVar[str] = "fingerprint"

    min_rssi_dbm: float = param(
        -120.0,
        "Readings weaker than this are dropped (dBm).",
        -120.0,
        0.0,
    )
    max_age_s: float = param(
        2.5,
        "Readings heard longer ago than this before the scan stamp are dropped (s); "
        "unknown age is kept. Phones and airodump-ng report cached results, which lag the"
        " position by seconds of walking.",
        0.0,
        3600.0,
    )
    bssid_allow: tuple[str, ...] = param(
        (),
        "If not empty, only these BSSIDs (or prefixes like 'aa:bb:cc') are kept.",
    )
    bssid_deny: tuple[str, ...] = param(
        (),
        "BSSIDs (or prefixes) that are always dropped.",
    )
    drop_locally_administered: bool = param(
        False,
        "Drop BSSIDs with the locally-administered bit set (often phone hotspots; but "
        "some multi-SSID APs use such BSSIDs too).",
    )
    min_access_points: int = param(
        3,
        "Fingerprints with fewer access points after filtering are skipped and counted "
        "(an empty fingerprint is never kept, so the minimum is 1).",
        1,
        10000,
    )
    max_access_points: int = param(
        1024,
        "Huge scans keep only this many strongest readings; the cut is counted.",
        1,
        100000,
    )


# --- similarity (SimilarityModel) ---
@dataclass(frozen=True)
class SimilarityParams(Section):
    NAME: ClassVar[str] = "similarity"

    formula: str = param(
        "geometric",
        "geometric: H/(Li+Lj-H) * (prod exp(-d^2/2s^2))^(1/H) (eq. 3); product: "
        "H/(Li+Lj-H) * 1/H * prod exp(-d^2/2s^2) (eq. 2, collapses for large H).",
        choices=("geometric", "product"),
    )
    sigma_db: float = param(
        8.0,
        "Std. dev. of the RSSI difference of one AP between two scans at one place (dB): "
        "the width of the RSSI term of the similarity.",
        0.1,
        100.0,
    )


# --- keyframes (Keyframer, StampGuard) ---
@dataclass(frozen=True)
class KeyframeParams(Section):
    NAME: ClassVar[str] = "keyframes"

    min_spacing_m: float = param(
        0.0,
        "A fingerprint closer than this (travelled distance) to the last keyframe is skipped.",
        0.0,
        1000.0,
    )
    odom_buffer_s: float = param(
        60.0,
        "Odometry history kept for interpolation (s); older fingerprints are skipped.",
        1.0,
        3600.0,
    )
    max_wait_s: float = param(
        2.0,
        "How long a fingerprint newer than the latest odometry waits for it once no "
        "odometry arrives (s): it expires this long after its own arrival and the latest "
        "odometry's; offline that is bag time, the node times it on a steady clock (on the "
        "ROS clock under use_sim_time, which a paused or paced replay holds still).",
        0.0,
        60.0,
    )
    max_waiting_fingerprints: int = param(
        1000,
        "Bound on fingerprints waiting for odometry; when full the oldest is dropped and "
        "counted. Live, a busy node takes its odometry callbacks late (up to the node's "
        "odometry queue of 5000 messages) while fingerprints keep coming; the bound must "
        "hold the fingerprints of that lag, so that a slow machine only delays keyframes.",
        1,
        10000,
    )
    max_odom_gap_s: float = param(
        1.0,
        "Interpolation across an odometry gap longer than this is refused (s).",
        0.01,
        60.0,
    )
    max_stamp_jump_s: float = param(
        30.0,
        "A sample (odometry, fingerprint) stamped further than this from the newest stamp"
        " of the run, ahead or behind, and live also from the node's clock, is "
        "quarantined and counted instead of becoming the new 'now' (s). Must exceed the "
        "lag of a scan behind the odometry and the offline reorder window.",
        1.0,
        86400.0,
    )
    stamp_jump_confirmations: int = param(
        5,
        "Quarantined samples in a row that agree with each other confirm a real jump (new"
        " bag, clock reset, looped replay): a new session starts and they are used.",
        1,
        1000,
    )


# --- detection: candidates (CandidateIndex, AdaptiveThresholds) ---
@dataclass(frozen=True)
class DetectionParams(Section):
    NAME: ClassVar[str] = "detection"

    min_accumulated_distance_m: float = param(
        50.0,
        "A candidate must lie at least this far behind along the travelled path (m).",
        0.0,
        1000000.0,
    )
    min_similarity: float = param(
        0.3,
        "Minimum fingerprint similarity of a candidate. Eq. 2 (product) is at most 1/H, "
        "so with it this must be far lower (about 0.3/H for H common APs).",
        0.0,
        1.0,
    )
    threshold_mode: str = param(
        "fixed",
        "fixed: candidates need detection.min_similarity and verification needs "
        "verification.min_mean_match_similarity, as set. adaptive: both are derived "
        "online from the run's own similarity statistics, the median similarity of "
        "consecutive keyframes (same place) and a high quantile of pairs that odometry "
        "says are far apart (look-alikes); the fixed values serve until enough pairs are "
        "seen (LoopClosureDetector.threshold_report() says what was chosen, in either "
        "mode).",
        choices=("fixed", "adaptive"),
    )
    adaptive_far_m: float = param(
        20.0,
        "adaptive: pairs further apart than this in odometry (and at least "
        "min_accumulated_distance_m behind along the path) count as far (m).",
        0.0,
        1000000.0,
    )
    adaptive_far_quantile: float = param(
        0.01,
        "adaptive: the look-alike level s_far is the similarity that this fraction of far"
        " pairs exceeds (a false-alarm rate per pair).",
        1e-06,
        0.5,
    )
    adaptive_candidate_fraction: float = param(
        0.25,
        "adaptive: min_similarity = s_far + this x (s_near - s_far).",
        0.0,
        1.0,
    )
    adaptive_min_near_pairs: int = param(
        20,
        "adaptive: consecutive-keyframe pairs needed before the thresholds adapt.",
        1,
        1000000,
    )
    adaptive_min_far_pairs: int = param(
        2000,
        "adaptive: far pairs needed before the thresholds adapt.",
        1,
        1000000000,
    )
    max_candidates: int = param(
        5,
        "At most this many best candidates per keyframe go to verification.",
        1,
        1000,
    )


# --- verification (SequenceVerifier) ---
@dataclass(frozen=True)
class VerificationParams(Section):
    NAME: ClassVar[str] = "verification"

    window_size: int = param(
        20,
        "Keyframes in the window centred on each node of a candidate pair. Online, a "
        "candidate is verified once the w - 1 - w//2 keyframes after it have arrived.",
        3,
        1000,
    )
    window_length_m: float = param(
        0.0,
        "If > 0, the window holds at least this much travel where keyframes are closely "
        "spaced: w = window_length_m / median keyframe spacing (rounded), between window_size "
        "and 2 x window_size, chosen from the run's spacing when its first candidate is "
        "found and kept (0: always window_size keyframes).",
        0.0,
        10000.0,
    )
    k_nearest: int = param(
        2,
        "Each node of window i corresponds to the similarity-weighted mean of its k most "
        "similar nodes of window j (k=1 follows single noisy scans).",
        1,
        100,
    )
    max_mean_residual_m: float = param(
        3.0,
        "Accept when the mean residual of the rigid fit is below this (m).",
        0.0,
        100.0,
    )
    min_matched_pairs: int = param(
        14,
        "Fewer correspondences (kept inliers) than this reject the candidate. 14 of w = "
        "20: the two passes must share most of a window, so a fit on a few nodes near a "
        "crossing, or a window clipped at the start of the data, is not accepted.",
        2,
        1000,
    )
    min_overlap_m: float = param(
        0.0,
        "If > 0, a revisit may share only part of the window (real paths cross and part):"
        " instead of min_matched_pairs, the pairs kept after the inlier refits must cover"
        " this much of window i's path (m), or min_overlap_window_fraction of the window "
        "where the whole window is shorter, with as many pairs as that takes at the "
        "window's keyframe spacing (at least min_overlap_pairs, at most "
        "min_matched_pairs). 0: off.",
        0.0,
        10000.0,
    )
    min_overlap_pairs: int = param(
        6,
        "With min_overlap_m: the fewest kept pairs accepted, however wide the spacing.",
        3,
        1000,
    )
    min_overlap_window_fraction: float = param(
        0.7,
        "With min_overlap_m: where the window's own path is shorter than min_overlap_m / "
        "this, the kept pairs must cover this fraction of it instead.",
        0.0,
        1.0,
    )
    min_node_similarity: float = param(
        0.0,
        "Nodes of window j less similar than this to a node of window i are not used for "
        "its correspondence (zero-similarity nodes never are); fewer pairs fit a wrong T "
        "more easily.",
        0.0,
        1.0,
    )
    min_track_spread_m: float = param(
        1.0,
        "Reject when the matched track of window j has an RMS spread about its centroid "
        "below this (m): a robot standing still gives no rotation, however small the "
        "residual.",
        0.0,
        1000.0,
    )
    min_mean_match_similarity: float = param(
        0.4,
        "Reject when the mean similarity of the used matches, over the matched nodes of "
        "window i, is below this: a real revisit matches most nodes well, a look-alike "
        "only a few (0: off).",
        0.0,
        1.0,
    )
    adaptive_match_fraction: float = param(
        0.5,
        "detection.threshold_mode adaptive: min_mean_match_similarity = s_far + this x "
        "(s_near - s_far).",
        0.0,
        1.0,
    )
    inlier_residual_m: float = param(
        4.0,
        "If > 0, while the worst pair's residual exceeds this it is dropped and the fit "
        "repeated, so nodes where the two passes part ways (partial overlap of the "
        "windows) do not spoil it; residual, pair count and spread are then over the kept"
        " pairs, of which at least min_matched_pairs must remain (0: off, every pair is "
        "kept).",
        0.0,
        100.0,
    )
    forward_backward: bool = param(
        True,
        "Also fit window j onto window i (each node of window j gets its k most similar "
        "nodes of window i) and require the two transforms to agree: T_ij o T_ji must be "
        "the identity within max_fb_translation_m / max_fb_yaw_rad. A true revisit gives "
        "the same transform both ways, a look-alike usually not.",
    )
    max_fb_translation_m: float = param(
        2.0,
        "Forward-backward check: largest displacement of the matched track of window i "
        "(RMS over its nodes) under T_ij o T_ji (m).",
        0.0,
        1000.0,
    )
    max_fb_yaw_rad: float = param(
        0.2,
        "Forward-backward check: largest rotation of T_ij o T_ji (rad).",
        0.0,
        3.15,
    )
    cov_floor_xy_m: float = param(
        0.1,
        "Added in quadrature to the residual-derived x/y standard deviation of a closure "
        "(m), so a lucky near-zero residual does not give an overconfident constraint.",
        0.0,
        100.0,
    )
    cov_spacing_factor: float = param(
        0.41,
        "x/y standard deviation of a closure per metre of keyframe spacing (median "
        "odometry step of the two windows), added in quadrature: a fingerprint tells "
        "which keyframe matches, not where between two keyframes the place lies (uniform "
        "over one spacing at each end: sqrt(1/6) = 0.41). 0: off.",
        0.0,
        10.0,
    )
    cov_spacing_mode: str = param(
        "isotropic",
        "How the keyframe-spacing term (cov_spacing_factor) enters a closure's covariance. "
        "isotropic: added to x and y alike. along_track: as a slide of every match along "
        "the other pass's track (the fit redone with the matches moved along the path): "
        "along the path on a straight window, and on a turning window also as the yaw it "
        "turns the fit by (its lever arm), which the residuals cannot show.",
        choices=("isotropic", "along_track"),
    )
    cov_slide_spread_factor: float = param(
        0.0,
        "If > 0, add to a closure's covariance a slide of every match along the other "
        "pass's track (as cov_spacing_mode along_track) with a standard deviation of this "
        "times the matches' k-best spread (the weighted rms distance of each pair's k most "
        "similar keyframes from their mean): where the similarity is flat along the path, "
        "the match can lie anywhere over that stretch. 0: off.",
        0.0,
        10.0,
    )
    spacing_per_place: bool = param(
        False,
        "Keyframe spacing for the covariance as the path per place (steps shorter than a "
        "tenth of the mean step, a robot standing still, are one place) instead of the "
        "median odometry step, which a window with a stop drives to 0.",
    )
    max_yaw_sigma_rad: float = param(
        0.087,
        "Reject a closure whose yaw standard deviation (its covariance, from the fit's "
        "residuals and the spread of the matched track) exceeds this (rad). 0.087 = 5 "
        "deg: a constraint whose yaw is known only to +-10 deg at 2 sigma bends the graph"
        " more than it helps.",
        0.0,
        10.0,
    )
    yaw_budget_rad: float = param(
        0.0,
        "If > 0, reject a closure whose yaw standard deviation plus the disagreement of "
        "two independent yaw estimates exceeds this (rad): the fit's rotation of the "
        "matched points, and the rotation between the two tracks' walking directions "
        "(the median over the matched pairs). On a track that turns, a match shifted "
        "along the path rotates the fit, not the directions. Where the directions cannot "
        "be told (fewer than 3 moving pairs) the disagreement counts as the yaw sigma. "
        "0.175 = 10 deg, the yaw error that a "
        "true closure may have (evaluation.max_yaw_error_deg). 0: off.",
        0.0,
        10.0,
    )
    yaw_anchor_max_sigma_rad: float = param(
        0.2094,
        "If > max_yaw_sigma_rad, a closure whose yaw standard deviation lies between the "
        "two is not rejected but held until an anchor agrees with it: a verified closure "
        "within max_yaw_sigma_rad, yaw_anchor_min_offset_keyframes to "
        "yaw_anchor_max_offset_keyframes ids away at one end (so that their windows share "
        "at most half their scans and their yaw errors are independent), which, carried "
        "along the odometry, predicts its yaw within yaw_anchor_agreement_rad and its "
        "position within nms_agreement_m (core/yaw_anchor.py). 0.2094 = 12 deg; 0: off.",
        0.0,
        10.0,
    )
    yaw_anchor_agreement_rad: float = param(
        0.035,
        "With yaw_anchor_max_sigma_rad: how far (rad) the anchor's predicted yaw may be "
        "from the held closure's. 0.035 = 2 deg.",
        0.0,
        10.0,
    )
    yaw_anchor_skip_forward_backward: bool = param(
        True,
        "With yaw_anchor_max_sigma_rad: a held closure skips the forward-backward check, "
        "which fits the same two windows both ways; the anchor's agreement, from windows "
        "of its own through the odometry, is its consistency check. On IPIN most held "
        "closures fail forward-backward (the revisit funnel).",
    )
    yaw_anchor_min_agreeing: int = param(
        2,
        "With yaw_anchor_max_sigma_rad: anchored closures fill only the gaps the published "
        "closures leave (none within window_size ids at both ends), through their own NMS, "
        "which publishes nothing from a stretch whose best one is agreed with by fewer "
        "than this many (as min_agreeing_closures; each of them also has an anchor's "
        "independent agreement).",
        0,
        1000,
    )
    yaw_anchor_min_offset_keyframes: int = param(
        10,
        "With yaw_anchor_max_sigma_rad: an anchor lies at least this many ids away at one "
        "end (w/2: windows that share at most half their keyframes).",
        0,
        100000,
    )
    yaw_anchor_max_offset_keyframes: int = param(
        40,
        "With yaw_anchor_max_sigma_rad: an anchor lies at most this many ids away at both "
        "ends; a held closure waits until this many keyframes after its `to` are verified.",
        1,
        100000,
    )
    cov_floor_yaw_rad: float = param(
        0.01,
        "Added in quadrature to the residual-derived yaw standard deviation of a closure (rad).",
        0.0,
        10.0,
    )
    nms_radius_keyframes: int = param(
        10,
        "Of verified closures whose `to` ids and `from` ids both lie within this many "
        "keyframes of each other, only the one with the lowest mean residual is published"
        " (0: no suppression). w/2 gives one closure per ~w/2 keyframes of a long "
        "revisit; it adds up to this many keyframes of delay.",
        0,
        10000,
    )
    nms_agreement_m: float = param(
        1.5,
        "If > 0, NMS publishes from each stretch of neighbouring verified closures the "
        "one that most others agree with (their constraints, carried along the odometry "
        "to its two keyframes, move its `to` keyframe to within this distance of where it"
        " does), ties broken by the lowest residual; 0: the lowest residual (m).",
        0.0,
        100.0,
    )
    nms_rank: str = param(
        "residual",
        "Which of the neighbouring verified closures NMS publishes (among those most others "
        "agree with, see nms_agreement_m). residual: the lowest mean residual (ties: higher "
        "similarity). uncertainty: the smallest determinant of the closure's own (x, y, yaw) "
        "covariance (ties: the lowest residual), the constraint predicted to be most precise"
        " rather than the best-fitting.",
        choices=("residual", "uncertainty"),
    )
    min_agreeing_closures: int = param(
        4,
        "NMS publishes nothing from a stretch whose best closure is agreed with by fewer "
        "than this many verified closures (itself included; with nms_agreement_m = 0 the "
        "stretch size counts; unused when nms_radius_keyframes = 0): one true revisit is "
        "verified at several neighbouring keyframes alike, a look-alike mostly once.",
        0,
        10000,
    )
    odometry_gate_probability: float = param(
        0.99,
        "A closure whose correction lies outside this probability of what the odometry can "
        "have drifted between its two keyframes (chi-square of the position innovation "
        "against the closure's covariance plus the backend's odometry noise model, scaled "
        "as the backend scales it) is held, and published only when a second held closure "
        "agrees with it through the odometry between their ends (pairwise consistency): a "
        "real drift is corrected by every closure after it, a look-alike stays alone. "
        "Closures between sessions are not gated. 1 turns the gate off.",
        0.5,
        1.0,
    )


# --- relocalisation: a new session placed in a loaded map (core/relocaliser.py) ---
@dataclass(frozen=True)
class RelocalisationParams(Section):
    NAME: ClassVar[str] = "relocalisation"

    enabled: bool = param(
        True,
        "A session run against a loaded map is placed in it by fitting its whole track so "
        "far (not a w-keyframe window) onto the map's optimised keyframe positions of the "
        "fingerprints it matches; the verified inter-session closures of a session not yet "
        "placed wait for that fit and are published only if they agree with it. false: "
        "the first verified inter-session closure relocalises, as between live sessions.",
    )
    candidates_per_keyframe: int = param(
        5,
        "Map keyframes (most similar first, at least detection.min_similarity) that each "
        "keyframe of the session may correspond to.",
        1,
        100,
    )
    min_travel_m: float = param(
        12.0,
        "The matched keyframes of the session's track must stand for this much odometry "
        "path (m; each for half the way to its neighbours, a gap counting at most inlier_m) "
        "before they can place the session.",
        0.0,
        10000.0,
    )
    max_track_m: float = param(
        80.0,
        "Only the latest this-many metres of the session's path are fitted, so that its "
        "odometry drift stays small against the fit's residual (m).",
        1.0,
        100000.0,
    )
    inlier_m: float = param(
        3.0,
        "A keyframe matches the fit when one of its map keyframes lies within this of where"
        " the fit puts it (m).",
        0.1,
        100.0,
    )
    max_mean_residual_m: float = param(
        2.0,
        "The refitted matches must have a mean residual below this (m).",
        0.0,
        100.0,
    )
    min_inliers: int = param(
        6,
        "At least this many keyframes of the session must match the fit.",
        2,
        10000,
    )
    min_inlier_fraction: float = param(
        0.6,
        "The keyframes that match the fit must stand for at least this fraction of the path"
        " of the fitted keyframes that have map candidates.",
        0.0,
        1.0,
    )
    min_ambiguity_ratio: float = param(
        1.5,
        "The fit's support (summed similarity of its matches) must exceed that of any fit "
        "placing the session's latest keyframe elsewhere (beyond 2 x inlier_m, or turned "
        "by more than 45 deg) by this factor: a building's look-alike corridors give "
        "several placements.",
        1.0,
        100.0,
    )
    confirm_travel_m: float = param(
        6.0,
        "Placements must pass and agree at every keyframe over this much travel (m) before "
        "the session is placed (each moves the latest keyframe to within agreement_m of "
        "where the one before does): a placement that holds while the robot moves is "
        "confirmed by new fingerprints, one made while it stands still is not.",
        0.0,
        1000.0,
    )
    agreement_m: float = param(
        2.0,
        "Successive placements agree when they put the latest keyframe this close (m).",
        0.0,
        100.0,
    )
    tentative_sigma_floor_m: float = param(
        1.5,
        "A tentative placement (one that passes every test but is not yet confirmed over "
        "confirm_travel_m) is reported with the fit's covariance of the latest keyframe and "
        "this x/y standard deviation added in quadrature (m): the fit's residuals cannot "
        "show a shift common to all its matches (WiFine: 3-4 m off at a fit's sigma of "
        "0.5-1 m). Tentatives are published on wifi_loop_closure/relocalisation_tentative, "
        "recorded in summary.json; they do not move map->odom.",
        0.0,
        100.0,
    )
    method: str = param(
        "fit",
        "How a session is placed: fit (the track's fit, its tests and confirm_travel_m of "
        "agreeing fits) or sequence (a histogram filter over the map's cells and headings "
        "accumulates every fingerprint's similarity, core/sequence_filter.py; the session is "
        "placed once sequence_min_mass of the posterior lies within 1.5 x inlier_m of its "
        "mode and of where the track's fit puts the latest keyframe, the fit passing its "
        "geometric tests: inliers, travel, spread, residual; docs/maps.md).",
        choices=("fit", "sequence"),
    )
    sequence_min_mass: float = param(
        0.9,
        "method sequence: the share of the filter's posterior that must lie within "
        "1.5 x inlier_m of its mode and of the fit's placement.",
        0.0,
        1.0,
    )
    similarity_bar_from_map: bool = param(
        True,
        "The bar on a placement's mean match similarity is the lower of "
        "verification.min_mean_match_similarity and the map's own level s_far + "
        "verification.adaptive_match_fraction x (s_near - s_far), measured once at load "
        "from its keyframes (consecutive ones: s_near; ones further apart than "
        "detection.adaptive_far_m in the map frame: the detection.adaptive_far_quantile "
        "level s_far). false: the verification bar alone.",
    )


# --- backend (PoseGraphBackend) ---
@dataclass(frozen=True)
class BackendParams(Section):
    NAME: ClassVar[str] = "backend"

    prior_sigma_xy_m: float = param(
        0.01,
        "Prior on the first keyframe, x/y (m).",
        1e-06,
        100.0,
    )
    prior_sigma_yaw_rad: float = param(
        0.01,
        "Prior on the first keyframe, yaw (rad).",
        1e-06,
        10.0,
    )
    odom_sigma_xy_min_m: float = param(
        0.01,
        "Odometry factor noise floor, x/y (m).",
        1e-06,
        100.0,
    )
    odom_sigma_xy_per_m: float = param(
        0.02,
        "Odometry factor x/y sigma growth per metre travelled between two keyframes "
        "(m/m); linear, since scale and heading bias give errors proportional to path "
        "length. 0.02 is a 2% scale error (typical of wheel odometry; LiDAR-inertial "
        "odometry is tighter).",
        0.0,
        10.0,
    )
    odom_sigma_yaw_min_rad: float = param(
        0.001,
        "Odometry factor noise floor, yaw (rad).",
        1e-06,
        10.0,
    )
    odom_sigma_yaw_per_m: float = param(
        0.001,
        "Odometry factor yaw sigma growth per metre travelled (rad/m): gyro noise and bias.",
        0.0,
        10.0,
    )
    odom_sigma_yaw_per_rad: float = param(
        0.02,
        "Odometry factor yaw sigma growth per radian turned between two keyframes "
        "(rad/rad): a gyro scale error makes turns wrong in proportion.",
        0.0,
        10.0,
    )
    loop_sigma_xy_min_m: float = param(
        0.5,
        "Floor on a loop closure's x/y sigma (m): a WiFi-derived constraint is never "
        "trusted more than this, whatever covariance the verification reports.",
        0.0001,
        100.0,
    )
    loop_sigma_yaw_min_rad: float = param(
        1.0,
        "Floor on a loop closure's yaw sigma (rad). A WiFi closure's yaw comes from the "
        "shape of two short odometry tracks and is rougher than its position; 1.0 makes a "
        "closure a position constraint and leaves the heading to the odometry, which "
        "several closures still correct. Lower it when closures come with a trustworthy "
        "heading.",
        1e-05,
        10.0,
    )
    odom_noise_scale: str = param(
        "adaptive",
        "adaptive: the odometry noise model's covariance is multiplied by a factor "
        "lambda estimated from the run's own closures (the maximum a posteriori value given"
        " their position innovations against the odometry, under a log-normal prior of "
        "odom_noise_scale_prior around 1), so odometry that drifts less than the model says "
        "is trusted more and closures bend it less; fixed: lambda = 1.",
        choices=("adaptive", "fixed"),
    )
    odom_noise_scale_prior: float = param(
        4.0,
        "How far (a factor, one sigma of the log-normal prior) lambda may be from 1 before "
        "any closure is seen; the closures' evidence grows with their number.",
        1.01,
        1000.0,
    )
    robust_kernel: str = param(
        "cauchy",
        "Robust kernel on loop-closure factors.",
        choices=("cauchy", "huber", "none"),
    )
    robust_kernel_scale: float = param(
        3.0,
        "Kernel scale, in whitened units (sigmas of the closure's own covariance). A true"
        " closure arrives as far off as the drift, so a small scale all but ignores true "
        "closures after long drift, and a large one lets false closures bend the map.",
        0.01,
        1000.0,
    )
    loop_extra_iterations: int = param(
        1,
        "Extra iSAM2 update() calls after an update that closes loops, so the robust "
        "reweighting settles at once rather than over the next keyframes; made when the "
        "estimate is next read (map->odom, the poses, a relocalisation) unless the next "
        "update comes first and settles it itself. Each costs about one more loop update.",
        0,
        100,
    )
    update_every_keyframes: int = param(
        20,
        "iSAM2 is updated once per this many keyframes, with every keyframe and loop "
        "closure that arrived since (a closure waits for at most N-1 more keyframes; reading "
        "the optimised poses, a relocalisation and the backend node's flush timer, "
        "ros.backend_flush_period_s, apply what waits at once). A closure of a revisit "
        "re-eliminates the loop it closes, and the closures of consecutive keyframes close "
        "nearly the same loop: one update for them costs about one closure. 1: an update "
        "per keyframe and per closure.",
        1,
        1000,
    )
    loop_update_every_keyframes: int = param(
        200,
        "A loop closure that the current estimate already satisfies within the closure's "
        "covariance (Mahalanobis distance squared <= 2.37, the chi-square median for 3 "
        "dof) waits for iSAM2 until this many keyframes "
        "have come since the first such closure, and goes in one update with what waits "
        "with it; the keyframes in between go every update_every_keyframes as odometry, and "
        "a closure that disagrees goes with them (with it, all that wait). On a long lapped "
        "session most updates closed loops and each re-eliminated the loops it closed; the "
        "closures that agree add little to the map. Reading the optimised poses, a "
        "relocalisation, flush() and the backend node's flush timer "
        "(ros.backend_flush_period_s) apply them at once. 0, or update_every_keyframes 1: "
        "closures go with the keyframes' next update.",
        0,
        100000,
    )
    loop_spacing_m: float = param(
        0.0,
        "A loop closure that the current estimate already satisfies (as for "
        "loop_update_every_keyframes) adds no factor when a loop factor in the graph already "
        "ties a keyframe within this distance travelled of the closure's newer keyframe: "
        "status 'thinned'. It is still published and still informs the odometry noise "
        "scale. Each closure between laps adds fill-in to iSAM2's Bayes tree, whose memory "
        "grows faster than the keyframes on a lapped session; thinning trades some of the "
        "map's accuracy for it (docs/performance.md). 0: every closure adds a factor.",
        0.0,
        1000.0,
    )
    relinearize_threshold: float = param(
        0.1,
        "iSAM2 relinearises a variable once its tangent-space delta (m, m, rad) exceeds "
        "this (GTSAM's default); each relinearisation re-eliminates it and everything above "
        "it in the Bayes tree, which on a long lapped session reaches the large cliques "
        "where the laps meet. Smaller values come closer to a batch solve at a higher cost "
        "per update; 0.2 cut iSAM2's work by a quarter but settled 20 cm from batch LM on "
        "16 m of drift (docs/performance.md).",
        1e-06,
        10.0,
    )
    relinearize_skip: int = param(
        1,
        "iSAM2 checks which variables to relinearise every N updates; an update owed a "
        "settling iteration (loop_extra_iterations), iterate() and the end of a run "
        "relinearise regardless. 10 (GTSAM's default) cut iSAM2's work on the simulated 4 h "
        "session by 38 %, but after 30 m of drift with a tight kernel it left true closures "
        "discounted (docs/performance.md).",
        1,
        1000,
    )
    max_pending_closures: int = param(
        100,
        "Closures naming a keyframe not yet seen wait in a queue of this size.",
        0,
        100000,
    )


# The core's sections, in the order the registry lists them.
CORE_SECTIONS: tuple[type[Section], ...] = (
    FingerprintParams,
    SimilarityParams,
    KeyframeParams,
    DetectionParams,
    VerificationParams,
    RelocalisationParams,
    BackendParams,
)

_INDEX: dict[tuple[type[Section], ...], dict[str, Param]] = {}


def index(sections: tuple[type[Section], ...]) -> dict[str, Param]:
    """The parameters of `sections` by name, in order."""
    found = _INDEX.get(sections)
    if found is None:
        found = _INDEX[sections] = {p.name: p for p in params_of(sections)}
    return found


def get(name: str) -> Param:
    """A core parameter by name (wifi_loop_closure.params.get knows every package's)."""
    try:
        return index(CORE_SECTIONS)[name]
    except KeyError:
        raise ParameterError(f"unknown parameter '{name}'") from None


def default_of(name: str) -> Any:
    """The default of a core parameter, for function defaults elsewhere, so that each default
    is written once, in its section."""
    return get(name).default


def validate(name: str, value: Any) -> Any:
    """Return `value` coerced to the parameter's type, or raise ParameterError naming it."""
    return get(name).validate(value)


class Config(Mapping[str, Any]):
    """A complete, validated set of parameter values; `cfg.section('detection')` is the typed
    DetectionParams. This class holds the core's sections (what the core's objects read);
    wifi_loop_closure.params.Config, its subclass, holds every package's."""

    SECTIONS: ClassVar[tuple[type[Section], ...]] = CORE_SECTIONS

    def __init__(self, overrides: Mapping[str, Any] | None = None):
        known = index(type(self).SECTIONS)
        values = {name: p.default for name, p in known.items()}
        for name, value in (overrides or {}).items():
            p = known.get(name)
            if p is None:
                raise ParameterError(f"unknown parameter '{name}'")
            values[name] = p.validate(value)
        self._values = values
        self._sections: dict[str, Section] = {}

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    @overload
    def section(self, section: Literal["fingerprint"]) -> FingerprintParams: ...
    @overload
    def section(self, section: Literal["similarity"]) -> SimilarityParams: ...
    @overload
    def section(self, section: Literal["keyframes"]) -> KeyframeParams: ...
    @overload
    def section(self, section: Literal["detection"]) -> DetectionParams: ...
    @overload
    def section(self, section: Literal["verification"]) -> VerificationParams: ...
    @overload
    def section(self, section: Literal["relocalisation"]) -> RelocalisationParams: ...
    @overload
    def section(self, section: Literal["backend"]) -> BackendParams: ...
    @overload
    def section(self, section: str) -> Section: ...

    def section(self, section: str) -> Section:
        """The typed, frozen values of one section (built once per Config)."""
        found = self._sections.get(section)
        if found is None:
            cls = next((s for s in type(self).SECTIONS if s.NAME == section), None)
            if cls is None:
                raise ParameterError(f"unknown parameter section '{section}'")
            found = self._sections[section] = cls.from_config(self)
        return found

    def replace(self, **overrides: Any) -> Self:
        """A copy with some values changed; keys use '__' for '.' (detection__min_similarity)."""
        merged = dict(self._values)
        merged.update({k.replace("__", "."): v for k, v in overrides.items()})
        return type(self)(merged)

    def as_dict(self) -> dict[str, Any]:
        return dict(self._values)
