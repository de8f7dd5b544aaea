"""(OP) of Section II as one smooth NLP for IPOPT, with exact sparse derivatives.

Variables, in the length unit of ``surrogates.Scaled`` (0.4 d0_bar) so positions are O(1):
trajectory X, Y (N each), shares A (N x K, row-major), the normalised min throughput tau and
an elastic slack rho_r >= 0 per CRB row. With t_ref a throughput scale and w a penalty::

    max tau - w sum_r rho_r
    s.t. sum_n a_{n,k} delta log2(1 + g0/d_{n,k}^2) / t_ref - tau >= 0   for every user k   (eq:op_obj)
         sum_k a_{n,k} = 1, 0 <= a <= 1                                                    (eq:op_a)
         |q_{n+1} - q_n|^2 / (delta V)^2 <= 1 (cyclic)                                     (eq:speed)
         |q_n - c_j|^2 / r_j^2 <= 1 for every disc of Omega                                 (Lemma 1)
         |v_n|^2, |c1_n|^2 <= (delta V)^2, |M_n|^2 <= (delta^2 A)^2 (spline only, CONTRACT 6)
         log(Theta_a + Theta_b) - log(det J) - log xi' <= rho_r at each CRB row r          (eq:crb)

The CRB row is ``log Phi <= log xi' + rho_r``: the log keeps rows scaled alike far from and
near the limit (the conditioning note of ERRATA), det J is taken in its Cauchy-Binet form
(``kernels._fim``: a sum of non-negative terms), and the slacks keep the NLP feasible from a
start that violates the CRB (the l1 elastic mode: an exact penalty, every rho_r = 0 at a
solution of (OP) once w exceeds the rows' multipliers). ``xi' = xi (1 - margin)``. A row's point moves
with its window (``kernels.LinearPoint``, ``kernels.ArcPoint``, ``maxima_motion.py``).

The graph is MX: every term is a ``map`` of a small SX kernel over whole arrays of slots or
rows (``kernels.py``); the Jacobian of the constraints and the upper triangle of the
Hessian of the Lagrangian are assembled from the kernels' derivatives with constant sparse
scatter matrices and handed to IPOPT (``jac_g``, ``hess_lag``). Building a solver for a new
set of rows costs milliseconds, so each exchange round builds exactly the rows it needs.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Optional

import casadi as ca
import numpy as np

from uav_isac_ros.model.spline_limits import spline_rows_matrix
from uav_isac_ros.methods.nlp.kernels import ArcPoint, LinearPoint, arc_row_kernel, linear_row_kernel, slot_kernel, triu_indices

STEP_MARGIN = 1e-6  # relative shrink of speed and Omega (the exact check has no tolerance)
SCALARS = ("t_ref", "xi", "g0", "altitude", "eta", "slot_s", "step", "penalty", "tracking_tolerance")


@dataclass(frozen=True)
class Layout:
    """Sizes and offsets of one NLP: N slots, K users, window L, J discs, and its rows."""

    n: int
    k: int
    window: int
    discs: int
    linear_slots: tuple[int, ...]  # start slot of each linear row
    arc_slots: tuple[int, ...]
    robust: bool = False  # CRB rows for a tracking tolerance eps > 0 (``kernels._crb_core``)
    spline: bool = False  # the spline's speed and acceleration rows (``max_acceleration_mps2``, CONTRACT section 6)

    # variables
    @property
    def x(self) -> slice:
        return slice(0, self.n)

    @property
    def y(self) -> slice:
        return slice(self.n, 2 * self.n)

    @property
    def a(self) -> slice:
        return slice(2 * self.n, 2 * self.n + self.n * self.k)

    @property
    def tau(self) -> int:
        return 2 * self.n + self.n * self.k

    @property
    def num_rows(self) -> int:
        return len(self.linear_slots) + len(self.arc_slots)

    @property
    def rho(self) -> slice:  # one slack per CRB row, in the order of the rows (linear, then arc)
        return slice(self.tau + 1, self.tau + 1 + self.num_rows)

    @property
    def num_fixed_variables(self) -> int:
        """Trajectory, shares and tau: the variables every layout of the same scenario shares."""
        return self.tau + 1

    @property
    def num_variables(self) -> int:
        return self.rho.stop

    # constraints
    @property
    def g_throughput(self) -> slice:
        return slice(0, self.k)

    @property
    def g_simplex(self) -> slice:
        return slice(self.k, self.k + self.n)

    @property
    def g_speed(self) -> slice:
        return slice(self.g_simplex.stop, self.g_simplex.stop + self.n)

    @property
    def g_motion(self) -> slice:  # the spline's rows: pose velocities v (N), middle hodograph points c1 (N), M (N)
        return slice(self.g_speed.stop, self.g_speed.stop + (3 * self.n if self.spline else 0))

    @property
    def g_omega(self) -> slice:  # (N, J) row-major
        return slice(self.g_motion.stop, self.g_motion.stop + self.n * self.discs)

    @property
    def g_linear(self) -> slice:
        return slice(self.g_omega.stop, self.g_omega.stop + len(self.linear_slots))

    @property
    def g_arc(self) -> slice:
        return slice(self.g_linear.stop, self.g_linear.stop + len(self.arc_slots))

    @property
    def num_constraints(self) -> int:
        return self.g_arc.stop

    # parameters: scalars; users (x_1..x_K, y_1..y_K); discs (cx, cy, r, each J); rows (one row of widths each)
    @property
    def p_scalars(self) -> slice:
        return slice(0, len(SCALARS))

    @property
    def p_users(self) -> slice:
        return slice(self.p_scalars.stop, self.p_scalars.stop + 2 * self.k)

    @property
    def p_discs(self) -> slice:
        return slice(self.p_users.stop, self.p_users.stop + 3 * self.discs)

    @property
    def p_linear(self) -> slice:
        o = self.p_discs.stop
        return slice(o, o + LinearPoint.width(self.window) * len(self.linear_slots))

    @property
    def p_arc(self) -> slice:
        o = self.p_linear.stop
        return slice(o, o + ArcPoint.width(self.window) * len(self.arc_slots))

    @property
    def p_motion(self) -> slice:  # delta^2 A in the scaled unit (spline only): the acceleration rows' scale
        return slice(self.p_arc.stop, self.p_arc.stop + (1 if self.spline else 0))

    @property
    def num_parameters(self) -> int:
        return self.p_motion.stop

    def window_columns(self, slots: tuple[int, ...]) -> np.ndarray:
        """Variable indices [x of the L window slots, y of them] of each row, (R, 2L)."""
        w = (np.asarray(slots, int)[:, None] + np.arange(self.window)) % self.n
        return np.concatenate((w, self.n + w), axis=1)


class _Assembler:
    """Collects (row, column, MX values) triplets and returns the sparse MX matrix they add up to."""

    def __init__(self, shape: tuple[int, int], upper: bool = False):
        self.shape, self.upper = shape, upper
        self.rows: list[np.ndarray] = []
        self.cols: list[np.ndarray] = []
        self.values: list[ca.MX] = []

    def add(self, rows, cols, values: ca.MX) -> None:
        r, c = (m.ravel() for m in np.broadcast_arrays(np.asarray(rows, int), np.asarray(cols, int)))
        if r.size == 0:
            return
        if self.upper:  # the upper triangle: (min, max)
            r, c = np.minimum(r, c), np.maximum(r, c)
        self.rows.append(r)
        self.cols.append(c)
        self.values.append(ca.vec(values.T))  # row-major, as numpy's ravel of rows and cols

    def matrix(self) -> ca.MX:
        r, c = np.concatenate(self.rows), np.concatenate(self.cols)
        key = c * self.shape[0] + r  # column-major order, as CasADi stores nonzeros
        uniq, inv = np.unique(key, return_inverse=True)
        sparsity = ca.Sparsity.triplet(self.shape[0], self.shape[1], (uniq % self.shape[0]).tolist(),
                                       (uniq // self.shape[0]).tolist())
        values = ca.vertcat(*self.values)
        if uniq.size < r.size:  # duplicates add up: entry i into nonzero inv[i], a 0/1 matrix with one 1 per column
            scatter = ca.DM(ca.Sparsity(uniq.size, r.size, np.arange(r.size + 1).tolist(), inv.tolist()), 1.0)
            nz = ca.mtimes(scatter, values)
        else:
            nz = values[np.argsort(inv, kind="stable").tolist()]
        return ca.MX(sparsity, nz)


def _motion_rows(lay: Layout, x: ca.MX, y: ca.MX, step: ca.MX, accel_step: ca.MX, lam: ca.MX, g_blocks: list,
                 jac: "_Assembler", hess: "_Assembler") -> None:
    """The spline's 3N rows ``w_r (|G_r x|^2 + |G_r y|^2) <= 1`` (``model.spline_limits.spline_rows_matrix``: the pose
    velocities, middle hodograph control points and pose accelerations at delta = 1; w = 1/step^2 for the
    2N velocity rows, 1/(delta^2 A)^2 for the N acceleration rows), smooth squared norms as the speed rows;
    the Jacobian ``2 w_r (G_r x) G_r`` and the Hessian ``2 G^T diag(lam w) G`` (x-x and y-y) are dense."""
    n = lay.n
    g = spline_rows_matrix(n)
    gm = ca.DM(g)
    w = ca.vertcat(ca.repmat(1.0 / step**2, 2 * n, 1), ca.repmat(1.0 / accel_step**2, n, 1))  # (3N, 1)
    gx, gy = ca.mtimes(gm, x), ca.mtimes(gm, y)
    g_blocks.append(w * (gx * gx + gy * gy))
    rows = lay.g_motion.start + np.arange(3 * n)[:, None] + np.zeros((1, n), int)  # (3N, N)
    cols = np.arange(n)[None, :] + np.zeros((3 * n, 1), int)
    jac.add(rows, cols, ca.repmat(2 * w * gx, 1, n) * gm)
    jac.add(rows, n + cols, ca.repmat(2 * w * gy, 1, n) * gm)
    hm = 2 * ca.mtimes(gm.T, ca.mtimes(ca.diag(lam * w), gm))  # (N, N), the same for x and y
    iu, ju = np.triu_indices(n)
    upper = ca.vec(hm)[(ju * n + iu).tolist()]  # column-major nonzeros of the upper triangle
    hess.add(iu, ju, upper)
    hess.add(n + iu, n + ju, upper)


class _Stop(ca.Callback):
    """IPOPT's iteration callback: 1 (stop) once ``should_stop()`` is true."""

    def __init__(self, lay: Layout):
        ca.Callback.__init__(self)
        self._lay = lay
        self.should_stop = lambda: False
        self.construct("nlp_stop_hook", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        size = {"f": 1, "x": self._lay.num_variables, "lam_x": self._lay.num_variables, "g": self._lay.num_constraints,
                "lam_g": self._lay.num_constraints, "lam_p": self._lay.num_parameters}.get(ca.nlpsol_out(i), 0)
        return ca.Sparsity.dense(size) if size else ca.Sparsity(0, 0)

    def eval(self, arg):
        return [1 if self.should_stop() else 0]


@dataclass
class Compiled:
    layout: Layout
    solver: ca.Function
    hook: _Stop
    build_s: float
    jac_g: Optional[ca.Function] = None  # (z, p) -> (g, dg/dz): what IPOPT is given (tests compare it with AD)
    hess_lag: Optional[ca.Function] = None  # (z, p, lam_f, lam_g) -> the upper triangle of the Lagrangian's Hessian


WARM_START_OPTIONS = {  # IPOPT started from a previous round's primal-dual point
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_bound_frac": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_frac": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_init": 1e-4,
}


def build(lay: Layout, max_iterations: int = 3000, warm_start: bool = False) -> Compiled:
    """The MX graph of (OP) with the layout's rows, its exact sparse derivatives, and the IPOPT solver
    (with ``warm_start``, IPOPT starts from the given multipliers: ``WARM_START_OPTIONS``)."""
    t0 = time.perf_counter()
    n, k, l, j = lay.n, lay.k, lay.window, lay.discs
    z = ca.MX.sym("z", lay.num_variables)
    p = ca.MX.sym("p", lay.num_parameters)
    lam_g = ca.MX.sym("lam_g", lay.num_constraints)
    lam_f = ca.MX.sym("lam_f")
    t_ref, xi, g0, alt, eta, slot_s, step, penalty, eps = (p[i] for i in range(len(SCALARS)))
    x, y, tau, rho = z[lay.x], z[lay.y], z[lay.tau], z[lay.rho]
    row_offset = 0  # the slack of the next row block
    a_kn = ca.reshape(z[lay.a], k, n)  # column n: the shares of slot n
    users = p[lay.p_users]
    discs = ca.reshape(p[lay.p_discs], j, 3)  # columns cx, cy, r

    jac = _Assembler((lay.num_constraints, lay.num_variables))
    hess = _Assembler((lay.num_variables, lay.num_variables), upper=True)
    g_blocks: list[ca.MX] = []
    slots = np.arange(n)
    ix, iy = slots, n + slots
    ia = 2 * n + slots[:, None] * k + np.arange(k)  # (N, K)

    # throughput (per slot kernel, mapped over the N slots)
    value, jacobian, hessian = slot_kernel(k).evaluators()
    v = ca.vertcat(x.T, y.T, a_kn)  # (2 + K, N)
    prm = (users, g0, alt, slot_s, t_ref)
    c = value.map(n)(v, *prm)  # (K, N)
    g_blocks.append(ca.sum2(c) - tau)
    jc = jacobian.map(n)(v, *prm)  # (3K, N): dc/dx, dc/dy, dc_k/da_k
    kk = np.arange(k)
    jac.add(np.repeat(kk[None, :], n, 0), ix[:, None], jc[:k, :].T)
    jac.add(np.repeat(kk[None, :], n, 0), iy[:, None], jc[k:2 * k, :].T)
    jac.add(np.repeat(kk[None, :], n, 0), ia, jc[2 * k:, :].T)
    jac.add(kk, lay.tau, ca.MX(-np.ones(k)))
    hc = hessian.map(n)(v, *prm, lam_g[lay.g_throughput])  # (3 + 2K, N)
    hess.add(ix, ix, hc[0, :])
    hess.add(ix, iy, hc[1, :])
    hess.add(iy, iy, hc[2, :])
    hess.add(np.repeat(ix[:, None], k, 1), ia, hc[3:3 + k, :].T)
    hess.add(np.repeat(iy[:, None], k, 1), ia, hc[3 + k:3 + 2 * k, :].T)

    # simplex
    g_blocks.append(ca.sum1(a_kn).T)
    jac.add(lay.g_simplex.start + np.repeat(slots[:, None], k, 1), ia, ca.MX(np.ones(n * k)))

    # speed (cyclic): |q_{n+1} - q_n|^2 / step^2
    nxt = (slots + 1) % n
    dx, dy = x[nxt.tolist()] - x, y[nxt.tolist()] - y
    g_blocks.append((dx * dx + dy * dy) / step**2)
    rs = lay.g_speed.start + slots
    jac.add(rs, ix, -2 * dx / step**2)
    jac.add(rs, ix[nxt], 2 * dx / step**2)
    jac.add(rs, iy, -2 * dy / step**2)
    jac.add(rs, iy[nxt], 2 * dy / step**2)
    lsp = 2 * lam_g[lay.g_speed] / step**2
    for i0, i1 in ((ix, ix[nxt]), (iy, iy[nxt])):
        hess.add(i0, i0, lsp)
        hess.add(i1, i1, lsp)
        hess.add(i0, i1, -lsp)

    if lay.spline:
        _motion_rows(lay, x, y, step, p[lay.p_motion][0], lam_g[lay.g_motion], g_blocks, jac, hess)

    # Omega: |q_n - c_j|^2 / r_j^2, rows (n, j) row-major
    ox = ca.repmat(x, 1, j) - ca.repmat(discs[:, 0].T, n, 1)  # (N, J)
    oy = ca.repmat(y, 1, j) - ca.repmat(discs[:, 1].T, n, 1)
    inv_r2 = ca.repmat((1.0 / discs[:, 2] ** 2).T, n, 1)
    g_blocks.append(ca.vec(((ox * ox + oy * oy) * inv_r2).T))
    ro = lay.g_omega.start + slots[:, None] * j + np.arange(j)  # (N, J)
    jac.add(ro, np.repeat(ix[:, None], j, 1), ca.vec((2 * ox * inv_r2).T))
    jac.add(ro, np.repeat(iy[:, None], j, 1), ca.vec((2 * oy * inv_r2).T))
    lom = ca.sum2(ca.reshape(lam_g[lay.g_omega], j, n).T * 2 * inv_r2)  # (N, 1)
    hess.add(ix, ix, lom)
    hess.add(iy, iy, lom)

    # CRB rows
    for rows_slots, kernel_of, point, p_slice, g_slice in (
            (lay.linear_slots, linear_row_kernel, LinearPoint, lay.p_linear, lay.g_linear),
            (lay.arc_slots, arc_row_kernel, ArcPoint, lay.p_arc, lay.g_arc)):
        r = len(rows_slots)
        if r == 0:
            continue
        value, jacobian, hessian = (kernel_of(l, True) if lay.robust else kernel_of(l)).evaluators()
        extra = [eps] if lay.robust else []
        cols = lay.window_columns(rows_slots)  # (R, 2L)
        qw = ca.reshape(z[cols.ravel().tolist()], 2 * l, r)  # column r: the row's window coordinates
        prm_r = ca.reshape(p[p_slice], point.width(l), r)
        g_blocks.append(value.map(r)(qw, prm_r, alt, eta, xi, *extra).T - rho[row_offset:row_offset + r])
        grow = g_slice.start + np.arange(r)
        jac.add(np.repeat(grow[:, None], 2 * l, 1), cols, jacobian.map(r)(qw, prm_r, alt, eta, xi, *extra).T)
        jac.add(grow, lay.rho.start + row_offset + np.arange(r), ca.MX(-np.ones(r)))
        row_offset += r
        iu, ju = triu_indices(2 * l)
        hr = hessian.map(r)(qw, prm_r, alt, eta, xi, *extra, lam_g[g_slice].T)  # (#triu, R)
        hess.add(cols[:, iu], cols[:, ju], hr.T)

    g = ca.vertcat(*g_blocks)
    jac_fun = ca.Function("op_jac_g", [z, p], [g, jac.matrix()], ["x", "p"], ["g", "jac_g_x"])
    hess_fun = ca.Function("op_hess_lag", [z, p, lam_f, lam_g], [hess.matrix()],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    hook = _Stop(lay)
    opts = {
        "jac_g": jac_fun,
        "hess_lag": hess_fun,
        "iteration_callback": hook,
        "print_time": False,
        "show_eval_warnings": False,  # NaN in a trial point is IPOPT's to handle (it cuts the step), not the user's
        "calc_lam_p": False,  # no multipliers of the parameters (and no warning when they cannot be computed)
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": max_iterations,
        "ipopt.tol": 1e-6,
        "ipopt.acceptable_tol": 1e-5,
        "ipopt.mu_strategy": "adaptive",
        # without a floor the adaptive barrier fell to 1e-11 mid-solve and MUMPS refactored with huge
        # fill-in (200 slots, 20 users: 0.4 s per iteration instead of 0.02 s)
        "ipopt.mu_min": 1e-7,
    }
    if warm_start:
        opts.update(WARM_START_OPTIONS)
    solver = ca.nlpsol("op", "ipopt", {"x": z, "p": p, "f": -tau + penalty * ca.sum1(rho), "g": g}, opts)
    return Compiled(lay, solver, hook, time.perf_counter() - t0, jac_fun, hess_fun)
