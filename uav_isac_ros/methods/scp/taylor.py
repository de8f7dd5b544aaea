"""The two benchmark schemes of Section V ("Adj/Fix gradient descend").

Both replace the CRB constraint of (P1) by its first-order Taylor expansion at
the local point, ``Phi_r + grad Phi_r . (q - q_r) <= xi`` for every start slot and
every point of F (the approach of the seed's refs [Jing_1, Gu_1]), keep the
objective bound of Section IV-A, solve the convex problem, and move from the
local point toward its solution z*:

* ``taylor-adaptive``: the step ``alpha`` in {1, 1/2, ..., 1/16} with the best
  exact objective among the steps that pass the exact check;
* ``taylor-fixed``: a fixed step ``alpha = 0.25``.

The linearisation is not a bound, so z* may violate the CRB. As the seed
describes, an iteration whose step fails is where the scheme stops ("interrupted");
here "fails" means the exact whole-region check, which every returned trajectory
must pass. The largest whole-region CRB of a refused step is reported
(``PlanResult.rejected_max_crb_m2``): by how much the Taylor model overshot.
"""
from __future__ import annotations

import cvxpy as cp
import numpy as np

from uav_isac_ros.methods.scp import surrogates as sg
from uav_isac_ros.methods.scp.method import ScpFamilyMethod
from uav_isac_ros.methods.scp.rows import RowSelector
from uav_isac_ros.methods.scp.subproblem import Subproblem
from uav_isac_ros.planner.context import Iterate, Outcome, PlanContext
from uav_isac_ros.planner.records import Phase
from uav_isac_ros.planner.status import PlanStatus
from uav_isac_ros.model.crb import crb_gradient
from uav_isac_ros.model.schedule import to_simplex

ADAPTIVE_STEPS = (1.0, 0.5, 0.25, 0.125, 0.0625)
FIXED_STEP = 0.25


def taylor_step(ctx: PlanContext, sub: Subproblem, cur: Iterate) -> tuple[np.ndarray | None, np.ndarray | None, str, float]:
    """Solve the Taylor-linearised (P2) at ``cur``: returns (xy*, a*, status, solve seconds)."""
    sc, model = sub.sc, ctx.model
    n, k = cur.local_schedule.shape
    u = sc.unit_m
    x, y = cp.Variable(n), cp.Variable(n)
    a = cp.Variable((n, k), nonneg=True)
    tau = cp.Variable()
    ops = sg.CvxpyOps()
    coeffs = sg.objective_coeffs(sc, sub.users, cur.xy_m / u, cur.local_schedule, sub.settings.a_floor)
    f = sg.objective_terms(ops, sc, sub.users, x, y, a, coeffs)
    cons = sub._trajectory_constraints(x, y) + [cp.sum(a, axis=1) == 1, cp.sum(f, axis=0) >= tau] + ops.constraints
    if ctx.reference_m.shape[0]:
        phi, gx, gy = crb_gradient(model, cur.xy_m, ctx.reference_m)  # (N, S), (N, S, N)
        xi = model.crb_max_m2
        # (Phi_r + g.(q - q_r)) / xi <= 1, rows (m, s), in scaled units
        gxr, gyr = gx.reshape(-1, n) * u / xi, gy.reshape(-1, n) * u / xi
        const = phi.reshape(-1) / xi - gxr @ (cur.xy_m[:, 0] / u) - gyr @ (cur.xy_m[:, 1] / u)
        cons.append(gxr @ x + gyr @ y + const <= 1.0 - sub.settings.margin)
    prob = cp.Problem(cp.Maximize(tau), cons)
    status, solve_s = sub._solve(prob, max(ctx.remaining_s(), 0.05))
    if status not in ("optimal", "optimal_inaccurate") or x.value is None:
        return None, None, status, solve_s
    sched = to_simplex(a.value)
    return sub.trajectory_m(x.value, y.value), sched, status, solve_s


