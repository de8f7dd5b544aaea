"""The planner entry ``plan()``: the pipeline every method runs through.

canonical region -> Omega (Lemma 1): empty, a single point, or a fixed start outside it end the plan
(infeasible, with a typed reason) -> a speed limit that keeps every window too small to localize ends it too
(a proven lower bound of the CRB above xi_l) -> the warm start's shape -> the method (``registry.method_for``:
``default``, ``scp``, ``paper``, ``taylor-adaptive``, ``taylor-fixed``) -> the final exact check of
the best accepted iterate (decide and gap mode, with fallbacks) -> ``PlanResult`` with its
certificate. Whatever the method, a trajectory leaves only through ``_final``.
"""
from __future__ import annotations

import time
from typing import Callable, Optional

import numpy as np

from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, exact_check, min_echo_snr
from uav_isac_ros.model.crb import slot_weights_by_powers
from uav_isac_ros.model.regions import Circle, Polygon, Region
from uav_isac_ros.model.system import Model
from uav_isac_ros.planner.context import Outcome, PlanContext
from uav_isac_ros.planner.errors import PlanEnded, PlanStopped
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.planner.records import Phase, ProgressCallback
from uav_isac_ros.planner.registry import method_for
from uav_isac_ros.planner.result import PlanResult
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import Scenario

CERTIFICATE_TOLERANCE = PUBLISHED_TOLERANCE  # gap of the returned plan's certificate (CONTRACT section 4)
SPEED_BOUND_MARGIN = 1e-6  # relative: the speed pre-check refuses only a bound this far above crb_max_m2
FINAL_FALLBACKS = 3  # accepted iterates tried, latest first, if the final check refuses the best one
CANCELLED_TEXT = "cancelled: the caller asked the plan to stop"


def plan(scenario: Scenario | PlanProblem, method: Optional[str] = None, progress: Optional[ProgressCallback] = None,
         initial_xy_m: Optional[np.ndarray] = None, fixed_start_m: Optional[np.ndarray] = None,
         should_stop: Optional[Callable[[], bool]] = None) -> PlanResult:
    """Plan a trajectory and schedule for the scenario (the core entry point).

    ``scenario``: a ``Scenario``, or a ``PlanProblem`` already built for one (then ``fixed_start_m``, if
    given, replaces its pin).
    ``method``: a registered method's name (default: the scenario's ``method``).
    ``initial_xy_m``: a warm start (N, 2); when it passes the exact check the method runs from it
    *and* from its cold starts, and the better plan wins (``PlanResult.start`` says which).
    ``fixed_start_m``: the first pose of every trajectory (a continuous plan switch: the position
    the UAV is commanded to at the switch); it must lie in Omega.
    ``should_stop``: polled with the clock; once it returns True the plan ends with status
    ``cancelled`` and no trajectory.
    """
    problem = scenario if isinstance(scenario, PlanProblem) else None
    name = method or (problem.scenario if problem is not None else scenario).method
    planner = method_for(name)  # an unknown name is a ValueError naming the known ones
    t0 = time.perf_counter()  # the plan's clock (``planner.clock``) includes building the problem, not the method's import
    if problem is None:
        problem = PlanProblem.from_scenario(scenario, fixed_start_m)  # a bad pin is a ValueError
    elif fixed_start_m is not None:
        problem = problem.with_fixed_start(fixed_start_m)
    ctx = PlanContext(problem, progress, should_stop=should_stop, t0=t0)
    ended = _omega_ends_the_plan(ctx) or _speed_ends_the_plan(ctx)
    if ended is not None:
        return _result(ctx, name, ended.status, ended.message, ended.code)
    warm = _warm_start_shape(ctx, initial_xy_m)
    try:
        outcome = planner.run(ctx, warm)
    except PlanStopped:
        return _result(ctx, name, PlanStatus.CANCELLED, CANCELLED_TEXT, ReasonCode.CANCELLED)
    except PlanEnded as end:
        return _result(ctx, name, end.status, end.message, end.code)
    if ctx.stopped:
        return _result(ctx, name, PlanStatus.CANCELLED, CANCELLED_TEXT, ReasonCode.CANCELLED)
    return _final(ctx, name, outcome)


