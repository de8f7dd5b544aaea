"""``certify``: a vectorized branch and bound of ``max_{s in D} Phi^[m](s)`` for every start slot m.

Squares covering the bounding box of D are bounded (``bounds.cell_bounds``) for every start slot at
once; each level keeps the cells whose bound cannot yet be discarded and splits them in four. The
loop is over levels only: all cells of all slots of a level are one array.

* Decide mode (``limit_m2``): a cell is discarded when its upper bound is <= the limit, or when
  ``trace - limit * det <= 0`` is proven on it (``bounds.cell_bounds``, ``level_m2``); a slot is
  *proven* when no cell is left, *violated* as soon as a point of D with Phi > limit is seen (a
  witness: the slot stops there, so a far-from-feasible trajectory is refused after a level or two).
* Gap mode (``tolerance``): a cell is discarded when its bound is <= ``LB (1 + tolerance)``, LB the
  best value seen at a point of D; the slot ends with ``UB - LB <= tolerance * LB``. With a tracking tolerance
  the gap closes only as far as the robust bound allows (``ROBUST_GAP_HALF_FRACTION``), and a cell is also
  discarded below what a floor-sized cell at the slot's best point proves (``_floor_level``).
* Both: a cell is discarded only below both thresholds, so the slot ends decided *and* within the
  tolerance (what PLAN.json reports).

Points of D seen: the centres of the cells inside D or on its boundary, and the projections onto D
of boundary cells' centres that lie outside. Decisions use a rigorous lower bound of Phi at such a
point; the value reported for the witness is the project's Phi there (``crb.crb_for_windows``). A slot whose cells
would exceed the cell budget, or
that needs cells smaller than ``MIN_HALF_FRACTION`` of the region (a maximum within the safety
factor of the limit), or that is still open at the ``deadline_s`` (the plan clock's, checked after every
level), is *undecided*: never proven.
"""
from __future__ import annotations

import time
from typing import Optional, Union

import numpy as np

from uav_isac_ros.model.crb import crb_for_windows
from uav_isac_ros.model.system import Model
from uav_isac_ros.model.regions import Region
from uav_isac_ros.certificate.allocator import tune_allocator
from uav_isac_ros.certificate.bounds import SAFETY, cell_bounds
from uav_isac_ros.certificate.geometry import BOUNDARY, INSIDE, OUTSIDE, RegionCells
from uav_isac_ros.certificate.result import PROVEN, UNCHECKED, UNDECIDED, VIOLATED, Certificate
from uav_isac_ros.certificate.robust import (robust_cell_bounds, segment_argmax, split_displacements_below_level,
                                            taylor_ladder, worst_displacements)
from uav_isac_ros.certificate.terms import EPS, crb_bounds, crb_bounds_of_positions, window_positions

ROBUST_GAP_HALF_FRACTION = 1.0 / 8.0  # with a tracking tolerance eps, cells of half-width <= this times eps stop
# splitting for the gap (the bound's excess from the displacement discs does not shrink with the cells)
ROBUST_MIN_HALF_FRACTION = 1.0 / 32.0  # ... and cells are not split below this times eps (what is left: undecided)
DISC_SPLIT_HALF_FRACTION = 1.0 / 4.0  # ... and cells of half-width <= this times eps still open are decided by
# branch and bound over the displacement discs (``robust.split_displacements_below_level``), ...
DISC_SPLIT_MIN_EPS_M = 2.5  # ... from this tolerance on: below it the cell bounds alone decided the paper's plans
# (1 and 2 m) and the split, which spends its piece budget on the cells it cannot prove, made the plans slower
# (measured under load, paper xi 2.5: 2 m took 59 to 104 s with the split against 15 s without); from 3 m on the
# cell bounds alone leave the plans near the limit undecided (5 m: 22 of 25 slots of the naive robust plan)
FLOOR_PROBE_LEVELS = 64.0  # ... and from cells this many times the floor's half-width on, a slot's gap threshold is at least
# what a floor cell at its best point proves (``_floor_level``): the cells below that are not split for a gap that the
# robust bound cannot close (measured on the paper's plans at 2 m: the final certificate 0.22 -> 0.12 s, the same bound)
ROBUST_LADDER = (1.0, 1.001, 1.002, 1.005, 1.01, 1.02, 1.05, 1.1, 1.2, 1.5, 2.0)  # levels tried there, x LB (1 + tol)

