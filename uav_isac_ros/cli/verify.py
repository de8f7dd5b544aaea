"""``uav-isac-verify``: check any trajectory against a scenario (CONTRACT section 4).

    uav-isac-verify SCENARIO.yaml TRAJECTORY.json [--json REPORT.json] [--tolerance T] [--cell-budget N]

TRAJECTORY.json is a PLAN.json, or any JSON object with ``trajectory.x_m``/``trajectory.y_m`` or
top-level ``x_m``/``y_m`` (N numbers each, metres, N = the scenario's ``num_slots``). Checked
with the exact formulas of Section II, independently of whatever tool made the trajectory, by the planner's own
judge (``check.exact_check``; this module only formats its typed verdicts, ``check.verdict``):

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
from typing import TYPE_CHECKING, Optional, Sequence

import numpy as np

from uav_isac_ros.certificate.branch_and_bound import MIN_TOLERANCE
from uav_isac_ros.check.verdict import ConstraintKind, VerdictState
from uav_isac_ros.model.commanded import Interpolation
from uav_isac_ros.plan_json import PlanFileError, PlanTrajectory, load_document
from uav_isac_ros.plan_json import read_trajectory as read_plan_trajectory
from uav_isac_ros.scenario import Scenario, ScenarioError, load_scenario, model_of

if TYPE_CHECKING:
    from uav_isac_ros.check.exact import CheckReport

EXIT_PROVEN, EXIT_VIOLATED, EXIT_BAD_INPUT, EXIT_UNDECIDED, EXIT_ERROR = 0, 1, 2, 3, 4
EXIT_CODES = {VerdictState.PROVEN: EXIT_PROVEN, VerdictState.VIOLATED: EXIT_VIOLATED,
              VerdictState.UNDECIDED: EXIT_UNDECIDED}


def read_commanded(path: str | Path, scenario: Scenario) -> PlanTrajectory:
    """The file's trajectory (``plan_json.read_trajectory``): the poses and, when the file carries them, its
    ``interpolation`` and pose velocities (CONTRACT section 6; files without the keys are read as ever)."""
    return read_plan_trajectory(load_document(path, field="<file>"), scenario, bare=True)


def verify(scenario: Scenario, xy_m: np.ndarray, tolerance: float = 1e-3, cell_budget: Optional[int] = None,
           tracking_tolerance_m: Optional[float] = None, interpolation: Optional[Interpolation] = None,
           velocities_mps: Optional[np.ndarray] = None) -> dict:
    """``check.exact_check`` of the trajectory, formatted: returns the report (also the ``--json`` content).


    The commanded spline (the scenario's ``max_acceleration_mps2``, or ``interpolation`` ``cubic_spline`` from the
    file, with the file's pose velocities when it carries them) is judged by ``check.motion.check_motion``: its
    proven speed bound at most max_speed_mps and its acceleration at most max_acceleration_mps2 on every segment.

    ``tracking_tolerance_m`` (default: the scenario's ``tracking_tolerance_m``): detection and the CRB are proven
    for every echo position within it of its pose (CONTRACT section 5). The certificate's own lower bounds and
    witnesses are reported (no pattern-search refinement)."""
    from uav_isac_ros.check.audit import RegionAudit
    from uav_isac_ros.check.exact import exact_check

    if tracking_tolerance_m is not None:
        scenario = scenario.with_updates(tracking_tolerance_m=tracking_tolerance_m)
    model = model_of(scenario)
    chk = exact_check(model, RegionAudit(scenario.region), xy_m, refine_above_m2=math.inf, tolerance=tolerance,
                      cell_budget=cell_budget, interpolation=interpolation, velocities_mps=velocities_mps,
                      workers=scenario.plan_workers)
    return report_of(chk)


def report_of(chk: CheckReport) -> dict:
    """The report of an exact check: status and exit code (CONTRACT section 4), one line per constraint and slot
    that is not proven (speed, detection, then the CRB's violated and undecided start slots), the values."""
    verdicts = chk.verdicts
    n = chk.xy_m.shape[0]
    failing = [v for v in verdicts if v.state is not VerdictState.PROVEN]
    crb = [v for v in failing if v.kind is ConstraintKind.CRB]
    ordered = ([v for v in failing if v.kind is not ConstraintKind.CRB]
               + [v for v in crb if v.state is VerdictState.VIOLATED] + [v for v in crb if v.state is VerdictState.UNDECIDED])
    state = chk.state
    snr, steps = chk.per_slot_snr, chk.per_slot_step_m
    return {
        "status": state.value,
        "exit_code": EXIT_CODES[state],
        "failures": [v.line(n) for v in ordered],
        "speed": {"ok": chk.speed_ok, "max_step_m": chk.max_step_m,
                  "max_step_limit_m": chk.max_step_limit_m, "per_slot_step_m": steps.tolist()},
        "detection": {"ok": chk.detection_ok,
                      "min_echo_snr_db": float(10 * np.log10(chk.min_snr)),
                      "threshold_db": float(10 * np.log10(chk.snr_threshold)),
                      "per_slot_min_echo_snr_db": (10 * np.log10(snr)).tolist(),
                      "per_slot_farthest_point_m": chk.per_slot_farthest_m.tolist()},
        "crb": {"ok": chk.crb_ok, "crb_max_m2": chk.crb_limit_m2, "certificate": chk.certificate.to_json_dict()},
        "motion": chk.motion.to_json_dict(),
        "tracking_tolerance_m": chk.certificate.tracking_tolerance_m,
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
        commanded = read_commanded(args.trajectory, scenario)
    except (ScenarioError, PlanFileError) as exc:
        print(f"uav-isac-verify: bad input: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        velocities = commanded.velocities_mps if commanded.interpolation is Interpolation.CUBIC_SPLINE else None
        report = verify(scenario, commanded.xy_m, tolerance=args.tolerance, cell_budget=args.cell_budget,
                        tracking_tolerance_m=args.tracking_tolerance, interpolation=commanded.interpolation,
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
