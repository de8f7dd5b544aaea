"""The planner (``scp.plan``) for every method, on a small scenario where the CRB limit binds.

Small case (conftest): N = 10 slots of 4 s, L = 3, three users ~110 m out, a 20 m sensing
disc, d0_bar = 120 m, xi_l = 0.05 m^2, at most 15 iterations. Every returned trajectory is
checked twice: by the core's own exact check with every slot's maximum refined, and by an
independent brute force (explicit 2 x 2 FIM inverses on a 0.25 m grid of D plus its
boundary, step lengths, echo SNR at every sample).
"""
from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.scenario import METHODS, Scenario, model_of
from uav_isac_ros.planner import plan
from uav_isac_ros.check.exact import exact_check

GRID_M = 0.25
MIXED_REGION = [{"circle": {"center": [-15.0, 0.0], "radius": 8.0}},
                {"polygon": [[0.0, -10.0], [20.0, -10.0], [20.0, -2.0], [8.0, -2.0], [8.0, 12.0], [0.0, 12.0]]}]

_CACHE: dict = {}


def _plan(key, data, method):
    """Plan once per (case, method) for the whole module, collecting the progress records."""
    if key not in _CACHE:
        sc = Scenario.from_dict(data)
        seen = []
        res = plan(sc, method=method, progress=seen.append)
        _CACHE[key] = (sc, res, seen)
    return _CACHE[key]


@pytest.fixture(params=METHODS)
def planned(request, small_scenario_dict):
    return _plan(("disc", request.param), small_scenario_dict, request.param)


@pytest.fixture
def planned_mixed(small_scenario_dict):
    small_scenario_dict["sensing_regions"] = MIXED_REGION
    return _plan(("mixed", "default"), small_scenario_dict, "default")


def _brute_force(sc, res, physics):
    """Independent check of speed, detection and the CRB over a dense grid of D; returns the grid CRB (N, S)."""
    model = model_of(sc)
    xy = res.xy_m
    pts = physics.region_points(sc.to_dict()["sensing_regions"], GRID_M)
    steps = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1)
    assert steps.max() <= sc.max_speed_mps * sc.period_s / sc.num_slots * (1 + 1e-12)
    horiz = np.linalg.norm(xy[:, None, :] - pts[None, :, :], axis=-1)
    snr = model.radar_m4 / (horiz**2 + sc.altitude_m**2) ** 2
    assert snr.min() >= model.detection_snr_threshold * (1 - 1e-12)
    assert horiz.max() <= model.detection_radius_m * (1 + 1e-12)
    phi = physics.exact_crb_grid(xy, pts, sc.altitude_m, model.eta_m2, sc.localization_slots)
    assert phi.max() <= sc.crb_max_m2
    return phi


def test_every_method_returns_a_feasible_plan(planned):
    sc, res, seen = planned
    assert res.status in ("converged", "iteration_limit"), res.reason
    assert res.feasible and res.exit_code == 0
    assert res.xy_m.shape == (sc.num_slots, 2)
    assert res.schedule.shape == (sc.num_slots, sc.num_users)
    assert np.all(res.schedule >= 0) and res.schedule.sum(1) == pytest.approx(np.ones(sc.num_slots), abs=1e-9)
    model = model_of(sc)
    assert model.throughput_bits_per_hz(res.xy_m, res.schedule, sc.users_m) == pytest.approx(res.throughput_bits_per_hz, rel=1e-9)
    assert seen == res.iterations  # the progress callback saw every record


def test_accepted_scp_objective_never_decreases(planned):
    _, res, _ = planned
    if res.method == "default":  # the NLP runs from several starts: only the returned objective is monotone
        best = [r.best_min_throughput_bits_per_hz for r in res.iterations if r.phase == "nlp" and r.accepted]
        assert len(best) >= 1 and np.all(np.diff(best) >= 0), best
        assert res.min_throughput_bits_per_hz == pytest.approx(best[-1], rel=1e-12)
        return
    scp = [r.min_throughput_bits_per_hz for r in res.iterations if r.phase == "scp" and r.accepted]
    assert len(scp) >= 2
    assert np.all(np.diff(scp) >= 0), scp
    # the objective the plan would return never decreases either, and is what it returns
    best = [r.best_min_throughput_bits_per_hz for r in res.iterations if r.phase == "scp" and r.accepted]
    assert np.all(np.diff(best) >= 0), best
    assert np.all(np.asarray(best) >= np.asarray(scp) - 1e-9)
    if "final check refused" not in res.reason:  # (else another accepted iterate is returned)
        assert res.min_throughput_bits_per_hz == pytest.approx(best[-1], rel=1e-12)


