"""The ``default`` method: the exact model (OP) as an NLP, solved by IPOPT from several starts.

For each start (``starts.py``: the warm start, a tour through the users, a star polygon; a circle
when N < 5) the
NLP first follows a continuation path at relaxed CRB limits (``continuation.py``; not for the
warm start, which is already where the plan is), then the semi-infinite exchange
(``exchange.py``) runs until its objective stops rising; every accepted iterate passed the
exact check and the best of all starts is returned. Then the best plan is relaxed and
tightened again (``relax.py``; ``RELAX``: one continuation stage at twice the limit from the best plan,
then the exchange; at eps = 0 then ``WIDER_RELAX``, three times the limit), as long as that raises the objective
(at most ``RELAX_ROUNDS`` times each):
the exchange stops at a local optimum whose binding windows the relaxed solve may trade for
others, and measured on the scale scenarios this gained 0.2 to 1 % in one or two seconds. With a tracking
tolerance each relaxed pass also plans at a smaller margin floor (``relaxed_floor``), and from
``DISC_SPLIT_MIN_EPS_M`` on the passes bisect the margin the certificate proves (issue 24: at 5 m on the paper's
scenario the first margin floor is 12.5 %, and the plans the bisection finds below it beat the naive baseline).
Once the best plan leaves the CRB slack, the remaining starts and the re-relaxation are
skipped: (OP) is then the communication problem alone, whose optimum the tour reaches.
Each start gets at most an equal share of the time left. If no
start yields an accepted iterate, the seed's feasibility phase (P3/P4) provides a feasible
start and the exchange runs from it.
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np

from uav_isac_ros.methods.nlp.budget import INITIAL_LOOP, INSURANCE_SHARE, insurance, promising_first, short_limit
from uav_isac_ros.methods.nlp.continuation import PathEnd
from uav_isac_ros.methods.nlp.exchange import run_exchange
from uav_isac_ros.methods.nlp.instance import TrajectoryNlp
from uav_isac_ros.methods.nlp.parallel import StartPool, apply_events, one_start, replay, start_deadline_s
from uav_isac_ros.methods.nlp.relax import crb_slack, relax_best
from uav_isac_ros.methods.nlp.starts import starts
from uav_isac_ros.methods.scp.initialization import initial_trajectory
from uav_isac_ros.planner.context import Outcome, PlanContext
from uav_isac_ros.planner.errors import Infeasible, PlanEnded, PlanStopped, PlanTimeout, SolverFailure
from uav_isac_ros.planner.records import Phase
from uav_isac_ros.planner.registry import PlanningMethod
from uav_isac_ros.planner.status import PlanStatus, ReasonCode

MARGIN = 2e-4  # the NLP plans against xi (1 - MARGIN); the exact check judges against xi
IPOPT_ITERATIONS = 500  # per solve; a continuation stage that needs more ends its path (measured: 100 slots, xi 2.5:
                        # 30.6 s -> 21.2 s for two starts at 1000 -> 400, within 0.7 % of the value)
FEASIBILITY_MIN_S = 1.0  # the last resort's feasibility phase (it loads CVXPY) only with this much time left


def plan_nlp(ctx: PlanContext, warm_xy_m: Optional[np.ndarray] = None) -> Outcome:
    """Run the exchange from every start within the time limit; ``ctx.best`` is the result."""
    nlp = TrajectoryNlp(ctx.model, ctx.users_m, ctx.omega, MARGIN, fixed_start_m=ctx.fixed_start_m, max_iterations=IPOPT_ITERATIONS)
    tol = ctx.scenario.tolerance
    todo = promising_first(ctx, starts(ctx.model, ctx.omega, ctx.users_m, warm_xy_m, ctx.fixed_start_m))  # issue 24
    paths: list[PathEnd] = []  # the continuation paths of the earlier starts
    best_converged = False  # whether the exchange that found the best plan so far converged
    if short_limit(ctx) and warm_xy_m is None:  # issue 24: a short limit looks for the seed's initial loop first (a
        # proven plan to return); a warm start (a re-plan's old loop) is accepted first when it passes the check
        ctx.start_label = "cold"
        insurance(ctx, ctx.elapsed_s + INSURANCE_SHARE * max(ctx.remaining_s(), 0.0))
        if ctx.best is not None:  # ... and its exchange runs first, from a proven loop: improvements as they come
            todo.insert(0, (INITIAL_LOOP, ctx.best.xy_m))
    relaxed = None
    pool = StartPool.open(ctx, nlp, todo, tol, ctx.scenario.plan_workers)  # the later starts on more processes, or None
    try:
        for i, (label, xy0) in enumerate(todo):
            if ctx.remaining_s() <= 0.0:
                break
            if label != "warm" and crb_slack(ctx, best_converged, nlp.margin_floor):
                ctx.record(iteration=0, phase=Phase.CONTINUATION, iterate=None, max_crb_m2=float("nan"), solver_status="skipped",
                           accepted=False,
                           note=f"{label}: skipped: the CRB does not bind at the best plan, which is then the communication optimum "
                           f"the tour reaches")
                break
            deadline = start_deadline_s(ctx, i, len(todo), pool)
            ctx.start_label = "warm" if label == "warm" else "cold"
            before = ctx.best
            run = pool.take(ctx, i) if pool is not None else None  # start i as a pool process ran it (parallel.py)
            end, converged = (replay(ctx, run, paths) if run is not None
                              else one_start(ctx, nlp, label, xy0, deadline, tol, paths))
            if end is not None:
                paths.append(end)
                if end.same_as is not None:  # from here it would retrace an earlier start's path and exchange
                    ctx.record(iteration=0, phase=Phase.CONTINUATION, iterate=None, max_crb_m2=float("nan"),
                               solver_status="skipped", accepted=False,
                               note=f"{label}: its continuation path joined the path from "
                                    f"{todo[end.same_as + sum(1 for name, _ in todo if name in ('warm', INITIAL_LOOP))][0]}")
            if converged is not None and ctx.best is not before:
                best_converged = converged
        relaxed = pool.take_relaxed(ctx, best_converged) if pool is not None else None  # parallel.py
        if relaxed is not None:  # a pool process relaxed this best plan: its run, as ``relax_best`` here makes it
            ctx.start_label = ctx.best_start
            apply_events(ctx, relaxed.events)
            if relaxed.error is not None:
                raise relaxed.error
    finally:
        if pool is not None:
            pool.close()  # every pool process ended
    if relaxed is None:
        relax_best(ctx, nlp, best_converged, tol)
    if ctx.best is None:  # no start gave a checked trajectory: the seed's initial loop (step a, by the deadline: the
        ctx.start_label = "cold"  # time kept for it), then its feasibility phase, then the exchange from there
        xy0 = initial_trajectory(ctx, should_stop=lambda: ctx.clock.cancelled() or time.perf_counter() > ctx.clock.last_resort_end)
        # issue 24: the best loop by the deadline's slack for the last resort (``PlanClock.last_resort_end``)
        chk = ctx.check(xy0)
        # the exchange accepts its start when the check passed (its rounds run only while time is left); issue 24:
        # the feasibility phase only with FEASIBILITY_MIN_S left
        if chk.ok or ctx.remaining_s() > FEASIBILITY_MIN_S:
            xy0 = xy0 if chk.ok else _feasibility_phase(ctx, xy0)
            run_exchange(ctx, nlp, xy0, "feasibility phase", deadline_s=ctx.scenario.time_limit_s, tolerance=tol,
                         check0=chk if chk.ok else None)
    if ctx.remaining_s() <= 0.0:
        return Outcome(PlanStatus.TIME_LIMIT)
    return Outcome(PlanStatus.CONVERGED)


def _feasibility_phase(ctx: PlanContext, xy0: np.ndarray) -> np.ndarray:
    """The SCP family's feasibility phase (P3/P4), the last resort when no start gave a checked plan
    (CVXPY loads here, and only here, for ``default``)."""
    from uav_isac_ros.methods.scp.feasibility import feasibility_phase
    from uav_isac_ros.methods.scp.method import build_subproblem
    from uav_isac_ros.methods.scp.rows import RowSelector

    sub = build_subproblem(ctx)
    return feasibility_phase(ctx, sub, xy0, RowSelector(ctx, sub, lazy=True))


class NlpMethod(PlanningMethod, name="default"):
    """``default``: the NLP from every start (``plan_nlp``); the caller's warm start is one of them."""

    def run(self, ctx: PlanContext, warm_xy_m: Optional[np.ndarray]) -> Outcome:
        warm = warm_xy_m
        if warm is not None and ctx.fixed_start_m is not None and np.linalg.norm(warm[0] - ctx.fixed_start_m) > 1e-6:
            ctx.record(iteration=0, phase=Phase.FEASIBILITY, iterate=None, max_crb_m2=float("nan"),
                       solver_status="warm start", accepted=False, note="warm start refused: its first pose is not the fixed start")
            warm = None
        try:
            outcome = plan_nlp(ctx, warm)
        except PlanStopped:
            raise
        except (Infeasible, SolverFailure, PlanTimeout) as exc:
            timeout = isinstance(exc, PlanTimeout)
            if ctx.best is None:
                status = PlanStatus.INFEASIBLE if isinstance(exc, Infeasible) else PlanStatus.FAILED
                if timeout:
                    raise PlanEnded(status, ReasonCode.TIME_LIMIT, _time_limit_text(ctx)) from exc
                raise PlanEnded(status, exc.code, str(exc)) from exc
            outcome = Outcome(PlanStatus.TIME_LIMIT if timeout else PlanStatus.CONVERGED, reason=str(exc))
        if ctx.stopped:
            raise PlanStopped()
        if ctx.best is None:
            if outcome.status == PlanStatus.TIME_LIMIT:
                raise PlanEnded(PlanStatus.FAILED, ReasonCode.TIME_LIMIT, _time_limit_text(ctx))
            raise PlanEnded(PlanStatus.FAILED, ReasonCode.NO_CHECKED_START,
                            "no start gave a trajectory that passes the exact check")
        return outcome


def _time_limit_text(ctx: PlanContext) -> str:
    return f"time limit of {ctx.scenario.time_limit_s:g} s reached before a feasible trajectory was found"
