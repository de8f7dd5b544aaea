"""Interval arithmetic on numpy arrays: an interval is a pair ``(lo, hi)`` of arrays.

Only what the cell bounds need: sums, products, scaling, reciprocal of a positive interval and
the magnitude. No directed rounding: the bounds built from these carry a relative safety factor
instead (``bounds.SAFETY``), far above the accumulated rounding of these few operations.
"""
from __future__ import annotations

import numpy as np

Interval = tuple[np.ndarray, np.ndarray]


def add(x: Interval, y: Interval) -> Interval:
    return x[0] + y[0], x[1] + y[1]


def sub(x: Interval, y: Interval) -> Interval:
    return x[0] - y[1], x[1] - y[0]


def mul(x: Interval, y: Interval) -> Interval:
    """Product of two signed intervals (the extremes are among the four corner products)."""
    a, b, c, d = x[0] * y[0], x[0] * y[1], x[1] * y[0], x[1] * y[1]
    lo, hi = np.minimum(a, b), np.maximum(a, b)  # then in place: fewer temporaries, the same values
    if lo.shape == c.shape == d.shape:
        np.minimum(lo, c, out=lo), np.minimum(lo, d, out=lo)
        np.maximum(hi, c, out=hi), np.maximum(hi, d, out=hi)
        return lo, hi
    return np.minimum(np.minimum(lo, c), d), np.maximum(np.maximum(hi, c), d)


def neg(x: Interval) -> Interval:
    """-x (exact)."""
    return -x[1], -x[0]


def times(x: Interval, k: float) -> Interval:
    """k x for a number k > 0 (``scale`` without comparing the ends)."""
    return k * x[0], k * x[1]


def mul_pos_pos(x: Interval, p: Interval) -> Interval:
    """x p for x >= 0 and p >= 0 (the corners ``mul`` would pick, without comparing them)."""
    return x[0] * p[0], x[1] * p[1]


def mul_neg_pos(x: Interval, p: Interval) -> Interval:
    """x p for x <= 0 and p >= 0."""
    return x[0] * p[1], x[1] * p[0]


def mul_neg(x: Interval, n: Interval) -> Interval:
    """x n for a signed x and n <= 0."""
    return np.minimum(x[1] * n[0], x[1] * n[1]), np.maximum(x[0] * n[0], x[0] * n[1])


def mul_pos(x: Interval, p: Interval) -> Interval:
    """Product of a signed interval x and a non-negative interval p."""
    return np.minimum(x[0] * p[0], x[0] * p[1]), np.maximum(x[1] * p[0], x[1] * p[1])


def scale(x: Interval, k: np.ndarray) -> Interval:
    """k * x for a (point) array k of any sign."""
    a, b = k * x[0], k * x[1]
    return np.minimum(a, b), np.maximum(a, b)


def reciprocal_pos(x: Interval) -> Interval:
    """1/x for a positive interval."""
    return 1.0 / x[1], 1.0 / x[0]


def magnitude(x: Interval) -> np.ndarray:
    """max |x| over the interval."""
    return np.maximum(np.abs(x[0]), np.abs(x[1]))


def square(x: Interval) -> Interval:
    """x^2 (exact range: 0 when the interval contains 0)."""
    lo2, hi2 = x[0] * x[0], x[1] * x[1]
    low = np.where((x[0] <= 0.0) & (x[1] >= 0.0), 0.0, np.minimum(lo2, hi2))
    return low, np.maximum(lo2, hi2)


def sum_last(x: Interval) -> Interval:
    return x[0].sum(-1), x[1].sum(-1)
