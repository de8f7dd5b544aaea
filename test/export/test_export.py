"""uav-isac-export (CONTRACT section 5): third-party readers accept every file (pymavlink reads the
WPL, a JSON schema written from QGroundControl's plan loaders accepts the .plan, the geojson
package and shapely the GeoJSON), poses come back to 1 cm, each leg's speed makes it one slot, the
fence lies inside Omega, the lap prediction, and the exit codes."""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import geojson
import jsonschema
import numpy as np
import pytest
import shapely.geometry
from pymavlink import mavwp

from uav_isac_ros.cli import export as cli
from uav_isac_ros.export.mission import (MAV_CMD_DO_CHANGE_SPEED, MAV_CMD_DO_JUMP, MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT,
                                         mission_items)
from uav_isac_ros.export.source import ExportPlan, load_plan
from uav_isac_ros.export.timing import leg_lengths_m, predict_lap
from uav_isac_ros.geo import Origin
from uav_isac_ros.model.regions import Circle
from uav_isac_ros.scenario import load_scenario, model_of
from uav_isac_ros.planner import plan

CONFIG = Path(__file__).resolve().parents[2] / "config"
LAPS = 3


@pytest.fixture(scope="module")
def plan_json(tmp_path_factory) -> Path:
    """config/paper_geo.yaml planned once, as PLAN.json."""
    result = plan(load_scenario(CONFIG / "paper_geo.yaml"))
    assert result.feasible
    path = tmp_path_factory.mktemp("export") / "PLAN.json"
    path.write_text(json.dumps(result.to_json_dict()))
    return path


@pytest.fixture(scope="module")
def exported(plan_json) -> dict:
    """Every format written once by the command (qgc for both firmwares), with what it printed."""
    out = {}
    for fmt, extra in (("wpl", []), ("qgc", []), ("qgc-ardupilot", ["--firmware", "ardupilot"]), ("geojson", [])):
        path = plan_json.parent / f"out.{fmt}"
        argv = [str(plan_json), "--format", fmt.split("-")[0], "--output", str(path), "--laps", str(LAPS)] + extra
        assert cli.main(argv) == 0, fmt
        out[fmt] = path
    return out


@pytest.fixture(scope="module")
def export_plan(plan_json) -> ExportPlan:
    return load_plan(plan_json)


# -- WPL: pymavlink's MAVWPLoader ------------------------------------------------------------------------
def test_wpl_is_read_by_pymavlink_and_gives_back_every_pose(exported, export_plan):
    text = exported["wpl"].read_text()
    lines = text.splitlines()
    assert lines[0] == "QGC WPL 110" and all(len(row.split("\t")) == 12 for row in lines[1:])
    assert all(re.fullmatch(r"-?\d+\.\d{8,}", f) for row in lines[1:] for f in row.split("\t")[8:10])  # >= 8 decimals
    loader = mavwp.MAVWPLoader()
    n_items = loader.load(str(exported["wpl"]))
    wps = [loader.wp(i) for i in range(n_items)]
    n = export_plan.num_slots
    assert n_items == 1 + 1 + 2 * n + 1 + 1  # home, takeoff, (waypoint, speed) per pose, jump, closing waypoint
    home, takeoff = wps[0], wps[1]
    o, h = export_plan.origin, export_plan.altitude_m
    assert (home.frame, home.command, home.x, home.y, home.z) == (0, MAV_CMD_NAV_WAYPOINT, o.lat_deg, o.lon_deg, o.alt_m)
    assert (takeoff.command, takeoff.frame, takeoff.z) == (MAV_CMD_NAV_TAKEOFF, 3, h)
    nav = [w for w in wps[2:] if w.command == MAV_CMD_NAV_WAYPOINT]
    assert len(nav) == n + 1 and all(w.frame == 3 and w.z == h for w in nav)
    back = o.to_enu([w.x for w in nav], [w.y for w in nav])
    assert np.abs(back[:n] - export_plan.xy_m).max() < 0.01  # every pose to 1 cm
    assert np.abs(back[n] - export_plan.xy_m[0]).max() < 0.01  # the closing waypoint is pose 0
    speeds = [w for w in wps if w.command == MAV_CMD_DO_CHANGE_SPEED]
    assert len(speeds) == n and all(w.param1 == 1.0 and w.param3 == -1.0 for w in speeds)
    for k in range(n):  # each speed follows its pose's waypoint
        assert wps[2 + 2 * k].command == MAV_CMD_NAV_WAYPOINT and wps[3 + 2 * k] is speeds[k]
    legs = leg_lengths_m(back[: n])
    assert sum(legs / np.array([w.param2 for w in speeds])) == pytest.approx(export_plan.period_s, rel=1e-6)
    (jump,) = [w for w in wps if w.command == MAV_CMD_DO_JUMP]
    assert wps[int(jump.param1)] is nav[0] and jump.param2 == LAPS - 1


