"""``Certificate``: what the branch and bound proved, per start slot, and its PLAN.json form."""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

PROVEN, VIOLATED, UNDECIDED, UNCHECKED = "proven", "violated", "undecided", "unchecked"


@dataclass(frozen=True)
class Certificate:
    """Whole-region CRB bounds of one trajectory, per start slot m.

    * ``per_slot_upper_bound_m2[m]``: proven ``>= Phi^[m](s)`` for every s in D (rounding included);
      +inf where nothing finite was proven (a cell with a possibly singular FIM, an unchecked slot).
    * ``per_slot_lower_bound_m2[m]``: a rigorous lower bound of Phi^[m] at ``per_slot_witness_m[m]``,
      a point of D (the best point seen); ``-inf`` and NaN point for an unchecked slot.
      ``per_slot_witness_half_m[m]``: the half-width of the cell the witness came from.
    * ``per_slot_status[m]``: ``"proven"`` (decide mode: upper bound <= limit; gap mode without a
      limit: the gap closed), ``"violated"`` (the witness exceeds the limit), ``"undecided"`` (cell
      budget, or a maximum within the safety factor of the limit), ``"unchecked"`` (not in ``slots``).
    """

    per_slot_upper_bound_m2: np.ndarray  # (N,)
    per_slot_lower_bound_m2: np.ndarray  # (N,)
    per_slot_witness_m: np.ndarray  # (N, 2)
    per_slot_status: np.ndarray  # (N,) str
    limit_m2: Optional[float]
    tolerance: Optional[float]
    cells: int
    elapsed_s: float
    per_slot_witness_half_m: Optional[np.ndarray] = None  # (N,) half-width of the cell the witness is the centre
    # (or projection) of: how far the witness may be from the best point of that cell
    tracking_tolerance_m: float = 0.0  # eps: the bounds hold for every echo position within eps of its pose
    per_slot_witness_positions_m: Optional[np.ndarray] = None  # (N, L, 2) with eps > 0: the displaced echo positions
    # of the window at which ``per_slot_lower_bound_m2`` is attained (each within eps of its pose)
    timed_out: bool = False  # the deadline (``certify``'s ``deadline_s``) left the undecided slots open

    @property
    def checked_slots(self) -> np.ndarray:
        return np.flatnonzero(self.per_slot_status != UNCHECKED)

    @property
    def proven(self) -> bool:
        """Every checked start slot proven (all N unless ``certify`` was given ``slots``)."""
        st = self.per_slot_status[self.checked_slots]
        return bool(st.size) and bool(np.all(st == PROVEN))

    @property
    def violated_slots(self) -> np.ndarray:
        return np.flatnonzero(self.per_slot_status == VIOLATED)

    @property
    def undecided_slots(self) -> np.ndarray:
        return np.flatnonzero(self.per_slot_status == UNDECIDED)

    @property
    def max_upper_bound_m2(self) -> float:
        return float(np.max(self.per_slot_upper_bound_m2))

    @property
    def max_lower_bound_m2(self) -> float:
        return float(np.max(self.per_slot_lower_bound_m2))

    def with_points(self, values_m2: np.ndarray, points_m: np.ndarray) -> "Certificate":
        """The same certificate with better lower bounds where ``values_m2[m]`` (Phi at ``points_m[m]``,
        a point of D, e.g. a local maximum found from the witness) exceeds ``per_slot_lower_bound_m2[m]``.

        The upper bounds and statuses are unchanged (a proven bound holds at every point of D). With a tracking
        tolerance the witnesses are displaced flights, which values at the poses cannot replace: unchanged."""
        if self.tracking_tolerance_m > 0.0:
            return self
        val = np.asarray(values_m2, float)
        better = (val > self.per_slot_lower_bound_m2) & (self.per_slot_status != UNCHECKED)
        if not np.any(better):
            return self
        low, wit = self.per_slot_lower_bound_m2.copy(), self.per_slot_witness_m.copy()
        low[better], wit[better] = val[better], np.asarray(points_m, float)[better]
        return replace(self, per_slot_lower_bound_m2=low, per_slot_witness_m=wit,
                       per_slot_upper_bound_m2=np.maximum(self.per_slot_upper_bound_m2, low))

    def failures(self) -> list[str]:
        """One line per slot that is not proven: slot, witness point, value, limit."""
        out = []
        disp = self.per_slot_witness_positions_m
        for m in self.violated_slots:
            out.append(crb_violated_line(m, self.per_slot_lower_bound_m2[m], self.per_slot_witness_m[m], self.limit_m2,
                                         None if disp is None else disp[m], self.tracking_tolerance_m))
        for m in self.undecided_slots:
            out.append(crb_undecided_line(m, self.per_slot_lower_bound_m2[m], self.per_slot_upper_bound_m2[m],
                                          self.limit_m2))
        return out

    def displaced_text(self, slot: int) -> str:
        """With a tracking tolerance, the displaced echo positions of a witness, for a violation's line."""
        disp = self.per_slot_witness_positions_m
        return displaced_text(None if disp is None else disp[slot], self.tracking_tolerance_m)

    def to_json_dict(self) -> dict:
        """The PLAN.json ``certificate`` object (CONTRACT section 4), plus the limit and per-slot status.

        Non-finite numbers become None (strict JSON). Needs every slot checked.
        """
        if np.any(self.per_slot_status == UNCHECKED):
            raise ValueError("certificate covers only some start slots; certify every slot for PLAN.json")
        return {
            "proven": self.proven,
            "per_slot_upper_bound_m2": [_finite(v) for v in self.per_slot_upper_bound_m2],
            "per_slot_lower_bound_m2": [_finite(v) for v in self.per_slot_lower_bound_m2],
            "per_slot_witness_m": [[_finite(x), _finite(y)] for x, y in self.per_slot_witness_m],
            "per_slot_status": [str(s) for s in self.per_slot_status],
            "crb_limit_m2": self.limit_m2,
            "tolerance": self.tolerance,
            "cells": int(self.cells),
            "elapsed_s": float(self.elapsed_s),
            "tracking_tolerance_m": float(self.tracking_tolerance_m),
            **({} if self.per_slot_witness_positions_m is None else {"per_slot_witness_positions_m": [
                [[_finite(x), _finite(y)] for x, y in q] for q in self.per_slot_witness_positions_m]}),
        }


