"""The planner's ``planner: <method>`` statuses (CONTRACT sections 3, 4): a plan event of
``operations.plan_job`` and the 1 Hz heartbeat, as diagnostic messages. Pure: values in, messages out."""
from __future__ import annotations

from typing import Any, Mapping, Optional

from diagnostic_msgs.msg import DiagnosticStatus as RosDiagnosticStatus

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import stamp_to_text, time_to_ros

from uav_isac_ros.operations.plan_job import JobEvent, JobState, Level

LEVELS = {Level.OK: diag.OK, Level.WARN: diag.WARN, Level.ERROR: diag.ERROR}
_PHASE_TEXT = {"idle": "idle", "running": "a plan is running", "waiting": "waiting for the switch time"}


def switch_values(last_switch: Mapping[str, Any]) -> dict[str, Any]:
    """The job's ``last_switch`` as diagnostic values (the switch time as a stamp text)."""
    out = dict(last_switch)
    if "switch_time_ns" in out:
        out["switch_time"] = stamp_to_text(time_to_ros(out.pop("switch_time_ns")))
    return out


def event_status(event: JobEvent, last_switch: Mapping[str, Any], hardware_id: str, method: str) -> RosDiagnosticStatus:
    """A plan event (``started``, ``failed``, ``busy``, ``cancelled``, ``done`` with the plan's figures)."""
    r = event.result
    numbers = (r.accepted_iterations, r.min_throughput_bits_per_hz, r.max_crb_m2) if r is not None else ()
    extra = {**event.extra, **switch_values(last_switch)} if event.state == JobState.DONE else event.extra
    return diag.plan_state_status(str(event.state), LEVELS[event.level], event.message, *numbers,
                                  hardware_id=hardware_id, extra=extra, method=method)


def heartbeat_status(lifecycle_state: str, phase: str, published: Optional[Any], record: Optional[Any],
                     last_switch: Mapping[str, Any], hardware_id: str, method: str) -> RosDiagnosticStatus:
    """The 1 Hz status: the job's phase when active (else the lifecycle state), the running plan's latest
    iteration or the published plan's figures. ``published``: ``msg_adapters.plan_outputs.Published`` or None."""
    state = phase if lifecycle_state == "active" else lifecycle_state
    extra: dict[str, Any] = {"lifecycle_state": lifecycle_state, **switch_values(last_switch)}
    if published is not None:
        extra.update(trajectory_stamp=stamp_to_text(time_to_ros(published.loop.start_ns)),
                     start=published.result.start or "cold")
    if record is not None:
        numbers = (record.iteration, record.min_throughput_bits_per_hz, record.max_crb_m2)
    elif published is not None:
        r = published.result
        numbers = (r.accepted_iterations, r.min_throughput_bits_per_hz, r.max_crb_m2)
    else:
        numbers = ()
    text = _PHASE_TEXT.get(state, f"{lifecycle_state}: ~/plan answers 'inactive'")
    if state == "idle":
        text += " (a trajectory is published)" if published is not None else " (no trajectory yet)"
    return diag.plan_state_status(state, diag.OK if lifecycle_state == "active" else diag.WARN, text, *numbers,
                                  hardware_id=hardware_id, extra=extra, method=method)
