"""The user schedule for a fixed trajectory, exactly (a linear program).

With the trajectory fixed, (P1) in the shares a is the LP
``max tau  s.t.  sum_n a_{n,k}*delta*R_{n,k} >= tau, sum_k a_{n,k} = 1, a >= 0``.
``default`` (the NLP) and ``scp`` value every accepted iterate at this optimum (it can
only raise the objective); the initial loop is ranked with it.
"""
from __future__ import annotations

import numpy as np


def to_simplex(shares: np.ndarray) -> np.ndarray:
    """Shares clipped at 0 and each row scaled to sum 1 (solver round-off, extrapolated steps)."""
    a = np.clip(np.asarray(shares, float), 0.0, None) + 0.0  # + 0.0: no -0.0 in the output
    return a / a.sum(axis=1, keepdims=True)


def best_schedule(slot_rates_bits_per_hz: np.ndarray) -> tuple[np.ndarray, float]:
    """Max-min schedule for per-slot rates ``delta*R`` of shape (N, K); returns (a, min U)."""
    import scipy.sparse as sp  # here, not at module level: scipy.optimize is the slowest import of a plan,
    from scipy.optimize import linprog  # and importing this module for ``to_simplex`` should not pay for it

    r = np.asarray(slot_rates_bits_per_hz, float)
    n, k = r.shape
    # variables: a (row-major n*k), tau; minimize -tau
    c = np.zeros(n * k + 1)
    c[-1] = -1.0
    # tau - sum_n a_{n,k} r_{n,k} <= 0 for each k
    rows = np.repeat(np.arange(k), n)
    cols = (np.arange(n)[None, :] * k + np.arange(k)[:, None]).ravel()
    a_ub = sp.hstack([sp.csr_matrix((-r.T.ravel(), (rows, cols)), shape=(k, n * k)), sp.csr_matrix(np.ones((k, 1)))])
    a_eq = sp.hstack([sp.kron(sp.eye(n), np.ones((1, k))), sp.csr_matrix((n, 1))])
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(k), A_eq=a_eq, b_eq=np.ones(n),
                  bounds=[(0.0, 1.0)] * (n * k) + [(None, None)], method="highs")
    if res.status != 0:
        raise RuntimeError(f"schedule LP failed: {res.message}")
    a = to_simplex(res.x[:-1].reshape(n, k))
    return a, float(np.min((a * r).sum(axis=0)))
