"""The planner's scenario from what arrived on its topics and parameters (pure: no node, no messages).

``users`` (geometry_msgs/PoseArray) and ``sensing_regions`` (PolygonInstanceStamped, one region per
id) are converted by ``conversions.users_from_ros`` / ``polygon_from_ros`` as they arrive; this joins
them with the scalar parameters into one ``Scenario``, or says why there is none.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional

import numpy as np

from msg_adapters.parameters import scenario_values
from uav_isac_ros.geo.origin import ORIGIN_KEYS
from uav_isac_ros.model.regions import Polygon
from uav_isac_ros.scenario import Scenario, ScenarioError


def scenario_from_inputs(parameters: Mapping[str, Any], users_m: Optional[np.ndarray], regions: Mapping[int, Polygon],
                         users_topic: str = "users", regions_topic: str = "sensing_regions"
                         ) -> tuple[Optional[Scenario], str]:
    """The scenario of the inputs (regions in the order of their ids), or (None, the reason there is none).

    ``users_m``: None when no users message arrived, (0, 2) when the last one was empty.
    ``parameters`` may hold the origin keys (``geo.origin.ORIGIN_KEYS``): NaN means unset; all three or none.
    """
    if users_m is None or users_m.shape[0] == 0:
        return None, (f"no users: publish at least one ground user on {users_topic} (geometry_msgs/PoseArray)"
                      + ("" if users_m is None else "; the last users message was empty"))
    if not regions:
        return None, f"no region: publish at least one polygon on {regions_topic} (geometry_msgs/PolygonInstanceStamped)"
    values = scenario_values({k: v for k, v in parameters.items() if k not in ORIGIN_KEYS})
    origin = {k: parameters[k] for k in ORIGIN_KEYS if k in parameters and not _unset(parameters[k])}
    if origin and len(origin) != len(ORIGIN_KEYS):
        missing = [k for k in ORIGIN_KEYS if k not in origin]
        return None, (f"bad scenario: scenario key '{missing[0]}': the origin needs all three of "
                      f"{', '.join(ORIGIN_KEYS)} (NaN: no origin), got only {', '.join(origin)}")
    values.update(origin)
    values["users"] = np.asarray(users_m, float).tolist()
    values["sensing_regions"] = [{"polygon": [list(v) for v in regions[k].vertices_m]} for k in sorted(regions)]
    try:
        return Scenario.from_dict(values), ""
    except ScenarioError as exc:
        return None, f"bad scenario: {exc}"


def _unset(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)
