"""Small SX kernels of (OP): one slot's throughput terms and one CRB row, with exact derivatives.

The NLP (``problem.py``) evaluates every kernel on whole arrays (``Function.map``) and
assembles the sparse Jacobian and Hessian of the Lagrangian from the kernels' derivatives,
so that building a solver costs milliseconds whatever the number of rows, and an IPOPT
iteration evaluates each row's second derivatives once. All lengths are in the scaled unit.

* ``slot``: ``c_k = delta a_k log2(1 + g0/(|q - w_k|^2 + H^2)) / t_ref`` for one slot q and
  its shares a (K users), ``eq:op_obj``.
* ``linear`` row: ``log Phi - log xi = log(Theta_a + Theta_b) - log(Theta_a Theta_b - Theta_c^2) - log xi``
  at the point ``s = o + B q_w`` (``eq:crb_a`` to ``eq:crb``; the point moves with the window,
  ``maxima_motion.py``). The log form is scaled alike far from and near the limit.
* ``arc`` row: the same at ``s = c + rho (cos theta, sin theta)``, ``theta = theta_0 + b . q_w``.

Derivative outputs: the gradient in the kernel's own variables, and lambda times the upper
triangle (row-major, diagonal included) of the Hessian. ``Kernel.evaluators`` gives them as compiled C
when the machine has a C compiler (``native.py``), which is what the NLP evaluates.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from uav_isac_ros.methods.nlp.native import NativeKernel


@dataclass(frozen=True)
class Kernel:
    value: ca.Function  # (vars, params...) -> value(s)
    jacobian: ca.Function  # -> gradient / Jacobian entries
    hessian: ca.Function  # (vars, params..., lam) -> lam-weighted upper-triangle Hessian entries
    num_vars: int
    native: NativeKernel = field(init=False, compare=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "native", NativeKernel((self.jacobian, self.hessian)))

    def evaluators(self) -> tuple[ca.Function, ca.Function, ca.Function]:
        """(value, jacobian, hessian): the derivatives as compiled C once the kernel's library is built
        (``native.py``: the same results bit for bit), else the SX functions above. The value stays SX: CasADi
        differentiates the constraints' graph when it builds the IPOPT interface (it never evaluates that
        derivative: the NLP hands IPOPT its own ``jac_g`` and ``hess_lag``), and a compiled function has no
        derivatives."""
        jacobian, hessian = self.native.functions()
        return self.value, jacobian, hessian


def triu_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row-major upper triangle (diagonal included) of an n x n matrix."""
    return np.triu_indices(n)


def _upper(h: ca.SX) -> ca.SX:
    i, j = triu_indices(h.shape[0])
    return ca.vertcat(*[h[int(a), int(b)] for a, b in zip(i, j)])


def _fim(qw: ca.SX, sx, sy, alt, eta, window: int):
    """Trace and determinant of the FIM; the determinant in the Cauchy-Binet form
    ``sum_{i<j} w_i w_j (u_i v_j - u_j v_i)^2`` (non-negative terms: no cancellation, never below 0)."""
    u, v = qw[:window] - sx, qw[window:] - sy
    t = u * u + v * v + alt**2
    w = eta / t**3 + 8.0 / t**2
    i, j = np.triu_indices(window, 1)
    i, j = i.tolist(), j.tolist()
    cross = u[i] * v[j] - u[j] * v[i]
    return ca.sum1(w * (u * u + v * v)), ca.sum1(w[i] * w[j] * cross * cross)


