"""The semi-infinite exchange from one start: NLP rounds until the exact check accepts and the
objective stops rising.

Each round constrains, for every start slot, the CRB at the window's local maxima over D
at the current trajectory, *tracked* (each point follows its maximum as the NLP moves the
trajectory, ``problem.py``), plus fixed rows at the witnesses of earlier refused
candidates (kept from round to round). The solution is checked exactly
(``PlanContext.check``); a refused candidate adds its worst points as witnesses, and the
segment back to the last accepted iterate is tried at ``BACKTRACK`` fractions before the
next round, which starts from the candidate when IPOPT converged and only the CRB failed,
and from the same point within a trust region when IPOPT did not converge (or its point
broke the speed limit or left Omega). Every accepted iterate is exactly checked; ``PlanContext.best`` keeps the best.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from uav_isac_ros.planner.context import Iterate, PlanContext
from uav_isac_ros.planner.records import Phase
from uav_isac_ros.check.exact import CheckReport
from uav_isac_ros.model.schedule import best_schedule
from uav_isac_ros.methods.nlp.instance import CrbRow, Duals, TrajectoryNlp, solve_or_fail
from uav_isac_ros.methods.nlp.maxima import Feature, crb_gradient_at_points, features, window_maxima

BACKTRACK = (0.5, 0.25)
MAX_REFUSED = 3  # refused candidates in a row that did not cut the overshoot, before this start gives up
PROGRESS = 0.7  # a refused round that leaves at most this fraction of the smallest overshoot so far is progress
MAX_ROUNDS = 30
NEAR_BINDING = 0.9  # maxima at least this fraction of xi enter F
MARGIN_GAIN = 1.5  # a refused round's overshoot times this is the next round's margin ...
MAX_MARGIN = 0.05  # ... up to this
ROBUST_MARGIN_GAIN = 1.0  # robust rows: the overshoot is added to the margin they were planned at (once)
ROBUST_MARGIN_GROWTH = 2.0  # ... and an undecided candidate multiplies the margin floor by this ...
ROBUST_MAX_MARGIN = 0.15  # ... up to this (robust rows at 5 m: the certificate's excess is several per cent)
UNDECIDED_MARGIN = 0.002  # the first margin floor after an undecided robust candidate (then doubled)
MARGIN_DECAY = 0.0  # an accepted round keeps this fraction of the raised margin (0: back to the base)
TRUST_SHRINK = 0.5  # after a solve that broke the speed limit or left Omega: trust region = this times its step
MIN_TRUST = 0.01  # ... but at least this fraction of a slot's flight (delta V)


@dataclass
class ExchangeState:
    """What one start's exchange carries from round to round."""

    label: str
    xy_m: np.ndarray
    shares: np.ndarray
    current: Optional[Iterate] = None  # the last accepted iterate of this start
    witness_slots: list[int] = field(default_factory=list)
    witness_points_m: list[np.ndarray] = field(default_factory=list)
    rounds: int = 0
    refused: int = 0  # refused rounds in a row that made no progress on the overshoot
    least_over: float = np.inf  # the smallest log overshoot (log max CRB / xi) of a refused round so far
    margin: float = 0.0  # the NLP plans against xi (1 - margin); adapted to the refused rounds' overshoot
    margin_floor: float = 0.0  # with a tracking tolerance: the margin an undecided candidate showed it needs
    duals: Optional[Duals] = None  # the last solve's multipliers (its solution is ``xy_m``): a warm start
    trust_m: Optional[float] = None  # a trust region on the trajectory after IPOPT failed to converge
    converged: bool = False  # the rounds ended at a solution IPOPT converged to that could not be improved (and IPOPT
    # came back to its value: ``_returned``)


