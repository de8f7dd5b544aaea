"""``--format wpl``: the mission as a "QGC WPL 110" text file (CONTRACT section 5).

One row per item, 12 tab-separated fields: seq, current (1 for home), frame, command, param1..4,
latitude, longitude, altitude, autocontinue. Row 0 is home (frame 0, AMSL); DO_JUMP's param1 is its
target's sequence number. Numbers keep 10 decimals (a degree's 1e-10 is 1e-5 m).
"""
from __future__ import annotations

from uav_isac_ros.export.mission import MissionItem, home_item, mission_items
from uav_isac_ros.export.source import ExportPlan

HEADER = "QGC WPL 110"


def wpl_row(seq: int, item: MissionItem, current: bool = False) -> str:
    fields = [str(seq), "1" if current else "0", str(item.frame), str(item.command)]
    fields += [f"{p:.10f}" for p in item.params]
    fields.append("1" if item.autocontinue else "0")
    return "\t".join(fields)


def wpl_text(plan: ExportPlan, laps: int, acceptance_radius_m: float, leg_speed_mps=None) -> str:
    """The whole file (``leg_speed_mps``: see ``mission_items``)."""
    rows = [HEADER, wpl_row(0, home_item(plan), current=True)]
    rows += [wpl_row(i, item) for i, item in enumerate(mission_items(plan, laps, acceptance_radius_m, leg_speed_mps), start=1)]
    return "\n".join(rows) + "\n"
