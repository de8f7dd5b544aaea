"""How ``default`` shares its time between the starts under a deadline (issue 24: time_limit_s as a deadline).

The plan clock (``planner.clock.PlanClock``) ends the method's work at ``work_end``; within it:

* ``start_end_s``: each start gets an equal share of the time left (as before), but while no start has given
  an accepted plan, ``INSURANCE_SHARE`` of the time left is kept for the last resort (the seed's initial loop,
  Algorithm 1 a, which ``plan_nlp`` runs when no start was accepted): a plan cut short by its limit still
  returns a proven loop when one of those passes the exact check, instead of ``failed``;
* ``continuation_end_s``: a start's continuation path (``continuation.py``: nothing on it is accepted) may use
  at most ``CONTINUATION_SHARE`` of that start's share, so a stage that does not converge (measured on 100 slots,
  xi 2.5: the tour's stage at 16 xi ran 500 IPOPT iterations, 7 s, and failed) leaves the rest of the share to
  the exchange, whose rounds are what is accepted.

Neither binds unless the time limit does: with the stored plans' limit (1e4 s) the shares are hours.
"""
from __future__ import annotations

from uav_isac_ros.methods.scp.initialization import initial_trajectory
from uav_isac_ros.model.schedule import best_schedule
from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.planner.records import Phase

INITIAL_LOOP = "initial loop"  # the start from the seed's initial loop under a short limit (``insurance``)
INSURANCE_SHARE = 0.3  # while nothing is accepted: this fraction of the time left waits for the last resort
CONTINUATION_SHARE = 0.4  # a start's continuation path: at most this fraction of the start's share


def start_end_s(ctx: PlanContext, index: int, count: int, concurrent: int = 1) -> float:
    """The plan time (``ctx.elapsed_s`` units) by which start ``index`` of ``count`` ends its exchange: an equal share
    of the time left among the starts left, as many at once as ``concurrent`` processes run them (one at a time:
    ``1 / (count - index)`` of it)."""
    left, starts_left = max(ctx.remaining_s(), 0.0), max(count - index, 1)
    if ctx.best is None:
        left *= 1.0 - INSURANCE_SHARE
    return ctx.elapsed_s + left / starts_left * min(concurrent, starts_left)


def continuation_end_s(ctx: PlanContext, start_end: float) -> float:
    """The plan time by which the continuation path of a start that ends at ``start_end`` stops."""
    now = ctx.elapsed_s
    return now + CONTINUATION_SHARE * max(start_end - now, 0.0)


SHORT_LIMIT_S_PER_SLOT = 0.25  # a limit below this times N is short: the last resort runs first (measured: the
# first accepted NLP plan of 100 slots, 10 users, xi 2.5 came after 17 s, of 200 slots, 20 users after more than 20 s)


def short_limit(ctx: PlanContext) -> bool:
    """The time limit is short for the problem's size (``SHORT_LIMIT_S_PER_SLOT``): the NLP's starts may not reach
    an accepted plan within it, so the seed's initial loop is looked for first (``plan_nlp``)."""
    return ctx.scenario.time_limit_s < SHORT_LIMIT_S_PER_SLOT * ctx.model.num_slots


def insurance(ctx: PlanContext, until_s: float) -> None:
    """The seed's initial loop (Algorithm 1 a, ``initial_trajectory``) searched until plan time ``until_s``,
    exactly checked and accepted if it passes: a proven plan to return should the NLP's starts not reach one."""
    xy0 = initial_trajectory(ctx, should_stop=lambda: ctx.remaining_s() <= 0.0 or ctx.elapsed_s > until_s,
                             largest_feasible=True)
    chk = ctx.check(xy0)
    shares, _ = best_schedule(ctx.slot_rates(xy0))
    it = ctx.iterate(xy0, shares, optimal_schedule=False, check=chk)
    if chk.ok:
        ctx.accept(it)
    ctx.record(iteration=0, phase=Phase.FEASIBILITY, iterate=it, max_crb_m2=chk.worst.max_crb_m2, solver_status="initial loop",
               accepted=chk.ok, note="the seed's initial loop first (a short time limit)" + (
                   "" if chk.ok else ": not feasible (" + "; ".join(chk.failures()) + ")"))


ROUND_SHARE = 0.2  # the exchange from the seed's initial loop: one round's solve at most this part of its share


def round_s(ctx: PlanContext, start_end: float) -> float:
    """The most one IPOPT solve of the exchange from the seed's initial loop may take (``ROUND_SHARE`` of the
    start's share): a solve stopped early is a short step from a proven loop, which the check (or a backtrack)
    can accept, so the value rises from the first seconds instead of after a long solve the check refuses."""
    return ROUND_SHARE * max(start_end - ctx.elapsed_s, 0.0)


def promising_first(ctx: PlanContext, todo: list) -> list:
    """Under a short limit, the cold starts ordered by their grid CRB at the start, lowest first: the exchange must
    bring the CRB below xi, so the start nearest to it needs the fewest rounds (measured on 100 slots: the star at
    19.9 m^2 against the tour's 302 at xi 2.5, and at xi 10 the star's first round was accepted at 91 % of the full
    run's value). Warm starts keep their place in front; without a short limit the order is unchanged."""
    if not short_limit(ctx):
        return todo
    front = [t for t in todo if t[0] == "warm"]
    cold = [t for t in todo if t[0] != "warm"]
    grid = [ctx.audit.worst(ctx.model, xy, refine_above_m2=float("inf")).max_crb_m2 for _, xy in cold]
    return front + [cold[j] for j in sorted(range(len(cold)), key=lambda j: grid[j])]
