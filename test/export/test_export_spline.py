"""uav-isac-export of a plan with max_acceleration_mps2 (CONTRACT section 6, issue 23): the lap is timed at the
plan's limits. Every leg's DO_CHANGE_SPEED lies between L_n / slot and the commanded spline's proven speed bound
on that segment (<= max_speed_mps), and is the lowest cruise that flies the leg in one slot at the plan's
acceleration; the prediction never uses more than the plan's acceleration limit. Without the key the export is
what it was (test_export.py; the last test here: the same poses without the key take none of the spline's paths)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavwp

from uav_isac_ros.cli import export as cli
from uav_isac_ros.export.mission import MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_NAV_WAYPOINT, mission_items
from uav_isac_ros.export.source import load_plan
from uav_isac_ros.export.timing import _leg_time_s, leg_lengths_m, leg_speeds_mps, predict_lap
from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation
from uav_isac_ros.planner import plan
from uav_isac_ros.scenario import load_scenario

CONFIG = Path(__file__).resolve().parents[2] / "config"
A_MPS2 = 3.0


@pytest.fixture(scope="module")
def spline_json(tmp_path_factory) -> Path:
    """config/paper_geo.yaml with max_acceleration_mps2 3, planned once (default), as PLAN.json."""
    result = plan(load_scenario(CONFIG / "paper_geo.yaml").with_updates(max_acceleration_mps2=A_MPS2))
    assert result.feasible
    path = tmp_path_factory.mktemp("export_spline") / "PLAN.json"
    path.write_text(json.dumps(result.to_json_dict()))
    return path


def _wpl_speeds(path: Path, n: int) -> np.ndarray:
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    wps = [loader.wp(i) for i in range(loader.count())]
    for k in range(n):  # each speed follows its pose's waypoint
        assert wps[2 + 2 * k].command == MAV_CMD_NAV_WAYPOINT and wps[3 + 2 * k].command == MAV_CMD_DO_CHANGE_SPEED
    return np.array([wps[3 + 2 * k].param2 for k in range(n)])


def test_the_plan_file_says_spline_and_the_export_reads_its_bounds(spline_json):
    p = load_plan(spline_json)
    assert p.interpolation is Interpolation.CUBIC_SPLINE and p.spline and p.max_acceleration_mps2 == A_MPS2
    doc = json.loads(spline_json.read_text())["trajectory"]
    assert p.velocities_mps is not None and np.array_equal(p.velocities_mps[:, 0], doc["vx_mps"])
    bound = p.segment_speed_bound_mps
    np.testing.assert_allclose(bound, CommandedTrajectory.spline(p.xy_m, p.slot_s).speed_bound_mps, rtol=1e-9)
    assert np.all(bound <= p.scenario.max_speed_mps)  # a proven plan
    assert np.all(bound >= leg_speeds_mps(p.xy_m, p.slot_s) * (1 - 1e-12))  # the chord is never longer than the arc


def test_a_spline_plans_legs_cruise_between_the_leg_speed_and_the_proven_bound(spline_json, tmp_path, capsys):
    out = tmp_path / "spline.wpl"
    assert cli.main([str(spline_json), "--format", "wpl", "--output", str(out)]) == 0
    printed = capsys.readouterr().out
    p = load_plan(spline_json)
    speeds = _wpl_speeds(out, p.num_slots)
    base = leg_speeds_mps(p.xy_m, p.slot_s)
    cap = p.segment_speed_bound_mps
    assert np.all(speeds >= base - 1e-9) and np.all(speeds <= cap + 1e-9)
    assert np.all(speeds <= p.scenario.max_speed_mps + 1e-9)
    timing = predict_lap(p.xy_m, p.slot_s, A_MPS2, 2.0, cap)
    np.testing.assert_allclose(speeds, timing.cruise_speed_mps, rtol=1e-9)  # the file's speeds are the timed ones
    assert f"predicted lap {timing.lap_s:.2f} s" in printed and "acceleration 3 m/s^2" in printed  # the plan's A
    # every leg: one slot at the lowest such cruise, or the cap when none reaches it
    length = leg_lengths_m(p.xy_m)
    c = timing.corner_speed_mps
    for k in range(p.num_slots):
        v0, v1 = c[k], c[(k + 1) % p.num_slots]
        assert v0 <= speeds[k] + 1e-9 and v1 <= speeds[k] + 1e-9  # the profile stays below the cruise
        t = _leg_time_s(length[k], speeds[k], v0, v1, A_MPS2)
        if speeds[k] < cap[k] - 1e-9:
            assert t == pytest.approx(p.slot_s, rel=1e-9)
            assert _leg_time_s(length[k], speeds[k] * (1 - 1e-6), v0, v1, A_MPS2) > p.slot_s  # and the lowest
        else:
            assert t >= p.slot_s * (1 - 1e-12)
    # making up the corners on the legs: the lap is no longer than at L_n / slot, and never shorter than the period
    plain = predict_lap(p.xy_m, p.slot_s, A_MPS2, 2.0)
    assert p.period_s * (1 - 1e-12) <= timing.lap_s <= plain.lap_s
    assert timing.max_drift_s <= plain.max_drift_s + 1e-12


def test_the_lap_never_uses_more_than_the_plans_acceleration(spline_json, tmp_path, capsys):
    assert cli.main([str(spline_json), "--format", "geojson", "--output", str(tmp_path / "x.geojson"),
                     "--acceleration-mps2", "8"]) == 0
    printed = capsys.readouterr().out
    assert "above the plan's max_acceleration_mps2 3" in printed and "acceleration 3 m/s^2" in printed
    assert cli.main([str(spline_json), "--format", "geojson", "--output", str(tmp_path / "y.geojson"),
                     "--acceleration-mps2", "1.5"]) == 0  # a slower autopilot is timed as it is
    printed = capsys.readouterr().out
    p = load_plan(spline_json)
    slow = predict_lap(p.xy_m, p.slot_s, 1.5, 2.0, p.segment_speed_bound_mps)
    assert "acceleration 1.5 m/s^2" in printed and f"predicted lap {slow.lap_s:.2f} s" in printed
    assert "above the plan's" not in printed


def test_lap_with_caps_by_hand_on_a_square():
    # 90 degree corners at 10 m/s^2 within 2 m: corner speed c; a leg of 40 m in 4 s from c to c needs a cruise v
    # with 2 (v - c) / a + (40 - 2 (v^2 - c^2) / (2 a)) / v = 4, i.e. v^2 - (2c + 4a) v + (40 a + c^2) = 0
    square = np.array([[0, 0], [40, 0], [40, 40], [0, 40]], float)
    a = 10.0
    c = math.sqrt(a * 2.0 * math.cos(math.pi / 4) / (1 - math.cos(math.pi / 4)))
    b, k = 2 * c + 4 * a, 40 * a + c * c
    v = 0.5 * (b - math.sqrt(b * b - 4 * k))
    assert 10.0 < v < math.sqrt(k)  # above L / slot, and the cruise is reached
    roomy = predict_lap(square, 4.0, a, 2.0, np.full(4, 20.0))
    np.testing.assert_allclose(roomy.corner_speed_mps, c)
    np.testing.assert_allclose(roomy.cruise_speed_mps, v, rtol=1e-12)
    assert roomy.lap_s == pytest.approx(16.0, rel=1e-12) and roomy.max_drift_s == pytest.approx(0.0, abs=1e-9)
    tight = predict_lap(square, 4.0, a, 2.0, np.full(4, 10.1))  # below v: the cap, the lap is longer
    assert np.all(tight.cruise_speed_mps == 10.1)
    assert 16.0 < tight.lap_s < predict_lap(square, 4.0, a, 2.0).lap_s
    at_leg_speed = predict_lap(square, 4.0, a, 2.0, np.full(4, 10.0))  # a cap at L_n / slot is the plain lap
    assert at_leg_speed.lap_s == pytest.approx(predict_lap(square, 4.0, a, 2.0).lap_s, rel=1e-12)
    # out of reach: at 2.5 m/s^2 no cruise flies the leg in one slot, so every leg cruises at its cap
    slow = predict_lap(square, 4.0, 2.5, 2.0, np.full(4, 20.0))
    assert np.all(slow.cruise_speed_mps == 20.0) and slow.lap_s > 16.0


def test_an_export_without_the_key_ignores_the_spline_code_paths(spline_json, tmp_path):
    """The same poses without the key (interpolation linear, no max_acceleration_mps2): legs at L_n / slot, the
    mission exactly what mission_items writes by default, the lap predicted at 2.5 m/s^2 without caps."""
    doc = json.loads(spline_json.read_text())
    doc["scenario"].pop("max_acceleration_mps2")
    for key in ("interpolation", "vx_mps", "vy_mps", "ax_mps2", "ay_mps2"):
        doc["trajectory"].pop(key)
    linear = tmp_path / "linear.json"
    linear.write_text(json.dumps(doc))
    p = load_plan(linear)
    assert not p.spline and p.segment_speed_bound_mps is None and p.max_acceleration_mps2 is None
    out = tmp_path / "linear.wpl"
    assert cli.main([str(linear), "--format", "wpl", "--output", str(out)]) == 0
    np.testing.assert_allclose(_wpl_speeds(out, p.num_slots), leg_speeds_mps(p.xy_m, p.slot_s), rtol=0, atol=1e-9)
    assert mission_items(p, 1, 2.0) == mission_items(p, 1, 2.0, None)
