"""Figure 3: offline `wifi-lc process` throughput, in multiples of real time.

A dense-AP session (bench/workload.py; 1 h by default) is written as a rosbag2 bag (MCAP,
as `wifi-lc simulate` writes it; not timed), then `pipeline.run` runs over the bag's
RosbagLoader exactly as `wifi-lc process` calls it (bag reading and deserialisation,
keyframing, detection, iSAM2; outputs and plots are not written). Throughput = recorded
duration / wall time. With --profile, pyinstrument writes where the time goes
(bench/results/offline_profile.txt).

    python bench/bench_offline.py [--smoke] [--duration-s 3600] [--profile]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl

from wifi_loop_closure import pipeline
from wifi_loop_closure.dataloaders.rosbag import RosbagLoader
from wifi_loop_closure.params import Config
from wifi_loop_closure.sim.output import write_run

NAME = "offline"


def _phase_times(bag: Path) -> dict:
    """Wall time of reading the bag alone (iterate the loader, no processing)."""
    t = time.perf_counter()
    n = sum(1 for _ in RosbagLoader(bag))
    return {"read_bag_s": time.perf_counter() - t, "events": n}


def run(duration_s: float, profile_to: Path | None = None) -> dict:
    sim_run = wl.load_run(wl.dense_config(duration_s))
    with tempfile.TemporaryDirectory(prefix="wlc_bench_") as tmp:
        bag = Path(tmp) / "session"
        t = time.perf_counter()
        write_run(sim_run, bag)
        write_s = time.perf_counter() - t
        loader = RosbagLoader(bag)
        cfg = Config()
        profiler = None
        if profile_to is not None:
            from pyinstrument import Profiler

            profiler = Profiler(interval=0.002)
            profiler.start()
        res = pipeline.run(loader, cfg, progress=False)
        if profiler is not None:
            profiler.stop()
            profile_to.parent.mkdir(parents=True, exist_ok=True)
            profile_to.write_text(profiler.output_text(unicode=False, color=False, show_all=False))
        read = _phase_times(bag)
    det = res.counters["detector"]
    return {
        "figure": 3,
        "name": NAME,
        "config": {"duration_s": duration_s, "visibility": wl.visibility(sim_run)},
        "bag_write_s_not_timed": write_s,
        "wall_time_s": res.wall_time_s,
        "data_duration_s": res.data_duration_s,
        "realtime_factor": res.realtime_factor,
        "events": res.events,
        "keyframes": len(res.keyframes),
        "closures": len(res.closures),
        "per_keyframe_ms": 1e3 * res.wall_time_s / max(len(res.keyframes), 1),
        "read_bag_only_s": read["read_bag_s"],
        "detector_counters": det,
        "profile": str(profile_to) if profile_to else None,
    }


def report(res: dict) -> None:
    wl.print_table(
        f"Figure 3: offline processing of a {res['data_duration_s'] / 60:.0f} min session",
        [
            "data (s)",
            "wall (s)",
            "x real time",
            "keyframes",
            "closures",
            "ms/keyframe",
            "bag read only (s)",
        ],
        [
            [
                res["data_duration_s"],
                res["wall_time_s"],
                res["realtime_factor"],
                res["keyframes"],
                res["closures"],
                res["per_keyframe_ms"],
                res["read_bag_only_s"],
            ]
        ],
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="a 2 min session, a few seconds")
    ap.add_argument("--duration-s", type=float, default=3600.0)
    ap.add_argument("--profile", action="store_true", help="pyinstrument profile of the run")
    ap.add_argument("--out", type=Path, default=None, help="JSON folder (bench/results)")
    args = ap.parse_args(argv)
    duration = 120.0 if args.smoke else args.duration_s
    out_dir = args.out or wl.RESULTS
    res = run(duration, out_dir / "offline_profile.txt" if args.profile else None)
    return wl.finish_profiled_run(NAME, res, args, report)


if __name__ == "__main__":
    sys.exit(main())