def _omega_ends_the_plan(ctx: PlanContext) -> Optional[PlanEnded]:
    """Detection (Lemma 1) decides before any method runs: Omega empty, a point, or without the fixed start."""
    _, r0 = ctx.omega.chebyshev()
    eps = ctx.model.tracking_tolerance_m
    d0 = ctx.model.guaranteed_detection_radius_m
    shrunk = (f" (the detection radius {ctx.model.detection_radius_m:.4g} m less tracking_tolerance_m = {eps:.4g} m: "
              f"every position within the tracking tolerance must detect)") if eps > 0.0 else ""
    if d0 <= 0.0:
        return PlanEnded(PlanStatus.INFEASIBLE, ReasonCode.EMPTY_DEPLOYMENT_REGION, (
            f"empty deployment region: tracking_tolerance_m = {eps:.4g} m is not below the detection radius "
            f"{ctx.model.detection_radius_m:.4g} m, so no position detects from every point of its tolerance disc"))
    if r0 < 0.0:
        return PlanEnded(PlanStatus.INFEASIBLE, ReasonCode.EMPTY_DEPLOYMENT_REGION, (
            f"empty deployment region: no UAV position is within the detection radius {d0:.4g} m{shrunk} "
            f"of every point of the sensing regions (detection constraint, Lemma 1)"))
    if r0 <= 1e-6 * d0:
        return PlanEnded(PlanStatus.INFEASIBLE, ReasonCode.SINGLE_POINT_DEPLOYMENT_REGION, (
            f"deployment region is a single point (detection radius {d0:.4g} m just reaches "
            f"every point of the sensing regions): echoes from one position cannot localize, so the CRB limit cannot be met"))
    pin = ctx.fixed_start_m
    if pin is not None and not ctx.omega.contains(pin)[0]:
        return PlanEnded(PlanStatus.INFEASIBLE, ReasonCode.FIXED_START_OUTSIDE, (
            f"fixed start ({pin[0]:.3f}, {pin[1]:.3f}) m is outside the deployment region "
            f"(by {ctx.omega.max_violation_m(pin)[0]:.3g} m): no trajectory through it meets the detection constraint"))
    return None


def speed_crb_lower_bound_m2(model: Model, region: Region) -> tuple[float, float]:
    """A lower bound of the whole-region max CRB of every window of every loop the speed limit allows; and the radius
    it uses. A proof (exact arithmetic up to rounding), not a search.

    A window's L positions lie on a path of L-1 steps of at most delta*V, so within r = (L-1) delta V / 2 of its
    midpoint c; the whole loop (length at most N delta V, so of diameter at most N delta V / 2) lies in a disc of
    radius N delta V / (2 sqrt 3) (Jung's theorem); r is the smaller of the two. Some point s of D lies at least
    rho = (the larger extent of D along x or y) / 2 from c, hence at a slant distance d_n >= d_min =
    sqrt(max(rho - r, 0)^2 + H^2) from every position of the window. With the slot weight w = eta/d^6 + 8/d^4
    (``model/crb.py``, decreasing in d) and v the unit vector orthogonal to c - s, v^T J v = sum w_n (v.(q_n - s))^2
    <= L r^2 (eta/d_min^6 + 8/d_min^4), and tr J <= sum w_n d_n^2 <= L (eta/d_min^4 + 8/d_min^2). So the CRB
    tr J^-1 >= 1/lambda_min + 1/lambda_max at s is at least the value returned.
    """
    pts = [np.asarray(p.vertices_m, float) for p in region.parts if isinstance(p, Polygon)]
    pts += [np.asarray(c.center_m, float) + c.radius_m * np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
            for c in region.parts if isinstance(c, Circle)]
    extent = np.vstack(pts)
    rho = 0.5 * float(np.max(extent.max(axis=0) - extent.min(axis=0)))
    h, window = model.altitude_m, model.localization_slots
    r = model.max_step_m * min(0.5 * (window - 1), model.num_slots / (2.0 * np.sqrt(3.0)))
    with np.errstate(over="ignore", divide="ignore", under="ignore"):  # numpy floats: an extreme scenario gives inf, not an error
        d2 = np.float64(max(rho - r, 0.0)) ** 2 + np.float64(h) ** 2
        a = slot_weights_by_powers(model, d2)[0]  # w(d_min) (the model's weight, in this bound's operation order)
        b = model.eta_m2 / d2**2 + 8.0 / d2  # w(d_min) d_min^2
        bound = 1.0 / (window * np.float64(r) ** 2 * a) + 1.0 / (window * b)
    return float(bound), float(r)


