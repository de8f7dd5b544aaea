"""The planner entry ``plan()``: Algorithm 1 of the seed, the project's faster SCP, and the NLP.

``plan(scenario)`` dispatches on the method. ``default`` is the NLP (``nlp/method.py``); the SCP
methods run Omega (Lemma 1) -> initial loop (step a: a circle, or a star polygon when no circle
meets the CRB) -> feasibility phase (steps b to e) -> the method's iterations. Every method
returns a ``PlanResult`` whose trajectory passed the exact check again in ``_final``.

Methods (CONTRACT section 2; ``default`` of the contract is now the NLP, this SCP is ``scp``):

* ``paper``: (P2) over every start slot of every point of F at every iteration,
  F from the seed's randomized procedure, shares a from (P2), a0 = 1/K.
* ``scp`` (``default`` before the NLP): the same surrogates and guarantees, but (i) lazy CRB windows: only
  near-binding windows enter (P2), and a candidate that fails the whole-region
  check is re-solved with the failing windows; (ii) F certified by the
  whole-region search; (iii) a candidate that fails the check is first cut back
  to ``z_r + alpha*(z* - z_r)``, alpha in (0.5, 0.25, 0.1): the concave objective bound
  is tight at r, so any such point improves the exact objective, and the failing
  windows enter the next iteration; only if no cut passes is (P2) re-solved;
  (iv) after each step, extrapolated steps
  ``z_r + beta*(z* - z_r)`` (trajectory projected onto speed and Omega, shares
  clipped to the simplex) are tried and kept only if they pass the exact check
  and raise the exact objective; (v) every accepted trajectory is also valued at
  the exact LP optimum of its shares (``schedule.py``), and the plan returns the
  accepted trajectory with the highest such value; the next surrogate is still
  built around (P2)'s shares (measured: building it around the LP shares, which
  are mostly 0 or 1, converges to a lower value).

The iterations judge a point by the exact objective at the SCP's own shares (the
surrogates are tight there), so that sequence never decreases; the returned value
(``IterationRecord.best_min_throughput_bits_per_hz``) never decreases by construction.
* ``taylor-adaptive``, ``taylor-fixed``: the Section V benchmarks (``baselines.py``).
* ``default``: (OP) as one NLP with exact derivatives (``nlp/``), see ``nlp/method.py``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from .context import Iterate, Outcome, PlanContext, PlanStopped, PlanTimeout, ProgressCallback
from .feasibility import Infeasible, SolverFailure, feasibility_phase
from .initialization import initial_trajectory
from .reference_targets import paper_reference_targets
from .result import PlanResult
from .rows import RowSelector
from .scenario import METHODS, Scenario
from .schedule import to_simplex
from .verify import PUBLISHED_TOLERANCE, exact_check, min_echo_snr


@dataclass(frozen=True)
class MethodConfig:
    name: str
    certified_reference: bool  # F from the whole-region search (else the seed's randomized procedure)
    lazy_rows: bool
    optimal_schedule: bool  # value every accepted trajectory at its exact LP shares; return the best
    extrapolation: tuple[float, ...] = ()  # longer steps tried after an accepted step
    backtrack: tuple[float, ...] = ()  # shorter steps tried before re-solving a candidate that violates the CRB


PROPOSED = {
    "scp": MethodConfig("scp", certified_reference=True, lazy_rows=True, optimal_schedule=True,
                            extrapolation=(1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0), backtrack=(0.5, 0.25, 0.1)),
    "paper": MethodConfig("paper", certified_reference=False, lazy_rows=False, optimal_schedule=False),
}
MAX_ROW_ROUNDS = 8  # re-solves of one iteration with the windows the exact check saw violated
CERTIFICATE_TOLERANCE = PUBLISHED_TOLERANCE  # gap of the returned plan's certificate (CONTRACT section 4)
FINAL_FALLBACKS = 3  # accepted iterates tried, latest first, if the final check refuses the best one


def plan(scenario: Scenario, method: Optional[str] = None, progress: Optional[ProgressCallback] = None,
         initial_xy_m: Optional[np.ndarray] = None, fixed_start_m: Optional[np.ndarray] = None,
         should_stop: Optional[Callable[[], bool]] = None) -> PlanResult:
    """Plan a trajectory and schedule for the scenario (the core entry point).

    ``initial_xy_m``: a warm start (N, 2); when it passes the exact check the method runs from it
    *and* from the cold start, and the better plan wins (``PlanResult.start`` says which).
    ``fixed_start_m``: the first pose of every trajectory (a continuous plan switch: the position
    the UAV is commanded to at the switch); it must lie in Omega.
    ``should_stop``: polled with the clock; once it returns True the plan ends with status
    ``cancelled`` and no trajectory.
    """
    method = method or scenario.method
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r} (choose one of {', '.join(METHODS)})")
    if fixed_start_m is not None:
        fixed_start_m = np.asarray(fixed_start_m, float)
        if fixed_start_m.shape != (2,) or not np.all(np.isfinite(fixed_start_m)):
            raise ValueError(f"fixed_start_m must be two finite numbers [x, y] in metres, got {fixed_start_m!r}")
    ctx = PlanContext(scenario, progress, fixed_start_m=fixed_start_m, should_stop=should_stop)
    _, r0 = ctx.omega.chebyshev()
    if r0 < 0.0:
        return _result(ctx, method, "infeasible", reason=(
            f"empty deployment region: no UAV position is within the detection radius {ctx.model.detection_radius_m:.4g} m "
            f"of every point of the sensing regions (detection constraint, Lemma 1)"))
    if r0 <= 1e-6 * ctx.model.detection_radius_m:
        return _result(ctx, method, "infeasible", reason=(
            f"deployment region is a single point (detection radius {ctx.model.detection_radius_m:.4g} m just reaches "
            f"every point of the sensing regions): echoes from one position cannot localize, so the CRB limit cannot be met"))
    if fixed_start_m is not None and not ctx.omega.contains(fixed_start_m)[0]:
        return _result(ctx, method, "infeasible", reason=(
            f"fixed start ({fixed_start_m[0]:.3f}, {fixed_start_m[1]:.3f}) m is outside the deployment region "
            f"(by {ctx.omega.max_violation_m(fixed_start_m)[0]:.3g} m): no trajectory through it meets the detection constraint"))
    if method == "default":
        return _plan_default(ctx, initial_xy_m)
    lazy = PROPOSED[method].lazy_rows if method in PROPOSED else False
    selector = RowSelector(ctx, lazy=lazy)
    outcome = None
    try:
        certified = PROPOSED[method].certified_reference if method in PROPOSED else False
        if not certified:
            ctx.add_reference(paper_reference_targets(ctx.model, ctx.region, ctx.omega, ctx.rng,
                                                      should_stop=lambda: ctx.remaining_s() <= 0.0))
        warm = _warm_start(ctx, initial_xy_m)
        if warm is not None:
            ctx.start_label = "warm"
            outcome = _run_method(ctx, method, selector, warm)
            ctx.check_time()
        ctx.start_label = "cold"
        cold = feasibility_phase(ctx, initial_trajectory(ctx), selector)
        cold_outcome = _run_method(ctx, method, selector, cold)
        outcome = cold_outcome if outcome is None or ctx.best_start == "cold" else outcome
    except PlanStopped:
        return _result(ctx, method, "cancelled", reason="cancelled: the caller asked the plan to stop")
    except Infeasible as exc:
        if outcome is None:
            return _result(ctx, method, "infeasible", reason=str(exc))
    except SolverFailure as exc:
        if outcome is None:
            return _result(ctx, method, "failed", reason=str(exc))
    except PlanTimeout:
        if outcome is None:
            return _result(ctx, method, "failed", reason=f"time limit of {scenario.time_limit_s:g} s reached before a feasible trajectory was found")
        outcome = outcome.with_status("time_limit", outcome.reason)
    if ctx.stopped:
        return _result(ctx, method, "cancelled", reason="cancelled: the caller asked the plan to stop")
    return _final(ctx, method, outcome)


def _plan_default(ctx: PlanContext, initial_xy_m: Optional[np.ndarray]) -> PlanResult:
    """``default``: the NLP method (``nlp/``); the warm start is one of its starts."""
    from .nlp import plan_nlp  # CasADi loads only for this method

    warm = None
    if initial_xy_m is not None:
        warm = np.asarray(initial_xy_m, float)
        if warm.shape != (ctx.model.num_slots, 2) or not np.all(np.isfinite(warm)):
            ctx.record(0, "feasibility", None, float("nan"), 0.0, 0, "warm start", False,
                       f"warm start refused: shape {warm.shape} or non-finite values (need ({ctx.model.num_slots}, 2))")
            warm = None
        elif ctx.fixed_start_m is not None and np.linalg.norm(warm[0] - ctx.fixed_start_m) > 1e-6:
            ctx.record(0, "feasibility", None, float("nan"), 0.0, 0, "warm start", False,
                       "warm start refused: its first pose is not the fixed start")
            warm = None
    try:
        outcome = plan_nlp(ctx, warm)
    except PlanStopped:
        return _result(ctx, "default", "cancelled", reason="cancelled: the caller asked the plan to stop")
    except (Infeasible, SolverFailure, PlanTimeout) as exc:
        if ctx.best is None:
            status = "infeasible" if isinstance(exc, Infeasible) else "failed"
            reason = str(exc) if not isinstance(exc, PlanTimeout) else (
                f"time limit of {ctx.scenario.time_limit_s:g} s reached before a feasible trajectory was found")
            return _result(ctx, "default", status, reason=reason)
        outcome = Outcome("time_limit" if isinstance(exc, PlanTimeout) else "converged", reason=str(exc))
    if ctx.stopped:
        return _result(ctx, "default", "cancelled", reason="cancelled: the caller asked the plan to stop")
    if ctx.best is None:
        if outcome.status == "time_limit":
            return _result(ctx, "default", "failed", reason=(
                f"time limit of {ctx.scenario.time_limit_s:g} s reached before a feasible trajectory was found"))
        return _result(ctx, "default", "failed", reason="no start gave a trajectory that passes the exact check")
    return _final(ctx, "default", outcome)


def _run_method(ctx: PlanContext, method: str, selector: RowSelector, xy0: np.ndarray) -> Outcome:
    """The method's iterations from a feasible start."""
    if method in PROPOSED:
        return _proposed(ctx, PROPOSED[method], selector, xy0)
    from .baselines import taylor

    return taylor(ctx, method, xy0)


