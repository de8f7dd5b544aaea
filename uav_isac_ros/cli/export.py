"""``uav-isac-export``: a PLAN.json as a QGroundControl plan, a MAVLink mission or GeoJSON (CONTRACT section 5).

    uav-isac-export PLAN.json --format {qgc,wpl,geojson} --output FILE [--laps K] [--firmware px4|ardupilot]
                    [--acceleration-mps2 A] [--acceptance-radius-m R] [--origin LAT LON ALT]

The origin comes from PLAN.json unless ``--origin`` is given. It prints the mission's predicted lap
time at the acceleration and acceptance radius against the period, and how far the slots drift over
a lap (``timing.py``). A plan with ``max_acceleration_mps2`` (the commanded spline) is timed at its
limits: at most its A, every leg's DO_CHANGE_SPEED the cruise that flies it in one slot, at most the
spline's proven speed bound on that segment. Exit codes: 0 written; 2 bad input (the message names it); 4 internal error.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Optional, Sequence

from uav_isac_ros.export.geojson_file import geojson_text
from uav_isac_ros.export.qgc import FIRMWARE_TYPES, plan_text
from uav_isac_ros.export.source import ExportError, load_plan
from uav_isac_ros.export.timing import leg_speeds_mps, predict_lap
from uav_isac_ros.export.wpl import wpl_text

FORMATS = ("qgc", "wpl", "geojson")
DEFAULT_ACCELERATION_MPS2 = 2.5  # ArduPilot Copter's default WPNAV_ACCEL
DEFAULT_ACCEPTANCE_RADIUS_M = 2.0  # ArduPilot Copter's default WPNAV_RADIUS
SPEED_CAPS_MPS = {"px4": (12.0, "PX4's default MPC_XY_VEL_MAX"), "ardupilot": (20.0, "ArduPilot's largest WPNAV_SPEED")}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uav-isac-export", description="Export a plan (uav-isac-plan --output) for ground stations "
                                "and autopilots: QGroundControl .plan, QGC WPL 110 mission, GeoJSON.")
    p.add_argument("plan", metavar="PLAN.json", help="a plan written by uav-isac-plan --output")
    p.add_argument("--format", required=True, choices=FORMATS, help="qgc (.plan), wpl (QGC WPL 110) or geojson")
    p.add_argument("--output", "-o", required=True, metavar="FILE", help="the file to write")
    p.add_argument("--laps", type=int, default=1, help="laps of the mission (DO_JUMP repeats laps - 1 times; default 1)")
    p.add_argument("--firmware", choices=tuple(FIRMWARE_TYPES), default="px4", help="the .plan's firmwareType (default px4)")
    p.add_argument("--acceleration-mps2", type=float, default=None,
                   help="the autopilot's horizontal acceleration for the lap prediction (default: the plan's "
                   f"max_acceleration_mps2, else {DEFAULT_ACCELERATION_MPS2:g}; never above the plan's limit)")
    p.add_argument("--acceptance-radius-m", type=float, default=DEFAULT_ACCEPTANCE_RADIUS_M,
                   help=f"waypoint acceptance radius (NAV_WAYPOINT param2; default {DEFAULT_ACCEPTANCE_RADIUS_M:g})")
    p.add_argument("--origin", type=float, nargs=3, metavar=("LAT", "LON", "ALT"),
                   help="origin of the plan's frame (degrees, degrees, metres AMSL); default: PLAN.json's origin")
    return p


def _positive(value: float, option: str) -> float:
    if not (math.isfinite(value) and value > 0):
        raise ExportError(option, f"must be a finite number > 0, got {value!r}")
    return value


def export(args: argparse.Namespace) -> str:
    """Write the file; return what to print."""
    given = None if args.acceleration_mps2 is None else _positive(args.acceleration_mps2, "--acceleration-mps2")
    radius = _positive(args.acceptance_radius_m, "--acceptance-radius-m")
    plan = load_plan(args.plan, args.origin)
    notes = []
    limit = plan.max_acceleration_mps2
    accel = given if given is not None else (limit if limit is not None else DEFAULT_ACCELERATION_MPS2)
    if limit is not None and accel > limit:
        notes.append(f"note: --acceleration-mps2 {accel:g} is above the plan's max_acceleration_mps2 {limit:g}: the lap is "
                     f"predicted at {limit:g} m/s^2 (the commanded path never needs more)")
        accel = limit
    timing = predict_lap(plan.xy_m, plan.slot_s, accel, radius, plan.segment_speed_bound_mps)
    # a spline plan's legs cruise at the timed speeds (at most the proven speed bound); the linear path's at L_n / slot
    speeds = timing.cruise_speed_mps if plan.spline else None
    if args.format == "wpl":
        text = wpl_text(plan, args.laps, radius, speeds)
    elif args.format == "qgc":
        text = plan_text(plan, args.laps, radius, args.firmware, speeds)
    else:
        text = geojson_text(plan)
    try:
        Path(args.output).write_text(text)
    except OSError as exc:
        raise ExportError("--output", f"cannot write {args.output}: {exc.strerror}") from None
    lines = [f"wrote {args.output} ({args.format}, {plan.num_slots} poses, origin {plan.origin.lat_deg:.8f} "
             f"{plan.origin.lon_deg:.8f} {plan.origin.alt_m:g} m)"]
    vmax = float((leg_speeds_mps(plan.xy_m, plan.slot_s) if speeds is None else speeds).max())
    cap, what = SPEED_CAPS_MPS[args.firmware]
    if vmax > cap:
        lines.append(f"warning: leg speeds up to {vmax:.2f} m/s exceed {what} ({cap:g} m/s): the autopilot flies them slower")
    lines += notes
    lines.append(timing.summary())
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        print(export(args))
    except ExportError as exc:
        print(f"uav-isac-export: bad input: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # never a traceback exit 1
        print(f"uav-isac-export: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 4
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
