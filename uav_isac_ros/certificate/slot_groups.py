"""The robust certificate on every core: the start slots in fixed groups, one ``certify`` call per group, on threads.

With a tracking tolerance eps > 0 a certificate is the expensive part of a plan (issue 24: 5 to 30 s per
candidate on the paper's scenario at 3 to 5 m, against 0.1 s at eps 0), and its work is numpy on large arrays,
which runs without the GIL: two threads on two cores took 10.1 s where one call took 17.0 s (a 5 m candidate of the
paper's scenario, every slot proven at 2.7 m^2 both ways).

The slots' bounds are independent of each other; only the cell budget (``CELLS_PER_SLOT`` per slot checked,
with the slots that hold most cells stopped first) and the deadline couple them. The groups are fixed (slot m in
group ``m mod SLOT_GROUPS``) whatever the number of threads, and each group gets its slots' share of the budget, so
the certificate is the same for any ``workers`` (up to the deadline, which is a time). Below
``DISC_SPLIT_MIN_EPS_M`` (no branch and bound over the displacement discs) a certificate is one call, as before:
there its levels are cheap and many, so groups only multiply the per-level overhead (measured at 1 m: 0.30 s for one
call, 0.58 s for four groups on two threads), and at eps 0 the stored plans depend on its budget rule.
"""
from __future__ import annotations

from typing import Optional, Union

import numpy as np

from uav_isac_ros.certificate.branch_and_bound import DISC_SPLIT_MIN_EPS_M, certify
from uav_isac_ros.certificate.geometry import RegionCells
from uav_isac_ros.certificate.result import UNCHECKED, Certificate
from uav_isac_ros.model.regions import Region
from uav_isac_ros.model.system import Model

SLOT_GROUPS = 4  # groups of start slots of a robust certificate (a fixed number: the result does not depend on workers)


def certify_in_groups(model: Model, region: Union[Region, RegionCells], xy_m: np.ndarray, workers: int = 1,
                      slots: Optional[np.ndarray] = None, cell_budget: Optional[int] = None,
                      tracking_tolerance_m: Optional[float] = None, **kwargs) -> Certificate:
    """``certify`` (same arguments and result) with, from ``DISC_SPLIT_MIN_EPS_M`` on, the start slots in ``SLOT_GROUPS`` fixed groups
    on up to ``workers`` threads (module docstring). ``cell_budget`` (a total) is shared by the groups in proportion
    to their slots; the merged certificate's ``cells`` is the total bounded and ``elapsed_s`` the wall time."""
    eps = float(model.tracking_tolerance_m if tracking_tolerance_m is None else tracking_tolerance_m)
    n = model.num_slots
    todo = np.arange(n) if slots is None else np.unique(np.asarray(slots, int).ravel())
    if eps < DISC_SPLIT_MIN_EPS_M or todo.size < 2:
        return certify(model, region, xy_m, slots=slots, cell_budget=cell_budget,
                       tracking_tolerance_m=tracking_tolerance_m, **kwargs)
    geo = region if isinstance(region, RegionCells) else RegionCells(region)
    groups = [g for g in (todo[todo % SLOT_GROUPS == k] for k in range(SLOT_GROUPS)) if g.size]
    budgets = [None if cell_budget is None else max(1, int(cell_budget) * g.size // todo.size) for g in groups]

    def one(k: int) -> Certificate:
        return certify(model, geo, xy_m, slots=groups[k], cell_budget=budgets[k], tracking_tolerance_m=eps, **kwargs)

    threads = max(1, min(int(workers), len(groups)))
    if threads == 1:
        parts = [one(k) for k in range(len(groups))]
    else:
        from concurrent.futures import ThreadPoolExecutor  # here: only a robust certificate on threads loads it

        with ThreadPoolExecutor(max_workers=threads, thread_name_prefix="certify") as pool:
            parts = list(pool.map(one, range(len(groups))))
    return merge_certificates(parts, groups)


def merge_certificates(parts: list[Certificate], groups: list[np.ndarray]) -> Certificate:
    """One certificate from certificates of disjoint slot groups of the same trajectory (``groups[k]`` the slots
    ``parts[k]`` checked); the others stay unchecked. ``elapsed_s``: the longest part (they ran side by side)."""
    first = parts[0]
    upper = np.full_like(first.per_slot_upper_bound_m2, np.inf)
    lower = np.full_like(first.per_slot_lower_bound_m2, -np.inf)
    witness = np.full_like(first.per_slot_witness_m, np.nan)
    status = np.full(first.per_slot_status.shape, UNCHECKED, dtype=first.per_slot_status.dtype)
    half = np.full(upper.shape, np.nan)
    q = None if first.per_slot_witness_positions_m is None else np.full_like(first.per_slot_witness_positions_m, np.nan)
    for part, g in zip(parts, groups):
        upper[g], lower[g], witness[g] = part.per_slot_upper_bound_m2[g], part.per_slot_lower_bound_m2[g], part.per_slot_witness_m[g]
        status[g] = part.per_slot_status[g]
        if part.per_slot_witness_half_m is not None:
            half[g] = part.per_slot_witness_half_m[g]
        if q is not None:
            q[g] = part.per_slot_witness_positions_m[g]
    return Certificate(upper, lower, witness, status, first.limit_m2, first.tolerance, sum(p.cells for p in parts),
                       max(p.elapsed_s for p in parts), half, tracking_tolerance_m=first.tracking_tolerance_m,
                       per_slot_witness_positions_m=q, timed_out=any(p.timed_out for p in parts))
