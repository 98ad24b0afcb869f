"""Which loader reads a given path: a rosbag2 bag, or a dataset folder (MS ILC 2020,
IPIN 2023 Track 3, WiFine), detected from its layout."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from wifi_loop_closure import topics
from wifi_loop_closure.cli.errors import CliError
from wifi_loop_closure.dataloaders.base import DataLoader, LoaderError
from wifi_loop_closure.params import Config


def add_source_arguments(p: argparse.ArgumentParser) -> None:
    bag = p.add_argument_group("rosbag2 input")
    bag.add_argument(
        "--odom-topic",
        default=topics.ODOM,
        help="nav_msgs/Odometry, geometry_msgs/PoseStamped or "
        f"geometry_msgs/PoseWithCovarianceStamped (default {topics.ODOM})",
    )
    bag.add_argument(
        "--fingerprint-topic",
        default=topics.FINGERPRINT,
        help=f"wifi_loop_closure_msgs/WifiFingerprint (default {topics.FINGERPRINT})",
    )
    bag.add_argument(
        "--ground-truth-topic",
        default=topics.GROUND_TRUTH,
        help=f"ground truth, if the bag has it (default {topics.GROUND_TRUTH}; '' for none)",
    )
    ds = p.add_argument_group("dataset input (MS ILC 2020, IPIN 2023 Track 3, WiFine)")
    ds.add_argument(
        "--floor",
        default=None,
        help="MS ILC: site and floor (default site1_F1); WiFine: floor number (default 4)",
    )
    ds.add_argument(
        "--session", type=int, default=0, help="which multi-pass session of the floor (default 0)"
    )
    ds.add_argument(
        "--traces-per-session",
        type=int,
        default=None,
        help="chain at most this many consecutive traces into one session",
    )
    ds.add_argument("--trial", default="02", help="IPIN: trial number (default 02)")
    ds.add_argument(
        "--repetitions",
        default=None,
        metavar="LIST",
        help="IPIN: repetitions to chain, in this order, e.g. 1-4 or 2,3 (default 01-04)",
    )
    ds.add_argument(
        "--trajectories",
        default=None,
        metavar="LIST",
        help="WiFine: walks of the floor to chain, in this order, e.g. 1,2,5-9 "
        "(default all, in number order)",
    )
    ds.add_argument(
        "--include-floor-changes",
        action="store_true",
        help="WiFine: also chain the walks that change floor (skipped by default)",
    )
    ds.add_argument("--seed", type=int, default=0, help="seed of the odometry drift model")


def is_ms_ilc(path: Path) -> bool:
    return (path / "wifi_waypoint").is_dir() or (path / "ms_ilc2020" / "wifi_waypoint").is_dir()


def open_source(path_text: str, args: argparse.Namespace, cfg: Config | None = None) -> DataLoader:
    path = Path(path_text)
    if not path.exists():
        raise CliError(f"no such bag or dataset folder: {path}")
    try:
        if path.is_dir() and is_ms_ilc(path):
            from wifi_loop_closure.dataloaders.ms_ilc import MsIlcLoader

            root = path if (path / "wifi_waypoint").is_dir() else path / "ms_ilc2020"
            return MsIlcLoader(
                root,
                args.floor or "site1_F1",
                args.session,
                traces_per_session=args.traces_per_session,
                seed=args.seed,
            )
        from wifi_loop_closure.dataloaders.ipin2023 import Ipin2023Loader, is_ipin2023

        if path.is_dir() and is_ipin2023(path):
            from wifi_loop_closure.dataloaders.synthetic_odometry import parse_index_list

            reps = (
                None
                if args.repetitions is None
                else parse_index_list(args.repetitions, "repetition")
            )
            return Ipin2023Loader(path, args.trial, reps, seed=args.seed)
        from wifi_loop_closure.dataloaders.wifine import WifineLoader, is_wifine

        if path.is_dir() and is_wifine(path):
            from wifi_loop_closure.dataloaders.synthetic_odometry import parse_index_list

            walks = (
                None
                if args.trajectories is None
                else parse_index_list(args.trajectories, "trajectory")
            )
            loader = WifineLoader(
                path,
                args.floor or 4,
                walks,
                seed=args.seed,
                include_floor_changes=args.include_floor_changes,
            )
            for w in loader.skipped_walks:
                print(f"skipped {w['walk']}: {w['reason']}", file=sys.stderr)
            return loader
        from wifi_loop_closure.dataloaders.rosbag import RosbagLoader

        k = (cfg or Config()).section("keyframes")
        return RosbagLoader(
            path,
            odom_topic=args.odom_topic,
            fingerprint_topic=args.fingerprint_topic,
            ground_truth_topic=args.ground_truth_topic or None,
            max_stamp_jump_s=k.max_stamp_jump_s,
            stamp_jump_confirmations=k.stamp_jump_confirmations,
        )
    except LoaderError as exc:
        raise CliError(str(exc)) from None
