"""The length unit of the scaled problems (ERRATA, numerical conditioning).

Both optimizers (the SCP's convex subproblems and the NLP) work in a unit that keeps positions
O(1); eta and g0 scale by 1/unit^2 (ERRATA 4).
"""
from __future__ import annotations

from uav_isac_ros.model.system import Model


def default_unit_m(model: Model) -> float:
    """A length unit that keeps positions O(1): 0.4 * d0_bar (100 m for the paper)."""
    return 0.4 * model.detection_radius_m