def _speed_ends_the_plan(ctx: PlanContext) -> Optional[PlanEnded]:
    """The speed limit decides before any method runs when no window can spread enough to localize (a proof, not a
    search: ``speed_crb_lower_bound_m2`` exceeds crb_max_m2 with a margin far above its rounding)."""
    m = ctx.model
    bound, r = speed_crb_lower_bound_m2(m, ctx.region)
    if not bound > m.crb_max_m2 * (1.0 + SPEED_BOUND_MARGIN):
        return None
    return PlanEnded(PlanStatus.INFEASIBLE, ReasonCode.LOOP_CANNOT_SPREAD, (
        f"CRB limit cannot be met at the speed limit: max_speed_mps = {m.max_speed_mps:.4g} m/s lets the loop move "
        f"delta*V = {m.max_step_m:.4g} m per slot (delta*V*N = {m.max_step_m * m.num_slots:.4g} m per period), so the "
        f"{m.localization_slots} positions of every localization window lie within {r:.4g} m of one point, and every "
        f"window's CRB is at least {bound:.4g} m^2 > crb_max_m2 = {m.crb_max_m2:g} m^2 at some point of the sensing regions"))


def _warm_start_shape(ctx: PlanContext, xy_m: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """The caller's warm start if it has N finite poses (else None, and a record says why)."""
    if xy_m is None:
        return None
    xy = np.asarray(xy_m, float)
    if xy.shape != (ctx.model.num_slots, 2) or not np.all(np.isfinite(xy)):
        ctx.record(iteration=0, phase=Phase.FEASIBILITY, iterate=None, max_crb_m2=float("nan"), solver_status="warm start",
                   accepted=False,
                   note=f"warm start refused: shape {xy.shape} or non-finite values (need ({ctx.model.num_slots}, 2))")
        return None
    return xy


def _result(ctx: PlanContext, method: str, status: PlanStatus, reason: str = "",
            reason_code: ReasonCode = ReasonCode.NONE) -> PlanResult:
    eps = ctx.model.tracking_tolerance_m
    if eps > 0.0 and status in (PlanStatus.INFEASIBLE, PlanStatus.FAILED) and "tracking_tolerance_m" not in reason:
        reason += (f" (planned for tracking_tolerance_m = {eps:g} m: the CRB must be proven for every echo position within "
                   f"it of its pose; a smaller tolerance, a looser crb_max_m2 or a higher altitude may be feasible)")
    return PlanResult(status=PlanStatus(status), method=method, scenario=ctx.scenario, omega=ctx.omega, reason=reason,
                      reason_code=reason_code, reference_targets_m=ctx.reference_m.copy(), iterations=list(ctx.records),
                      elapsed_s=ctx.elapsed_s)


def _final(ctx: PlanContext, method: str, outcome: Outcome) -> PlanResult:
    """Re-check the chosen trajectory, then package it with its certificate.

    The final check is the same decision as the iterations' (decide mode) and also closes the
    certificate's gap to ``CERTIFICATE_TOLERANCE`` (PLAN.json ``certificate``, ``max_crb_m2``). The
    iterations run the same decision, so this only fails if it is not reproducible; then the other
    accepted iterates are tried, latest first (``FINAL_FALLBACKS`` of them; a cancel stops the search).
    A trajectory that fails is never returned.

    The final check runs against the plan clock (``PlanClock.final_end``, time the clock kept for it from the
    measured cost of the checks). Should the deadline still cut it before a slot is violated, the candidate keeps
    the certificate it was accepted with: the same exact check in decide mode (every slot proven at most
    crb_max_m2), without the closed gap (its ``tolerance`` is null); a record says so. Never an unproven one.
    """
    best = ctx.best
    candidates = [best] + [it for it in reversed(ctx.accepted) if it is not best][:FINAL_FALLBACKS]
    kept_certificate = False
    for i, it in enumerate(candidates):  # decide and close the gap in one certificate (PLAN.json ``certificate``)
        if i > 0 and ctx.remaining_s() <= 0.0 and ctx.stopped:  # a cancel between fallbacks: nothing returned
            return _result(ctx, method, PlanStatus.CANCELLED, CANCELLED_TEXT, ReasonCode.CANCELLED)
        if _gap_closed(it.check):  # its own check was this one (``PlanContext.check(close_gap=True)``)
            chk = it.check
        else:
            chk = exact_check(ctx.model, ctx.audit, it.xy_m, fixed_start_m=ctx.fixed_start_m,
                              tolerance=CERTIFICATE_TOLERANCE, deadline_s=ctx.clock.final_end,
                              workers=ctx.scenario.plan_workers)
        if chk.ok:
            break
        if chk.cut_by_the_deadline and it.check.ok:  # the iterate's own proof (decide mode, exact formulas)
            chk, kept_certificate = it.check, True
            break
    else:
        return _result(ctx, method, PlanStatus.FAILED, "no iterate passes the final exact check: " + "; ".join(chk.failures()),
                       ReasonCode.FINAL_CHECK)
    if kept_certificate:
        ctx.record(iteration=ctx.records[-1].iteration if ctx.records else 0, phase=Phase.FINAL, iterate=it,
                   max_crb_m2=chk.worst.max_crb_m2, accepted=True,
                   note="the deadline cut the final check's gap: the plan keeps the certificate it was accepted with "
                        "(decide mode, every start slot proven)")
    refused_best = "final check refused the best iterate; returned another accepted one"
    if it is not best:
        ctx.best = it
        ctx.record(iteration=ctx.records[-1].iteration, phase=Phase.FINAL, iterate=it, max_crb_m2=chk.worst.max_crb_m2,
                   accepted=True, note="the final check refused the best iterate; returned another accepted one")
    if it is best:
        res = _result(ctx, method, outcome.status, outcome.reason, ReasonCode.STOPPED_EARLY if outcome.reason else ReasonCode.NONE)
    else:
        res = _result(ctx, method, outcome.status, refused_best, ReasonCode.FINAL_CHECK)
    res.start = ctx.best_start
    res.attach_trajectory(it.xy_m, it.schedule, it.throughput_bits_per_hz, chk.certificate,
                          10.0 * np.log10(min_echo_snr(ctx.model, ctx.region, it.xy_m).min()))
    res.rejected_max_crb_m2 = outcome.rejected_max_crb_m2
    res.elapsed_s = ctx.elapsed_s
    return res


def _gap_closed(chk) -> bool:
    """An iterate's check that already is its final check: passed, with a tracking tolerance (where ``worst`` is the
    certificate's own points, whatever the deadline), and its certificate's gap closed to ``CERTIFICATE_TOLERANCE``
    (decide and gap mode in one call, on the same trajectory, fixed start and workers: the final check's call)."""
    cert = chk.certificate
    return bool(chk.ok and cert.tracking_tolerance_m > 0.0 and cert.tolerance is not None
                and cert.tolerance <= CERTIFICATE_TOLERANCE)
