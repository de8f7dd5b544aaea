"""The exact check every trajectory passes before it leaves the core.

Independent of the convex surrogates: it evaluates the constraints of (OP) with
the exact formulas of Section II. Speed (eq. 1, cyclic), detection at every point
of D in every slot (``eq:detect_con``, via the farthest point of D) and the CRB
for every start slot over the whole region (``eq:local_con``, via ``RegionAudit``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .model import Model
from .reference_targets import RegionAudit, WorstCase
from .regions import Region

FIXED_START_TOLERANCE_M = 1e-6  # a pinned first pose is set exactly; this only absorbs rounding


def farthest_distance_m(region: Region, xy_m: np.ndarray) -> np.ndarray:
    """max_{s in D} |q_n - s| per slot: a polygon's farthest point is a vertex, a circle's is radial."""
    xy = np.atleast_2d(np.asarray(xy_m, float))
    far = np.zeros(xy.shape[0])
    for c in region.circles:
        far = np.maximum(far, np.linalg.norm(xy - np.asarray(c.center_m), axis=1) + c.radius_m)
    for p in region.polygons:
        far = np.maximum(far, np.linalg.norm(xy[:, None, :] - p.vertices[None, :, :], axis=-1).max(axis=1))
    return far


def min_echo_snr(model: Model, region: Region, xy_m: np.ndarray) -> np.ndarray:
    """The smallest echo SNR over D in every slot (``eq:snr_detect`` at the farthest point), linear."""
    return model.echo_snr_at_horizontal_distance(farthest_distance_m(region, xy_m))


@dataclass(frozen=True)
class CheckReport:
    max_step_m: float
    max_step_limit_m: float
    min_snr: float
    snr_threshold: float
    worst: WorstCase
    crb_limit_m2: float
    start_offset_m: float = 0.0  # |q_0 - fixed start| when the plan pins its first pose, else 0

    @property
    def start_ok(self) -> bool:
        return self.start_offset_m <= FIXED_START_TOLERANCE_M

    @property
    def speed_ok(self) -> bool:
        return self.max_step_m <= self.max_step_limit_m

    @property
    def detection_ok(self) -> bool:
        return self.min_snr >= self.snr_threshold

    @property
    def crb_ok(self) -> bool:
        return self.worst.max_crb_m2 <= self.crb_limit_m2

    @property
    def ok(self) -> bool:
        return self.speed_ok and self.detection_ok and self.crb_ok and self.start_ok

    def failures(self) -> list[str]:
        out = []
        if not self.speed_ok:
            out.append(f"speed: step {self.max_step_m:.6g} m > {self.max_step_limit_m:.6g} m")
        if not self.detection_ok:
            out.append(f"detection: echo SNR {10 * math.log10(self.min_snr):.4f} dB < {10 * math.log10(self.snr_threshold):.4f} dB")
        if not self.crb_ok:
            out.append(f"CRB: {self.worst.max_crb_m2:.6g} m^2 > {self.crb_limit_m2:.6g} m^2")
        if not self.start_ok:
            out.append(f"fixed start: first pose {self.start_offset_m:.3g} m from the fixed start")
        return out


def exact_check(model: Model, audit: RegionAudit, xy_m: np.ndarray, refine_above_m2: float = 0.0,
                fixed_start_m: np.ndarray | None = None) -> CheckReport:
    """Check speed, detection over D and the CRB over D for every start slot (and, with
    ``fixed_start_m``, that the first pose is that point: a continuous plan switch).

    Every slot's candidates are refined (``refine_above_m2`` = 0): refining only
    candidates near the limit is not safe, because a narrow CRB ridge (echo
    positions nearly collinear with a line through D) can peak far above the limit
    between grid points whose values are well below it.
    """
    xy = np.asarray(xy_m, float)
    return CheckReport(
        max_step_m=float(model.step_lengths_m(xy).max()),
        max_step_limit_m=model.max_step_m,
        min_snr=float(min_echo_snr(model, audit.region, xy).min()),
        snr_threshold=model.detection_snr_threshold,
        worst=audit.worst(model, xy, refine_above_m2=refine_above_m2),
        crb_limit_m2=model.crb_max_m2,
        start_offset_m=0.0 if fixed_start_m is None else float(np.linalg.norm(xy[0] - np.asarray(fixed_start_m, float))),
    )
