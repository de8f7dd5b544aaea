"""``certify(..., tracking_tolerance_m=eps)`` end to end, against a held-out probe.

The probe is independent of the project's code except the scenario's constants (H, eta, L, N, the disc D): its
own FIM in matrix form, its own gradient, a multi-start projected ascent over the target in D and the L
displacements in their discs (started from its own grid maximum of D, its own first-order worst displacements and
random points), polished by scipy's SLSQP, and the value at the best point found evaluated exactly in rational
arithmetic. Per slot the proven upper bound must be at least that value; the lower bound must be attained by
the reported displaced flight (recomputed here exactly); eps = 0 changes nothing; the lower bounds grow with eps;
a plan made at eps = 0 against crb_max_m2 = 2.5 is refused at eps = 2 with displaced witnesses above the limit.

Trajectories: circle loops of radius 60 m and 90 m around the paper's disc (radius 50 m, altitude 20 m, 25 slots,
L = 5), and the plan of ``config/paper.yaml`` with crb_max_m2 = 2.5 (made once per module).
"""
from __future__ import annotations

from collections import defaultdict
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from uav_isac_ros.certificate import certify
from uav_isac_ros.planner.pipeline import plan
from uav_isac_ros.scenario import load_scenario, model_of

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"
SHRINK = 1.0 - 1e-9
LIMIT = 2.5
OPEN_LIMIT = 1e3  # a limit that does not bind: gap mode decides the cells, so the bounds are tight
TOL = 1e-3
STATS: dict = defaultdict(list)


# -- the held-out probe ---------------------------------------------------------------------------


