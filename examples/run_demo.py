#!/usr/bin/env python3
"""``make demo``: start the planner, sensing, trajectory server and follower nodes, run the ground station, stop
everything, export the plan.

The nodes are the venv's console scripts (``planner``, ``sensing`` beside this
Python) started with ``--ros-args --params-file config/params.yaml`` on an
isolated ROS domain (a ``ROS_DOMAIN_ID`` no DDS participant of this machine uses,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), so a demo never talks to other
ROS 2 processes on the network; the planner also gets the origin of
``config/paper_geo.yaml`` (``-p origin_lat_deg:=...``) and keeps its plan in the output
folder without restoring an earlier one (``state_dir``, ``restore_plan:=false``: every demo
plans anew) and ``tracking_tolerance_m:=3.0`` (eps, ``TRACKING_TOLERANCE_M``: the plan is planned and proven for the
vehicle anywhere within 3 m of pose n in slot n), and the ground station sends that scenario's users and region.
The ground station writes the plan it received (``demo_plan.json``) beside its plot, and ``uav-isac-export`` (the console script beside
this Python) turns it into ``demo_plan.plan`` (QGroundControl), ``demo_plan.waypoints``
(QGC WPL 110) and ``demo_plan.geojson``, printing its lap-time prediction. The ``follower`` (the simulated
vehicle) flies the setpoints of the ``trajectory_server`` (which streams the planner's ``trajectory_timed``; the
follower appears at the first setpoint, so the server starts on the loop and says so in a WARN; with ``--initial-pose``
it waits at (0, 0) publishing its pose, and the server starts with a transfer) and publishes
``vehicle_pose``: by default (``--vehicle rotorpy``) RotorPy's Hummingbird under RotorPy's SE(3) controller fed
``setpoint_trajectory`` (the follower's ``vehicle_model:=rotorpy``), flying the spline plan of
``max_acceleration_mps2:=3``; ``--vehicle second_order`` flies the linear plan with the fast second-order model
(``bandwidth_hz`` 1, ``max_acceleration_mps2`` 5, ``noise_std_m`` 0.5). The ground station prints
the server's tracking status (OK, or WARN naming the slots flown outside their discs) and the sensing node's
answers from the flown positions beside the planned ones (``docs/flight.md``). Node logs go to
``demo_out/planner.log``, ``demo_out/sensing.log``, ``demo_out/trajectory_server.log`` and ``demo_out/follower.log``
(``--out DIR`` to change the folder).
Exit code 0 on success; otherwise a message says what failed.
"""
from __future__ import annotations

import argparse
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
sys.path.insert(0, str(ROOT))

from uav_isac_ros.geo.origin import ORIGIN_KEYS  # noqa: E402
from uav_isac_ros.nodes.domain import isolated_env  # noqa: E402
PARAMS = ROOT / "config" / "params.yaml"
SCENARIO = ROOT / "config" / "paper_geo.yaml"  # config/paper.yaml with an origin, users and region in degrees
EXPORTS = (("qgc", ".plan"), ("wpl", ".waypoints"), ("geojson", ".geojson"))
# The simulated vehicle: a 1 Hz position loop with velocity feed-forward, 5 m/s^2, 0.5 m of position noise per axis
# (a PX4-like multicopter with a noisy estimate). docs/flight.md's "Choosing eps from the measured tracking error"
# measures it at the slot times: 1.74 m in steady flight ("eps >=" 1.8 m), and bench_follower's dynamics give 2.2 m
# over the first period with the start from rest; eps 3 m covers that with 0.8 m for process timing on a loaded
# machine. (The follower's noise is its whole position-estimate error: no GPS error to add.) Planning the paper
# scenario at eps 3 m takes ~4 s, at the same min throughput as at eps 0.
FOLLOWER = ("-p", "bandwidth_hz:=1.0", "-p", "max_acceleration_mps2:=5.0", "-p", "noise_std_m:=0.5")
TRACKING_TOLERANCE_M = 3.0
# The flyable plan (CONTRACT section 6): the periodic cubic spline with |p''| <= A at every time, flown by RotorPy's
# Hummingbird (the follower's vehicle_model rotorpy: SE(3) controller fed position, velocity and acceleration by
# setpoint_trajectory, drag on, 45 deg tilt limit). docs/flight.md: at A = 3 it flies within about 1 m at the slot
# times without wind; eps 3 m is the same margin as above. The demo's default: its fast path (RK4 on RotorPy's own
# dynamics, RotorPy's SE(3) law in floats: flight/rotorpy_vehicle.py) costs about 0.3 ms of CPU per 10 ms control
# period, where RotorPy as shipped took about 3 ms and made the follower fall behind on a loaded 2-core machine.
MAX_ACCELERATION_MPS2 = 3.0
ROTORPY_FOLLOWER = ("-p", "vehicle_model:=rotorpy")


