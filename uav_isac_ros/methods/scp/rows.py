"""Which CRB windows (m, s) enter a convex subproblem.

``paper``: every start slot for every point of F (the full P2 of the seed).
``lazy``: per start slot, at most ``max_per_slot`` spatially separated points of
F whose exact CRB at the local point is at least ``threshold * xi`` (near-binding),
plus the windows the exact check saw violated in this iteration (forced). ``lazy`` also grows F with the near-binding
worst points of the whole-region
search. Both add the points where a candidate failed the exact check and re-solve
with those windows (for ``paper`` this is the one departure from the seed, which
keeps F fixed: without it a published trajectory could violate the CRB off F).
"""
from __future__ import annotations

import numpy as np

from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.check.audit import WorstCase
from uav_isac_ros.methods.scp.subproblem import Subproblem
from uav_isac_ros.methods.scp.surrogates import CrbRows


class RowSelector:
    def __init__(self, ctx: PlanContext, sub: Subproblem, lazy: bool, threshold: float = 0.9, represent: float = 0.98,
                 max_per_slot: int = 2, separation_fraction: float = 0.1):
        self.ctx = ctx
        self.sub = sub  # the convex subproblem whose rows it builds
        self.lazy = lazy
        self.threshold = threshold
        self.represent = represent
        self.max_per_slot = max_per_slot
        self.separation_m = separation_fraction * ctx.region.diameter_m()

    def add_worst(self, xy_m: np.ndarray, worst: WorstCase) -> None:
        """Add each slot's worst point to F unless F already represents that slot (near-binding only)."""
        xi = self.ctx.model.crb_max_m2
        near = np.flatnonzero(worst.per_slot_crb_m2 >= self.threshold * xi)
        if near.size == 0:
            return
        phi_f = self.ctx.reference_crb(xy_m)
        have = phi_f.max(axis=1) if phi_f.shape[1] else np.zeros(phi_f.shape[0])
        need = near[have[near] < self.represent * worst.per_slot_crb_m2[near]]
        if need.size:
            self.ctx.add_reference(worst.per_slot_point_m[need])

    def violations(self, worst: WorstCase) -> set[tuple[int, int]]:
        """Add the points where the exact check failed to F; returns their windows (m, index in F)."""
        viol = worst.violations(self.ctx.model.crb_max_m2)
        if viol.size == 0:
            return set()
        # the exact violating point (2 cm tolerance): a neighbour already in F may satisfy its
        # constraint while the true worst point a few decimetres away still exceeds the limit
        idx = self.ctx.add_reference(worst.per_slot_point_m[viol], tolerance_m=0.01 * self.ctx.audit.spacing_m)
        return set(zip(viol.tolist(), idx.tolist()))

    def rows_for(self, xy_m: np.ndarray, worst: WorstCase, forced: set[tuple[int, int]] = frozenset()) -> CrbRows:
        """The windows of the subproblem built around the local point ``xy_m``.

        ``forced`` windows (seen violated by a candidate of this iteration) enter
        whatever their CRB at the local point.
        """
        if self.lazy:
            self.add_worst(xy_m, worst)
        ctx = self.ctx
        n, f = ctx.model.num_slots, ctx.reference_m.shape[0]
        if not self.lazy:
            m, s = np.tile(np.arange(n), f), np.repeat(np.arange(f), n)
        else:
            mask = self._thin(ctx.reference_crb(xy_m))
            for m_, s_ in forced:
                mask[m_, s_] = True
            m, s = np.nonzero(mask)
        return self.sub.rows(ctx.reference_m, m, s)

    def _thin(self, phi: np.ndarray) -> np.ndarray:
        """Per start slot, the near-binding points of F, worst first, at most ``max_per_slot``,
        each at least ``separation_m`` from the ones already taken (neighbours give almost
        the same constraint; the exact check forces any window this leaves out and violates)."""
        mask = np.zeros(phi.shape, bool)
        pts = self.ctx.reference_m
        for m in range(phi.shape[0]):
            taken: list[int] = []
            for j in np.argsort(-phi[m]):
                if phi[m, j] < self.threshold * self.ctx.model.crb_max_m2 or len(taken) >= self.max_per_slot:
                    break
                if all(np.linalg.norm(pts[j] - pts[i]) >= self.separation_m for i in taken):
                    taken.append(j)
            mask[m, taken] = True
        return mask