def _warm_start(ctx: PlanContext, xy_m: Optional[np.ndarray]) -> Optional[np.ndarray]:
    if xy_m is None:
        return None
    xy = np.asarray(xy_m, float)
    if xy.shape != (ctx.model.num_slots, 2) or not np.all(np.isfinite(xy)):
        ctx.record(0, "feasibility", None, float("nan"), 0.0, 0, "warm start", False,
                   f"warm start refused: shape {xy.shape} or non-finite values (need ({ctx.model.num_slots}, 2))")
        return None
    chk = ctx.check(xy)
    ctx.record(0, "feasibility", None, chk.worst.max_crb_m2, 0.0, 0, "warm start", chk.ok,
               "warm start accepted" if chk.ok else "warm start refused: " + "; ".join(chk.failures()))
    return xy if chk.ok else None


def _proposed(ctx: PlanContext, cfg: MethodConfig, selector: RowSelector, xy0: np.ndarray) -> Outcome:
    """Steps e to h of Algorithm 1 with the method's options (``MethodConfig``)."""
    k = ctx.scenario.num_users
    a0 = np.full((ctx.model.num_slots, k), 1.0 / k)
    cur = ctx.accept(ctx.iterate(xy0, a0, optimal_schedule=cfg.optimal_schedule))
    ctx.record(0, "scp", cur, cur.check.worst.max_crb_m2, 0.0, 0, "initial", True)
    tol = ctx.scenario.tolerance
    out = Outcome("iteration_limit")
    carry: set[tuple[int, int]] = set()
    for r in range(1, ctx.scenario.max_iterations + 1):
        if ctx.remaining_s() <= 0.0:
            return out.with_status("time_limit")
        forced: set[tuple[int, int]] = set(carry)
        carry = set()
        rows = selector.rows_for(cur.xy_m, cur.check.worst, forced)
        cand, res, solve_s, note, failure = None, None, 0.0, "", ""
        for _ in range(MAX_ROW_ROUNDS):
            if ctx.remaining_s() <= 0.0:
                note = "time limit during the iteration"
                break
            res = ctx.sub.solve_p2(cur.xy_m, cur.local_schedule, rows, max(ctx.remaining_s(), 0.05))
            solve_s += res.solve_s
            if not res.ok:
                note = failure = f"subproblem (P2) failed: {res.status}"
                break
            chk = ctx.check(res.xy_m)
            if chk.ok:
                cand = ctx.iterate(res.xy_m, res.schedule, False, chk)
                break
            if not (chk.speed_ok and chk.detection_ok):
                note = failure = "candidate refused by the exact check: " + "; ".join(chk.failures())
                break
            out.rejected_max_crb_m2 = max(out.rejected_max_crb_m2 or 0.0, chk.worst.max_crb_m2)
            new = selector.violations(chk.worst) - forced
            forced |= new
            for alpha in cfg.backtrack:
                xy_b = cur.xy_m + alpha * (res.xy_m - cur.xy_m)
                a_b = cur.local_schedule + alpha * (res.schedule - cur.local_schedule)
                chk_b = ctx.check(xy_b)
                if chk_b.ok:
                    cand = ctx.iterate(xy_b, a_b, False, chk_b)
                    note = f"backtracked to {alpha:g}"
                    carry = forced
                    break
            if cand is not None:
                break
            if not new:
                note = "candidate violates the CRB in windows already constrained; a re-solve would repeat it"
                break
            rows = selector.rows_for(cur.xy_m, cur.check.worst, forced)
            note = f"re-solved with {rows.size} windows"
        else:
            note = "candidate still violates the CRB after re-solving"
            cand = None
        if cand is not None and cfg.extrapolation:
            cand = _extrapolate(ctx, cfg, selector, cur, cand)
        if cand is not None and cfg.optimal_schedule:  # LP shares for the user; the SCP keeps P2's
            cand = ctx.with_lp_shares(cand)
        if cand is None or cand.local_objective < cur.local_objective:
            ctx.record(r, "scp", cand or cur, (cand or cur).check.worst.max_crb_m2, solve_s, rows.size,
                       res.status if res is not None else "", False, note or "no improvement of the exact objective")
            if ctx.remaining_s() <= 0.0:
                return out.with_status("time_limit")
            return out.with_status("converged", f"stopped at iteration {r}: {failure}" if failure else "")
        # stop when neither the SCP's objective nor the returned one (LP shares) gains ``tol``
        gain = (cand.local_objective - cur.local_objective) / max(abs(cur.local_objective), 1e-12)
        best_before = ctx.best.min_throughput
        cur = ctx.accept(cand)
        gain = max(gain, (ctx.best.min_throughput - best_before) / max(abs(best_before), 1e-12))
        ctx.record(r, "scp", cur, cur.check.worst.max_crb_m2, solve_s, rows.size, res.status, True, note)
        if gain < tol:
            return out.with_status("converged")
    return out


