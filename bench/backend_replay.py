"""The backend alone on a long session's recorded input (issue 15 §5): iSAM2's work, its Bayes
tree and its memory, without the detection and bag reading around it.

A simulated session (`wifi-lc simulate --duration-s S`, seed 0, as bench_long_session.py) is
run once through `pipeline.run`, recording what the backend is handed (every keyframe and
every batch of closures, in order) with ground truth at the keyframes (`--record FILE` keeps
it; `--input FILE` replays a kept one). The recording is then fed to a fresh
`PoseGraphBackend` with the parameters given (`--set`, repeatable), and the run reports what
does not depend on the machine's load: iSAM2's updates and variables re-eliminated and
relinearised, the Bayes tree's cliques, nonzeros (`treeNnz`) and separator sizes (from
`saveGraph`: the cached dense factor on a separator of s variables holds (3s+1)^2 doubles, the
part that grows faster than the keyframes), the malloc the backend holds (glibc `mallinfo2`
before and after dropping it), the closures' statuses and the ATE against ground truth; and
the CPU seconds, which do.

    python bench/backend_replay.py [--smoke] [--hours 2] [--record FILE | --input FILE]
                                   [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import ctypes
import gc
import pickle
import re
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl

from wifi_loop_closure import pipeline, results
from wifi_loop_closure.core.backend import PoseGraphBackend
from wifi_loop_closure.dataloaders.rosbag import RosbagLoader
from wifi_loop_closure.eval.trajectory_metrics import trajectory_errors
from wifi_loop_closure.params import Config, load_config_as_nodes

NAME = "backend_replay"


class _Recording(PoseGraphBackend):
    """The pipeline's backend, keeping what it is handed."""

    events: list = []

    def add_keyframe(self, kf):  # type: ignore[no-untyped-def]
        self.events.append(("kf", kf))
        return super().add_keyframe(kf)

    def add_loop_closures(self, closures):  # type: ignore[no-untyped-def]
        if closures:
            self.events.append(("lc", list(closures)))
        return super().add_loop_closures(closures)


def record(duration_s: float, tmp: Path) -> dict:
    bag = tmp / "sim"
    subprocess.run(
        [sys.executable, "-m", "wifi_loop_closure.cli.main", "simulate", "--out", str(tmp)]
        + ["--name", bag.name, "--duration-s", str(duration_s), "--quiet"],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    cfg = Config()
    _Recording.events = []
    saved = pipeline.PoseGraphBackend
    pipeline.PoseGraphBackend = _Recording  # type: ignore[misc]
    try:
        res = pipeline.run(RosbagLoader(bag), cfg, progress=False)
    finally:
        pipeline.PoseGraphBackend = saved  # type: ignore[misc]
    return {
        "duration_s": duration_s,
        "events": _Recording.events,
        "stamps": np.array([k.stamp for k in res.keyframes]),
        "ground_truth": results.ground_truth_at_keyframes(res),
    }


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_size_t)
        for n in (
            "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost"
        ).split()
    ]


def _malloc_in_use_mb() -> float | None:
    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallinfo2.restype = _MallInfo2
    except (OSError, AttributeError):
        return None  # not glibc
    m = libc.mallinfo2()
    return (m.uordblks + m.hblkhd) / 2**20


def tree_stats(dot: str) -> dict:
    """Clique sizes of a Bayes tree written by saveGraph ('frontals : separator' labels)."""
    frontal, separator = [], []
    for label in re.findall(r'\[label="([^"]*)"\]', dot):
        f, _, s = label.partition(":")
        frontal.append(len([k for k in f.split(",") if k.strip()]))
        separator.append(len([k for k in s.split(",") if k.strip()]))
    f, s = np.array(frontal), np.array(separator)
    return {
        "cliques": len(f),
        "root_frontals": int(f.max()) if len(f) else 0,
        "separator_mean": float(s.mean()) if len(s) else 0.0,
        "separator_max": int(s.max()) if len(s) else 0,
        "separators_over_50": int((s > 50).sum()),
        "cached_separator_factors_mb": float(((3 * s + 1) ** 2).sum() * 8 / 2**20),
        "conditionals_mb": float((3 * f * (3 * f + 3 * s)).sum() * 8 / 2**20),
    }


def replay(rec: dict, overrides: dict, tmp: Path) -> dict:
    cfg = load_config_as_nodes(None, overrides=overrides)
    gc.collect()
    backend = PoseGraphBackend(cfg.section("backend"))
    status: list[str] = []
    t = time.process_time()
    for kind, item in rec["events"]:
        if kind == "kf":
            backend.add_keyframe(item)
        else:
            status.extend(backend.add_loop_closures(item))
    backend.iterate(2)  # as pipeline.run ends
    _, poses = backend.optimized_array()
    cpu = time.process_time() - t
    ate = trajectory_errors(rec["stamps"], poses, rec["stamps"], rec["ground_truth"])["ate_m"]
    isam = backend._isam
    dot = tmp / "tree.dot"
    isam.saveGraph(str(dot))
    out = {
        "set": overrides,
        "cpu_s": cpu,
        "ate_m": ate,
        "closure_status": dict(Counter(status)),
        "counters": {k: v for k, v in backend.counters.items() if k.startswith("isam")},
        "tree_nnz": int(isam.treeNnz()),
        **tree_stats(dot.read_text()),
    }
    gc.collect()
    held = _malloc_in_use_mb()
    del backend, isam
    gc.collect()
    after = _malloc_in_use_mb()
    out["backend_malloc_mb"] = None if held is None or after is None else held - after
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="one simulated minute")
    ap.add_argument("--hours", type=float, default=2.0)
    ap.add_argument("--record", type=Path, help="keep the recorded input here (pickle)")
    ap.add_argument("--input", type=Path, help="replay this recorded input instead")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=Path, default=None, help="JSON folder (bench/results)")
    args = ap.parse_args(argv)
    overrides = {}
    for item in args.set:
        name, _, text = item.partition("=")
        overrides[name.strip()] = yaml.safe_load(text)
    with tempfile.TemporaryDirectory(prefix="wlc_replay_") as tmp:
        if args.input:
            rec = pickle.loads(args.input.read_bytes())  # your own recording (--record)
        else:
            rec = record(60.0 if args.smoke else 3600.0 * args.hours, Path(tmp))
            if args.record:
                args.record.write_bytes(pickle.dumps(rec))
        row = replay(rec, overrides, Path(tmp))
    keyframes = sum(kind == "kf" for kind, _ in rec["events"])
    c = row["counters"]
    wl.print_table(
        f"The backend alone, {rec['duration_s'] / 3600:.2f} h recorded input",
        ["keyframes", "updates", "re-eliminated", "nnz", "max sep", "backend MB", "ATE m", "CPU s"],
        [
            [
                keyframes,
                c.get("isam_updates"),
                c.get("isam_variables_reeliminated"),
                row["tree_nnz"],
                row["separator_max"],
                row["backend_malloc_mb"],
                row["ate_m"],
                row["cpu_s"],
            ]
        ],
    )
    res = {
        "name": NAME,
        "smoke": args.smoke,
        "duration_s": rec["duration_s"],
        "keyframes": keyframes,
        **row,
    }
    print(f"wrote {wl.write_json(NAME, res, args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