def test_the_origin_option_replaces_the_plans_origin(plan_json, tmp_path, export_plan):
    out = tmp_path / "elsewhere.wpl"
    assert cli.main([str(plan_json), "--format", "wpl", "--output", str(out), "--origin", "-33.86", "151.21", "5"]) == 0
    loader = mavwp.MAVWPLoader()
    loader.load(str(out))
    wps = [loader.wp(i) for i in range(loader.count())]
    assert (wps[0].x, wps[0].y, wps[0].z) == (-33.86, 151.21, 5.0)
    nav = [w for w in wps[2:] if w.command == MAV_CMD_NAV_WAYPOINT][: export_plan.num_slots]
    back = Origin(-33.86, 151.21, 5.0).to_enu([w.x for w in nav], [w.y for w in nav])
    assert np.abs(back - export_plan.xy_m).max() < 0.01
    assert not any(w.command == MAV_CMD_DO_JUMP for w in wps)  # one lap: no jump


# -- .plan: a schema from QGroundControl's own loaders -------------------------------------------------
# Rules from mavlink/qgroundcontrol src/MissionManager (and src/JsonHelper.cc):
# JsonHelper::_loadGeoCoordinate, altitudeRequired: "Coordinate array must contain 3 values", each "double or null"
COORDINATE_3 = {"type": "array", "minItems": 3, "maxItems": 3, "items": {"type": ["number", "null"]}}
COORDINATE_2 = {**COORDINATE_3, "minItems": 2, "maxItems": 2}  # the same without altitude (fence polygon vertices)
SIMPLE_ITEM = {
    "type": "object",
    # MissionItem::load keyInfoList: type String, frame Double, command Double, params Array, autoContinue Bool (required),
    # doJumpId Double (optional)
    "required": ["type", "frame", "command", "params", "autoContinue"],
    "properties": {
        "type": {"const": "SimpleItem"},  # "Type found: %1 must be: SimpleItem" (VisualMissionItem::jsonTypeSimpleItemValue)
        "frame": {"type": "number"},
        "command": {"type": "number"},
        # "params key must contains 7 values"; params 1-4 "must be double or null"
        "params": {"type": "array", "minItems": 7, "maxItems": 7, "items": {"type": ["number", "null"]}},
        "autoContinue": {"type": "boolean"},
        "doJumpId": {"type": "number"},
    },
}
PLAN_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "type": "object",
    # PlanMasterController: _planFileType "Plan", _planFileVersion 1, objects mission, geoFence, rallyPoints;
    # JsonHelper::validateExternalQGCJsonFile checks fileType and version
    "required": ["fileType", "version", "mission", "geoFence", "rallyPoints"],
    "properties": {
        "fileType": {"const": "Plan"},
        "version": {"const": 1},
        "groundStation": {"type": "string"},
        "mission": {
            "type": "object",
            # MissionController::_loadJsonMissionFileV2 rootKeyInfoList: plannedHomePosition Array, items Array, firmwareType
            # Double (required); vehicleType, cruiseSpeed, hoverSpeed, globalPlanAltitudeMode Double (optional)
            "required": ["version", "plannedHomePosition", "items", "firmwareType"],
            "properties": {
                "version": {"const": 2},  # _loadItemsFromJson: minimum and maximum supported version 2
                "firmwareType": {"type": "number"},
                "vehicleType": {"type": "number"},
                "cruiseSpeed": {"type": "number"},
                "hoverSpeed": {"type": "number"},
                "globalPlanAltitudeMode": {"type": "number"},
                "plannedHomePosition": COORDINATE_3,  # loadGeoCoordinate(..., altitudeRequired true, ...)
                "items": {"type": "array", "items": SIMPLE_ITEM},
            },
        },
        "geoFence": {
            "type": "object",
            # GeoFenceController::load keyInfoList: version Double, circles Array, polygons Array (required), breachReturn
            # Array (optional); "GeoFence supports version 2" (_jsonCurrentVersion)
            "required": ["version", "circles", "polygons"],
            "properties": {
                "version": {"const": 2},
                "circles": {"type": "array"},
                "breachReturn": COORDINATE_3,
                "polygons": {"type": "array", "items": {
                    "type": "object",
                    # QGCFencePolygon::loadFromJson: version Double, inclusion Bool (required), "only supports version 1";
                    # QGCMapPolygon::loadFromJson: polygon required, loadGeoCoordinateArray without altitude
                    "required": ["version", "inclusion", "polygon"],
                    "properties": {"version": {"const": 1}, "inclusion": {"type": "boolean"},
                                   "polygon": {"type": "array", "minItems": 3, "items": COORDINATE_2}}}},
            },
        },
        "rallyPoints": {
            "type": "object",
            # RallyPointController::load keyInfoList: version Double, points Array (required); "Rally Points supports version 2";
            # points through loadGeoCoordinateArray with altitude
            "required": ["version", "points"],
            "properties": {"version": {"const": 2}, "points": {"type": "array", "items": COORDINATE_3}},
        },
    },
}


