"""The ``default`` method (the NLP, ``uav_isac_ros/nlp``) through ``scp.plan``: results, guarantees
and failure handling (issue 8, "Tests").

Every plan here is small (the conftest's N = 10, L = 3 scenario, or the paper's parameters with
one user and a small region). Plans shared by several tests are made once per module; their
certificates are asserted here (the conftest's autouse check only sees plans made inside a test).
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from uav_isac_ros.model.system import Model
from uav_isac_ros.methods.nlp.instance import NlpSolution, TrajectoryNlp
from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.scenario import Scenario, model_of
from uav_isac_ros.planner.pipeline import CERTIFICATE_TOLERANCE, plan
from uav_isac_ros.check.exact import exact_check

IPOPT_OUTPUT = ("Ipopt", "IPOPT", "EXIT:", "This is Ipopt", "******", "Number of Iterations", "objective    inf_pr",
                "casadi", "CasADi")


def _assert_checked(res, fixed_start_m=None):
    """A plan with a trajectory that passes the exact check (independently re-run) and carries a proven certificate."""
    assert res.feasible, res.reason
    sc = res.scenario
    model = model_of(sc)
    chk = exact_check(model, RegionAudit(sc.region), res.xy_m, fixed_start_m=fixed_start_m)
    assert chk.ok, chk.failures()
    cert = res.certificate
    assert cert is not None and cert.proven and cert.tolerance == CERTIFICATE_TOLERANCE
    assert np.all(cert.per_slot_upper_bound_m2 <= sc.crb_max_m2)
    assert res.max_crb_m2 <= sc.crb_max_m2
    assert np.all(res.schedule >= 0) and np.allclose(res.schedule.sum(1), 1.0, atol=1e-9)
    u = model.throughput_bits_per_hz(res.xy_m, res.schedule, sc.users_m)
    np.testing.assert_allclose(u, res.throughput_bits_per_hz, rtol=1e-12)
    return model


@pytest.fixture(scope="module")
def small(scenario_dict_factory) -> Scenario:
    return Scenario.from_dict(scenario_dict_factory())


@pytest.fixture(scope="module")
def cold(small):
    seen = []
    res = plan(small, method="default", progress=seen.append)
    return res, seen


@pytest.fixture(scope="module")
def scp_plan(small):
    return plan(small, method="scp")


# ---------------------------------------------------------------------------------------------
# every plan is checked; default >= scp


def test_default_plan_is_checked_and_its_records_are_consistent(cold):
    res, seen = cold
    _assert_checked(res)
    assert res.method == "default" and res.status in ("converged", "iteration_limit", "time_limit"), res.reason
    assert res.start in ("warm", "cold")
    assert seen == res.iterations
    nlp = [r for r in res.iterations if r.phase == "nlp"]
    assert nlp and any(r.accepted and r.iteration > 0 for r in nlp)
    assert any("IPOPT" in r.note for r in nlp)
    # the value returned is the best of the accepted iterates, and the "best" column never decreases
    best = np.array([r.best_min_throughput_bits_per_hz for r in res.iterations], float)
    best = best[np.isfinite(best)]
    assert np.all(np.diff(best) >= 0)
    assert res.min_throughput_bits_per_hz == pytest.approx(best[-1], rel=1e-12)
    json.dumps(res.to_json_dict(), allow_nan=False)


def test_default_beats_or_matches_scp_on_the_small_scenario(cold, scp_plan):
    res, _ = cold
    _assert_checked(scp_plan)
    assert res.min_throughput_bits_per_hz >= scp_plan.min_throughput_bits_per_hz * (1 - 1e-9), (
        res.min_throughput_bits_per_hz, scp_plan.min_throughput_bits_per_hz)


@pytest.mark.parametrize("method", ["paper", "taylor-adaptive", "taylor-fixed"])
def test_every_other_method_returns_a_checked_plan(small, method):
    res = plan(small.with_updates(max_iterations=2), method=method)
    _assert_checked(res)
    assert res.method == method


# ---------------------------------------------------------------------------------------------
# a known optimum


@pytest.mark.parametrize("user, radius", [
    ((30.0, 10.0), 30.0),
    ((45.0, 0.0), 20.0),
    ((0.0, 0.0), 20.0),  # the user inside D: the hover is above a point of the region
], ids=["user-30-10-disc-30", "user-45-0-disc-20", "user-in-disc-20"])
def test_one_user_loose_crb_hovers_over_the_user(small_scenario_dict, user, radius):
    """Only detection binds (xi_l = 1e6 m^2): the optimum hovers over the user (a vanishing loop keeps the FIM
    regular), so U <= T log2(1 + g0/H^2) and default must come within 0.1 % of it."""
    small_scenario_dict.update(users=[list(user)], crb_max_m2=1e6,
                               sensing_regions=[{"circle": {"center": [0.0, 0.0], "radius": radius}}])
    sc = Scenario.from_dict(small_scenario_dict)
    model = model_of(sc)
    assert model.detection_radius_m - radius > np.linalg.norm(user)  # the user is inside Omega
    res = plan(sc, method="default")
    _assert_checked(res)
    hover = sc.period_s * np.log2(1.0 + model.g0_m2 / sc.altitude_m**2)
    u = res.min_throughput_bits_per_hz
    assert u <= hover * (1 + 1e-12)
    assert u >= 0.999 * hover, u / hover
    # within 0.1 % of the hover bound every pose is within ~1 m of the user (log2(1 + g0/(H^2 + r^2)))
    assert np.linalg.norm(res.xy_m - np.asarray(user), axis=1).max() <= 1.5


# ---------------------------------------------------------------------------------------------
# the description of the region does not change the plan

RECT = [[-30.0, -20.0], [30.0, -20.0], [30.0, 20.0], [-30.0, 20.0]]  # 60 m x 40 m at the origin, counter-clockwise
TRIANGLE = [[-80.0, 30.0], [-60.0, 30.0], [-70.0, 50.0]]


def _invariance_plan(paper_dict, regions):
    d = dict(paper_dict)
    d.update(users=[[150.0, 130.0]], sensing_regions=regions)
    res = plan(Scenario.from_dict(d), method="default")
    _assert_checked(res)
    return res.min_throughput_bits_per_hz


def test_vertex_order_orientation_and_first_vertex_do_not_change_the_plan(paper_scenario_dict):
    values = {name: _invariance_plan(paper_scenario_dict, [{"polygon": poly}]) for name, poly in (
        ("ccw", RECT), ("cw", RECT[::-1]), ("other first vertex", RECT[2:] + RECT[:2]))}
    ref = values["ccw"]
    for name, v in values.items():
        assert v == pytest.approx(ref, rel=1e-3), values


def test_order_of_the_parts_does_not_change_the_plan(paper_scenario_dict):
    a = _invariance_plan(paper_scenario_dict, [{"polygon": RECT}, {"polygon": TRIANGLE}])
    b = _invariance_plan(paper_scenario_dict, [{"polygon": TRIANGLE[::-1]}, {"polygon": RECT[1:] + RECT[:1]}])
    assert a == pytest.approx(b, rel=1e-3)


# ---------------------------------------------------------------------------------------------
# IPOPT failures fall back to a checked plan


def _far_loop(model: Model, n: int) -> np.ndarray:
    ang = 2 * np.pi * np.arange(n) / n
    return np.column_stack((3.0 * model.detection_radius_m + 10.0 * np.cos(ang), 10.0 * np.sin(ang)))


def test_ipopt_stopped_at_once_still_gives_a_checked_plan(small, monkeypatch):
    """IPOPT allowed no iteration (every solve returns its start, Maximum_Iterations_Exceeded)."""
    real = TrajectoryNlp.__init__

    def init(self, *args, **kwargs):
        real(self, *args, **kwargs)
        self.max_iterations = 0

    monkeypatch.setattr(TrajectoryNlp, "__init__", init)
    res = plan(small, method="default")
    _assert_checked(res)
    nlp = [r for r in res.iterations if r.phase == "nlp" and r.iteration > 0 and "IPOPT" in r.note]
    assert nlp and all(r.solver_status == "Maximum_Iterations_Exceeded" for r in nlp)
    assert all("Maximum_Iterations_Exceeded" in r.note for r in nlp)


def test_a_continuation_stage_ipopt_did_not_converge_on_is_recorded_and_ends_the_path(small, monkeypatch):
    """A stage that stops at IPOPT's iteration limit ends its path there, and says so in the records (PLAN.json
    ``continuation_iterations``); the exchange still runs and the plan is checked."""
    import dataclasses

    from uav_isac_ros.methods.nlp import continuation as cont

    real = cont.solve_or_fail

    def first_stage_fails(nlp, *args, **kwargs):
        sol = real(nlp, *args, **kwargs)
        if kwargs.get("margin", 0.0) < -1.0:  # the 16 xi stage of every path (margin 1 - 16)
            return dataclasses.replace(sol, success=False, status="Maximum_Iterations_Exceeded")
        return sol

    monkeypatch.setattr(cont, "solve_or_fail", first_stage_fails)
    res = plan(small, method="default")
    _assert_checked(res)
    ended = [r for r in res.iterations if r.phase == "continuation" and "path ends at the previous stage" in r.note]
    assert ended and all(r.solver_status == "Maximum_Iterations_Exceeded" and "did not converge" in r.note
                         for r in ended)
    assert not any(r.phase == "continuation" and "continuation at 4 xi" in r.note and "ends" not in r.note
                   for r in res.iterations)  # no path went on past its failed first stage
    assert any(r.phase == "nlp" and r.iteration > 0 for r in res.iterations)


def test_ipopt_failing_with_garbage_falls_back_to_the_feasibility_phase(small, monkeypatch):
    """Every solve 'fails' with a trajectory far outside Omega (as a failed restoration can): nothing from
    IPOPT passes the check and no path adopts it; the plan returns a checked start (one of the loops, or the
    seed's feasibility phase when none of them passes), never the garbage."""
    calls = []

    def garbage(self, xy_m, shares, rows, t_ref, time_limit_s, **kwargs):
        calls.append(len(rows))
        far = _far_loop(self.model, self.model.num_slots)
        return NlpSolution("Restoration_Failed", False, far, np.asarray(shares, float), float("nan"), 0.0, 7, 0.0, 0.0,
                           len(rows))

    monkeypatch.setattr(TrajectoryNlp, "solve", garbage)
    res = plan(small, method="default")
    _assert_checked(res)
    assert calls
    starts_ok = [r for r in res.iterations if r.phase == "nlp" and r.iteration == 0 and r.accepted]
    if not starts_ok:  # no loop passed the check: the fallback ran
        assert any(r.phase == "feasibility" for r in res.iterations)
    refused = [r for r in res.iterations if r.phase == "nlp" and r.solver_status == "Restoration_Failed" and "refused" in r.note]
    assert refused and all("IPOPT Restoration_Failed" in r.note and "detection" in r.note for r in refused)
    assert not any(r.accepted for r in res.iterations if r.solver_status == "Restoration_Failed")
    assert not np.allclose(res.xy_m, _far_loop(model_of(small), small.num_slots))


def test_ipopt_raising_falls_back_and_says_why(small, monkeypatch):
    def boom(self, *args, **kwargs):
        raise RuntimeError("Error in Function::call for 'op' [IpoptInterface] at .../casadi/core/function.cpp")

    monkeypatch.setattr(TrajectoryNlp, "solve", boom)
    res = plan(small, method="default")
    _assert_checked(res)
    assert any("IpoptInterface" in r.note or "RuntimeError" in r.note for r in res.iterations)


def test_ipopt_returning_nan_is_refused_and_planning_goes_on(small, monkeypatch):
    def nan(self, xy_m, shares, rows, t_ref, time_limit_s, **kwargs):
        bad = np.full((self.model.num_slots, 2), np.nan)
        return NlpSolution("Invalid_Number_Detected", False, bad, np.full_like(np.asarray(shares, float), np.nan),
                           float("nan"), float("nan"), 3, 0.0, 0.0, len(rows))

    monkeypatch.setattr(TrajectoryNlp, "solve", nan)
    res = plan(small, method="default")
    _assert_checked(res)
    assert any("Invalid_Number_Detected" in r.note for r in res.iterations)


# ---------------------------------------------------------------------------------------------
# time limit and cancellation


def test_time_limit_holds_and_ipopt_is_bounded_by_it(small, monkeypatch):
    limit = 1.0
    solves = []
    real = TrajectoryNlp.solve

    def timed(self, xy_m, shares, rows, t_ref, time_limit_s, **kwargs):
        sol = real(self, xy_m, shares, rows, t_ref, time_limit_s, **kwargs)
        solves.append((time_limit_s, sol.solve_s, sol.status))
        return sol

    monkeypatch.setattr(TrajectoryNlp, "solve", timed)
    t0 = time.perf_counter()
    res = plan(small.with_updates(time_limit_s=limit), method="default")
    wall = time.perf_counter() - t0
    assert wall <= limit + 2.0, wall  # the final check and packaging come after the limit
    assert solves
    for budget, used, status in solves:  # each IPOPT solve stops at the time it was given (the _Stop hook)
        assert used <= max(budget, 0.0) + 0.5, (budget, used, status)
    if res.feasible:
        _assert_checked(res)
        assert res.status in ("time_limit", "converged")
    else:
        assert res.status == "failed" and res.exit_code == 4 and res.reason


def test_a_time_limit_too_short_for_any_nlp_solve_still_ends_clearly(small):
    """No NLP solve fits in 1 ms: the seed's initial loop (step a always completes) is the plan if it passes the
    check (status time_limit, checked, exit 0); otherwise the plan fails and the reason names the time limit."""
    res = plan(small.with_updates(time_limit_s=1e-3), method="default")
    if res.feasible:
        _assert_checked(res)
        assert res.status == "time_limit" and res.exit_code == 0
        assert not any(r.phase == "nlp" and r.iteration > 0 for r in res.iterations)  # no NLP round ran
    else:
        assert res.status == "failed" and res.exit_code == 4 and "time limit" in res.reason, res.reason


def test_a_time_limit_with_no_feasible_initial_loop_fails_naming_the_time_limit(small, monkeypatch):
    import uav_isac_ros.methods.nlp.method as nm

    far = _far_loop(model_of(small), small.num_slots)
    import uav_isac_ros.methods.scp.initialization as init

    monkeypatch.setattr(nm, "initial_trajectory", lambda ctx, **kw: far)  # a loop that never passes the check
    monkeypatch.setattr(init, "initial_trajectory", lambda ctx, **kw: far)  # ... also for the short limit's search first
    res = plan(small.with_updates(time_limit_s=1e-3), method="default")
    assert res.status == "failed" and not res.feasible and res.exit_code == 4
    assert "time limit" in res.reason, res.reason


def test_should_stop_interrupts_a_running_ipopt_solve(small, monkeypatch):
    """should_stop turns True while IPOPT iterates (polled by its iteration callback, ``problem._Stop``): that
    solve stops at once (User_Requested_Stop), no other solve starts, and the plan ends cancelled."""
    state = {"in_solve": False, "polls": 0, "flip": None}
    solves = []
    real = TrajectoryNlp.solve

    def spy(self, *args, **kwargs):
        started_after_flip = state["flip"] is not None
        state["in_solve"] = True
        try:
            sol = real(self, *args, **kwargs)
        finally:
            state["in_solve"] = False
        solves.append((started_after_flip, sol.status, sol.iterations))
        return sol

    def stop():
        if state["flip"] is not None:
            return True
        if state["in_solve"]:
            state["polls"] += 1
            if state["polls"] >= 3:
                state["flip"] = time.perf_counter()
                return True
        return False

    monkeypatch.setattr(TrajectoryNlp, "solve", spy)
    res = plan(small, method="default", should_stop=stop)
    end = time.perf_counter()
    assert state["flip"] is not None, "should_stop was never polled during an IPOPT solve"
    assert res.status == "cancelled" and not res.feasible and res.exit_code == 4 and "cancelled" in res.reason
    assert not any(after for after, _, _ in solves), solves  # nothing was solved after the cancel
    _, status, iterations = solves[-1]
    assert status == "User_Requested_Stop" and iterations <= 5, solves[-1]
    assert end - state["flip"] <= 2.0


# ---------------------------------------------------------------------------------------------
# IPOPT never prints

_QUIET_SCRIPT = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, {test_dir!r})
    from conftest import _small_scenario_dict
    from uav_isac_ros.scenario import Scenario
    from uav_isac_ros.planner import plan
    d = _small_scenario_dict()
    d["time_limit_s"] = 2.0
    res = plan(Scenario.from_dict(d), method="default")
    solves = sum(1 for r in res.iterations if "IPOPT" in r.note)
    sys.stdout.write("RESULT " + json.dumps({{"solves": solves, "status": res.status}}) + "\\n")
