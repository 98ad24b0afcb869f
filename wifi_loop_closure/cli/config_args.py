"""--params FILE and --set NAME=VALUE: parameters for the CLI, through the one schema."""

from __future__ import annotations

import argparse

import yaml

from wifi_loop_closure.cli.errors import CliError
from wifi_loop_closure.params import Config, load_config_as_nodes


def add_config_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("parameters")
    g.add_argument(
        "--params",
        metavar="FILE",
        help="a ROS 2 params file, e.g. config/wifi_loop_closure.yaml, read as "
        "the nodes read it (`/**`, then each parameter from the section of "
        "the node that uses it: loop_closure, backend, scanner; default: "
        "built-in defaults, which equal that file)",
    )
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override one parameter, e.g. --set detection.min_similarity=0.35 "
        "(repeatable; VALUE is read as YAML)",
    )


def config_from_args(args: argparse.Namespace) -> Config:
    overrides = {}
    for item in args.set:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise CliError(f"--set expects NAME=VALUE, got {item!r}")
        try:
            overrides[name.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise CliError(f"--set {name}: cannot read value {text!r}") from None
    # The file is read as the live nodes read it: backend.* from a `backend:` section, too.
    return load_config_as_nodes(args.params, overrides=overrides)
