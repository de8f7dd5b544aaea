"""The scenario schema: loading, validation and the effective-scenario dict.

One scenario holds the model parameters (Section V of the seed), the ground users
and the sensing regions, with the keys of ``shared/CONTRACT.md`` section 1. Every
error is a ``ScenarioError`` (a ``ValueError``) whose ``key`` names the offending
key, raised before any solving.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
import yaml

from uav_isac_ros.geo.inputs import metric_inputs
from uav_isac_ros.geo.origin import ORIGIN_KEYS, Origin
from uav_isac_ros.methods import METHOD_NAMES
from uav_isac_ros.model.regions import Circle, Polygon, Region
from uav_isac_ros.model.system import MODEL_VALUE_NAMES, Model
from uav_isac_ros.model.units import max_detection_distance_m, radar_constant_m4
from uav_isac_ros.scenario_errors import ScenarioError  # re-exported: callers import it from here

METHODS = METHOD_NAMES  # the registered planning methods (methods/__init__.py)


# name -> (kind, lower bound or None, lower bound inclusive, description with unit)
SCALAR_KEYS: dict[str, tuple[str, Optional[float], bool, str]] = {
    "altitude_m": ("float", 0.0, False, "UAV altitude H [m]"),
    "period_s": ("float", 0.0, False, "trajectory period T [s]"),
    "num_slots": ("int", 3, True, "number of slots N per period"),
    "max_speed_mps": ("float", 0.0, False, "maximum UAV speed V [m/s]"),
    "localization_slots": ("int", 3, True, "echo slots L per localization (>= 3)"),
    "transmit_power_dbm": ("float", None, True, "transmit power P [dBm]"),
    "channel_gain_db": ("float", None, True, "reference channel gain beta at 1 m [dB]"),
    "comm_noise_dbm": ("float", None, True, "communication noise power sigma^2 [dBm]"),
    "sensing_noise_dbm": ("float", None, True, "sensing noise power sigma_0^2 [dBm]"),
    "rcs_gain_db": ("float", None, True, "radar cross section times receive gain sigma_r*G_r [dB]"),
    "range_noise_scale": ("float", 0.0, False, "range-noise scale alpha_t (variance = alpha_t / SNR)"),
    "crb_max_m2": ("float", 0.0, False, "localization CRB limit xi_l [m^2]"),
    "detection_radius_m": ("float", 0.0, False, "horizontal detection radius d0_bar [m]"),
    "detection_snr_db": ("float", None, True, "echo-SNR detection threshold xi_d [dB]"),
    "frame_id": ("str", None, True, "frame of every coordinate"),
    "random_seed": ("int", 0, True, "seed of every random draw"),
    "method": ("str", None, True, "planning method: " + ", ".join(METHODS)),
    "max_iterations": ("int", 1, True, "SCP iteration cap"),
    "tolerance": ("float", 0.0, False, "relative objective improvement that stops SCP"),
    "time_limit_s": ("float", 0.0, False, "wall-clock limit of one plan [s]"),
    "tracking_tolerance_m": ("float", 0.0, True, "tracking tolerance eps: the vehicle is anywhere within eps of pose n "
                                                 "in slot n, and the plan is proven for all such positions [m]"),
    "max_acceleration_mps2": ("float", 0.0, False, "maximum UAV acceleration A: with it the commanded trajectory is the "
                                                   "periodic cubic spline through the poses, its speed and acceleration "
                                                   "bounded by max_speed_mps and A at every time [m/s^2]"),
    "workers": ("int", 1, True, "processes a plan may use (default: the machine's cores); the plan does not depend on "
                                "it beyond its time"),
}
# name -> (min, max), both inclusive: physically sane values, far beyond any UAV use, so that every value the model
# computes from them is a finite double (10^(dB/10) of +-200 dB is 1e+-20; the radar constant stays within 1e+-80).
# A key outside its range is bad input (``ScenarioError`` naming the key and the range), not an overflow in the planner.
PHYSICAL_RANGES: dict[str, tuple[float, float]] = {
    "altitude_m": (0.1, 1e4),
    "period_s": (1e-3, 1e7),
    "max_speed_mps": (1e-9, 1e4),
    "transmit_power_dbm": (-200.0, 200.0),
    "channel_gain_db": (-200.0, 200.0),
    "comm_noise_dbm": (-200.0, 200.0),
    "sensing_noise_dbm": (-200.0, 200.0),
    "rcs_gain_db": (-200.0, 200.0),
    "detection_snr_db": (-200.0, 200.0),
    "range_noise_scale": (1e-12, 1e12),
    "crb_max_m2": (1e-12, 1e12),
    "detection_radius_m": (1e-3, 1e6),
    "random_seed": (0, 2**63 - 1),  # a ROS integer parameter is an int64
    "max_iterations": (1, 1_000_000),
    "tolerance": (1e-15, 1.0),
    "time_limit_s": (1e-9, 1e7),
    "tracking_tolerance_m": (0.0, 1e6),
    "max_acceleration_mps2": (1e-9, 1e4),
    "workers": (1, 1024),
}
MAX_COORDINATE_M = 1e7  # (UTM northings reach 1e7 m) |x|, |y| of every user, vertex and circle centre; a circle radius is at most this too

# Sizes this machine (2 cores, 24 GiB) can plan, refused up front beyond (a plan must stay below about 16 GB).
# Measured 2026-12-18 on this machine (shared, load 5-6), one child process per size, peak RSS = ``ru_maxrss``;
# the paper's parameters with 4 s slots, users drawn in its 400 m x 400 m area, a 50 m disc or a regular polygon
# of radius 50 m (issue 16, point 3: the commands are in its report).
# - slots: the certificate of a proven loop (``exact_check``, gap 1e-3, L = 5) takes 571 MB / 9.5 s at 1000 slots
#   and 1098 MB / 34 s at 2000 (linear); ``default`` (time limit 10 s) was at 321 / 566 / 876 MB after 90 s at
#   400 / 1000 / 2000 slots, still planning (it overshoots its time limit at this size: 200 slots with a 60 s limit
#   took 212 s). 2000 slots is 10x the largest plan measured to converge (200 slots, 94 s, 373 MB); 10^7 slots
#   were accepted before and killed by the kernel after 101 s.
# - slots x localization_slots^2: the certificate's Cauchy-Binet terms (L^2 pairs per window and cell): 209 / 857 /
#   4139 MB (1.7 / 8.3 / 61 s) at 100 slots and L = 10 / 20 / 40, 1259 MB at 200 slots and L = 20, i.e. about
#   0.016 to 0.026 MB per slot x L^2; 1000 slots with L = 50 was killed by the kernel (out of memory) after 222 s.
#   200 000 predicts at most 5.2 GB.
# - slots x polygon vertices: ``default`` with a regular polygon: 312 MB at 25 slots x 1000 vertices, 2310 MB
#   (certificate 45 s) at 25 x 10 000, 3709 MB (certificate 115 s) at 100 x 2500, about 0.009 to 0.015 MB per
#   slot x vertex; 500 000 predicts at most 7.5 GB.
# - slots x users: ``default`` at 50 slots: 146 MB with 10 users, 198 MB with 640; the shares are N x K numbers.
# - the cone-program methods (scp, paper, taylor-*): CVXPY's compiled (P2) grows as (slots x users)^2, about
#   7.5e-4 MB x (N K)^2: 245 MB at 50 x 8, 873 MB at 100 x 10, 11.6 GB at 200 x 20 (``make bench``, docs/benchmarks.md);
#   4000 (the largest measured that fit) predicts 12 GB, 4600 would pass 16 GB.
MAX_NUM_SLOTS = 2000
MAX_USERS = 1000
MAX_SLOTS_X_USERS = 200_000
MAX_CONE_SLOTS_X_USERS = 4000
CONE_PROGRAM_METHODS = tuple(m for m in METHOD_NAMES if m != "default")  # the SCP family: CVXPY + Clarabel
MAX_SLOTS_X_LOCALIZATION_SLOTS_SQUARED = 200_000
MAX_REGIONS = 100
MAX_POLYGON_VERTICES = 10_000
MAX_TOTAL_VERTICES = 20_000
MAX_SLOTS_X_VERTICES = 500_000
DETECTION_KEYS = ("detection_radius_m", "detection_snr_db")
SOLVER_DEFAULTS: dict[str, Any] = {"method": "default", "max_iterations": 100, "tolerance": 1e-4, "time_limit_s": 120.0,
                                   "workers": None}
# solver keys whose default is a property of the machine (CONTRACT section 6: ``workers``, the machine's cores): None
# in a ``Scenario`` and left out of its dict when not given, resolved when the plan runs (``machine_workers``); a ROS
# integer parameter has no unset value, so the planner's parameter says "not given" with 0
MACHINE_DEFAULT_KEYS = ("workers",)
OPTIONAL_DEFAULTS: dict[str, Any] = {"tracking_tolerance_m": 0.0}  # model keys a scenario may leave out (CONTRACT section 5)
# optional keys without a default: absent means the seed's model (CONTRACT section 6: without max_acceleration_mps2 the
# commanded position is linear between poses and a plan is what it was)
UNSET_KEYS = ("max_acceleration_mps2",)
# the seed's own methods plan the linear model only: they refuse a key that asks for the spline
SPLINE_METHODS = ("default", "scp")
REQUIRED_KEYS = tuple(k for k in SCALAR_KEYS if k not in DETECTION_KEYS and k not in SOLVER_DEFAULTS
                      and k not in OPTIONAL_DEFAULTS and k not in UNSET_KEYS)
LIST_KEYS = ("users", "sensing_regions")
YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # safe_load's rules, in C when libyaml is there (6x faster)
GEO_INPUT_KEYS = ("users_geo", "geojson")  # converted to metres at load time (geo/inputs.py, CONTRACT section 5)


def check_scalar(key: str, value: Any) -> Any:
    """Validate one scalar key; return the value in its canonical type."""
    kind, lower, inclusive, _ = SCALAR_KEYS[key]
    if kind == "str":
        if not isinstance(value, str) or not value.strip():
            raise ScenarioError(key, f"must be a non-empty string, got {value!r}")
        if key == "method" and value not in METHODS:
            raise ScenarioError(key, f"must be one of {', '.join(METHODS)}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(key, f"must be a{'n integer' if kind == 'int' else ' number'}, got {value!r}")
    if kind == "int":
        if isinstance(value, float) and not value.is_integer():
            raise ScenarioError(key, f"must be an integer, got {value!r}")
        value = int(value)
    else:
        if not _finite(value):  # nan, inf, or an int beyond the doubles (10**400)
            raise ScenarioError(key, f"must be a finite number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ScenarioError(key, f"must be a finite number, got {value!r}")
    if lower is not None and (value < lower or (value == lower and not inclusive)):
        raise ScenarioError(key, f"must be {'>=' if inclusive else '>'} {lower:g}, got {value!r}")
    if key in PHYSICAL_RANGES:
        lo, hi = PHYSICAL_RANGES[key]
        if not lo <= value <= hi:
            raise ScenarioError(key, f"must be within [{lo:g}, {hi:g}] (a sane range far beyond any UAV use), got {value!r}")
    if key == "num_slots" and value > MAX_NUM_SLOTS:
        raise ScenarioError(key, f"must be <= {MAX_NUM_SLOTS} (the largest plan this machine can make within its memory "
                                 f"and time, limit MAX_NUM_SLOTS), got {value!r}")
    return value


def _point(key: str, value: Any) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
        raise ScenarioError(key, f"must be a point [x, y] in metres, got {value!r}")
    out = []
    for c in value:
        if isinstance(c, bool) or not isinstance(c, (int, float)) or not _finite(c):
            raise ScenarioError(key, f"must be two finite numbers [x, y], got {value!r}")
        if abs(float(c)) > MAX_COORDINATE_M:
            raise ScenarioError(key, f"coordinates must be within [-{MAX_COORDINATE_M:g}, {MAX_COORDINATE_M:g}] m, got {value!r}")
        out.append(float(c))
    return out[0], out[1]


def _finite(c: int | float) -> bool:
    """A finite number (a huge int is not an overflow, just not finite as a double)."""
    try:
        return math.isfinite(float(c))
    except OverflowError:
        return False


def _too_many(key: str, count: int, limit: int, what: str, name: str) -> None:
    if count > limit:
        raise ScenarioError(key, f"has {count} {what}, more than this machine can plan (at most {limit}, limit {name})")


def parse_users(value: Any, key: str = "users") -> np.ndarray:
    if not isinstance(value, (list, tuple)) or len(value) == 0:
        raise ScenarioError(key, "needs at least one ground user [x, y]")
    _too_many(key, len(value), MAX_USERS, "users", "MAX_USERS")
    return np.array([_point(f"{key}[{i}]", u) for i, u in enumerate(value)], dtype=float)


def parse_region_part(value: Any, key: str):
    if not isinstance(value, Mapping) or len(value) != 1 or next(iter(value)) not in ("circle", "polygon"):
        raise ScenarioError(key, f"must be {{circle: {{center: [x, y], radius: r}}}} or {{polygon: [[x, y], ...]}} "
                            f"(or circle_geo, polygon_geo in degrees), got {value!r}")
    kind, body = next(iter(value.items()))
    if kind == "circle":
        if not isinstance(body, Mapping) or set(body) != {"center", "radius"}:
            raise ScenarioError(f"{key}.circle", f"needs exactly the keys center and radius, got {body!r}")
        center = _point(f"{key}.circle.center", body["center"])
        r = body["radius"]
        if isinstance(r, bool) or not isinstance(r, (int, float)) or not _finite(r) or float(r) <= 0:
            raise ScenarioError(f"{key}.circle.radius", f"must be a finite number > 0, got {r!r}")
        if float(r) > MAX_COORDINATE_M:
            raise ScenarioError(f"{key}.circle.radius", f"must be <= {MAX_COORDINATE_M:g} m, got {r!r}")
        return Circle(center, float(r))
    if not isinstance(body, (list, tuple)):
        raise ScenarioError(f"{key}.polygon", f"must be a list of [x, y] vertices, got {body!r}")
    _too_many(f"{key}.polygon", len(body), MAX_POLYGON_VERTICES, "vertices", "MAX_POLYGON_VERTICES")
    verts = [_point(f"{key}.polygon[{i}]", v) for i, v in enumerate(body)]
    try:
        return Polygon(tuple(verts))
    except ValueError as exc:
        raise ScenarioError(f"{key}.polygon", str(exc)) from None


def parse_regions(value: Any, key: str = "sensing_regions") -> Region:
    if not isinstance(value, (list, tuple)) or len(value) == 0:
        raise ScenarioError(key, "needs at least one circle or polygon")
    _too_many(key, len(value), MAX_REGIONS, "regions", "MAX_REGIONS")
    total = sum(len(v["polygon"]) for v in value if isinstance(v, Mapping) and isinstance(v.get("polygon"), (list, tuple)))
    _too_many(key, total, MAX_TOTAL_VERTICES, "polygon vertices in all", "MAX_TOTAL_VERTICES")
    return Region([parse_region_part(v, f"{key}[{i}]") for i, v in enumerate(value)])


def region_to_list(region: Region) -> list[dict]:
    out: list[dict] = []
    for part in region.parts:
        if isinstance(part, Circle):
            out.append({"circle": {"center": list(part.center_m), "radius": part.radius_m}})
        else:
            out.append({"polygon": [list(v) for v in part.vertices_m]})
    return out


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario. Build it with ``Scenario.from_dict`` or ``load_scenario``.

    Two scenarios are equal when their effective dicts (``to_dict``) are equal.
    """

    altitude_m: float
    period_s: float
    num_slots: int
    max_speed_mps: float
    localization_slots: int
    transmit_power_dbm: float
    channel_gain_db: float
    comm_noise_dbm: float
    sensing_noise_dbm: float
    rcs_gain_db: float
    range_noise_scale: float
    crb_max_m2: float
    frame_id: str
    random_seed: int
    users_m: np.ndarray = field(repr=False)
    region: Region = field(repr=False)
    detection_radius_m: Optional[float] = None
    detection_snr_db: Optional[float] = None
    method: str = SOLVER_DEFAULTS["method"]
    max_iterations: int = SOLVER_DEFAULTS["max_iterations"]
    tolerance: float = SOLVER_DEFAULTS["tolerance"]
    time_limit_s: float = SOLVER_DEFAULTS["time_limit_s"]
    workers: Optional[int] = None  # processes a plan may use; None: the machine's cores (``plan_workers``)
    tracking_tolerance_m: float = OPTIONAL_DEFAULTS["tracking_tolerance_m"]
    max_acceleration_mps2: Optional[float] = None  # A: the spline's limit (CONTRACT section 6); None: linear, the seed's
    origin: Optional[Origin] = None  # with it the frame is the ENU tangent plane at the origin (CONTRACT section 5)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], base_dir: Optional[Path] = None) -> "Scenario":
        """``base_dir``: where a relative ``geojson`` path is read from (``load_scenario``: the file's folder)."""
        if not isinstance(data, Mapping):
            raise ScenarioError("<root>", f"the scenario must be a mapping of keys, got {type(data).__name__}")
        allowed = list(SCALAR_KEYS) + list(LIST_KEYS) + list(ORIGIN_KEYS) + list(GEO_INPUT_KEYS)
        unknown = sorted((k for k in data if k not in allowed), key=str)  # a YAML key may be a number, null, ...
        if unknown:
            raise ScenarioError(str(unknown[0]), "unknown key (allowed: " + ", ".join(allowed) + ")")
        data, origin = metric_inputs(data, base_dir)
        _require(data, REQUIRED_KEYS + LIST_KEYS)
        values = _scalar_values(data)
        users = parse_users(data["users"])
        region = parse_regions(data["sensing_regions"])
        size_error = product_error(values["num_slots"], len(users), region, values["method"])
        if size_error is not None:
            raise size_error
        sc = cls(users_m=users, region=region, origin=origin, **values)
        _check_detection(values)
        return sc

    def with_updates(self, **changes: Any) -> "Scenario":
        """A validated copy with some keys changed (same names as ``from_dict``)."""
        d = self.to_dict()
        if "detection_snr_db" in changes and changes["detection_snr_db"] is not None:
            d.pop("detection_radius_m", None)
        if "detection_radius_m" in changes and changes["detection_radius_m"] is not None:
            d.pop("detection_snr_db", None)
        d.update(changes)
        return Scenario.from_dict(d)

    def to_dict(self) -> dict[str, Any]:
        """The effective scenario: every key, plain YAML/JSON types."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            if f.name in ("users_m", "region", "origin"):
                continue
            v = getattr(self, f.name)
            if v is None:
                continue
            out[f.name] = v
        if self.origin is not None:
            out.update(self.origin.to_scenario_keys())
        out["users"] = [[float(a), float(b)] for a, b in self.users_m]
        out["sensing_regions"] = region_to_list(self.region)
        return out

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Scenario) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))

    @property
    def num_users(self) -> int:
        return int(self.users_m.shape[0])

    @property
    def plan_workers(self) -> int:
        """How many processes a plan of this scenario may use: ``workers``, else the machine's cores."""
        return self.workers if self.workers is not None else machine_workers()


