"""How the sensing node judges a request (CONTRACT sections 3, 4), without ROS.

* ``sensing_model`` / ``plan_model``: the model a trajectory is judged with, from scalar scenario
  values (the node's own parameters, or the ``plan_parameters`` its planner published) and the
  trajectory's N, period and altitude, which win over the values.
* ``request_times`` / ``request_slots``: a request stamped zero means now; its time maps to slot
  ``floor(((t - start) mod T) / slot)``, and a localization request uses the L slots starting there.
* ``detection_verdicts`` / ``localization_verdicts``: a batch of requests at once (echo SNR against
  the threshold, CRB against the limit, inside the region, the 2 x 2 CRB matrix of the estimate), as
  arrays with the one-line text of each answer; ``simulated_estimates`` the WLS estimates of simulated
  noisy ranges.
* the flown answers (CONTRACT section 5, ``operations.flown``): given the flown positions of each request's
  slots (``FlownPositions``, from the node's ``FlownRecord``), both verdicts also say what was flown
  (``flown``), whether every flown position stayed in its disc (``within_tolerance``; false is answered
  WARN) and the echo SNR / CRB from the flown positions (``snr_flown_db``, ``crb_flown_m2``). ``detected``
  and ``satisfied`` keep their meaning: the planned trajectory's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Optional

import numpy as np

from uav_isac_ros.model.crb import fisher_for_windows, window_indices
from uav_isac_ros.model.localization import simulate_ranges, wls_estimate
from uav_isac_ros.model.loop import slots_at
from uav_isac_ros.model.regions import Region
from uav_isac_ros.model.system import Model
from uav_isac_ros.operations.flown import (FLOWN_COMPLETE, FLOWN_NONE, FLOWN_PARTIAL, FlownPositions, flown_crb_m2,
                                           flown_snr, flown_state, outside_tolerance, tracking_errors_m,
                                           within_tolerance)
from uav_isac_ros.scenario import SCALAR_KEYS, SOLVER_DEFAULTS, model_from_values, model_values

MODEL_KEYS = tuple(k for k in SCALAR_KEYS if k not in SOLVER_DEFAULTS)  # the scalar keys a sensing model reads
TRAJECTORY_KEYS = ("num_slots", "period_s", "altitude_m")  # what a trajectory itself says
AGREEMENT_RTOL = 1e-6  # a plan's N, period and altitude agree with its trajectory's to this


def db(linear: float) -> float:
    """10 log10 of a linear ratio (-inf for 0 or less)."""
    return 10.0 * math.log10(linear) if linear > 0 else -math.inf


def db_array(linear: np.ndarray) -> np.ndarray:
    """``db`` of every element."""
    x = np.asarray(linear, float)
    positive = x > 0
    return np.where(positive, 10.0 * np.log10(np.where(positive, x, 1.0)), -np.inf)


# -- the model ------------------------------------------------------------------------------------
def trajectory_mismatches(values: Mapping[str, Any], num_slots: int, period_s: float, altitude_m: float) -> list[str]:
    """The keys of ``TRAJECTORY_KEYS`` present in ``values`` that differ from the trajectory's (relative 1e-6)."""
    got = {"num_slots": num_slots, "period_s": period_s, "altitude_m": altitude_m}
    return [k for k in TRAJECTORY_KEYS
            if k in values and not math.isclose(float(values[k]), float(got[k]), rel_tol=AGREEMENT_RTOL)]


def sensing_model(values: Mapping[str, Any], num_slots: int, period_s: float, altitude_m: float) -> Model:
    """The model of scalar scenario values (the ``MODEL_KEYS``, exactly one detection key; others are
    ignored) for a trajectory of ``num_slots`` slots over ``period_s`` at ``altitude_m``, which replace
    the values' own. The values are validated as a scenario's (``scenario.model_values``: no users or regions
    needed); raises ``ScenarioError`` naming a bad key (e.g. L > N)."""
    data: dict[str, Any] = {k: v for k, v in values.items() if k in MODEL_KEYS}
    data.update(num_slots=num_slots, period_s=period_s, altitude_m=altitude_m)
    return model_from_values(model_values(data))