def taylor(ctx: PlanContext, sub: Subproblem, steps: tuple[float, ...], xy0: np.ndarray) -> Outcome:
    """Iterate a Taylor benchmark from a feasible start, trying the steps ``steps`` toward each solution."""
    k = ctx.scenario.num_users
    cur = ctx.accept(ctx.iterate(xy0, np.full((ctx.model.num_slots, k), 1.0 / k), False))
    ctx.record(iteration=0, phase=Phase.SCP, iterate=cur, max_crb_m2=cur.check.worst.max_crb_m2, solver_status="initial",
               accepted=True)
    rows = ctx.model.num_slots * ctx.reference_m.shape[0]
    out = Outcome(PlanStatus.ITERATION_LIMIT)
    for r in range(1, ctx.scenario.max_iterations + 1):
        if ctx.remaining_s() <= 0.0:
            return out.with_status(PlanStatus.TIME_LIMIT)
        xy_s, a_s, status, solve_s = taylor_step(ctx, sub, cur)
        if xy_s is None:
            ctx.record(iteration=r, phase=Phase.SCP, iterate=cur, max_crb_m2=cur.check.worst.max_crb_m2, solve_s=solve_s,
                       crb_rows=rows, solver_status=status, accepted=False, note=f"subproblem {status}")
            if ctx.remaining_s() <= 0.0:
                return out.with_status(PlanStatus.TIME_LIMIT)
            return out.with_status(PlanStatus.CONVERGED, f"stopped at iteration {r}: subproblem failed: {status}")
        best = None
        for alpha in steps:
            xy = cur.xy_m + alpha * (xy_s - cur.xy_m)
            a = cur.local_schedule + alpha * (a_s - cur.local_schedule)
            chk = ctx.check(xy)
            if not chk.ok:
                out.rejected_max_crb_m2 = max(out.rejected_max_crb_m2 or 0.0, chk.worst.max_crb_m2)
                continue
            trial = ctx.iterate(xy, a, False, chk)
            if best is None or trial.min_throughput > best.min_throughput:
                best = trial
        if best is None or best.min_throughput <= cur.min_throughput:
            note = "interrupted: every step fails the exact check" if best is None else "no improvement of the exact objective"
            ctx.record(iteration=r, phase=Phase.SCP, iterate=cur, max_crb_m2=cur.check.worst.max_crb_m2, solve_s=solve_s,
                       crb_rows=rows, solver_status=status, accepted=False, note=note)
            return out.with_status(PlanStatus.CONVERGED, f"stopped at iteration {r}: {note}" if best is None else "")
        gain = (best.min_throughput - cur.min_throughput) / max(abs(cur.min_throughput), 1e-12)
        cur = ctx.accept(best)
        ctx.record(iteration=r, phase=Phase.SCP, iterate=cur, max_crb_m2=cur.check.worst.max_crb_m2, solve_s=solve_s,
                   crb_rows=rows, solver_status=status, accepted=True)
        if gain < ctx.scenario.tolerance:
            return out.with_status(PlanStatus.CONVERGED)
    return out


class TaylorMethod(ScpFamilyMethod):
    """A Taylor benchmark: the seed's randomized F, every window (m, s in F) linearised; ``steps`` toward z*."""

    steps: tuple[float, ...] = ()

    def iterate_from(self, ctx: PlanContext, sub: Subproblem, selector: RowSelector, xy0: np.ndarray) -> Outcome:
        return taylor(ctx, sub, self.steps, xy0)


class TaylorAdaptive(TaylorMethod, name="taylor-adaptive"):
    """``taylor-adaptive``: the best of the steps 1, 1/2, ..., 1/16 that pass the exact check."""

    steps = ADAPTIVE_STEPS


class TaylorFixed(TaylorMethod, name="taylor-fixed"):
    """``taylor-fixed``: a fixed step of 0.25."""

    steps = (FIXED_STEP,)