def test_returned_trajectory_passes_the_exact_check(planned):
    sc, res, _ = planned
    model = model_of(sc)
    chk = exact_check(model, RegionAudit(sc.region), res.xy_m, refine_above_m2=0.0)
    assert chk.ok, chk.failures()
    cert = res.certificate  # the published certificate: proven, within the tolerance, at the limit at most
    assert cert.proven and res.to_json_dict()["certificate"]["proven"] is True
    assert np.all(cert.per_slot_upper_bound_m2 <= sc.crb_max_m2)
    assert np.all(cert.per_slot_upper_bound_m2 <= cert.per_slot_lower_bound_m2 * (1 + cert.tolerance))
    assert np.array_equal(res.per_slot_max_crb_m2, cert.per_slot_lower_bound_m2)


def test_returned_trajectory_passes_brute_force_and_max_crb_is_the_whole_region_max(planned, physics):
    sc, res, _ = planned
    phi = _brute_force(sc, res, physics)
    # never below the dense grid's maximum (it is the region's maximum), and within the grid's
    # resolution of it: at 0.25 m the grid maximum is within ~1e-4 relative of the true maximum here
    assert res.max_crb_m2 >= phi.max() * (1 - 1e-9)
    assert res.max_crb_m2 <= phi.max() * (1 + 1e-3)
    assert np.all(res.per_slot_max_crb_m2 >= phi.max(axis=1) * (1 - 1e-9))
    assert res.max_crb_m2 <= sc.crb_max_m2
    # the proven bound is above the grid everywhere
    assert np.all(res.certificate.per_slot_upper_bound_m2 >= phi.max(axis=1))


def test_result_beats_the_initial_circle(planned):
    _, res, _ = planned
    if res.method == "default":  # the NLP's starts: the returned plan beats every start that passed the check
        starts = [r for r in res.iterations if r.phase == "nlp" and r.iteration == 0 and r.accepted]
        assert all(res.min_throughput_bits_per_hz >= r.best_min_throughput_bits_per_hz * (1 - 1e-12) for r in starts)
        assert any(r.accepted and r.iteration > 0 for r in res.iterations if r.phase == "nlp")  # an NLP round won
        return
    initial = [r for r in res.iterations if r.phase == "scp" and r.iteration == 0][0]
    assert res.min_throughput_bits_per_hz > initial.min_throughput_bits_per_hz * 1.02


def test_default_is_at_least_as_good_as_paper(small_scenario_dict):
    _, d, _ = _plan(("disc", "default"), small_scenario_dict, "default")
    _, p, _ = _plan(("disc", "paper"), small_scenario_dict, "paper")
    assert d.min_throughput_bits_per_hz >= p.min_throughput_bits_per_hz * (1 - 1e-9)


def test_paper_method_uses_the_randomized_reference_targets(small_scenario_dict):
    sc, res, _ = _plan(("disc", "paper"), small_scenario_dict, "paper")
    assert res.method == "paper"
    assert res.reference_targets_m.shape[0] >= 1
    assert np.all(sc.region.contains(res.reference_targets_m))


def test_non_convex_disconnected_region_plan_is_certified(planned_mixed, physics):
    sc, res, _ = planned_mixed
    assert res.feasible, res.reason
    phi = _brute_force(sc, res, physics)
    assert res.max_crb_m2 >= phi.max() * (1 - 1e-9)
    assert exact_check(model_of(sc), RegionAudit(sc.region), res.xy_m, refine_above_m2=0.0).ok


# -- a known optimum --------------------------------------------------------------------------


def test_single_reachable_user_the_uav_settles_over_it(small_scenario_dict, physics):
    """One user inside Omega and a loose CRB limit: hovering over the user is the optimum up to the
    small loop the CRB needs (a hovering UAV gives a singular FIM). U <= T*log2(1 + g0/H^2) always."""
    user = np.array([30.0, 10.0])
    d = copy.deepcopy(small_scenario_dict)
    d.update(users=[user.tolist()], crb_max_m2=100.0, max_iterations=30,
             sensing_regions=[{"circle": {"center": [0.0, 0.0], "radius": 5.0}}])
    sc = Scenario.from_dict(d)
    res = plan(sc, method="default")
    assert res.feasible, res.reason
    model = model_of(sc)
    hover = sc.period_s * np.log2(1.0 + model.g0_m2 / sc.altitude_m**2)
    u = res.min_throughput_bits_per_hz
    assert u <= hover * (1 + 1e-12)
    assert u >= 0.99 * hover, u / hover  # 0.998 measured; 1 % leaves room for solver changes
    # near the user: 1 % of the rate is lost at a horizontal offset of ~5.5 m (log2(1 + g0/(H^2 + rho^2))),
    # so a plan within 1 % of the hover bound keeps its slots within a few metres of the user
    dist = np.linalg.norm(res.xy_m - user, axis=1)
    assert dist.max() <= 6.0 and dist.mean() <= 4.0, dist
    assert np.linalg.norm(res.xy_m.mean(0) - user) < 0.5 * np.linalg.norm(user)  # over the user, not the region
    _brute_force(sc, res, physics)


