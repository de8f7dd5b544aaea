"""ROS parameter descriptors and checks for the scenario's scalar keys (pure: messages and dicts only).

Every scalar key of ``uav_isac_ros.scenario.SCALAR_KEYS`` becomes a ROS parameter
of the same name. The descriptor carries the description with its unit, the
lower bound as a range, and the exact bound (``> 0`` or ``>= 3``) in
``additional_constraints``. Validation is the core's ``check_scalar``.

``detection_snr_db`` is special: the contract wants exactly one of
``detection_radius_m`` and ``detection_snr_db``. As ROS parameters both exist;
``detection_snr_db`` is ``NaN`` (unused) by default, and a finite value makes it
the detection threshold, with ``detection_radius_m`` then ignored. The optional keys without a
default (``scenario.UNSET_KEYS``: ``max_acceleration_mps2``) are ``NaN`` when not given, and left
out of the scenario then. The solver keys whose default is the machine's (``scenario.MACHINE_DEFAULT_KEYS``:
``workers``) are integers; 0 (their default) says not given, left out of the scenario, which then takes the
machine's value (the cores).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Optional

import yaml
from rcl_interfaces.msg import FloatingPointRange as RosFloatingPointRange
from rcl_interfaces.msg import IntegerRange as RosIntegerRange
from rcl_interfaces.msg import Parameter as RosParameter
from rcl_interfaces.msg import ParameterDescriptor as RosParameterDescriptor
from rcl_interfaces.msg import ParameterEvent as RosParameterEvent
from rcl_interfaces.msg import ParameterType as RosParameterType
from rcl_interfaces.msg import ParameterValue as RosParameterValue

from msg_adapters.conversions import time_from_ros, time_to_ros
from uav_isac_ros.geo.origin import Origin
from uav_isac_ros.operations.sensing import MODEL_KEYS  # noqa: F401 - what both nodes need (the adapters' users import it here)
from uav_isac_ros.scenario import (MACHINE_DEFAULT_KEYS, OPTIONAL_DEFAULTS, SCALAR_KEYS, SOLVER_DEFAULTS, UNSET_KEYS, ScenarioError,
                                   check_scalar)

INT64_MAX = 2**63 - 1
PLANNER_KEYS = tuple(SCALAR_KEYS)  # the planner also takes the solver keys
PLAN_PARAMETERS_TOPIC = "plan_parameters"  # latched: the parameters the active trajectory was planned with
_TYPES = {"float": RosParameterType.PARAMETER_DOUBLE, "int": RosParameterType.PARAMETER_INTEGER,
          "str": RosParameterType.PARAMETER_STRING}


def scalar_descriptor(key: str) -> RosParameterDescriptor:
    """The descriptor of one scenario key: type, description with unit, range where one applies."""
    kind, lower, inclusive, description = SCALAR_KEYS[key]
    d = RosParameterDescriptor(name=key, type=_TYPES[kind], description=description)
    if key == "detection_snr_db":
        d.additional_constraints = "NaN (default): use detection_radius_m; a finite value overrides detection_radius_m"
    elif key in MACHINE_DEFAULT_KEYS:  # 0: not given, the machine's value
        d.additional_constraints = f"0 (default): the machine's cores; else {'>=' if inclusive else '>'} {lower:g}"
        d.integer_range = [RosIntegerRange(from_value=0, to_value=INT64_MAX, step=1)]
    elif key in UNSET_KEYS:  # NaN: not given (no range: a range would refuse the NaN default)
        d.additional_constraints = f"NaN (default): not given; else {'>=' if inclusive else '>'} {lower:g}"
    elif lower is not None:
        d.additional_constraints = f"{'>=' if inclusive else '>'} {lower:g}"
        if kind == "int":
            d.integer_range = [RosIntegerRange(from_value=int(lower), to_value=INT64_MAX, step=1)]
        else:
            d.floating_point_range = [RosFloatingPointRange(from_value=float(lower), to_value=math.inf, step=0.0)]
    elif key == "method":
        d.additional_constraints = description.split(": ", 1)[1]
    return d


def text_descriptor(name: str, description: str, read_only: bool = False) -> RosParameterDescriptor:
    return RosParameterDescriptor(name=name, type=RosParameterType.PARAMETER_STRING, description=description,
                                  read_only=read_only)


def flag_descriptor(name: str, description: str, read_only: bool = False) -> RosParameterDescriptor:
    return RosParameterDescriptor(name=name, type=RosParameterType.PARAMETER_BOOL, description=description,
                                  read_only=read_only)


def positive_descriptor(name: str, description: str) -> RosParameterDescriptor:
    d = RosParameterDescriptor(name=name, type=RosParameterType.PARAMETER_DOUBLE, description=description,
                               additional_constraints="> 0")
    d.floating_point_range = [RosFloatingPointRange(from_value=0.0, to_value=math.inf, step=0.0)]
    return d


def origin_descriptor(key: str) -> RosParameterDescriptor:
    """An origin parameter: a double, NaN (the default) for a plan frame without an origin."""
    description = {"origin_lat_deg": "WGS84 latitude of the plan frame's origin [deg]",
                   "origin_lon_deg": "WGS84 longitude of the plan frame's origin [deg]",
                   "origin_alt_m": "altitude of the plan frame's origin above mean sea level [m]"}[key]
    return RosParameterDescriptor(name=key, type=RosParameterType.PARAMETER_DOUBLE, description=description,
                                  additional_constraints="NaN (default): no origin; all three of origin_lat_deg, "
                                                         "origin_lon_deg, origin_alt_m or none")


def origin_parameter_error(key: str, value: Any) -> Optional[str]:
    """None if ``value`` may be set for an origin key (NaN, or a finite number in range), else the reason."""
    if not isinstance(value, float):
        return f"{key} must be a double (write 47.0, not 47), got {value!r}"
    if math.isnan(value):
        return None
    probe = {"lat_deg": 0.0, "lon_deg": 0.0, "alt_m": 0.0, key.removeprefix("origin_"): value}
    try:
        Origin(**probe)
    except ValueError as exc:
        return f"{key}: {exc}"
    return None


def load_params_file(path: str | Path, node_name: Optional[str] = None) -> dict[str, Any]:
    """The ``ros__parameters`` of a ROS 2 parameter file: ``/**`` first, then ``node_name``'s own section."""
    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: a ROS 2 parameter file maps node names to {{ros__parameters: ...}}")
    out: dict[str, Any] = {}
    for section in ("/**", node_name, f"/{node_name}" if node_name else None):
        body = data.get(section) if section else None
        if isinstance(body, Mapping) and isinstance(body.get("ros__parameters"), Mapping):
            out.update(body["ros__parameters"])
    if not out:
        raise ValueError(f"{path}: no '/**: ros__parameters:' section")
    return out


def parameter_defaults(params: Mapping[str, Any], keys: tuple[str, ...]) -> dict[str, Any]:
    """Defaults for the declared keys: the file's values, the core's solver defaults, NaN for an unset detection_snr_db."""
    out: dict[str, Any] = {}
    for key in keys:
        kind = SCALAR_KEYS[key][0]
        if key in params:
            value = params[key]
            out[key] = float(value) if kind == "float" and isinstance(value, int) and not isinstance(value, bool) else value
        elif key in MACHINE_DEFAULT_KEYS:
            out[key] = 0
        elif key in SOLVER_DEFAULTS:
            out[key] = SOLVER_DEFAULTS[key]
        elif key in OPTIONAL_DEFAULTS:
            out[key] = OPTIONAL_DEFAULTS[key]
        elif key == "detection_snr_db" or key in UNSET_KEYS:
            out[key] = math.nan
        else:
            raise ValueError(f"parameter file has no value for '{key}'")
    return out


def check_parameter(key: str, value: Any) -> Optional[str]:
    """``None`` if ``value`` is valid for the scenario key, else the reason (naming the key)."""
    if (key == "detection_snr_db" or key in UNSET_KEYS) and isinstance(value, float) and math.isnan(value):
        return None
    if key in MACHINE_DEFAULT_KEYS and isinstance(value, int) and not isinstance(value, bool) and value == 0:
        return None
    try:
        check_scalar(key, value)
    except ScenarioError as exc:
        return str(exc)
    return None


def scenario_values(values: Mapping[str, Any]) -> dict[str, Any]:
    """Parameter values as scenario keys: exactly one detection key (a finite detection_snr_db wins)."""
    out = {k: v for k, v in values.items() if not (k in UNSET_KEYS and isinstance(v, float) and math.isnan(v))
           and not (k in MACHINE_DEFAULT_KEYS and v == 0)}
    snr = out.pop("detection_snr_db", math.nan)
    if isinstance(snr, (int, float)) and not math.isnan(snr):
        out.pop("detection_radius_m", None)
        out["detection_snr_db"] = float(snr)
    return out


# -- the parameters of a plan: rcl_interfaces/ParameterEvent <-> dict --------------------------------
def parameter_value_to_ros(value: Any) -> RosParameterValue:
    """A typed ParameterValue of a bool, int, float or str (raises ``ValueError`` for anything else)."""
    if isinstance(value, bool):
        return RosParameterValue(type=RosParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return RosParameterValue(type=RosParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return RosParameterValue(type=RosParameterType.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, str):
        return RosParameterValue(type=RosParameterType.PARAMETER_STRING, string_value=value)
    raise ValueError(f"a plan parameter must be a bool, int, float or str, got {type(value).__name__}")


def parameter_value_from_ros(value: RosParameterValue) -> Any:
    """The Python value of a bool, integer, double or string ParameterValue."""
    field = {RosParameterType.PARAMETER_BOOL: "bool_value", RosParameterType.PARAMETER_INTEGER: "integer_value",
             RosParameterType.PARAMETER_DOUBLE: "double_value", RosParameterType.PARAMETER_STRING: "string_value"}
    if value.type not in field:
        raise ValueError(f"plan parameter of type {value.type}: expected bool, integer, double or string")
    return getattr(value, field[value.type])


def plan_parameters_to_ros(values: Mapping[str, Any], node: str, stamp_ns: int) -> RosParameterEvent:
    """The ``plan_parameters`` message: every scalar value (bool, int, float, str) of ``values`` (e.g.
    ``Scenario.to_dict()``; lists such as users and regions are left out) as ``new_parameters``,
    ``stamp`` = the period start of the trajectory planned with them, ``node`` = the planner."""
    msg = RosParameterEvent(stamp=time_to_ros(stamp_ns), node=node)
    msg.new_parameters = [RosParameter(name=k, value=parameter_value_to_ros(v)) for k, v in values.items()
                          if isinstance(v, (bool, int, float, str))]
    return msg


def plan_parameters_from_ros(msg: RosParameterEvent) -> tuple[int, dict[str, Any]]:
    """``(stamp ns, {name: value})`` of a ``plan_parameters`` message (raises ``ValueError`` naming a bad entry)."""
    out: dict[str, Any] = {}
    for p in msg.new_parameters:
        try:
            out[p.name] = parameter_value_from_ros(p.value)
        except ValueError as exc:
            raise ValueError(f"plan_parameters: '{p.name}': {exc}") from None
    return time_from_ros(msg.stamp), out