def phi_and_grad(q, s, h, eta):
    """Phi (R,) and dPhi/da_n (R, L, 2), a_n = q_n - s, from J = sum w a a^T and dPhi = -tr(J^-2 dJ)."""
    a = q - s[:, None, :]
    t = (a * a).sum(-1) + h * h
    w = eta / t**3 + 8.0 / t**2
    wp = -3.0 * eta / t**4 - 16.0 / t**3
    jm = np.einsum("rl,rli,rlj->rij", w, a, a)
    det = jm[:, 0, 0] * jm[:, 1, 1] - jm[:, 0, 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ok = det > 0.0
        phi = np.where(ok, (jm[:, 0, 0] + jm[:, 1, 1]) / np.where(ok, det, 1.0), np.inf)
        inv = np.stack((np.stack((jm[:, 1, 1], -jm[:, 0, 1]), -1), np.stack((-jm[:, 0, 1], jm[:, 0, 0]), -1)), -2)
        m2 = (inv / det[:, None, None]) @ (inv / det[:, None, None])
        ma = np.einsum("rij,rlj->rli", m2, a)
        ga = -(2.0 * wp * (a * ma).sum(-1))[..., None] * a - 2.0 * w[..., None] * ma
    return phi, ga


def exact_phi(q, s, h, eta):
    """Phi at one window (L, 2) and target (2,), exactly on the float inputs."""
    h2, e = Fraction(h) ** 2, Fraction(eta)
    sx, sy = Fraction(float(s[0])), Fraction(float(s[1]))
    jxx = jyy = jxy = Fraction(0)
    for x, y in q:
        u, v = Fraction(float(x)) - sx, Fraction(float(y)) - sy
        t = u * u + v * v + h2
        w = e / (t * t * t) + 8 / (t * t)
        jxx, jyy, jxy = jxx + w * u * u, jyy + w * v * v, jxy + w * u * v
    det = jxx * jyy - jxy * jxy
    return (jxx + jyy) / det if det > 0 else float("inf")


def within(q, x, eps):
    e2 = Fraction(eps) ** 2
    return all((Fraction(float(a)) - Fraction(float(b))) ** 2 + (Fraction(float(c)) - Fraction(float(d))) ** 2 <= e2
               for (a, c), (b, d) in zip(q, x))


def in_disc(s, centre, radius, slack=0.0):
    """|s - centre| <= radius (1 + slack), exactly."""
    dx, dy = Fraction(float(s[0])) - Fraction(centre[0]), Fraction(float(s[1])) - Fraction(centre[1])
    return dx * dx + dy * dy <= (Fraction(radius) * (1 + Fraction(slack))) ** 2


def _proj_disc(z):
    n = np.linalg.norm(z, axis=-1, keepdims=True)
    return z * np.minimum(1.0, SHRINK / np.maximum(n, 1e-300))


class Probe:
    """Targets s = c + rad z (|z| <= 1), displacements eps y_n (|y_n| <= 1) for windows of poses x (R, L, 2)."""

    def __init__(self, x, c, rad, eps, h, eta):
        self.x, self.c, self.rad, self.eps, self.h, self.eta = x, np.asarray(c, float), rad, eps, h, eta

    def points(self, z, y):
        return self.x + self.eps * y, self.c + self.rad * z

    def fg(self, z, y, x=None):
        q, s = self.points(z, y) if x is None else (x + self.eps * y, self.c + self.rad * z)
        phi, ga = phi_and_grad(q, s, self.h, self.eta)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(np.isfinite(phi) & (phi > 0), np.log(phi), np.inf)
            g = ga / phi[:, None, None]
        return f, -self.rad * g.sum(1), self.eps * g

    def ascend(self, z, y, iters=300):
        z, y = _proj_disc(z), _proj_disc(y)
        f, gz, gy = self.fg(z, y)
        alpha = np.full(z.shape[0], 0.1)
        for _ in range(iters):
            norm = np.sqrt((gz * gz).sum(-1) + (gy * gy).sum((-1, -2)))
            good = np.isfinite(norm) & (norm > 0) & np.isfinite(f) & (alpha > 1e-13)
            if not np.any(good):
                break
            step = np.where(good, alpha / np.where(good, norm, 1.0), 0.0)
            z2, y2 = _proj_disc(z + step[:, None] * gz), _proj_disc(y + step[:, None, None] * gy)
            f2, gz2, gy2 = self.fg(z2, y2)
            up = good & (f2 > f)
            z[up], y[up], f[up], gz[up], gy[up] = z2[up], y2[up], f2[up], gz2[up], gy2[up]
            alpha = np.where(up, alpha * 1.6, alpha * 0.5)
        return z, y, f

    def polish(self, x1, z0, y0):
        L = y0.shape[0]

        def fun(v):
            f, gz, gy = self.fg(v[:2][None], v[2:].reshape(1, L, 2), x=x1[None])
            if not np.isfinite(f[0]):
                return 1e30, np.zeros_like(v)
            return -f[0], -np.concatenate((gz[0], gy[0].ravel()))

        def disc(k):
            return {"type": "ineq", "fun": lambda v: 1.0 - v[k] ** 2 - v[k + 1] ** 2,
                    "jac": lambda v: np.where(np.arange(v.size) == k, -2.0 * v[k],
                                              np.where(np.arange(v.size) == k + 1, -2.0 * v[k + 1], 0.0))}

        v0 = np.concatenate((z0, y0.ravel()))
        res = minimize(fun, v0, jac=True, method="SLSQP", bounds=[(-1.0, 1.0)] * v0.size,
                       constraints=[disc(k) for k in range(0, v0.size, 2)], options={"maxiter": 300, "ftol": 1e-15})
        return _proj_disc(res.x[:2]), _proj_disc(res.x[2:].reshape(L, 2))


def probe_max(model, xy, eps, centre, radius, seed=0, grid_m=2.5, top=3, randoms=3):
    """Per start slot: the best (value exact, echo positions, target) the probe finds over D x discs."""
    n, L, h, eta = xy.shape[0], model.localization_slots, model.altitude_m, model.eta_m2
    rng = np.random.default_rng(seed)
    wins = xy[(np.arange(n)[:, None] + np.arange(L)) % n]  # (N, L, 2), cyclic windows
    g = np.arange(-radius, radius + grid_m, grid_m)
    gx, gy = np.meshgrid(g, g)
    grid = np.column_stack((gx.ravel(), gy.ravel()))
    grid = grid[(grid**2).sum(1) <= radius**2]
    ang = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    grid = np.vstack((grid, radius * SHRINK * np.column_stack((np.cos(ang), np.sin(ang))))) + np.asarray(centre)
    zs, ys, rows = [], [], []
    for m in range(n):
        phi, ga = phi_and_grad(np.broadcast_to(wins[m], (len(grid), L, 2)), grid, h, eta)
        best = np.argsort(-np.where(np.isfinite(phi), phi, -np.inf))[:top]
        for b in best:
            z = (grid[b] - centre) / radius
            unit = ga[b] / np.maximum(np.linalg.norm(ga[b], axis=-1, keepdims=True), 1e-300)
            for y in (np.zeros((L, 2)), unit):  # undisplaced, and this probe's own first-order worst case
                zs.append(z), ys.append(y), rows.append(m)
        for _ in range(randoms):
            a = rng.uniform(0, 2 * np.pi, L)
            zs.append(rng.uniform(-0.7, 0.7, 2)), ys.append(np.column_stack((np.cos(a), np.sin(a)))), rows.append(m)
    rows = np.array(rows)
    pr = Probe(wins[rows], centre, radius, eps, h, eta)
    z, y, f = pr.ascend(np.array(zs), np.array(ys))
    out = []
    for m in range(n):
        idx = np.flatnonzero(rows == m)
        b = idx[np.argmax(f[idx])]
        one = Probe(wins[m][None], centre, radius, eps, h, eta)
        zp, yp = pr.polish(wins[m], z[b], y[b])
        if one.fg(zp[None], yp[None])[0][0] > f[b]:
            z[b], y[b] = zp, yp
        q, s = one.points(z[b][None], y[b][None])
        assert within(q[0], wins[m], eps) and in_disc(s[0], centre, radius)
        out.append((exact_phi(q[0], s[0], h, eta), q[0], s[0]))
    return out, wins


# -- scenario, trajectories ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def paper():
    sc = load_scenario(PAPER).with_updates(crb_max_m2=LIMIT)
    regions = sc.to_dict()["sensing_regions"]
    assert len(regions) == 1 and "circle" in regions[0]
    disc = regions[0]["circle"]
    return sc, model_of(sc), tuple(float(c) for c in disc["center"]), float(disc["radius"])


@pytest.fixture(scope="module")
def planned(paper):
    sc, model, _, _ = paper
    res = plan(sc)
    assert res.xy_m is not None and res.certificate is not None and res.certificate.proven
    return np.array(res.xy_m, float)


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    if STATS:
        print("\n== certify(tracking_tolerance_m): per-slot ratios to the probe maximum ==")
        for key in sorted(STATS, key=str):
            r = np.array(STATS[key])
            print(f"{key}: n={r.size} median={np.median(r):.6g} max={r.max():.6g} min={r.min():.12g}")


def _loop(model, radius):
    ang = 2 * np.pi * np.arange(model.num_slots) / model.num_slots
    return radius * np.column_stack((np.cos(ang), np.sin(ang)))


def _check_witnesses(cert, model, wins, eps, centre, radius, slots):
    """The lower bound is attained: Phi at the displaced witness flight (exact) equals it, every witness echo
    position is within eps of its pose, and the witness target is in D."""
    h, eta = model.altitude_m, model.eta_m2
    qw = cert.per_slot_witness_positions_m
    assert qw is not None and qw.shape == (model.num_slots, model.localization_slots, 2)
    for m in slots:
        s = cert.per_slot_witness_m[m]
        # a witness projected onto the rim may lie outside D by rounding (an ulp of the radius; see the report)
        assert in_disc(s, centre, radius, slack=1e-14), (m, s.tolist())
        assert within(qw[m], wins[m], eps), (m, qw[m], wins[m], eps)
        ex = exact_phi(qw[m], s, h, eta)
        lo = cert.per_slot_lower_bound_m2[m]
        assert lo <= ex and float(ex) == pytest.approx(lo, rel=1e-9), (m, lo, float(ex))
        ph, _ = phi_and_grad(qw[m][None], s[None], h, eta)
        assert ph[0] == pytest.approx(lo, rel=1e-9)


# -- 5. end to end ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("which,eps,limit", [("loop90", 1.0, OPEN_LIMIT), ("loop60", 0.5, OPEN_LIMIT),
                                             ("plan", 0.5, OPEN_LIMIT), ("plan", 2.0, OPEN_LIMIT),
                                             ("plan", 0.5, LIMIT)])
