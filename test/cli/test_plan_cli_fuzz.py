"""Property-based fuzz of the scenario loader and ``uav-isac-plan`` (issue 16, point 3).

Valid scenarios are mutated (keys dropped, duplicated, retyped; extreme and non-finite numbers; huge and empty
lists; nested garbage; broken YAML). Every outcome of ``Scenario.from_dict`` is a ``Scenario`` or a
``ScenarioError``; the CLI exits 0, 2, 3 or 4 with a message and never prints a traceback, and on exit 0 the
PLAN.json certificate is proven. The plans are tiny (10 slots at most, a time limit of 1 s). Also runs the
mutated files of ``test/data/mutated_scenarios`` (``make_mutated_scenarios.py``) against ``expected.json``.
"""
from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uav_isac_ros.cli import plan as cli
from uav_isac_ros.scenario import MAX_NUM_SLOTS, MAX_POLYGON_VERTICES, MAX_USERS, Scenario, ScenarioError

ROOT = Path(__file__).resolve().parents[2]
MUTATED = ROOT / "test" / "data" / "mutated_scenarios"
EXPECTED = json.loads((MUTATED / "expected.json").read_text())
SCRIPT = Path(sys.executable).with_name("uav-isac-plan")

BASE = {
    "altitude_m": 20.0, "period_s": 40.0, "num_slots": 10, "max_speed_mps": 10.0, "localization_slots": 3,
    "transmit_power_dbm": 20.0, "channel_gain_db": -60.0, "comm_noise_dbm": -100.0, "sensing_noise_dbm": -100.0,
    "rcs_gain_db": 53.0, "range_noise_scale": 100.0, "crb_max_m2": 0.05, "detection_radius_m": 120.0,
    "frame_id": "map", "random_seed": 0,
    "users": [[-100.0, 60.0], [90.0, 70.0], [10.0, -110.0]],
    "sensing_regions": [{"circle": {"center": [0.0, 0.0], "radius": 20.0}},
                        {"polygon": [[30.0, 0.0], [45.0, 0.0], [45.0, 10.0]]}],
    "max_iterations": 3, "time_limit_s": 1.0,
}
KEYS = sorted(BASE) + ["detection_snr_db", "method", "tolerance", "origin_lat_deg", "origin_lon_deg", "origin_alt_m",
                       "users_geo", "unknown_key"]

EXTREME = st.sampled_from([0, -0.0, 1, -1, 3, 2.5, 1e-320, 1e-9, 1e9, 1e308, -1e308, 10**30, -(10**30), 10**400, 2**63,
                           math.nan, math.inf, -math.inf, 1e6, -1e6, 200.0, -200.0, 0.1, 1e4, MAX_NUM_SLOTS])
SCALARS = (st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=True, allow_infinity=True)
           | st.text(max_size=6) | EXTREME)
GARBAGE = st.recursive(SCALARS, lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                                          max_size=3), max_leaves=8)
POINT = st.lists(SCALARS, min_size=0, max_size=3) | st.tuples(st.floats(-300, 300), st.floats(-300, 300)).map(list)


