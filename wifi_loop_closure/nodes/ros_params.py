"""Declare a node's parameters from the one registry (wifi_loop_closure/params.py) and
build its Config.

Every parameter gets its description, its range (FloatingPointRange / IntegerRange) or its
choices (in additional_constraints), and read_only=True: the core objects read their values
once, at construction, so a later `ros2 param set` would silently change nothing; ROS refuses
it instead. Values are then validated by the schema (`Param.validate`), so an invalid
value stops the node with a message that names the parameter.

Two rclpy quirks are smoothed over:
- an empty YAML list (`bssid_deny: []`) reaches rclpy untyped and is read back as NOT_SET
  (None); a list parameter that is NOT_SET means its default;
- an integer written for a float parameter (`min_rssi_dbm: -90`) is accepted as -90.0,
  as `load_config` does, instead of rclpy's type error.
"""

from __future__ import annotations

import math
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from wifi_loop_closure import params as schema_mod
from wifi_loop_closure.params import Config, Param, ParameterError

_INT64_MAX = 2**63 - 1


def descriptor(p: Param) -> ParameterDescriptor:
    d = ParameterDescriptor(description=p.description, read_only=True)
    if p.choices:
        d.additional_constraints = "one of: " + ", ".join(p.choices)
    if p.type is float and (p.min is not None or p.max is not None):
        d.floating_point_range = [
            FloatingPointRange(
                from_value=-math.inf if p.min is None else float(p.min),
                to_value=math.inf if p.max is None else float(p.max),
                step=0.0,
            )
        ]
    elif p.type is int and (p.min is not None or p.max is not None):
        d.integer_range = [
            IntegerRange(
                from_value=-_INT64_MAX - 1 if p.min is None else int(p.min),
                to_value=_INT64_MAX if p.max is None else int(p.max),
                step=0,
            )
        ]
    return d


def _static_type(p: Param) -> Parameter.Type:
    return {
        bool: Parameter.Type.BOOL,
        int: Parameter.Type.INTEGER,
        float: Parameter.Type.DOUBLE,
        str: Parameter.Type.STRING,
        list: Parameter.Type.STRING_ARRAY,
    }[p.type]


def _coerce_int_override(node: Node, p: Param) -> None:
    """An INTEGER override of a DOUBLE parameter becomes a DOUBLE (see module docstring)."""
    overrides = getattr(node, "_parameter_overrides", None)
    if p.type is not float or not isinstance(overrides, dict) or p.name not in overrides:
        return
    ov = overrides[p.name]
    if ov.type_ == Parameter.Type.INTEGER:
        overrides[p.name] = Parameter(p.name, Parameter.Type.DOUBLE, float(ov.value))


def declare_from_schema(node: Node, executable: str) -> Config:
    """Declare the parameters `executable` uses; return the validated Config.

    Raises ParameterError naming the parameter for any value ROS or the schema refuses.
    Parameters of other executables keep their defaults in the Config.
    """
    values: dict[str, Any] = {}
    for p in schema_mod.schema(executable):
        _coerce_int_override(node, p)
        try:
            if p.type is list:
                # Declared by type: an empty default cannot carry the STRING_ARRAY type.
                param = node.declare_parameter(p.name, _static_type(p), descriptor(p))
            else:
                param = node.declare_parameter(p.name, p.default, descriptor(p))
        except InvalidParameterTypeException as exc:
            raise ParameterError(
                f"parameter '{p.name}' must be of type {p.type.__name__}: {exc}"
            ) from None
        except InvalidParameterValueException as exc:
            raise ParameterError(
                f"parameter '{p.name}' is outside {p.range_text()}: {exc}"
            ) from None
        except ParameterException as exc:  # other rclpy refusals
            raise ParameterError(f"parameter '{p.name}': {exc}") from None
        value = param.value
        if value is None:  # NOT_SET: an empty YAML list, or a list never given
            value = p.default
        elif p.type is list:
            value = list(value)
        values[p.name] = value
    return Config(values)  # validates: ranges of choices-free strings, list items, ...


def declared_names(executable: str) -> list[str]:
    return [p.name for p in schema_mod.schema(executable)]
