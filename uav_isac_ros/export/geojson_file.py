"""``--format geojson``: the plan on a map, an RFC 7946 FeatureCollection (CONTRACT section 5).

Features (``properties.kind``): the closed ``trajectory`` LineString, one ``pose`` Point per slot
(``slot``, ``t_s``), the ``user`` Points, the ``sensing_region`` Polygons (circles as circumscribed
polygons: they contain the disc) and Omega, the ``deployment_region`` (the inscribed polygon through
its boundary: inside it). Positions are [lon, lat] (with the altitude AMSL for the trajectory and the
poses), at full double precision; exterior rings counter-clockwise, closed.
"""
from __future__ import annotations

import json

import numpy as np

from uav_isac_ros.model.regions import Circle
from uav_isac_ros.export.source import ExportPlan

CIRCLE_VERTICES = 64
OMEGA_VERTICES = 180


def _ccw(xy_m: np.ndarray) -> np.ndarray:
    x, y = xy_m[:, 0], xy_m[:, 1]
    area2 = float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return xy_m if area2 > 0 else xy_m[::-1]


def _ring(plan: ExportPlan, xy_m: np.ndarray) -> list[list[float]]:
    ll = plan.origin.to_geodetic(_ccw(np.asarray(xy_m, float)))
    ring = [[float(lon), float(lat)] for lat, lon in ll]
    return ring + [ring[0]]


def _feature(geometry: dict, **properties) -> dict:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def feature_collection(plan: ExportPlan) -> dict:
    """The GeoJSON document."""
    alt = plan.origin.alt_m + plan.altitude_m
    poses = [[float(lon), float(lat), alt] for lat, lon in plan.latlon_deg]
    feats = [_feature({"type": "LineString", "coordinates": poses + [poses[0]]}, kind="trajectory",
                      period_s=plan.period_s, slot_s=plan.slot_s, altitude_m=plan.altitude_m)]
    feats += [_feature({"type": "Point", "coordinates": p}, kind="pose", slot=n, t_s=n * plan.slot_s)
              for n, p in enumerate(poses)]
    users = plan.origin.to_geodetic(plan.scenario.users_m)
    feats += [_feature({"type": "Point", "coordinates": [float(lon), float(lat)]}, kind="user", role="user", index=k)
              for k, (lat, lon) in enumerate(users)]
    for i, part in enumerate(plan.scenario.region.parts):
        verts = part.circumscribed_polygon(CIRCLE_VERTICES).vertices if isinstance(part, Circle) else part.vertices
        props = {"kind": "sensing_region", "role": "sensing_region", "index": i}
        if isinstance(part, Circle):
            props["circle_radius_m"] = part.radius_m
        feats.append(_feature({"type": "Polygon", "coordinates": [_ring(plan, verts)]}, **props))
    feats.append(_feature({"type": "Polygon", "coordinates": [_ring(plan, plan.omega.boundary_polygon(OMEGA_VERTICES))]},
                          kind="deployment_region"))
    return {"type": "FeatureCollection", "features": feats}


def geojson_text(plan: ExportPlan) -> str:
    return json.dumps(feature_collection(plan), indent=1) + "\n"