def test_per_slot_upper_bound_covers_the_held_out_probe_and_the_witness_is_attained(paper, planned, which, eps, limit):
    sc, model, centre, radius = paper
    xy = planned if which == "plan" else _loop(model, 90.0 if which == "loop90" else 60.0)
    cert = certify(model, sc.region, xy, limit_m2=limit, tolerance=TOL, tracking_tolerance_m=eps)
    assert cert.tracking_tolerance_m == eps
    found, wins = probe_max(model, xy, eps, centre, radius)
    up = cert.per_slot_upper_bound_m2
    for m, (val, q, s) in enumerate(found):
        assert up[m] >= val, ("UNSOUND certify", which, eps, limit, m, up[m], float(val), q.tolist(), s.tolist())
        STATS[(f"UB/probe {which} lim={limit:g}", eps)].append(up[m] / float(val))
        STATS[(f"LB/probe {which} lim={limit:g}", eps)].append(cert.per_slot_lower_bound_m2[m] / float(val))
    if limit == OPEN_LIMIT:
        assert np.all(cert.per_slot_status == "proven")
    else:
        assert set(cert.per_slot_status) <= {"proven", "violated", "undecided"}
        assert np.all(up[cert.per_slot_status == "proven"] <= limit)
    _check_witnesses(cert, model, wins, eps, centre, radius, range(model.num_slots))
    # the probe is a real search: it reaches the undisplaced maximum and beyond
    base = certify(model, sc.region, xy, limit_m2=OPEN_LIMIT, tolerance=TOL)
    assert np.all(np.array([float(v) for v, _, _ in found]) >= base.per_slot_lower_bound_m2 * (1.0 - 1e-9))


