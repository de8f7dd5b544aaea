#!/usr/bin/env python3
"""How far a vehicle flies from the plan (the flight issue): the tracking error |q(t) - p(t)| of the simulated
follower (``uav_isac_ros.flight.follower_dynamics``, no ROS) on the paper plan, and the tracking tolerance to set.

The plan: ``--plan PLAN.json`` (``uav-isac-plan config/paper.yaml --output PLAN.json``; its ``trajectory.x_m``,
``y_m``, slot = period_s / num_slots), else ``config/paper.yaml`` planned here. The setpoint stream is the
planner's: p(t) and the leg velocity sampled at ``--setpoint-rate-hz`` (10, the planner's default), held
between samples (extrapolated along the leg velocity with feed-forward, as the ``follower`` node does); the
vehicle steps at ``--rate-hz`` (20, the follower's default), starting at rest on p(0). Every configuration
(feed-forward off/on x bandwidth x noise, max acceleration ``--max-acceleration-mps2``) flies at once
(vectorized) for ``--periods`` periods; the statistics are over the poses after the first period
(settling). Columns:

* mean / p95 / max: of |q(t) - p(t)| over the published (noisy) poses, p the commanded position at the stamp;
* slot max: the largest distance from pose n of the pose nearest each slot time (what ``planner: tracking``
  and the sensing node's flown answers judge against ``tracking_tolerance_m``);
* eps >=: that slot max rounded up to 0.1 m: the smallest ``tracking_tolerance_m`` this run stays within,
  before adding the position error of the vehicle's own estimate (GPS: ~1-3 m; RTK: ~0.05 m).
"""
from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from uav_isac_ros.flight.follower_dynamics import observe, step  # noqa: E402
from uav_isac_ros.model.loop import NS_PER_S, Loop, leg_velocities_mps, slots_at  # noqa: E402


def load_trajectory(plan_path: Path | None) -> tuple[np.ndarray, float]:
    """(poses (N, 2), slot s) of a PLAN.json, or of config/paper.yaml planned now."""
    if plan_path is None:
        from uav_isac_ros.planner.pipeline import plan
        from uav_isac_ros.scenario import load_scenario

        result = plan(load_scenario(ROOT / "config" / "paper.yaml"))
        return np.asarray(result.xy_m, float), float(result.slot_s)
    from uav_isac_ros.plan_json import load_document, read_trajectory

    traj = read_trajectory(load_document(plan_path))  # the file's own altitude and slot length
    return traj.xy_m, traj.slot_s


