"""A continuation path from a start: the NLP at relaxed CRB limits, tightened toward xi.

Solving (OP) at ``xi * f`` for a decreasing schedule f (``SCHEDULE``), each solve started from
the previous one's primal-dual point with the CRB rows at the local maxima of the current
trajectory, lets the loop first settle where the users are (a loose limit barely binds) and
then deform continuously as the limit tightens. Measured on the scale scenarios, the local
optimum the exchange then reaches from the end of the path varies much less with the start
than from the start itself (``docs/results.md``). Nothing on the path is accepted: its end is
only where the exchange (``exchange.py``, judged by the exact check) begins.
"""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from ..context import PlanContext
from ..schedule import best_schedule
from .exchange import ExchangeState, tracked_rows
from .instance import Duals, TrajectoryNlp

SCHEDULE = (16.0, 4.0, 1.5)  # CRB limits of the path, as multiples of xi


def continuation(ctx: PlanContext, nlp: TrajectoryNlp, xy0_m: np.ndarray, label: str,
                 should_stop: Callable[[], bool], schedule: tuple[float, ...] = SCHEDULE
                 ) -> tuple[np.ndarray, np.ndarray, Optional[Duals], float]:
    """The end of the path from ``xy0_m``: trajectory, shares, the last solve's multipliers and the
    throughput scale they belong to (the exchange's warm start); the start itself (no multipliers)
    if the path is cut short at once."""
    xy = np.asarray(xy0_m, float)
    shares, value = best_schedule(ctx.slot_rates(xy))
    t_ref = max(value, 1.0)
    duals = None
    for i, factor in enumerate(schedule):
        if should_stop():
            break
        rows = tracked_rows(ctx, ExchangeState(label, xy, shares))
        sol = nlp.solve(xy, shares, rows, t_ref, time_limit_s=max(ctx.remaining_s(), 0.0), should_stop=should_stop,
                        margin=1.0 - factor, warm=duals)
        if not np.all(np.isfinite(sol.xy_m)):
            break
        xy, shares, duals = sol.xy_m, sol.shares, sol.duals
        ctx.record(i + 1, "nlp", None, float("nan"), sol.solve_s, sol.rows_used, sol.status, False,
                   f"{label}: continuation at {factor:g} xi, IPOPT {sol.status}, {sol.iterations} it, "
                   f"min throughput {sol.min_throughput_bits_per_hz:.4f} (not checked)")
    return xy, shares, duals, t_ref