def plan_model(values: Mapping[str, Any], num_slots: int, period_s: float, altitude_m: float) -> Model:
    """The model of the parameters a trajectory was planned with; they must agree with the trajectory on N,
    period and altitude (``ValueError`` naming the first that does not), then as ``sensing_model``."""
    got = {"num_slots": num_slots, "period_s": period_s, "altitude_m": altitude_m}
    for key in trajectory_mismatches(values, num_slots, period_s, altitude_m):
        raise ValueError(f"plan_parameters: '{key}' is {values[key]}, the trajectory's is {got[key]}")
    return sensing_model(values, num_slots, period_s, altitude_m)


# -- request time -> slot -------------------------------------------------------------------------
def request_times(stamps_ns: np.ndarray, now_ns: int) -> np.ndarray:
    """The request times (int64 ns): a zero stamp means ``now_ns``."""
    s = np.asarray(stamps_ns, dtype=np.int64)
    return np.where(s == 0, np.int64(now_ns), s)


def request_slots(times_ns: np.ndarray, start_ns: int, slot_s: float, num_slots: int,
                  pose_offsets_ns: Optional[np.ndarray] = None) -> np.ndarray:
    """The slot each request time falls in (``model.loop.slots_at``: the Path's pose stamps as boundaries)."""
    return slots_at(times_ns, start_ns, slot_s, num_slots, pose_offsets_ns)


def _inside(region: Optional[Region], targets_m: np.ndarray) -> np.ndarray:
    """Inside the region (False everywhere before a region is known)."""
    return region.contains(targets_m) if region is not None else np.zeros(targets_m.shape[0], bool)


def _where(inside: bool) -> str:
    return "" if inside else " (outside the sensing region)"


def _flown_text(state: str, value: str, outside_slots: list[int], tolerance_m: float, planned: int) -> str:
    """The flown part of an answer's text ('' when nothing was flown)."""
    if state == FLOWN_NONE:
        return ""
    text = f"; flown: {value}"
    if state == FLOWN_PARTIAL:
        text += f" ({planned} slots not flown yet or without a pose: planned positions)"
    if outside_slots:
        text += (f"; slot{'s' if len(outside_slots) > 1 else ''} {', '.join(map(str, outside_slots))} flown outside "
                 f"the {tolerance_m:g} m tolerance: the guarantee does not cover this answer")
    return text


def _outside_lists(outside: np.ndarray, slots: np.ndarray) -> list[list[int]]:
    """Per row the slots (trajectory indices) whose flown position left its disc."""
    return [s[o].tolist() for s, o in zip(np.asarray(slots).reshape(outside.shape), outside)]


# -- detection ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DetectionVerdicts:
    """Detection answers of a batch of P requests: the echo SNR of the slot's position against the threshold,
    and the echo SNR from the position flown in that slot (CONTRACT section 5)."""

    slot: np.ndarray  # (P,) int
    snr: np.ndarray  # (P,) linear
    snr_db: np.ndarray  # (P,)
    threshold: float  # linear (xi_d)
    threshold_db: float
    detected: np.ndarray  # (P,) bool: snr >= threshold (the planned position)
    inside_region: np.ndarray  # (P,) bool
    snr_flown_db: np.ndarray  # (P,) from the flown position of the slot; NaN without one
    flown: np.ndarray  # (P,) str: complete (the slot has a flown position) or none
    within_tolerance: np.ndarray  # (P,) bool: the flown position (if any) is within tracking_tolerance_m of the pose
    tracking_error_m: np.ndarray  # (P,) |flown - planned|, NaN without a flown position
    tolerance_m: float

    @property
    def level_ok(self) -> np.ndarray:
        """OK: detected and flown within tolerance; otherwise the answer is WARN."""
        return self.detected & self.within_tolerance

    def texts(self) -> list[str]:
        """The one-line message of each answer."""
        outside = _outside_lists(~self.within_tolerance[:, None], self.slot)
        return [f"slot {s}: echo SNR {d:.2f} dB {'>=' if ok else '<'} {self.threshold_db:.2f} dB: "
                f"{'detected' if ok else 'not detected'}"
                + _flown_text(state, f"echo SNR {f:.2f} dB", out, self.tolerance_m, 0) + _where(inside)
                for s, d, ok, inside, state, f, out in zip(self.slot.tolist(), self.snr_db, self.detected.tolist(),
                                                           self.inside_region.tolist(), self.flown.tolist(),
                                                           self.snr_flown_db, outside)]


