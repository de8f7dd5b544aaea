"""The exact check every trajectory passes before it leaves the core.

Independent of the convex surrogates: it evaluates the constraints of (OP) with
the exact formulas of Section II. Speed (eq. 1, cyclic), detection at every point
of D in every slot (``eq:detect_con``, via the farthest point of D) and the CRB
for every start slot over the whole region (``eq:local_con``), *proven* by the
branch-and-bound certificate (``certificate.certify`` in decide mode): a
trajectory passes only if every start slot's upper bound, valid at every point of
D, is at most xi_l. A trajectory the certificate cannot decide within its cell
budget fails, and the reason says so.

``CheckReport.worst`` (per start slot: a value Phi takes at a point of D, and the
point) feeds the reference set F. It starts from the certificate's best points
(its lower bounds and witnesses) and refines them by the projected pattern search
of ``RegionAudit`` (cheap local candidates, never the judge), so F receives the
local maxima, as the search used to give.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.certificate import Certificate, certify
from uav_isac_ros.model.system import Model
from uav_isac_ros.check.audit import RegionAudit, WorstCase
from uav_isac_ros.check.motion import MotionCheck, check_motion
from uav_isac_ros.model.regions import Region

FIXED_START_TOLERANCE_M = 1e-6  # a pinned first pose is set exactly; this only absorbs rounding


def farthest_distance_m(region: Region, xy_m: np.ndarray) -> np.ndarray:
    """max_{s in D} |q_n - s| per slot: a polygon's farthest point is a vertex, a circle's is radial."""
    xy = np.atleast_2d(np.asarray(xy_m, float))
    far = np.zeros(xy.shape[0])
    for c in region.circles:
        far = np.maximum(far, np.linalg.norm(xy - np.asarray(c.center_m), axis=1) + c.radius_m)
    for p in region.polygons:
        far = np.maximum(far, np.linalg.norm(xy[:, None, :] - p.vertices[None, :, :], axis=-1).max(axis=1))
    return far


def min_echo_snr(model: Model, region: Region, xy_m: np.ndarray) -> np.ndarray:
    """The smallest echo SNR over D in every slot (``eq:snr_detect`` at the farthest point), linear; from every
    position within the tracking tolerance eps of the slot's pose (the farthest point is eps farther)."""
    return model.echo_snr_at_horizontal_distance(farthest_distance_m(region, xy_m) + model.tracking_tolerance_m)


@dataclass(frozen=True)
class CheckReport:
    max_step_m: float
    max_step_limit_m: float
    min_snr: float
    snr_threshold: float
    worst: WorstCase  # per start slot: the largest CRB seen at a point of D, and that point
    crb_limit_m2: float
    certificate: Certificate  # the judge of the CRB (decide mode at crb_limit_m2)
    start_offset_m: float = 0.0  # |q_0 - fixed start| when the plan pins its first pose, else 0
    motion: MotionCheck = MotionCheck()  # the commanded spline's speed and acceleration (CONTRACT 6); linear: empty

    @property
    def acceleration_ok(self) -> bool:
        return self.motion.acceleration_ok

    @property
    def motion_ok(self) -> bool:
        """Speed (the per-slot step, and the spline's bound at every time) and acceleration: the limits of motion."""
        return self.speed_ok and self.acceleration_ok

    @property
    def start_ok(self) -> bool:
        return self.start_offset_m <= FIXED_START_TOLERANCE_M

    @property
    def speed_ok(self) -> bool:
        return self.max_step_m <= self.max_step_limit_m and self.motion.speed_ok

    @property
    def detection_ok(self) -> bool:
        return self.min_snr >= self.snr_threshold

    @property
    def crb_ok(self) -> bool:
        """Proven for every start slot and every point of D (violated or undecided: not ok)."""
        return self.certificate.proven

    @property
    def crb_undecided(self) -> bool:
        """Refused only because the certificate ran out of cells (no point above the limit was seen)."""
        return not self.crb_ok and self.certificate.violated_slots.size == 0

    @property
    def ok(self) -> bool:
        return self.motion_ok and self.detection_ok and self.crb_ok and self.start_ok

    def failures(self) -> list[str]:
        out = []
        if not self.max_step_m <= self.max_step_limit_m:
            out.append(f"speed: step {self.max_step_m:.6g} m > {self.max_step_limit_m:.6g} m")
        out += self.motion.failures()
        if not self.detection_ok:
            out.append(f"detection: echo SNR {10 * math.log10(self.min_snr):.4f} dB < {10 * math.log10(self.snr_threshold):.4f} dB")
        cert = self.certificate
        viol, undecided = cert.violated_slots, cert.undecided_slots
        if viol.size:
            m = int(viol[np.argmax(self.worst.per_slot_crb_m2[viol])])
            x, y = self.worst.per_slot_point_m[m]
            out.append(f"CRB: {self.worst.per_slot_crb_m2[m]:.6g} m^2 > {self.crb_limit_m2:.6g} m^2 at ({x:.3f}, {y:.3f}) m for "
                       f"start slot {m} ({viol.size} start slot{'s' if viol.size > 1 else ''} violated)"
                       + cert.displaced_text(m))
        if undecided.size:
            out.append(f"CRB: undecided within the certificate's cell budget ({cert.cells} cells) for start slots "
                       f"{undecided.tolist()}: whole-region max in [{cert.per_slot_lower_bound_m2[undecided].max():.9g}, "
                       f"{cert.per_slot_upper_bound_m2[undecided].max():.9g}] m^2, limit {self.crb_limit_m2:.9g} m^2")
        if not self.start_ok:
            out.append(f"fixed start: first pose {self.start_offset_m:.3g} m from the fixed start")
        return out


