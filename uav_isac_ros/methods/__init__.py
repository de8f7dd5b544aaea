"""The planning methods, each a plug-in of the pipeline (``planner.registry``), found by name.

``METHOD_MODULES`` says which module defines each built-in method; the registry imports only that
module when the method is asked for, so ``default`` (the NLP, CasADi) never loads the SCP family's
CVXPY, and the SCP methods never load CasADi.

* ``nlp/``: ``default``, (OP) as one smooth NLP solved by IPOPT.
* ``scp/``: the SCP family on the seed's convex surrogates: ``scp`` (the project's lazy-window SCP),
  ``paper`` (the seed's Algorithm 1 as published), ``taylor-adaptive`` and ``taylor-fixed`` (the
  seed's Section V benchmarks).
"""
from __future__ import annotations

METHOD_MODULES: dict[str, str] = {
    "default": "uav_isac_ros.methods.nlp.method",
    "scp": "uav_isac_ros.methods.scp.method",
    "paper": "uav_isac_ros.methods.scp.method",
    "taylor-adaptive": "uav_isac_ros.methods.scp.taylor",
    "taylor-fixed": "uav_isac_ros.methods.scp.taylor",
}
METHOD_NAMES: tuple[str, ...] = tuple(METHOD_MODULES)
