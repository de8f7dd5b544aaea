"""Convex bounds of Section IV, as whole-array expressions.

Every bound is written once, against a tiny operator namespace (``NUMPY`` or a
``CvxpyOps`` instance), so the numpy evaluator the tests compare with the exact formulas is
the very expression the solver receives. All lengths are in the scaled unit of
``Scaled`` (ERRATA, conditioning) and every term is normalised by its own value
at the local point r.

Objective (Section IV-A, ``eq:obj_app1`` and the mean inequality), per slot n and user k,
with ``t = d_n(w_k)^2``::

    a*delta*log2(1 + g0/t) >= -A1/(2*A3)*a^2 - A1*A3/2*t^2 + A2*a = f_{n,k}
    A1 = delta*g0/(ln2*t_r*(t_r + g0))          (ERRATA 1: divide by ln2)
    A2 = delta*log2(1 + g0/t_r) + A1*t_r,  A3 = max(a_r, a_floor)/t_r   (ERRATA 5)

CRB numerator (Section IV-B-1, ``eq:ab_app1``, ``eq:ab_app2``), per slot n and target s::

    eta/t^2 + 8/t - eta*H^2/t^3 - 8*H^2/t^2
      <= eta/phi^2 + 8/phi + B1*t + B2,    phi = tangent plane of t at r (phi > 0)

CRB denominator (Section IV-B-2, ``eq:crb_c_new`` to ``eq:crb_c_app3``), per pair
(n1, n2) of one window::

    h2(t1, t2)*psi >= -E4/2*(E1*t1 + E2*t2)^2 - psi_hat^2/(2*E4) + E3*psi_tilde
    E3 = h2(r) + E1*t1_r + E2*t2_r                         (ERRATA 2)
    psi_tilde = 4*h4(r)*h4~ - 2*h4(r)^2 + 4*h5(r)*h5~ - 2*h5(r)^2 - (h4 + h5)^2   (ERRATA 3)
    psi_hat = max(h4 - h5~, h5 - h4~)^2                    (Lemma 2, right)
    E4 = max(psi_r, psi_floor)/(E1*t1_r + E2*t2_r)         (ERRATA 5)

The CRB constraint of window (m, s), ``g1 - xi*g2 <= 0``, is divided by
``xi*det_r(m, s)`` so its value at r is ``Phi_r/xi - 1`` (ERRATA, conditioning).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from uav_isac_ros.model.crb import window_matrix
from uav_isac_ros.model.scaling import default_unit_m
from uav_isac_ros.model.system import Model


def _np_pow_neg(x, p):
    x = np.asarray(x, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(x > 0, np.abs(x) ** p, np.inf)


class NumpyOps:
    """Operators for evaluating a bound at given numbers."""

    square = staticmethod(np.square)
    inv_pos = staticmethod(lambda x: _np_pow_neg(x, -1.0))
    pow_m2 = staticmethod(lambda x: _np_pow_neg(x, -2.0))
    pow4_pos = staticmethod(lambda x: np.maximum(x, 0.0) ** 4)
    maximum = staticmethod(np.maximum)
    multiply = staticmethod(np.multiply)
    matmul = staticmethod(lambda a, x: a @ x)

    @staticmethod
    def sum_sq(*terms):
        return sum(np.square(t) for t in terms)

    @staticmethod
    def epi(x):
        return x


class CvxpyOps:
    """Operators for building a bound as a CVXPY expression.

    ``epi(f)`` returns a new variable v with the constraint ``v >= f`` (kept in
    ``constraints``). It is used only for convex pieces that every bound uses
    increasingly (h4, h5, and the squared distances t), so the epigraph is exact
    and each shared piece becomes one cone instead of one per use.
    """

    square = staticmethod(cp.square)
    inv_pos = staticmethod(cp.inv_pos)
    pow_m2 = staticmethod(lambda x: cp.power(x, -2))
    pow4_pos = staticmethod(lambda x: cp.power(cp.pos(x), 4))
    maximum = staticmethod(cp.maximum)
    multiply = staticmethod(cp.multiply)
    matmul = staticmethod(lambda a, x: cp.Constant(a) @ x)

    @staticmethod
    def sum_sq(*terms):
        """Elementwise sum of squares, as one rotated second-order cone per element
        (``square`` of each term would cost one cone per term)."""
        shape = terms[0].shape
        flat = [cp.vec(t, order="F") for t in terms] if len(shape) > 1 else list(terms)
        out = cp.quad_over_lin(cp.vstack(flat), 1.0, axis=0)
        return cp.reshape(out, shape, order="F") if len(shape) > 1 else out

    def __init__(self) -> None:
        self.constraints: list[cp.Constraint] = []

    def epi(self, expr):
        v = cp.Variable(expr.shape)
        self.constraints.append(v >= expr)
        return v


NUMPY = NumpyOps()


@dataclass(frozen=True)
class Scaled:
    """The model in a length unit ``unit_m`` (ERRATA 4: eta and g0 scale by 1/unit^2)."""

    unit_m: float
    altitude: float
    eta: float
    g0: float
    slot_s: float

    @classmethod
    def of(cls, model: Model, unit_m: float | None = None) -> "Scaled":
        u = float(unit_m if unit_m is not None else default_unit_m(model))
        return cls(u, model.altitude_m / u, model.eta_m2 / u**2, model.g0_m2 / u**2, model.slot_s)


# ----------------------------------------------------------------------------------------------
# objective


@dataclass(frozen=True)
class ObjectiveCoeffs:
    """Per (slot, user) coefficients of f = -quad_a*a^2 - quad_t*t^2 + lin*a (t in unit^2)."""

    quad_a: np.ndarray
    quad_t: np.ndarray
    lin: np.ndarray


def objective_coeffs(sc: Scaled, users: np.ndarray, xy_r: np.ndarray, a_r: np.ndarray, a_floor: float) -> ObjectiveCoeffs:
    """A1, A2, A3 of Section IV-A at the local point (ERRATA 1 and 5). Inputs in scaled units."""
    t_r = squared_distance(sc, xy_r, users)
    a1 = sc.slot_s * sc.g0 / (math.log(2.0) * t_r * (t_r + sc.g0))
    a2 = sc.slot_s * np.log2(1.0 + sc.g0 / t_r) + a1 * t_r
    a3 = np.maximum(a_r, a_floor) / t_r
    return ObjectiveCoeffs(quad_a=a1 / (2.0 * a3), quad_t=a1 * a3 / 2.0, lin=a2)


def squared_distance(sc: Scaled, xy: np.ndarray, points: np.ndarray) -> np.ndarray:
    d = np.asarray(xy, float)[:, None, :] - np.asarray(points, float)[None, :, :]
    return (d**2).sum(-1) + sc.altitude**2


def objective_terms(ops, sc: Scaled, users: np.ndarray, x, y, a, coeffs):
    """f_{n,k} of Section IV-A for all slots and users, shape (N, K).

    ``x``, ``y`` are length-N (numpy arrays or CVXPY variables), ``a`` is (N, K);
    the coefficients may be arrays or CVXPY parameters (the expression is DPP).
    """
    n, k = coeffs.lin.shape
    ones = np.ones((1, k))
    if isinstance(x, cp.Expression):
        dx = cp.reshape(x, (n, 1), order="F") @ ones - users[None, :, 0]
        dy = cp.reshape(y, (n, 1), order="F") @ ones - users[None, :, 1]
    else:
        dx = np.asarray(x)[:, None] - users[None, :, 0]
        dy = np.asarray(y)[:, None] - users[None, :, 1]
    t = ops.epi(ops.sum_sq(dx, dy) + sc.altitude**2)
    return -ops.multiply(coeffs.quad_a, ops.square(a)) - ops.multiply(coeffs.quad_t, ops.square(t)) + ops.multiply(coeffs.lin, a)


# ----------------------------------------------------------------------------------------------
# CRB constraint


def window_pairs(num_slots: int, window: int) -> np.ndarray:
    """All unordered slot pairs that share a localization window, sorted, shape (P, 2)."""
    pairs = {tuple(sorted(((m + i) % num_slots, (m + j) % num_slots)))
             for m in range(num_slots) for i in range(window) for j in range(i + 1, window)}
    return np.array(sorted(pairs), dtype=int)


@dataclass(frozen=True)
class CrbRows:
    """Which windows (m, s) are constrained, and the slot and pair terms they need.

    ``targets`` are scaled target points. Slot terms are rows (n, target), pair
    terms rows (n1, n2, target); ``slot_matrix`` (rows x slot terms) and
    ``pair_matrix`` (rows x pair terms) are 0/1 incidence matrices.
    """

    start_slot: np.ndarray
    target: np.ndarray
    targets: np.ndarray
    slot_n: np.ndarray
    slot_s: np.ndarray
    pair_n1: np.ndarray
    pair_n2: np.ndarray
    pair_s: np.ndarray
    pair_i1: np.ndarray  # index of (n1, s) among the slot terms
    pair_i2: np.ndarray
    slot_matrix: sp.csr_matrix
    pair_matrix: sp.csr_matrix

    @property
    def size(self) -> int:
        return int(self.start_slot.size)


def crb_rows(num_slots: int, window: int, targets: np.ndarray, start_slot: np.ndarray, target: np.ndarray) -> CrbRows:
    """Index the terms of the windows (start_slot[i], targets[target[i]])."""
    start_slot = np.asarray(start_slot, int)
    target = np.asarray(target, int)
    win = window_matrix(num_slots, window).astype(bool)
    all_pairs = window_pairs(num_slots, window)
    # slot terms used by each row
    rr, nn = np.nonzero(win[start_slot])
    slot_key = target[rr] * num_slots + nn
    slot_u, slot_inv = np.unique(slot_key, return_inverse=True)
    slot_m = sp.csr_matrix((np.ones(rr.size), (rr, slot_inv)), shape=(start_slot.size, slot_u.size))
    # pair terms used by each row: pairs whose both slots are in the row's window
    in_both = win[start_slot][:, all_pairs[:, 0]] & win[start_slot][:, all_pairs[:, 1]]
    rr2, pp = np.nonzero(in_both)
    pair_key = target[rr2] * all_pairs.shape[0] + pp
    pair_u, pair_inv = np.unique(pair_key, return_inverse=True)
    pair_m = sp.csr_matrix((np.ones(rr2.size), (rr2, pair_inv)), shape=(start_slot.size, pair_u.size))
    p_n1 = all_pairs[pair_u % all_pairs.shape[0], 0]
    p_n2 = all_pairs[pair_u % all_pairs.shape[0], 1]
    p_s = pair_u // all_pairs.shape[0]
    return CrbRows(
        start_slot=start_slot, target=target, targets=np.asarray(targets, float),
        slot_n=slot_u % num_slots, slot_s=slot_u // num_slots,
        pair_n1=p_n1, pair_n2=p_n2, pair_s=p_s,
        pair_i1=np.searchsorted(slot_u, p_s * num_slots + p_n1), pair_i2=np.searchsorted(slot_u, p_s * num_slots + p_n2),
        slot_matrix=slot_m, pair_matrix=pair_m)


def all_rows(num_slots: int, window: int, targets: np.ndarray) -> CrbRows:
    """Every start slot for every target (the paper's full P2)."""
    s = np.repeat(np.arange(len(targets)), num_slots)
    m = np.tile(np.arange(num_slots), len(targets))
    return crb_rows(num_slots, window, targets, m, s)


@dataclass(frozen=True)
class CrbCoeffs:
    """Constants of the CRB bounds at the local point, per slot term and per pair term."""

    # slot terms: G1 = alpha1*phi^-2 + alpha2*phi^-1 + c0 + c1*t_hat,  phi = pa*x + pb*y + pc
    pa: np.ndarray
    pb: np.ndarray
    pc: np.ndarray
    alpha1: np.ndarray
    alpha2: np.ndarray
    c0: np.ndarray
    c1: np.ndarray
    inv_t_r: np.ndarray
    slot_scale: np.ndarray  # D_n
    # pair terms: Gp = -kb*(B^2 + m^4) + psi_tilde_n
    rho: np.ndarray
    h4_r: np.ndarray
    h5_r: np.ndarray
    z_r: np.ndarray  # (4, P): X1, Y1, X2, Y2 at r, normalised
    inv_sqrt_psi: np.ndarray
    beta1: np.ndarray
    beta2: np.ndarray
    kb: np.ndarray
    pair_scale: np.ndarray  # D_p
    det_r: np.ndarray  # exact det of each row's FIM at r (Cauchy-Binet)
    trace_r: np.ndarray  # exact trace of each row's FIM at r
    psi_floor: float


def crb_coeffs(sc: Scaled, rows: CrbRows, xy_r: np.ndarray, psi_floor: float) -> CrbCoeffs:
    """The constants B1, B2, E1..E4 and the normalisations at the local point (scaled units)."""
    eta, h2 = sc.eta, sc.altitude**2
    xr, yr = xy_r[:, 0], xy_r[:, 1]
    s = rows.targets
    # slot terms
    u = xr[rows.slot_n] - s[rows.slot_s, 0]
    v = yr[rows.slot_n] - s[rows.slot_s, 1]
    t = u * u + v * v + h2
    q_eta, q_8 = eta / t**2, 8.0 / t
    d_n = q_eta + q_8
    c_r = -eta * h2 / t**3 - 8.0 * h2 / t**2
    b1 = 3.0 * eta * h2 / t**4 + 16.0 * h2 / t**3
    # phi/t_r = (2u(x - sx) + 2v(y - sy) + 2H^2 - t_r)/t_r, written as pa*x + pb*y + pc
    pa, pb = 2.0 * u / t, 2.0 * v / t
    pc = (-2.0 * u * s[rows.slot_s, 0] - 2.0 * v * s[rows.slot_s, 1] + 2.0 * h2 - t) / t
    # pair terms
    sx, sy = s[rows.pair_s, 0], s[rows.pair_s, 1]
    u1, v1 = xr[rows.pair_n1] - sx, yr[rows.pair_n1] - sy
    u2, v2 = xr[rows.pair_n2] - sx, yr[rows.pair_n2] - sy
    t1, t2 = u1 * u1 + v1 * v1 + h2, u2 * u2 + v2 * v2 + h2
    w1, w2 = eta / t1**3 + 8.0 / t1**2, eta / t2**3 + 8.0 / t2**2
    dw1, dw2 = 3.0 * eta / t1**4 + 16.0 / t1**3, 3.0 * eta / t2**4 + 16.0 / t2**3
    h2_r = w1 * w2
    e1, e2 = dw1 * w2, w1 * dw2
    b_r = e1 * t1 + e2 * t2
    e3 = h2_r + b_r
    sigma = t1 * t2
    rho = sigma**0.25
    z = np.vstack((u1, v1, u2, v2)) / rho
    psi_n = (z[0] * z[3] - z[2] * z[1]) ** 2
    psi_p = np.maximum(psi_n, psi_floor)
    h4 = 0.5 * ((z[0] + z[3]) ** 2 + z[2] ** 2 + z[1] ** 2)
    h5 = 0.5 * (z[0] ** 2 + z[3] ** 2 + (z[2] + z[1]) ** 2)
    # exact window values at r
    trace_r = rows.slot_matrix @ (d_n + c_r)
    det_r = rows.pair_matrix @ (h2_r * sigma * psi_n)
    return CrbCoeffs(
        pa=pa, pb=pb, pc=pc, alpha1=q_eta / d_n, alpha2=q_8 / d_n, c0=(c_r - b1 * t) / d_n, c1=b1 * t / d_n,
        inv_t_r=1.0 / t, slot_scale=d_n,
        rho=rho, h4_r=h4, h5_r=h5, z_r=z, inv_sqrt_psi=1.0 / np.sqrt(psi_p), beta1=e1 * t1 / b_r, beta2=e2 * t2 / b_r,
        kb=b_r * psi_p / (2.0 * e3), pair_scale=sigma * e3,
        det_r=det_r, trace_r=trace_r, psi_floor=psi_floor)


def slot_distances(ops, sc: Scaled, rows: CrbRows, k: CrbCoeffs, x, y):
    """t/t_r per slot term (``eq:dist_def`` squared, normalised); 1 at the local point."""
    sx, sy = rows.targets[rows.slot_s, 0], rows.targets[rows.slot_s, 1]
    xn, yn = x[rows.slot_n], y[rows.slot_n]
    c = np.sqrt(k.inv_t_r)
    return ops.epi(ops.sum_sq(ops.multiply(c, xn - sx), ops.multiply(c, yn - sy)) + k.inv_t_r * sc.altitude**2)


def slot_terms(ops, rows: CrbRows, k: CrbCoeffs, x, y, t_hat):
    """G1 per slot term: the bound on the trace contribution divided by D_n (``eq:ab_app2``)."""
    xn, yn = x[rows.slot_n], y[rows.slot_n]
    phi = ops.multiply(k.pa, xn) + ops.multiply(k.pb, yn) + k.pc
    return ops.multiply(k.alpha1, ops.pow_m2(phi)) + ops.multiply(k.alpha2, ops.inv_pos(phi)) + k.c0 + ops.multiply(k.c1, t_hat)


def pair_terms(ops, rows: CrbRows, k: CrbCoeffs, x, y, t_hat):
    """Gp per pair term: the concave bound on h2*psi divided by D_p (``eq:crb_c_app3``)."""
    sx, sy = rows.targets[rows.pair_s, 0], rows.targets[rows.pair_s, 1]
    inv_rho = 1.0 / k.rho
    x1 = ops.multiply(inv_rho, x[rows.pair_n1] - sx)
    y1 = ops.multiply(inv_rho, y[rows.pair_n1] - sy)
    x2 = ops.multiply(inv_rho, x[rows.pair_n2] - sx)
    y2 = ops.multiply(inv_rho, y[rows.pair_n2] - sy)
    x1r, y1r, x2r, y2r = k.z_r
    h4 = ops.epi(0.5 * ops.sum_sq(x1 + y2, x2, y1))
    h5 = ops.epi(0.5 * ops.sum_sq(x1, y2, x2 + y1))
    h4_t = k.h4_r + ops.multiply(x1r + y2r, x1 - x1r + y2 - y2r) + ops.multiply(x2r, x2 - x2r) + ops.multiply(y1r, y1 - y1r)
    h5_t = k.h5_r + ops.multiply(x1r, x1 - x1r) + ops.multiply(x2r + y1r, x2 - x2r + y1 - y1r) + ops.multiply(y2r, y2 - y2r)
    psi_tilde = (4.0 * ops.multiply(k.h4_r, h4_t) - 2.0 * k.h4_r**2 + 4.0 * ops.multiply(k.h5_r, h5_t) - 2.0 * k.h5_r**2
                 - ops.square(h4 + h5))
    m_hat = ops.multiply(k.inv_sqrt_psi, ops.maximum(h4 - h5_t, h5 - h4_t))
    b = ops.multiply(k.beta1, t_hat[rows.pair_i1]) + ops.multiply(k.beta2, t_hat[rows.pair_i2])
    return -ops.multiply(k.kb, ops.square(b) + ops.pow4_pos(m_hat)) + psi_tilde


def row_matrices(rows: CrbRows, k: CrbCoeffs, xi: float, xi_bound) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Weights so that row = M1 @ G1 - M2 @ Gp is (g1 - xi_bound*g2)/(xi*det_r); ``xi_bound`` one number or one per
    row (a tracking tolerance tightens each row by its own sensitivity, ``subproblem.Subproblem.crb_expression``)."""
    inv = sp.diags(1.0 / (xi * k.det_r))
    if np.ndim(xi_bound) == 0:
        m2 = (inv @ rows.pair_matrix @ sp.diags(xi_bound * k.pair_scale)).tocsr()
    else:
        m2 = (sp.diags(np.asarray(xi_bound, float)) @ inv @ rows.pair_matrix @ sp.diags(k.pair_scale)).tocsr()
    m1 = (inv @ rows.slot_matrix @ sp.diags(k.slot_scale)).tocsr()
    return m1, m2


def crb_row_values(ops, sc: Scaled, rows: CrbRows, k: CrbCoeffs, x, y, xi: float, xi_bound: float):
    """The normalised CRB constraint rows; ``<= 0`` is the convex restriction of ``eq:p1_con3``."""
    m1, m2 = row_matrices(rows, k, xi, xi_bound)
    t_hat = slot_distances(ops, sc, rows, k, x, y)
    return ops.matmul(m1, slot_terms(ops, rows, k, x, y, t_hat)) - ops.matmul(m2, pair_terms(ops, rows, k, x, y, t_hat))


def trace_bound(sc: Scaled, rows: CrbRows, k: CrbCoeffs, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """g1 of each row (scaled units): the upper bound on Theta_a + Theta_b (numpy)."""
    return rows.slot_matrix @ (k.slot_scale * slot_terms(NUMPY, rows, k, x, y, slot_distances(NUMPY, sc, rows, k, x, y)))


def det_bound(sc: Scaled, rows: CrbRows, k: CrbCoeffs, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """g2 of each row (scaled units): the lower bound on the FIM determinant (numpy)."""
    return rows.pair_matrix @ (k.pair_scale * pair_terms(NUMPY, rows, k, x, y, slot_distances(NUMPY, sc, rows, k, x, y)))
