"""The one parameter registry: every package's sections, in one order, and what reads them.

Each section is declared next to the code that reads it (core/params.py, scanner/params.py,
nodes/params.py, eval/params.py); this module only assembles them. The ROS nodes declare
their parameters from SCHEMA, the CLI and the offline pipeline read params files through it,
and docs/parameters.md is rendered from it (tools/update_docs_params.py; a test keeps them
equal). The core never imports this module: it knows only its own sections.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

import yaml

from wifi_loop_closure.core import params as core_params
from wifi_loop_closure.core.params import (
    BackendParams,
    DetectionParams,
    FingerprintParams,
    KeyframeParams,
    Param,
    ParameterError,
    RelocalisationParams,
    Section,
    SimilarityParams,
    VerificationParams,
    params_of,
)
from wifi_loop_closure.eval.params import EvaluationParams
from wifi_loop_closure.nodes.params import (
    BACKEND,
    LOOP,
    OFFLINE_READER_ORDER,
    SCANNER,
    RosParams,
    declared_by,
    reader_node,
)
from wifi_loop_closure.scanner.params import ScannerParams

__all__ = [
    "BACKEND",
    "LOOP",
    "ROS_OWNED",
    "SCANNER",
    "SCHEMA",
    "SECTIONS",
    "Config",
    "Param",
    "ParameterError",
    "default_of",
    "flatten",
    "get",
    "load_config",
    "load_config_as_nodes",
    "markdown_table",
    "read_params_file",
    "reader_node",
    "schema",
    "to_params_yaml",
    "validate",
]

# Every section, in the order of the docs' table and of config/wifi_loop_closure.yaml.
SECTIONS: tuple[type[Section], ...] = (
    FingerprintParams,
    SimilarityParams,
    KeyframeParams,
    DetectionParams,
    VerificationParams,
    RelocalisationParams,
    EvaluationParams,
    BackendParams,
    ScannerParams,
    RosParams,
)

SCHEMA: tuple[Param, ...] = tuple(replace(p, nodes=declared_by(p)) for p in params_of(SECTIONS))

_BY_NAME: dict[str, Param] = {p.name: p for p in SCHEMA}


class Config(core_params.Config):
    """Every package's parameters, validated; `cfg.section('scanner')` is a ScannerParams."""

    SECTIONS: ClassVar[tuple[type[Section], ...]] = SECTIONS


def schema(node: str | None = None) -> tuple[Param, ...]:
    """All parameters, or those one executable declares."""
    if node is None:
        return SCHEMA
    return tuple(p for p in SCHEMA if node in p.nodes)


def get(name: str) -> Param:
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ParameterError(f"unknown parameter '{name}'") from None


def default_of(name: str) -> Any:
    """The default of `name`, as its section declares it."""
    return get(name).default


def validate(name: str, value: Any) -> Any:
    """Return `value` coerced to the parameter's type, or raise ParameterError naming it."""
    return get(name).validate(value)


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def read_params_file(path: str | Path, node: str | None = None) -> dict[str, Any]:
    """Parameters from a ROS 2 params file (`<node or /**>: ros__parameters: {...}`).

    Values under `/**` apply to every node; a section named after `node` overrides them.
    Names are returned as found; `Config` rejects any the schema does not know.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise ParameterError(f"params file not found: {path}") from None
    except yaml.YAMLError as exc:
        raise ParameterError(f"params file {path} is not valid YAML: {exc}") from None
    if doc is None:
        return {}
    if not isinstance(doc, Mapping):
        raise ParameterError(f"params file {path}: top level must be a mapping of node names")
    merged: dict[str, Any] = {}
    keys = ["/**"] + ([node, "/" + node] if node else [])
    for key in keys:
        block = doc.get(key)
        if block is None:
            continue
        if not isinstance(block, Mapping) or "ros__parameters" not in block:
            raise ParameterError(f"params file {path}: '{key}' has no 'ros__parameters' mapping")
        merged.update(flatten(block["ros__parameters"] or {}))
    return merged


ROS_OWNED = frozenset({"use_sim_time"})


def load_config(
    path: str | Path | None = None,
    node: str | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Config:
    """Defaults, then a params file, then explicit overrides; all validated."""
    values: dict[str, Any] = {}
    if path is not None:
        values.update({k: v for k, v in read_params_file(path, node).items() if k not in ROS_OWNED})
    values.update(overrides or {})
    return Config(values)


def load_config_as_nodes(
    path: str | Path | None = None, overrides: Mapping[str, Any] | None = None
) -> Config:
    """Defaults, then a params file read as the live nodes read it, then overrides.

    A live node takes `/**`, then its own section (`loop_closure:`, `backend:`, `scanner:`),
    for the parameters it declares, and ignores the rest. Offline, each parameter is read
    the same way by the node that uses it (reader_node): `backend.*` from `backend:`,
    keyframes/detection/verification from `loop_closure:`, and so on. Names the schema does
    not know are refused wherever they stand.
    """
    values: dict[str, Any] = {}
    if path is not None:
        by_node = {n: read_params_file(path, n) for n in OFFLINE_READER_ORDER}
        for name in set().union(*(v.keys() for v in by_node.values())) - ROS_OWNED:
            get(name)  # unknown names are errors, in any section
        for p in SCHEMA:
            read = by_node[reader_node(p)]
            if p.name in read:
                values[p.name] = read[p.name]
    values.update(overrides or {})
    return Config(values)


def to_params_yaml(config: Mapping[str, Any] | None = None, node_key: str = "/**") -> str:
    """A ROS 2 params file holding `config` (defaults if None), sections as nested mappings."""
    values = dict(config) if config is not None else {p.name: p.default for p in SCHEMA}
    tree: dict[str, Any] = {}
    for p in SCHEMA:
        tree.setdefault(p.section, {})[p.key] = values[p.name]
    header = (
        "# Parameters of wifi_loop_closure, valid for all of its nodes (`/**`).\n"
        "# Names, ranges and descriptions: wifi_loop_closure/*/params.py and docs/parameters.md.\n"
    )
    return header + yaml.safe_dump({node_key: {"ros__parameters": tree}}, sort_keys=False)


def markdown_table(section_prefixes: Iterable[str] | None = None) -> str:
    """The parameter table of docs/parameters.md, rendered from the schema (a test keeps them
    equal)."""
    rows = [
        "| parameter | type | default | range | nodes | description |",
        "|---|---|---|---|---|---|",
    ]
    for p in SCHEMA:
        if section_prefixes is not None and p.section not in section_prefixes:
            continue
        default = yaml.safe_dump(p.default, default_flow_style=True).strip()
        default = default.removesuffix("...").strip()
        desc = p.description.replace("|", "\\|")
        rows.append(
            f"| `{p.name}` | {p.type.__name__} | `{default}` | {p.range_text()} | "
            f"{', '.join(p.nodes)} | {desc} |"
        )
    return "\n".join(rows)
