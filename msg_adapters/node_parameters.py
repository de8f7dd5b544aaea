"""The nodes' own (non-scenario) parameters as one table of descriptors, and the check derived from them.

Each ``NodeParameter`` is a name, a default and its ``ParameterDescriptor``; a number's range is the
descriptor's ``FloatingPointRange`` / ``IntegerRange`` (closed, finite), and ``descriptor_error`` is the
on-set check every node runs, read from the descriptor alone: the type, a finite value, the range. (rclpy
applies the same ranges itself; the check is also what a value from a parameter file meets, and it refuses
the NaN and the infinities a range with an infinite bound would let through.) Scenario keys are not here:
their descriptors and checks are ``msg_adapters.parameters`` (the core's ``check_scalar``). To add a
parameter, add a row.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

from rcl_interfaces.msg import FloatingPointRange as RosFloatingPointRange
from rcl_interfaces.msg import IntegerRange as RosIntegerRange
from rcl_interfaces.msg import ParameterDescriptor as RosParameterDescriptor
from rcl_interfaces.msg import ParameterType as RosParameterType

MAX_SECONDS = 3600.0  # no delay or lead of the nodes is longer than an hour


@dataclass(frozen=True)
class NodeParameter:
    """One row of a node's table: declare ``name`` with ``default`` and ``descriptor``."""

    name: str
    default: Any
    descriptor: RosParameterDescriptor


def ranged(name: str, default: float, low: float, high: float, description: str, note: str = "") -> NodeParameter:
    """A double in [``low``, ``high``] (``note``: what the bounds mean, e.g. "0: no cap")."""
    d = RosParameterDescriptor(name=name, type=RosParameterType.PARAMETER_DOUBLE, description=description,
                               additional_constraints=f"a double in [{low:g}, {high:g}]" + (f" ({note})" if note else ""))
    d.floating_point_range = [RosFloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)]
    return NodeParameter(name, float(default), d)


def counted(name: str, default: int, low: int, high: int, description: str) -> NodeParameter:
    """An integer in [``low``, ``high``]."""
    d = RosParameterDescriptor(name=name, type=RosParameterType.PARAMETER_INTEGER, description=description,
                               additional_constraints=f"an integer in [{low}, {high}]")
    d.integer_range = [RosIntegerRange(from_value=int(low), to_value=int(high), step=1)]
    return NodeParameter(name, int(default), d)


def flag(name: str, default: bool, description: str, read_only: bool = False) -> NodeParameter:
    return NodeParameter(name, bool(default), RosParameterDescriptor(
        name=name, type=RosParameterType.PARAMETER_BOOL, description=description, read_only=read_only))


def text(name: str, default: str, description: str, read_only: bool = False) -> NodeParameter:
    return NodeParameter(name, str(default), RosParameterDescriptor(
        name=name, type=RosParameterType.PARAMETER_STRING, description=description, read_only=read_only))


_PYTHON_TYPES = {RosParameterType.PARAMETER_DOUBLE: (float, "a double (write 5.0, not 5)"),
                 RosParameterType.PARAMETER_INTEGER: (int, "an integer"),
                 RosParameterType.PARAMETER_BOOL: (bool, "a bool"),
                 RosParameterType.PARAMETER_STRING: (str, "a string")}


def descriptor_error(descriptor: RosParameterDescriptor, value: Any) -> Optional[str]:
    """None if ``value`` meets ``descriptor`` (type; for a number: finite and inside its range), else why."""
    kind, what = _PYTHON_TYPES[descriptor.type]
    name = descriptor.name
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        return f"{name} must be {what}, got {value!r}"
    ranges = descriptor.floating_point_range if kind is float else descriptor.integer_range if kind is int else []
    if kind is float and not math.isfinite(value):
        return f"{name} must be finite, got {value!r}"
    if ranges and not ranges[0].from_value <= value <= ranges[0].to_value:
        return f"{name} must be in [{ranges[0].from_value:g}, {ranges[0].to_value:g}], got {value!r}"
    return None


def table_error(table: dict[str, NodeParameter], name: str, value: Any) -> Optional[str]:
    """``descriptor_error`` of the row ``name`` (None for a name not in the table)."""
    row = table.get(name)
    return descriptor_error(row.descriptor, value) if row is not None else None


PLANNER_PARAMETERS: dict[str, NodeParameter] = {p.name: p for p in (
    flag("auto_replan", False, "replan when users, sensing regions or scenario parameters change "
                               "(after auto_replan_delay_s)"),
    ranged("auto_replan_delay_s", 1.0, 0.01, MAX_SECONDS, "debounce of auto_replan: quiet time after the last change [s]"),
    ranged("switch_lead_s", 5.0, 1.0, MAX_SECONDS, "a re-plan's trajectory takes over this long after the request; "
                                                   "the plan's time limit ends before [s]"),
    ranged("worker_memory_limit_mb", 0.0, 0.0, 1e9, "address-space cap of the planning worker [MB]", "0: no cap"),
    text("state_dir", "", "folder of the kept plan (empty: $ROS_HOME/uav_isac_ros/<node's fully qualified name>/)",
         read_only=True),
    flag("restore_plan", True, "on activation, publish the kept plan again (same stamps and poses)", read_only=True),
)}