CELLS_PER_SLOT = 4000  # default cell budget per start slot checked (the reference plans use 20 to 450)
INITIAL_CELLS_PER_SIDE = 4  # the first level: about 4 x 4 squares over the bounding box of D
MIN_HALF_FRACTION = 1e-7  # smallest cell half-width, relative to the extent of D
MIN_TOLERANCE = 10.0 * SAFETY  # a smaller gap cannot close: every bound is inflated by the safety factor
_CHILDREN = np.array([[-0.5, -0.5], [0.5, -0.5], [-0.5, 0.5], [0.5, 0.5]])


def certify(model: Model, region: Union[Region, RegionCells], xy_m: np.ndarray, limit_m2: Optional[float] = None,
            tolerance: Optional[float] = None, cell_budget: Optional[int] = None,
            slots: Optional[np.ndarray] = None, tracking_tolerance_m: Optional[float] = None,
            deadline_s: Optional[float] = None, stop_at_violation: bool = False) -> Certificate:
    """Bound the whole-region CRB of every start slot of the trajectory ``xy_m`` (N, 2).

    Give ``limit_m2`` (decide mode), ``tolerance`` (gap mode), or both; ``slots`` restricts the
    work to those start slots (the others are ``"unchecked"``). ``cell_budget``: the most cells
    bounded in all (default ``CELLS_PER_SLOT`` per slot checked; the first level is always bounded);
    slots still open when the next level would exceed it (those with most cells first) are
    ``"undecided"``. ``region`` may be a prepared ``RegionCells`` (its set-up saved when the same
    region is certified many times).

    ``tracking_tolerance_m`` (default: the model's): every echo position may lie anywhere within it of its pose,
    independently per slot (CONTRACT section 5); the bounds then hold for every such flight (``robust.py``), the
    witnesses are displaced flights (``Certificate.per_slot_witness_positions_m``), and in gap mode cells stop
    splitting for the gap at ``ROBUST_GAP_HALF_FRACTION`` eps (the gap left is what the per-slot bounds show), or
    earlier when their bound is below what a cell of that size at the slot's best point proves (``_floor_level``). From
    ``DISC_SPLIT_MIN_EPS_M`` on, cells of half-width <= ``DISC_SPLIT_HALF_FRACTION`` eps that neither test decides go
    through the branch and bound over the displacement discs (``robust.split_displacements_below_level``) at the
    level of the step.

    ``deadline_s`` (a ``time.perf_counter()`` value, the plan clock's): after every level, when the next one would
    end after it (its cost estimated from this level's per cell), the slots still open stop ``"undecided"``
    (``Certificate.timed_out``), as at the cell budget: a candidate the deadline cuts is refused, never accepted.
    The first level is always bounded.

    ``stop_at_violation``: once a level shows a violated slot, the slots still open stop ``"undecided"`` (a
    candidate that is refused anyway is refused after that level: the exchange's checks at a tracking tolerance,
    where proving the other slots takes seconds).
    """
    t0 = time.perf_counter()
    tune_allocator()  # once per process (allocator.py)
    xy = np.asarray(xy_m, float)
    n = model.num_slots
    if xy.shape != (n, 2) or not np.all(np.isfinite(xy)):
        raise ValueError(f"trajectory must be {n} finite [x, y] positions (num_slots = {n}), got shape {xy.shape}")
    if limit_m2 is None and tolerance is None:
        raise ValueError("certify needs limit_m2 (decide mode), tolerance (gap mode), or both")
    if limit_m2 is not None and not (np.isfinite(limit_m2) and limit_m2 > 0.0):
        raise ValueError(f"limit_m2 must be a finite number > 0, got {limit_m2!r}")
    if tolerance is not None and not (np.isfinite(tolerance) and tolerance >= MIN_TOLERANCE):
        raise ValueError(f"tolerance must be a finite number >= {MIN_TOLERANCE:g} (the bounds carry a relative safety "
                         f"factor of {SAFETY:g}), got {tolerance!r}")
    todo = np.arange(n) if slots is None else np.unique(np.asarray(slots, int).ravel())
    if todo.size == 0 or todo.min() < 0 or todo.max() >= n:
        raise ValueError(f"slots must be start slots in 0..{n - 1}, got {slots!r}")
    cell_budget = CELLS_PER_SLOT * todo.size if cell_budget is None else cell_budget
    if isinstance(cell_budget, bool) or int(cell_budget) != cell_budget or cell_budget < 1:
        raise ValueError(f"cell_budget must be a positive integer, got {cell_budget!r}")
    geo = region if isinstance(region, RegionCells) else RegionCells(region)
    eps = float(model.tracking_tolerance_m if tracking_tolerance_m is None else tracking_tolerance_m)
    if not (np.isfinite(eps) and eps >= 0.0):
        raise ValueError(f"tracking_tolerance_m must be a finite number >= 0, got {tracking_tolerance_m!r}")

    ns = todo.size
    lower = np.full(ns, -np.inf)
    witness = np.full((ns, 2), np.nan)
    witness_half = np.full(ns, np.nan)  # half-width of the cell the witness came from
    witness_q = np.full((ns, model.localization_slots, 2), np.nan)  # the (displaced) echo positions of the witness
    upper_done = np.full(ns, -np.inf)  # largest bound of the discarded cells
    status = np.full(ns, UNDECIDED, dtype=object)
    open_ = np.ones(ns, bool)
    q_all = window_positions(model, xy, np.arange(n))  # (N, L, 2)
    limit = np.inf if limit_m2 is None else float(limit_m2)

    floor_level = np.full(ns, -np.inf)  # eps > 0, gap mode: per slot, what a floor cell at its best point proves

    def threshold(low: np.ndarray, half_m: float = np.inf) -> np.ndarray:
        """Per slot: a cell whose bound is at most this is discarded."""
        if tolerance is None or (eps > 0.0 and half_m <= ROBUST_GAP_HALF_FRACTION * eps):
            return np.full(ns, limit)
        return np.minimum(limit, np.maximum(low * (1.0 + tolerance), floor_level))

    centres, half = _initial_grid(geo)
    floor_half = _floor_half(half, eps) if eps > 0.0 else 0.0  # the gap floor's level (the halves halve from here)
    cell_slot = np.repeat(np.arange(ns), centres.shape[0])
    centres = np.tile(centres, (ns, 1))
    half_min = max(MIN_HALF_FRACTION * geo.extent_m, 1e4 * EPS * geo.scale_m)  # finer cells: rounding, not geometry
    if eps > 0.0:  # with a tracking tolerance, finer cells barely shrink the bound (its excess is set by eps)
        half_min = max(half_min, ROBUST_MIN_HALF_FRACTION * eps)
    used = 0
    timed_out = False
    while np.any(open_):
        level_t0 = time.perf_counter()
        kind, cut = geo.classify(centres, half)
        keep = kind != OUTSIDE
        centres, cell_slot, kind, cut = centres[keep], cell_slot[keep], kind[keep], cut.subset(keep)
        used += cell_slot.size
        grow = 8.0 * EPS * (float(np.max(np.abs(centres), initial=0.0)) + half)  # rounded child centres cover the parent
        level = threshold(lower, half)[cell_slot]
        q_cells = q_all[todo[cell_slot]]
        if eps > 0.0:
            cb = robust_cell_bounds(model, q_cells, centres, half * (1.0 + 1e-12) + grow, eps, cut, level_m2=level)
        else:
            cb = cell_bounds(model, q_cells, centres, half * (1.0 + 1e-12) + grow, cut, level_m2=level)

        pts, val = _points_of_d(model, geo, xy, todo[cell_slot], centres, kind, cb.centre_lower_m2)
        q_seen = q_cells
        disc_split = eps >= DISC_SPLIT_MIN_EPS_M and half <= DISC_SPLIT_HALF_FRACTION * eps
        if eps > 0.0:  # the worst flight at each point seen: a displaced window, an attained (lower) value
            seen_pts = np.isfinite(val)
            q_seen = q_cells.copy()
            if not disc_split:  # only a slot's best value counts (the split below also reads every cell's)
                seen_pts &= ~_below_an_attained_value(cb, pts, centres, val, lower, cell_slot, ns)
            if np.any(seen_pts):
                q_seen[seen_pts], val[seen_pts] = worst_displacements(model, q_cells[seen_pts], pts[seen_pts], eps)
        split_idx = np.zeros(0, int)
        if disc_split:
            # branch and bound over the displacement discs on the cells still open (robust.py); its flights are
            # attained values at the cells' centres (where those are points of D)
            # (at the limit only: a gap level below it is the gap ladder's, ROBUST_GAP_HALF_FRACTION)
            idx = np.flatnonzero((cb.upper_m2 > -np.inf) & ~cb.below_level & (cb.upper_m2 > level)
                                 & (lower[cell_slot] <= limit) & ~(val > level) & (level >= limit))
            if idx.size:
                in_d = np.isfinite(val[idx]) & np.all(pts[idx] == centres[idx], axis=1)
                ok, att, att_q = split_displacements_below_level(model, q_cells[idx], centres[idx],
                                                                 half * (1.0 + 1e-12) + grow, eps, level[idx],
                                                                 cut.subset(idx), centre_in_d=in_d)
                gain = in_d & (att > val[idx])
                val[idx[gain]], q_seen[idx[gain]] = att[gain], att_q[gain]
                split_idx = idx[ok]
        best, arg = segment_argmax(cell_slot, val, ns)
        better = best > lower
        lower[better], witness[better], witness_half[better] = best[better], pts[arg[better]], half
        witness_q[better] = q_seen[arg[better]]
        if eps > 0.0 and tolerance is not None and floor_half < half <= FLOOR_PROBE_LEVELS * floor_half and np.any(better & open_):
            moved = np.flatnonzero(better & open_)
            floor_level[moved] = _floor_level(model, geo, q_all[todo[moved]], witness[moved], lower[moved] * (1.0 + tolerance),
                                              floor_half, grow, eps, limit)

        # discard a cell when Phi <= threshold is proven on it (by its bound, or by trace - level det <= 0)
        upper = np.where(cb.below_level, np.minimum(cb.upper_m2, level), cb.upper_m2)
        live = cb.upper_m2 > -np.inf  # -inf: the cut leaves no point of D in the cell
        if eps > 0.0 and tolerance is not None and half <= ROBUST_GAP_HALF_FRACTION * eps:
            # the gap at the floor: the smallest level of a ladder above LB (1 + tolerance) that the Taylor test
            # proves on the cell bounds it (the bound of Phi itself keeps a first-order excess there)
            idx = np.flatnonzero(live & (upper > lower[cell_slot] * (1.0 + tolerance)))
            if idx.size:
                lvl = np.minimum(limit, lower[cell_slot[idx], None] * (1.0 + tolerance) * np.asarray(ROBUST_LADDER))
                first = taylor_ladder(model, q_cells[idx], centres[idx], half * (1.0 + 1e-12) + grow, eps, lvl,
                                      cut.subset(idx))
                ok = first >= 0
                upper[idx[ok]] = np.minimum(upper[idx[ok]], lvl[ok, first[ok]])
        upper[split_idx] = np.minimum(upper[split_idx], level[split_idx])  # proven by the displacement split
        drop = live & (cb.below_level | (upper <= threshold(lower, half)[cell_slot]))
        rest = live & ~drop
        upper_done = np.maximum(upper_done, _segment_max(cell_slot[drop], upper[drop], ns))
        count = np.bincount(cell_slot[rest], minlength=ns)

        viol = open_ & (lower > limit)
        done = open_ & ~viol & (count == 0)
        status[viol], status[done] = VIOLATED, PROVEN
        stop = viol | done
        # the deadline: the next level would end after it (its cost estimated from this level's, per cell)
        late = deadline_s is not None and bool(np.any(open_ & ~stop)) and (time.perf_counter() + (
            time.perf_counter() - level_t0) * 4.0 * int(count[open_ & ~stop].sum()) / max(cell_slot.size, 1) > deadline_s)
        if stop_at_violation and bool(np.any(viol)):
            stop = open_.copy()
        elif half * 0.5 < half_min or late:  # no finer cells (or no time left): what is left cannot be decided
            stop = open_.copy()
            timed_out = timed_out or (late and not half * 0.5 < half_min)
        elif used + 4 * int(count[open_ & ~stop].sum()) > cell_budget:
            stop |= _over_budget(count, open_ & ~stop, cell_budget - used)
        # a slot that stops with cells left: its bound covers them too
        upper_done = np.where(stop, np.maximum(upper_done, _segment_max(cell_slot[rest], upper[rest], ns)), upper_done)
        open_ &= ~stop

        keep = rest & open_[cell_slot]
        centres = (centres[keep][:, None, :] + half * _CHILDREN[None, :, :]).reshape(-1, 2)
        cell_slot = np.repeat(cell_slot[keep], 4)
        half *= 0.5

    per_upper = np.full(n, np.inf)
    per_lower = np.full(n, -np.inf)
    per_witness = np.full((n, 2), np.nan)
    per_status = np.full(n, UNCHECKED, dtype="<U9")
    per_half = np.full(n, np.nan)
    per_half[todo] = witness_half
    # the reported value at the witness is the project's Phi (``crb.py``); the decisions above used its
    # rigorous lower bound, below it by rounding only. A slot's bound covers every cell it discarded.
    seen = np.flatnonzero(np.isfinite(witness[:, 0]))
    value = np.full(ns, -np.inf)
    if eps > 0.0:  # the rigorous lower bound at the displaced witness flight (a value an allowed flight attains)
        value[seen] = crb_bounds_of_positions(model, witness_q[seen], witness[seen])[0]
    else:
        value[seen] = crb_for_windows(model, xy, todo[seen], witness[seen])
    value = np.where(np.isnan(value), np.inf, value)
    per_upper[todo] = np.maximum(upper_done, value)
    per_lower[todo], per_witness[todo], per_status[todo] = value, witness, status.astype("<U9")
    per_q = None
    if eps > 0.0:
        per_q = np.full((n, model.localization_slots, 2), np.nan)
        per_q[todo] = witness_q
    return Certificate(per_upper, per_lower, per_witness, per_status, None if limit_m2 is None else float(limit_m2),
                       None if tolerance is None else float(tolerance), used, time.perf_counter() - t0, per_half,
                       tracking_tolerance_m=eps, per_slot_witness_positions_m=per_q, timed_out=timed_out)


