"""Input limits (issue 16, point 3; CONTRACT section 5 "Faults"): sizes this machine cannot plan and physically absurd
values are bad input naming the key and the limit; a loop that cannot spread is infeasible with a reason."""
from __future__ import annotations

import contextlib
import copy
import io
import math
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from uav_isac_ros import scenario as sm
from uav_isac_ros.cli import plan as cli
from uav_isac_ros.scenario import PHYSICAL_RANGES, Scenario, ScenarioError, load_scenario, model_of

ROOT = Path(__file__).resolve().parents[1]


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def _refused(data, key, *texts):
    t0 = time.perf_counter()
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(data)
    assert time.perf_counter() - t0 < 2.0  # up front, before any solving
    assert exc.value.key == key, str(exc.value)
    for text in texts:
        assert text in str(exc.value)
    return exc.value


def _ngon(n, r=20.0, c=(0.0, 0.0)):
    a = 2 * math.pi * np.arange(n) / n
    return np.column_stack((c[0] + r * np.cos(a), c[1] + r * np.sin(a))).tolist()


# -- every valid scenario of the project stays valid -----------------------------------------------------------------


@pytest.mark.parametrize("path", sorted((ROOT / "config").glob("paper*.yaml")) + sorted(
    (ROOT / "test" / "data" / "stored_plans").glob("*.yaml")), ids=lambda p: p.name)
def test_the_project_scenario_files_are_within_the_limits(path):
    assert isinstance(load_scenario(path), Scenario)


def test_the_test_scenarios_are_within_the_limits(small_scenario_dict, paper_scenario_dict):
    for d in (small_scenario_dict, paper_scenario_dict):
        Scenario.from_dict(d)


def test_the_bounds_of_every_range_are_valid_values(small_scenario_dict):
    for key, (lo, hi) in PHYSICAL_RANGES.items():
        for v in (lo, hi):
            d = copy.deepcopy(small_scenario_dict)
            if key == "detection_snr_db":
                d.pop("detection_radius_m")
                d["transmit_power_dbm"] = 200.0  # a reachable threshold up to 200 dB
            d[key] = v
            try:
                Scenario.from_dict(d)
            except ScenarioError as exc:  # only the reachability rule of detection_snr_db may still refuse
                assert key == "detection_snr_db" and "not reachable" in str(exc) and v == hi, str(exc)


# -- sizes ------------------------------------------------------------------------------------------------------------


def test_ten_million_slots_are_refused_at_once_naming_num_slots_and_the_limit(small_scenario_dict):
    d = dict(small_scenario_dict, num_slots=10_000_000, period_s=4e6)
    _refused(d, "num_slots", str(sm.MAX_NUM_SLOTS), "MAX_NUM_SLOTS")
    assert Scenario.from_dict(dict(small_scenario_dict, num_slots=sm.MAX_NUM_SLOTS)).num_slots == sm.MAX_NUM_SLOTS


def test_ten_million_slots_exit_2_in_the_cli_at_once(tmp_path, small_scenario_dict):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(dict(small_scenario_dict, num_slots=10_000_000)))
    t0 = time.perf_counter()
    code, out, err = _run([str(p), "--quiet", "--output", str(tmp_path / "plan.json")])
    assert code == 2 and "num_slots" in err and str(sm.MAX_NUM_SLOTS) in err and "Traceback" not in err
    assert time.perf_counter() - t0 < 2.0 and not (tmp_path / "plan.json").exists()


