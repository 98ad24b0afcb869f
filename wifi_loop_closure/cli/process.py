"""`wifi-lc process BAG_OR_DATASET --out DIR`: detect, optimise, evaluate, plot."""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

from wifi_loop_closure import pipeline, results
from wifi_loop_closure.cli.config_args import add_config_arguments, config_from_args
from wifi_loop_closure.cli.errors import DAMAGED_INPUT_EXIT_CODE, CliError
from wifi_loop_closure.cli.sources import add_source_arguments, open_source
from wifi_loop_closure.core.map_store import MapError, load_map, save_map
from wifi_loop_closure.memory import release_freed_memory


def register(subparsers) -> None:
    outputs = "\n".join(f"  {name:<22} {text}" for name, text in results.OUTPUT_FILES.items())
    outputs += "\nand with --map:\n" + "\n".join(
        f"  {name:<22} {text}" for name, text in results.MAP_OUTPUT_FILES.items()
    )
    p = subparsers.add_parser(
        "process",
        help="run loop closure and the backend over a bag or dataset, offline",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "Run the loop-closure engine and the iSAM2 backend over a rosbag2 bag "
            "(MCAP or sqlite3) or a dataset folder (MS ILC 2020, IPIN 2023 Track 3, WiFine), "
            "much faster than real time, with the same code the ROS nodes run. "
            "Odometry in a bag may "
            "be nav_msgs/Odometry, geometry_msgs/PoseStamped or "
            "geometry_msgs/PoseWithCovarianceStamped (detected per topic). Prints a "
            "results table; with ground truth it reports precision, recall, F1, ATE "
            "and RPE.",
            78,
        ),
        epilog=f"writes to --out:\n{outputs}",
    )
    p.add_argument(
        "source",
        metavar="BAG_OR_DATASET",
        help="rosbag2 folder (or .mcap/.db3 file), or a dataset folder: "
        "ms_ilc2020, ipin2023_track3, wifine",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument(
        "--map",
        metavar="MAP.db",
        dest="prior_map",
        help="run as a new session against this map (docs/maps.md): relocalise "
        "by WiFi from the first fingerprint, come out in the map frame",
    )
    p.add_argument(
        "--save-map",
        metavar="MAP.db",
        help="save the map built by this run (with --map: the merged map) here",
    )
    p.add_argument(
        "--update-map",
        action="store_true",
        help="with --map: write the merged map (both sessions, one graph) back to the --map file",
    )
    add_source_arguments(p)
    add_config_arguments(p)
    p.set_defaults(func=run)


def process(source: str, out: Path, args: argparse.Namespace) -> dict:
    """Shared by `process` and `demo`; returns summary.json's content."""
    cfg = config_from_args(args)
    prior_path = getattr(args, "prior_map", None)
    save_path = getattr(args, "save_map", None)
    if getattr(args, "update_map", False):
        if not prior_path:
            raise CliError("--update-map needs --map MAP.db (the map to update)")
        save_path = prior_path
    prior = None
    if prior_path:
        try:
            prior = load_map(prior_path, cfg)
        except MapError as exc:
            raise CliError(str(exc)) from None
    loader = open_source(source, args, cfg)
    if len(loader) == 0:
        raise CliError(f"{source}: no messages on the odometry and fingerprint topics")
    result = pipeline.run(loader, cfg, progress=not args.quiet, prior_map=prior)
    if not result.keyframes:
        raise CliError(f"{source}: no keyframes were made: {no_keyframes_reason(result)}")
    damaged = getattr(loader, "damaged", False)
    # The merged map needs the backend; nothing after it does. iSAM2's Bayes tree is most of
    # a long session's heap (~250 MB at 4 h): released, and its pages handed back, before the
    # evaluation and the plots, which would otherwise come on top of it at the peak.
    wmap = result.merged_map(results.ground_truth_at_keyframes(result)) if save_path else None
    result.backend = None
    release_freed_memory()
    summary = results.write_outputs(
        result, out, extra=({"damaged_input": loader.damage_report()} if damaged else None)
    )
    results.print_results(summary)
    if damaged:
        print(
            f"wifi-lc process: damaged input, processed what was readable: "
            f"{loader.damage_report()}; exit code {DAMAGED_INPUT_EXIT_CODE}",
            file=sys.stderr,
        )
    if wmap is not None:
        save_map(save_path, wmap)
        left_out = len(result.keyframes) + (len(prior) if prior else 0) - len(wmap)
        note = (
            f" ({left_out} keyframes of this session left out: it never relocalised)"
            if left_out
            else ""
        )
        print(
            f"map saved to {save_path}: {len(wmap)} keyframes in {len(wmap.sessions)} "
            f"sessions{note}"
        )
        summary["map_saved"] = str(save_path)
    return summary


def no_keyframes_reason(result: pipeline.PipelineResult) -> str:
    """The first cause that left nothing to keyframe, named by its own counter (a fingerprint
    that waited in vain for odometry is the symptom, not the cause, when the odometry was
    unusable)."""
    loader, kfr = result.counters.get("loader", {}), result.counters.get("keyframer", {})
    skips = {
        **{f"loader: {k}": v for k, v in loader.items()},
        **{
            k: v
            for k, v in kfr.items()
            if k.startswith(("odom_", "scan_", "skip_")) and k != "odom_in" and v
        },
    }
    listing = ", ".join(f"{k} {v}" for k, v in sorted(skips.items(), key=lambda kv: -kv[1]))
    if not kfr.get("odom_in"):
        bad = {k: v for k, v in skips.items() if "odom" in k or "pose" in k}
        what = ", ".join(f"{k}: {v} messages" for k, v in bad.items()) if bad else "none arrived"
        return f"no usable odometry ({what}); all skips: {listing or 'none'}"
    if not kfr.get("fingerprints_out"):
        return (
            f"no usable fingerprints ({kfr.get('scans_in', 0)} scans in); all skips: "
            f"{listing or 'none'}"
        )
    return f"skips: {listing or 'none'}; check the topics and the odometry"


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    summary = process(args.source, out, args)
    print(f"outputs in {out}/: {', '.join(summary['outputs'])}")
    return DAMAGED_INPUT_EXIT_CODE if "damaged_input" in summary else 0
