"""DiagnosticStatus / DiagnosticArray builders for the planner progress and the sensing results.

Status names and keys are those of ``shared/CONTRACT.md`` section 3. Values are
text (``diagnostic_msgs/KeyValue``): floats with ``repr`` (round-trip exact),
booleans as ``true``/``false``; ``diagnostic_values`` reads them back.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

import numpy as np
from builtin_interfaces.msg import Time as RosTime
from diagnostic_msgs.msg import DiagnosticArray as RosDiagnosticArray
from diagnostic_msgs.msg import DiagnosticStatus as RosDiagnosticStatus
from diagnostic_msgs.msg import KeyValue as RosKeyValue
from std_msgs.msg import Header as RosHeader


from msg_adapters.conversions import stamp_to_text

if TYPE_CHECKING:  # only for annotations: importing the core's context would load the solver
    from uav_isac_ros.planner.records import IterationRecord

OK = RosDiagnosticStatus.OK
WARN = RosDiagnosticStatus.WARN
ERROR = RosDiagnosticStatus.ERROR

PLANNER_STATUS_PREFIX = "planner: "  # + the planning method: ``planner: default``, ``planner: scp``, ...
HEARTBEAT_STATES = ("idle", "running", "waiting", "unconfigured", "inactive", "finalized")  # the 1 Hz planner status
DETECTION_STATUS = "sensing: detection"
LOCALIZATION_STATUS = "sensing: localization"
DETECTION_KEYS = ("slot", "snr_db", "threshold_db", "detected", "inside_region", "target_x_m", "target_y_m", "request_stamp")
LOCALIZATION_KEYS = ("start_slot", "slots", "crb_m2", "crb_max_m2", "satisfied", "inside_region", "target_x_m",
                     "target_y_m", "request_stamp")
# CONTRACT section 5: what an answer gains from the flown positions, right after the keys above
DETECTION_FLOWN_KEYS = ("snr_flown_db", "flown", "within_tolerance")
LOCALIZATION_FLOWN_KEYS = ("crb_flown_m2", "flown", "within_tolerance")
FLOWN_STATES = ("complete", "partial", "none")  # the values of ``flown`` (operations.flown.FLOWN_STATES)


def value_to_text(value: Any) -> str:
    """One KeyValue value: ``true``/``false``, ``repr`` of a float (``nan``, ``inf`` as such), else ``str``."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return str(value)


def status_to_ros(name: str, level: bytes, message: str, values: Mapping[str, Any], hardware_id: str = "") -> RosDiagnosticStatus:
    """A DiagnosticStatus with the values in the given order."""
    if level not in (OK, WARN, ERROR, RosDiagnosticStatus.STALE):
        raise ValueError(f"diagnostic level must be OK, WARN, ERROR or STALE, got {level!r}")
    return RosDiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                               values=[RosKeyValue(key=str(k), value=value_to_text(v)) for k, v in values.items()])


def array_to_ros(statuses: Sequence[RosDiagnosticStatus], stamp: RosTime, frame_id: str = "") -> RosDiagnosticArray:
    return RosDiagnosticArray(header=RosHeader(stamp=stamp, frame_id=frame_id), status=list(statuses))


def diagnostic_values(status: RosDiagnosticStatus) -> dict[str, str]:
    """The key -> value text of a status (raises ``ValueError`` on a repeated key)."""
    out: dict[str, str] = {}
    for kv in status.values:
        if kv.key in out:
            raise ValueError(f"diagnostic status '{status.name}': key '{kv.key}' appears twice")
        out[kv.key] = kv.value
    return out


def text_to_bool(text: str) -> bool:
    if text not in ("true", "false"):
        raise ValueError(f"expected 'true' or 'false', got {text!r}")
    return text == "true"


def planner_status_name(method: str) -> str:
    """The planner's diagnostics status name: ``planner: <method>`` (the method that plans or would plan)."""
    return PLANNER_STATUS_PREFIX + method


def iteration_status(record: IterationRecord, crb_max_m2: float, hardware_id: str = "", method: str = "default"
                     ) -> RosDiagnosticStatus:
    """``planner: <method>`` for one iteration: iteration, objective, max CRB, state, and the record's details."""
    obj = record.min_throughput_bits_per_hz
    text = "n/a" if math.isnan(obj) else f"{obj:.4f} bits/Hz"
    message = (f"{record.phase} iteration {record.iteration}: min throughput {text}, "
               f"max CRB {record.max_crb_m2:.4g} m^2, {'accepted' if record.accepted else 'rejected'}")
    values = {
        "iteration": record.iteration, "objective": obj, "best_objective": record.best_min_throughput_bits_per_hz,
        "max_crb_m2": record.max_crb_m2, "state": "planning",
        "phase": record.phase, "crb_max_m2": float(crb_max_m2), "elapsed_s": record.elapsed_s, "solve_s": record.solve_s,
        "crb_rows": record.crb_rows, "reference_targets": record.reference_targets,
        "solver_status": record.solver_status, "accepted": bool(record.accepted), "note": record.note,
    }
    return status_to_ros(planner_status_name(method), OK, message, values, hardware_id)