def _extrapolate(ctx: PlanContext, cfg: MethodConfig, selector: RowSelector, cur: Iterate, cand: Iterate) -> Iterate:
    """Longer steps along z* - z_r, projected onto speed and Omega; the longest that raises the
    exact objective and passes the exact check wins (checks, the costly part, bisect the steps)."""
    trials = []  # (objective, xy, shares) while the objective keeps rising
    best_u = cand.local_objective
    for beta in cfg.extrapolation:
        xy = ctx.sub.project(cur.xy_m + beta * (cand.xy_m - cur.xy_m))
        if xy is None:
            break
        a = to_simplex(cur.local_schedule + beta * (cand.local_schedule - cur.local_schedule))
        u = float(ctx.model.throughput_bits_per_hz(xy, a, ctx.users_m).min())
        if u <= best_u:
            break
        trials.append((u, xy, a))
        best_u = u
    # the objective rises along the list; feasibility usually holds up to some step: check the
    # longest step first (one check when the CRB is slack), then bisect for the longest that passes
    best, lo, hi = cand, 0, len(trials) - 1
    probe = hi
    while lo <= hi and ctx.remaining_s() > 0.0:
        u, xy, a = trials[probe]
        chk = ctx.check(xy)
        if chk.ok:
            best, lo = ctx.iterate(xy, a, False, chk), probe + 1
        else:
            selector.violations(chk.worst)  # remember where it failed (F), but do not constrain the next step
            hi = probe - 1
        probe = (lo + hi) // 2
    return best