""")


def test_ipopt_banner_and_output_never_reach_the_terminal():
    """A fresh process (IPOPT prints its banner once per process, so an in-process check could not fail):
    stdout holds only the script's own line and nothing from IPOPT or CasADi reaches stdout or stderr."""
    import pathlib

    script = _QUIET_SCRIPT.format(test_dir=str(pathlib.Path(__file__).parents[2]))  # test/: conftest.py
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert len(lines) == 1 and lines[0].startswith("RESULT "), out.stdout[:2000]
    info = json.loads(lines[0][len("RESULT "):])
    assert info["solves"] >= 1  # IPOPT did run
    for text in (out.stdout, out.stderr):
        for marker in IPOPT_OUTPUT:
            assert marker not in text.replace(lines[0], ""), (marker, text[:2000])


def test_no_ipopt_output_in_process(small, capfd):
    """The same at the file-descriptor level in this process (iteration tables would print for every solve)."""
    res = plan(small.with_updates(time_limit_s=1.5), method="default")
    out, err = capfd.readouterr()
    assert any("IPOPT" in r.note for r in res.iterations)
    for marker in IPOPT_OUTPUT:
        assert marker not in out and marker not in err, (marker, out[:500], err[:500])


# ---------------------------------------------------------------------------------------------
# re-planning: fixed start, warm start