def test_too_many_users_regions_and_vertices_are_refused_naming_the_key(small_scenario_dict):
    d = small_scenario_dict
    _refused(dict(d, users=[[float(i % 100), float(i // 100)] for i in range(sm.MAX_USERS + 1)]), "users",
             str(sm.MAX_USERS), "MAX_USERS")
    _refused(dict(d, sensing_regions=[{"circle": {"center": [0.0, 0.0], "radius": 1.0}}] * (sm.MAX_REGIONS + 1)),
             "sensing_regions", str(sm.MAX_REGIONS))
    _refused(dict(d, sensing_regions=[{"polygon": _ngon(sm.MAX_POLYGON_VERTICES + 1)}]), "sensing_regions[0].polygon",
             str(sm.MAX_POLYGON_VERTICES), "MAX_POLYGON_VERTICES")
    parts = [{"polygon": _ngon(sm.MAX_POLYGON_VERTICES, 5.0, (30.0 * i, 0.0))} for i in range(3)]
    _refused(dict(d, sensing_regions=parts), "sensing_regions", str(sm.MAX_TOTAL_VERTICES), "MAX_TOTAL_VERTICES")


def test_products_that_drive_memory_are_refused_naming_the_key_and_the_limit(small_scenario_dict):
    d = dict(small_scenario_dict, num_slots=sm.MAX_NUM_SLOTS, period_s=4.0 * sm.MAX_NUM_SLOTS)
    k = sm.MAX_SLOTS_X_USERS // sm.MAX_NUM_SLOTS + 1
    _refused(dict(d, users=[[float(i), 100.0] for i in range(k)]), "users", str(sm.MAX_SLOTS_X_USERS), "MAX_SLOTS_X_USERS")
    window = math.isqrt(sm.MAX_SLOTS_X_LOCALIZATION_SLOTS_SQUARED // sm.MAX_NUM_SLOTS) + 1
    _refused(dict(d, localization_slots=window), "localization_slots", str(sm.MAX_SLOTS_X_LOCALIZATION_SLOTS_SQUARED))
    v = sm.MAX_SLOTS_X_VERTICES // sm.MAX_NUM_SLOTS + 1
    _refused(dict(d, sensing_regions=[{"polygon": _ngon(v)}]), "sensing_regions", str(sm.MAX_SLOTS_X_VERTICES),
             "MAX_SLOTS_X_VERTICES")
    # just within: accepted
    Scenario.from_dict(dict(d, users=[[float(i), 100.0] for i in range(k - 1)],
                            localization_slots=window - 1, sensing_regions=[{"polygon": _ngon(v - 1)}]))


def test_the_window_rule_is_shared_with_the_nodes_parameter_check():
    err = sm.combination_error({"num_slots": sm.MAX_NUM_SLOTS, "localization_slots": 100})
    assert err is not None and err.key == "localization_slots"
    assert sm.combination_error({"num_slots": 25, "localization_slots": 5}) is None


# -- physically absurd values -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("key", sorted(PHYSICAL_RANGES))
def test_a_value_outside_its_range_is_bad_input_naming_the_key_and_the_range(small_scenario_dict, key):
    lo, hi = PHYSICAL_RANGES[key]
    _, lower, _, _ = sm.SCALAR_KEYS[key]
    integer = sm.SCALAR_KEYS[key][0] == "int"
    for v in (hi * 10 + 1, lo - abs(lo) - 1 if lo <= 0 else lo / 10):
        d = copy.deepcopy(small_scenario_dict)
        if key == "detection_snr_db":
            d.pop("detection_radius_m")
        d[key] = int(v) if integer else v
        if v < lo and lower is not None and d[key] <= lower:  # the key's own lower bound refuses it first
            _refused(d, key, f"{lower:g}")
        else:
            _refused(d, key, f"[{lo:g}, {hi:g}]")


@pytest.mark.parametrize("where, key", [
    ("users", "users[1]"), ("circle.center", "sensing_regions[0].circle.center"),
    ("circle.radius", "sensing_regions[0].circle.radius"), ("polygon", "sensing_regions[0].polygon[2]"),
])
def test_coordinates_beyond_a_million_metres_are_refused(small_scenario_dict, where, key):
    d = copy.deepcopy(small_scenario_dict)
    far = 1.5 * sm.MAX_COORDINATE_M
    if where == "users":
        d["users"][1] = [far, 0.0]
    elif where == "circle.center":
        d["sensing_regions"] = [{"circle": {"center": [0.0, -far], "radius": 20.0}}]
    elif where == "circle.radius":
        d["sensing_regions"] = [{"circle": {"center": [0.0, 0.0], "radius": far}}]
    else:
        d["sensing_regions"] = [{"polygon": [[0.0, 0.0], [10.0, 0.0], [10.0, far]]}]
    _refused(d, key, f"{sm.MAX_COORDINATE_M:g}")


def test_huge_integers_are_refused_not_overflows(small_scenario_dict):
    _refused(dict(small_scenario_dict, users=[[10**400, 0.0]]), "users[0]")
    _refused(dict(small_scenario_dict, sensing_regions=[{"circle": {"center": [0, 0], "radius": 10**400}}]),
             "sensing_regions[0].circle.radius")
    _refused(dict(small_scenario_dict, num_slots=10**400), "num_slots")
    _refused(dict(small_scenario_dict, altitude_m=10**400), "altitude_m")


def test_non_string_keys_are_unknown_keys(small_scenario_dict):
    _refused({**small_scenario_dict, 1: 2, None: 3}, "1", "unknown key")


def test_transmit_power_1e6_dbm_exits_2_naming_the_key_not_4_overflow(tmp_path, small_scenario_dict):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(dict(small_scenario_dict, transmit_power_dbm=1e6)))
    code, out, err = _run([str(p), "--quiet"])
    assert code == 2 and "transmit_power_dbm" in err and "[-200, 200]" in err and "Overflow" not in err


def test_a_file_that_is_not_utf8_is_bad_input(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_bytes(b"\xff\xfe\x00\x81")
    code, out, err = _run([str(p), "--quiet"])
    assert code == 2 and "not UTF-8" in err


# -- a loop that cannot spread ----------------------------------------------------------------------------------------


def test_the_speed_bound_is_below_the_whole_region_crb_of_random_loops(paper_scenario_dict):
    """``speed_crb_lower_bound_m2`` is a proof: every loop within the speed limit has a whole-region max CRB at least it."""
    from uav_isac_ros.model.crb import crb_m2
    from uav_isac_ros.model.regions import canonical_region
    from uav_isac_ros.planner.pipeline import speed_crb_lower_bound_m2

    rng = np.random.default_rng(3)
    regions = ([{"circle": {"center": [0.0, 0.0], "radius": 50.0}}],
               [{"polygon": [[0.0, 0.0], [80.0, 0.0], [80.0, 30.0]]}, {"circle": {"center": [-20.0, 0.0], "radius": 5.0}}])
    for speed in (1e-6, 1e-3, 0.05, 1.0):
        for window, slots in ((3, 25), (5, 25), (20, 40)):
            for parts in regions:
                sc = Scenario.from_dict(dict(paper_scenario_dict, max_speed_mps=speed, localization_slots=window,
                                             num_slots=slots, sensing_regions=parts))
                model, region = model_of(sc), canonical_region(sc.region)
                bound, _ = speed_crb_lower_bound_m2(model, region)
                points = region.dense_samples(2.0)
                for _ in range(5):  # a closed random walk, scaled into the speed limit
                    steps = rng.normal(size=(slots, 2))
                    xy = np.cumsum(steps, 0)
                    xy -= np.outer(np.arange(slots) / slots, xy[-1] - xy[0])
                    longest = np.linalg.norm(np.diff(np.vstack([xy, xy[:1]]), axis=0), axis=1).max()
                    xy = (xy - xy.mean(0)) * (model.max_step_m / longest) + rng.uniform(-60.0, 60.0, 2)
                    assert np.nanmax(crb_m2(model, xy, points), axis=1).min() >= bound


@pytest.mark.parametrize("method", ["default", "scp"])
def test_a_speed_near_zero_is_infeasible_naming_the_speed_limit(tmp_path, paper_scenario_dict, method):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(dict(paper_scenario_dict, max_speed_mps=1e-6)))
    code, out, err = _run([str(p), "--quiet", "--method", method, "--output", str(tmp_path / "plan.json")])
    assert code == 3, err
    assert "max_speed_mps" in err and "CRB limit" in err and "Traceback" not in err
    plan = yaml.safe_load((tmp_path / "plan.json").read_text())
    assert plan["status"] == "infeasible" and "max_speed_mps" in plan["reason"]


def test_the_speed_pre_check_ends_the_plan_with_its_reason_code(paper_scenario_dict):
    from uav_isac_ros.planner import PlanStatus, ReasonCode, plan

    res = plan(Scenario.from_dict(dict(paper_scenario_dict, max_speed_mps=1e-3)))
    assert res.status == PlanStatus.INFEASIBLE and res.reason_code == ReasonCode.LOOP_CANNOT_SPREAD
    assert res.exit_code == 3 and not res.feasible


def test_the_speed_pre_check_lets_a_plannable_speed_through(paper_scenario_dict):
    from uav_isac_ros.model.regions import canonical_region
    from uav_isac_ros.planner.pipeline import speed_crb_lower_bound_m2

    for speed in (0.3, 10.0):
        sc = Scenario.from_dict(dict(paper_scenario_dict, max_speed_mps=speed))
        assert speed_crb_lower_bound_m2(model_of(sc), canonical_region(sc.region))[0] < sc.crb_max_m2


def test_an_unbounded_p4_is_infeasible_naming_the_speed_limit(small_scenario):
    """(P4) is over a compact set: "unbounded" is the surrogates degenerating, reported as the phase's stall."""
    from uav_isac_ros.methods.scp.feasibility import feasibility_phase
    from uav_isac_ros.planner.context import PlanContext
    from uav_isac_ros.planner.errors import Infeasible
    from uav_isac_ros.planner.problem import PlanProblem

    ctx = PlanContext(PlanProblem.from_scenario(small_scenario), None)
    ang = 2 * math.pi * np.arange(small_scenario.num_slots) / small_scenario.num_slots
    xy0 = np.column_stack((np.cos(ang), np.sin(ang)))  # a 1 m loop: finite CRB above the 0.05 m^2 limit
    assert not ctx.check(xy0).ok
    sub = SimpleNamespace(solve_p4=lambda xy, rows, t: SimpleNamespace(ok=False, status="unbounded", xy_m=None, solve_s=0.0))
    selector = SimpleNamespace(rows_for=lambda xy, worst: SimpleNamespace(size=0), violations=lambda worst: None)
    with pytest.raises(Infeasible) as exc:
        feasibility_phase(ctx, sub, xy0, selector)
    assert "max_speed_mps" in str(exc.value) and "unbounded" in str(exc.value) and "CRB limit" in str(exc.value)


def test_the_cone_program_methods_have_their_own_size_limit(tmp_path, small_scenario_dict):
    """scp, paper and the Taylor benchmarks compile (P2) with CVXPY: memory grows as (slots x users)^2."""
    users = [[float(i), 100.0] for i in range(-20, 21)]  # 41 users
    slots = sm.MAX_CONE_SLOTS_X_USERS // len(users) + 1
    d = dict(small_scenario_dict, num_slots=slots, period_s=4.0 * slots, users=users)
    assert Scenario.from_dict(d).num_slots == slots  # default plans it
    for method in sm.CONE_PROGRAM_METHODS:
        _refused(dict(d, method=method), "method", str(sm.MAX_CONE_SLOTS_X_USERS), "MAX_CONE_SLOTS_X_USERS")
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(d))
    code, out, err = _run([str(p), "--quiet", "--method", "scp"])  # the option is held to the same limit
    assert code == 2 and "'method'" in err and str(sm.MAX_CONE_SLOTS_X_USERS) in err
