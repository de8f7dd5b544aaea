"""``uav-isac-plan``: plan a scenario offline (CONTRACT section 2).

    uav-isac-plan SCENARIO.yaml [--output PLAN.json] [--plot PLAN.png] [--method M] [--quiet]

Exit codes: 0 planned; 2 bad input; 3 infeasible; 4 solver failure with no
feasible trajectory. On 3 and 4, PLAN.json holds only ``status`` (``infeasible``
or ``failed``) and ``reason``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Optional, Sequence

from uav_isac_ros.methods import METHOD_NAMES as METHODS

if TYPE_CHECKING:  # the planner (numpy, scipy, the method) loads only once the input is accepted
    from uav_isac_ros.planner.records import IterationRecord


def progress_line(rec: IterationRecord) -> str:
    """One line per iteration: iteration, min throughput (the iterate's, and the best one's at its
    returned shares), max CRB, windows, elapsed."""
    def num(v: float) -> str:
        return "      -     " if v != v else f"{v:12.4f}"

    flag = "" if rec.accepted else "  (not accepted)"
    note = f"  {rec.note}" if rec.note else ""
    return (f"[{rec.phase:>11}] iter {rec.iteration:3d}  min throughput {num(rec.min_throughput_bits_per_hz)} bits/Hz  "
            f"best {num(rec.best_min_throughput_bits_per_hz)}  max CRB {rec.max_crb_m2:9.4f} m^2  "
            f"windows {rec.crb_rows:4d}  elapsed {rec.elapsed_s:7.2f} s{flag}{note}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="uav-isac-plan", description="Plan a UAV ISAC trajectory and schedule that guarantees "
                                "detection and localization (CRB) over the whole sensing region.")
    p.add_argument("scenario", help="scenario YAML file (see config/paper.yaml)")
    p.add_argument("--output", "-o", metavar="PLAN.json", help="write the plan as JSON")
    p.add_argument("--plot", metavar="PLAN.png", help="write a figure of the plan")
    p.add_argument("--method", choices=METHODS, help="planning method (default: the scenario's 'method', else 'default')")
    p.add_argument("--quiet", "-q", action="store_true", help="no per-iteration progress on stderr")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = build_parser().parse_args(argv)
    from uav_isac_ros.scenario import ScenarioError, load_scenario  # here: --help and usage errors load no numpy

    try:
        scenario = load_scenario(args.scenario)
        if args.method is not None and args.method != scenario.method:
            scenario.with_updates(method=args.method)  # the size limits of that method (scenario.MAX_CONE_SLOTS_X_USERS)
    except ScenarioError as exc:
        print(f"uav-isac-plan: bad input: {exc}", file=sys.stderr)
        return 2
    from uav_isac_ros.planner import plan  # here: bad input is refused before the pipeline (scipy, the method) loads

    progress = None if args.quiet else (lambda rec: print(progress_line(rec), file=sys.stderr, flush=True))
    try:
        result = plan(scenario, method=args.method, progress=progress)
    except Exception as exc:  # an unexpected failure inside the planner: exit 4, never a traceback exit 1
        reason = f"planner failure: {type(exc).__name__}: {exc}"
        if args.output:
            Path(args.output).write_text(json.dumps({"status": "failed", "reason": reason}, indent=1) + "\n")
        print(f"failed: {reason}", file=sys.stderr)
        return 4
    if args.output:  # also on exit 3 and 4: status and reason only, so no stale plan is left behind
        Path(args.output).write_text(json.dumps(result.to_json_dict(), indent=1) + "\n")
    if args.plot and result.feasible:
        from uav_isac_ros.cli.plotting import plot_plan

        plot_plan(result, args.plot)
    stream = sys.stdout if result.feasible else sys.stderr
    print(result.summary(), file=stream)
    return result.exit_code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