def test_eps_zero_changes_nothing(paper, planned):
    sc, model, _, _ = paper
    for xy in (planned, _loop(model, 75.0)):
        plain = certify(model, sc.region, xy, limit_m2=LIMIT, tolerance=TOL)
        zero = certify(model, sc.region, xy, limit_m2=LIMIT, tolerance=TOL, tracking_tolerance_m=0.0)
        moved = model_of(sc.with_updates(tracking_tolerance_m=1.0))
        zero_over = certify(moved, sc.region, xy, limit_m2=LIMIT, tolerance=TOL, tracking_tolerance_m=0.0)
        for c in (zero, zero_over):
            assert c.tracking_tolerance_m == 0.0 and c.per_slot_witness_positions_m is None
            for name in ("per_slot_upper_bound_m2", "per_slot_lower_bound_m2", "per_slot_witness_m",
                         "per_slot_witness_half_m"):
                assert np.array_equal(getattr(c, name), getattr(plain, name), equal_nan=True), name
            assert list(c.per_slot_status) == list(plain.per_slot_status) and c.cells == plain.cells
        # and a model's own tolerance is the default
        own = certify(moved, sc.region, xy, limit_m2=OPEN_LIMIT, tolerance=TOL)
        given = certify(model, sc.region, xy, limit_m2=OPEN_LIMIT, tolerance=TOL, tracking_tolerance_m=1.0)
        assert own.tracking_tolerance_m == 1.0
        for name in ("per_slot_upper_bound_m2", "per_slot_lower_bound_m2", "per_slot_witness_positions_m"):
            assert np.array_equal(getattr(own, name), getattr(given, name)), name


def test_lower_bounds_grow_with_eps_and_every_upper_bound_covers_every_smaller_eps(paper, planned):
    sc, model, centre, radius = paper
    eps_list = (0.0, 0.25, 0.5, 1.0, 2.0)
    certs = [certify(model, sc.region, planned, limit_m2=OPEN_LIMIT, tolerance=TOL, tracking_tolerance_m=e)
             for e in eps_list]
    lows = np.array([c.per_slot_lower_bound_m2 for c in certs])
    ups = np.array([c.per_slot_upper_bound_m2 for c in certs])
    assert np.all(np.diff(lows, axis=0) >= 0.0), np.diff(lows, axis=0).min()
    assert np.all(lows[-1] > lows[0])  # eps = 2 m moves every slot's worst case
    # the robust maximum is monotone in eps: an upper bound at eps_j covers a value attained at any eps_i <= eps_j
    for j in range(len(eps_list)):
        for i in range(j + 1):
            assert np.all(ups[j] >= lows[i]), (eps_list[i], eps_list[j])
    wins = planned[(np.arange(model.num_slots)[:, None] + np.arange(model.localization_slots)) % model.num_slots]
    for e, c in zip(eps_list[1:], certs[1:]):
        _check_witnesses(c, model, wins, e, centre, radius, range(model.num_slots))


def test_a_plan_made_at_eps_zero_is_refused_at_eps_two_with_displaced_witnesses_above_the_limit(paper, planned):
    sc, model, centre, radius = paper
    at0 = certify(model, sc.region, planned, limit_m2=LIMIT)
    assert at0.proven
    cert = certify(model, sc.region, planned, limit_m2=LIMIT, tolerance=TOL, tracking_tolerance_m=2.0)
    bad = cert.violated_slots
    assert bad.size > 0 and not cert.proven
    wins = planned[(np.arange(model.num_slots)[:, None] + np.arange(model.localization_slots)) % model.num_slots]
    _check_witnesses(cert, model, wins, 2.0, centre, radius, bad)
    for m in bad:
        ex = exact_phi(cert.per_slot_witness_positions_m[m], cert.per_slot_witness_m[m], model.altitude_m, model.eta_m2)
        assert ex > LIMIT, (m, float(ex))
        assert cert.per_slot_upper_bound_m2[m] >= ex
    lines = cert.failures()
    assert len([ln for ln in lines if "displaced within 2 m" in ln]) == bad.size


