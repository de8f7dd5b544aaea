"""The ``default`` method: the exact model (OP) as an NLP, solved by IPOPT from several starts.

For each start (``starts.py``: the warm start, a tour through the users, the circle, a star
polygon) the semi-infinite exchange (``exchange.py``) runs until its objective stops rising;
every accepted iterate passed the exact check and the best of all starts is returned. If no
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
from .exchange import run_exchange
from .instance import TrajectoryNlp
from .starts import starts

MARGIN = 2e-4  # the NLP plans against xi (1 - MARGIN); the exact check judges against xi


def plan_nlp(ctx: PlanContext, warm_xy_m: Optional[np.ndarray] = None) -> Outcome:
    """Run the exchange from every start within the time limit; ``ctx.best`` is the result."""
    nlp = TrajectoryNlp(ctx.model, ctx.users_m, ctx.omega, MARGIN, fixed_start_m=ctx.fixed_start_m, max_iterations=1000)
    tol = ctx.scenario.tolerance
    for label, xy0 in starts(ctx.model, ctx.omega, ctx.users_m, warm_xy_m, ctx.fixed_start_m):
        if ctx.remaining_s() <= 0.0:
            break
        ctx.start_label = "warm" if label == "warm" else "cold"
        run_exchange(ctx, nlp, xy0, label, deadline_s=ctx.scenario.time_limit_s, tolerance=tol)
    if ctx.best is None and ctx.remaining_s() > 0.0:
        ctx.start_label = "cold"
        xy0 = feasibility_phase(ctx, initial_trajectory(ctx), RowSelector(ctx, lazy=True))
        run_exchange(ctx, nlp, xy0, "feasibility phase", deadline_s=ctx.scenario.time_limit_s, tolerance=tol)
    if ctx.remaining_s() <= 0.0:
        return Outcome("time_limit")
    return Outcome("converged")
