"""Relocalisation against a saved map (issues 11 §4 and 16), default parameters, every case.

Cases (a map from one session, saved and loaded through core/map_store, then another session
run against it as `wifi-lc process --map` does):
- ipin: each trial, map from repetition 01, relocalise repetitions 02, 03, 04;
- ms_ilc: each floor, map session k, relocalise session k+1 (the loader's session plan);
- wifine: each floor, map walk 1, relocalise walks 2-10 from their start, and a segment of
  about 20 scans (2 minutes) cut from the middle of walk 2: a robot switched on somewhere;
- sim: a map of seed 0's world (900 s), sessions 1-5 in the same world (another route, start
  and seed, 600 s each).

The relocalising session's odometry gets its own drift seed and starts in a frame unrelated
to the map (a random rigid offset), as a robot switched on anywhere would: nothing but the
WiFi closures can place it. Per case: relocalised, travel and time before relocalising, the
relocalisation error (its keyframe's position in the map frame against ground truth; the
map frame tied to ground truth by a rigid fit over the map's own keyframes), wrong (error >
3 m), inter-session closures and their precision, ATE of the session in the map frame
without alignment. Per dataset: share relocalised, share within 30 m of travel, median
travel, median and worst error, wrong relocalisations.

Goals: >= 90 % relocalised within 30 m, error <= 3 m, none wrong (ipin, wifine); ATE in the
map frame <= 1 m (sim).

    python bench/relocalisation.py                       # everything, 2 jobs
    python bench/relocalisation.py --datasets sim,ms_ilc --jobs 2
    python bench/relocalisation.py --smoke                # the simulator, one session
    python bench/relocalisation.py --smoke                # the simulator, one session
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
sys.path.insert(0, str(BENCH))
import workload as wl  # noqa: E402

DATASETS_ROOT = REPO / ".." / "shared" / "datasets"
ALL_DATASETS = ("ipin", "ms_ilc", "wifine", "sim")
WITHIN_M = 30.0
GOALS = {"share_within_30m": 0.9, "max_error_m": 3.0, "wrong": 0, "sim_ate_map_frame_m": 1.0}
SEGMENT_HALF_S = 60.0
ROW_KEYS = (
    "dataset",
    "case",
    "map_keyframes",
    "keyframes",
    "relocalised",
    "relocalisation_travel_m",
    "relocalisation_after_s",
    "relocalisation_error_m",
    "relocalisation_wrong",
    "inter_session_closures",
    "inter_session_precision",
    "ate_map_frame_m",
    "tentative_placements",
    "first_tentative_travel_m",
    "first_tentative_error_m",
    "first_tentative_sigma_m",
    "tentatives_beyond_3_sigma",
    "wall_time_s",
    "error",
)
# per case, where the travel went before relocalising (eval/relocalisation.placement_trace)
TRACE_KEYS = (
    "lead_m",
    "inliers_m",
    "latest_m",
    "travel_m",
    "similarity_m",
    "spread_m",
    "residual_m",
    "ambiguity_m",
    "all_m",
    "accepted_m",
    "false_all_m",
)


@dataclass(frozen=True)
class Task:
    """One map and the sessions relocalised against it (run in one worker)."""

    dataset: str
    label: str
    map_source: dict
    sessions: list[tuple[str, dict]] = field(default_factory=list)  # (case label, source)
    cost: float = 1.0


# ------------------------------------------------------------------ loaders
class _Window:
    """The events of a loader between two stamps (a segment cut from a session)."""

    def __init__(self, loader, lo: float, hi: float):
        self.inner, self.lo, self.hi = loader, lo, hi
        self.name = f"{loader.name}[{lo:.0f}..{hi:.0f}]"
        self.stats = getattr(loader, "stats", None)
        self._events = [e for e in loader if lo <= e.stamp <= hi]

    def __iter__(self):
        return iter(self._events)

    def __len__(self) -> int:
        return len(self._events)


class _Offset:
    """Odometry moved into an unrelated frame: p -> D o p for a fixed rigid D."""

    def __init__(self, loader, offset):
        self.inner, self.offset = loader, offset
        self.name = loader.name
        self.stats = getattr(loader, "stats", None)

    def __iter__(self):
        from wifi_loop_closure.core.events import OdometryEvent
        from wifi_loop_closure.core.planar import compose
        from wifi_loop_closure.core.types import OdometrySample, Pose2

        for e in self.inner:
            if isinstance(e, OdometryEvent):
                s = e.sample
                p = compose(self.offset, Pose2(s.x, s.y, s.yaw))
                yield OdometryEvent(e.stamp, OdometrySample(s.stamp, p.x, p.y, p.yaw))
            else:
                yield e

    def __len__(self) -> int:
        return len(self.inner)


def open_loader(src: dict):
    kind = src["kind"]
    seed = src.get("seed", 0)
    if kind == "ipin":
        from wifi_loop_closure.dataloaders.ipin2023 import Ipin2023Loader

        loader = Ipin2023Loader(src["root"], src["trial"], src["repetitions"], seed=seed)
    elif kind == "ms_ilc":
        from wifi_loop_closure.dataloaders.ms_ilc import MsIlcLoader

        loader = MsIlcLoader(src["root"], src["floor"], src["session"], seed=seed)
    elif kind == "wifine":
        from wifi_loop_closure.dataloaders.wifine import WifineLoader

        loader = WifineLoader(src["root"], src["floor"], src["walks"], seed=seed)
    elif kind == "sim":
        from wifi_loop_closure.dataloaders.simulation import SimulationLoader
        from wifi_loop_closure.sim.config import SimConfig

        loader = SimulationLoader(
            SimConfig(
                seed=0,
                session_seed=src["session_seed"],
                duration_s=src["duration_s"],
                start_time_s=1.7e9 + 86400.0 * (src["session_seed"] + 1),
            )
        )
    else:
        raise ValueError(f"unknown source kind {kind!r}")
    if src.get("segment"):
        stamps = [e.stamp for e in loader]
        mid = 0.5 * (stamps[0] + stamps[-1])
        loader = _Window(loader, mid - SEGMENT_HALF_S, mid + SEGMENT_HALF_S)
    if src.get("offset"):
        from wifi_loop_closure.core.types import Pose2

        loader = _Offset(loader, Pose2(*src["offset"]))
    return loader


def _offset(rng: np.random.Generator) -> list[float]:
    return [
        float(rng.uniform(-200, 200)),
        float(rng.uniform(-200, 200)),
        float(rng.uniform(-math.pi, math.pi)),
    ]


# ------------------------------------------------------------------ which cases
def ipin_tasks(root: Path, rng) -> list[Task]:
    from wifi_loop_closure.dataloaders.ipin2023 import is_ipin2023, trials

    if not is_ipin2023(root):
        return []
    out = []
    for t in trials(root):
        base = {"kind": "ipin", "root": str(root), "trial": t}
        out.append(
            Task(
                "ipin",
                f"t{t:02d}",
                {**base, "repetitions": [1]},
                [
                    (
                        f"t{t:02d}/r{r:02d}",
                        {**base, "repetitions": [r], "seed": r, "offset": _offset(rng)},
                    )
                    for r in (2, 3, 4)
                ],
                4.0,
            )
        )
    return out


def ms_ilc_tasks(root: Path, rng) -> list[Task]:
    from wifi_loop_closure.dataloaders.ms_ilc import MsIlcLoader

    base_dir = root / "wifi_waypoint"
    if not base_dir.is_dir():
        return []
    out = []
    for floor in sorted(p.name for p in base_dir.iterdir() if p.is_dir()):
        n = len(MsIlcLoader(root, floor).session_plan)
        for k in range(n - 1):
            base = {"kind": "ms_ilc", "root": str(root), "floor": floor}
            out.append(
                Task(
                    "ms_ilc",
                    f"{floor}/s{k}",
                    {**base, "session": k},
                    [
                        (
                            f"{floor}/s{k}->s{k + 1}",
                            {**base, "session": k + 1, "seed": k + 1, "offset": _offset(rng)},
                        )
                    ],
                    2.0,
                )
            )
    return out


def wifine_tasks(root: Path, rng) -> list[Task]:
    from wifi_loop_closure.dataloaders import wifine

    if not wifine.is_wifine(root):
        return []
    out = []
    for floor, numbers in sorted(wifine.available_walks(root).items()):
        if not numbers:
            continue
        base = {"kind": "wifine", "root": str(root), "floor": floor}
        later = [n for n in numbers if n != numbers[0]][:9]
        cases = [
            (f"F{floor}/w{n:02d}", {**base, "walks": [n], "seed": n, "offset": _offset(rng)})
            for n in later
        ]
        if later:
            cases.append(
                (
                    f"F{floor}/w{later[0]:02d}-middle",
                    {
                        **base,
                        "walks": [later[0]],
                        "seed": 100 + later[0],
                        "segment": True,
                        "offset": _offset(rng),
                    },
                )
            )
        out.append(Task("wifine", f"F{floor}", {**base, "walks": [numbers[0]]}, cases, len(cases)))
    return out


def sim_tasks(rng, smoke: bool = False) -> list[Task]:
    base = {"kind": "sim", "session_seed": -1, "duration_s": 500.0 if smoke else 900.0}
    cases = [
        (
            f"session{s}",
            {
                "kind": "sim",
                "session_seed": s,
                "duration_s": 300.0 if smoke else 600.0,
                "offset": _offset(rng),
            },
        )
        for s in range(1, 2 if smoke else 6)
    ]
    return [Task("sim", "seed0", base, cases, 10.0)]


def plan(datasets: list[str], root: Path, seed: int = 0, smoke: bool = False) -> list[Task]:
    rng = np.random.default_rng(seed)
    out: list[Task] = []
    for d in datasets:
        if d == "ipin":
            out += ipin_tasks(root / "ipin2023_track3", rng)
        elif d == "ms_ilc":
            out += ms_ilc_tasks(root / "ms_ilc2020", rng)
        elif d == "wifine":
            out += wifine_tasks(root / "wifine", rng)
        elif d == "sim":
            out += sim_tasks(rng, smoke)
    return out


# ------------------------------------------------------------------ one task
def default_config(overrides: list[str] | None = None):
    from wifi_loop_closure.cli.config_args import config_from_args

    return config_from_args(argparse.Namespace(params=None, set=list(overrides or [])))


def error_rows(task: Task, error: str) -> list[dict]:
    """A row per case of `task` that could not run, with `error` set."""
    return [
        dict({k: None for k in ROW_KEYS}, dataset=task.dataset, case=label, error=error)
        for label, _ in task.sessions
    ]


def run_task(task: Task, overrides: list[str] | None = None, traces: bool = False) -> list[dict]:
    """Rows of one map's cases; failures become rows with `error` set. `traces`: each row
    also gets the relocaliser's trace, step by step, with each best fit's error."""
    from wifi_loop_closure import pipeline, results
    from wifi_loop_closure.core.map_store import load_map, save_map
    from wifi_loop_closure.eval.relocalisation import (
        evaluate_session,
        placement_trace,
        sequence_errors,
        trace_errors,
    )

    cfg = default_config(overrides)
    rows = []
    try:
        started = time.perf_counter()
        built = pipeline.run(open_loader(task.map_source), cfg, progress=False)
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "map.db"
            save_map(path, built.merged_map(results.ground_truth_at_keyframes(built)))
            wmap = load_map(path, cfg)
        map_time = time.perf_counter() - started
    except Exception as exc:  # noqa: BLE001 - reported in the rows
        traceback.print_exc()
        return error_rows(task, f"map: {type(exc).__name__}: {exc}")
    for label, src in task.sessions:
        row: dict = {k: None for k in ROW_KEYS}
        row.update(dataset=task.dataset, case=label, map_keyframes=len(wmap))
        started = time.perf_counter()
        try:
            result = pipeline.run(open_loader(src), cfg, progress=False, prior_map=wmap)
            row["keyframes"] = len(result.keyframes)
            gt_kf = results.ground_truth_at_keyframes(result)
            ev = evaluate_session(result, gt_kf)
            for k in ROW_KEYS:
                if k in ev.summary:
                    row[k] = ev.summary[k]
            row["trace"] = placement_trace(result, gt_kf)
            if traces:
                start = result.keyframes[0].travelled_distance_m if result.keyframes else 0.0
                kf_xy = {k.id: k.pose for k in result.keyframes}
                row["steps"] = [
                    dict(
                        travel_m=st.travel_m - start,
                        error_m=err,
                        tests=st.tests,
                        support=st.support,
                        rival_support=st.rival_support,
                        chain_m=st.chain_m,
                        accepted=st.accepted,
                        best=st.best,
                        xy=[kf_xy[st.keyframe_id].x, kf_xy[st.keyframe_id].y],
                        sequence_error_m=seq_err,
                        **st.measures,
                    )
                    for st, err, seq_err in zip(
                        result.relocalisation_trace,
                        trace_errors(result, gt_kf),
                        sequence_errors(result, gt_kf),
                        strict=True,
                    )
                ]
        except Exception as exc:  # noqa: BLE001
            row["error"] = f"{type(exc).__name__}: {exc}"
            traceback.print_exc()
        row["wall_time_s"] = time.perf_counter() - started + map_time / len(task.sessions)
        rows.append(row)
    return rows


# ------------------------------------------------------------------ report
def aggregate(rows: list[dict]) -> dict:
    ok = [r for r in rows if not r.get("error")]
    rel = [r for r in ok if r["relocalised"]]
    within = [
        r
        for r in rel
        if r["relocalisation_travel_m"] is not None and r["relocalisation_travel_m"] <= WITHIN_M
    ]
    errs = [r["relocalisation_error_m"] for r in rel if r["relocalisation_error_m"] is not None]
    travel = [r["relocalisation_travel_m"] for r in rel]
    ates = [r["ate_map_frame_m"] for r in rel if r["ate_map_frame_m"] is not None]
    prec = [r["inter_session_precision"] for r in ok if r["inter_session_precision"] is not None]
    # the tentative placement (core/relocaliser.Tentative): what a robot sees before that
    tent = [r for r in ok if r.get("first_tentative_travel_m") is not None]
    tent_err = [
        r["first_tentative_error_m"] for r in tent if r["first_tentative_error_m"] is not None
    ]
    return {
        "cases": len(rows),
        "failed": len(rows) - len(ok),
        "relocalised": len(rel),
        "share_relocalised": len(rel) / len(rows) if rows else None,
        "share_within_30m": len(within) / len(rows) if rows else None,
        "median_travel_m": float(np.median(travel)) if travel else None,
        "median_error_m": float(np.median(errs)) if errs else None,
        "max_error_m": max(errs) if errs else None,
        "wrong": sum(bool(r["relocalisation_wrong"]) for r in rel),
        "mean_inter_session_precision": float(np.mean(prec)) if prec else None,
        "median_ate_map_frame_m": float(np.median(ates)) if ates else None,
        "tentative": len(tent),
        "share_tentative_within_30m": (
            sum(r["first_tentative_travel_m"] <= WITHIN_M for r in tent) / len(rows)
            if rows
            else None
        ),
        "median_first_tentative_travel_m": (
            float(np.median([r["first_tentative_travel_m"] for r in tent])) if tent else None
        ),
        "median_first_tentative_error_m": float(np.median(tent_err)) if tent_err else None,
        "median_first_tentative_sigma_m": (
            float(np.median([r["first_tentative_sigma_m"] for r in tent])) if tent else None
        ),
        "first_tentative_wrong": sum(e > 3.0 for e in tent_err),
        "cases_tentative_beyond_3_sigma": sum(
            bool(r.get("tentatives_beyond_3_sigma")) for r in tent
        ),
    }


def _f(v, nd: int = 2) -> str:
    return wl.table_cell(v, nd)


HEADER = [
    "dataset",
    "case",
    "map kf",
    "kf",
    "relocalised",
    "travel m",
    "after s",
    "error m",
    "wrong",
    "inter closures",
    "inter precision",
    "ATE map m",
]
AGG_HEADER = [
    "dataset",
    "cases",
    "relocalised",
    "within 30 m",
    "median travel m",
    "median error m",
    "max error m",
    "wrong",
    "inter precision",
    "median ATE map m",
]


def table_rows(rows):
    return [
        [
            r["dataset"],
            r["case"],
            _f(r["map_keyframes"]),
            _f(r["keyframes"]),
            "ERROR" if r.get("error") else _f(r["relocalised"]),
            _f(r["relocalisation_travel_m"], 1),
            _f(r["relocalisation_after_s"], 0),
            _f(r["relocalisation_error_m"]),
            _f(r["relocalisation_wrong"]),
            _f(r["inter_session_closures"]),
            _f(r["inter_session_precision"]),
            _f(r["ate_map_frame_m"]),
        ]
        for r in rows
    ]


TRACE_HEADER = [
    "dataset",
    "case",
    "true leads",
    "inliers",
    "latest",
    "travel",
    "similarity",
    "spread",
    "residual",
    "ambiguity",
    "all",
    "accepted",
    "wrong passes all",
]


def trace_rows(rows):
    """Per case, the travel (m) at which the true placement first led, first passed each
    test, passed all, and was accepted; and when a wrong one first passed all."""
    return [
        [r["dataset"], r["case"], *(_f((r.get("trace") or {}).get(k), 1) for k in TRACE_KEYS)]
        for r in rows
    ]


def agg_rows(aggs: dict):
    return [
        [
            d,
            _f(a["cases"]),
            f"{a['relocalised']} ({_f(a['share_relocalised'])})",
            _f(a["share_within_30m"]),
            _f(a["median_travel_m"], 1),
            _f(a["median_error_m"]),
            _f(a["max_error_m"]),
            _f(a["wrong"]),
            _f(a["mean_inter_session_precision"]),
            _f(a["median_ate_map_frame_m"]),
        ]
        for d, a in aggs.items()
    ]


TENTATIVE_HEADER = [
    "dataset",
    "cases",
    "with a tentative",
    "within 30 m",
    "median first travel m",
    "median first error m",
    "median first sigma m",
    "first > 3 m",
    "cases beyond 3 sigma",
]


def tentative_rows(aggs: dict):
    return [
        [
            d,
            _f(a["cases"]),
            _f(a["tentative"]),
            _f(a["share_tentative_within_30m"]),
            _f(a["median_first_tentative_travel_m"], 1),
            _f(a["median_first_tentative_error_m"]),
            _f(a["median_first_tentative_sigma_m"]),
            _f(a["first_tentative_wrong"]),
            _f(a["cases_tentative_beyond_3_sigma"]),
        ]
        for d, a in aggs.items()
    ]


def md_table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(map(str, r)) + " |" for r in rows])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--datasets",
        default=",".join(ALL_DATASETS),
        help=f"comma-separated, of {', '.join(ALL_DATASETS)}",
    )
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--root", type=Path, default=DATASETS_ROOT)
    ap.add_argument(
        "--out",
        type=Path,
        default=wl.RESULTS,
        help="folder for relocalisation.json and .md (default bench/results)",
    )
    ap.add_argument("--limit", type=int, default=None, help="at most N maps (a quick look)")
    ap.add_argument(
        "--smoke", action="store_true", help="the simulator only, one session (a quick check)"
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter override, as for wifi-lc (repeatable; measuring alternatives)",
    )
    ap.add_argument(
        "--traces",
        action="store_true",
        help="also write relocalisation_traces.json: every step of every case's placement",
    )
    args = ap.parse_args(argv)
    datasets = ["sim"] if args.smoke else [d for d in args.datasets.split(",") if d]
    unknown = set(datasets) - set(ALL_DATASETS)
    if unknown:
        ap.error(f"unknown datasets: {', '.join(sorted(unknown))}")
    tasks = sorted(plan(datasets, args.root, smoke=args.smoke), key=lambda t: -t.cost)[: args.limit]
    print(
        f"{len(tasks)} maps, {sum(len(t.sessions) for t in tasks)} sessions against them, "
        f"{args.jobs} jobs",
        flush=True,
    )
    started = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = {pool.submit(run_task, t, args.set, args.traces): t for t in tasks}
        for fut in as_completed(futures):
            t = futures[fut]
            try:
                got = fut.result()
            except Exception as exc:  # noqa: BLE001 - a crashed worker: rows with the error
                got = error_rows(t, f"worker: {exc}")
            rows += got
            for r in got:
                print(
                    f"  {r['dataset']}:{r['case']}: relocalised {_f(r['relocalised'])}, "
                    f"travel {_f(r['relocalisation_travel_m'], 1)} m, error "
                    f"{_f(r['relocalisation_error_m'])} m"
                    + (f" ERROR {r['error']}" if r.get("error") else ""),
                    flush=True,
                )
    order = {d: n for n, d in enumerate(ALL_DATASETS)}
    rows.sort(key=lambda r: (order[r["dataset"]], r["case"]))
    aggs = {
        d: aggregate([r for r in rows if r["dataset"] == d])
        for d in datasets
        if any(r["dataset"] == d for r in rows)
    }
    wl.print_table("relocalisation against a saved map", HEADER, table_rows(rows))
    wl.print_table(
        "where the travel went (m, with the true placement leading)", TRACE_HEADER, trace_rows(rows)
    )
    wl.print_table("per dataset", AGG_HEADER, agg_rows(aggs))
    wl.print_table(
        "tentative placements (before the confirmed one)", TENTATIVE_HEADER, tentative_rows(aggs)
    )
    if args.traces:
        (args.out / "relocalisation_traces.json").parent.mkdir(parents=True, exist_ok=True)
        (args.out / "relocalisation_traces.json").write_text(
            json.dumps({f"{r['dataset']}:{r['case']}": r.pop("steps", []) for r in rows}) + "\n"
        )
    report = {
        "smoke": args.smoke,
        "overrides": args.set,
        "rows": rows,
        "aggregates": aggs,
        "goals": GOALS,
        "wall_time_s": time.perf_counter() - started,
        "machine": wl.machine(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "relocalisation.json").write_text(json.dumps(report, indent=1) + "\n")
    (args.out / "relocalisation.md").write_text(
        "## Per dataset\n\n"
        + md_table(AGG_HEADER, agg_rows(aggs))
        + "\n\n## Tentative placements\n\nThe first placement that passed every test before"
        " it was confirmed (what a robot sees first, with its covariance), and the cases where"
        " a tentative placement lay more than 3 sigma from the truth.\n\n"
        + md_table(TENTATIVE_HEADER, tentative_rows(aggs))
        + "\n\n## Per case\n\n"
        + md_table(HEADER, table_rows(rows))
        + "\n\n## Where the travel went\n\nTravel (m) at which the true placement first"
        " led, first passed each acceptance test while leading, passed all of them, and was"
        " accepted (after confirm_travel_m of agreement); and the first travel at which a wrong"
        " placement passed every test.\n\n" + md_table(TRACE_HEADER, trace_rows(rows)) + "\n"
    )
    print(f"wrote {args.out}/relocalisation.json and relocalisation.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
