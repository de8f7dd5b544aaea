"""The SCP family's plug-ins: Algorithm 1 of the seed (``paper``) and the project's faster SCP (``scp``).

Every SCP-family method (these two and the Taylor benchmarks of ``taylor.py``) runs, inside the
pipeline (``planner.pipeline``): F (the seed's randomized set, unless the method certifies F
from the exact check's witnesses) -> the warm start, checked, and the method's iterations from it
-> the initial loop (step a: a circle, or a star polygon when no circle meets the CRB) ->
feasibility phase (steps b to e) -> the method's iterations; the better of the warm and the cold
run wins. The convex subproblem (CVXPY, ``subproblem.py``) is built here, for these methods only.

Methods (CONTRACT section 2; ``default`` of the contract is the NLP, this SCP is ``scp``):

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
* ``taylor-adaptive``, ``taylor-fixed``: the Section V benchmarks (``taylor.py``).
"""
from __future__ import annotations

import time

from abc import abstractmethod
from dataclasses import dataclass
from typing import ClassVar, Optional

import numpy as np

from uav_isac_ros.methods.scp.feasibility import feasibility_phase
from uav_isac_ros.methods.scp.initialization import initial_trajectory
from uav_isac_ros.methods.scp.reference_targets import paper_reference_targets
from uav_isac_ros.methods.scp.rows import RowSelector
from uav_isac_ros.methods.scp.subproblem import Subproblem, SubproblemSettings
from uav_isac_ros.model.schedule import to_simplex
from uav_isac_ros.planner.context import Iterate, Outcome, PlanContext
from uav_isac_ros.planner.errors import Infeasible, PlanEnded, PlanStopped, PlanTimeout, SolverFailure
from uav_isac_ros.planner.records import Phase
from uav_isac_ros.planner.registry import PlanningMethod
from uav_isac_ros.planner.status import PlanStatus, ReasonCode


@dataclass(frozen=True)
class MethodConfig:
    name: str
    certified_reference: bool  # F from the whole-region search (else the seed's randomized procedure)
    lazy_rows: bool
    optimal_schedule: bool  # value every accepted trajectory at its exact LP shares; return the best
    extrapolation: tuple[float, ...] = ()  # longer steps tried after an accepted step
    backtrack: tuple[float, ...] = ()  # shorter steps tried before re-solving a candidate that violates the CRB


SCP = MethodConfig("scp", certified_reference=True, lazy_rows=True, optimal_schedule=True,
                   extrapolation=(1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0), backtrack=(0.5, 0.25, 0.1))
PAPER = MethodConfig("paper", certified_reference=False, lazy_rows=False, optimal_schedule=False)
MAX_ROW_ROUNDS = 8  # re-solves of one iteration with the windows the exact check saw violated


def build_subproblem(ctx: PlanContext, settings: Optional[SubproblemSettings] = None) -> Subproblem:
    """The convex subproblems (P2), (P4) and the projection for this plan (CVXPY, compiled once)."""
    return Subproblem(ctx.model, ctx.users_m, ctx.omega, settings or SubproblemSettings(), fixed_start_m=ctx.fixed_start_m)


class ScpFamilyMethod(PlanningMethod):
    """The seed's Algorithm 1 frame: F, a warm run, the initial loop and feasibility phase, a cold run.

    A subclass says how F is made (``certified_reference``), which CRB windows enter a subproblem
    (``lazy_rows``) and how it iterates from a feasible start (``iterate_from``).
    """

    certified_reference: ClassVar[bool] = False
    lazy_rows: ClassVar[bool] = False

    @abstractmethod
    def iterate_from(self, ctx: PlanContext, sub: Subproblem, selector: RowSelector, xy0: np.ndarray) -> Outcome:
        """The method's iterations from a feasible start (steps e to h)."""

    def run(self, ctx: PlanContext, warm_xy_m: Optional[np.ndarray]) -> Outcome:
        sub = build_subproblem(ctx)
        selector = RowSelector(ctx, sub, lazy=self.lazy_rows)
        outcome = None
        try:
            if not self.certified_reference:
                ctx.add_reference(paper_reference_targets(ctx.model, ctx.region, ctx.omega, ctx.rng,
                                                          should_stop=lambda: ctx.remaining_s() <= 0.0))
            warm = _checked_warm_start(ctx, warm_xy_m)
            if warm is not None:
                ctx.start_label = "warm"
                outcome = self.iterate_from(ctx, sub, selector, warm)
                ctx.check_time()
            ctx.start_label = "cold"
            # the seed's loop by the deadline; with nothing proven yet, by the last resort's end (``PlanClock``)
            loop_end = ctx.clock.last_resort_end if ctx.best is None else ctx.clock.work_end
            cold = feasibility_phase(ctx, sub, initial_trajectory(
                ctx, should_stop=lambda: ctx.clock.cancelled() or time.perf_counter() > loop_end), selector)
            cold_outcome = self.iterate_from(ctx, sub, selector, cold)
            outcome = cold_outcome if outcome is None or ctx.best_start == "cold" else outcome
        except PlanStopped:
            raise
        except (Infeasible, SolverFailure) as exc:
            if outcome is None:
                status = PlanStatus.INFEASIBLE if isinstance(exc, Infeasible) else PlanStatus.FAILED
                raise PlanEnded(status, exc.code, str(exc)) from exc
        except PlanTimeout as exc:
            if outcome is None:
                raise PlanEnded(PlanStatus.FAILED, ReasonCode.TIME_LIMIT,
                                f"time limit of {ctx.scenario.time_limit_s:g} s reached before a feasible trajectory "
                                f"was found") from exc
            outcome = outcome.with_status(PlanStatus.TIME_LIMIT, outcome.reason)
        return outcome