def _floor_half(half_m: float, eps_m: float) -> float:
    """The half-width of the first level at or below the gap floor (``ROBUST_GAP_HALF_FRACTION`` eps)."""
    while half_m > ROBUST_GAP_HALF_FRACTION * eps_m:
        half_m *= 0.5
    return half_m


def _floor_level(model: Model, geo: RegionCells, q_m: np.ndarray, points_m: np.ndarray, base_m2: np.ndarray, half_m: float,
                 grow_m: float, eps_m: float, limit_m2: float) -> np.ndarray:
    """Per slot (rows of ``q_m`` (S, L, 2) and ``points_m`` (S, 2)): the lowest level of the gap ladder
    (``ROBUST_LADDER`` times ``base_m2``, at most ``limit_m2``) that the Taylor test proves on the cell of half-width
    ``half_m`` (the gap floor) centred at the slot's best point, cut by D as the grid's cells are; -inf where none
    is proven.

    With a tracking tolerance the gap cannot close below the robust bound's own excess, which is what the floor
    cells at a slot's maximum prove (about 2 % at 2 m on the paper's scenario). A cell whose bound is already below
    that level cannot lower the slot's bound by being split: the gap mode keeps it whole (``threshold``). This
    only chooses which cells are split; every bound reported is still a bound of the cells discarded."""
    levels = np.minimum(limit_m2, base_m2[:, None] * np.asarray(ROBUST_LADDER)[None, :])  # (S, K), increasing
    _, cut = geo.classify(points_m, half_m)
    first = taylor_ladder(model, q_m, points_m, half_m * (1.0 + 1e-12) + grow_m, eps_m, levels, cut)
    return np.where(first >= 0, levels[np.arange(q_m.shape[0]), np.maximum(first, 0)], -np.inf)


