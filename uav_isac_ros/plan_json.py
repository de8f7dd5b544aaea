"""PLAN.json (CONTRACT sections 2, 4, 5): its keys, the one writer and the readers, one error type.

It sits beside ``scenario.py`` (the input schema; PLAN.json is the output schema and carries the
scenario): it imports the scenario, the origin and numpy, never the planner, so that the planner
(``planner/result.py`` writes it, ``planner/restore.py`` reads a kept plan), the exporters
(``export/source.py``) and the CLIs (``cli/verify.py``) share one definition.

* ``plan_document`` is the writer: every key, in the order of CONTRACT section 2 (an infeasible or failed
  plan has ``status`` and ``reason`` only).
* ``PlanTrajectory`` is ``trajectory``: the N poses, the altitude, the slot length. A per-pose field is one
  place to add: a field here, its key in ``to_json_dict`` and one ``_pose_column`` call in
  ``read_trajectory`` (e.g. ``vx_mps``, read with the same checks as ``x_m``).
* The readers: ``load_document`` (a JSON object from a file), ``read_trajectory``, ``read_scenario``,
  ``read_origin``, ``read_schedule``, ``read_points``, ``read_plan`` (what a restored plan needs).

Every reader's error is a ``PlanFileError`` (a ``ValueError``) whose ``field`` names the key (a dotted
path: ``trajectory.x_m``, ``trajectory.y_m[9]``, ``scenario.num_slots``), or the file.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from uav_isac_ros.geo.origin import Origin
from uav_isac_ros.model.commanded import Interpolation
from uav_isac_ros.scenario import Scenario, ScenarioError

TRAJECTORY = "trajectory"
POSE_KEYS = ("x_m", "y_m")  # per pose: N numbers each
VELOCITY_KEYS = ("vx_mps", "vy_mps")  # per pose, optional (CONTRACT section 6): the commanded velocity at its time
ACCELERATION_KEYS = ("ax_mps2", "ay_mps2")  # per pose, optional: the commanded acceleration at its time
SHARE_ATOL = 1e-9  # a share may be this far below 0
SHARE_SUM_ATOL = 1e-6  # a schedule row's shares sum to 1 within this
AGREEMENT_RTOL, AGREEMENT_ATOL = 1e-9, 1e-12  # a trajectory's altitude and slot length agree with its scenario's


class PlanFileError(ValueError):
    """A PLAN.json (or trajectory file) that cannot be used; ``field`` names the key, ``problem`` says what is wrong."""

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


@dataclass(frozen=True)
class PlanTrajectory:
    """PLAN.json ``trajectory``: pose n at ``xy_m[n]`` at the slot time n * ``slot_s``, at ``altitude_m``; how the
    commanded position moves between poses (``interpolation``, CONTRACT section 6) and, per pose, the commanded
    velocity and acceleration at its time.

    Read from a file, ``altitude_m`` and ``slot_s`` are None when the file leaves them to its scenario, and
    ``interpolation``, ``velocities_mps``, ``accelerations_mps2`` are None when the file has no such keys (a
    PLAN.json written before CONTRACT section 6)."""

    xy_m: np.ndarray  # (N, 2), metres
    altitude_m: Optional[float] = None
    slot_s: Optional[float] = None
    interpolation: Optional[Interpolation] = None
    velocities_mps: Optional[np.ndarray] = None  # (N, 2): vx_mps, vy_mps
    accelerations_mps2: Optional[np.ndarray] = None  # (N, 2): ax_mps2, ay_mps2

    @property
    def num_slots(self) -> int:
        return int(self.xy_m.shape[0])

    def to_json_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"x_m": self.xy_m[:, 0].tolist(), "y_m": self.xy_m[:, 1].tolist(),
                               "altitude_m": self.altitude_m, "slot_s": self.slot_s}
        if self.interpolation is not None:
            out["interpolation"] = Interpolation(self.interpolation).value
        for keys, value in ((VELOCITY_KEYS, self.velocities_mps), (ACCELERATION_KEYS, self.accelerations_mps2)):
            if value is not None:
                out.update({keys[0]: value[:, 0].tolist(), keys[1]: value[:, 1].tolist()})
        return out


# -- the writer ------------------------------------------------------------------------------------
def plan_document(*, status: str, reason: str, method: str = "", scenario: Optional[Scenario] = None,
                  trajectory: Optional[PlanTrajectory] = None, schedule: Optional[np.ndarray] = None,
                  throughput_bits_per_hz: Optional[np.ndarray] = None, min_throughput_bits_per_hz: float = math.nan,
                  max_crb_m2: float = math.nan, per_slot_max_crb_m2: Optional[np.ndarray] = None,
                  certificate: Optional[dict] = None, min_echo_snr_db: float = math.nan,
                  reference_targets_m: Optional[np.ndarray] = None, iterations: Sequence[dict] = (),
                  feasibility_iterations: Sequence[dict] = (), continuation_iterations: Sequence[dict] = (),
                  start: str = "", elapsed_s: float = 0.0) -> dict[str, Any]:
    """The PLAN.json of a plan; without a trajectory (infeasible, failed, cancelled) only ``status`` and ``reason``."""
    if trajectory is None:
        return {"status": status, "reason": reason}
    return {
        "status": status,
        "reason": reason,
        "method": method,
        "scenario": scenario.to_dict(),
        **({"origin": scenario.origin.to_dict()} if scenario.origin is not None else {}),  # CONTRACT section 5
        TRAJECTORY: trajectory.to_json_dict(),
        "schedule": np.asarray(schedule).tolist(),
        "throughput_bits_per_hz": np.asarray(throughput_bits_per_hz).tolist(),
        "min_throughput_bits_per_hz": min_throughput_bits_per_hz,
        "max_crb_m2": max_crb_m2,
        "per_slot_max_crb_m2": np.asarray(per_slot_max_crb_m2).tolist(),
        "certificate": certificate,
        "min_echo_snr_db": min_echo_snr_db,
        "reference_targets_m": (np.empty((0, 2)) if reference_targets_m is None else reference_targets_m).tolist(),
        "iterations": list(iterations),
        "feasibility_iterations": list(feasibility_iterations),
        "continuation_iterations": list(continuation_iterations),
        "start": start,
        "elapsed_s": elapsed_s,
    }


# -- the readers -----------------------------------------------------------------------------------
def load_document(path: str | Path, field: str = "PLAN.json") -> dict[str, Any]:
    """The JSON object in the file ``path``; ``field`` is how errors name the file."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise PlanFileError(field, f"cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise PlanFileError(field, f"{path} is not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise PlanFileError(field, f"{path} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict):
        raise PlanFileError(field, f"{path} must hold a JSON object (a PLAN.json of uav-isac-plan --output, or "
                                   f"trajectory.x_m/y_m), got {type(doc).__name__}")
    return doc


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def _number(src: Mapping[str, Any], key: str, field: str) -> float:
    v = src.get(key)
    if not _is_number(v):
        raise PlanFileError(field, f"must be a finite number, got {v!r}")
    return float(v)


