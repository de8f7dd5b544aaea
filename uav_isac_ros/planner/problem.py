"""The problem of one plan, built once and frozen: model, canonical region, Omega, audit, users, pin.

Everything that needs "the model, the region and Omega of this scenario" takes a ``PlanProblem``: the
pipeline's ``PlanContext`` (which adds only the solve state), a restored plan (``planner/restore.py``),
the naive robust baseline (``planner/naive_robust.py``) and the reproduction's jobs. It is built once per
scenario by ``PlanProblem.from_scenario``:

* ``model``: ``scenario.model_of`` (``Model.from_values`` of the scenario's physical keys);
* ``region``: the canonical description of D (``model.regions.canonical_region``: the plan does not
  depend on how D is written);
* ``omega``: Omega of Lemma 1 at the guaranteed detection radius d0_bar - eps (ERRATA 6; eps the tracking
  tolerance, ``Model.guaranteed_detection_radius_m``);
* ``audit``: the whole-region worst-point search over that region (``check.audit.RegionAudit``);
* ``users_m``: the ground users w_k, (K, 2);
* ``fixed_start_m``: q_0 of every trajectory (a continuous plan switch), or None.

``with_fixed_start`` gives the same problem with another pin and shares everything else (nothing is
built twice).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.regions import Region, canonical_region
from uav_isac_ros.model.system import Model
from uav_isac_ros.scenario import Scenario, model_of


def checked_fixed_start(fixed_start_m: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """The pin as a (2,) float array (None stays None); ``ValueError`` unless two finite numbers."""
    if fixed_start_m is None:
        return None
    pin = np.asarray(fixed_start_m, float)
    if pin.shape != (2,) or not np.all(np.isfinite(pin)):
        raise ValueError(f"fixed_start_m must be two finite numbers [x, y] in metres, got {pin!r}")
    return pin


@dataclass(frozen=True, eq=False)
class PlanProblem:
    """One scenario's problem (module docstring). Build it with ``PlanProblem.from_scenario``."""

    scenario: Scenario
    model: Model
    users_m: np.ndarray  # (K, 2) ground users, metres
    region: Region  # D, canonical
    omega: Omega  # Lemma 1 at d0_bar - eps
    audit: RegionAudit  # the worst-point search over ``region``
    fixed_start_m: Optional[np.ndarray] = None  # (2,) q_0 of every trajectory, metres

    @classmethod
    def from_scenario(cls, scenario: Scenario, fixed_start_m: Optional[np.ndarray] = None) -> "PlanProblem":
        """Build the model, the canonical region, Omega and the audit of ``scenario`` once (``ValueError`` for a
        ``fixed_start_m`` that is not two finite numbers)."""
        pin = checked_fixed_start(fixed_start_m)
        model = model_of(scenario)
        region = canonical_region(scenario.region)  # the description does not change the plan
        omega = Omega.of(region, model.guaranteed_detection_radius_m)  # shrunk by eps
        return cls(scenario=scenario, model=model, users_m=scenario.users_m, region=region, omega=omega,
                   audit=RegionAudit(region), fixed_start_m=pin)

    def with_fixed_start(self, fixed_start_m: Optional[np.ndarray]) -> "PlanProblem":
        """The same problem pinned at ``fixed_start_m`` (None: unpinned); model, region, Omega and audit shared."""
        return dataclasses.replace(self, fixed_start_m=checked_fixed_start(fixed_start_m))