def _huge_list(n):
    return [[float(i % 97), float(i // 97)] for i in range(n)]


@st.composite
def mutation(draw):
    """One change to a scenario mapping, as a function of the mapping (shown in hypothesis' report by its name)."""
    kind = draw(st.sampled_from(["drop", "retype", "extreme", "users", "regions", "nest", "near"]))
    key = draw(st.sampled_from(KEYS))
    if kind == "drop":
        return f"drop {key}", lambda d: d.pop(key, None)
    if kind in ("retype", "extreme"):
        value = draw(GARBAGE if kind == "retype" else EXTREME)
        return f"{key} = {value!r}", lambda d: d.__setitem__(key, copy.deepcopy(value))
    if kind == "near":  # a valid-looking change: a number nearby, which may well plan
        value = draw(st.floats(0.5, 2.0))
        return f"{key} *= {value}", lambda d: d.__setitem__(key, d[key] * value) if isinstance(
            d.get(key), float) else None
    if kind == "users":
        value = draw(st.sampled_from(["empty", "huge", "point"]))
        if value == "empty":
            return "users = []", lambda d: d.__setitem__("users", [])
        if value == "huge":
            return "users huge", lambda d: d.__setitem__("users", _huge_list(MAX_USERS + 1))
        point = draw(POINT)
        rest = lambda d: d["users"][1:] if isinstance(d.get("users"), list) else []  # noqa: E731 (an earlier change
        # may have made users a scalar)
        return f"users[0] = {point!r}", lambda d: d.__setitem__("users", [point] + rest(d))
    if kind == "regions":
        part = draw(st.sampled_from(["empty", "huge", "circle", "polygon", "garbage"]))
        if part == "empty":
            return "regions = []", lambda d: d.__setitem__("sensing_regions", [])
        if part == "huge":
            big = [{"polygon": _huge_list(MAX_POLYGON_VERTICES + 1)}]
            return "polygon huge", lambda d: d.__setitem__("sensing_regions", big)
        if part == "circle":
            body = {"center": draw(POINT), "radius": draw(SCALARS)}
            return f"circle {body!r}", lambda d: d.__setitem__("sensing_regions", [{"circle": body}])
        if part == "polygon":
            verts = draw(st.lists(POINT, max_size=6))
            return f"polygon {verts!r}", lambda d: d.__setitem__("sensing_regions", [{"polygon": verts}])
        junk = draw(GARBAGE)
        return f"regions = [{junk!r}]", lambda d: d.__setitem__("sensing_regions", [junk])
    junk = draw(GARBAGE)
    return f"{key} = {{'x': {junk!r}}}", lambda d: d.__setitem__(key, {"x": junk})


def _mutated(changes):
    d = copy.deepcopy(BASE)
    for _, change in changes:
        change(d)
    return d


def _tiny(d):
    """Keep a plan of the fuzz tiny: at most 10 slots, 3 iterations and a 1 s time limit (invalid values stay)."""
    for key, cap in (("num_slots", 10), ("max_iterations", 3), ("time_limit_s", 1.0)):
        v = d.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and cap < v <= 1e7:
            d[key] = type(v)(cap)
    return d


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def _check_outcome(code, out, err, plan_path):
    text = out + err
    assert code in (0, 2, 3, 4), text
    assert text.strip(), "no message"
    assert "Traceback" not in text, text
    if code == 2:
        assert err.startswith("uav-isac-plan: bad input: scenario key '"), err
    if code == 0:
        plan = json.loads(Path(plan_path).read_text())
        assert plan["certificate"]["proven"] is True
        assert max(plan["certificate"]["per_slot_upper_bound_m2"]) <= plan["scenario"]["crb_max_m2"]
    elif code in (3, 4) and Path(plan_path).exists():
        plan = json.loads(Path(plan_path).read_text())
        assert set(plan) == {"status", "reason"} and plan["reason"]


# -- the loader ---------------------------------------------------------------------------------------------------------


@settings(max_examples=400, deadline=2000, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.lists(mutation(), min_size=1, max_size=3))
def test_every_mutated_mapping_is_a_scenario_or_a_scenario_error(changes):
    d = _mutated(changes)
    try:
        sc = Scenario.from_dict(d)
    except ScenarioError as exc:
        assert isinstance(exc.key, str) and exc.key and exc.problem
        return
    assert isinstance(sc, Scenario)
    assert Scenario.from_dict(sc.to_dict()) == sc  # a valid scenario round-trips


@settings(max_examples=200, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(GARBAGE)
def test_any_garbage_root_is_a_scenario_error(data):
    with pytest.raises(ScenarioError):
        Scenario.from_dict(data)


# -- the CLI, in process --------------------------------------------------------------------------------------------------


def _text_edit(draw_kind, text):
    if draw_kind == "duplicate-key":  # the later one wins in YAML as PyYAML reads it
        return text + "altitude_m: -5\n"
    if draw_kind == "truncate":
        return text[: max(1, len(text) // 3)]
    if draw_kind == "tab":
        return text.replace("\n  ", "\n\t", 1)
    if draw_kind == "flow-garbage":
        return text + "users: [[1, 2], {a: [}\n"
    return text


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(mutation(), min_size=0, max_size=2),
       st.sampled_from(["none", "none", "none", "duplicate-key", "truncate", "tab", "flow-garbage"]))
def test_the_cli_exits_0_2_3_or_4_with_a_message_and_never_a_traceback(tmp_path, changes, edit):
    d = _tiny(_mutated(changes))
    text = _text_edit(edit, yaml.safe_dump(d, sort_keys=False))
    path, plan_path = tmp_path / "s.yaml", tmp_path / "plan.json"
    path.write_text(text)
    plan_path.unlink(missing_ok=True)
    code, out, err = _run([str(path), "--quiet", "--output", str(plan_path)])
    _check_outcome(code, out, err, plan_path)


# -- the mutated files -------------------------------------------------------------------------------------------------


def test_the_mutated_files_are_what_the_generator_writes():
    names = {p.name for p in MUTATED.iterdir() if p.suffix == ".yaml"}
    assert names == set(EXPECTED) and len(names) >= 60


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_mutated_file_gets_its_exit_code_and_message(tmp_path, name):
    plan_path = tmp_path / "plan.json"
    code, out, err = _run([str(MUTATED / name), "--quiet", "--output", str(plan_path)])
    _check_outcome(code, out, err, plan_path)
    assert code in EXPECTED[name]["exit_codes"], out + err
    assert EXPECTED[name]["message_contains"] in out + err


# -- a handful through the console script ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["extreme_num_slots_1e07.yaml", "extreme_transmit_power_dbm_1e06.yaml",
                                  "infeasible_speed_1e-6.yaml", "yaml_unclosed.yaml", "binary_garbage.yaml",
                                  "planned_polygon.yaml"])
def test_the_console_script_exits_with_a_message_and_no_traceback(tmp_path, name):
    assert SCRIPT.exists(), SCRIPT
    plan_path = tmp_path / "plan.json"
    env = dict(os.environ, PYTHONWARNINGS="ignore")
    p = subprocess.run([str(SCRIPT), str(MUTATED / name), "--quiet", "--output", str(plan_path)], capture_output=True,
                       text=True, timeout=120, env=env)
    _check_outcome(p.returncode, p.stdout, p.stderr, plan_path)
    assert p.returncode in EXPECTED[name]["exit_codes"], p.stdout + p.stderr
    assert EXPECTED[name]["message_contains"] in p.stdout + p.stderr