def _pose_column(src: Mapping[str, Any], key: str, field: str, num_slots: Optional[int]) -> np.ndarray:
    """One per-pose key: a list of finite numbers, ``num_slots`` of them when given."""
    if key not in src:
        raise PlanFileError(field, "missing")
    vals = src[key]
    if not isinstance(vals, list):
        count = f"{num_slots} " if num_slots is not None else ""
        raise PlanFileError(field, f"must be a list of {count}numbers, got {type(vals).__name__}")
    if num_slots is not None and len(vals) != num_slots:
        raise PlanFileError(field, f"has {len(vals)} values, but the scenario has num_slots = {num_slots}")
    for i, v in enumerate(vals):
        if not _is_number(v):
            raise PlanFileError(f"{field}[{i}]", f"must be a finite number, got {v!r}")
    return np.asarray(vals, float)


def _trajectory_source(doc: Mapping[str, Any], bare: bool) -> tuple[Mapping[str, Any], str]:
    """The object holding the poses and its field prefix (``trajectory.``, or '' for top-level x_m/y_m)."""
    if isinstance(doc.get(TRAJECTORY), Mapping):
        return doc[TRAJECTORY], TRAJECTORY + "."
    if TRAJECTORY in doc:
        raise PlanFileError(TRAJECTORY, "must be an object with x_m, y_m, altitude_m, slot_s")
    if bare and any(k in doc for k in POSE_KEYS):
        return doc, ""
    if "status" in doc:
        raise PlanFileError("status", f"the plan has no trajectory (status {doc.get('status')!r}: {doc.get('reason', '')})")
    raise PlanFileError(TRAJECTORY, "missing (trajectory.x_m/y_m" + (" or x_m/y_m)" if bare else ")"))