def _below_an_attained_value(cb, pts: np.ndarray, centres: np.ndarray, val: np.ndarray, lower: np.ndarray,
                             cell_slot: np.ndarray, ns: int) -> np.ndarray:
    """Cells whose robust bound is below a value its slot already attains (an earlier level's ``lower``, or a
    centre's value at the poses, an allowed flight, less 1e-9 relative for the rounding of the two lower bounds of
    it), for cells whose point seen is their centre: no flight at their centre can be the slot's best, so the
    search for the worst displacements skips them (the same witness and ``lower``; their value stays the one at
    the poses, below the bound)."""
    at_centre = np.isfinite(val) & np.all(pts == centres, axis=1)
    attained = np.where(at_centre & np.isfinite(cb.centre_lower_m2), cb.centre_lower_m2, -np.inf)
    floor = np.maximum(lower, _segment_max(cell_slot, attained, ns) * (1.0 - 1e-9))
    return at_centre & (cb.upper_m2 < floor[cell_slot])


def _points_of_d(model: Model, geo: RegionCells, xy_m: np.ndarray, start_slots: np.ndarray, centres_m: np.ndarray,
                 kind: np.ndarray, centre_lower_m2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, a point of D and a rigorous lower bound of Phi there (-inf for none): the centre if it
    lies in D, else its projection onto D (boundary cells)."""
    pts = centres_m.copy()
    val = np.where(kind == INSIDE, centre_lower_m2, -np.inf)
    bnd = np.flatnonzero(kind == BOUNDARY)
    if bnd.size:
        inside = geo.region.contains(centres_m[bnd])
        val[bnd[inside]] = centre_lower_m2[bnd[inside]]
        out = bnd[~inside]
        if out.size:
            pts[out] = geo.region.project(centres_m[out])
            val[out] = crb_bounds(model, xy_m, start_slots[out], pts[out])[0]
    return pts, val


def _initial_grid(geo: RegionCells) -> tuple[np.ndarray, float]:
    """Square cells of one size covering the bounding box of D."""
    lo, hi = geo.bounding_box()
    ext = hi - lo
    half = 0.5 * float(max(ext.max(), 1e-9)) / INITIAL_CELLS_PER_SIDE
    k = np.maximum(np.ceil(ext / (2.0 * half) - 1e-9), 1).astype(int)
    start = 0.5 * (lo + hi) - half * (k - 1)
    gx, gy = np.meshgrid(start[0] + 2.0 * half * np.arange(k[0]), start[1] + 2.0 * half * np.arange(k[1]))
    return np.column_stack((gx.ravel(), gy.ravel())), half


def _segment_max(keys: np.ndarray, vals: np.ndarray, n: int) -> np.ndarray:
    out = np.full(n, -np.inf)
    if keys.size:
        np.maximum.at(out, keys, vals)
    return out


def _over_budget(count: np.ndarray, open_: np.ndarray, remaining: int) -> np.ndarray:
    """Slots to stop because the next level would exceed the budget: the ones with most cells first."""
    idx = np.flatnonzero(open_)
    order = idx[np.argsort(count[idx], kind="stable")]  # fewest cells first keep going
    fits = np.cumsum(4 * count[order]) <= remaining
    stop = np.zeros(count.size, bool)
    stop[order[~fits]] = True
    return stop
