"""Geographic scenario inputs, converted to metres at load time (CONTRACT section 5).

``metric_inputs(data, base_dir)`` takes a raw scenario mapping and returns the same mapping with
the origin keys taken out (returned as an ``Origin``) and every geographic input replaced by its
metric form in the ENU plane at the origin, so that the Scenario the planner sees is metric:

- ``users_geo: [[lat, lon], ...]`` -> ``users``
- a ``sensing_regions`` entry ``{polygon_geo: [[lat, lon], ...]}`` -> ``{polygon: ...}`` and
  ``{circle_geo: {center: [lat, lon], radius: r_m}}`` -> ``{circle: ...}``
- ``geojson: FILE`` (RFC 7946 FeatureCollection, positions [lon, lat]; relative to ``base_dir``, the
  scenario file's folder): features with ``properties.role`` ``user`` (Point) give ``users``,
  ``sensing_region`` (Polygon, or Point with ``properties.radius_m``) give ``sensing_regions``.

Each of ``users`` and ``sensing_regions`` comes from one source. Every error is a ``ScenarioError``
naming the key (``users_geo[2]``, ``sensing_regions[0].polygon_geo[3]``) or the GeoJSON feature
(``geojson.features[4]``): a missing origin, a latitude or longitude out of range, a point more than
``MAX_DISTANCE_M`` from the origin, a polygon with holes, a MultiPolygon, an unknown role, ...
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from uav_isac_ros.model.regions import Polygon
from uav_isac_ros.scenario_errors import ScenarioError
from uav_isac_ros.geo.origin import MAX_DISTANCE_M, ORIGIN_KEYS, Origin

GEO_KEYS = ("users_geo", "geojson")
GEO_REGION_KINDS = ("polygon_geo", "circle_geo")
ROLES = ("user", "sensing_region")


def parse_origin(data: Mapping[str, Any]) -> Optional[Origin]:
    """The origin of the scenario keys (all three or none), or ``None``."""
    given = [k for k in ORIGIN_KEYS if data.get(k) is not None]
    if not given:
        return None
    missing = [k for k in ORIGIN_KEYS if k not in given]
    if missing:
        raise ScenarioError(missing[0], f"give all three of {', '.join(ORIGIN_KEYS)} or none (got only {', '.join(given)})")
    for key in ORIGIN_KEYS:
        v = data[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise ScenarioError(key, f"must be a finite number, got {v!r}")
    lat, lon, alt = (float(data[k]) for k in ORIGIN_KEYS)
    if not -90.0 < lat < 90.0:
        raise ScenarioError("origin_lat_deg", f"must be in (-90, 90) degrees (no tangent plane at a pole), got {lat!r}")
    if not -180.0 <= lon <= 180.0:
        raise ScenarioError("origin_lon_deg", f"must be in [-180, 180] degrees, got {lon!r}")
    return Origin(lat, lon, alt)


def _latlon(key: str, value: Any, lon_first: bool = False) -> tuple[float, float]:
    """(lat, lon) of ``[lat, lon]`` (``[lon, lat]`` or ``[lon, lat, alt]`` for GeoJSON), range-checked."""
    form = "[lon, lat]" if lon_first else "[lat, lon]"
    sizes = (2, 3) if lon_first else (2,)
    if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)) or len(value) not in sizes:
        raise ScenarioError(key, f"must be a position {form} in degrees, got {value!r}")
    for c in value:
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(float(c)):
            raise ScenarioError(key, f"must be finite numbers {form}, got {value!r}")
    lon, lat = (float(value[0]), float(value[1])) if lon_first else (float(value[1]), float(value[0]))
    if not -90.0 <= lat <= 90.0:
        hint = " (GeoJSON positions are [lon, lat])" if lon_first else ""
        raise ScenarioError(key, f"latitude {lat!r} is out of range [-90, 90]{hint}")
    if not -180.0 <= lon <= 180.0:
        raise ScenarioError(key, f"longitude {lon!r} is out of range [-180, 180]")
    return lat, lon


def _to_metres(origin: Origin, keys: list[str], latlon: list[tuple[float, float]]) -> list[list[float]]:
    """Plan positions of the points, refusing one farther than ``MAX_DISTANCE_M`` from the origin."""
    if not latlon:
        return []
    ll = np.asarray(latlon, float)
    xy = origin.to_enu(ll[:, 0], ll[:, 1])
    # the tangent plane serves near the origin only; the other side of the Earth maps back near it
    dist = np.fmax(np.hypot(xy[:, 0], xy[:, 1]), _great_circle_m(origin, ll))  # fmax: a point 90 deg away has no plane image
    far = np.flatnonzero(~(dist <= MAX_DISTANCE_M))
    if far.size:
        i = int(far[0])
        raise ScenarioError(keys[i], f"is {dist[i] / 1000.0:.1f} km from the origin; the tangent plane at the origin serves "
                            f"within {MAX_DISTANCE_M / 1000.0:g} km (move the origin or split the scenario)")
    return [[float(x), float(y)] for x, y in xy]


def _great_circle_m(origin: Origin, ll: np.ndarray) -> np.ndarray:
    """Great-circle distance [m] (mean Earth radius) from the origin: catches points beyond the horizon."""
    p0, l0 = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    p, lam = np.radians(ll[:, 0]), np.radians(ll[:, 1])
    c = math.sin(p0) * np.sin(p) + math.cos(p0) * np.cos(p) * np.cos(lam - l0)
    return 6_371_008.8 * np.arccos(np.clip(c, -1.0, 1.0))


def _need_origin(origin: Optional[Origin], key: str) -> Origin:
    if origin is None:
        raise ScenarioError(key, "a geographic input needs the origin: give origin_lat_deg, origin_lon_deg and origin_alt_m")
    return origin


MAX_GEO_POINTS = 20_000  # as many as the metric inputs allow (scenario.MAX_TOTAL_VERTICES): checked before converting
MAX_GEOJSON_BYTES = 64 * 2**20  # a GeoJSON file larger than this is not read (a plan's inputs are far smaller)


def _points(origin: Origin, key: str, value: Any, lon_first: bool = False) -> list[list[float]]:
    if not isinstance(value, (list, tuple)):
        raise ScenarioError(key, f"must be a list of positions, got {value!r}")
    if len(value) > MAX_GEO_POINTS:
        raise ScenarioError(key, f"has {len(value)} positions, more than this machine can plan (at most {MAX_GEO_POINTS}, "
                                 f"limit MAX_GEO_POINTS)")
    keys = [f"{key}[{i}]" for i in range(len(value))]
    return _to_metres(origin, keys, [_latlon(k, v, lon_first) for k, v in zip(keys, value)])


def _polygon(origin: Origin, key: str, vertices: Any, lon_first: bool = False) -> dict:
    verts = _points(origin, key, vertices, lon_first)
    try:
        Polygon(tuple(map(tuple, verts)))
    except ValueError as exc:
        raise ScenarioError(key, str(exc)) from None
    return {"polygon": verts}


def _circle(origin: Origin, key: str, center: Any, radius: Any, lon_first: bool = False, radius_key: str = "radius") -> dict:
    (c,) = _to_metres(origin, [f"{key}.center"], [_latlon(f"{key}.center", center, lon_first)])
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not math.isfinite(float(radius)) or float(radius) <= 0:
        raise ScenarioError(f"{key}.{radius_key}", f"must be a finite number of metres > 0, got {radius!r}")
    return {"circle": {"center": c, "radius": float(radius)}}


def _region_entry(origin: Optional[Origin], key: str, entry: Any) -> Any:
    """A ``sensing_regions`` entry with ``polygon_geo`` / ``circle_geo`` converted; others unchanged."""
    if not isinstance(entry, Mapping) or len(entry) != 1 or next(iter(entry)) not in GEO_REGION_KINDS:
        return entry
    kind, body = next(iter(entry.items()))
    key = f"{key}.{kind}"
    origin = _need_origin(origin, key)
    if kind == "polygon_geo":
        return _polygon(origin, key, body)
    if not isinstance(body, Mapping) or set(body) != {"center", "radius"}:
        raise ScenarioError(key, f"needs exactly the keys center ([lat, lon]) and radius (metres), got {body!r}")
    return _circle(origin, key, body["center"], body["radius"])


def read_geojson(path: Path, origin: Origin) -> tuple[list[list[float]], list[dict]]:
    """(users, sensing_regions) in metres from an RFC 7946 FeatureCollection file."""
    if path.exists() and not path.is_file():
        raise ScenarioError("geojson", f"{path} is not a regular file")
    if path.is_file() and path.stat().st_size > MAX_GEOJSON_BYTES:
        raise ScenarioError("geojson", f"{path} is larger than {MAX_GEOJSON_BYTES // 2**20} MB (limit MAX_GEOJSON_BYTES)")
    try:
        doc = json.loads(path.read_text())
    except OSError as exc:
        raise ScenarioError("geojson", f"cannot read {path}: {exc.strerror}") from None
    except ValueError as exc:
        raise ScenarioError("geojson", f"{path} is not valid JSON: {exc}") from None
    if not isinstance(doc, Mapping) or doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise ScenarioError("geojson", f"{path} must be a GeoJSON FeatureCollection with a list of features")
    users: list[list[float]] = []
    regions: list[dict] = []
    for i, feature in enumerate(doc["features"]):
        key = f"geojson.features[{i}]"
        if not isinstance(feature, Mapping) or feature.get("type") != "Feature":
            raise ScenarioError(key, "must be a GeoJSON Feature")
        props = feature.get("properties") or {}
        geom = feature.get("geometry")
        role = props.get("role") if isinstance(props, Mapping) else None
        if role not in ROLES:
            raise ScenarioError(f"{key}.properties.role", f"must be one of {', '.join(ROLES)}, got {role!r}")
        if not isinstance(geom, Mapping) or not isinstance(geom.get("type"), str):
            raise ScenarioError(f"{key}.geometry", f"must be a GeoJSON geometry, got {geom!r}")
        gtype, coords = geom["type"], geom.get("coordinates")
        gkey = f"{key}.geometry.coordinates"
        if role == "user":
            if gtype != "Point":
                raise ScenarioError(f"{key}.geometry", f"a user must be a Point, got {gtype}")
            users += _points(origin, gkey, [coords], lon_first=True)
        elif gtype == "Polygon":
            if not isinstance(coords, list) or not coords:
                raise ScenarioError(gkey, "a Polygon needs one linear ring")
            if len(coords) > 1:
                raise ScenarioError(f"{key}.geometry", f"a polygon with holes ({len(coords) - 1}) is not supported: give the "
                                    "region as polygons without holes")
            ring = coords[0]
            if not isinstance(ring, list) or len(ring) < 4 or ring[0] != ring[-1]:
                raise ScenarioError(f"{gkey}[0]", "a linear ring needs >= 4 positions, the last equal to the first "
                                    "(RFC 7946 3.1.6)")
            regions.append(_polygon(origin, f"{gkey}[0]", ring[:-1], lon_first=True))
        elif gtype == "Point":
            if not isinstance(props, Mapping) or "radius_m" not in props:
                raise ScenarioError(f"{key}.properties.radius_m", "a sensing region given as a Point needs radius_m (a circle)")
            regions.append(_circle(origin, key, coords, props["radius_m"], lon_first=True, radius_key="properties.radius_m"))
        else:
            hint = ": split it into Polygon features" if gtype == "MultiPolygon" else ""
            raise ScenarioError(f"{key}.geometry", f"a sensing region must be a Polygon or a Point with radius_m, "
                                f"got {gtype}{hint}")
    return users, regions


def metric_inputs(data: Mapping[str, Any], base_dir: Optional[Path] = None) -> tuple[dict, Optional[Origin]]:
    """(the scenario mapping with metric ``users`` and ``sensing_regions``, the origin or ``None``)."""
    out = {k: v for k, v in data.items() if k not in ORIGIN_KEYS and k not in GEO_KEYS}
    origin = parse_origin(data)
    sources = {"users": [k for k in ("users", "users_geo") if k in data],
               "sensing_regions": [k for k in ("sensing_regions",) if k in data]}
    if "users_geo" in data:
        out["users"] = _points(_need_origin(origin, "users_geo"), "users_geo", data["users_geo"])
        if not out["users"]:
            raise ScenarioError("users_geo", "needs at least one ground user [lat, lon]")
    if "geojson" in data:
        name = data["geojson"]
        if not isinstance(name, str) or not name.strip():
            raise ScenarioError("geojson", f"must be the path of a GeoJSON file, got {name!r}")
        path = Path(name)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        users, regions = read_geojson(path, _need_origin(origin, "geojson"))
        if users:
            sources["users"].append("geojson")
            out["users"] = users
        if regions:
            sources["sensing_regions"].append("geojson")
            out["sensing_regions"] = regions
    for target, given in sources.items():
        if len(given) > 1:
            raise ScenarioError(given[1], f"{target} given twice (by {' and '.join(given)}): give one of them")
    if isinstance(out.get("sensing_regions"), (list, tuple)):
        out["sensing_regions"] = [_region_entry(origin, f"sensing_regions[{i}]", e) for i, e in enumerate(out["sensing_regions"])]
    return out, origin
