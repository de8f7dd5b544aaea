"""One scenario's NLP: parameter values, bounds and CRB rows for the solver of ``problem.py``.

``TrajectoryNlp.solve`` takes a start (trajectory and shares), the CRB rows (which window,
which point, tracked or fixed) and an optional trust region, builds the solver for exactly
those rows, and runs IPOPT. It never decides feasibility: the caller checks every
solution exactly.
"""
from __future__ import annotations

import contextlib
import dataclasses
import time
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from uav_isac_ros.model.crb import crb_for_windows, crb_position_gradient, window_positions
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.system import Model
from uav_isac_ros.model.scaling import default_unit_m
from uav_isac_ros.methods.nlp.maxima import Feature
from uav_isac_ros.methods.nlp.problem import STEP_MARGIN, Layout, build
from uav_isac_ros.methods.nlp.maxima_motion import arc_maps, point_maps


BUILT_KEPT = 4  # built solvers kept per scenario
MATCH_STEPS = 0.25  # a warm start hands a row's multipliers to a new row of its slot within this many delta*V
ALL_DISCS = 64  # Omega with at most this many discs enters every solve whole ...
SEED_DISCS = 32  # ... a larger one as a working set: this many spread over its discs, plus per slot
DISCS_PER_SLOT = 3  # the tightest discs at the start (and, after a solve, the most violated ones left out)
DISC_ROUNDS = 8  # re-solves of one call with the discs its solution violated, at most


@dataclass(frozen=True)
class CrbRow:
    """One CRB constraint: window ``slot`` at the point ``feature.point_m``; a tracked row's point
    follows the window's local maximum along the feature's free coordinates."""

    slot: int
    feature: Feature
    tracked: bool = True


@dataclass(frozen=True)
class Duals:
    """A solve's multipliers, to warm-start the next round (rows matched by slot and position)."""

    lam_x: np.ndarray  # bound multipliers of the trajectory, shares and tau (the same in every layout)
    lam_fixed: np.ndarray  # constraint multipliers of the throughput, simplex, speed and Omega blocks
    rows: tuple[CrbRow, ...]  # the rows in the order of the layout (linear, then arc)
    lam_rows: np.ndarray  # the rows' constraint multipliers
    lam_slack: np.ndarray  # the bound multipliers of the rows' slacks
    disc_ids: Optional[np.ndarray] = None  # the Omega discs of ``lam_fixed``'s last block (None: all of them)


@dataclass(frozen=True)
class NlpSolution:
    status: str  # IPOPT's return status
    success: bool
    xy_m: np.ndarray
    shares: np.ndarray
    min_throughput_bits_per_hz: float  # the NLP's own value of tau (not checked)
    slack: float  # the largest elastic slack of a CRB row (log units): 0 when the NLP met every row
    iterations: int
    solve_s: float
    build_s: float  # time to build the graph and the solver for these rows
    rows_used: int
    duals: Optional[Duals] = None


def failed_solution(status: str, num_slots: int, num_users: int, rows_used: int, solve_s: float = 0.0) -> NlpSolution:
    """A solve that produced nothing to check (the solver raised): non-finite, and its status says why."""
    return NlpSolution(status, False, np.full((num_slots, 2), np.nan), np.full((num_slots, num_users), np.nan),
                       float("nan"), float("nan"), 0, solve_s, 0.0, rows_used, None)


def solve_or_fail(nlp: "TrajectoryNlp", *args, **kwargs) -> NlpSolution:
    """``nlp.solve``, with an error raised by the solver (CasADi raises ``RuntimeError`` when an evaluation
    inside IPOPT fails) turned into a failed solution whose status names it: the caller records it and
    carries on from where it was."""
    try:
        return nlp.solve(*args, **kwargs)
    except RuntimeError as exc:
        text = str(exc).strip().splitlines()
        return failed_solution(f"error: {type(exc).__name__}: {text[-1][:200] if text else ''}", nlp.model.num_slots,
                               nlp.users_m.shape[0], len(args[2]) if len(args) > 2 else 0)


