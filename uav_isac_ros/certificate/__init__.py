"""A proven whole-region CRB bound: branch and bound over squares covering the sensing region D.

``certify(model, region, xy_m, limit_m2=..., tolerance=...)`` bounds ``max_{s in D} Phi^[m](s)``
(``eq:crb``) for every start slot m of a trajectory, with bounds valid at every point of D (not a
sample), and returns a ``Certificate``. Pure numpy; it imports only ``model``, ``crb`` and
``regions`` from the project.

Modules, one idea each: ``terms`` (the Cauchy-Binet form of the FIM, non-negative terms),
``intervals`` (interval arithmetic on arrays), ``geometry`` (cells against D: inside, outside,
boundary with a half-plane cut), ``bounds`` (upper bounds of Phi over a cell), ``branch_and_bound``
(the vectorized search, decide and gap modes, cell budget), ``result`` (``Certificate``).
"""
from uav_isac_ros.certificate.branch_and_bound import CELLS_PER_SLOT, certify
from uav_isac_ros.certificate.geometry import RegionCells
from uav_isac_ros.certificate.result import PROVEN, UNCHECKED, UNDECIDED, VIOLATED, Certificate

__all__ = ["certify", "Certificate", "RegionCells", "CELLS_PER_SLOT", "PROVEN", "VIOLATED", "UNDECIDED", "UNCHECKED"]
