"""How a window's local maximum of the CRB moves with the window's echo positions.

At a local maximum s* of ``Phi(s; q_w)`` over D (q_w: the window's 2L coordinates), the
implicit-function theorem gives the first-order motion of the maximum::

    interior:    ds*/dq_w = -H_ss^-1 H_sq             (2 x 2L)
    on an edge:  s = p + lam e,  dlam/dq_w = -(e.H_ss.e)^-1 e.H_sq
    on a circle: s = c + rho (cos th, sin th),  dth/dq_w = -Phi_thth^-1 Phi_thq

with H the second derivatives of Phi at (s*, q_w). A row that moves its point this way
constrains ``Phi`` at the maximum to second order in the step (the value at a maximum is
stationary in s), which is what keeps the exchange from chasing maxima that moved. Where
the curvature does not show a strict maximum (or the point is a vertex or a witness) the
point stays fixed. Derivatives are exact (CasADi, one small kernel per window length,
evaluated on whole arrays of rows).
"""
from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np


@lru_cache(maxsize=8)
def _kernels(window: int) -> tuple[ca.Function, ca.Function]:
    """(point kernel, arc kernel): second derivatives of Phi for one row, in scaled units."""
    qw = ca.SX.sym("qw", 2 * window)
    alt, eta = ca.SX.sym("alt"), ca.SX.sym("eta")

    def phi(sx, sy):
        u, v = qw[:window] - sx, qw[window:] - sy
        t = u * u + v * v + alt**2
        w = eta / t**3 + 8.0 / t**2
        a, b, c = ca.sum1(w * u * u), ca.sum1(w * v * v), ca.sum1(w * u * v)
        return (a + b) / (a * b - c * c)

    s = ca.SX.sym("s", 2)
    f = phi(s[0], s[1])
    h_ss = ca.hessian(f, s)[0]
    h_sq = ca.jacobian(ca.gradient(f, s), qw)
    point = ca.Function("track_point", [qw, s, alt, eta], [h_ss, h_sq])
    th, c, rho = ca.SX.sym("th"), ca.SX.sym("c", 2), ca.SX.sym("rho")
    f = phi(c[0] + rho * ca.cos(th), c[1] + rho * ca.sin(th))
    g = ca.gradient(f, th)
    arc = ca.Function("track_arc", [qw, th, c, rho, alt, eta], [ca.jacobian(g, th), ca.jacobian(g, qw)])
    return point, arc


def point_maps(qw: np.ndarray, points: np.ndarray, kinds: np.ndarray, directions: np.ndarray,
               altitude: float, eta: float) -> np.ndarray:
    """B (R, 2, 2L) with s = s0 + B (q_w - q_w0) for interior and edge maxima, 0 for the rest.

    ``qw`` (R, 2L), ``points`` (R, 2), ``kinds`` (R,) of "interior", "edge" or anything else
    (fixed), ``directions`` (R, 2) the edge unit vectors; scaled units.
    """
    r, two_l = qw.shape
    out = np.zeros((r, 2, two_l))
    if r == 0:
        return out
    point, _ = _kernels(two_l // 2)
    h_ss, h_sq = point.map(r)(qw.T, points.T, altitude, eta)
    h_ss = np.asarray(h_ss).reshape(2, r, 2).transpose(1, 0, 2)  # map stacks outputs horizontally
    h_sq = np.asarray(h_sq).reshape(2, r, two_l).transpose(1, 0, 2)
    interior = kinds == "interior"
    if np.any(interior):
        hs, hq = h_ss[interior], h_sq[interior]
        ev = np.linalg.eigvalsh(hs)
        strict = np.all(ev < 0, axis=1) & np.all(np.isfinite(hq), axis=(1, 2))
        sol = np.zeros_like(hq)
        if np.any(strict):
            sol[strict] = -np.linalg.solve(hs[strict], hq[strict])
        out[interior] = sol
    edge = kinds == "edge"
    if np.any(edge):
        e = directions[edge]
        curv = np.einsum("ri,rij,rj->r", e, h_ss[edge], e)
        lam_q = np.einsum("ri,rij->rj", e, h_sq[edge])
        ok = (curv < 0) & np.all(np.isfinite(lam_q), axis=1)
        m = np.where(ok[:, None], -lam_q / np.where(ok, curv, -1.0)[:, None], 0.0)
        out[edge] = e[:, :, None] * m[:, None, :]
    return out


def arc_maps(qw: np.ndarray, theta: np.ndarray, centers: np.ndarray, radii: np.ndarray,
             altitude: float, eta: float) -> np.ndarray:
    """b (R, 2L) with theta = theta0 + b . (q_w - q_w0) for maxima on circles (0 where not strict)."""
    r, two_l = qw.shape
    if r == 0:
        return np.zeros((0, two_l))
    _, arc = _kernels(two_l // 2)
    h_tt, h_tq = arc.map(r)(qw.T, theta[None, :], centers.T, radii[None, :], altitude, eta)
    h_tt = np.asarray(h_tt).ravel()
    h_tq = np.asarray(h_tq).reshape(r, two_l)  # map stacks the (1, 2L) outputs horizontally
    ok = (h_tt < 0) & np.all(np.isfinite(h_tq), axis=1)
    return np.where(ok[:, None], -h_tq / np.where(ok, h_tt, -1.0)[:, None], 0.0)