def _limit_text(limit_m2: Optional[float]) -> str:
    return "-" if limit_m2 is None or math.isnan(limit_m2) else f"{limit_m2:.6g}"


def displaced_text(positions_m: Optional[np.ndarray], tracking_tolerance_m: float) -> str:
    """`` with the echo positions displaced within eps m to (x, y), ... m`` for a violated CRB line; "" at eps 0."""
    if positions_m is None or tracking_tolerance_m <= 0.0:
        return ""
    pts = ", ".join(f"({x:.3f}, {y:.3f})" for x, y in positions_m)
    return f" with the echo positions displaced within {tracking_tolerance_m:g} m to {pts} m"


def crb_violated_line(slot: int, value_m2: float, witness_m: np.ndarray, limit_m2: Optional[float],
                      displaced_m: Optional[np.ndarray] = None, tracking_tolerance_m: float = 0.0) -> str:
    """The line of a violated start slot: slot, witness point, value, limit (and the displaced echo positions)."""
    x, y = witness_m
    return (f"CRB: start slot {slot}: {value_m2:.6g} m^2 at ({x:.4f}, {y:.4f}) m > limit {_limit_text(limit_m2)} m^2"
            + displaced_text(displaced_m, tracking_tolerance_m))


def crb_undecided_line(slot: int, lower_m2: float, upper_m2: float, limit_m2: Optional[float]) -> str:
    """The line of a start slot the certificate left undecided within its cell budget."""
    return (f"CRB: start slot {slot}: undecided within the cell budget (whole-region max in "
            f"[{lower_m2:.6g}, {upper_m2:.6g}] m^2, limit {_limit_text(limit_m2)} m^2)")


def _finite(v: float) -> Optional[float]:
    v = float(v)
    return v if math.isfinite(v) else None