ROBUST_FIRST_MARGIN = 0.002  # with a tracking tolerance, the first margin floor: the certificate's second-order excess
# at eps 0.5-1 m on the paper's scenario is 0.1-0.3 %, so a plan at the very limit would be undecided; ...
ROBUST_MARGIN_PER_EPS2 = 2.0  # ... and at least this times (eps / altitude)^2 (``first_robust_margin``)


def first_robust_margin(model: Model) -> float:
    """The first margin floor of robust CRB rows: ``max(ROBUST_FIRST_MARGIN, ROBUST_MARGIN_PER_EPS2 (eps / H)^2)``.

    The certificate proves a window's worst case over the displacement discs with an excess of second order in
    eps relative to the distances (``certificate/robust.py``), so a candidate planned closer to the limit than that
    is undecided, and each undecided candidate costs a whole certificate. Measured on the paper's scenario at xi 2.5
    (H = 20 m): the first accepted candidates lay 2.5 % below the limit at 2 m, 1.1 % at 3 m (with the displacement
    split), and at 5 m a candidate 6.7 % below it was still undecided."""
    ratio = model.tracking_tolerance_m / model.altitude_m
    return max(ROBUST_FIRST_MARGIN, ROBUST_MARGIN_PER_EPS2 * ratio * ratio) if ratio > 0.0 else 0.0