@lru_cache(maxsize=16)
def slot_kernel(num_users: int) -> Kernel:
    """Per slot: variables (x, y, a_1..a_K); value c (K); Jacobian entries (dc/dx, dc/dy, dc_k/da_k)
    (3K); Hessian entries of sum_k lam_k c_k: (xx, xy, yy, x a_k (K), y a_k (K))."""
    k = num_users
    v = ca.SX.sym("v", 2 + k)
    users = ca.SX.sym("users", 2 * k)  # x_1..x_K, y_1..y_K
    g0, alt, slot_s, t_ref = (ca.SX.sym(n) for n in ("g0", "alt", "slot_s", "t_ref"))
    lam = ca.SX.sym("lam", k)
    d2 = (v[0] - users[:k]) ** 2 + (v[1] - users[k:]) ** 2 + alt**2
    rate = ca.log1p(g0 / d2) / math.log(2.0)
    c = slot_s * v[2:] * rate / t_ref
    jac = ca.jacobian(c, v)
    jac_out = ca.vertcat(jac[:, 0], jac[:, 1], ca.diag(jac[:, 2:]))
    h = ca.hessian(ca.dot(lam, c), v)[0]
    hess_out = ca.vertcat(h[0, 0], h[0, 1], h[1, 1], h[0, 2:].T, h[1, 2:].T)
    params = [users, g0, alt, slot_s, t_ref]
    return Kernel(ca.Function("slot_value", [v] + params, [c]),
                  ca.Function("slot_jac", [v] + params, [jac_out]),
                  ca.Function("slot_hess", [v] + params + [lam], [hess_out]), 2 + k)


ROBUST_NORM_FLOOR = 1e-12  # sqrt(|g_n|^2 + floor^2): the robust row stays smooth where a slot's slope vanishes


@lru_cache(maxsize=16)
def _crb_core(window: int, robust: bool = False) -> ca.Function:
    """f(xi) = log trace J - log det J in the window's offsets xi = (u_1..u_L, v_1..v_L) from the
    target, with its gradient and Hessian (the chain rule to q_w is done per row kind below).

    ``robust`` (a tracking tolerance eps, CONTRACT section 5; eps is the core's last input): the first-order worst
    case over every echo position within eps of its pose, ``log(Phi + eps sum_n |dPhi/dq_n|) = f + log(1 + eps
    sum_n |grad_n f|)`` (dPhi = Phi df; moving q_n at a fixed target moves its offset alike). The exact check
    proves the whole set (``certificate/robust.py``); this row is what the NLP plans against."""
    xi = ca.SX.sym("xi", 2 * window)
    alt, eta = ca.SX.sym("alt"), ca.SX.sym("eta")
    tr, det = _fim(xi, 0.0, 0.0, alt, eta, window)
    f = ca.log(tr) - ca.log(det)
    inputs = [xi, alt, eta]
    if robust:
        eps = ca.SX.sym("eps")
        g0 = ca.gradient(f, xi)
        norms = ca.sqrt(g0[:window] ** 2 + g0[window:] ** 2 + ROBUST_NORM_FLOOR**2)
        f = f + ca.log1p(eps * ca.sum1(norms))
        inputs.append(eps)
    h, g = ca.hessian(f, xi)
    return ca.Function("crb_core_robust" if robust else "crb_core", inputs, [f, g, h])


