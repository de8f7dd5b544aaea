"""The sensing node's ``~/check_region`` (CONTRACT section 3), without ROS: the whole-region audit of a
trajectory and its one-line answer.

The audit is the exact check every plan passes (``check.exact.exact_check``: speed, detection over D,
and the CRB of every start slot proven over D by the certificate, at the published gap), so a trajectory
passes ``~/check_region`` exactly when it would pass as a plan. ``audit_summary`` says pass or fail, the
worst CRB seen and where, the proven bound (or why there is none), the worst echo SNR over D and the
largest step; a fail starts with the failing constraints.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, CheckReport, exact_check
from uav_isac_ros.model.regions import Region
from uav_isac_ros.model.system import Model
from uav_isac_ros.operations.sensing import db


def audit_for(region: Region, previous: Optional[RegionAudit]) -> RegionAudit:
    """The search samples of ``region``: ``previous`` if it was built for this very region, else new ones."""
    if previous is not None and previous.region is region:
        return previous
    return RegionAudit(region)


def audit_region(model: Model, audit: RegionAudit, xy_m: np.ndarray) -> CheckReport:
    """The exact check of the trajectory ``xy_m`` (N, 2) over the audit's whole region, at the published gap."""
    return exact_check(model, audit, np.asarray(xy_m, float), tolerance=PUBLISHED_TOLERANCE)


def audit_summary(report: CheckReport) -> tuple[bool, str]:
    """``(passed, "pass: ..." or "fail: <failures>; ...")``: the one-line answer of ``~/check_region``."""
    cert, worst = report.certificate, report.worst
    worst_slot = int(np.argmax(worst.per_slot_crb_m2))
    wx, wy = worst.per_slot_point_m[worst_slot]
    bound = (f"proven <= {cert.max_upper_bound_m2:.4f} m^2 at every point of the region for every start slot"
             if cert.proven else f"not proven ({cert.violated_slots.size} start slots violated, "
             f"{cert.undecided_slots.size} undecided)")
    text = (f"worst CRB {worst.max_crb_m2:.4f} m^2 ({bound}; limit {report.crb_limit_m2:g}) at ({wx:.2f}, {wy:.2f}) "
            f"for start slot {worst_slot}, worst echo SNR {db(report.min_snr):.2f} dB (threshold "
            f"{db(report.snr_threshold):.2f} dB), max step {report.max_step_m:.3f} m (limit {report.max_step_limit_m:.3f} m)")
    if report.ok:
        return True, "pass: " + text
    return False, "fail: " + "; ".join(report.failures()) + "; " + text