def _check_jumps(items: list[dict]) -> None:
    """What the schema cannot say: MissionController's DO_JUMP fix-up finds the item whose doJumpId is the jump's
    param1 ("Could not find doJumpId"), so every doJumpId is unique and every jump's target exists."""
    ids = [it["doJumpId"] for it in items]
    assert len(set(ids)) == len(ids)
    for it in items:
        if it["command"] == MAV_CMD_DO_JUMP:
            assert ids.count(it["params"][0]) == 1


@pytest.mark.parametrize("fmt, firmware_type", [("qgc", 12), ("qgc-ardupilot", 3)])
def test_plan_file_passes_qgroundcontrols_loader_rules(exported, export_plan, fmt, firmware_type):
    doc = json.loads(exported[fmt].read_text())
    jsonschema.validate(doc, PLAN_SCHEMA)
    mission = doc["mission"]
    assert (mission["firmwareType"], mission["vehicleType"], mission["globalPlanAltitudeMode"]) == (firmware_type, 2, 1)
    o = export_plan.origin
    assert mission["plannedHomePosition"] == [o.lat_deg, o.lon_deg, o.alt_m]
    items = mission["items"]
    _check_jumps(items)
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))  # 1-based sequence (home is 0)
    (jump,) = [it for it in items if it["command"] == MAV_CMD_DO_JUMP]
    target = items[int(jump["params"][0]) - 1]
    assert target["command"] == MAV_CMD_NAV_WAYPOINT and jump["params"][1] == LAPS - 1
    nav = [it for it in items if it["command"] == MAV_CMD_NAV_WAYPOINT]
    back = o.to_enu([it["params"][4] for it in nav], [it["params"][5] for it in nav])
    assert np.abs(back[: export_plan.num_slots] - export_plan.xy_m).max() < 0.01
    assert target is nav[0]
    assert doc["rallyPoints"] == {"version": 2, "points": []}


def test_schema_refuses_what_qgroundcontrol_refuses(exported):
    doc = json.loads(exported["qgc"].read_text())
    broken = [("params", lambda d: d["mission"]["items"][0].update(params=[0.0] * 6)),
              ("home", lambda d: d["mission"].update(plannedHomePosition=[47.0, 8.0])),
              ("fence version", lambda d: d["geoFence"].update(version=1)),
              ("rally version", lambda d: d["rallyPoints"].update(version=1)),
              ("mission version", lambda d: d["mission"].update(version=1))]
    for what, breaks in broken:
        bad = json.loads(json.dumps(doc))
        breaks(bad)
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, PLAN_SCHEMA)
    dup = json.loads(json.dumps(doc))
    dup["mission"]["items"][1]["doJumpId"] = dup["mission"]["items"][0]["doJumpId"]
    with pytest.raises(AssertionError):
        _check_jumps(dup["mission"]["items"])


def test_geofence_lies_inside_omega(exported, export_plan):
    (fence,) = json.loads(exported["qgc"].read_text())["geoFence"]["polygons"]
    assert fence["inclusion"] is True
    v = export_plan.origin.to_enu(*np.array(fence["polygon"]).T)
    assert np.all(export_plan.omega.max_violation_m(v) <= 0.0)
    # Lemma 1 again, independently of Omega: every vertex within d0_bar of every point of D
    d0 = model_of(export_plan.scenario).detection_radius_m
    for part in export_plan.scenario.region.parts:
        if isinstance(part, Circle):
            far = np.hypot(*(v - np.asarray(part.center_m)).T) + part.radius_m
        else:
            far = np.linalg.norm(v[:, None, :] - part.vertices[None, :, :], axis=-1).max(axis=1)
        assert far.max() <= d0
    assert shapely.geometry.Polygon(v).exterior.is_ccw
    # and it is not a token polygon: it covers most of Omega
    omega_area = shapely.geometry.Polygon(export_plan.omega.boundary_polygon(720)).area
    assert shapely.geometry.Polygon(v).area > 0.99 * omega_area