def _row_kernel(name: str, window: int, point, robust: bool = False) -> Kernel:
    """A CRB row's value ``f(xi(q_w)) - log xi_lim`` and its derivatives in q_w by the chain rule.

    The offsets move with the target point, which moves with the window: J = d xi/d q_w =
    I - U V^T with U = [1_L 0; 0 1_L] (every offset shifts with the point) and V (2L x 2) from
    the row kind (``point.offsets``). So the gradient is ``g - V (U^T g)`` and the Hessian
    ``H - V P - P^T V^T + V (P U) V^T`` with P = U^T H (block sums), plus the kind's
    second-order term: a few hundred operations on top of the core's H, not a dense product."""
    qw = ca.SX.sym("qw", 2 * window)
    prm = ca.SX.sym("prm", point.width(window))
    alt, eta, xi_lim, lam = (ca.SX.sym(n) for n in ("alt", "eta", "xi", "lam"))
    off, v, curv = point.offsets(qw, prm, window)  # xi (2L), V (2L x 2), second-order term (callable)
    eps = ca.SX.sym("eps")
    f, g, h = _crb_core(window, robust)(off, alt, eta, eps) if robust else _crb_core(window)(off, alt, eta)
    val = f - ca.log(xi_lim)
    ut = lambda m: ca.vertcat(ca.sum1(m[:window, :]), ca.sum1(m[window:, :]))  # noqa: E731 (U^T m)
    grad = g - ca.mtimes(v, ut(g))
    p_ = ut(h)  # (2, 2L)
    q_ = ut(p_.T)  # (2, 2): P U (H symmetric)
    hess = _upper(lam * (h - ca.mtimes(v, p_) - ca.mtimes(p_.T, v.T) + ca.mtimes([v, q_, v.T]) + curv(g)))
    params = [prm, alt, eta, xi_lim] + ([eps] if robust else [])
    return Kernel(ca.Function(f"{name}_value", [qw] + params, [val]),
                  ca.Function(f"{name}_jac", [qw] + params, [grad]),
                  ca.Function(f"{name}_hess", [qw] + params + [lam], [hess]), 2 * window)


class LinearPoint:
    """s = o + B q_w; parameters o (2), B (2 x 2L, the x row then the y row)."""

    @staticmethod
    def width(window: int) -> int:
        return 2 + 4 * window

    @staticmethod
    def offsets(qw, prm, window: int):
        """xi = q_w - (s_x 1, s_y 1); V = B^T (the point's derivative); no second-order term."""
        two_l = 2 * window
        bx, by = prm[2:2 + two_l].T, prm[2 + two_l:2 + 2 * two_l].T  # (1, 2L) each
        sx, sy = prm[0] + ca.mtimes(bx, qw), prm[1] + ca.mtimes(by, qw)
        off = qw - ca.vertcat(ca.repmat(sx, window, 1), ca.repmat(sy, window, 1))
        return off, ca.horzcat(bx.T, by.T), lambda g: ca.SX.zeros(two_l, two_l)


class ArcPoint:
    """s = c + rho (cos theta, sin theta), theta = theta_0 + b . q_w; parameters c (2), rho, theta_0, b (2L)."""

    @staticmethod
    def width(window: int) -> int:
        return 4 + 2 * window

    @staticmethod
    def offsets(qw, prm, window: int):
        """xi = q_w - (c + rho e(theta)) per slot; ds/dq_w = rho (-sin th, cos th) b, so V = b^T rho (-sin, cos);
        the second-order term is (rho cos th sum g_u + rho sin th sum g_v) b b^T."""
        two_l = 2 * window
        b = prm[4:4 + two_l].T  # (1, 2L)
        th = prm[3] + ca.mtimes(b, qw)
        c, s = ca.cos(th), ca.sin(th)
        sx, sy = prm[0] + prm[2] * c, prm[1] + prm[2] * s
        off = qw - ca.vertcat(ca.repmat(sx, window, 1), ca.repmat(sy, window, 1))
        v = ca.mtimes(b.T, ca.horzcat(-prm[2] * s, prm[2] * c))  # (2L, 2)
        curv = lambda g: prm[2] * (c * ca.sum1(g[:window]) + s * ca.sum1(g[window:])) * ca.mtimes(b.T, b)  # noqa: E731
        return off, v, curv


@lru_cache(maxsize=16)
def linear_row_kernel(window: int, robust: bool = False) -> Kernel:
    """``robust``: the row's last parameter is the tracking tolerance eps (scaled unit), ``_crb_core``."""
    return _row_kernel("linear_row_robust" if robust else "linear_row", window, LinearPoint, robust)


@lru_cache(maxsize=16)
def arc_row_kernel(window: int, robust: bool = False) -> Kernel:
    return _row_kernel("arc_row_robust" if robust else "arc_row", window, ArcPoint, robust)