class TrajectoryNlp:
    """The NLP of one scenario (users, Omega, model constants) in the scaled unit."""

    def __init__(self, model: Model, users_m: np.ndarray, omega: Omega, margin: float,
                 fixed_start_m: Optional[np.ndarray] = None, max_iterations: int = 3000, penalty: float = 10.0):
        self.model = model
        self.unit_m = default_unit_m(model)
        self.users_m = np.asarray(users_m, float)
        self.omega = omega
        self.margin = margin
        # a tracking tolerance: the CRB rows are the robust ones (``kernels._crb_core``), except inside
        # ``nominal_rows``; ``margin_floor``: the margin undecided robust candidates showed (kept across exchanges)
        self.robust_rows = model.tracking_tolerance_m > 0.0
        self.margin_floor = first_robust_margin(model) if self.robust_rows else 0.0
        # robust rows: the smallest margin an accepted iterate was planned at, and the largest below it whose
        # candidate the certificate left undecided (``exchange.py``; the re-relaxation bisects between them)
        self.proven_margin = np.inf
        self.undecided_margin = 0.0
        self.fixed_start_m = None if fixed_start_m is None else np.asarray(fixed_start_m, float)
        self.max_iterations = max_iterations
        self.penalty = penalty  # weight of the CRB rows' elastic slack (log units) against tau (t_ref units)
        self._built: dict = {}  # (layout, warm start) -> Compiled, the most recent last
        self._discs: Optional[np.ndarray] = None  # the working set of Omega's discs (``solve``), grown across calls

    def _solver(self, lay: Layout, warm_start: bool):
        """The built solver of a layout (rows by slot and kind): consecutive rounds often keep their rows'
        slots, so the last few are kept (every number is a parameter; the structure is the layout)."""
        key = (lay, warm_start)
        comp = self._built.pop(key, None)
        if comp is None:
            comp = build(lay, self.max_iterations, warm_start=warm_start)
        self._built[key] = comp  # most recent last
        while len(self._built) > BUILT_KEPT:
            self._built.pop(next(iter(self._built)))
        return comp

    def _scalars(self, t_ref: float, margin: Optional[float] = None) -> np.ndarray:
        u, m = self.unit_m, self.model
        margin = self.margin if margin is None else margin
        return np.array([t_ref, m.crb_max_m2 * (1.0 - margin) / u**2, m.g0_m2 / u**2, m.altitude_m / u,
                         m.eta_m2 / u**2, m.slot_s, m.max_step_m / u, self.penalty, m.tracking_tolerance_m / u])

    @contextlib.contextmanager
    def nominal_rows(self):
        """Within: the CRB rows at the poses only (a continuation path at relaxed limits needs no robust rows)."""
        saved, self.robust_rows = self.robust_rows, False
        try:
            yield self
        finally:
            self.robust_rows = saved

    def solve(self, xy_m: np.ndarray, shares: np.ndarray, rows: list[CrbRow], t_ref: float,
              time_limit_s: float, should_stop: Callable[[], bool] = lambda: False,
              trust_region_m: Optional[float] = None, margin: Optional[float] = None,
              warm: Optional[Duals] = None) -> NlpSolution:
        """Run IPOPT from (xy_m, shares) with the given CRB rows, against xi (1 - margin); ``warm``:
        the multipliers of a previous round (whose solution should be this start).

        An Omega of more than ``ALL_DISCS`` discs (a polygon of many vertices: N x J rows would make
        every IPOPT iteration slow) enters as a working set kept across calls: seeded with discs spread
        over Omega and the tightest ones of every slot at the start; a solution that violates a disc
        left out (beyond the NLP's own margin) is solved again, warm, with the most violated ones of
        each slot added, up to ``DISC_ROUNDS`` times. The caller's exact check judges the result as ever.
        """
        if self.omega.radii_m.size <= ALL_DISCS:
            return self._solve_once(xy_m, shares, rows, t_ref, time_limit_s, should_stop, trust_region_m, margin,
                                    warm, None)
        deadline = time.perf_counter() + max(time_limit_s, 0.0)
        self._grow_discs(self._disc_excess(np.asarray(xy_m, float)), seed=True)
        iterations, solve_s = 0, 0.0
        for _ in range(DISC_ROUNDS + 1):
            sol = self._solve_once(xy_m, shares, rows, t_ref, deadline - time.perf_counter(), should_stop,
                                   trust_region_m, margin, warm, self._discs)
            iterations, solve_s = iterations + sol.iterations, solve_s + sol.solve_s
            if not np.all(np.isfinite(sol.xy_m)) or should_stop() or time.perf_counter() >= deadline:
                break
            excess = self._disc_excess(sol.xy_m)
            if not self._grow_discs(excess, seed=False):
                break
            xy_m, shares, warm = sol.xy_m, sol.shares, sol.duals  # again from here, with the discs it violated
        return dataclasses.replace(sol, iterations=iterations, solve_s=solve_s)

    def _disc_excess(self, xy_m: np.ndarray) -> np.ndarray:
        """|q_n - c_j|^2 / r_j^2 - (1 - STEP_MARGIN), (N, J): > 0 where the NLP's Omega row would be violated
        (slot 0 of a fixed start excluded, as in the NLP)."""
        om = self.omega
        d2 = ((xy_m[:, None, :] - om.centers_m[None, :, :]) ** 2).sum(-1) / om.radii_m[None, :] ** 2
        out = d2 - (1.0 - STEP_MARGIN)
        if self.fixed_start_m is not None:
            out[0] = -np.inf
        return out

    def _grow_discs(self, excess: np.ndarray, seed: bool) -> bool:
        """Add to the working set, per slot, the ``DISCS_PER_SLOT`` discs of largest excess (with ``seed``:
        whatever their excess, plus ``SEED_DISCS`` spread ones; else only violated ones). True if any was added."""
        j = excess.shape[1]
        have = np.zeros(j, bool)
        if self._discs is not None:
            have[self._discs] = True
        before = int(have.sum())
        if seed and self._discs is None:
            have[np.unique(np.linspace(0, j - 1, SEED_DISCS).round().astype(int))] = True
        cand = np.where(have[None, :], -np.inf, excess)
        top = np.argsort(-cand, axis=1)[:, :DISCS_PER_SLOT]  # (N, DISCS_PER_SLOT)
        val = np.take_along_axis(cand, top, axis=1)
        pick = np.isfinite(val) if seed else val > 0.0
        have[top[pick]] = True
        self._discs = np.flatnonzero(have)
        return int(have.sum()) > before

    def _solve_once(self, xy_m: np.ndarray, shares: np.ndarray, rows: list[CrbRow], t_ref: float,
                    time_limit_s: float, should_stop: Callable[[], bool], trust_region_m: Optional[float],
                    margin: Optional[float], warm: Optional[Duals], disc_ids: Optional[np.ndarray]) -> NlpSolution:
        """One IPOPT run with the Omega discs ``disc_ids`` (None: all)."""
        margin = self.margin if margin is None else margin
        u, model = self.unit_m, self.model
        xy = np.asarray(xy_m, float)
        linear = [r for r in rows if not (r.tracked and r.feature.kind == "arc")]
        arcs = [r for r in rows if r.tracked and r.feature.kind == "arc"]
        disc_ids_all = np.arange(self.omega.radii_m.size) if disc_ids is None else disc_ids
        centers_m, radii_m = self.omega.centers_m[disc_ids_all], self.omega.radii_m[disc_ids_all]
        lay = Layout(model.num_slots, self.users_m.shape[0], model.localization_slots, radii_m.size,
                     tuple(int(r.slot) for r in linear), tuple(int(r.slot) for r in arcs),
                     robust=self.robust_rows, spline=model.spline)
        comp = self._solver(lay, warm is not None)
        n, k = lay.n, lay.k
        z0 = np.zeros(lay.num_variables)
        lbx, ubx = np.full(lay.num_variables, -np.inf), np.full(lay.num_variables, np.inf)
        z0[lay.x], z0[lay.y] = xy[:, 0] / u, xy[:, 1] / u
        z0[lay.a] = np.asarray(shares, float).ravel()
        lbx[lay.a], ubx[lay.a] = 0.0, 1.0
        lbx[lay.rho] = 0.0
        z0[lay.tau] = float(model.throughput_bits_per_hz(xy, shares, self.users_m).min()) / t_ref
        if trust_region_m is not None:
            for sl in (lay.x, lay.y):
                lbx[sl], ubx[sl] = z0[sl] - trust_region_m / u, z0[sl] + trust_region_m / u
        p = np.zeros(lay.num_parameters)
        p[lay.p_scalars] = self._scalars(t_ref, margin)
        p[lay.p_users] = np.concatenate((self.users_m[:, 0], self.users_m[:, 1])) / u
        p[lay.p_discs] = np.concatenate((centers_m[:, 0] / u, centers_m[:, 1] / u, radii_m / u))
        lbg, ubg = np.full(lay.num_constraints, -np.inf), np.zeros(lay.num_constraints)
        lbg[lay.g_throughput], ubg[lay.g_throughput] = 0.0, np.inf
        lbg[lay.g_simplex], ubg[lay.g_simplex] = 1.0, 1.0
        ubg[lay.g_speed] = 1.0 - STEP_MARGIN
        ubg[lay.g_motion] = 1.0 - STEP_MARGIN
        if lay.spline:  # delta^2 A in the scaled unit (``problem.spline_rows_matrix``)
            p[lay.p_motion] = model.slot_s**2 * model.max_acceleration_mps2 / u
        ubg[lay.g_omega] = 1.0 - STEP_MARGIN
        if self.fixed_start_m is not None:
            for sl, c in ((lay.x, 0), (lay.y, 1)):
                lbx[sl.start] = ubx[sl.start] = z0[sl.start] = self.fixed_start_m[c] / u
            ubg[lay.g_omega.start:lay.g_omega.start + lay.discs] = np.inf  # slot 0 is the fixed start, in Omega
        p[lay.p_linear] = self._linear_params(xy, linear).ravel()
        p[lay.p_arc] = self._arc_params(xy, arcs).ravel()
        ordered = tuple(linear + arcs)
        if ordered:  # each slack starts at its row's violation (log units), so the start meets every row
            pts = np.array([r.feature.point_m for r in ordered], float)
            slots = np.array([r.slot for r in ordered], int)
            if lay.robust:  # the robust row's value: Phi + eps sum_n |dPhi/dq_n| (``kernels._crb_core``)
                phi, slopes = crb_position_gradient(model, window_positions(model, xy, slots), pts)
                phi = phi + model.tracking_tolerance_m * np.linalg.norm(slopes, axis=-1).sum(1)
            else:
                phi = crb_for_windows(model, xy, slots, pts)
            over = np.log(np.maximum(phi, 1e-300) / (model.crb_max_m2 * (1.0 - margin)))
            z0[lay.rho] = np.clip(np.nan_to_num(over, nan=50.0, posinf=50.0), 0.0, 50.0)
        deadline = time.perf_counter() + max(time_limit_s, 0.0)
        comp.hook.should_stop = lambda: should_stop() or time.perf_counter() > deadline
        args = dict(x0=z0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if warm is not None:
            lam_g0 = np.zeros(lay.num_constraints)
            lam_g0[:lay.g_linear.start] = _fixed_multipliers(warm, lay, disc_ids_all)
            match = _match_rows(ordered, warm.rows, MATCH_STEPS * model.max_step_m)
            hit = match >= 0
            lam_rows, lam_slack = np.zeros(len(ordered)), np.zeros(len(ordered))
            lam_rows[hit], lam_slack[hit] = warm.lam_rows[match[hit]], warm.lam_slack[match[hit]]
            lam_g0[lay.g_linear.start:] = lam_rows
            lam_x0 = np.zeros(lay.num_variables)
            lam_x0[:lay.num_fixed_variables] = warm.lam_x
            lam_x0[lay.rho] = lam_slack
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        t0 = time.perf_counter()
        sol = comp.solver(**args)
        stats = comp.solver.stats()
        solve_s = time.perf_counter() - t0
        z = np.asarray(sol["x"], float).ravel()
        out_xy = np.column_stack((z[lay.x], z[lay.y])) * u
        if self.fixed_start_m is not None:
            out_xy[0] = self.fixed_start_m
        a = np.clip(z[lay.a].reshape(n, k), 0.0, None)
        a = a / np.maximum(a.sum(axis=1, keepdims=True), 1e-300)
        lam_g = np.asarray(sol["lam_g"], float).ravel()
        lam_x = np.asarray(sol["lam_x"], float).ravel()
        duals = Duals(lam_x[:lay.num_fixed_variables].copy(), lam_g[:lay.g_linear.start].copy(), ordered,
                      lam_g[lay.g_linear.start:].copy(), lam_x[lay.rho].copy(), disc_ids_all.copy())
        return NlpSolution(str(stats.get("return_status", "")), bool(stats.get("success", False)), out_xy, a,
                           float(z[lay.tau]) * t_ref, float(z[lay.rho].max(initial=0.0)), int(stats.get("iter_count", 0)),
                           solve_s, comp.build_s,
                           len(rows), duals)

    def _windows(self, xy: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """Each row's window coordinates [x of the L slots, y of them] in the scaled unit, (R, 2L)."""
        n, l = self.model.num_slots, self.model.localization_slots
        w = (slots[:, None] + np.arange(l)) % n
        return np.concatenate((xy[w, 0], xy[w, 1]), axis=1) / self.unit_m

    def _linear_params(self, xy: np.ndarray, rows: list[CrbRow]) -> np.ndarray:
        """(R, 2 + 4L): o, B (x row, y row) per row; B from ``maxima_motion.point_maps`` (0 for fixed points)."""
        l = self.model.localization_slots
        if not rows:
            return np.zeros((0, 2 + 4 * l))
        u, sc = self.unit_m, self._scalars(1.0)
        slots = np.array([r.slot for r in rows], int)
        pts = np.array([r.feature.point_m for r in rows], float) / u
        kinds = np.array([r.feature.kind if r.tracked else "fixed" for r in rows], dtype=object)
        dirs = np.array([r.feature.direction if r.feature.direction is not None else np.zeros(2) for r in rows], float)
        qw = self._windows(xy, slots)
        b = point_maps(qw, pts, kinds, dirs, sc[3], sc[4])  # (R, 2, 2L)
        out = np.empty((len(rows), 2 + 4 * l))
        out[:, 0:2] = pts - np.einsum("rij,rj->ri", b, qw)
        out[:, 2:2 + 2 * l], out[:, 2 + 2 * l:2 + 4 * l] = b[:, 0, :], b[:, 1, :]
        return out

    def _arc_params(self, xy: np.ndarray, rows: list[CrbRow]) -> np.ndarray:
        """(R, 4 + 2L): c, rho, theta_0, b per row; b from ``maxima_motion.arc_maps``."""
        l = self.model.localization_slots
        if not rows:
            return np.zeros((0, 4 + 2 * l))
        u, sc = self.unit_m, self._scalars(1.0)
        slots = np.array([r.slot for r in rows], int)
        cen = np.array([r.feature.center_m for r in rows], float) / u
        rad = np.array([r.feature.radius_m for r in rows], float) / u
        pts = np.array([r.feature.point_m for r in rows], float) / u
        th0 = np.arctan2(pts[:, 1] - cen[:, 1], pts[:, 0] - cen[:, 0])
        qw = self._windows(xy, slots)
        b = arc_maps(qw, th0, cen, rad, sc[3], sc[4])  # (R, 2L)
        out = np.empty((len(rows), 4 + 2 * l))
        out[:, 0:2], out[:, 2] = cen, rad
        out[:, 3] = th0 - (b * qw).sum(1)
        out[:, 4:4 + 2 * l] = b
        return out


def _fixed_multipliers(warm: Duals, lay: Layout, disc_ids: np.ndarray) -> np.ndarray:
    """The warm start's multipliers of the throughput, simplex, speed and Omega blocks in ``lay``, whose Omega
    block has the discs ``disc_ids``: a disc of the earlier set hands its column over, a new one starts at 0."""
    omega = lay.g_omega
    out = np.zeros(omega.stop)
    out[:omega.start] = warm.lam_fixed[:omega.start]
    old_ids = disc_ids if warm.disc_ids is None else warm.disc_ids
    old = warm.lam_fixed[omega.start:].reshape(lay.n, old_ids.size)
    new = np.zeros((lay.n, disc_ids.size))
    pos = np.searchsorted(old_ids, disc_ids)
    hit = (pos < old_ids.size) & (old_ids[np.minimum(pos, old_ids.size - 1)] == disc_ids)
    new[:, hit] = old[:, pos[hit]]
    out[omega.start:] = new.ravel()
    return out


def _match_rows(new: tuple[CrbRow, ...], old: tuple[CrbRow, ...], match_m: float) -> np.ndarray:
    """For each new row, the index of the old row of the same slot and kind nearest to its point
    (within ``match_m``), whose multipliers it takes over; -1 where none matches."""
    out = np.full(len(new), -1)
    if not new or not old:
        return out
    kind = lambda r: r.tracked and r.feature.kind == "arc"  # noqa: E731 (the two row blocks)
    slot_new, kind_new = np.array([r.slot for r in new]), np.array([kind(r) for r in new])
    slot_old, kind_old = np.array([r.slot for r in old]), np.array([kind(r) for r in old])
    p_new = np.array([r.feature.point_m for r in new], float)
    p_old = np.array([r.feature.point_m for r in old], float)
    d = np.linalg.norm(p_new[:, None, :] - p_old[None, :, :], axis=-1)
    d[(slot_new[:, None] != slot_old[None, :]) | (kind_new[:, None] != kind_old[None, :])] = np.inf
    j = np.argmin(d, axis=1)
    hit = d[np.arange(len(new)), j] <= match_m
    out[hit] = j[hit]
    return out