def machine_workers() -> int:
    """The cores this process may run on (its CPU affinity, which a container or ``taskset`` narrows; else
    ``os.cpu_count()``): the default of ``workers``."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)


def _require(data: Mapping[str, Any], keys: tuple[str, ...]) -> None:
    """Every key of ``keys`` is in ``data`` with a value."""
    for key in keys:
        if key not in data:
            raise ScenarioError(key, "missing (required)")
        if data[key] is None:  # ``key:`` with nothing after it in YAML
            raise ScenarioError(key, "missing a value (required), got null")


def _scalar_values(data: Mapping[str, Any]) -> dict[str, Any]:
    """The validated scalar keys of ``data`` with the defaults: exactly one detection key, each key's type and
    range (``check_scalar``), the rules between keys (``combination_error``)."""
    det = [k for k in DETECTION_KEYS if data.get(k) is not None]
    if len(det) != 1:
        raise ScenarioError(DETECTION_KEYS[0], f"give exactly one of {' or '.join(DETECTION_KEYS)}, got {len(det)}")
    values = {k: check_scalar(k, data[k]) for k in SCALAR_KEYS if data.get(k) is not None}
    for k, v in {**SOLVER_DEFAULTS, **OPTIONAL_DEFAULTS}.items():
        values.setdefault(k, v)
    error = combination_error(values)
    if error is not None:
        raise error
    return values


def _check_detection(values: Mapping[str, Any]) -> None:
    """An SNR threshold must be reachable directly below the UAV (d_max > H)."""
    snr_db = values.get("detection_snr_db")
    if snr_db is not None:
        radar = radar_constant_m4(values["rcs_gain_db"], values["channel_gain_db"], values["transmit_power_dbm"],
                                  values["sensing_noise_dbm"])
        d_max = max_detection_distance_m(radar, snr_db)
        if d_max <= values["altitude_m"]:
            raise ScenarioError("detection_snr_db", f"threshold {snr_db:g} dB is not reachable even "
                                                    f"straight below the UAV "
                                f"(max detection distance {d_max:.3g} m <= altitude {values['altitude_m']:g} m)")


def model_values(data: Mapping[str, Any]) -> dict[str, Any]:
    """The validated scalar keys of a model that has no users and no regions (the sensing node's model of a
    trajectory): the rules of ``Scenario.from_dict`` for the scalar keys, each error a ``ScenarioError`` naming
    the key. Keys other than the scalar keys are ignored."""
    data = {k: v for k, v in data.items() if k in SCALAR_KEYS}
    _require(data, REQUIRED_KEYS)
    values = _scalar_values(data)
    _check_detection(values)
    return values


def model_from_values(values: Mapping[str, Any]) -> Model:
    """``Model.from_values`` of validated scalar keys (``model_values``, or a scenario's ``to_dict``)."""
    return Model.from_values(**{k: values[k] for k in MODEL_VALUE_NAMES if values.get(k) is not None})


def model_of(scenario: "Scenario") -> Model:
    """The SI model of a scenario (``Model.from_values`` of its physical keys)."""
    return Model.from_values(**{k: getattr(scenario, k) for k in MODEL_VALUE_NAMES})


def combination_error(values: Mapping[str, Any]) -> Optional[ScenarioError]:
    """The rules between scalar keys (a window fits in the loop: localization_slots <= num_slots; the spline's
    ``max_acceleration_mps2`` needs a method that plans it); None when they hold or a key is missing. The scenario
    loader and the nodes' parameter checks share it."""
    accel, method = values.get("max_acceleration_mps2"), values.get("method")
    if accel is not None and not _unset(accel) and method is not None and method not in SPLINE_METHODS:
        return ScenarioError("max_acceleration_mps2", f"method {method} plans the seed's linear path only; the spline "
                             f"limits of max_acceleration_mps2 are planned by {' and '.join(SPLINE_METHODS)} (remove "
                             f"the key or choose one of those methods)")
    slots, window = values.get("num_slots"), values.get("localization_slots")
    if slots is None or window is None:
        return None
    if window > slots:
        return ScenarioError("localization_slots", f"must be <= num_slots ({slots}), got {window}")
    if slots * window * window > MAX_SLOTS_X_LOCALIZATION_SLOTS_SQUARED:
        return ScenarioError("localization_slots", f"num_slots x localization_slots^2 = {slots} x {window}^2 = "
                             f"{slots * window * window} is more than this machine can plan (at most "
                             f"{MAX_SLOTS_X_LOCALIZATION_SLOTS_SQUARED}, limit MAX_SLOTS_X_LOCALIZATION_SLOTS_SQUARED)")
    return None


def _unset(value: Any) -> bool:
    """A NaN float: how a ROS parameter says an optional key is not given."""
    return isinstance(value, float) and math.isnan(value)


def product_error(num_slots: int, num_users: int, region: Region, method: str = "default") -> Optional[ScenarioError]:
    """The size rules between the slots and the lists (what the plan's memory and time grow with); None when they hold."""
    if num_slots * num_users > MAX_SLOTS_X_USERS:
        return ScenarioError("users", f"num_slots x users = {num_slots} x {num_users} = {num_slots * num_users} is more than this "
                             f"machine can plan (at most {MAX_SLOTS_X_USERS}, limit MAX_SLOTS_X_USERS)")
    if method in CONE_PROGRAM_METHODS and num_slots * num_users > MAX_CONE_SLOTS_X_USERS:
        return ScenarioError("method", f"{method} with num_slots x users = {num_slots} x {num_users} = {num_slots * num_users} is "
                             f"more than this machine can plan (its cone programs: at most {MAX_CONE_SLOTS_X_USERS}, limit "
                             f"MAX_CONE_SLOTS_X_USERS; method default plans it)")
    vertices = sum(len(p.vertices_m) for p in region.parts if isinstance(p, Polygon))
    if num_slots * vertices > MAX_SLOTS_X_VERTICES:
        return ScenarioError("sensing_regions", f"num_slots x polygon vertices = {num_slots} x {vertices} = "
                             f"{num_slots * vertices} is more than this machine can plan (at most {MAX_SLOTS_X_VERTICES}, "
                             f"limit MAX_SLOTS_X_VERTICES)")
    return None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario YAML file."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise ScenarioError("<file>", f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError("<file>", f"{path} is not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    try:
        data = yaml.load(text, Loader=YAML_LOADER)
    except yaml.YAMLError as exc:
        raise ScenarioError("<file>", f"{path} is not valid YAML: {exc}") from None
    return Scenario.from_dict(data if data is not None else {}, base_dir=Path(path).parent)
