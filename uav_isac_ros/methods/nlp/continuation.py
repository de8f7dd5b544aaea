"""A continuation path from a start: the NLP at relaxed CRB limits, tightened toward xi.

Solving (OP) at ``xi * f`` for a decreasing schedule f (``SCHEDULE``), each solve started from
the previous one's primal-dual point with the CRB rows at the local maxima of the current
trajectory, lets the loop first settle where the users are (a loose limit barely binds) and
then deform continuously as the limit tightens. Measured on the scale scenarios, the local
optimum the exchange then reaches from the end of the path varies much less with the start
than from the start itself. Nothing on the path is accepted: its end is only where the
exchange (``exchange.py``, judged by the exact check) begins. Paths from different starts
often join (a loose limit barely binds, so they reach the same loop); a path that joins an
earlier one stops there.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np

from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.planner.records import Phase
from uav_isac_ros.model.schedule import best_schedule
from uav_isac_ros.methods.nlp.exchange import ExchangeState, tracked_rows
from uav_isac_ros.methods.nlp.instance import Duals, TrajectoryNlp, solve_or_fail

SCHEDULE = (16.0, 4.0, 1.5)  # CRB limits of the path, as multiples of xi
SAME_LOOP = 0.01  # two loops closer than this fraction of delta*V (RMS, best cyclic shift) are the same


@dataclass
class PathEnd:
    """Where a continuation path ended, and what the exchange needs to start warm from there."""

    xy_m: np.ndarray
    shares: np.ndarray
    duals: Optional[Duals]
    t_ref: float
    stage_loops: list[np.ndarray] = field(default_factory=list)  # the trajectory after each stage
    same_as: Optional[int] = None  # an earlier path that this one joined (its index), if any


def same_loop(a_m: np.ndarray, b_m: np.ndarray, tolerance_m: float) -> bool:
    """Whether two closed loops of N poses coincide up to where the period starts and the direction
    of travel ((OP) is the same problem for the loop flown backwards: the same windows, the same
    rates): the RMS distance of the poses under the best cyclic shift of either direction is at
    most ``tolerance_m``."""
    n = a_m.shape[0]
    idx = (np.arange(n)[:, None] + np.arange(n)[None, :]) % n  # (shift, pose)
    shifted = np.concatenate((b_m[idx], b_m[::-1][idx]))  # (2 N, N, 2)
    rms = np.sqrt(((shifted - a_m[None, :, :]) ** 2).sum(-1).mean(1))
    return bool(rms.min() <= tolerance_m)


def _simple_constraints_hold(ctx: PlanContext, xy_m: np.ndarray) -> bool:
    return bool(ctx.model.step_lengths_m(xy_m).max() <= ctx.model.max_step_m * (1.0 + 1e-6)
                and np.all(ctx.omega.max_violation_m(xy_m) <= 1e-6 * ctx.model.detection_radius_m))


def continuation(ctx: PlanContext, nlp: TrajectoryNlp, xy0_m: np.ndarray, label: str,
                 should_stop: Callable[[], bool], schedule: tuple[float, ...] = SCHEDULE,
                 earlier: Sequence[PathEnd] = ()) -> PathEnd:
    """The path from ``xy0_m``; it stops early where, after some stage, it is on the loop an
    ``earlier`` path had after the same stage (from there on it would retrace that path)."""
    xy = np.asarray(xy0_m, float)
    shares, value = best_schedule(ctx.slot_rates(xy))
    end = PathEnd(xy, shares, None, max(value, 1.0))
    tol_m = SAME_LOOP * ctx.model.max_step_m
    for i, factor in enumerate(schedule):
        if should_stop():
            break
        rows = tracked_rows(ctx, ExchangeState(label, end.xy_m, end.shares))
        with nlp.nominal_rows():  # relaxed limits: the poses' CRB is guidance enough (the exchange plans for eps)
            sol = solve_or_fail(nlp, end.xy_m, end.shares, rows, end.t_ref, time_limit_s=max(ctx.remaining_s(), 0.0),
                                should_stop=should_stop, margin=1.0 - factor, warm=end.duals)
        if not (sol.success and np.all(np.isfinite(sol.xy_m)) and _simple_constraints_hold(ctx, sol.xy_m)):
            # IPOPT did not converge (or it left the speed limit or Omega): the path ends where it was
            why = ("IPOPT did not converge" if not sol.success else "no finite solution"
                   if not np.all(np.isfinite(sol.xy_m)) else "its solution broke the speed limit or left Omega")
            ctx.record(iteration=i + 1, phase=Phase.CONTINUATION, iterate=None, max_crb_m2=float("nan"), solve_s=sol.solve_s,
                       crb_rows=sol.rows_used, solver_status=sol.status, accepted=False,
                       note=f"{label}: continuation at {factor:g} xi, IPOPT {sol.status}, {sol.iterations} it: {why}; the "
                       f"path ends at the previous stage", ipopt_solve=True)
            break
        end.xy_m, end.shares, end.duals = sol.xy_m, sol.shares, sol.duals
        end.stage_loops.append(sol.xy_m)
        ctx.record(iteration=i + 1, phase=Phase.CONTINUATION, iterate=None, max_crb_m2=float("nan"), solve_s=sol.solve_s,
                   crb_rows=sol.rows_used, solver_status=sol.status, accepted=False,
                   note=f"{label}: continuation at {factor:g} xi, IPOPT {sol.status}, {sol.iterations} it, "
                   f"min throughput {sol.min_throughput_bits_per_hz:.4f} (not checked)", ipopt_solve=True)
        end.same_as = next((j for j, e in enumerate(earlier)
                            if len(e.stage_loops) > i and same_loop(sol.xy_m, e.stage_loops[i], tol_m)), None)
        if end.same_as is not None:
            break
        if (ctx.model.tracking_tolerance_m > 0.0 and ctx.best is not None
                and sol.min_throughput_bits_per_hz < ctx.best.min_throughput):
            break  # robust planning: a relaxed stage already below the best plan (method._behind_the_best skips it)
    return end
