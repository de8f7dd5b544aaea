"""The ``default`` method: the exact model (OP) as an NLP, solved by IPOPT from several starts.

For each start (``starts.py``: the warm start, a tour through the users, the circle) the
NLP first follows a continuation path at relaxed CRB limits (``continuation.py``; not for the
warm start, which is already where the plan is), then the semi-infinite exchange
(``exchange.py``) runs until its objective stops rising; every accepted iterate passed the
exact check and the best of all starts is returned. Each start gets at most an equal share
of the time left. If no
start yields an accepted iterate, the seed's feasibility phase (P3/P4) provides a feasible
start and the exchange runs from it.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..context import Outcome, PlanContext
from ..feasibility import feasibility_phase
from ..initialization import initial_trajectory
from ..rows import RowSelector
from .continuation import continuation
from .exchange import run_exchange
from .instance import TrajectoryNlp
from .starts import starts

MARGIN = 2e-4  # the NLP plans against xi (1 - MARGIN); the exact check judges against xi


def plan_nlp(ctx: PlanContext, warm_xy_m: Optional[np.ndarray] = None) -> Outcome:
    """Run the exchange from every start within the time limit; ``ctx.best`` is the result."""
    nlp = TrajectoryNlp(ctx.model, ctx.users_m, ctx.omega, MARGIN, fixed_start_m=ctx.fixed_start_m, max_iterations=1000)
    tol = ctx.scenario.tolerance
    todo = starts(ctx.model, ctx.omega, ctx.users_m, warm_xy_m, ctx.fixed_start_m)
    for i, (label, xy0) in enumerate(todo):
        if ctx.remaining_s() <= 0.0:
            break
        deadline = ctx.elapsed_s + ctx.remaining_s() / (len(todo) - i)
        stop = lambda deadline=deadline: ctx.remaining_s() <= 0.0 or ctx.elapsed_s > deadline  # noqa: E731
        ctx.start_label = "warm" if label == "warm" else "cold"
        if label == "warm":
            run_exchange(ctx, nlp, xy0, label, deadline_s=deadline, tolerance=tol)
            continue
        xy, shares, duals, t_ref = continuation(ctx, nlp, xy0, label, stop)
        run_exchange(ctx, nlp, xy, label, deadline_s=deadline, tolerance=tol, shares0=shares, duals0=duals, t_ref=t_ref)
    if ctx.best is None and ctx.remaining_s() > 0.0:
        ctx.start_label = "cold"
        xy0 = feasibility_phase(ctx, initial_trajectory(ctx), RowSelector(ctx, lazy=True))
        run_exchange(ctx, nlp, xy0, "feasibility phase", deadline_s=ctx.scenario.time_limit_s, tolerance=tol)
    if ctx.remaining_s() <= 0.0:
        return Outcome("time_limit")
    return Outcome("converged")
