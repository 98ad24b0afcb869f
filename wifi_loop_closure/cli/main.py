"""`wifi-lc`: simulate, process, demo, parse, replay, dds-clean.

Each subcommand lives in its own module with `register(subparsers)`, which adds its parser
and sets `func(args) -> int`. Errors a user can act on are CliError (or ParameterError):
one message, exit code 2, no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from wifi_loop_closure import __version__
from wifi_loop_closure.cli.errors import CliError
from wifi_loop_closure.core.params import ParameterError

# Subcommands (modules under wifi_loop_closure.cli, "-" as "_"), in the order --help lists them.
SUBCOMMANDS: list[str] = ["demo", "simulate", "process", "parse", "replay", "dds-clean"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="wifi-lc",
        description="WiFi-fingerprint loop closures for SLAM: simulate runs, process bags and "
        "datasets offline, evaluate, replay bags, check scanner output.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in SUBCOMMANDS:
        importlib.import_module(f"wifi_loop_closure.cli.{name.replace('-', '_')}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (CliError, ParameterError) as exc:
        print(f"wifi-lc {args.command}: error: {exc}", file=sys.stderr)
        return CliError.exit_code
    except KeyboardInterrupt:
        print(f"wifi-lc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
