"""``uav-isac-verify``: check any trajectory against a scenario (CONTRACT section 4).

    uav-isac-verify SCENARIO.yaml TRAJECTORY.json [--json REPORT.json] [--tolerance T] [--cell-budget N]

TRAJECTORY.json is a PLAN.json, or any JSON object with ``trajectory.x_m``/``trajectory.y_m`` or
top-level ``x_m``/``y_m`` (N numbers each, metres, N = the scenario's ``num_slots``). Checked
with the exact formulas of Section II, independently of whatever tool made the trajectory:

* speed: every step, the closing one included, at most ``delta V`` (eq. 1); for the commanded spline
  (the scenario's ``max_acceleration_mps2``, or ``trajectory.interpolation: cubic_spline``) also its
  proven speed bound on every segment at most ``max_speed_mps`` and its acceleration at most
  ``max_acceleration_mps2`` (``check/motion.py``; one line per limit: the segment, the bound, the limit);
* detection: the echo SNR at the farthest point of D in every slot at least xi_d (``eq:detect_con``);
* localization: the CRB of every start slot at every point of D at most xi_l (``eq:local_con``),
  proven by the branch-and-bound certificate (``certificate.certify``, decide mode and a gap of
  ``--tolerance``, default 1e-3).

Exit codes: 0 every constraint proven; 1 violated (one line per failing constraint on stdout:
slot, witness point, value, limit); 2 bad input (the message names the key); 3 no violation
seen, but the CRB of some start slot is undecided within the cell budget; 4 an internal error (never
reported as a violation).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from uav_isac_ros.certificate.branch_and_bound import MIN_TOLERANCE
from uav_isac_ros.model.commanded import Interpolation
from uav_isac_ros.scenario import Scenario, ScenarioError, load_scenario

EXIT_PROVEN, EXIT_VIOLATED, EXIT_BAD_INPUT, EXIT_UNDECIDED, EXIT_ERROR = 0, 1, 2, 3, 4


class TrajectoryError(ValueError):
    """The trajectory file is unusable; ``key`` names what is wrong."""

    def __init__(self, key: str, message: str):
        super().__init__(f"{key}: {message}")
        self.key = key


def read_trajectory(path: str | Path, scenario: Scenario) -> np.ndarray:
    """The (N, 2) positions from a PLAN.json or any JSON with ``trajectory.x_m``/``y_m`` or ``x_m``/``y_m``."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise TrajectoryError("<file>", f"cannot read {path}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise TrajectoryError("<file>", f"{path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise TrajectoryError("<file>", f"{path} must hold a JSON object with trajectory.x_m/y_m or x_m/y_m")
    if isinstance(data.get("trajectory"), dict):
        src, prefix = data["trajectory"], "trajectory."
    elif "x_m" in data or "y_m" in data:
        src, prefix = data, ""
    else:
        status = f" (status {data['status']!r}: {data.get('reason', '')})" if "status" in data else ""
        raise TrajectoryError("trajectory", f"no trajectory.x_m/y_m or x_m/y_m in {path}{status}")
    n = scenario.num_slots
    cols = [_coordinates(src, prefix + key, key, n) for key in ("x_m", "y_m")]
    for key, want in (("altitude_m", scenario.altitude_m), ("slot_s", scenario.period_s / n)):
        if key in src:
            got = src[key]
            if not _is_number(got) or not math.isclose(float(got), want, rel_tol=1e-9, abs_tol=1e-12):
                raise TrajectoryError(prefix + key, f"is {got!r}, but the scenario gives {want:g}")
    return np.column_stack(cols)


def read_commanded(path: str | Path, scenario: Scenario) -> tuple[Optional[Interpolation], Optional[np.ndarray]]:
    """The file's ``trajectory.interpolation`` (None if absent) and, for ``cubic_spline``, its pose velocities
    ``vx_mps``/``vy_mps`` (N, 2) if it carries them (CONTRACT section 6; files without the keys are read as ever).
    Call after ``read_trajectory`` (which has checked the file is a JSON object with a trajectory)."""
    data = json.loads(Path(path).read_text())
    src, prefix = (data["trajectory"], "trajectory.") if isinstance(data.get("trajectory"), dict) else (data, "")
    if "interpolation" not in src:
        return None, None
    try:
        kind = Interpolation(src["interpolation"])
    except ValueError:
        raise TrajectoryError(prefix + "interpolation", f"must be one of {', '.join(i.value for i in Interpolation)}, "
                                                        f"got {src['interpolation']!r}") from None
    if kind is Interpolation.LINEAR or not ("vx_mps" in src or "vy_mps" in src):
        return kind, None
    n = scenario.num_slots
    return kind, np.column_stack([_coordinates(src, prefix + key, key, n) for key in ("vx_mps", "vy_mps")])


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def _coordinates(src: dict, name: str, key: str, n: int) -> np.ndarray:
    if key not in src:
        raise TrajectoryError(name, "missing")
    vals = src[key]
    if not isinstance(vals, list):
        raise TrajectoryError(name, f"must be a list of {n} numbers, got {type(vals).__name__}")
    if len(vals) != n:
        raise TrajectoryError(name, f"has {len(vals)} values, but the scenario has num_slots = {n}")
    for i, v in enumerate(vals):
        if not _is_number(v):
            raise TrajectoryError(f"{name}[{i}]", f"must be a finite number, got {v!r}")
    return np.asarray(vals, float)


def farthest_points_m(scenario: Scenario, xy_m: np.ndarray) -> np.ndarray:
    """The point of D farthest from each slot position (where the echo SNR is lowest), (N, 2)."""
    xy = np.asarray(xy_m, float)
    best_d = np.full(xy.shape[0], -np.inf)
    best = np.zeros_like(xy)
    for c in scenario.region.circles:
        d = xy - np.asarray(c.center_m)
        r = np.linalg.norm(d, axis=1)
        unit = np.where(r[:, None] > 0, -d / np.where(r > 0, r, 1.0)[:, None], np.array([1.0, 0.0]))
        pt, dist = np.asarray(c.center_m) + c.radius_m * unit, r + c.radius_m
        best = np.where((dist > best_d)[:, None], pt, best)
        best_d = np.maximum(best_d, dist)
    for p in scenario.region.polygons:
        dist = np.linalg.norm(xy[:, None, :] - p.vertices[None, :, :], axis=-1)
        k = np.argmax(dist, axis=1)
        far = dist[np.arange(xy.shape[0]), k]
        best = np.where((far > best_d)[:, None], p.vertices[k], best)
        best_d = np.maximum(best_d, far)
    return best


def verify(scenario: Scenario, xy_m: np.ndarray, tolerance: float = 1e-3, cell_budget: Optional[int] = None,
           tracking_tolerance_m: Optional[float] = None, interpolation: Optional[Interpolation] = None,
           velocities_mps: Optional[np.ndarray] = None) -> dict:
    """Check speed, detection and the proven CRB; returns the report (also the ``--json`` content).

    The commanded spline (the scenario's ``max_acceleration_mps2``, or ``interpolation`` ``cubic_spline`` from the
    file, with the file's pose velocities when it carries them) is judged by ``check.motion.check_motion``: its
    proven speed bound at most max_speed_mps and its acceleration at most max_acceleration_mps2 on every segment.

    ``tracking_tolerance_m`` (default: the scenario's ``tracking_tolerance_m``): detection and the CRB are proven
    for every echo position within it of its pose (CONTRACT section 5)."""
    from uav_isac_ros.certificate import certify
    from uav_isac_ros.model.system import Model
    from uav_isac_ros.check.exact import min_echo_snr
    from uav_isac_ros.check.motion import check_motion

    if tracking_tolerance_m is not None:
        scenario = scenario.with_updates(tracking_tolerance_m=tracking_tolerance_m)
    model = Model.from_scenario(scenario)
    eps = model.tracking_tolerance_m
    within = f" from a position within {eps:g} m of its pose" if eps > 0.0 else ""
    xy = np.asarray(xy_m, float)
    n = model.num_slots
    failures: list[str] = []
    steps = model.step_lengths_m(xy)
    for k in np.flatnonzero(steps > model.max_step_m):
        failures.append(f"speed: slot {k} -> {(k + 1) % n}: step {steps[k]:.6g} m > limit {model.max_step_m:.6g} m "
                        f"(from ({xy[k, 0]:.4f}, {xy[k, 1]:.4f}) to ({xy[(k + 1) % n, 0]:.4f}, {xy[(k + 1) % n, 1]:.4f}) m)")
    motion = check_motion(model, xy, interpolation, velocities_mps)
    failures += motion.failures()
    snr = min_echo_snr(model, scenario.region, xy)
    far = farthest_points_m(scenario, xy)
    for k in np.flatnonzero(snr < model.detection_snr_threshold):
        failures.append(f"detection: slot {k}: echo SNR {10 * math.log10(snr[k]):.4f} dB at ({far[k, 0]:.4f}, {far[k, 1]:.4f}) m"
                        f"{within} < threshold {10 * math.log10(model.detection_snr_threshold):.4f} dB")
    cert = certify(model, scenario.region, xy, limit_m2=model.crb_max_m2, tolerance=tolerance, cell_budget=cell_budget)
    failures += cert.failures()
    violated = any(not f.startswith("CRB") for f in failures) or cert.violated_slots.size > 0
    status = "violated" if violated else ("undecided" if cert.undecided_slots.size else "proven")
    return {
        "status": status,
        "exit_code": {"proven": EXIT_PROVEN, "violated": EXIT_VIOLATED, "undecided": EXIT_UNDECIDED}[status],
        "failures": failures,
        "speed": {"ok": bool(np.all(steps <= model.max_step_m)) and motion.speed_ok, "max_step_m": float(steps.max()),
                  "max_step_limit_m": model.max_step_m, "per_slot_step_m": steps.tolist()},
        "detection": {"ok": bool(np.all(snr >= model.detection_snr_threshold)),
                      "min_echo_snr_db": float(10 * np.log10(snr.min())),
                      "threshold_db": float(10 * np.log10(model.detection_snr_threshold)),
                      "per_slot_min_echo_snr_db": (10 * np.log10(snr)).tolist(), "per_slot_farthest_point_m": far.tolist()},
        "crb": {"ok": cert.proven, "crb_max_m2": model.crb_max_m2, "certificate": cert.to_json_dict()},
        "motion": motion.to_json_dict(),
        "tracking_tolerance_m": eps,
    }


def _motion_text(motion: dict) -> str:
    """The summary's spline part (nothing for a linear trajectory)."""
    if motion["interpolation"] != Interpolation.CUBIC_SPLINE.value:
        return ""
    accel = motion["acceleration_limit_mps2"]
    return (f"; spline speed <= {motion['max_speed_bound_mps']:.4g} m/s (limit {motion['speed_limit_mps']:.4g}), "
            f"acceleration <= {motion['max_acceleration_bound_mps2']:.4g} m/s^2"
            + (f" (limit {accel:.4g})" if accel is not None else " (no limit)"))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uav-isac-verify", description="Check a trajectory against a scenario: speed, "
                                "detection over the sensing region, and the proven whole-region CRB of every start slot.")
    p.add_argument("scenario", help="scenario YAML file (see config/paper.yaml)")
    p.add_argument("trajectory", help="PLAN.json, or JSON with trajectory.x_m/y_m or x_m/y_m")
    p.add_argument("--json", metavar="REPORT.json", help="write the full report as JSON")
    p.add_argument("--tolerance", type=float, default=1e-3, metavar="T",
                   help="relative gap of the CRB bounds per start slot (default 1e-3)")
    p.add_argument("--tracking-tolerance", type=float, default=None, metavar="EPS", dest="tracking_tolerance",
                   help="prove the plan for every vehicle position within EPS m of its pose in every slot "
                        "(default: the scenario's tracking_tolerance_m, else 0)")
    p.add_argument("--cell-budget", type=int, default=None, metavar="N",
                   help="most cells the certificate may bound (default 4000 per start slot)")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    if not (math.isfinite(args.tolerance) and args.tolerance >= MIN_TOLERANCE):
        print(f"uav-isac-verify: bad input: --tolerance must be a finite number >= {MIN_TOLERANCE:g} (the certificate's "
              f"bounds carry a relative safety margin), got {args.tolerance!r}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.cell_budget is not None and args.cell_budget < 1:
        print(f"uav-isac-verify: bad input: --cell-budget must be a positive integer, got {args.cell_budget}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.tracking_tolerance is not None:
        from uav_isac_ros.scenario import check_scalar

        try:
            check_scalar("tracking_tolerance_m", args.tracking_tolerance)
        except ScenarioError as exc:
            print(f"uav-isac-verify: bad input: --tracking-tolerance: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        scenario = load_scenario(args.scenario)
        xy = read_trajectory(args.trajectory, scenario)
        interpolation, velocities = read_commanded(args.trajectory, scenario)
    except (ScenarioError, TrajectoryError) as exc:
        print(f"uav-isac-verify: bad input: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        report = verify(scenario, xy, tolerance=args.tolerance, cell_budget=args.cell_budget,
                        tracking_tolerance_m=args.tracking_tolerance, interpolation=interpolation,
                        velocities_mps=velocities)
    except Exception as exc:  # noqa: BLE001 - an internal error must not read as exit 1, "violated"
        print(f"uav-isac-verify: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_ERROR
    for line in report["failures"]:
        print(line)
    cert = report["crb"]["certificate"]
    ub = max(math.inf if v is None else v for v in cert["per_slot_upper_bound_m2"])
    lb = max(math.inf if v is None else v for v in cert["per_slot_lower_bound_m2"])
    bound = f"in [{lb:.6g}, {ub:.6g}] m^2"
    speed, det = report["speed"], report["detection"]
    eps = report["tracking_tolerance_m"]
    flown = f" for every position within {eps:g} m of the poses" if eps > 0.0 else ""
    print(f"{report['status']}: whole-region max CRB{flown} {bound} (limit {scenario.crb_max_m2:g} m^2, {cert['cells']} cells, "
          f"{cert['elapsed_s']:.3f} s); max step {speed['max_step_m']:.4g} m (limit {speed['max_step_limit_m']:.4g}); "
          f"min echo SNR {det['min_echo_snr_db']:.3f} dB (threshold {det['threshold_db']:.3f})" + _motion_text(report["motion"]))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
    return report["exit_code"]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
