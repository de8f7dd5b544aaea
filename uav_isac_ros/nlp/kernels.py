"""Small SX kernels of (OP): one slot's throughput terms and one CRB row, with exact derivatives.

The NLP (``problem.py``) evaluates every kernel on whole arrays (``Function.map``) and
assembles the sparse Jacobian and Hessian of the Lagrangian from the kernels' derivatives,
so that building a solver costs milliseconds whatever the number of rows, and an IPOPT
iteration evaluates each row's second derivatives once. All lengths are in the scaled unit.

* ``slot``: ``c_k = delta a_k log2(1 + g0/(|q - w_k|^2 + H^2)) / t_ref`` for one slot q and
  its shares a (K users), ``eq:op_obj``.
* ``linear`` row: ``log Phi - log xi = log(Theta_a + Theta_b) - log(Theta_a Theta_b - Theta_c^2) - log xi``
  at the point ``s = o + B q_w`` (``eq:crb_a`` to ``eq:crb``; the point moves with the window,
  ``tracking.py``). The log form is scaled alike far from and near the limit.
* ``arc`` row: the same at ``s = c + rho (cos theta, sin theta)``, ``theta = theta_0 + b . q_w``.

Derivative outputs: the gradient in the kernel's own variables, and lambda times the upper
triangle (row-major, diagonal included) of the Hessian.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class Kernel:
    value: ca.Function  # (vars, params...) -> value(s)
    jacobian: ca.Function  # -> gradient / Jacobian entries
    hessian: ca.Function  # (vars, params..., lam) -> lam-weighted upper-triangle Hessian entries
    num_vars: int


def triu_indices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row-major upper triangle (diagonal included) of an n x n matrix."""
    return np.triu_indices(n)


def _upper(h: ca.SX) -> ca.SX:
    i, j = triu_indices(h.shape[0])
    return ca.vertcat(*[h[int(a), int(b)] for a, b in zip(i, j)])


def _fim(qw: ca.SX, sx, sy, alt, eta, window: int):
    u, v = qw[:window] - sx, qw[window:] - sy
    t = u * u + v * v + alt**2
    w = eta / t**3 + 8.0 / t**2
    a, b, c = ca.sum1(w * u * u), ca.sum1(w * v * v), ca.sum1(w * u * v)
    return a + b, a * b - c * c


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


def _row_kernel(name: str, window: int, point) -> Kernel:
    qw = ca.SX.sym("qw", 2 * window)
    prm = ca.SX.sym("prm", point.width(window))
    alt, eta, xi, lam = (ca.SX.sym(n) for n in ("alt", "eta", "xi", "lam"))
    sx, sy = point.position(qw, prm, window)
    tr, det = _fim(qw, sx, sy, alt, eta, window)
    val = ca.log(tr) - ca.log(det) - ca.log(xi)
    grad = ca.gradient(val, qw)
    hess = _upper(ca.hessian(lam * val, qw)[0])
    params = [prm, alt, eta, xi]
    return Kernel(ca.Function(f"{name}_value", [qw] + params, [val]),
                  ca.Function(f"{name}_jac", [qw] + params, [grad]),
                  ca.Function(f"{name}_hess", [qw] + params + [lam], [hess]), 2 * window)


class LinearPoint:
    """s = o + B q_w; parameters o (2), B (2 x 2L, the x row then the y row)."""

    @staticmethod
    def width(window: int) -> int:
        return 2 + 4 * window

    @staticmethod
    def position(qw, prm, window: int):
        two_l = 2 * window
        return prm[0] + ca.dot(prm[2:2 + two_l], qw), prm[1] + ca.dot(prm[2 + two_l:2 + 2 * two_l], qw)


class ArcPoint:
    """s = c + rho (cos theta, sin theta), theta = theta_0 + b . q_w; parameters c (2), rho, theta_0, b (2L)."""

    @staticmethod
    def width(window: int) -> int:
        return 4 + 2 * window

    @staticmethod
    def position(qw, prm, window: int):
        th = prm[3] + ca.dot(prm[4:4 + 2 * window], qw)
        return prm[0] + prm[2] * ca.cos(th), prm[1] + prm[2] * ca.sin(th)


@lru_cache(maxsize=16)
def linear_row_kernel(window: int) -> Kernel:
    return _row_kernel("linear_row", window, LinearPoint)


@lru_cache(maxsize=16)
def arc_row_kernel(window: int) -> Kernel:
    return _row_kernel("arc_row", window, ArcPoint)