def fly(loop: Loop, feedforward: np.ndarray, bandwidth_hz: np.ndarray, noise_std_m: np.ndarray, a_max: float,
        periods: int, rate_hz: float, setpoint_rate_hz: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Published poses (K, M, 2) of M vehicles and their stamps (K,) ns, over ``periods`` periods."""
    m = bandwidth_hz.size
    legs = leg_velocities_mps(loop.xy_m, loop.slot_s)
    dt_s = 1.0 / rate_hz
    ticks = int(round(periods * loop.period_ns / NS_PER_S * rate_hz))
    sp_period_ns = NS_PER_S / setpoint_rate_hz
    q = np.tile(loop.position_at(0), (m, 1))
    v = np.zeros((m, 2))
    rng = np.random.default_rng(seed)
    poses = np.empty((ticks, m, 2))
    stamps = np.empty(ticks, np.int64)
    ff_on = feedforward[:, None]
    for k in range(ticks):
        t_ns = int(round(k * dt_s * NS_PER_S))
        t_sp = int(math.floor(t_ns / sp_period_ns) * sp_period_ns)  # the last setpoint published
        p_sp = loop.position_at(t_sp)
        v_sp = legs[slots_at(np.array([t_sp]), 0, loop.slot_s, loop.num_slots)[0]]
        ff = np.where(ff_on, v_sp, 0.0)
        reference = p_sp + ff * ((t_ns - t_sp) / NS_PER_S)
        q, v = step(q, v, reference, ff, dt_s, bandwidth_hz, a_max)
        stamps[k] = t_ns + int(round(dt_s * NS_PER_S))
        poses[k] = observe(q, noise_std_m, rng)
    return poses, stamps


def slot_distances(loop: Loop, poses: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """Per slot time in the run, the distance of the nearest pose from pose n: (S, M)."""
    slot_ns = loop.slot_s * NS_PER_S
    j = np.arange(int(np.ceil(stamps[0] / slot_ns)), int(np.floor(stamps[-1] / slot_ns)) + 1)
    nearest = np.clip(np.searchsorted(stamps, j * slot_ns), 1, stamps.size - 1)
    nearest = np.where(np.abs(stamps[nearest - 1] - j * slot_ns) <= np.abs(stamps[nearest] - j * slot_ns),
                       nearest - 1, nearest)
    return np.hypot(*(poses[nearest] - loop.xy_m[j % loop.num_slots][:, None, :]).transpose(2, 0, 1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", type=Path, default=None, help="PLAN.json (default: plan config/paper.yaml here)")
    ap.add_argument("--bandwidths-hz", type=float, nargs="+", default=[0.5, 1.0, 2.0])
    ap.add_argument("--noise-std-m", type=float, nargs="+", default=[0.0, 0.5])
    ap.add_argument("--max-acceleration-mps2", type=float, default=5.0)
    ap.add_argument("--periods", type=int, default=3)
    ap.add_argument("--rate-hz", type=float, default=20.0)
    ap.add_argument("--setpoint-rate-hz", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    xy, slot_s = load_trajectory(args.plan)
    loop = Loop(xy, 0, slot_s)
    configs = list(itertools.product((False, True), args.bandwidths_hz, args.noise_std_m))
    ff = np.array([c[0] for c in configs])
    bw = np.array([c[1] for c in configs], float)
    noise = np.array([c[2] for c in configs], float)
    poses, stamps = fly(loop, ff, bw, noise, args.max_acceleration_mps2, args.periods, args.rate_hz,
                        args.setpoint_rate_hz, args.seed)
    settled = stamps >= loop.period_ns
    errors = np.linalg.norm(poses[settled] - loop.position_at(stamps[settled])[:, None, :], axis=2)  # (K', M)
    slot_d = slot_distances(loop, poses[settled], stamps[settled])
    speeds = np.hypot(*leg_velocities_mps(xy, slot_s).T)
    print(f"plan: {xy.shape[0]} poses, slot {slot_s:g} s, leg speeds {speeds.min():.2f}..{speeds.max():.2f} m/s; "
          f"max acceleration {args.max_acceleration_mps2:g} m/s^2; setpoints {args.setpoint_rate_hz:g} Hz, vehicle "
          f"{args.rate_hz:g} Hz; {args.periods} periods, statistics after the first")
    head = (f"{'feed-fwd':>8} {'bw [Hz]':>7} {'noise [m]':>9} {'mean [m]':>8} {'p95 [m]':>8} {'max [m]':>8} "
            f"{'slot max [m]':>12} {'eps >= [m]':>10}")
    print(head)
    print("-" * len(head))
    for i, (f, b, s) in enumerate(configs):
        e = errors[:, i]
        eps = math.ceil(slot_d[:, i].max() * 10.0 - 1e-9) / 10.0
        print(f"{'on' if f else 'off':>8} {b:7g} {s:9g} {e.mean():8.2f} {np.percentile(e, 95):8.2f} {e.max():8.2f} "
              f"{slot_d[:, i].max():12.2f} {eps:10.1f}")
    print("eps to set: the row's 'eps >=' plus the vehicle's own position error (GPS ~1-3 m, RTK ~0.05 m); a time lag "
          "tau at speed v adds up to v*tau")
    return 0


if __name__ == "__main__":
    sys.exit(main())