def test_fixed_start_with_the_old_loop_rolled_as_warm_start(cold, small):
    prior, _ = cold
    _assert_checked(prior)
    pin = prior.xy_m[3].copy()
    res = plan(small, method="default", fixed_start_m=pin, initial_xy_m=np.roll(prior.xy_m, -3, axis=0))
    _assert_checked(res, fixed_start_m=pin)
    assert np.array_equal(res.xy_m[0], pin)
    # the rolled old loop is itself a feasible plan through the pin with the same value
    assert res.min_throughput_bits_per_hz >= prior.min_throughput_bits_per_hz * (1 - 1e-9)
    assert res.start in ("warm", "cold")


def test_warm_start_returns_at_least_the_prior_plan(cold, small):
    prior, _ = cold
    res = plan(small, method="default", initial_xy_m=prior.xy_m)
    _assert_checked(res)
    assert res.min_throughput_bits_per_hz >= prior.min_throughput_bits_per_hz * (1 - 1e-9)
    assert res.start in ("warm", "cold") and res.to_json_dict()["start"] == res.start
    assert any(r.note.startswith("warm: start") for r in res.iterations)  # the warm start ran (and was checked)
    if np.array_equal(res.xy_m, prior.xy_m):
        assert res.start == "warm"


# -- a many-vertex Omega: the NLP's working set of discs (instance.ALL_DISCS) --------------------------------------
def _regular_polygon(n: int, radius_m: float) -> list[list[float]]:
    ang = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.column_stack((radius_m * np.cos(ang), radius_m * np.sin(ang))).tolist()


