"""PlanResult: what every method returns, and its PLAN.json form (CONTRACT section 2)."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from uav_isac_ros.certificate import Certificate
from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation
from uav_isac_ros.planner.records import IterationRecord, Phase
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.scenario import Scenario

@dataclass
class PlanResult:
    """The outcome of one plan. A trajectory is present only if it passed the exact check.

    ``certificate``: the gap-mode certificate of the returned trajectory (proven upper bound of the
    CRB over D per start slot, within ``tolerance`` of a value attained at a point of D).
    ``per_slot_max_crb_m2`` is its lower bound per start slot: the largest CRB found at a point of D
    (``per_slot_worst_point_m``), so ``max_crb_m2`` is a value the CRB takes in D and the true
    maximum lies between it and ``certificate.per_slot_upper_bound_m2``.
    """

    status: PlanStatus
    method: str
    scenario: Scenario
    omega: Omega
    reason: str = ""  # for people; code decides on ``reason_code``
    reason_code: ReasonCode = ReasonCode.NONE
    xy_m: Optional[np.ndarray] = None
    schedule: Optional[np.ndarray] = None
    throughput_bits_per_hz: Optional[np.ndarray] = None
    per_slot_max_crb_m2: Optional[np.ndarray] = None
    per_slot_worst_point_m: Optional[np.ndarray] = None
    min_echo_snr_db: float = float("nan")
    reference_targets_m: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    iterations: list[IterationRecord] = field(default_factory=list)
    elapsed_s: float = 0.0
    rejected_max_crb_m2: Optional[float] = None  # largest whole-region CRB of a candidate the exact check refused
    start: str = ""  # where the returned trajectory's iterations started: "warm" (the caller's) or "cold"
    certificate: Optional[Certificate] = None

    def attach_trajectory(self, xy_m: np.ndarray, schedule: np.ndarray, throughput_bits_per_hz: np.ndarray,
                          certificate: Certificate, min_echo_snr_db: float) -> None:
        """Give the result the trajectory that passed the exact check, with that check's certificate (its lower
        bounds and witnesses are ``per_slot_max_crb_m2`` and ``per_slot_worst_point_m``). The pipeline's final
        check and a restored plan (``planner/restore.py``) both package a trajectory through here."""
        self.xy_m, self.schedule, self.throughput_bits_per_hz = xy_m, schedule, throughput_bits_per_hz
        self.certificate = certificate
        self.per_slot_max_crb_m2 = certificate.per_slot_lower_bound_m2
        self.per_slot_worst_point_m = certificate.per_slot_witness_m
        self.min_echo_snr_db = float(min_echo_snr_db)

    @property
    def feasible(self) -> bool:
        return self.xy_m is not None

    @property
    def exit_code(self) -> int:
        return PlanStatus(self.status).exit_code

    @property
    def min_throughput_bits_per_hz(self) -> float:
        return float(np.min(self.throughput_bits_per_hz)) if self.feasible else float("nan")

    @property
    def max_crb_m2(self) -> float:
        return float(np.max(self.per_slot_max_crb_m2)) if self.feasible else float("nan")

    @property
    def accepted_iterations(self) -> int:
        """Accepted iterations after the start: SCP iterations, or ``default``'s accepted exchange rounds."""
        return sum(1 for r in self.iterations if r.phase in (Phase.SCP, Phase.NLP) and r.accepted and r.iteration > 0)

    @property
    def ipopt_solves(self) -> int:
        """IPOPT solves of ``default`` (continuation stages and exchange rounds, accepted or not)."""
        return sum(1 for r in self.iterations if r.ipopt_solve)

    @property
    def slot_s(self) -> float:
        return self.scenario.period_s / self.scenario.num_slots

    def summary(self) -> str:
        """One line: what the CLI prints last and the ROS service answers."""
        if not self.feasible:
            return f"{self.status}: {self.reason}"
        bound = f"proven <= {self.certificate.max_upper_bound_m2:.4f}, " if self.certificate is not None else ""
        return (f"{self.status}: min throughput {self.min_throughput_bits_per_hz:.4f} bits/Hz, "
                f"whole-region max CRB {self.max_crb_m2:.4f} m^2 ({bound}limit {self.scenario.crb_max_m2:g}), "
                + (f"{self.ipopt_solves} NLP solves, {self.accepted_iterations} accepted after the start" if self.method == "default"
                   else f"{self.accepted_iterations} iterations") + f", {self.elapsed_s:.2f} s")

    @property
    def interpolation(self) -> Interpolation:
        """How the commanded position moves between poses: the spline when the plan has ``max_acceleration_mps2``."""
        return Interpolation.LINEAR if self.scenario.max_acceleration_mps2 is None else Interpolation.CUBIC_SPLINE

    def commanded(self) -> CommandedTrajectory:
        """The commanded trajectory of the plan (``model/commanded.py``)."""
        return CommandedTrajectory.from_poses(self.xy_m, self.slot_s, self.interpolation)

    def trajectory_json(self) -> dict:
        """PLAN.json ``trajectory`` (CONTRACT sections 2 and 6): poses, altitude, slot length, the interpolation and,
        per pose, the commanded velocity and acceleration at its time (linear: the leg velocity and 0)."""
        traj = self.commanded()
        v, a = traj.pose_velocities_mps, traj.pose_accelerations_mps2
        return {"x_m": self.xy_m[:, 0].tolist(), "y_m": self.xy_m[:, 1].tolist(),
                "altitude_m": self.scenario.altitude_m, "slot_s": self.slot_s,
                "interpolation": traj.interpolation.value,
                "vx_mps": v[:, 0].tolist(), "vy_mps": v[:, 1].tolist(),
                "ax_mps2": a[:, 0].tolist(), "ay_mps2": a[:, 1].tolist()}

    def to_json_dict(self) -> dict:
        """PLAN.json; for an infeasible or failed plan only ``status`` and ``reason``."""
        if not self.feasible:
            return {"status": self.status, "reason": self.reason}
        return {
            "status": self.status,
            "reason": self.reason,
            "method": self.method,
            "scenario": self.scenario.to_dict(),
            **({"origin": self.scenario.origin.to_dict()} if self.scenario.origin is not None else {}),  # CONTRACT section 5
            "trajectory": self.trajectory_json(),
            "schedule": self.schedule.tolist(),
            "throughput_bits_per_hz": self.throughput_bits_per_hz.tolist(),
            "min_throughput_bits_per_hz": self.min_throughput_bits_per_hz,
            "max_crb_m2": self.max_crb_m2,
            "per_slot_max_crb_m2": self.per_slot_max_crb_m2.tolist(),
            "certificate": self.certificate.to_json_dict() if self.certificate is not None else None,
            "min_echo_snr_db": self.min_echo_snr_db,
            "reference_targets_m": self.reference_targets_m.tolist(),
            "iterations": [r.to_dict() for r in self.iterations if r.phase not in (Phase.FEASIBILITY, Phase.CONTINUATION)],
            "feasibility_iterations": [r.to_dict() for r in self.iterations if r.phase == Phase.FEASIBILITY],
            "continuation_iterations": [r.to_dict() for r in self.iterations if r.phase == Phase.CONTINUATION],
            "start": self.start,
            "elapsed_s": self.elapsed_s,
        }
