"""The sensing node's answers as messages (CONTRACT sections 3-5): the verdicts of ``operations.sensing`` for a
batch of requests become ``sensing: detection`` / ``sensing: localization`` statuses (and the estimates),
and the node's 1 Hz ``sensing: node`` status. Pure: arrays in, messages out."""
from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus as RosDiagnosticStatus

from msg_adapters import diagnostics as diag
from msg_adapters.conversions import estimate_to_ros, point_from_ros

NODE_STATUS = "sensing: node"


def parse_requests(msgs: Sequence, frame_id: str) -> tuple[list[int], list[np.ndarray], list[int], dict[int, str]]:
    """The valid requests in ``frame_id``: (indexes, target points, stamps ns) and, per invalid one, why."""
    good, xys, stamps, bad = [], [], [], {}
    for i, m in enumerate(msgs):
        try:
            xy, t_ns = point_from_ros(m, frame_id)
        except ValueError as exc:
            bad[i] = str(exc)
            continue
        good.append(i)
        xys.append(xy)
        stamps.append(t_ns)
    return good, xys, stamps, bad


def detection_rows(v, msgs: Sequence, pts: np.ndarray, times_ns: np.ndarray, common: Mapping[str, Any],
                   hardware_id: str) -> list:
    """(status, None) per request of ``operations.sensing.DetectionVerdicts`` ``v``."""
    rows = []
    for k, (m, text) in enumerate(zip(msgs, v.texts())):
        rows.append((diag.detection_status(
            diag.OK if v.level_ok[k] else diag.WARN, text, m.header.stamp, pts[k], slot=int(v.slot[k]),
            snr_db=float(v.snr_db[k]), threshold_db=v.threshold_db, detected=bool(v.detected[k]),
            inside_region=bool(v.inside_region[k]), snr_flown_db=float(v.snr_flown_db[k]), flown=str(v.flown[k]),
            within_tolerance=bool(v.within_tolerance[k]),
            extra={"request_time_s": times_ns[k] / 1e9, **common, "max_tracking_error_m": float(v.tracking_error_m[k])},
            hardware_id=hardware_id), None))
    return rows


def localization_rows(v, msgs: Sequence, pts: np.ndarray, points: np.ndarray, simulated: bool, times_ns: np.ndarray,
                      common: Mapping[str, Any], frame_id: str, hardware_id: str) -> list:
    """(status, estimate or None) per request of ``operations.sensing.LocalizationVerdicts`` ``v``; ``points``:
    the estimate's position (the target, or with ``simulated`` the WLS estimate where there is one)."""
    max_error = np.fmax.reduce(v.tracking_errors_m, axis=1)  # NaN where nothing was flown
    rows = []
    for k, (m, text) in enumerate(zip(msgs, v.texts())):
        extra: dict[str, Any] = {"request_time_s": times_ns[k] / 1e9, **common,
                                 "max_tracking_error_m": float(max_error[k]), "simulated": simulated}
        estimate = None
        if v.has_estimate[k]:
            if simulated:
                extra.update(estimate_x_m=float(points[k][0]), estimate_y_m=float(points[k][1]))
            estimate = estimate_to_ros(points[k], v.crb_matrix_m2[k], frame_id, m.header.stamp)
        rows.append((diag.localization_status(
            diag.OK if v.level_ok[k] else diag.WARN, text, m.header.stamp, pts[k], start_slot=int(v.start_slot[k]),
            slots=v.slots[k].tolist(), crb_m2=float(v.crb_m2[k]), crb_max_m2=v.crb_max_m2,
            satisfied=bool(v.satisfied[k]), inside_region=bool(v.inside_region[k]), extra=extra,
            hardware_id=hardware_id, crb_flown_m2=float(v.crb_flown_m2[k]), flown=str(v.flown[k]),
            within_tolerance=bool(v.within_tolerance[k])), estimate))
    return rows


def node_status(state: str, frame_id: str, answered: Mapping[str, int], poses: Mapping[str, int], active: Optional[Any],
                waiting: str, stamp_text: str, hardware_id: str) -> RosDiagnosticStatus:
    """``sensing: node``: OK when active with an active trajectory that waits for nothing, else WARN.
    ``active``: ``operations.sensing_activation.Active`` or None; ``waiting``: a note ("" for none)."""
    values: dict[str, Any] = {"state": state, "frame_id": frame_id,
                              "answered_detection": answered["detection"], "answered_localization": answered["localization"],
                              "parameters": str(active.source) if active is not None else "none",
                              **{f"poses_{k}": n for k, n in poses.items()}}
    if active is not None:
        values.update(trajectory_stamp=stamp_text, crb_max_m2=active.model.crb_max_m2)
    level = diag.OK if state == "active" and active is not None and not waiting else diag.WARN
    text = (f"{state}: " + (f"answering for the trajectory stamped {active.trajectory.start_ns / 1e9:.3f} s "
                            f"({active.source})" if active is not None else "no active trajectory") + waiting)
    return diag.status_to_ros(NODE_STATUS, level, text, values, hardware_id)