def origin_arguments(scenario_path: Path) -> list[str]:
    """``-p origin_lat_deg:=...`` for the three origin keys of a scenario file (as doubles)."""
    import yaml

    data = yaml.safe_load(scenario_path.read_text()) or {}
    args = []
    for key in ORIGIN_KEYS:
        value = float(data[key])
        if not math.isfinite(value):
            raise RuntimeError(f"{scenario_path}: {key} must be a finite number, got {data[key]!r}")
        args += ["-p", f"{key}:={value!r}"]
    return args


def console_script(name: str) -> Path:
    exe = BIN / name
    if not exe.exists():
        raise RuntimeError(f"{exe} not found: run `make venv` first (it installs the console scripts)")
    return exe


def node_command(name: str) -> list[str]:
    """The console script of a node; a venv installed before the ``follower`` or the ``trajectory_server`` existed
    lacks that one, which then runs its entry point (``uav_isac_ros.nodes.launch:<name>``) through this Python."""
    if name in ("follower", "trajectory_server") and not (BIN / name).exists():
        return [sys.executable, "-c", f"import sys; from uav_isac_ros.nodes.launch import {name}; sys.exit({name}())"]
    return [str(console_script(name))]


def start_node(name: str, env: dict[str, str], out: Path, extra: tuple[str, ...] = ()) -> tuple[subprocess.Popen, Path]:
    log = out / f"{name}.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen([*node_command(name), "--ros-args", "--params-file", str(PARAMS), *extra], stdout=fh,
                                stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    return proc, log


def export_plan(plan_json: Path) -> list[str]:
    """``uav-isac-export`` the plan in every format beside it (the three at once); print what it says
    (its lap-time lines once). Returns the problems."""
    exe = console_script("uav-isac-export")
    runs = [(fmt, subprocess.Popen([str(exe), str(plan_json), "--format", fmt, "--output", str(plan_json.with_suffix(suffix))],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT))
            for fmt, suffix in EXPORTS]
    printed: set[str] = set()
    problems = []
    for fmt, proc in runs:
        try:
            stdout, stderr = proc.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            problems.append(f"uav-isac-export --format {fmt} did not finish within 60 s (killed)")
            continue
        if proc.returncode != 0:
            problems.append(f"uav-isac-export --format {fmt} exited with code {proc.returncode}: "
                            f"{(stderr or stdout).strip()[-500:]}")
            continue
        for line in stdout.splitlines():
            if line.strip() and line not in printed:
                printed.add(line)
                print(f"export: {line}")
    return problems


def stop_node(proc: subprocess.Popen, name: str, timeout_s: float = 10.0) -> str:
    """SIGINT, wait; return '' if it exited with 0, else what went wrong."""
    if proc.poll() is not None:
        return f"{name} had already exited with code {proc.returncode}"
    proc.send_signal(signal.SIGINT)
    try:
        code = proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return f"{name} did not stop within {timeout_s:g} s of SIGINT (killed)"
    return "" if code == 0 else f"{name} exited with code {code} after SIGINT"