def detection_verdicts(model: Model, xy_m: np.ndarray, slots: np.ndarray, targets_m: np.ndarray,
                       region: Optional[Region], flown: Optional[FlownPositions] = None) -> DetectionVerdicts:
    """Paired rows: request i at ``targets_m[i]`` in slot ``slots[i]`` of the trajectory ``xy_m`` (N, 2) (echo
    SNR ``eq:snr_detect``); ``flown`` the flown position of each request's slot, (P,) or (P, 1) (none if not given)."""
    xy, pts, sl = np.asarray(xy_m, float), np.asarray(targets_m, float).reshape(-1, 2), np.asarray(slots, np.int64)
    snr = model.echo_snr_paired(xy[sl], pts)
    thr = model.detection_snr_threshold
    f = FlownPositions.nothing((sl.shape[0],)) if flown is None else \
        FlownPositions(np.asarray(flown.xy_m, float).reshape(-1, 2), np.asarray(flown.has_pose, bool).reshape(-1))
    error = tracking_errors_m(xy[sl], f)
    return DetectionVerdicts(slot=sl, snr=snr, snr_db=db_array(snr), threshold=thr, threshold_db=db(thr),
                             detected=snr >= thr, inside_region=_inside(region, pts),
                             snr_flown_db=np.where(f.has_pose, db_array(flown_snr(model, f, pts)), np.nan),
                             flown=np.where(f.has_pose, FLOWN_COMPLETE, FLOWN_NONE),
                             within_tolerance=~outside_tolerance(error, model.tracking_tolerance_m),
                             tracking_error_m=error, tolerance_m=model.tracking_tolerance_m)


# -- localization ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class LocalizationVerdicts:
    """Localization answers of a batch of P requests: the CRB of the window of L slots against the limit, and
    the CRB of the positions flown in the window's slots (CONTRACT section 5)."""

    start_slot: np.ndarray  # (P,) int
    slots: np.ndarray  # (P, L) int: the window, cyclic
    crb_m2: np.ndarray  # (P,) tr(J^-1), NaN or inf where the FIM is singular (the planned positions)
    crb_max_m2: float
    satisfied: np.ndarray  # (P,) bool: crb_m2 <= crb_max_m2
    inside_region: np.ndarray  # (P,) bool
    crb_matrix_m2: np.ndarray  # (P, 2, 2) J^-1, symmetrized: the estimate's covariance
    has_estimate: np.ndarray  # (P,) bool: the CRB and its matrix are finite (an estimate can be published)
    crb_flown_m2: np.ndarray  # (P,) from the flown positions (partial: planned ones for the missing); NaN for none
    flown: np.ndarray  # (P,) str: complete, partial or none
    within_tolerance: np.ndarray  # (P,) bool: every flown position used is within tracking_tolerance_m of its pose
    tracking_errors_m: np.ndarray  # (P, L) |flown - planned| per slot, NaN where no flown position
    tolerance_m: float

    @property
    def level_ok(self) -> np.ndarray:
        """OK: satisfied and flown within tolerance; otherwise the answer is WARN."""
        return self.satisfied & self.within_tolerance

    def texts(self) -> list[str]:
        """The one-line message of each answer."""
        outside = _outside_lists(outside_tolerance(self.tracking_errors_m, self.tolerance_m), self.slots)
        missing = np.isnan(self.tracking_errors_m).sum(axis=1).tolist()
        return [f"slots {w[0]}..{w[-1]}: CRB {c:.4g} m^2 {'<=' if ok else '>'} {self.crb_max_m2:g} m^2: "
                f"{'satisfied' if ok else 'not satisfied'}"
                + _flown_text(state, f"CRB {cf:.4g} m^2", out, self.tolerance_m, miss) + _where(inside)
                for w, c, ok, inside, state, cf, out, miss in zip(self.slots.tolist(), self.crb_m2,
                                                                  self.satisfied.tolist(), self.inside_region.tolist(),
                                                                  self.flown.tolist(), self.crb_flown_m2, outside,
                                                                  missing)]