def _shrunk_trust(ctx: PlanContext, trust_m: Optional[float], xy_m: np.ndarray, base_xy_m: np.ndarray) -> float:
    """The trust region after a round IPOPT did not converge on: ``TRUST_SHRINK`` times its step (or the present
    radius, if smaller), never below ``MIN_TRUST`` of a slot's flight (a zero radius would fix the trajectory)."""
    step_m = float(np.linalg.norm(np.asarray(xy_m) - base_xy_m, axis=1).max())
    shrunk = TRUST_SHRINK * (step_m if trust_m is None else min(trust_m, step_m))
    return max(shrunk, MIN_TRUST * ctx.model.max_step_m)


def tracked_rows(ctx: PlanContext, st: ExchangeState) -> list[CrbRow]:
    """Tracked rows at every window's local maxima (witnesses added to the search) and fixed rows at
    the witnesses; the maxima come first (they win a slot's capacity)."""
    model, audit = ctx.model, ctx.audit
    ws = np.asarray(st.witness_slots, int)
    wp = np.asarray(st.witness_points_m, float).reshape(-1, 2)
    slots, pts, val = window_maxima(model, audit, st.xy_m, ws, wp)
    near = val >= NEAR_BINDING * model.crb_max_m2
    if np.any(near):  # F: where the NLP constrains the CRB near the limit (published as reference targets)
        ctx.add_reference(pts[near])
    grads = crb_gradient_at_points(model, st.xy_m, slots, pts)
    feats = features(audit.region, pts, grads, tolerance_m=0.02 * audit.spacing_m)
    rows = [CrbRow(int(m), f, tracked=True) for m, f in zip(slots, feats)]
    rows += [CrbRow(int(m), Feature("vertex", p.copy()), tracked=False) for m, p in zip(ws, wp)]
    return rows


def _converged_unchecked(ctx: PlanContext, st: ExchangeState, candidate_min_throughput: float, tolerance: float) -> bool:
    """Whether a candidate IPOPT converged to ends the exchange without its exact check: its value (the LP shares')
    is no better than the accepted iterate's, or, with a tracking tolerance, better by less than ``tolerance``
    (relative): accepted, it would end the exchange (``gain < tolerance``) for a gain below the tolerance, after a
    robust certificate (0.1 s at 2 m on the paper's scenario, seconds at 5 m). At eps = 0 the check is cheap and
    the gain is kept (the plans stay as they were)."""
    base = st.current.min_throughput
    if candidate_min_throughput <= base:
        return True
    return ctx.model.tracking_tolerance_m > 0.0 and _relative_gain(candidate_min_throughput, base) < tolerance


def _returned(candidate_min_throughput: float, base: float, tolerance: float) -> bool:
    """IPOPT's solution from the accepted iterate is within ``tolerance`` (relative) below its value or above it:
    it came back to the accepted iterate (a local optimum of the NLP there), not to a worse point elsewhere."""
    return _relative_gain(candidate_min_throughput, base) >= -tolerance


def _relative_gain(value: float, base: float) -> float:
    """(value - base) / |base|: an iterate's improvement over the accepted one (+inf when there is none)."""
    return (value - base) / max(abs(base), 1e-12) if np.isfinite(base) else np.inf