def print_node_warnings(nodes: list, limit: int = 10) -> None:
    """The nodes' WARN and ERROR log lines (a node held up on a loaded machine, setpoints that stopped, a slot
    flown outside its disc), or that there were none: the demo says what happened during the flight."""
    lines = []
    for name, _, log in nodes:
        try:
            text = log.read_text()
        except OSError:
            continue
        lines += [f"{name}: {line.strip()}" for line in text.splitlines() if line.startswith(("[WARN]", "[ERROR]"))]
    if not lines:
        print("node warnings: none")
        return
    print(f"node warnings ({len(lines)}):")
    for line in lines[:limit]:
        print(f"  {line}")
    if len(lines) > limit:
        print(f"  ... {len(lines) - limit} more in the node logs")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="start planner, sensing, trajectory_server and follower, run the ground station, "
                                                 "stop them")
    parser.add_argument("--out", type=Path, default=ROOT / "demo_out", help="folder of the plot and the node logs")
    parser.add_argument("--vehicle", choices=("second_order", "rotorpy"), default="rotorpy",
                        help="the follower's vehicle model: rotorpy (RotorPy's multirotor flying the spline plan of "
                             "max_acceleration_mps2 3, the default) or second_order (the fast model flying the linear "
                             "plan)")
    parser.add_argument("--initial-pose", action="store_true",
                        help="the follower waits at (0, 0) and publishes its pose from the start (initial_pose), so "
                             "the trajectory server starts with a transfer onto the loop; the first window is then "
                             "flown during the transfer, off the loop (docs/flight.md, the demo)")
    args = parser.parse_args(argv)
    out = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    env = isolated_env()
    print(f"demo: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, discovery LOCALHOST; logs in {out}")
    t0 = time.monotonic()
    nodes = []
    problems = []
    plan_json = out / "demo_plan.json"
    try:
        fresh = ("-p", f"state_dir:={out / 'planner_state'}", "-p", "restore_plan:=false")  # each demo plans anew
        eps = ("-p", f"tracking_tolerance_m:={TRACKING_TOLERANCE_M!r}")  # planned and proven for it; judged against it
        if args.vehicle == "rotorpy":
            eps += ("-p", f"max_acceleration_mps2:={MAX_ACCELERATION_MPS2!r}")
        nodes.append(("planner", *start_node("planner", env, out, (*origin_arguments(SCENARIO), *fresh, *eps))))
        nodes.append(("sensing", *start_node("sensing", env, out)))
        # the one source of setpoints (CONTRACT section 6): it streams the planner's trajectory_timed and judges the
        # follower's poses against the plan's eps (its tracking_tolerance_m is NaN: the plan's)
        nodes.append(("trajectory_server", *start_node("trajectory_server", env, out)))
        follower = ROTORPY_FOLLOWER if args.vehicle == "rotorpy" else FOLLOWER
        if args.initial_pose:
            follower += ("-p", "initial_pose:=true", "-p", "initial_position_m:=[0.0, 0.0, 20.0]")
        nodes.append(("follower", *start_node("follower", env, out, follower)))
        gs = subprocess.run([sys.executable, str(ROOT / "examples" / "ground_station.py"), "--scenario", str(SCENARIO),
                             "--plot", str(out / "demo_plan.png"), "--plan-json", str(plan_json), "--timeout", "40"],
                            env=env, cwd=ROOT, timeout=120)
        if gs.returncode != 0:
            problems.append(f"ground station exited with code {gs.returncode}")
    except (RuntimeError, OSError, KeyError, ValueError, subprocess.TimeoutExpired) as exc:
        problems.append(str(exc))
    finally:
        for name, proc, log in reversed(nodes):  # the follower first, then the server: never a vehicle without setpoints
            err = stop_node(proc, name)
            if err:
                problems.append(f"{err} (log: {log})")
        print_node_warnings(nodes)
    if not problems:
        try:
            problems += export_plan(plan_json)
        except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
            problems.append(str(exc))
    if problems:
        for name, _, log in nodes:
            print(f"--- {log} (last lines) ---", file=sys.stderr)
            print("\n".join(log.read_text().splitlines()[-15:]), file=sys.stderr)
        print("demo FAILED: " + "; ".join(problems), file=sys.stderr)
        return 1
    print(f"demo OK in {time.monotonic() - t0:.1f} s: nodes stopped cleanly; plot {out / 'demo_plan.png'}; "
          f"exports {', '.join(plan_json.with_suffix(s).name for _, s in EXPORTS)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