PUBLISHED_TOLERANCE = 1e-3  # the gap of a published certificate (PLAN.json, ~/check_region): CONTRACT section 4
REFINE_ROUNDS = 400  # the pattern search of ``worst`` (candidates for F, not the verdict) stops there


def worst_points(audit: RegionAudit, model: Model, xy_m: np.ndarray, cert: Certificate,
                 refine_above_m2: float = 0.0) -> WorstCase:
    """Per start slot, the certificate's best point of D, refined by pattern search where its value is at
    least ``refine_above_m2`` (the refined value is a value at a point of D too, never above the upper bound)."""
    val = cert.per_slot_lower_bound_m2.copy()
    pts = cert.per_slot_witness_m.copy()
    if cert.tracking_tolerance_m > 0.0:  # the witnesses are displaced flights; a search at the poses finds less
        return WorstCase(val, pts)
    sel = np.flatnonzero(np.isfinite(val) & (val >= refine_above_m2))
    if sel.size:
        half = cert.per_slot_witness_half_m
        step = None if half is None else 2.0 * np.nan_to_num(half[sel], nan=audit.spacing_m)
        p, v = audit.refine(model, xy_m, sel, pts[sel], val[sel], initial_step_m=step, max_rounds=REFINE_ROUNDS)
        better = v > val[sel]
        val[sel[better]], pts[sel[better]] = v[better], p[better]
    return WorstCase(val, pts)


def exact_check(model: Model, audit: RegionAudit, xy_m: np.ndarray, refine_above_m2: float = 0.0,
                fixed_start_m: np.ndarray | None = None, tolerance: Optional[float] = None,
                cell_budget: Optional[int] = None) -> CheckReport:
    """Check speed, detection over D and the proven CRB over D for every start slot (and, with
    ``fixed_start_m``, that the first pose is that point: a continuous plan switch). With the model's
    ``max_acceleration_mps2`` the commanded spline's speed and acceleration bounds of every segment too
    (``check/motion.py``): they must be at most max_speed_mps and max_acceleration_mps2.

    The CRB is judged by ``certify(..., limit_m2=crb_max_m2)`` (decide mode); with ``tolerance``
    the same call also closes the gap (UB - LB <= tolerance LB per slot: the final check of a
    plan, whose certificate goes to PLAN.json). ``refine_above_m2``: the slots whose best point is
    refined by pattern search for ``worst`` (all by default); it never changes the verdict.
    """
    xy = np.asarray(xy_m, float)
    cert = certify(model, audit.region, xy, limit_m2=model.crb_max_m2, tolerance=tolerance, cell_budget=cell_budget)
    worst = worst_points(audit, model, xy, cert, refine_above_m2)
    return CheckReport(
        max_step_m=float(model.step_lengths_m(xy).max()),
        max_step_limit_m=model.max_step_m,
        min_snr=float(min_echo_snr(model, audit.region, xy).min()),
        snr_threshold=model.detection_snr_threshold,
        worst=worst,
        crb_limit_m2=model.crb_max_m2,
        certificate=cert.with_points(worst.per_slot_crb_m2, worst.per_slot_point_m),
        start_offset_m=0.0 if fixed_start_m is None else float(np.linalg.norm(xy[0] - np.asarray(fixed_start_m, float))),
        motion=check_motion(model, xy),
    )
