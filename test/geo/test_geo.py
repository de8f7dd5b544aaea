"""Geo-referenced scenarios (CONTRACT section 5): the origin and its ENU plane, geographic inputs
converted to metres at load time (the same plan as the metric scenario), and every bad geographic
input refused with a ScenarioError naming the key or the GeoJSON feature."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from uav_isac_ros.geo import MAX_DISTANCE_M, Origin
from uav_isac_ros.scenario import Scenario, ScenarioError, load_scenario
from uav_isac_ros.planner import plan

CONFIG = Path(__file__).resolve().parents[2] / "config"
ORIGIN = Origin(47.3977, 8.5456, 488.0)


@pytest.fixture(scope="module")
def paper_geo_dict() -> dict:
    return yaml.safe_load((CONFIG / "paper_geo.yaml").read_text())


@pytest.fixture(scope="module")
def plans():
    """The paper scenario planned twice: from config/paper.yaml (metres) and config/paper_geo.yaml (degrees)."""
    metric, geo = load_scenario(CONFIG / "paper.yaml"), load_scenario(CONFIG / "paper_geo.yaml")
    return plan(metric), plan(geo)


# -- the origin and its tangent plane -----------------------------------------------------------------
def test_enu_and_geodetic_are_inverse_and_east_north_oriented():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-20_000.0, 20_000.0, (200, 2))
    ll = ORIGIN.to_geodetic(xy)
    np.testing.assert_allclose(ORIGIN.to_enu(ll[:, 0], ll[:, 1]), xy, rtol=0, atol=1e-6)
    east, north = ORIGIN.to_geodetic([[100.0, 0.0], [0.0, 100.0]])
    assert east[1] > ORIGIN.lon_deg and east[0] == pytest.approx(ORIGIN.lat_deg, abs=1e-6)  # x is east
    assert north[0] > ORIGIN.lat_deg and north[1] == pytest.approx(ORIGIN.lon_deg, abs=1e-9)  # y is north
    # 100 m north is 100 m along the meridian (to the curvature): about 0.0009 deg of latitude
    assert (north[0] - ORIGIN.lat_deg) * np.pi / 180.0 * 6_367_000.0 == pytest.approx(100.0, rel=2e-3)


def _circle_points(radius_m: float) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * np.pi, 36)
    return radius_m * np.column_stack((np.cos(a), np.sin(a)))


def test_a_flat_earth_shortcut_errs_where_the_tangent_plane_does_not():
    ring = _circle_points
    err_1km, err_5km = ORIGIN.flat_earth_error_m(ring(1000.0)).max(), ORIGIN.flat_earth_error_m(ring(5000.0)).max()
    assert 0.01 < err_1km < err_5km  # centimetres at 1 km, metres at 5 km: docs/export.md's figures come from here
    ll = ORIGIN.to_geodetic(ring(5000.0))
    assert np.abs(ORIGIN.to_enu(ll[:, 0], ll[:, 1]) - ring(5000.0)).max() < 1e-6


def test_origin_refuses_a_pole_and_out_of_range_values():
    for bad in ((90.0, 0.0, 0.0), (10.0, 181.0, 0.0), (10.0, 0.0, float("nan"))):
        with pytest.raises(ValueError, match="origin"):
            Origin(*bad)


# -- geographic inputs give the metric scenario and the same plan --------------------------------------
def test_paper_geo_is_the_paper_scenario_in_degrees():
    metric, geo = load_scenario(CONFIG / "paper.yaml"), load_scenario(CONFIG / "paper_geo.yaml")
    assert geo.origin == ORIGIN and metric.origin is None
    np.testing.assert_allclose(geo.users_m, metric.users_m, rtol=0, atol=1e-8)
    gc, mc = geo.region.parts[0], metric.region.parts[0]
    np.testing.assert_allclose(gc.center_m, mc.center_m, atol=1e-8)
    assert gc.radius_m == mc.radius_m
    same = {k: v for k, v in geo.to_dict().items() if not k.startswith("origin_") and k not in ("users", "sensing_regions")}
    assert same == {k: v for k, v in metric.to_dict().items() if k not in ("users", "sensing_regions")}


def test_a_plan_from_geographic_inputs_equals_the_plan_in_metres(plans):
    metric, geo = plans
    assert metric.status == geo.status and metric.feasible and geo.feasible
    np.testing.assert_allclose(geo.xy_m, metric.xy_m, rtol=0, atol=1e-6)
    np.testing.assert_allclose(geo.schedule, metric.schedule, rtol=0, atol=1e-6)
    np.testing.assert_allclose(geo.throughput_bits_per_hz, metric.throughput_bits_per_hz, rtol=1e-9)
    np.testing.assert_allclose(geo.per_slot_max_crb_m2, metric.per_slot_max_crb_m2, rtol=1e-6)


def test_plan_json_carries_the_origin_and_its_scenario_reloads(plans):
    metric, geo = plans
    doc = json.loads(json.dumps(geo.to_json_dict()))
    assert doc["origin"] == {"lat_deg": 47.3977, "lon_deg": 8.5456, "alt_m": 488.0}
    assert doc["scenario"]["origin_lat_deg"] == 47.3977 and "users_geo" not in doc["scenario"]
    again = Scenario.from_dict(doc["scenario"])
    assert again == geo.scenario and again.origin == ORIGIN
    np.testing.assert_array_equal(again.users_m, geo.scenario.users_m)
    assert "origin" not in metric.to_json_dict()


def _feature(geometry: dict, **properties) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _paper_geojson(users_latlon, center_latlon) -> dict:
    feats = [_feature({"type": "Point", "coordinates": [lon, lat]}, role="user") for lat, lon in users_latlon]
    center = {"type": "Point", "coordinates": [center_latlon[1], center_latlon[0]]}
    feats.append(_feature(center, role="sensing_region", radius_m=50.0))
    return {"type": "FeatureCollection", "features": feats}


def test_geojson_file_relative_to_the_scenario_gives_the_same_scenario(tmp_path, paper_geo_dict):
    d = copy.deepcopy(paper_geo_dict)
    center = d["sensing_regions"][0]["circle_geo"]["center"]
    (tmp_path / "areas").mkdir()
    (tmp_path / "areas" / "paper.geojson").write_text(json.dumps(_paper_geojson(d.pop("users_geo"), center)))
    d.pop("sensing_regions")
    d["geojson"] = "areas/paper.geojson"
    (tmp_path / "scenario.yaml").write_text(yaml.safe_dump(d))
    from_file = load_scenario(tmp_path / "scenario.yaml")
    assert from_file == load_scenario(CONFIG / "paper_geo.yaml")


def test_polygon_geo_and_geojson_polygons_become_metric_polygons(tmp_path, paper_geo_dict):
    square_m = np.array([[-30.0, -20.0], [30.0, -20.0], [30.0, 20.0], [-30.0, 20.0]])
    ll = ORIGIN.to_geodetic(square_m)
    d = copy.deepcopy(paper_geo_dict)
    d["sensing_regions"] = [{"polygon_geo": ll.tolist()}, {"circle": {"center": [5.0, 5.0], "radius": 10.0}}]
    sc = Scenario.from_dict(d)
    np.testing.assert_allclose(sc.region.parts[0].vertices, square_m, atol=1e-8)
    assert sc.region.parts[1].center_m == (5.0, 5.0)  # metric entries pass unchanged
    ring = [[lon, lat] for lat, lon in ll[::-1]]  # clockwise: RFC 7946 readers accept either orientation
    doc = {"type": "FeatureCollection", "features": [_feature({"type": "Polygon", "coordinates": [ring + [ring[0]]]},
                                                              role="sensing_region")]}
    from uav_isac_ros.geo.inputs import read_geojson

    (tmp_path / "cw.geojson").write_text(json.dumps(doc))
    users, regions = read_geojson(tmp_path / "cw.geojson", ORIGIN)
    assert users == [] and np.allclose(regions[0]["polygon"], square_m[::-1], atol=1e-8)


# -- every bad geographic input is refused, naming it ----------------------------------------------------
def _without(d: dict, *keys) -> dict:
    return {k: v for k, v in d.items() if k not in keys}


FAR_M = 1.2 * MAX_DISTANCE_M
NO_ORIGIN = ("origin_lat_deg", "origin_lon_deg", "origin_alt_m")
R0 = "sensing_regions[0]"


def _with(**changes):
    return lambda d: {**d, **changes}


def _regions(*entries):
    return _with(sensing_regions=list(entries))


CROSSING = ORIGIN.to_geodetic([[0, 0], [20, 20], [20, 0], [0, 20]]).tolist()
BAD_SCENARIOS = [
    ("origin missing one key", lambda d: _without(d, "origin_alt_m"), "origin_alt_m", "all three"),
    ("origin latitude out of range", _with(origin_lat_deg=95.0), "origin_lat_deg", "(-90, 90)"),
    ("origin not a number", _with(origin_lon_deg="8.5E"), "origin_lon_deg", "finite number"),
    ("users_geo without the origin", lambda d: _without(d, *NO_ORIGIN), "users_geo", "needs the origin"),
    ("user latitude out of range", lambda d: {**d, "users_geo": [d["users_geo"][0], [91.0, 8.5]]},
     "users_geo[1]", "latitude 91.0"),
    ("user longitude out of range", _with(users_geo=[[47.0, -181.0]]), "users_geo[0]", "longitude -181.0"),
    ("user far from the origin", _with(users_geo=ORIGIN.to_geodetic([[FAR_M, 0.0]]).tolist()),
     "users_geo[0]", "km from the origin"),
    ("user on the other side of the Earth", _with(users_geo=[[-47.3977, -171.4544]]), "users_geo[0]", "km from the origin"),
    ("user a quarter of the Earth away", _with(users_geo=[[0.0, 8.5456 + 90.0]]), "users_geo[0]", "km from the origin"),
    ("users and users_geo", _with(users=[[0.0, 0.0]]), "users_geo", "given twice"),
    ("user not a pair", _with(users_geo=[[47.0]]), "users_geo[0]", "[lat, lon]"),
    ("polygon_geo crossing itself", _regions({"polygon_geo": CROSSING}), f"{R0}.polygon_geo", "self-intersect"),
    ("polygon_geo vertex out of range", _regions({"polygon_geo": [[47.0, 8.0], [47.0, 8.001], [-95.0, 8.0]]}),
     f"{R0}.polygon_geo[2]", "latitude -95.0"),
    ("circle_geo radius not positive", _regions({"circle_geo": {"center": [47.3977, 8.5456], "radius": -1}}),
     f"{R0}.circle_geo.radius", "> 0"),
    ("circle_geo centre out of range", _regions({"circle_geo": {"center": [47.3977, 200.0], "radius": 5}}),
     f"{R0}.circle_geo.center", "longitude 200.0"),
    ("circle_geo without radius", _regions({"circle_geo": {"center": [47.3977, 8.5456]}}), f"{R0}.circle_geo", "center"),
]


@pytest.mark.parametrize("what, change, key, words", BAD_SCENARIOS, ids=[b[0] for b in BAD_SCENARIOS])
def test_bad_geographic_scenario_inputs_name_the_key(paper_geo_dict, what, change, key, words):
    with pytest.raises(ScenarioError) as err:
        Scenario.from_dict(change(copy.deepcopy(paper_geo_dict)))
    assert err.value.key == key, str(err.value)
    assert words in err.value.problem


def _region(geometry, **props):
    return _feature(geometry, role="sensing_region", **props)


LON0, LAT0 = ORIGIN.lon_deg, ORIGIN.lat_deg
SQUARE = [[LON0, LAT0], [LON0 + 1e-4, LAT0], [LON0 + 1e-4, LAT0 + 1e-4], [LON0, LAT0 + 1e-4], [LON0, LAT0]]
HOLE = [[LON0 + 2e-5, LAT0 + 2e-5], [LON0 + 4e-5, LAT0 + 2e-5], [LON0 + 4e-5, LAT0 + 4e-5], [LON0 + 2e-5, LAT0 + 2e-5]]
GOOD_USER = _feature({"type": "Point", "coordinates": [LON0, LAT0 + 1e-3]}, role="user")

F1 = "geojson.features[1]"
POINT0 = {"type": "Point", "coordinates": [LON0, LAT0]}
BAD_FEATURES = [
    ("polygon with a hole", _region({"type": "Polygon", "coordinates": [SQUARE, HOLE]}), f"{F1}.geometry", "holes"),
    ("MultiPolygon", _region({"type": "MultiPolygon", "coordinates": [[SQUARE]]}), f"{F1}.geometry", "MultiPolygon"),
    ("unknown role", _feature(POINT0, role="obstacle"), f"{F1}.properties.role", "'obstacle'"),
    ("no role", _feature(POINT0), f"{F1}.properties.role", "None"),
    ("circle without radius_m", _region(POINT0), f"{F1}.properties.radius_m", "radius_m"),
    ("circle with radius_m 0", _region(POINT0, radius_m=0), f"{F1}.properties.radius_m", "> 0"),
    ("user as a polygon", _feature({"type": "Polygon", "coordinates": [SQUARE]}, role="user"), f"{F1}.geometry", "Point"),
    ("[lat, lon] instead of [lon, lat]", _region({"type": "Point", "coordinates": [LAT0, 95.0]}, radius_m=5.0),
     f"{F1}.center", "latitude 95.0"),
    ("ring not closed", _region({"type": "Polygon", "coordinates": [SQUARE[:-1]]}), f"{F1}.geometry.coordinates[0]", "RFC 7946"),
    ("region far away", _region({"type": "Point", "coordinates": [LON0 + 1.0, LAT0]}, radius_m=5.0),
     f"{F1}.center", "km from the origin"),
    ("not a feature", POINT0, F1, "Feature"),
]


@pytest.mark.parametrize("what, feature, key, words", BAD_FEATURES, ids=[b[0] for b in BAD_FEATURES])
def test_bad_geojson_features_name_the_feature(tmp_path, paper_geo_dict, what, feature, key, words):
    (tmp_path / "in.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [GOOD_USER, feature]}))
    d = _without(copy.deepcopy(paper_geo_dict), "users_geo", "sensing_regions")
    d["geojson"] = "in.geojson"
    if what.startswith("user") or what in ("unknown role", "no role", "not a feature"):
        d["sensing_regions"] = [{"circle": {"center": [0.0, 0.0], "radius": 50.0}}]
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(d))
    with pytest.raises(ScenarioError) as err:
        load_scenario(tmp_path / "s.yaml")
    assert err.value.key == key, str(err.value)
    assert words in err.value.problem


def test_bad_geojson_files_name_the_key(tmp_path, paper_geo_dict):
    d = _without(copy.deepcopy(paper_geo_dict), "users_geo")
    cases = [("missing.geojson", None, "cannot read"), ("notjson.geojson", "{", "not valid JSON"),
             ("point.geojson", json.dumps({"type": "Point", "coordinates": [0, 0]}), "FeatureCollection")]
    for name, text, words in cases:
        if text is not None:
            (tmp_path / name).write_text(text)
        with pytest.raises(ScenarioError) as err:
            Scenario.from_dict({**d, "geojson": name}, base_dir=tmp_path)
        assert err.value.key == "geojson" and words in err.value.problem
    (tmp_path / "u.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [GOOD_USER]}))
    with pytest.raises(ScenarioError, match="needs the origin") as err:
        Scenario.from_dict(_without({**d, "geojson": "u.geojson"}, "origin_lat_deg", "origin_lon_deg", "origin_alt_m"),
                           base_dir=tmp_path)
    assert err.value.key == "geojson"
    with pytest.raises(ScenarioError, match="given twice") as err:
        Scenario.from_dict({**d, "geojson": "u.geojson", "users": [[1.0, 2.0]]}, base_dir=tmp_path)
    assert err.value.key == "geojson"


def test_huge_or_special_geographic_inputs_are_refused_before_any_conversion(tmp_path):
    from uav_isac_ros.geo import inputs

    d = yaml.safe_load((CONFIG / "paper_geo.yaml").read_text())
    d["users_geo"] = [[47.3977, 8.5456]] * (inputs.MAX_GEO_POINTS + 1)
    with pytest.raises(ScenarioError, match="users_geo.*MAX_GEO_POINTS"):
        Scenario.from_dict(d)
    d = yaml.safe_load((CONFIG / "paper_geo.yaml").read_text())
    d.pop("users_geo", None)
    d.pop("sensing_regions", None)
    d["geojson"] = "/dev/zero"
    with pytest.raises(ScenarioError, match="geojson.*not a regular file"):
        Scenario.from_dict(d, base_dir=tmp_path)
