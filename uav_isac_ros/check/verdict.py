"""The typed verdict of the exact check, one per constraint and slot (what ``uav-isac-verify`` formats).

``CheckReport.verdicts`` lists, in this order, the speed verdict of every step (eq. 1, the closing step
included), the detection verdict of every slot (``eq:detect_con`` at the farthest point of D) and the CRB
verdict of every start slot (``eq:local_con``, decided by the certificate), then, for the commanded spline
only, the speed and the acceleration verdict of every segment. Each carries the slot, a state,
the value and the limit it was judged against, the point of D that shows the value (a witness) and the
vehicle positions behind it; callers decide on ``state`` and ``kind``, never on text.

Kinds: ``SPEED`` is the seed's step of slot n (pose n to pose n+1); the commanded spline (CONTRACT section 6)
adds ``COMMANDED_SPEED`` (a segment's proven speed bound against max_speed_mps) and ``ACCELERATION`` (its
acceleration bound against max_acceleration_mps2), one each per segment n (pose n to pose n+1).
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.certificate.result import crb_undecided_line, crb_violated_line


class ConstraintKind(str, enum.Enum):
    """Which constraint of (OP) a verdict judges."""

    SPEED = "speed"  # a step (or a commanded segment) against max_speed_mps
    DETECTION = "detection"  # the echo SNR at the farthest point of D against xi_d
    CRB = "crb"  # the whole-region CRB of a start slot against xi_l
    # the commanded spline (CONTRACT section 6): a segment's proven speed bound against max_speed_mps, its
    # acceleration bound against max_acceleration_mps2 (``check/motion.py``)
    COMMANDED_SPEED = "commanded_speed"
    ACCELERATION = "acceleration"


class VerdictState(str, enum.Enum):
    """What the check established for one constraint and slot."""

    PROVEN = "proven"  # holds (speed, detection: exact formulas; CRB: the certificate's upper bound)
    VIOLATED = "violated"  # fails at the witness (a value attained by the plan, or by an allowed flight)
    UNDECIDED = "undecided"  # neither, within the certificate's cell budget (CRB only)


@dataclass(frozen=True)
class SlotVerdict:
    """One constraint of one slot.

    * ``slot``: speed: the step from pose ``slot`` to the next; detection: the slot; CRB: the start slot.
    * ``value`` against ``limit``: speed: the step, m (limit delta V); detection: the smallest echo SNR over D,
      linear (limit xi_d); CRB: the largest value attained at the witness, m^2 (the certificate's lower bound;
      limit xi_l), with ``upper_bound`` the bound proven at every point of D.
    * ``witness_m`` (2,): the point of D where ``value`` is taken (detection: the farthest point; CRB: the
      certificate's witness); None for speed.
    * ``positions_m`` (P, 2): the planned poses behind the value (speed: the step's two poses; detection: the
      slot's pose; CRB: the window's L poses).
    * ``displaced_m`` (L, 2): with a tracking tolerance eps > 0, the echo positions (each within eps of its pose)
      at which a CRB ``value`` is attained; else None.
    """

    kind: ConstraintKind
    slot: int
    state: VerdictState
    value: float
    limit: float
    witness_m: Optional[np.ndarray]
    positions_m: np.ndarray
    upper_bound: Optional[float] = None
    displaced_m: Optional[np.ndarray] = None
    tracking_tolerance_m: float = 0.0

    def line(self, num_slots: int) -> str:
        """The line ``uav-isac-verify`` prints for a verdict that is not proven (CONTRACT section 4: slot,
        witness point, value, limit)."""
        if self.kind is ConstraintKind.SPEED:
            (x0, y0), (x1, y1) = self.positions_m
            return (f"speed: slot {self.slot} -> {(self.slot + 1) % num_slots}: step {self.value:.6g} m > limit "
                    f"{self.limit:.6g} m (from ({x0:.4f}, {y0:.4f}) to ({x1:.4f}, {y1:.4f}) m)")
        if self.kind in (ConstraintKind.COMMANDED_SPEED, ConstraintKind.ACCELERATION):
            what, unit = (("speed", "m/s") if self.kind is ConstraintKind.COMMANDED_SPEED else ("acceleration", "m/s^2"))
            return (f"{what}: the commanded spline's proven bound {self.value:.6g} {unit} > limit {self.limit:.6g} {unit} "
                    f"on segment {self.slot} (pose {self.slot} to pose {(self.slot + 1) % num_slots})")
        if self.kind is ConstraintKind.DETECTION:
            x, y = self.witness_m
            eps = self.tracking_tolerance_m
            within = f" from a position within {eps:g} m of its pose" if eps > 0.0 else ""
            return (f"detection: slot {self.slot}: echo SNR {10 * math.log10(self.value):.4f} dB at ({x:.4f}, {y:.4f}) m"
                    f"{within} < threshold {10 * math.log10(self.limit):.4f} dB")
        if self.state is VerdictState.VIOLATED:
            return crb_violated_line(self.slot, self.value, self.witness_m, self.limit, self.displaced_m,
                                     self.tracking_tolerance_m)
        return crb_undecided_line(self.slot, self.value, self.upper_bound, self.limit)


def overall_state(verdicts: tuple[SlotVerdict, ...]) -> VerdictState:
    """VIOLATED if any verdict is, else UNDECIDED if any is, else PROVEN (a violation wins over undecided)."""
    states = {v.state for v in verdicts}
    for s in (VerdictState.VIOLATED, VerdictState.UNDECIDED):
        if s in states:
            return s
    return VerdictState.PROVEN


def step_verdicts(xy_m: np.ndarray, steps_m: np.ndarray, limit_m: float) -> list[SlotVerdict]:
    """Speed (eq. 1): the step of every slot n (pose n to pose n+1, cyclic) at most delta V."""
    xy = np.asarray(xy_m, float)
    nxt = np.roll(xy, -1, axis=0)
    ok = steps_m <= limit_m
    return [SlotVerdict(ConstraintKind.SPEED, int(k), VerdictState.PROVEN if ok[k] else VerdictState.VIOLATED,
                        float(steps_m[k]), float(limit_m), None, np.stack((xy[k], nxt[k])))
            for k in range(xy.shape[0])]


def detection_verdicts(xy_m: np.ndarray, snr: np.ndarray, farthest_m: np.ndarray, threshold: float,
                       tracking_tolerance_m: float) -> list[SlotVerdict]:
    """Detection (``eq:detect_con``): the echo SNR at the farthest point of D of every slot at least xi_d."""
    xy = np.asarray(xy_m, float)
    ok = snr >= threshold
    return [SlotVerdict(ConstraintKind.DETECTION, int(k), VerdictState.PROVEN if ok[k] else VerdictState.VIOLATED,
                        float(snr[k]), float(threshold), farthest_m[k], xy[k:k + 1],
                        tracking_tolerance_m=float(tracking_tolerance_m))
            for k in range(xy.shape[0])]


def motion_verdicts(motion, xy_m: np.ndarray) -> list[SlotVerdict]:
    """The commanded spline's limits (``check.motion.MotionCheck``), per segment n (pose n to pose n+1): the proven
    speed bound at most max_speed_mps, the acceleration bound at most max_acceleration_mps2 (when there is one).
    None for the linear path (its speed is the step's verdict)."""
    xy = np.asarray(xy_m, float)
    nxt = np.roll(xy, -1, axis=0)
    out = []
    for kind, bound, limit in ((ConstraintKind.COMMANDED_SPEED, motion.segment_speed_bound_mps, motion.speed_limit_mps),
                               (ConstraintKind.ACCELERATION, motion.segment_acceleration_bound_mps2,
                                motion.acceleration_limit_mps2)):
        if bound is None or limit is None:
            continue
        ok = bound <= limit
        out += [SlotVerdict(kind, int(k), VerdictState.PROVEN if ok[k] else VerdictState.VIOLATED, float(bound[k]),
                            float(limit), None, np.stack((xy[k], nxt[k]))) for k in range(bound.shape[0])]
    return out


_CRB_STATE = {"proven": VerdictState.PROVEN, "violated": VerdictState.VIOLATED}


def crb_verdicts(cert, window_poses_m: np.ndarray) -> list[SlotVerdict]:
    """The CRB (``eq:local_con``) of every start slot as the certificate decided it (a slot it did not check
    is undecided). ``window_poses_m`` (N, L, 2): each start slot's window of poses."""
    limit = math.nan if cert.limit_m2 is None else float(cert.limit_m2)
    disp = cert.per_slot_witness_positions_m if cert.tracking_tolerance_m > 0.0 else None
    return [SlotVerdict(ConstraintKind.CRB, int(m), _CRB_STATE.get(str(cert.per_slot_status[m]), VerdictState.UNDECIDED),
                        float(cert.per_slot_lower_bound_m2[m]), limit, cert.per_slot_witness_m[m], window_poses_m[m],
                        upper_bound=float(cert.per_slot_upper_bound_m2[m]),
                        displaced_m=None if disp is None else disp[m], tracking_tolerance_m=cert.tracking_tolerance_m)
            for m in range(cert.per_slot_status.shape[0])]
