#!/usr/bin/env python3
"""``make demo``: start the planner and sensing nodes, run the ground station, stop everything.

The nodes are the venv's console scripts (``planner``, ``sensing`` beside this
Python) started with ``--ros-args --params-file config/params.yaml`` on an
isolated ROS domain (a ``ROS_DOMAIN_ID`` no DDS participant of this machine uses,
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), so a demo never talks to other
ROS 2 processes on the network. Node logs go to ``demo_out/planner.log`` and
``demo_out/sensing.log`` (``--out DIR`` to change the folder). Exit code 0 on success; otherwise a message says what failed.
"""
from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
sys.path.insert(0, str(ROOT))

from uav_isac_ros.nodes.domain import isolated_env  # noqa: E402
PARAMS = ROOT / "config" / "params.yaml"


def start_node(name: str, env: dict[str, str], out: Path) -> tuple[subprocess.Popen, Path]:
    exe = BIN / name
    if not exe.exists():
        raise RuntimeError(f"{exe} not found: run `make venv` first (it installs the console scripts)")
    log = out / f"{name}.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen([str(exe), "--ros-args", "--params-file", str(PARAMS)], stdout=fh, stderr=subprocess.STDOUT,
                                env=env, cwd=ROOT)
    return proc, log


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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="start planner and sensing, run the ground station, stop them")
    parser.add_argument("--out", type=Path, default=ROOT / "demo_out", help="folder of the plot and the node logs")
    out = parser.parse_args(argv).out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    env = isolated_env()
    print(f"demo: ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, discovery LOCALHOST; logs in {out}")
    t0 = time.monotonic()
    nodes = []
    problems = []
    try:
        for name in ("planner", "sensing"):
            nodes.append((name, *start_node(name, env, out)))
        gs = subprocess.run([sys.executable, str(ROOT / "examples" / "ground_station.py"), "--plot", str(out / "demo_plan.png"),
                             "--timeout", "40"], env=env, cwd=ROOT, timeout=90)
        if gs.returncode != 0:
            problems.append(f"ground station exited with code {gs.returncode}")
    except (RuntimeError, subprocess.TimeoutExpired) as exc:
        problems.append(str(exc))
    finally:
        for name, proc, log in nodes:
            err = stop_node(proc, name)
            if err:
                problems.append(f"{err} (log: {log})")
    if problems:
        for name, _, log in nodes:
            print(f"--- {log} (last lines) ---", file=sys.stderr)
            print("\n".join(log.read_text().splitlines()[-15:]), file=sys.stderr)
        print("demo FAILED: " + "; ".join(problems), file=sys.stderr)
        return 1
    print(f"demo OK in {time.monotonic() - t0:.1f} s: nodes stopped cleanly; plot {out / 'demo_plan.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