def read_trajectory(doc: Mapping[str, Any], scenario: Optional[Scenario] = None, *, bare: bool = False) -> PlanTrajectory:
    """The ``trajectory`` of a PLAN.json (``bare``: or top-level ``x_m``/``y_m``, as any trajectory file).

    With ``scenario`` there are its ``num_slots`` poses, and ``altitude_m`` and ``slot_s`` may be left out
    (None) but must agree with it if given; without, the poses are at least 3 and both are required (> 0)."""
    src, prefix = _trajectory_source(doc, bare)
    n = None if scenario is None else scenario.num_slots
    x, y = (_pose_column(src, key, prefix + key, n) for key in POSE_KEYS)
    if n is None and (x.size != y.size or x.size < 3):
        raise PlanFileError(prefix + "x_m", f"x_m and y_m must be lists of the same length >= 3, got {x.size} and {y.size}")
    timing: dict[str, Optional[float]] = {}
    wanted = {} if scenario is None else {"altitude_m": scenario.altitude_m, "slot_s": scenario.period_s / n}
    for key in ("altitude_m", "slot_s"):
        if scenario is not None and key not in src:
            timing[key] = None
            continue
        got = _number(src, key, prefix + key)
        if scenario is None and got <= 0:
            raise PlanFileError(prefix + key, f"must be > 0, got {got!r}")
        if key in wanted and not math.isclose(got, wanted[key], rel_tol=AGREEMENT_RTOL, abs_tol=AGREEMENT_ATOL):
            raise PlanFileError(prefix + key, f"is {src[key]!r}, but the scenario gives {wanted[key]:g}")
        timing[key] = got
    return PlanTrajectory(np.column_stack((x, y)), **timing, **_commanded_fields(src, prefix, x.size))


def _commanded_fields(src: Mapping[str, Any], prefix: str, num_slots: int) -> dict[str, Any]:
    """``interpolation`` and the per-pose derivatives, each None when the file has no such key (a pair is read
    when either of its keys is there: the other is then missing)."""
    out: dict[str, Any] = {"interpolation": None, "velocities_mps": None, "accelerations_mps2": None}
    if "interpolation" in src:
        kind = src["interpolation"]
        if kind not in {i.value for i in Interpolation}:
            raise PlanFileError(prefix + "interpolation",
                                f"must be one of {', '.join(i.value for i in Interpolation)}, got {kind!r}")
        out["interpolation"] = Interpolation(kind)
    for name, keys in (("velocities_mps", VELOCITY_KEYS), ("accelerations_mps2", ACCELERATION_KEYS)):
        if any(k in src for k in keys):
            out[name] = np.column_stack([_pose_column(src, k, prefix + k, num_slots) for k in keys])
    return out


