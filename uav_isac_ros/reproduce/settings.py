"""What the reproduction runs: the sweeps and sizes (``Settings``), labels, styles and the reference scenario."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence


from uav_isac_ros.scenario import Scenario, load_scenario

REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = REPO_ROOT / "config" / "paper.yaml"
METHOD_ORDER = ("paper", "default", "scp", "taylor-adaptive", "taylor-fixed")
LABELS = {
    "paper": "proposed (paper)",
    "default": "project default (NLP)",
    "scp": "project SCP (scp)",
    "taylor-adaptive": "Adj gradient descend (taylor-adaptive)",
    "taylor-fixed": "Fix gradient descend (taylor-fixed)",
}
STYLES = {
    "paper": dict(color="tab:red", marker="o", ls="-"),
    "default": dict(color="black", marker="s", ls="--"),
    "scp": dict(color="tab:gray", marker="D", ls=":"),
    "taylor-adaptive": dict(color="tab:blue", marker="^", ls="-"),
    "taylor-fixed": dict(color="tab:green", marker="v", ls="-"),
}
FIGURES = ("detection_st", "crb_st", "convergence", "optimized_crb", "crb_value", "trajectory",
           "targeted_region_value", "reference_miss")
DETECTION_ONLY_XI = 1e6  # a CRB limit no trajectory in Omega comes near: only detection and speed bind
SPEED_ONLY_D0_M = 1000.0  # with this detection radius Omega holds the whole area: only the speed limit binds
SPEED_ONLY = "speed-only"
MONOTONE_TOL = 1e-3  # relative tolerance of "grows"/"falls" across a sweep (SCP stops at 1e-4 per iteration)


# ---------------------------------------------------------------------------------------------------
# settings
# ---------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Settings:
    """What to run. ``full()`` is ``make reproduce``; ``quick()`` is the CI size."""

    quick: bool
    scenario_updates: dict = field(default_factory=dict)  # applied to the reference scenario first
    xi_sweep: tuple[float, ...] = (1.0, 1.5, 2.0, 2.5, 3.5, 5.0, 7.5, 10.0, 15.0, 20.0)
    radius_sweep: tuple[float, ...] = (20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0)
    convergence_xis: tuple[float, ...] = (2.5, 5.0)
    trajectory_xis: tuple[float, ...] = (2.5, 10.0)
    inset_xis: tuple[float, ...] = (1.0, 2.5, 5.0)
    reference_seeds: int = 5  # randomized F drawn with seeds 0..n-1 per xi (crb_st)
    miss_xis: tuple[float, ...] = (2.5, 5.0, 10.0, 20.0)
    miss_seeds: int = 3  # randomized F per xi for the miss-rate experiment
    miss_trajectories: int = 4000  # random feasible trajectories drawn per (xi, seed)
    detection_discs: tuple[tuple[float, float, float], ...] = ((-60.0, -30.0, 35.0), (70.0, 40.0, 30.0))
    detection_powers_dbm: tuple[float, ...] = (20.0, 30.0)
    time_limit_s: dict = field(default_factory=lambda: {"paper": 900.0, "default": 300.0, "scp": 300.0,
                                                        "taylor-adaptive": 300.0, "taylor-fixed": 300.0})
    dense_audit_samples: int = 10000  # re-audit of every published trajectory on a 4x denser grid
    truth_samples: int = 40000  # the miss-rate experiment's reference audit (16x denser than the core's)

    @classmethod
    def full(cls) -> "Settings":
        return cls(quick=False)

    @classmethod
    def quick_ci(cls) -> "Settings":
        return cls(
            quick=True,
            scenario_updates={"num_slots": 8, "localization_slots": 3, "max_iterations": 2},
            xi_sweep=(2.5, 5.0), radius_sweep=(30.0, 50.0), convergence_xis=(2.5, 5.0), trajectory_xis=(2.5, 5.0),
            inset_xis=(2.5, 5.0), reference_seeds=2, miss_xis=(2.5, 5.0), miss_seeds=1, miss_trajectories=120,
            # 20 s: the runs end at max_iterations (2) long before it; since time_limit_s is a deadline, 6 s left the
            # paper method no accepted iterate on a loaded machine (measured: a fresh-clone CI beside other jobs)
            time_limit_s={"paper": 20.0, "default": 20.0, "scp": 20.0, "taylor-adaptive": 20.0, "taylor-fixed": 20.0},
            dense_audit_samples=2500, truth_samples=5000,
        )


def base_scenario(settings: Settings, scenario_path: Path) -> Scenario:
    sc = load_scenario(scenario_path)
    updates = dict(settings.scenario_updates)
    if settings.quick:
        updates["users"] = sc.to_dict()["users"][:2]
    return sc.with_updates(**updates) if updates else sc


def disc(radius_m: float, center: Sequence[float] = (0.0, 0.0)) -> list[dict]:
    return [{"circle": {"center": [float(center[0]), float(center[1])], "radius": float(radius_m)}}]


def reference_radius(sc: Scenario) -> float:
    """Radius of the reference scenario's single sensing disc (the region sweep varies it)."""
    circles = sc.region.circles
    if len(sc.region.parts) != 1 or not circles:
        raise ValueError("the region sweep needs a reference scenario whose sensing region is one disc")
    return circles[0].radius_m
