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
import time
from dataclasses import dataclass
from functools import cached_property
from typing import Optional

import numpy as np

from uav_isac_ros.certificate import Certificate
from uav_isac_ros.certificate.slot_groups import certify_in_groups
from uav_isac_ros.model.system import Model
from uav_isac_ros.check.audit import RegionAudit, WorstCase
from uav_isac_ros.check.motion import MotionCheck, check_motion
from uav_isac_ros.check.verdict import (SlotVerdict, VerdictState, crb_verdicts, detection_verdicts, motion_verdicts,
                                        overall_state, step_verdicts)
from uav_isac_ros.model.commanded import Interpolation
from uav_isac_ros.model.crb import window_indices
from uav_isac_ros.model.regions import Region

FIXED_START_TOLERANCE_M = 1e-6  # a pinned first pose is set exactly; this only absorbs rounding


def farthest_points_m(region: Region, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The point of D farthest from each slot position (where the echo SNR is lowest) and its distance
    max_{s in D} |q_n - s|, (N, 2) and (N,): a polygon's farthest point is a vertex, a circle's is radial."""
    xy = np.atleast_2d(np.asarray(xy_m, float))
    best_d = np.full(xy.shape[0], -np.inf)
    best = np.zeros_like(xy)
    for c in region.circles:
        d = xy - np.asarray(c.center_m)
        r = np.linalg.norm(d, axis=1)
        unit = np.where(r[:, None] > 0, -d / np.where(r > 0, r, 1.0)[:, None], np.array([1.0, 0.0]))
        pt, dist = np.asarray(c.center_m) + c.radius_m * unit, r + c.radius_m
        best = np.where((dist > best_d)[:, None], pt, best)
        best_d = np.maximum(best_d, dist)
    for p in region.polygons:
        dist = np.linalg.norm(xy[:, None, :] - p.vertices[None, :, :], axis=-1)
        k = np.argmax(dist, axis=1)
        far = dist[np.arange(xy.shape[0]), k]
        best = np.where((far > best_d)[:, None], p.vertices[k], best)
        best_d = np.maximum(best_d, far)
    return best, np.maximum(best_d, 0.0)


def farthest_distance_m(region: Region, xy_m: np.ndarray) -> np.ndarray:
    """max_{s in D} |q_n - s| per slot (``farthest_points_m``)."""
    return farthest_points_m(region, xy_m)[1]


def min_echo_snr(model: Model, region: Region, xy_m: np.ndarray) -> np.ndarray:
    """The smallest echo SNR over D in every slot (``eq:snr_detect`` at the farthest point), linear; from every
    position within the tracking tolerance eps of the slot's pose (the farthest point is eps farther)."""
    return _echo_snr_at_farthest(model, farthest_distance_m(region, xy_m))


def _echo_snr_at_farthest(model: Model, farthest_m: np.ndarray) -> np.ndarray:
    return model.echo_snr_at_horizontal_distance(farthest_m + model.tracking_tolerance_m)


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
    # per slot, for the typed verdicts (``verdicts``): the poses (N, 2), the steps (N,), the smallest echo SNR over
    # D (N,, linear) and the farthest point of D (N, 2) of each slot, and the window length L
    xy_m: Optional[np.ndarray] = None
    per_slot_step_m: Optional[np.ndarray] = None
    per_slot_snr: Optional[np.ndarray] = None
    per_slot_farthest_m: Optional[np.ndarray] = None
    localization_slots: int = 0
    motion: MotionCheck = MotionCheck()  # the commanded spline's speed and acceleration (CONTRACT 6); linear: empty

    @cached_property
    def verdicts(self) -> tuple[SlotVerdict, ...]:
        """One typed verdict per constraint and slot (``check.verdict``): every step's speed, every slot's
        detection, every start slot's CRB, then (the commanded spline only) every segment's speed and acceleration
        bound, in that order."""
        xy = self.xy_m
        n = xy.shape[0]
        windows = xy[window_indices(n, self.localization_slots, np.arange(n))]
        return (*step_verdicts(xy, self.per_slot_step_m, self.max_step_limit_m),
                *detection_verdicts(xy, self.per_slot_snr, self.per_slot_farthest_m, self.snr_threshold,
                                    self.certificate.tracking_tolerance_m),
                *crb_verdicts(self.certificate, windows),
                *motion_verdicts(self.motion, xy))

    @property
    def state(self) -> VerdictState:
        """VIOLATED if a verdict is violated (or the fixed start is missed), else UNDECIDED if a CRB verdict is
        undecided, else PROVEN (``ok``)."""
        if not self.start_ok:
            return VerdictState.VIOLATED
        return overall_state(self.verdicts)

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
    def cut_by_the_deadline(self) -> bool:
        """Failed only because the deadline stopped its certificate (nothing violated, motion, detection and the
        fixed start met): the same trajectory may pass with more time."""
        cert = self.certificate
        return bool(cert.timed_out and cert.violated_slots.size == 0 and self.motion_ok and self.detection_ok
                    and self.start_ok)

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
            within = "by the plan's deadline" if cert.timed_out else "within the certificate's cell budget"
            out.append(f"CRB: undecided {within} ({cert.cells} cells) for start slots "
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
                cell_budget: Optional[int] = None, interpolation: Optional[Interpolation] = None,
                velocities_mps: Optional[np.ndarray] = None, deadline_s: Optional[float] = None,
                workers: int = 1, stop_at_violation: bool = False) -> CheckReport:
    """Check speed, detection over D and the proven CRB over D for every start slot (and, with
    ``fixed_start_m``, that the first pose is that point: a continuous plan switch). With the model's
    ``max_acceleration_mps2`` the commanded spline's speed and acceleration bounds of every segment too
    (``check/motion.py``): they must be at most max_speed_mps and max_acceleration_mps2; ``interpolation`` and
    ``velocities_mps`` (a trajectory file's, ``uav-isac-verify``) judge a file's spline without the key.

    The CRB is judged by ``certify(..., limit_m2=crb_max_m2)`` (decide mode); with ``tolerance``
    the same call also closes the gap (UB - LB <= tolerance LB per slot: the final check of a
    plan, whose certificate goes to PLAN.json). ``refine_above_m2``: the slots whose best point is
    refined by pattern search for ``worst`` (all by default; ``math.inf``: none, so the certificate's own
    lower bounds and witnesses are reported, as ``uav-isac-verify`` does); it never changes the verdict.
    ``CheckReport.verdicts`` holds the typed verdict of every constraint and slot. ``deadline_s`` (a
    ``time.perf_counter()`` value: the plan clock's): the certificate's deadline (slots still open then are
    undecided, so the check fails), and no pattern search for ``worst`` when less time than the certificate took is
    left. ``workers``: threads for a robust certificate (eps > 0: its start slots in fixed groups,
    ``certificate.slot_groups``; the verdict does not depend on it). ``stop_at_violation``: the certificate stops
    at the first level that shows a violation (``certify``): a refused candidate's report then names the violations
    found by then.
    """
    xy = np.asarray(xy_m, float)
    cert = certify_in_groups(model, audit.region, xy, workers=workers, limit_m2=model.crb_max_m2, tolerance=tolerance,
                             cell_budget=cell_budget, deadline_s=deadline_s, stop_at_violation=stop_at_violation)
    if deadline_s is not None and time.perf_counter() + cert.elapsed_s > deadline_s:
        refine_above_m2 = math.inf  # the candidates for F are the certificate's own points: no time to refine them
    worst = worst_points(audit, model, xy, cert, refine_above_m2)
    steps = model.step_lengths_m(xy)
    far_m, far_dist_m = farthest_points_m(audit.region, xy)
    snr = _echo_snr_at_farthest(model, far_dist_m)
    return CheckReport(
        max_step_m=float(steps.max()),
        max_step_limit_m=model.max_step_m,
        min_snr=float(snr.min()),
        snr_threshold=model.detection_snr_threshold,
        worst=worst,
        crb_limit_m2=model.crb_max_m2,
        certificate=cert.with_points(worst.per_slot_crb_m2, worst.per_slot_point_m),
        start_offset_m=0.0 if fixed_start_m is None else float(np.linalg.norm(xy[0] - np.asarray(fixed_start_m, float))),
        xy_m=xy, per_slot_step_m=steps, per_slot_snr=snr, per_slot_farthest_m=far_m,
        localization_slots=model.localization_slots,
        motion=check_motion(model, xy, interpolation, velocities_mps),
    )