def read_scenario(doc: Mapping[str, Any]) -> Scenario:
    """The plan's ``scenario`` (the effective scenario, every key), validated as a scenario file is."""
    data = doc.get("scenario")
    if not isinstance(data, Mapping):
        raise PlanFileError("scenario", f"missing, or not a mapping of scenario keys (got {type(data).__name__})")
    try:
        return Scenario.from_dict(data)
    except ScenarioError as exc:
        raise PlanFileError(f"scenario.{exc.key}", exc.problem) from None
    except (TypeError, AttributeError):
        raise PlanFileError("scenario", "is not a scenario mapping") from None


def read_origin(doc: Mapping[str, Any]) -> Optional[Origin]:
    """The plan's ``origin`` (CONTRACT section 5), None when it has none."""
    if not isinstance(doc.get("origin"), Mapping):
        return None
    lat, lon, alt = (_number(doc["origin"], k, f"origin.{k}") for k in ("lat_deg", "lon_deg", "alt_m"))
    try:
        return Origin(lat, lon, alt)
    except ValueError as exc:
        raise PlanFileError("origin", str(exc)) from None


def read_array(doc: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
    """The key's array of finite numbers of exactly ``shape``."""
    if key not in doc:
        raise PlanFileError(key, "missing")
    try:
        out = np.asarray(doc[key], float)
    except (TypeError, ValueError):
        raise PlanFileError(key, "is not an array of numbers") from None
    if out.shape != shape or not np.all(np.isfinite(out)):
        raise PlanFileError(key, f"must be {shape} finite numbers, got shape {out.shape}")
    return out


def read_schedule(doc: Mapping[str, Any], num_slots: int, num_users: int) -> np.ndarray:
    """``schedule``: N x K shares, each row summing to 1 (``schedule[n][k]``: slot n's share of user k)."""
    a = read_array(doc, "schedule", (num_slots, num_users))
    if np.any(a < -SHARE_ATOL) or np.any(np.abs(a.sum(axis=1) - 1.0) > SHARE_SUM_ATOL):
        raise PlanFileError("schedule", "rows must be shares that sum to 1")
    return a


def read_points(doc: Mapping[str, Any], key: str) -> np.ndarray:
    """A list of [x, y] points, (M, 2) (none when the key is absent or empty)."""
    value = doc.get(key)
    if not value:
        return np.empty((0, 2))
    try:
        out = np.asarray(value, float)
    except (TypeError, ValueError):
        raise PlanFileError(key, "is not a list of [x, y] points") from None
    if out.ndim != 2 or out.shape[1] != 2 or not np.all(np.isfinite(out)):
        raise PlanFileError(key, f"must be a list of [x, y] finite points, got shape {out.shape}")
    return out


@dataclass(frozen=True)
class PlanFile:
    """What a restored plan reads of a PLAN.json with a trajectory (``read_plan``)."""

    status: str
    reason: str
    method: Optional[str]  # None when the file does not say (then the scenario's)
    scenario: Scenario
    trajectory: PlanTrajectory
    schedule: np.ndarray  # (N, K) shares
    reference_targets_m: np.ndarray  # (M, 2)
    start: str
    elapsed_s: float


def read_plan(doc: Mapping[str, Any]) -> PlanFile:
    """The scenario, trajectory, shares, F and labels of a PLAN.json with a trajectory (its ``status`` is not judged)."""
    if not isinstance(doc, Mapping):
        raise PlanFileError("PLAN.json", "not a JSON object")
    scenario = read_scenario(doc)
    trajectory = read_trajectory(doc, scenario)
    schedule = read_schedule(doc, scenario.num_slots, scenario.num_users)
    elapsed = doc.get("elapsed_s")
    return PlanFile(status=str(doc.get("status")), reason=str(doc.get("reason") or ""),
                    method=doc["method"] if isinstance(doc.get("method"), str) else None, scenario=scenario,
                    trajectory=trajectory, schedule=schedule, reference_targets_m=read_points(doc, "reference_targets_m"),
                    start=str(doc.get("start") or ""), elapsed_s=float(elapsed) if _is_number(elapsed) else 0.0)