def localization_verdicts(model: Model, xy_m: np.ndarray, start_slots: np.ndarray, targets_m: np.ndarray,
                          region: Optional[Region], flown: Optional[FlownPositions] = None) -> LocalizationVerdicts:
    """Paired rows: request i at ``targets_m[i]`` with the window starting at ``start_slots[i]`` (CRB ``eq:crb``);
    ``flown`` the flown positions of each window's L slots, (P, L) (none if not given)."""
    xy, pts, sl = np.asarray(xy_m, float), np.asarray(targets_m, float).reshape(-1, 2), np.asarray(start_slots, np.int64)
    fim = fisher_for_windows(model, xy, sl, pts)  # once: both the CRB and its matrix
    crb, cov = fim.crb_m2, fim.inverse_m2
    finite = np.isfinite(crb) & np.all(np.isfinite(cov.reshape(-1, 4)), axis=1)
    windows = window_indices(xy.shape[0], model.localization_slots, sl)
    f = FlownPositions.nothing(windows.shape) if flown is None else flown
    planned = xy[windows]
    errors = tracking_errors_m(planned, f)
    return LocalizationVerdicts(start_slot=sl, slots=windows,
                                crb_m2=crb, crb_max_m2=model.crb_max_m2, satisfied=crb <= model.crb_max_m2,
                                inside_region=_inside(region, pts), crb_matrix_m2=0.5 * (cov + np.swapaxes(cov, 1, 2)),
                                has_estimate=finite, crb_flown_m2=flown_crb_m2(model, planned, f, pts),
                                flown=flown_state(f.has_pose),
                                within_tolerance=within_tolerance(errors, model.tracking_tolerance_m),
                                tracking_errors_m=errors, tolerance_m=model.tracking_tolerance_m)


def simulated_ranges(model: Model, xy_m: np.ndarray, windows: np.ndarray, targets_m: np.ndarray,
                     rng: np.random.Generator) -> np.ndarray:
    """Noisy ranges (``eq:local_d``) from the L positions of each window (P, L) to its target, (P, L); the
    draws are those of one ``simulate_ranges`` call per request, in order."""
    xy, pts = np.asarray(xy_m, float), np.asarray(targets_m, float).reshape(-1, 2)
    return simulate_ranges(model, xy[np.asarray(windows)], pts[:, None, :], rng)


def simulated_estimates(model: Model, xy_m: np.ndarray, windows: np.ndarray, measured_m: np.ndarray,
                        targets_m: np.ndarray) -> np.ndarray:
    """The WLS estimate of each request from its measured ranges (P, L), started at the true target, (P, 2).

    ``wls_estimate`` is the model's solver for one target (Gauss-Newton until its step is below 1 nm), so
    this calls it once per request."""
    xy, pts = np.asarray(xy_m, float), np.asarray(targets_m, float).reshape(-1, 2)
    out = np.empty_like(pts)
    for i, (w, measured) in enumerate(zip(np.asarray(windows), np.asarray(measured_m, float))):
        out[i] = wls_estimate(model, xy[w], measured, pts[i])
    return out
