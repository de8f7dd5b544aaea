#!/usr/bin/env python3
"""The cost of one RotorPy control period (10 ms at 100 Hz) with each path of
``uav_isac_ros/flight/rotorpy_vehicle.py`` (``rk4``: fixed-step RK4 on RotorPy's own dynamics and its SE(3) law
in floats; ``solve_ivp``: RotorPy as shipped, ``SE3Control.update`` and ``Multirotor.step``), and how far apart
they fly the same commanded flight (the test's: a 30 m circle at 9 m/s with an 8 m setpoint step at 2 s, 5 m/s
wind), also against RK45 at rtol = atol = 1e-10.

    .venv/bin/python bench/bench_rotorpy_integrator.py [--seconds 5]

Prints per integrator the CPU time (process time) and the wall time per control period, including the SE(3)
controller (the same law in both), and the max position difference. Under load the wall time is larger."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from uav_isac_ros.flight import rotorpy_vehicle as rv  # noqa: E402

ALT_M = 20.0
TIGHT_RK45 = {"method": "RK45", "rtol": 1e-10, "atol": 1e-10}


def fly(integrator: str, seconds: float, solve_ivp_kwargs=None) -> tuple[np.ndarray, float, float]:
    radius, omega = 30.0, 0.3
    v = rv.RotorPyVehicle(wind_mps=(5.0, 0.0), initial_position_m=(radius, 0.0, ALT_M),
                          initial_velocity_mps=(0.0, radius * omega, 0.0), integrator=integrator)
    if solve_ivp_kwargs is not None:
        v._vehicle.integrator_kwargs = dict(solve_ivp_kwargs)
    n = int(round(seconds / 0.01))
    t = np.arange(n) * 0.01
    c, s = np.cos(omega * t), np.sin(omega * t)
    setpoints = [rv.VehicleSetpoint.horizontal((radius * c[k] + (8.0 if t[k] > 2.0 else 0.0), radius * s[k]),
                                               (-radius * omega * s[k], radius * omega * c[k]),
                                               (-radius * omega**2 * c[k], -radius * omega**2 * s[k]), ALT_M)
                 for k in range(n)]
    cpu0, wall0 = time.process_time(), time.perf_counter()
    positions = np.array([v.step(sp, 0.01).position_m for sp in setpoints])
    return positions, (time.process_time() - cpu0) / n * 1e3, (time.perf_counter() - wall0) / n * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    args = parser.parse_args()
    ref, _, _ = fly("solve_ivp", args.seconds, TIGHT_RK45)
    rows = {name: fly(name, args.seconds) for name in ("rk4", "solve_ivp")}
    print(f"Hummingbird, {args.seconds:g} s at 100 Hz control ({rv.RotorPyVehicle().rk4_substeps} RK4 substeps per period)")
    print(f"{'integrator':>10} {'CPU ms/period':>13} {'wall ms/period':>14} {'of 10 ms':>8} {'max |dx| vs RK45 1e-10 [m]':>27}")
    for name, (pos, cpu_ms, wall_ms) in rows.items():
        print(f"{name:>10} {cpu_ms:13.3f} {wall_ms:14.3f} {cpu_ms / 10.0:8.1%} {np.abs(pos - ref).max():27.2e}")
    print(f"rk4 against solve_ivp (RK23): max |dx| {np.abs(rows['rk4'][0] - rows['solve_ivp'][0]).max():.2e} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
