"""The whole-region worst-case CRB search (``RegionAudit``): candidates for the judge, never the judge.

For every start slot it finds a bad point of D (a dense grid plus the boundary, and the
principal line of the window's echoes, then projected pattern search from the separated
maxima). The exact check (``check.exact``) starts from the certificate's best points and
refines them here, so the reference set F and the progress records receive local maxima.
It is a search, not a proof: the certificate (``certificate/``) is the proof.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from uav_isac_ros.model.crb import crb_for_positions, crb_for_windows, crb_m2, window_positions
from uav_isac_ros.model.system import Model
from uav_isac_ros.model.regions import Region


_DIRECTIONS = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], float) / np.array(
    [[1], [1], [1], [1], [np.sqrt(2)], [np.sqrt(2)], [np.sqrt(2)], [np.sqrt(2)]])


@dataclass(frozen=True)
class WorstCase:
    """The largest exact CRB over D for every start slot."""

    per_slot_crb_m2: np.ndarray  # (N,)
    per_slot_point_m: np.ndarray  # (N, 2)

    @property
    def max_crb_m2(self) -> float:
        return float(np.max(self.per_slot_crb_m2))

    def violations(self, crb_limit_m2: float) -> np.ndarray:
        """Start slots whose worst point exceeds the limit."""
        return np.flatnonzero(self.per_slot_crb_m2 > crb_limit_m2)


class RegionAudit:
    """Whole-region worst-case CRB search for one region (samples built once)."""

    def __init__(self, region: Region, spacing_m: float | None = None, top_k: int = 3, target_samples: int = 2500):
        self.region = region
        if spacing_m is None:
            lo, hi = region.bounding_box()
            spacing_m = float(np.sqrt(np.prod(hi - lo) / target_samples))
        self.spacing_m = float(spacing_m)
        self.top_k = top_k

    @cached_property
    def samples_m(self) -> np.ndarray:
        """The dense samples of D at ``spacing_m`` (made on first use: a check that refines nothing needs none)."""
        return self.region.dense_samples(self.spacing_m)

    def worst(self, model: Model, xy_m: np.ndarray, refine_above_m2: float = 0.0) -> WorstCase:
        """Worst point of D per start slot.

        Candidates per slot: the grid's separated maxima and the worst point on the
        principal line of the window's echoes (``_ridge_candidates``). Candidates whose
        CRB is at least ``refine_above_m2`` (all, by default) are refined by pattern
        search; the others keep their grid value, a lower estimate of that slot's maximum.
        """
        phi = crb_m2(model, xy_m, self.samples_m)  # (N, S)
        n = phi.shape[0]
        # (N, k) sample indices, distinct local candidates per slot; a slot whose grid maximum is below
        # ``refine_above_m2`` refines none of its grid candidates, so its best one is the grid maximum
        j = np.argmax(phi, axis=1)
        top = np.repeat(j[:, None], min(self.top_k, phi.shape[1]), axis=1)
        rows = np.flatnonzero(phi[np.arange(n), j] >= refine_above_m2)
        if rows.size:
            top[rows] = self._separated_maxima(phi[rows])
        line_pts, line_val = self._ridge_candidates(model, xy_m)  # (N, 2), (N,)
        k = top.shape[1] + 1
        slots = np.repeat(np.arange(n), k)
        pts = np.concatenate((self.samples_m[top], line_pts[:, None, :]), axis=1).reshape(-1, 2)
        val = np.concatenate((phi[np.arange(n)[:, None], top], line_val[:, None]), axis=1).ravel()
        sel = np.flatnonzero(val >= refine_above_m2)
        if sel.size:
            pts[sel], val[sel] = self._refine(model, xy_m, slots[sel], pts[sel], val[sel])
        best = val.reshape(n, k).argmax(axis=1)
        rows = np.arange(n) * k + best
        return WorstCase(val[rows], pts[rows])

    def refine(self, model: Model, xy_m: np.ndarray, start_slots: np.ndarray, points_m: np.ndarray,
               values_m2: np.ndarray, initial_step_m: float | np.ndarray | None = None,
               max_rounds: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Local maxima of Phi over D by projected pattern search from the given points (one per row of
        ``start_slots``), e.g. the certificate's best points; returns new arrays (points, values).

        ``initial_step_m`` (scalar or per row, at most the grid spacing): the first compass step; a
        point known to within a few centimetres of its maximum needs far fewer rounds from a short step."""
        return self._refine(model, np.asarray(xy_m, float), np.asarray(start_slots, int), np.array(points_m, float),
                            np.array(values_m2, float), initial_step_m=initial_step_m, max_rounds=max_rounds)

    def _ridge_candidates(self, model: Model, xy_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per start slot, the worst point of D on the principal line of the window's echo positions.

        The FIM of a window is singular on a line through L collinear positions, so
        nearly collinear echoes make the CRB peak on a narrow ridge along their best-fit
        line, narrower than any fixed grid. Sampling that line at a quarter of the grid
        spacing puts a candidate on the ridge for the refinement.
        """
        xy = np.asarray(xy_m, float)
        n = xy.shape[0]
        win = window_positions(model, xy, np.arange(n))  # (N, L, 2)
        centre = win.mean(axis=1)
        _, _, vt = np.linalg.svd(win - centre[:, None, :])
        direction = vt[:, 0, :]  # (N, 2): principal direction of each window
        lo, hi = self.region.bounding_box()
        reach = np.linalg.norm(np.maximum(np.abs(lo - centre), np.abs(hi - centre)), axis=1)  # (N,)
        t = np.arange(-1.0, 1.0 + 1e-12, self.spacing_m / 4.0 / max(float(reach.max()), 1e-9))
        pts = centre[:, None, :] + (reach[:, None] * t[None, :])[..., None] * direction[:, None, :]  # (N, T, 2)
        inside = self.region.contains(pts)
        val = crb_for_windows(model, xy, np.repeat(np.arange(n), t.size), pts.reshape(-1, 2)).reshape(n, t.size)
        val = np.where(inside & ~np.isnan(val), val, -np.inf)
        j = np.argmax(val, axis=1)
        best_pts, best_val = pts[np.arange(n), j], val[np.arange(n), j]
        # a window whose line misses D: fall back to the sample nearest its centre (a harmless duplicate)
        miss = ~np.isfinite(best_val)
        if np.any(miss):
            near = np.argmin(np.linalg.norm(self.samples_m[None, :, :] - centre[miss][:, None, :], axis=-1), axis=1)
            best_pts[miss] = self.samples_m[near]
            best_val[miss] = crb_for_windows(model, xy, np.flatnonzero(miss), best_pts[miss])
        return best_pts, best_val

    def _separated_maxima(self, phi: np.ndarray) -> np.ndarray:
        """Per slot, the grid maximum and up to ``top_k - 1`` further maxima at least four grid
        spacings from the ones already taken (neighbours of one peak would refine to the same point)."""
        masked = phi.copy()
        rows = np.arange(phi.shape[0])
        picks: list[np.ndarray] = []
        for _ in range(min(self.top_k, phi.shape[1])):
            j = np.argmax(masked, axis=1)
            found = np.isfinite(masked[rows, j])
            # a slot without a further separated peak repeats its best one (same refined value)
            picks.append(np.where(found, j, picks[0]) if picks else j)
            d = np.linalg.norm(self.samples_m[None, :, :] - self.samples_m[j][:, None, :], axis=-1)  # (N, S)
            masked[d < 4.0 * self.spacing_m] = -np.inf
        return np.stack(picks, axis=1)

    def _refine(self, model, xy_m, slots, pts, val, min_step_fraction: float = 1e-4,
                initial_step_m: float | np.ndarray | None = None, max_rounds: int | None = None):
        """Projected pattern search with an accelerating pattern move, vectorized over all
        candidates (maximizes Phi).

        Each round tries the 8 compass moves of the current step and the pattern move
        ``p + 2 * (last successful displacement)``, and takes the best if it improves.
        A success doubles the compass step (up to the grid spacing), a failure halves it
        and resets the pattern; the search ends when every step is below
        ``min_step_fraction`` of the spacing (0.2 mm for the paper's region). The pattern
        move lets a candidate run along a narrow oblique ridge in a few dozen rounds where
        compass moves alone zig-zag for hundreds (measured: 6.5x fewer rounds, the same
        per-slot maxima to 1e-12 relative). ``max_rounds`` caps the rounds where only candidates are
        wanted (not the audit's maxima): near a singular FIM
        (echoes collinear with a line through D) the CRB grows without bound along the line and a
        candidate would climb it for thousands of rounds; the values found are still values at
        points of D (a search result, never a bound).
        """
        step = np.full(pts.shape[0], self.spacing_m)
        if initial_step_m is not None:
            step = np.minimum(step, np.broadcast_to(np.asarray(initial_step_m, float), step.shape))
        last = np.zeros_like(pts)  # last successful displacement per candidate
        active = np.arange(pts.shape[0])
        k = _DIRECTIONS.shape[0] + 1
        win = window_positions(model, xy_m, slots)  # (P, L, 2): each candidate's echo positions, gathered once
        rounds = 0
        while active.size and (max_rounds is None or rounds < max_rounds):
            rounds += 1
            p = pts[active]
            cand = np.concatenate((p[:, None, :] + step[active, None, None] * _DIRECTIONS[None, :, :],
                                   (p + 2.0 * last[active])[:, None, :]), axis=1)
            cand = self.region.project(cand.reshape(-1, 2)).reshape(cand.shape)
            cval = crb_for_positions(model, np.repeat(win[active], k, axis=0), cand.reshape(-1, 2)).reshape(-1, k)
            cval = np.where(np.isnan(cval), -np.inf, cval)
            j = np.argmax(cval, axis=1)
            r = np.arange(active.size)
            better = cval[r, j] > val[active]
            moved = cand[r, j]
            last[active] = np.where(better[:, None], moved - p, 0.0)
            pts[active[better]] = moved[better]
            val[active[better]] = cval[r[better], j[better]]
            step[active] = np.where(better, np.minimum(2.0 * step[active], self.spacing_m), 0.5 * step[active])
            active = active[step[active] > self.spacing_m * min_step_fraction]
        return pts, val
