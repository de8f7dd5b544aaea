"""``--format qgc``: a QGroundControl ``.plan`` (CONTRACT section 5).

``fileType`` "Plan", version 1, with ``mission`` (version 2; firmwareType 12 PX4 or 3 ArduPilot,
vehicleType 2 quadrotor, globalPlanAltitudeMode 1 relative; plannedHomePosition [lat, lon, alt
AMSL]; the items of ``mission.py`` as SimpleItems, ``doJumpId`` = their 1-based sequence number and a
DO_JUMP's param1 its target's doJumpId), ``geoFence`` (version 2, one inclusion polygon inside Omega:
``fence.py``) and ``rallyPoints`` (version 2, none). Keys and versions are those QGroundControl's
loaders check (see test/test_export.py's schema).
"""
from __future__ import annotations

import json

import numpy as np

from uav_isac_ros.export.fence import inscribed_polygon_m
from uav_isac_ros.export.mission import MAV_FRAME_GLOBAL_RELATIVE_ALT, MissionItem, mission_items
from uav_isac_ros.export.source import ExportPlan
from uav_isac_ros.export.timing import leg_speeds_mps

FIRMWARE_TYPES = {"px4": 12, "ardupilot": 3}  # MAV_AUTOPILOT_PX4, MAV_AUTOPILOT_ARDUPILOTMEGA
VEHICLE_TYPE_QUADROTOR = 2
ALTITUDE_MODE_RELATIVE = 1


def simple_item(item: MissionItem, do_jump_id: int) -> dict:
    out = {"type": "SimpleItem", "autoContinue": item.autocontinue, "command": item.command, "frame": item.frame,
           "doJumpId": do_jump_id, "params": [float(p) for p in item.params]}
    if item.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT:  # what QGroundControl adds to an item with a position
        out.update({"Altitude": float(item.params[6]), "AltitudeMode": ALTITUDE_MODE_RELATIVE, "AMSLAltAboveTerrain": None})
    return out


def fence_latlon_deg(plan: ExportPlan) -> np.ndarray:
    """The inclusion fence's vertices (lat, lon), counter-clockwise, inside Omega."""
    return plan.origin.to_geodetic(inscribed_polygon_m(plan.omega))


def plan_dict(plan: ExportPlan, laps: int, acceptance_radius_m: float, firmware: str, leg_speed_mps=None) -> dict:
    """The ``.plan`` document (``leg_speed_mps``: see ``mission_items``)."""
    speed = leg_speeds_mps(plan.xy_m, plan.slot_s) if leg_speed_mps is None else np.asarray(leg_speed_mps, float)
    cruise = float(speed.max()) if speed.max() > 0 else 1.0
    o = plan.origin
    items = [simple_item(it, i) for i, it in enumerate(mission_items(plan, laps, acceptance_radius_m, leg_speed_mps), start=1)]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_TYPES[firmware],
            "vehicleType": VEHICLE_TYPE_QUADROTOR,
            "globalPlanAltitudeMode": ALTITUDE_MODE_RELATIVE,
            "cruiseSpeed": cruise,
            "hoverSpeed": cruise,
            "plannedHomePosition": [o.lat_deg, o.lon_deg, o.alt_m],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [],
                     "polygons": [{"version": 1, "inclusion": True, "polygon": fence_latlon_deg(plan).tolist()}]},
        "rallyPoints": {"version": 2, "points": []},
    }


def plan_text(plan: ExportPlan, laps: int, acceptance_radius_m: float, firmware: str, leg_speed_mps=None) -> str:
    return json.dumps(plan_dict(plan, laps, acceptance_radius_m, firmware, leg_speed_mps), indent=2) + "\n"