@pytest.mark.parametrize("seed,eps", [(1, 0.25), (2, 1.0), (3, 2.0), (4, 0.5)])
def test_small_scenario_random_loops_upper_bound_covers_the_probe(scenario_dict_factory, seed, eps):
    """N = 10, L = 3, a 20 m disc: jittered loops of radius 25 m to 60 m (near-singular windows included: L = 3
    echoes nearly in line with a target of D), decide and gap mode."""
    from uav_isac_ros.scenario import Scenario

    sc = Scenario.from_dict(scenario_dict_factory())
    model = model_of(sc)
    disc = sc.to_dict()["sensing_regions"][0]["circle"]
    centre, radius = tuple(float(c) for c in disc["center"]), float(disc["radius"])
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * np.arange(model.num_slots) / model.num_slots + rng.uniform(-0.2, 0.2, model.num_slots)
    rad = rng.uniform(25.0, 60.0) + rng.normal(0.0, 5.0, model.num_slots)
    xy = np.column_stack((rad * np.cos(ang), rad * np.sin(ang)))
    found, wins = probe_max(model, xy, eps, centre, radius, seed=seed, grid_m=1.0)
    vals = np.array([float(v) for v, _, _ in found])
    limit = float(np.median(vals))  # about half the slots above it
    for lim in (limit, OPEN_LIMIT):
        cert = certify(model, sc.region, xy, limit_m2=lim, tolerance=TOL, tracking_tolerance_m=eps)
        for m, (val, q, s) in enumerate(found):
            assert cert.per_slot_upper_bound_m2[m] >= val, ("UNSOUND certify (small)", seed, eps, lim, m,
                                                            cert.per_slot_upper_bound_m2[m], float(val), q.tolist(),
                                                            s.tolist(), xy.tolist())
            if cert.per_slot_status[m] == "proven":
                assert val <= lim
            mode = "decide" if lim == limit else "gap"
            STATS[("UB/probe small", eps, mode)].append(cert.per_slot_upper_bound_m2[m] / float(val))
            STATS[("LB/probe small", eps, mode)].append(cert.per_slot_lower_bound_m2[m] / float(val))
        _check_witnesses(cert, model, wins, eps, centre, radius, range(model.num_slots))
        if lim == limit:  # every slot the probe shows above the limit is refused
            assert np.all(cert.per_slot_status[vals > lim * (1 + 1e-6)] != "proven")


def test_at_5_m_the_naive_robust_loop_is_proven_on_its_worst_slots_and_covers_the_probe(paper):
    """Issue 24: at eps = 5 m (a quarter of the altitude) the certificate decides by branching over the
    displacement discs: the eps-0 plan below xi_l (1 - 0.28) with Omega shrunk by 5 m (the naive robust plan, which
    holds at 5 m with about 7 % margin) is *proven* at the limit on its two worst slots, where the whole-disc
    bounds alone left it undecided; its bounds cover the held-out probe and its witnesses are attained."""
    from uav_isac_ros.planner.naive_robust import naive_scenario
    from uav_isac_ros.planner.problem import PlanProblem

    sc, _, centre, radius = paper
    eps = 5.0
    problem = PlanProblem.from_scenario(sc.with_updates(tracking_tolerance_m=eps))
    model = problem.model
    res = plan(naive_scenario(problem, 0.28))
    assert res.xy_m is not None
    xy = np.array(res.xy_m, float)
    at0 = certify(model, sc.region, xy, limit_m2=LIMIT, tracking_tolerance_m=0.0)
    worst = np.argsort(-at0.per_slot_lower_bound_m2)[:2]
    cert = certify(model, sc.region, xy, limit_m2=LIMIT, slots=worst, tracking_tolerance_m=eps)
    assert np.all(cert.per_slot_status[worst] == "proven"), cert.per_slot_status[worst]
    assert np.all(cert.per_slot_upper_bound_m2[worst] <= LIMIT)
    found, wins = probe_max(model, xy, eps, centre, radius)
    for m in worst:
        val = found[m][0]
        assert cert.per_slot_upper_bound_m2[m] >= val
        assert cert.per_slot_lower_bound_m2[m] <= val * (1.0 + 1e-9)
        assert val <= LIMIT  # the probe agrees: the plan holds at 5 m
        STATS[("naive 5 m: LB/probe", eps)].append(cert.per_slot_lower_bound_m2[m] / float(val))
    _check_witnesses(cert, model, wins, eps, centre, radius, worst)


