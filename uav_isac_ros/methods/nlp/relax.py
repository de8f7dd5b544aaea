"""The re-relaxation of the best plan (``plan_nlp`` after its starts): one continuation stage at twice the limit
from the best plan (``RELAX``), then the exchange, as long as that raises the objective (at most ``RELAX_ROUNDS``
times); at eps = 0 then the same at three times the limit (``WIDER_RELAX``). The exchange stops at a local optimum
whose binding windows the relaxed solve may trade for others (measured on the scale scenarios: 0.2 to 1 % in one or
two seconds). ``crb_slack`` is the rule that skips it (and the starts left): the best plan leaves the CRB slack.

With a tracking tolerance each pass also plans at a smaller margin floor (``relaxed_floor``), and from
``DISC_SPLIT_MIN_EPS_M`` on the passes bisect the margin the certificate proves. The passes after the first start
from the first's relaxed point (its continuation and check not run again): from the later best plans the stage at
twice the limit ends where it ended (within 5e-5 m at 2 m and 0.006 m at 3 m on the paper's plans, from starts
1 to 2.3 m apart), and only the margin floor differs. Measured on the paper's scenario at xi 2.5: 2 m the same
value, 3 m 150.9566 -> 150.9690 bits/Hz in 0.7 to 0.8 of the time.

``relax_best`` reads and changes only the context's best plan (and what the exchange records, accepts and adds to F)
and the NLP's margins, so a pool process can run it speculatively from the best plan of its own start
(``parallel.py``), and the plan takes that run when its best plan is that one.
"""
from __future__ import annotations

import numpy as np

from uav_isac_ros.certificate.branch_and_bound import DISC_SPLIT_MIN_EPS_M
from uav_isac_ros.methods.nlp.continuation import continuation
from uav_isac_ros.methods.nlp.exchange import MAX_MARGIN, run_exchange
from uav_isac_ros.methods.nlp.instance import TrajectoryNlp
from uav_isac_ros.planner.context import PlanContext

RELAX = (2.0,)  # the re-relaxation of the best plan: continuation at these multiples of xi
RELAX_ROUNDS = 2
WIDER_RELAX = (3.0,)  # at eps = 0, then passes from the best plan at this wider relaxation (``relax_best``)
SLACK = 0.99  # a best plan whose CRB stays below this fraction of xi (1 - MAX_MARGIN) has the CRB inactive


def crb_slack(ctx: PlanContext, converged: bool, margin_floor: float = 0.0) -> bool:
    """The best plan so far came from an exchange that converged and leaves the CRB slack (below ``SLACK``
    xi (1 - MAX_MARGIN) at every point of D): then it is a local optimum of the communication problem alone.
    The exchange plans against xi (1 - margin) with margins up to ``MAX_MARGIN``, so a plan whose CRB rows
    bound it ends near xi (1 - margin): only a maximum below the smallest such value shows the CRB inactive
    (measured: a 300-gon plan at 0.988 xi, bound by a raised margin, was taken for slack and the better
    start skipped, 96.26 instead of 102.11 bits/Hz). ``margin_floor``: robust rows' floor, which may exceed
    ``MAX_MARGIN`` (``exchange.ROBUST_MAX_MARGIN``)."""
    limit = SLACK * (1.0 - max(MAX_MARGIN, margin_floor)) * ctx.model.crb_max_m2
    return converged and ctx.best is not None and ctx.best.check.worst.max_crb_m2 < limit


ROBUST_RELAX_FLOOR = 0.75  # robust rows: the relaxed pass plans at this times the smallest proven margin, ...
ROBUST_RELAX_ROUNDS = 4  # ... or halfway down to the largest undecided one, for up to this many rounds while the
ROBUST_BRACKET = 0.15  # bracket between them is wider than this fraction of the proven margin (or the pass gains),
# from ``DISC_SPLIT_MIN_EPS_M`` on (below it the certificate's excess is small: ``RELAX_ROUNDS``, while they gain;
# measured on the paper's scenario at 2 m: the rounds after the first gained 0.02 %, and took a second)


def relaxed_floor(nlp: TrajectoryNlp) -> float:
    """The margin floor of a robust relaxed pass: ``ROBUST_RELAX_FLOOR`` times the smallest margin an accepted iterate
    was planned at, or halfway to the largest margin left undecided below it when that is higher (a bisection of
    the margin the certificate proves, as the naive baseline bisects its c, but with the robust rows)."""
    hi = nlp.proven_margin if np.isfinite(nlp.proven_margin) else nlp.margin_floor
    return max(ROBUST_RELAX_FLOOR * hi, 0.5 * (nlp.undecided_margin + hi))


