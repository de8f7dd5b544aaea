"""The convex subproblems (P2) and (P4) at a local point, built from whole arrays.

(P2) maximizes the concave objective bound ``min_k sum_n f_{n,k}`` subject to the
speed limit, Omega, the schedule simplex and the normalised CRB rows
``g1 - xi*g2 <= 0`` of the given windows (m, s). (P4) minimizes the largest CRB
row over the trajectory alone (the feasibility phase). Both are solved by
Clarabel in the scaled length unit of ``surrogates.Scaled``.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import Optional

import cvxpy as cp
import numpy as np

from uav_isac_ros.methods.scp import surrogates as sg
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.spline_limits import spline_rows_matrix
from uav_isac_ros.model.system import Model
from uav_isac_ros.model.schedule import to_simplex

ACCEPTED_STATUSES = (cp.OPTIMAL, cp.OPTIMAL_INACCURATE)


@dataclass(frozen=True)
class SubproblemResult:
    status: str
    xy_m: Optional[np.ndarray]
    schedule: Optional[np.ndarray]
    value: float
    solve_s: float
    build_s: float
    num_rows: int

    @property
    def ok(self) -> bool:
        return self.status in ACCEPTED_STATUSES and self.xy_m is not None


@dataclass(frozen=True)
class SubproblemSettings:
    margin: float = 1e-6  # relative shrink of speed, Omega and CRB limits (solver tolerance)
    a_floor: float = 1e-6  # A3 floor (ERRATA 5), relative to a share of 1
    psi_floor: float = 1e-6  # E4 floor (ERRATA 5), relative to t1*t2


#: Clarabel settings tried, in order, after a numerical failure with the defaults (static regularization 1e-8)
CLARABEL_RETRIES: tuple[dict, ...] = ({"static_regularization_constant": 1e-7}, {"equilibrate_enable": False})

class Subproblem:
    """Builds and solves (P2)/(P4) for one scenario."""

    def __init__(self, model: Model, users_m: np.ndarray, omega: Omega, settings: SubproblemSettings = SubproblemSettings(),
                 unit_m: float | None = None, fixed_start_m: np.ndarray | None = None):
        self.model = model
        self.sc = sg.Scaled.of(model, unit_m)
        self.fixed_start_m = None if fixed_start_m is None else np.asarray(fixed_start_m, float).reshape(2)
        self.users = np.asarray(users_m, float) / self.sc.unit_m
        self.omega = omega
        self.settings = settings
        self._comm: Optional[_CommProblem] = None
        self._proj: Optional[_Projection] = None

    # -- pieces ---------------------------------------------------------------------------------
    def _trajectory_constraints(self, x: cp.Variable, y: cp.Variable) -> list[cp.Constraint]:
        """Speed (cyclic) and Omega for every slot; with a fixed start, q_0 equals it (it is in Omega,
        checked exactly by ``plan``, so slot 0 skips the shrunken Omega that could exclude it)."""
        n = self.model.num_slots
        nxt = (np.arange(n) + 1) % n
        step = self.model.max_step_m / self.sc.unit_m * (1.0 - self.settings.margin)
        cons = [cp.norm(cp.vstack([x[nxt] - x, y[nxt] - y]), 2, axis=0) <= step] + self._motion_constraints(x, y, step)
        if self.fixed_start_m is None:
            return cons + [self.omega.cvxpy_constraint(x, y, self.sc.unit_m, self.settings.margin)]
        p = self.fixed_start_m / self.sc.unit_m
        return cons + [x[0] == p[0], y[0] == p[1], self.omega.cvxpy_constraint(x[1:], y[1:], self.sc.unit_m, self.settings.margin)]

    def _motion_constraints(self, x: cp.Variable, y: cp.Variable, step: float) -> list[cp.Constraint]:
        """With ``max_acceleration_mps2`` (CONTRACT section 6): the commanded spline's pose velocities and middle
        hodograph control points within delta V (the convex hull bound of |p'| at every time) and its pose
        accelerations within delta^2 A (exact), second-order cones over whole arrays of the dense N x N maps
        (``nlp.problem.spline_rows_matrix``, at delta = 1 in the scaled unit); none for the linear model."""
        if not self.model.spline:
            return []
        n = self.model.num_slots
        g = spline_rows_matrix(n)
        gv, ga = g[:2 * n], g[2 * n:]
        accel = self.model.slot_s**2 * self.model.max_acceleration_mps2 / self.sc.unit_m * (1.0 - self.settings.margin)
        return [cp.norm(cp.vstack([gv @ x, gv @ y]), 2, axis=0) <= step,
                cp.norm(cp.vstack([ga @ x, ga @ y]), 2, axis=0) <= accel]

    def trajectory_m(self, x_value: np.ndarray, y_value: np.ndarray) -> np.ndarray:
        """A solver's (x, y) in metres, (N, 2); a fixed start is set exactly (the solver meets it to its tolerance)."""
        xy = np.column_stack((x_value, y_value)) * self.sc.unit_m
        if self.fixed_start_m is not None:
            xy[0] = self.fixed_start_m
        return xy

    def rows(self, targets_m: np.ndarray, start_slot: np.ndarray, target_index: np.ndarray) -> sg.CrbRows:
        return sg.crb_rows(self.model.num_slots, self.model.localization_slots, np.asarray(targets_m, float) / self.sc.unit_m,
                           start_slot, target_index)

    def crb_expression(self, ops: sg.CvxpyOps, rows: sg.CrbRows, xy_r_m: np.ndarray, x, y) -> cp.Expression:
        """The normalised CRB rows (value ``Phi_r/xi - 1`` at r, minus the margin)."""
        k = sg.crb_coeffs(self.sc, rows, np.asarray(xy_r_m, float) / self.sc.unit_m, self.settings.psi_floor)
        xi = self.model.crb_max_m2 / self.sc.unit_m**2
        return sg.crb_row_values(ops, self.sc, rows, k, x, y, xi, xi * (1.0 - self.settings.margin) / self.robust_factor(rows, xy_r_m))

    def robust_factor(self, rows: sg.CrbRows, xy_r_m: np.ndarray):
        """With a tracking tolerance eps, per row ``1 + eps sum_n |grad_{q_n} Phi| / Phi`` at the linearisation point
        (the first-order worst case over the echo positions within eps, as the NLP's robust rows): each row plans
        against xi over it, fixed within one subproblem. 1.0 without a tolerance."""
        eps = self.model.tracking_tolerance_m
        if eps <= 0.0:
            return 1.0
        from uav_isac_ros.certificate.robust import position_slopes
        from uav_isac_ros.certificate.terms import window_positions

        q = window_positions(self.model, np.asarray(xy_r_m, float), np.asarray(rows.start_slot, int))
        targets_m = np.asarray(rows.targets, float)[np.asarray(rows.target, int)] * self.sc.unit_m  # each row's point
        phi, slopes = position_slopes(self.model, q, targets_m)
        with np.errstate(divide="ignore", invalid="ignore"):
            factor = 1.0 + eps * np.linalg.norm(slopes, axis=-1).sum(1) / phi
        return np.where(np.isfinite(factor) & (factor >= 1.0), factor, 1.0)

    def _solve(self, prob: cp.Problem, time_limit_s: float | None) -> tuple[str, float]:
        """Clarabel on ``prob``; a numerical failure is retried with the settings of ``CLARABEL_RETRIES``
        (measured: the paper's first (P2) at a 40 m disc, 750 CRB rows, fails with the defaults and solves
        with a larger static regularization), within what is left of the time limit."""
        t0 = time.perf_counter()
        status = ""
        for extra in ({},) + CLARABEL_RETRIES:
            opts = dict(extra)
            if time_limit_s is not None:
                opts["time_limit"] = max(float(time_limit_s) - (time.perf_counter() - t0), 0.05)
            try:
                with warnings.catch_warnings():
                    # "optimal_inaccurate" is handled (recorded per iteration; the exact check decides)
                    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                    # warm_start=False: CVXPY would otherwise reuse the Clarabel solver through
                    # ``update()`` for a re-solved parametrized problem, which returned wrong
                    # solutions here (tau above the exact objective) after a parameter change.
                    prob.solve(solver=cp.CLARABEL, warm_start=False, **opts)
                return prob.status, time.perf_counter() - t0
            except cp.error.SolverError as exc:  # numerical failure: try the next settings
                status = f"solver_error: {exc}" + (f" (also with {extra})" if extra else "")
            except ValueError as exc:  # non-finite problem data: no settings help
                return f"solver_error: {exc}", time.perf_counter() - t0
            if time_limit_s is not None and time.perf_counter() - t0 >= time_limit_s:
                break
        return status, time.perf_counter() - t0

    # -- problems -------------------------------------------------------------------------------
    def solve_p2(self, xy_r_m: np.ndarray, a_r: np.ndarray, rows: sg.CrbRows | None, time_limit_s: float | None = None) -> SubproblemResult:
        """(P2) at the local point (xy_r, a_r): returns the maximizer in metres and shares.

        Without CRB windows the problem is a compiled-once DPP problem whose
        coefficients are parameters; with windows it is built for them.
        """
        t0 = time.perf_counter()
        if rows is None or rows.size == 0:
            return self._solve_comm(xy_r_m, a_r, time_limit_s)
        n, k = a_r.shape
        x, y = cp.Variable(n), cp.Variable(n)
        a = cp.Variable((n, k), nonneg=True)
        tau = cp.Variable()
        coeffs = sg.objective_coeffs(self.sc, self.users, np.asarray(xy_r_m) / self.sc.unit_m, a_r, self.settings.a_floor)
        ops = sg.CvxpyOps()
        f = sg.objective_terms(ops, self.sc, self.users, x, y, a, coeffs)
        cons = self._trajectory_constraints(x, y) + [cp.sum(a, axis=1) == 1, cp.sum(f, axis=0) >= tau,
                                                     self.crb_expression(ops, rows, xy_r_m, x, y) <= 0]
        prob = cp.Problem(cp.Maximize(tau), cons + ops.constraints)
        build = time.perf_counter() - t0
        status, solve_s = self._solve(prob, time_limit_s)
        ok = status in ACCEPTED_STATUSES and x.value is not None
        xy = self.trajectory_m(x.value, y.value) if ok else None
        sched = None
        if ok:
            sched = to_simplex(a.value)
        return SubproblemResult(status, xy, sched, float(tau.value) if ok else np.nan, solve_s, build, rows.size)

    def _solve_comm(self, xy_r_m: np.ndarray, a_r: np.ndarray, time_limit_s: float | None) -> SubproblemResult:
        t0 = time.perf_counter()
        if self._comm is None:
            self._comm = _CommProblem(self, *a_r.shape)
        c = self._comm
        coeffs = sg.objective_coeffs(self.sc, self.users, np.asarray(xy_r_m) / self.sc.unit_m, a_r, self.settings.a_floor)
        c.quad_a.value, c.quad_t.value, c.lin.value = coeffs.quad_a, coeffs.quad_t, coeffs.lin
        build = time.perf_counter() - t0
        status, solve_s = self._solve(c.prob, time_limit_s)
        ok = status in ACCEPTED_STATUSES and c.x.value is not None
        if not ok:
            return SubproblemResult(status, None, None, np.nan, solve_s, build, 0)
        sched = to_simplex(c.a.value)
        return SubproblemResult(status, self.trajectory_m(c.x.value, c.y.value), sched, float(c.tau.value),
                                solve_s, build, 0)

    def project(self, xy_m: np.ndarray) -> Optional[np.ndarray]:
        """The nearest trajectory (least squares) that meets the speed limit and stays in Omega."""
        if self._proj is None:
            self._proj = _Projection(self)
        p = self._proj
        p.px.value, p.py.value = xy_m[:, 0] / self.sc.unit_m, xy_m[:, 1] / self.sc.unit_m
        status, _ = self._solve(p.prob, None)
        if status not in ACCEPTED_STATUSES or p.x.value is None:
            return None
        return self.trajectory_m(p.x.value, p.y.value)

    def solve_p4(self, xy_r_m: np.ndarray, rows: sg.CrbRows, time_limit_s: float | None = None) -> SubproblemResult:
        """(P4): minimize the largest normalised CRB row over speed and Omega."""
        t0 = time.perf_counter()
        n = self.model.num_slots
        x, y = cp.Variable(n), cp.Variable(n)
        tau = cp.Variable()
        ops = sg.CvxpyOps()
        cons = self._trajectory_constraints(x, y) + [self.crb_expression(ops, rows, xy_r_m, x, y) <= tau]
        prob = cp.Problem(cp.Minimize(tau), cons + ops.constraints)
        build = time.perf_counter() - t0
        status, solve_s = self._solve(prob, time_limit_s)
        ok = status in ACCEPTED_STATUSES and x.value is not None
        xy = self.trajectory_m(x.value, y.value) if ok else None
        return SubproblemResult(status, xy, None, float(tau.value) if ok else np.nan, solve_s, build, rows.size)


class _CommProblem:
    """(P2) without CRB windows, compiled once: the objective coefficients are parameters (DPP)."""

    def __init__(self, sub: Subproblem, n: int, k: int):
        self.x, self.y = cp.Variable(n), cp.Variable(n)
        self.a = cp.Variable((n, k), nonneg=True)
        self.tau = cp.Variable()
        self.quad_a = cp.Parameter((n, k), nonneg=True)
        self.quad_t = cp.Parameter((n, k), nonneg=True)
        self.lin = cp.Parameter((n, k))
        ops = sg.CvxpyOps()
        f = sg.objective_terms(ops, sub.sc, sub.users, self.x, self.y, self.a, sg.ObjectiveCoeffs(self.quad_a, self.quad_t, self.lin))
        cons = sub._trajectory_constraints(self.x, self.y) + [cp.sum(self.a, axis=1) == 1, cp.sum(f, axis=0) >= self.tau]
        self.prob = cp.Problem(cp.Maximize(self.tau), cons + ops.constraints)


class _Projection:
    """Least-squares projection onto the speed limit and Omega, compiled once (DPP)."""

    def __init__(self, sub: Subproblem):
        n = sub.model.num_slots
        self.x, self.y = cp.Variable(n), cp.Variable(n)
        self.px, self.py = cp.Parameter(n), cp.Parameter(n)
        self.prob = cp.Problem(cp.Minimize(cp.sum_squares(self.x - self.px) + cp.sum_squares(self.y - self.py)),
                               sub._trajectory_constraints(self.x, self.y))