def test_many_vertex_region_plans_with_a_working_set_of_discs_and_meets_all_of_them(small_scenario_dict, monkeypatch):
    """A 100-gon has 100 essential discs of Omega: the NLP carries a working set of them (far fewer rows),
    yet the plan is inside every disc (the exact check, and independently here) and worth what the NLP with
    every disc gives (the same local method on the same problem: within 0.5 %)."""
    from uav_isac_ros.methods.nlp import instance as inst

    d = dict(small_scenario_dict, sensing_regions=[{"polygon": _regular_polygon(100, 20.0)}], time_limit_s=60.0)
    sc = Scenario.from_dict(d)
    values, sizes = {}, []
    real_grow = inst.TrajectoryNlp._grow_discs

    def grow(self, excess, seed):
        out = real_grow(self, excess, seed)
        sizes.append(self._discs.size)
        return out

    monkeypatch.setattr(inst.TrajectoryNlp, "_grow_discs", grow)
    for label, all_discs in (("working set", inst.ALL_DISCS), ("every disc", 10**6)):
        monkeypatch.setattr(inst, "ALL_DISCS", all_discs)
        res = plan(sc)
        _assert_checked(res)
        omega = res.omega
        assert omega.radii_m.size == 100 > inst.ALL_DISCS or label == "every disc"
        d2 = ((res.xy_m[:, None, :] - omega.centers_m[None]) ** 2).sum(-1) / omega.radii_m[None] ** 2
        assert d2.max() <= 1.0, label
        values[label] = res.min_throughput_bits_per_hz
        if label == "working set":
            assert sizes and min(sizes) < 100  # the NLP started from a working set, not every disc
    assert abs(values["working set"] - values["every disc"]) <= 5e-3 * values["every disc"], values