# -- GeoJSON: the geojson package and shapely ------------------------------------------------------------
def test_geojson_is_valid_and_its_rings_are_counter_clockwise(exported, export_plan):
    text = exported["geojson"].read_text()
    assert geojson.loads(text).is_valid, geojson.loads(text).errors()
    fc = json.loads(text)  # the coordinates as written (geojson.loads rounds them to 6 decimals)
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    n = export_plan.num_slots
    assert kinds.count("trajectory") == 1 and kinds.count("pose") == n and kinds.count("deployment_region") == 1
    assert kinds.count("user") == export_plan.scenario.num_users and kinds.count("sensing_region") == 1
    polygons = [f for f in fc["features"] if f["geometry"]["type"] == "Polygon"]
    assert polygons and all(shapely.geometry.shape(f["geometry"]).exterior.is_ccw for f in polygons)
    (line,) = [f for f in fc["features"] if f["properties"]["kind"] == "trajectory"]
    coords = np.array(line["geometry"]["coordinates"])
    assert len(coords) == n + 1 and np.array_equal(coords[0], coords[-1])
    poses = [f for f in fc["features"] if f["properties"]["kind"] == "pose"]
    assert [p["properties"]["slot"] for p in poses] == list(range(n))
    assert [p["properties"]["t_s"] for p in poses] == pytest.approx([k * export_plan.slot_s for k in range(n)])
    ll = np.array([p["geometry"]["coordinates"][:2] for p in poses])
    back = export_plan.origin.to_enu(ll[:, 1], ll[:, 0])
    assert np.abs(back - export_plan.xy_m).max() < 1e-6  # full precision, far beyond 8 decimals
    (region,) = [f for f in fc["features"] if f["properties"]["kind"] == "sensing_region"]
    ring = np.array(region["geometry"]["coordinates"][0])[:-1]
    r = np.hypot(*export_plan.origin.to_enu(ring[:, 1], ring[:, 0]).T)
    assert r.min() >= 50.0 - 1e-6  # the circle's circumscribed polygon contains the disc


# -- leg speeds and the lap prediction -------------------------------------------------------------------
def _hand_plan(xy_m, slot_s: float, export_plan: ExportPlan) -> ExportPlan:
    return ExportPlan(np.asarray(xy_m, float), 20.0, slot_s, export_plan.origin, export_plan.scenario)


def test_the_speeds_of_one_lap_add_up_to_the_period(export_plan):
    for p in (export_plan, _hand_plan([[0, 0], [30, 0], [30, 0], [30, 40], [0, 40]], 5.0, export_plan)):
        items = mission_items(p, 1, 2.0)
        nav = [k for k, it in enumerate(items) if it.command == MAV_CMD_NAV_WAYPOINT][: p.num_slots]
        lengths = leg_lengths_m(p.xy_m)
        total = 0.0
        for k, n_item in enumerate(nav):
            speed = items[n_item + 1]
            assert speed.command == MAV_CMD_DO_CHANGE_SPEED
            total += lengths[k] / speed.params[1] if speed.params[1] > 0 else items[n_item].params[0]  # a hold: its time
        assert total == pytest.approx(p.period_s, rel=1e-12)


def test_lap_prediction_by_hand_on_a_square(export_plan):
    square = [[0, 0], [40, 0], [40, 40], [0, 40]]
    timing = predict_lap(np.array(square, float), 4.0, 2.5, 2.0)
    # 90 degree corners: the arc within 2 m of the corner has radius 2 cos45 / (1 - cos45); c = sqrt(2.5 r)
    c = math.sqrt(2.5 * 2.0 * math.cos(math.pi / 4) / (1 - math.cos(math.pi / 4)))
    np.testing.assert_allclose(timing.corner_speed_mps, c)
    # each leg: 10 m/s cruise, accelerate from c and brake to c over (100 - c^2) / 5 m each
    d = (100.0 - c * c) / 5.0
    leg = 2 * (10.0 - c) / 2.5 + (40.0 - 2 * d) / 10.0
    assert timing.lap_s == pytest.approx(4 * leg)
    assert timing.lap_s > timing.period_s and timing.drift_s[-1] == pytest.approx(timing.lap_s - 16.0)
    assert predict_lap(np.array(square, float), 4.0, 1e9, 2.0).lap_s == pytest.approx(16.0, rel=1e-6)
    # a reversal stops: an out-and-back leg pair
    back_forth = predict_lap(np.array([[0, 0], [20, 0]], float), 4.0, 2.5, 2.0)
    np.testing.assert_array_equal(back_forth.corner_speed_mps, [0.0, 0.0])