class ProposedMethod(ScpFamilyMethod):
    """Steps e to h of Algorithm 1 with the options of ``config``."""

    config: ClassVar[MethodConfig]

    def iterate_from(self, ctx: PlanContext, sub: Subproblem, selector: RowSelector, xy0: np.ndarray) -> Outcome:
        return _proposed(ctx, sub, self.config, selector, xy0)


class ScpMethod(ProposedMethod, name="scp"):
    """``scp``: lazy CRB windows, certified F, backtracking, extrapolation, exact LP shares."""

    config = SCP
    certified_reference = True
    lazy_rows = True


class PaperMethod(ProposedMethod, name="paper"):
    """``paper``: the seed's Algorithm 1 as published: (P2) over every start slot and point of F."""

    config = PAPER


def _checked_warm_start(ctx: PlanContext, xy: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """The warm start if it passes the exact check (recorded either way)."""
    if xy is None:
        return None
    chk = ctx.check(xy)
    ctx.record(iteration=0, phase=Phase.FEASIBILITY, iterate=None, max_crb_m2=chk.worst.max_crb_m2,
               solver_status="warm start", accepted=chk.ok,
               note="warm start accepted" if chk.ok else "warm start refused: " + "; ".join(chk.failures()))
    return xy if chk.ok else None


def _proposed(ctx: PlanContext, sub: Subproblem, cfg: MethodConfig, selector: RowSelector, xy0: np.ndarray) -> Outcome:
    """Steps e to h of Algorithm 1 with the method's options (``MethodConfig``)."""
    k = ctx.scenario.num_users
    a0 = np.full((ctx.model.num_slots, k), 1.0 / k)
    cur = ctx.accept(ctx.iterate(xy0, a0, optimal_schedule=cfg.optimal_schedule))
    ctx.record(iteration=0, phase=Phase.SCP, iterate=cur, max_crb_m2=cur.check.worst.max_crb_m2, solver_status="initial",
               accepted=True)
    tol = ctx.scenario.tolerance
    out = Outcome(PlanStatus.ITERATION_LIMIT)
    carry: set[tuple[int, int]] = set()
    for r in range(1, ctx.scenario.max_iterations + 1):
        if ctx.remaining_s() <= 0.0:
            return out.with_status(PlanStatus.TIME_LIMIT)
        forced: set[tuple[int, int]] = set(carry)
        carry = set()
        rows = selector.rows_for(cur.xy_m, cur.check.worst, forced)
        cand, res, solve_s, note, failure = None, None, 0.0, "", ""
        for _ in range(MAX_ROW_ROUNDS):
            if ctx.remaining_s() <= 0.0:
                note = "time limit during the iteration"
                break
            res = sub.solve_p2(cur.xy_m, cur.local_schedule, rows, max(ctx.remaining_s(), 0.05))
            solve_s += res.solve_s
            if not res.ok:
                note = failure = f"subproblem (P2) failed: {res.status}"
                break
            chk = ctx.check(res.xy_m)
            if chk.ok:
                cand = ctx.iterate(res.xy_m, res.schedule, False, chk)
                break
            if not (chk.motion_ok and chk.detection_ok):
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
            cand = _extrapolate(ctx, sub, cfg, selector, cur, cand)
        if cand is not None and cfg.optimal_schedule:  # LP shares for the user; the SCP keeps P2's
            cand = ctx.with_lp_shares(cand)
        if cand is None or cand.local_objective < cur.local_objective:
            ctx.record(iteration=r, phase=Phase.SCP, iterate=cand or cur, max_crb_m2=(cand or cur).check.worst.max_crb_m2,
                       solve_s=solve_s, crb_rows=rows.size, solver_status=res.status if res is not None else "",
                       accepted=False, note=note or "no improvement of the exact objective")
            if ctx.remaining_s() <= 0.0:
                return out.with_status(PlanStatus.TIME_LIMIT)
            return out.with_status(PlanStatus.CONVERGED, f"stopped at iteration {r}: {failure}" if failure else "")
        # stop when neither the SCP's objective nor the returned one (LP shares) gains ``tol``
        gain = (cand.local_objective - cur.local_objective) / max(abs(cur.local_objective), 1e-12)
        best_before = ctx.best.min_throughput
        cur = ctx.accept(cand)
        gain = max(gain, (ctx.best.min_throughput - best_before) / max(abs(best_before), 1e-12))
        ctx.record(iteration=r, phase=Phase.SCP, iterate=cur, max_crb_m2=cur.check.worst.max_crb_m2, solve_s=solve_s,
                   crb_rows=rows.size, solver_status=res.status, accepted=True, note=note)
        if gain < tol:
            return out.with_status(PlanStatus.CONVERGED)
    return out


def _extrapolate(ctx: PlanContext, sub: Subproblem, cfg: MethodConfig, selector: RowSelector, cur: Iterate,
                 cand: Iterate) -> Iterate:
    """Longer steps along z* - z_r, projected onto speed and Omega; the longest that raises the
    exact objective and passes the exact check wins (checks, the costly part, bisect the steps)."""
    trials = []  # (objective, xy, shares) while the objective keeps rising
    best_u = cand.local_objective
    for beta in cfg.extrapolation:
        xy = sub.project(cur.xy_m + beta * (cand.xy_m - cur.xy_m))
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