def test_working_set_adds_the_violated_discs_and_hands_their_multipliers_over(small_scenario_dict):
    from uav_isac_ros.model.omega import Omega
    from uav_isac_ros.methods.nlp import instance as inst
    from uav_isac_ros.methods.nlp.problem import Layout

    d = dict(small_scenario_dict, sensing_regions=[{"polygon": _regular_polygon(300, 20.0)}])
    sc = Scenario.from_dict(d)
    model = model_of(sc)
    omega = Omega.of(sc.region, model.detection_radius_m)
    j = omega.radii_m.size
    nlp = TrajectoryNlp(model, sc.users_m, omega, margin=2e-4)
    c0, r0 = omega.chebyshev()
    ang = np.linspace(0, 2 * np.pi, model.num_slots, endpoint=False)
    inside = c0 + 0.5 * r0 * np.column_stack((np.cos(ang), np.sin(ang)))
    assert nlp._grow_discs(nlp._disc_excess(inside), seed=True)
    seeded = nlp._discs.copy()
    assert inst.SEED_DISCS <= seeded.size < j
    # nothing violated inside: nothing added
    assert not nlp._grow_discs(nlp._disc_excess(inside), seed=False)
    # a trajectory pushed outside Omega: its most violated discs join, the set only grows
    outside = c0 + 1.2 * r0 * np.column_stack((np.cos(ang), np.sin(ang)))
    excess = nlp._disc_excess(outside)
    assert nlp._grow_discs(excess, seed=False)
    assert set(seeded) <= set(nlp._discs)
    worst = np.argmax(np.where(np.isin(np.arange(j), seeded)[None, :], -np.inf, excess), axis=1)
    assert set(worst) <= set(nlp._discs)
    # multipliers: a disc of the old set keeps its column, a new disc starts at 0
    lay = Layout(model.num_slots, sc.num_users, model.localization_slots, nlp._discs.size, (), ())
    fixed = lay.g_omega.start
    old = np.arange(model.num_slots * seeded.size, dtype=float).reshape(model.num_slots, seeded.size) + 1.0
    warm = inst.Duals(np.zeros(lay.num_fixed_variables), np.concatenate((np.full(fixed, 7.0), old.ravel())), (),
                      np.zeros(0), np.zeros(0), seeded)
    out = inst._fixed_multipliers(warm, lay, nlp._discs)
    assert np.all(out[:fixed] == 7.0)
    new = out[fixed:].reshape(model.num_slots, nlp._discs.size)
    for col, disc in enumerate(nlp._discs):
        if disc in seeded:
            assert np.array_equal(new[:, col], old[:, list(seeded).index(disc)])
        else:
            assert np.all(new[:, col] == 0.0)


