"""Figure 6: long sessions offline (issue 15 §5): wall time, CPU time and peak RSS of
`wifi-lc process` on simulated sessions of 4 h and 8 h.

Each session is the default simulator (`wifi-lc simulate --duration-s S`, seed 0: 25 APs per
scan, an office floor walked in loops), written as a bag (not timed), then processed by
`wifi-lc process` in its own process, outputs and plots included, exactly as a user runs it.
The peak RSS is that process's own (os.wait4), so sizes do not mix. Goals: a 4 h session in
<= 60 s, peak RSS <= 600 MB, memory linear in the keyframes (MB per 1 000 keyframes reported
per size).

    python bench/bench_long_session.py [--smoke] [--hours 4 8] [--set NAME=VALUE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import workload as wl

NAME = "long_session"


def _wifi_lc(*args: str) -> list[str]:
    return [sys.executable, "-m", "wifi_loop_closure.cli.main", *args]


def run_one(duration_s: float, tmp: Path, timeout_s: float, sets: list[str] = ()) -> dict:
    bag = tmp / f"s{int(duration_s)}"
    subprocess.run(
        _wifi_lc("simulate", "--out", str(tmp), "--name", bag.name, "--duration-s", str(duration_s))
        + ["--quiet"],
        check=True,
        stdout=subprocess.DEVNULL,
        timeout=timeout_s,
    )
    out = tmp / f"out{int(duration_s)}"
    t = time.perf_counter()
    proc = subprocess.Popen(
        _wifi_lc("process", str(bag), "--out", str(out), "--quiet")
        + [a for s in sets for a in ("--set", s)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        _, status, usage = os.wait4(proc.pid, 0)
    except BaseException:
        proc.kill()
        raise
    wall = time.perf_counter() - t
    proc.returncode = os.waitstatus_to_exitcode(status)
    summary = json.loads((out / "summary.json").read_text()) if proc.returncode == 0 else {}
    keyframes = summary.get("keyframes")
    peak_mb = usage.ru_maxrss / 1024.0
    return {
        "duration_s": duration_s,
        "exit_code": proc.returncode,
        "wall_s": wall,
        "cpu_s": usage.ru_utime + usage.ru_stime,
        "peak_rss_mb": peak_mb,
        "keyframes": keyframes,
        "loop_closures": summary.get("loop_closures"),
        "mb_per_1000_keyframes": 1000.0 * peak_mb / keyframes if keyframes else None,
        "realtime_factor": duration_s / wall if wall > 0 else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--smoke", action="store_true", help="one simulated minute")
    ap.add_argument("--hours", type=float, nargs="+", default=[4.0, 8.0])
    ap.add_argument("--timeout-s", type=float, default=3000.0, help="per session")
    ap.add_argument("--out", type=Path, default=None, help="JSON folder (bench/results)")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter for `wifi-lc process` (e.g. backend.update_every_keyframes=1, the "
        "update per keyframe as before it), repeatable",
    )
    args = ap.parse_args(argv)
    durations = [60.0] if args.smoke else [3600.0 * h for h in args.hours]
    rows = []
    with tempfile.TemporaryDirectory(prefix="wlc_long_") as tmp:
        for d in durations:
            rows.append(run_one(d, Path(tmp), args.timeout_s, args.set))
            r = rows[-1]
            print(
                f"{d / 3600:.2f} h: {r['keyframes']} keyframes, wall {r['wall_s']:.1f} s, "
                f"CPU {r['cpu_s']:.1f} s, peak RSS {r['peak_rss_mb']:.0f} MB",
                flush=True,
            )
    wl.print_table(
        "Figure 6: long sessions, `wifi-lc process` (outputs and plots included)",
        ["hours", "keyframes", "closures", "wall (s)", "CPU (s)", "peak RSS (MB)", "MB/1k kf"],
        [
            [
                r["duration_s"] / 3600,
                r["keyframes"],
                r["loop_closures"],
                r["wall_s"],
                r["cpu_s"],
                r["peak_rss_mb"],
                r["mb_per_1000_keyframes"],
            ]
            for r in rows
        ],
    )
    res = {"figure": 6, "name": NAME, "smoke": args.smoke, "set": args.set, "rows": rows}
    print(f"wrote {wl.write_json(NAME, res, args.out)}")
    return 0 if all(r["exit_code"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