def plan_state_status(state: str, level: bytes, message: str, iteration: int = -1, objective: float = float("nan"),
                      max_crb_m2: float = float("nan"), hardware_id: str = "",
                      extra: Optional[Mapping[str, Any]] = None, method: str = "default") -> RosDiagnosticStatus:
    """``planner: <method>`` for a plan event (state ``started``, ``done``, ``failed``, ``busy``, ``cancelled``) or the
    1 Hz heartbeat (state ``idle``, ``running``, ``waiting``, or the lifecycle state when not active), then ``extra``."""
    values = {"iteration": iteration, "objective": objective, "max_crb_m2": max_crb_m2, "state": state}
    values.update({k: v for k, v in (extra or {}).items() if v is not None})
    return status_to_ros(planner_status_name(method), level, message, values, hardware_id)


def flown_values(flown: str, within_tolerance: bool, value_key: str, value: float) -> dict[str, Any]:
    """The flown keys of an answer (``value_key`` is ``snr_flown_db`` or ``crb_flown_m2``); raises ``ValueError``
    for a ``flown`` that is not complete, partial or none."""
    if flown not in FLOWN_STATES:
        raise ValueError(f"flown must be one of {', '.join(FLOWN_STATES)}, got {flown!r}")
    return {value_key: float(value), "flown": flown, "within_tolerance": bool(within_tolerance)}


def detection_status(level: bytes, message: str, request_stamp: RosTime, target_xy_m: Sequence[float],
                     slot: Optional[int] = None, snr_db: float = float("nan"), threshold_db: float = float("nan"),
                     detected: bool = False, inside_region: bool = False, extra: Optional[Mapping[str, Any]] = None,
                     hardware_id: str = "", snr_flown_db: float = float("nan"), flown: Optional[str] = None,
                     within_tolerance: bool = False) -> RosDiagnosticStatus:
    """``sensing: detection`` with the contract's keys (slot -1 when no slot applies), with ``flown`` given the
    flown keys (``DETECTION_FLOWN_KEYS``: the echo SNR from the flown position), then ``extra``."""
    values = {"slot": -1 if slot is None else int(slot), "snr_db": snr_db, "threshold_db": threshold_db, "detected": detected,
              "inside_region": inside_region, "target_x_m": float(target_xy_m[0]), "target_y_m": float(target_xy_m[1]),
              "request_stamp": stamp_to_text(request_stamp)}
    if flown is not None:
        values.update(flown_values(flown, within_tolerance, "snr_flown_db", snr_flown_db))
    values.update(extra or {})
    return status_to_ros(DETECTION_STATUS, level, message, values, hardware_id)


def localization_status(level: bytes, message: str, request_stamp: RosTime, target_xy_m: Sequence[float],
                        start_slot: Optional[int] = None, slots: Sequence[int] = (), crb_m2: float = float("nan"),
                        crb_max_m2: float = float("nan"), satisfied: bool = False, inside_region: bool = False,
                        extra: Optional[Mapping[str, Any]] = None, hardware_id: str = "",
                        crb_flown_m2: float = float("nan"), flown: Optional[str] = None,
                        within_tolerance: bool = False) -> RosDiagnosticStatus:
    """``sensing: localization`` with the contract's keys; ``slots`` is the comma-separated list of the L slots;
    with ``flown`` given the flown keys (``LOCALIZATION_FLOWN_KEYS``: the CRB of the positions flown), then
    ``extra``. ``crb_m2`` and ``satisfied`` are the planned trajectory's."""
    values = {"start_slot": -1 if start_slot is None else int(start_slot), "slots": ",".join(str(int(s)) for s in slots),
              "crb_m2": crb_m2, "crb_max_m2": crb_max_m2, "satisfied": satisfied, "inside_region": inside_region,
              "target_x_m": float(target_xy_m[0]), "target_y_m": float(target_xy_m[1]),
              "request_stamp": stamp_to_text(request_stamp)}
    if flown is not None:
        values.update(flown_values(flown, within_tolerance, "crb_flown_m2", crb_flown_m2))
    values.update(extra or {})
    return status_to_ros(LOCALIZATION_STATUS, level, message, values, hardware_id)