def _bracket_open(nlp: TrajectoryNlp) -> bool:
    """Robust rows: the bisection of ``relaxed_floor`` is not done (the bracket is wider than ``ROBUST_BRACKET``)."""
    hi = nlp.proven_margin
    return bool(np.isfinite(hi)) and hi - nlp.undecided_margin > ROBUST_BRACKET * hi


def relax_best(ctx: PlanContext, nlp: TrajectoryNlp, best_converged: bool, tol: float) -> None:
    """The relaxed passes from ``ctx.best`` (none when there is none, no time is left or ``crb_slack``);
    ``best_converged``: whether the exchange that found ``ctx.best`` converged.

    At eps = 0 the passes at ``RELAX`` are followed by passes at ``WIDER_RELAX`` from the best plan they leave (the
    same rule: at most ``RELAX_ROUNDS``, while they gain): the exchange from the wider relaxation may end at another
    local optimum, kept only when it is better (``PlanContext.accept``). Measured (this AMD EPYC, 2 workers, one run each, the shared
    scenarios and the 200-slot, 20-user stretch of ``bench_scale.py``): 100 slots xi 2.5 342.8134 -> 344.3166
    bits/Hz, 50 slots xi 2.5 222.8364 -> 224.2338, the others the same to four decimals (paper xi 2.5 and 10, 50 and
    100 slots xi 10, 200 slots), at up to a quarter more time where nothing is gained (docs/benchmarks.md); alone
    instead of ``RELAX`` it lost 0.1 % on 50 slots xi 10. With a tracking tolerance the passes bisect the margin floor
    instead, and a robust check costs far more: ``RELAX`` only."""
    _relax_passes(ctx, nlp, best_converged, tol, RELAX)
    if ctx.model.tracking_tolerance_m == 0.0:
        _relax_passes(ctx, nlp, best_converged, tol, WIDER_RELAX)


def _relax_passes(ctx: PlanContext, nlp: TrajectoryNlp, best_converged: bool, tol: float,
                  schedule: tuple[float, ...]) -> None:
    """Up to ``RELAX_ROUNDS`` (robust, from ``DISC_SPLIT_MIN_EPS_M`` on: ``ROBUST_RELAX_ROUNDS``) relaxed passes
    from ``ctx.best``: a continuation at ``schedule`` (multiples of xi), then the exchange, while they gain."""
    robust = ctx.model.tracking_tolerance_m > 0.0
    bisect = ctx.model.tracking_tolerance_m >= DISC_SPLIT_MIN_EPS_M  # where the certificate's excess is large
    tried_floor = None
    relaxed = None
    rounds = ROBUST_RELAX_ROUNDS if bisect else RELAX_ROUNDS
    for k in range(rounds):
        if ctx.best is None or ctx.remaining_s() <= 0.0 or crb_slack(ctx, best_converged, nlp.margin_floor):
            break
        if robust:  # the relaxed pass tries a smaller margin (it grows back on an undecided candidate)
            floor = relaxed_floor(nlp)
            if floor == tried_floor:  # the last pass planned at this floor and gained nothing: it would repeat
                break
            nlp.margin_floor = tried_floor = floor
        best_value = ctx.best.min_throughput
        ctx.start_label = ctx.best_start
        stop = lambda: ctx.remaining_s() <= 0.0  # noqa: E731
        if not (robust and relaxed is not None):  # the first pass's relaxed point (robust: only the floor differs)
            end = continuation(ctx, nlp, ctx.best.xy_m, "relaxed best", stop, schedule=schedule)
            unmoved = end.xy_m is ctx.best.xy_m  # the relaxed stage did not run or failed: the best plan, checked
            check0 = ctx.best.check if unmoved else ctx.check(end.xy_m)
            relaxed = None if unmoved else (end, check0)
        else:
            end, check0 = relaxed
        run_exchange(ctx, nlp, end.xy_m, "relaxed best", deadline_s=ctx.scenario.time_limit_s, tolerance=tol,
                     shares0=end.shares, duals0=end.duals, t_ref=end.t_ref, stop_below=best_value,
                     check0=check0, close_gap=robust and k == rounds - 1)
        if ctx.best.min_throughput <= best_value * (1.0 + tol) and not (bisect and _bracket_open(nlp)):
            break