def _result(ctx: PlanContext, method: str, status: str, reason: str = "") -> PlanResult:
    return PlanResult(status=status, method=method, scenario=ctx.scenario, omega=ctx.omega, reason=reason,
                      reference_targets_m=ctx.reference_m.copy(), iterations=list(ctx.records), elapsed_s=ctx.elapsed_s)


def _final(ctx: PlanContext, method: str, outcome: Outcome) -> PlanResult:
    """Re-check the chosen trajectory, then package it with its certificate.

    The final check is the same decision as the iterations' (decide mode) and also closes the
    certificate's gap to ``CERTIFICATE_TOLERANCE`` (PLAN.json ``certificate``, ``max_crb_m2``). The
    iterations run the same decision, so this only fails if it is not reproducible; then the other
    accepted iterates are tried, latest first (``FINAL_FALLBACKS`` of them; a cancel stops the search).
    A trajectory that fails is never returned.
    """
    best = ctx.best
    candidates = [best] + [it for it in reversed(ctx.accepted) if it is not best][:FINAL_FALLBACKS]
    for i, it in enumerate(candidates):  # decide and close the gap in one certificate (PLAN.json ``certificate``)
        if i > 0 and ctx.remaining_s() <= 0.0 and ctx.stopped:  # a cancel between fallbacks: nothing returned
            return _result(ctx, method, "cancelled", reason="cancelled: the caller asked the plan to stop")
        chk = exact_check(ctx.model, ctx.audit, it.xy_m, fixed_start_m=ctx.fixed_start_m, tolerance=CERTIFICATE_TOLERANCE)
        if chk.ok:
            break
    else:
        return _result(ctx, method, "failed", reason="no iterate passes the final exact check: " + "; ".join(chk.failures()))
    if it is not best:
        ctx.best = it
        ctx.record(ctx.records[-1].iteration, "final", it, chk.worst.max_crb_m2, 0.0, 0, "", True,
                   "the final check refused the best iterate; returned another accepted one")
    reason = outcome.reason if it is best else "final check refused the best iterate; returned another accepted one"
    res = _result(ctx, method, outcome.status, reason=reason)
    res.start = ctx.best_start
    res.xy_m, res.schedule, res.throughput_bits_per_hz = it.xy_m, it.schedule, it.throughput_bits_per_hz
    res.certificate = chk.certificate
    res.per_slot_max_crb_m2 = chk.certificate.per_slot_lower_bound_m2
    res.per_slot_worst_point_m = chk.certificate.per_slot_witness_m
    res.min_echo_snr_db = float(10.0 * np.log10(min_echo_snr(ctx.model, ctx.region, it.xy_m).min()))
    res.rejected_max_crb_m2 = outcome.rejected_max_crb_m2
    return res