def test_robust_relaxed_passes_bisect_the_margin_between_the_proven_and_the_undecided_one():
    from types import SimpleNamespace

    from uav_isac_ros.methods.nlp.relax import ROBUST_RELAX_FLOOR, _bracket_open, relaxed_floor

    nlp = SimpleNamespace(proven_margin=0.10, undecided_margin=0.0, margin_floor=0.12)
    assert relaxed_floor(nlp) == pytest.approx(ROBUST_RELAX_FLOOR * 0.10)  # nothing undecided below: step down
    nlp.undecided_margin = 0.08
    assert relaxed_floor(nlp) == pytest.approx(0.09)  # halfway to the undecided margin
    assert _bracket_open(nlp)
    nlp.undecided_margin = 0.095
    assert not _bracket_open(nlp)  # within ROBUST_BRACKET of the proven margin: done
    nlp = SimpleNamespace(proven_margin=np.inf, undecided_margin=0.0, margin_floor=0.04)
    assert relaxed_floor(nlp) == pytest.approx(ROBUST_RELAX_FLOOR * 0.04) and not _bracket_open(nlp)


def test_the_first_robust_margin_grows_with_the_square_of_eps_over_the_altitude(paper_model):
    from dataclasses import replace

    from uav_isac_ros.methods.nlp.instance import ROBUST_FIRST_MARGIN, ROBUST_MARGIN_PER_EPS2, first_robust_margin

    assert first_robust_margin(replace(paper_model, tracking_tolerance_m=0.0)) == 0.0
    assert first_robust_margin(replace(paper_model, tracking_tolerance_m=0.1)) == ROBUST_FIRST_MARGIN
    at5 = first_robust_margin(replace(paper_model, tracking_tolerance_m=5.0))
    assert at5 == pytest.approx(ROBUST_MARGIN_PER_EPS2 * (5.0 / paper_model.altitude_m) ** 2)
    assert first_robust_margin(replace(paper_model, tracking_tolerance_m=5.0, altitude_m=40.0)) == pytest.approx(at5 / 4)