def test_the_command_prints_the_lap_against_the_period(plan_json, tmp_path, capsys, export_plan):
    assert cli.main([str(plan_json), "--format", "geojson", "--output", str(tmp_path / "x.geojson"),
                     "--acceleration-mps2", "2.5", "--acceptance-radius-m", "2"]) == 0
    out = capsys.readouterr().out
    lap = predict_lap(export_plan.xy_m, export_plan.slot_s, 2.5, 2.0)
    assert f"predicted lap {lap.lap_s:.2f} s against the period {export_plan.period_s:.2f} s" in out
    assert f"drift by up to {lap.max_drift_s:.2f} s" in out
    assert "keeps the path but not the slot timing" in out


# -- exit codes ------------------------------------------------------------------------------------------
def test_bad_input_exits_2_naming_it(plan_json, tmp_path, capsys):
    doc = json.loads(plan_json.read_text())
    infeasible = tmp_path / "infeasible.json"
    infeasible.write_text(json.dumps({"status": "infeasible", "reason": "empty deployment region"}))
    metric = tmp_path / "metric.json"
    metric.write_text(json.dumps({**{k: v for k, v in doc.items() if k != "origin"},
                                  "scenario": {k: v for k, v in doc["scenario"].items() if not k.startswith("origin_")}}))
    out = str(tmp_path / "out.wpl")
    cases = [([str(tmp_path / "missing.json")], "PLAN.json"), ([str(infeasible)], "status"), ([str(metric)], "origin"),
             ([str(plan_json), "--laps", "0"], "--laps"), ([str(plan_json), "--laps", "40000"], "--laps"),
             ([str(plan_json), "--acceleration-mps2", "0"], "--acceleration-mps2"),
             ([str(plan_json), "--acceptance-radius-m", "nan"], "--acceptance-radius-m"),
             ([str(plan_json), "--origin", "95", "0", "0"], "--origin")]
    for argv, field in cases:
        assert cli.main(argv + ["--format", "wpl", "--output", out]) == 2, field
        assert f"bad input: {field}" in capsys.readouterr().err
    assert cli.main([str(plan_json), "--format", "wpl", "--output", str(tmp_path / "no" / "dir.wpl")]) == 2
    assert "bad input: --output" in capsys.readouterr().err
    assert not Path(out).exists()


def test_internal_error_exits_4(plan_json, tmp_path, monkeypatch, capsys):
    def broken(*args):
        raise RuntimeError("boom")

    monkeypatch.setattr(cli, "wpl_text", broken)
    assert cli.main([str(plan_json), "--format", "wpl", "--output", str(tmp_path / "x.wpl")]) == 4
    assert "internal error: RuntimeError: boom" in capsys.readouterr().err


def test_the_console_script_is_installed_and_runs(plan_json, tmp_path):
    import subprocess
    import sys
    from importlib.metadata import entry_points

    names = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    assert names.get("uav-isac-export") == "uav_isac_ros.cli.export:main"
    script = Path(sys.executable).parent / "uav-isac-export"
    out = tmp_path / "paper.plan"
    run = subprocess.run([str(script), str(plan_json), "--format", "qgc", "--output", str(out)], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    assert "predicted lap" in run.stdout and json.loads(out.read_text())["fileType"] == "Plan"


def test_a_leg_faster_than_the_firmwares_cap_is_reported(plan_json, tmp_path, capsys):
    doc = json.loads(plan_json.read_text())
    doc["trajectory"]["slot_s"] /= 1.5  # every leg 1.5 times faster: 15 m/s for the paper plan
    fast = tmp_path / "fast.json"
    fast.write_text(json.dumps(doc))
    speeds = leg_lengths_m(np.column_stack((doc["trajectory"]["x_m"], doc["trajectory"]["y_m"]))) / doc["trajectory"]["slot_s"]
    assert 12.0 < speeds.max() < 20.0
    for firmware, warned in (("px4", True), ("ardupilot", False)):
        assert cli.main([str(fast), "--format", "qgc", "--output", str(tmp_path / "f.plan"), "--firmware", firmware]) == 0
        out = capsys.readouterr().out
        assert ("warning: leg speeds up to" in out) is warned, firmware