def run_exchange(ctx: PlanContext, nlp: TrajectoryNlp, xy0_m: np.ndarray, label: str,
                 deadline_s: float, tolerance: float, shares0: Optional[np.ndarray] = None,
                 duals0: Optional[Duals] = None, t_ref: Optional[float] = None,
                 stop_below: Optional[float] = None, check0: Optional[CheckReport] = None,
                 round_s: float = np.inf, close_gap: bool = False) -> ExchangeState:
    """Exchange rounds from ``xy0_m`` until converged, refused too often, or ``deadline_s`` (plan clock).

    The margin below xi starts at the NLP's own and adapts: a refused candidate that overshoots
    the limit by v (relative) raises it to ``MARGIN_GAIN * v`` for the next round (the tracked
    points' first-order error is of that size); each accepted round keeps ``MARGIN_DECAY`` of the excess.
    ``shares0``, ``duals0``, ``t_ref``: the NLP's shares and multipliers at ``xy0_m`` (the end of a
    continuation path) and their throughput scale, a warm start for the first round. ``stop_below``:
    stop once a round solved at the base margin is accepted without exceeding this value (a
    second try from the best plan that does not beat it). ``check0``: the exact check of ``xy0_m`` when the
    caller has it (it is not certified again). Returns the exchange's final state: ``current`` is
    its best accepted iterate (None if none passed the check), ``converged`` whether it ended at a solution
    IPOPT converged to. ``round_s``: the most one round's IPOPT solve may take (issue 24: from a loop that passed the
    check, under a short limit, a solve stopped early is a short step whose candidate, or its backtracks, the check
    can accept: improvements as they come). ``close_gap``: the checks of candidates that would be the best plan so far
    also close the certificate's gap (``PlanContext.check``; the final check then takes that certificate instead of
    certifying the plan again): the last relaxed pass with a tracking tolerance, whose accepted iterate is the plan.
    """
    xy0 = np.asarray(xy0_m, float)
    lp_shares, _ = best_schedule(ctx.slot_rates(xy0))
    st = ExchangeState(label, xy0, lp_shares if shares0 is None else shares0, margin=max(nlp.margin, nlp.margin_floor),
                       duals=duals0, margin_floor=nlp.margin_floor)
    chk = check0 if check0 is not None else ctx.check(xy0)
    start = ctx.iterate(xy0, lp_shares, optimal_schedule=False, check=chk)
    if chk.ok:
        st.current = ctx.accept(start)
    ctx.record(iteration=0, phase=Phase.NLP, iterate=start, max_crb_m2=chk.worst.max_crb_m2, solver_status="start",
               accepted=chk.ok,
               note=f"{label}: start" + ("" if chk.ok else " (not feasible: " + "; ".join(chk.failures()) + ")"))
    if t_ref is None:
        t_ref = max(float(ctx.model.throughput_bits_per_hz(xy0, lp_shares, ctx.users_m).min()), 1.0)
    max_rounds = min(MAX_ROUNDS, ctx.scenario.max_iterations)  # the scenario's iteration cap, per start
    while st.rounds < max_rounds and st.refused < MAX_REFUSED:
        left = deadline_s - ctx.elapsed_s
        if ctx.remaining_s() <= 0.0 or left <= 0.0:
            break
        st.rounds += 1
        rows = tracked_rows(ctx, st)
        sol = solve_or_fail(nlp, st.xy_m, st.shares, rows, t_ref, time_limit_s=min(left, ctx.remaining_s(), round_s),
                        should_stop=lambda: ctx.remaining_s() <= 0.0, margin=st.margin, warm=st.duals,
                        trust_region_m=st.trust_m)
        note = f"{label}: IPOPT {sol.status}, {sol.iterations} it, {sol.rows_used} rows" + (
            f", slack {sol.slack:.3g}" if sol.slack > 1e-9 else "") + (", warm" if st.duals is not None else "")
        if not (np.all(np.isfinite(sol.xy_m)) and np.all(np.isfinite(sol.shares))):  # a failed solve: nothing to check
            st.refused += 1
            st.duals = None  # start the next round cold, from where this one started
            ctx.record(iteration=st.rounds, phase=Phase.NLP, iterate=None, max_crb_m2=float("nan"), solve_s=sol.solve_s,
                       crb_rows=sol.rows_used, solver_status=sol.status, accepted=False,
                       note=note + "; no finite solution: nothing to check", ipopt_solve=True)
            continue
        # the candidate's value with the LP shares, before its check (only where it decides; ``iterate`` reuses it)
        lp = ctx.lp_schedule(sol.xy_m) if sol.success and (st.current is not None or close_gap) else None
        lp_value = float(lp[1].min()) if lp is not None else -np.inf
        if lp is not None and st.current is not None and _converged_unchecked(ctx, st, lp_value, tolerance):
            # IPOPT converged to no better value than the accepted iterate: the exchange ends, and the candidate is not
            # checked (issue 24: at 5 m that check took 5 to 9 s, for nothing it could change). It *converged* (a local
            # optimum: ``crb_slack`` may then skip the other starts) only where IPOPT came back to the accepted value
            # (``_returned``); a solution below it says nothing of the accepted iterate (measured: a warm start inside
            # the cold plan's loop, accepted at 99.89 bits/Hz, IPOPT's solution 98.97, skipped the cold starts' 102.21)
            st.converged = _returned(lp_value, st.current.min_throughput, tolerance)
            # the round's numbers are the accepted iterate's, which stands (PLAN.json ``iterations``: every number)
            ctx.record(iteration=st.rounds, phase=Phase.NLP, iterate=st.current,
                       max_crb_m2=st.current.check.worst.max_crb_m2, solve_s=sol.solve_s, crb_rows=sol.rows_used,
                       solver_status=sol.status, accepted=False,
                       note=note + ("; no improvement above the tolerance: converged" if st.converged else
                                    "; IPOPT's solution below the accepted iterate's value: the exchange ends, not converged")
                       + " (the candidate not checked; the accepted iterate stands)", ipopt_solve=True)
            break
        # the gap closed only for a candidate that, accepted, is the best plan so far (its LP value is ``accept``'s)
        chk = ctx.check(sol.xy_m, close_gap=close_gap and lp is not None and (
            ctx.best is None or lp_value > ctx.best.min_throughput))
        if chk.ok:
            it = ctx.iterate(sol.xy_m, sol.shares, optimal_schedule=True, check=chk, lp=lp)
            base = st.current.min_throughput if st.current is not None else -np.inf
            gain = _relative_gain(it.min_throughput, base)
            if gain <= 0.0 and sol.success:
                st.converged = True
                ctx.record(iteration=st.rounds, phase=Phase.NLP, iterate=it, max_crb_m2=chk.worst.max_crb_m2,
                           solve_s=sol.solve_s, crb_rows=sol.rows_used, solver_status=sol.status, accepted=False,
                           note=note + "; no improvement: converged", ipopt_solve=True)
                break
            if gain <= 0.0:  # IPOPT stopped short (iteration limit, restoration): retry from here within a trust region
                st.refused += 1
                st.trust_m = _shrunk_trust(ctx, st.trust_m, sol.xy_m, st.xy_m)
                st.duals = None
                ctx.record(iteration=st.rounds, phase=Phase.NLP, iterate=it, max_crb_m2=chk.worst.max_crb_m2,
                           solve_s=sol.solve_s, crb_rows=sol.rows_used, solver_status=sol.status, accepted=False,
                           note=note + "; IPOPT did not converge and did not improve: retried within a trust region", ipopt_solve=True)
                continue
            st.current = ctx.accept(it)
            if ctx.model.tracking_tolerance_m > 0.0:
                nlp.proven_margin = min(nlp.proven_margin, st.margin)
            at_base = st.margin <= nlp.margin
            st.xy_m, st.shares, st.duals, st.refused, st.least_over = sol.xy_m, sol.shares, sol.duals, 0, np.inf
            st.trust_m = None
            st.margin = max(nlp.margin + MARGIN_DECAY * (st.margin - nlp.margin), st.margin_floor)
            ctx.record(iteration=st.rounds, phase=Phase.NLP, iterate=it, max_crb_m2=chk.worst.max_crb_m2,
                       solve_s=sol.solve_s, crb_rows=sol.rows_used, solver_status=sol.status, accepted=True, note=note, ipopt_solve=True)
            if gain < tolerance or (stop_below is not None and at_base and it.min_throughput <= stop_below):
                st.converged = sol.success
                break
            continue
        # refused: its worst points become witnesses; try the segment back to the accepted iterate.
        # Rounds that keep cutting the overshoot (a maximum being chased down) do not count as refusals.
        over = chk.worst.max_crb_m2 / ctx.model.crb_max_m2 - 1.0
        log_over = float(np.log1p(over)) if np.isfinite(over) and over > -1.0 else np.inf
        if not (sol.success and chk.motion_ok and chk.detection_ok) or not log_over <= PROGRESS * st.least_over:
            st.refused += 1
        st.least_over = min(st.least_over, log_over)
        robust = ctx.model.tracking_tolerance_m > 0.0
        if chk.motion_ok and chk.detection_ok and 0.0 < over < MAX_MARGIN and robust:
            # the robust rows are first order: their error is a fraction of the limit that stays, so the margin grows
            # by the overshoot on top of the margin it was planned at, and is kept (the floor)
            st.margin_floor = min(MAX_MARGIN, st.margin + ROBUST_MARGIN_GAIN * over)
            st.margin = max(st.margin, st.margin_floor)
            nlp.margin_floor = max(nlp.margin_floor, st.margin_floor)
        elif chk.motion_ok and chk.detection_ok and 0.0 < over < MAX_MARGIN:
            st.margin = min(MAX_MARGIN, max(st.margin, MARGIN_GAIN * over))
        if robust and chk.motion_ok and chk.detection_ok and chk.crb_undecided:
            # within the robust bound's excess of the limit (its second-order part, certificate/robust.py): plan
            # further below it from now on (kept after an accepted round; doubled while undecided)
            grown = max(ROBUST_MARGIN_GROWTH * st.margin_floor, UNDECIDED_MARGIN)
            if st.margin < nlp.proven_margin:  # below a margin that gave an accepted iterate: halfway up to it
                nlp.undecided_margin = max(nlp.undecided_margin, st.margin)
                grown = min(grown, 0.5 * (st.margin + nlp.proven_margin))
            st.margin_floor = min(ROBUST_MAX_MARGIN, grown)
            st.margin = max(st.margin, st.margin_floor)
            nlp.margin_floor = max(nlp.margin_floor, st.margin_floor)
        viol = chk.worst.violations(ctx.model.crb_max_m2)
        st.witness_slots += viol.tolist()
        st.witness_points_m += [p.copy() for p in chk.worst.per_slot_point_m[viol]]
        refused_it = ctx.iterate(sol.xy_m, sol.shares, optimal_schedule=False, check=chk)  # its values, for the record
        ctx.record(iteration=st.rounds, phase=Phase.NLP, iterate=refused_it, max_crb_m2=chk.worst.max_crb_m2,
                   solve_s=sol.solve_s, crb_rows=sol.rows_used, solver_status=sol.status, accepted=False,
                   note=note + "; refused: " + "; ".join(chk.failures()), ipopt_solve=True)
        base_xy = st.xy_m
        if sol.success and chk.motion_ok and chk.detection_ok and np.isfinite(log_over):  # IPOPT converged, only the
            # CRB fails (finitely: a singular window would give its witness row log(inf) at the next start): continue
            # from the candidate (its maxima are tracked next)
            st.xy_m, st.shares, st.duals = sol.xy_m, sol.shares, sol.duals
        else:  # IPOPT did not converge (or it left the speed limit or Omega): retry from here within a trust region
            st.trust_m = _shrunk_trust(ctx, st.trust_m, sol.xy_m, base_xy)
            st.duals = None
        if st.current is None:
            continue
        # the segment from the last *accepted* iterate (the round's start may be an earlier refused candidate)
        acc_xy, acc_shares = st.current.xy_m, st.current.local_schedule
        for alpha in BACKTRACK:
            xy_b = acc_xy + alpha * (sol.xy_m - acc_xy)
            chk_b = ctx.check(xy_b)
            if not chk_b.ok:
                continue
            it = ctx.iterate(xy_b, acc_shares + alpha * (sol.shares - acc_shares), optimal_schedule=True, check=chk_b)
            if it.min_throughput > st.current.min_throughput:
                st.current = ctx.accept(it)
                ctx.record(iteration=st.rounds, phase=Phase.NLP, iterate=it, max_crb_m2=chk_b.worst.max_crb_m2,
                           crb_rows=sol.rows_used, solver_status="backtrack", accepted=True,
                           note=f"{label}: backtracked to {alpha:g} of the refused step")
                break
    return st
