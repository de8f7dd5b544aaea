"""Algorithm 1, steps a to e: the feasibility phase (P3) by iterating (P4).

Starting from the initial loop, each iteration minimizes the largest convex
upper bound of the normalised CRB rows over F (``Subproblem.solve_p4``); once the
exact whole-region CRB holds, the trajectory is a feasible start for (P2). If the
exact worst CRB stops falling while it is still above the limit, or (P4) comes back unbounded (degenerate
bounds around a loop that cannot spread), (P1) is declared infeasible and the reason names the CRB limit.
"""
from __future__ import annotations

import numpy as np

from uav_isac_ros.methods.scp.rows import RowSelector
from uav_isac_ros.methods.scp.subproblem import Subproblem
from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.planner.errors import Infeasible, SolverFailure
from uav_isac_ros.planner.records import Phase

#: (P4) minimizes over speed and Omega, a compact set, so "unbounded" is never the true answer: its CRB rows (the
#: seed's bounds, normalised) degenerate at a loop whose windows barely spread. The phase cannot make progress from
#: there, which this module reports as it reports a stall: ``Infeasible`` with the CRB limit as the reason.
UNBOUNDED_STATUSES = ("unbounded", "unbounded_inaccurate")


def feasibility_phase(ctx: PlanContext, sub: Subproblem, xy0_m: np.ndarray, selector: RowSelector, max_iterations: int = 60,
                      stall_tolerance: float = 1e-3, patience: int = 3) -> np.ndarray:
    """Return a trajectory that passes the exact check, or raise ``Infeasible``/``SolverFailure``."""
    xi = ctx.model.crb_max_m2
    xy = np.asarray(xy0_m, float)
    chk = ctx.check(xy)
    ctx.record(iteration=0, phase=Phase.FEASIBILITY, iterate=None, max_crb_m2=chk.worst.max_crb_m2, solver_status="initial",
               accepted=True, note="initial loop")
    if chk.ok:
        return xy
    if not np.isfinite(chk.worst.max_crb_m2):  # a singular FIM: (P4) has nothing to linearize
        raise Infeasible(f"CRB limit cannot be met: crb_max_m2 = {xi:g} m^2, and the best initial loop inside the deployment "
                         f"region gives echoes that cannot localize (singular Fisher information)")
    if not (chk.motion_ok and chk.detection_ok):
        raise SolverFailure("initial trajectory fails the exact check: " + "; ".join(chk.failures()))
    stall = 0
    for it in range(1, max_iterations + 1):
        ctx.check_time()
        rows = selector.rows_for(xy, chk.worst)
        res = sub.solve_p4(xy, rows, ctx.remaining_s())
        if res.status in UNBOUNDED_STATUSES:  # (P4) is over a compact set: only degenerate surrogates make it unbounded
            raise Infeasible(f"CRB limit cannot be met: crb_max_m2 = {xi:g} m^2, but the feasibility phase (P3/P4) stalled at "
                             f"a whole-region max CRB of {chk.worst.max_crb_m2:.4g} m^2 after {it - 1} iterations: its "
                             f"subproblem (P4) came back {res.status}, its CRB bounds degenerate around a loop that cannot "
                             f"spread (max_speed_mps = {ctx.model.max_speed_mps:g} m/s, {ctx.model.max_step_m:.4g} m per slot)")
        if not res.ok:
            raise SolverFailure(f"feasibility subproblem (P4) failed: {res.status}")
        cand = ctx.check(res.xy_m)
        improved = cand.motion_ok and cand.detection_ok and cand.worst.max_crb_m2 < chk.worst.max_crb_m2
        ctx.record(iteration=it, phase=Phase.FEASIBILITY, iterate=None, max_crb_m2=cand.worst.max_crb_m2,
                   solve_s=res.solve_s, crb_rows=rows.size, solver_status=res.status, accepted=improved)
        selector.violations(cand.worst)
        if improved:
            gain = (chk.worst.max_crb_m2 - cand.worst.max_crb_m2) / chk.worst.max_crb_m2
            stall = 0 if gain > stall_tolerance else stall + 1
            xy, chk = res.xy_m, cand
            if chk.ok:
                return xy
        else:
            stall += 1
        if stall >= patience:
            break
    raise Infeasible(f"CRB limit cannot be met: crb_max_m2 = {xi:g} m^2, but the feasibility phase (P3/P4, a local method "
                     f"started from the best circle or star polygon) stalled at a whole-region max CRB of "
                     f"{chk.worst.max_crb_m2:.4g} m^2 after {it} iterations")