@pytest.mark.parametrize("which,eps", [("plan", 2.0), ("loop90", 1.0), ("loop60", 2.0)])
def test_the_gap_floor_probe_bounds_fewer_cells_for_about_the_same_bound(paper, planned, which, eps, monkeypatch):
    """Gap mode at eps > 0 (``branch_and_bound._floor_level``): a cell whose bound is already below what a floor cell
    at its slot's best point proves is not split for the gap. Against the same certificate without it (the probe
    switched off): no more cells, every slot proven as before, the largest bound within 0.5 % of the one without
    (measured: equal on the paper's plan at 2 m), and every bound at least the slot's attained value. (Its
    soundness against the held-out probe is the test above: these are the same certificates.)"""
    import uav_isac_ros.certificate.branch_and_bound as bb

    sc, model, centre, radius = paper
    xy = planned if which == "plan" else _loop(model, 90.0 if which == "loop90" else 60.0)
    with_probe = certify(model, sc.region, xy, limit_m2=OPEN_LIMIT, tolerance=TOL, tracking_tolerance_m=eps)
    monkeypatch.setattr(bb, "FLOOR_PROBE_LEVELS", 0.0)  # the probe never runs
    without = certify(model, sc.region, xy, limit_m2=OPEN_LIMIT, tolerance=TOL, tracking_tolerance_m=eps)
    assert with_probe.cells <= without.cells
    assert np.all(with_probe.per_slot_status == "proven") and np.all(without.per_slot_status == "proven")
    assert with_probe.max_upper_bound_m2 <= without.max_upper_bound_m2 * 1.005
    assert np.all(with_probe.per_slot_upper_bound_m2 >= with_probe.per_slot_lower_bound_m2)
    STATS[(f"cells with/without the floor probe {which}", eps)].append(with_probe.cells / without.cells)


def test_the_floor_level_is_a_ladder_level_the_taylor_test_proves_or_none(paper, planned):
    """``_floor_level``: per slot the lowest of the ladder's levels (base x ``ROBUST_LADDER``, at most the limit) that
    the Taylor test proves on the floor cell at the point; -inf where none is (a base far below the CRB there)."""
    from uav_isac_ros.certificate.branch_and_bound import ROBUST_LADDER, _floor_level
    from uav_isac_ros.certificate.geometry import RegionCells
    from uav_isac_ros.certificate.robust import taylor_below_level
    from uav_isac_ros.certificate.terms import crb_bounds_of_positions, window_positions

    sc, model, _, _ = paper
    eps, half = 2.0, 0.25
    geo = RegionCells(sc.region)
    q = window_positions(model, planned, np.arange(model.num_slots))
    points = np.tile([[0.0, 0.0], [30.0, -20.0], [-49.0, 5.0]], (9, 1))[: model.num_slots]
    value = crb_bounds_of_positions(model, q, points)[1]
    base = value * np.where(np.arange(model.num_slots) % 2 == 0, 1.0, 0.2)  # odd slots: the ladder ends below the CRB
    level = _floor_level(model, geo, q, points, base, half, 0.0, eps, 1e3)
    ladder = np.asarray(ROBUST_LADDER)
    assert np.all(np.isinf(level[1::2]))
    found = np.flatnonzero(np.isfinite(level))
    assert found.size >= model.num_slots // 4
    _, cut = geo.classify(points[found], half)
    assert np.all(taylor_below_level(model, q[found], points[found], half * (1.0 + 1e-12), eps, level[found], cut))
    k = np.array([np.flatnonzero(np.isclose(ladder * b, lv, rtol=1e-15))[0] for b, lv in zip(base[found], level[found])])
    below = np.where(k > 0, base[found] * ladder[np.maximum(k - 1, 0)], np.nan)
    rows = np.flatnonzero(k > 0)
    if rows.size:  # the level below it is not proven
        _, cut_r = geo.classify(points[found][rows], half)
        assert not np.any(taylor_below_level(model, q[found][rows], points[found][rows], half * (1.0 + 1e-12), eps,
                                             below[rows], cut_r))