# -- infeasible -------------------------------------------------------------------------------


def test_unreachable_crb_limit_is_infeasible_naming_the_crb_limit(small_scenario_dict):
    small_scenario_dict["crb_max_m2"] = 1e-4
    res = plan(Scenario.from_dict(small_scenario_dict))
    assert res.status == "infeasible" and res.exit_code == 3
    assert "CRB limit" in res.reason and "crb_max_m2" in res.reason
    assert not res.feasible
    assert res.to_json_dict() == {"status": "infeasible", "reason": res.reason}


def test_feasible_crb_limit_is_not_reported_infeasible(small_scenario_dict, physics):
    """Exit 3 claims the CRB limit *cannot be met*. At xi_l = 0.01 m^2 a feasible trajectory exists: a
    pentagon of radius 29 m flown twice (steps of 34 m < 40 m) has a whole-region max CRB of 0.0042 m^2,
    here certified by the exact check and the brute force. So the planner must not report 'infeasible'."""
    small_scenario_dict.update(crb_max_m2=0.01, max_iterations=3)
    sc = Scenario.from_dict(small_scenario_dict)
    model = model_of(sc)
    ang = 2 * np.pi * 2 * np.arange(sc.num_slots) / sc.num_slots
    witness = 29.0 * np.column_stack((np.cos(ang), np.sin(ang)))
    assert exact_check(model, RegionAudit(sc.region), witness, refine_above_m2=0.0).ok

    class Witness:  # the brute-force check reads only these
        xy_m = witness

    assert _brute_force(sc, Witness, physics).max() <= 0.5 * sc.crb_max_m2
    res = plan(sc)
    assert res.status != "infeasible", res.reason
    assert res.feasible


def test_empty_deployment_region_is_infeasible_naming_detection(small_scenario_dict):
    small_scenario_dict["detection_radius_m"] = 15.0  # smaller than the 20 m region radius: Omega is empty
    res = plan(Scenario.from_dict(small_scenario_dict))
    assert res.status == "infeasible" and res.exit_code == 3
    assert "deployment region" in res.reason and "detection" in res.reason
    assert set(res.to_json_dict()) == {"status", "reason"}


def test_unknown_method_is_refused(small_scenario):
    with pytest.raises(ValueError):
        plan(small_scenario, method="fastest")


@pytest.mark.parametrize("method", ["scp", "default"])
def test_warm_start_that_fails_the_check_is_refused_and_planning_continues(small_scenario_dict, method):
    d = copy.deepcopy(small_scenario_dict)
    d["max_iterations"] = 2
    sc = Scenario.from_dict(d)
    bad = np.zeros((sc.num_slots, 2))  # hovering: singular FIM, CRB = inf
    res = plan(sc, method=method, initial_xy_m=bad)
    assert res.feasible
    # scp refuses it as a start; the NLP starts from it too, but never accepts it
    refused = "warm start refused" if method == "scp" else "warm: start (not feasible"
    assert any(refused in r.note and not r.accepted for r in res.iterations)
    assert exact_check(model_of(sc), RegionAudit(sc.region), res.xy_m, refine_above_m2=0.0).ok


def test_plan_json_is_strict_json_even_when_a_record_has_an_infinite_crb(small_scenario_dict):
    """PLAN.json (``PlanResult.to_json_dict``) must be JSON: no NaN/Infinity constants. A refused warm
    start whose FIM is singular records max_crb_m2 = inf; ``IterationRecord.to_dict`` must map every
    non-finite number to None (it once passed inf through, and ``json.dumps`` wrote ``Infinity``)."""
    d = copy.deepcopy(small_scenario_dict)
    d["max_iterations"] = 1
    sc = Scenario.from_dict(d)
    res = plan(sc, method="default", initial_xy_m=np.zeros((sc.num_slots, 2)))
    assert res.feasible
    json.dumps(res.to_json_dict(), allow_nan=False)  # raises ValueError on inf/nan
