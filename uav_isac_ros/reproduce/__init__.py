"""Reproduce Section V of the seed: every figure, the numbers behind it, and checked claims.

    python -m uav_isac_ros.reproduce --output docs [--quick] [--workers 2] [--scenario config/paper.yaml]
    python -m uav_isac_ros.reproduce --output docs --render-only   # figures and results.md again from results.json
    python -m uav_isac_ros.reproduce --output docs --scheduler tcp://HOST:8786   # the jobs on a Dask cluster

writes ``OUTPUT/figures/*.png`` (one figure per experiment, named as the seed's
figure labels), ``OUTPUT/results.json`` (inputs and per-run numbers of every
experiment, and the claims) and ``OUTPUT/results.md`` (every figure with a
sentence on what it shows, and the table of claims with the measured numbers).

Every plan goes through ``scp.plan`` exactly as a user would run it; the runs are
independent and spread over worker processes (``--workers``, default 2) with a
text progress bar on stderr. ``--quick`` runs the same pipeline on a small
scenario (8 slots, L = 3, 2 users, two sweep points, few iterations) so that a
CI test can keep it from rotting; ``make reproduce`` runs the full size.

Experiments (the seed's figure labels):

1. ``detection_st``: Omega for two disjoint sensing discs at P = 20 and 30 dBm, with F.
2. ``crb_st``: |F| versus xi_l, randomized (seed's procedure) and certified.
3. ``convergence``: min throughput per iteration at xi_l = 2.5 and 5 m^2.
4. ``optimized_crb``: whole-region max CRB per start slot of the final trajectories.
5. ``crb_value``: min throughput versus xi_l.
6. ``trajectory``: final trajectories at xi_l = 2.5 and 10 m^2.
7. ``targeted_region_value``: min throughput versus the sensing-disc radius.

plus ``reference_miss`` (beyond the paper): how often a random feasible
trajectory that meets the CRB at every point of F violates it elsewhere in D.

Modules: ``settings`` (what runs), ``jobs`` (the work units), ``runner`` (the jobs on the job
engine, ``uav_isac_ros.jobs``: worker processes, or with ``--scheduler`` a Dask cluster; its progress
bar), ``experiments`` (jobs per experiment and the assembly of their numbers), ``claims``, ``figures``,
``report`` (results.md) and ``run`` (``reproduce()`` and the command).
"""
from uav_isac_ros.reproduce.claims import CLAIM_IDS, evaluate_claims, monotone
from uav_isac_ros.reproduce.run import main, render, reproduce
from uav_isac_ros.reproduce.runner import run_jobs
from uav_isac_ros.reproduce.settings import FIGURES, METHOD_ORDER, Settings

__all__ = ["CLAIM_IDS", "FIGURES", "METHOD_ORDER", "Settings", "evaluate_claims", "main", "monotone",
           "render", "reproduce", "run_jobs"]
