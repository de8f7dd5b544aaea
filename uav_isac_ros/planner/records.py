"""The record of one iteration: what the CLI prints, the node publishes as diagnostics and tests collect.

Every method reports its progress through ``PlanContext.record`` (keywords only), so the record's
fields mean the same whichever method runs.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Callable


class Phase(StrEnum):
    """Where in a plan a record comes from (PLAN.json splits ``iterations`` by it)."""

    FEASIBILITY = "feasibility"  # the SCP's feasibility phase (P3/P4) and warm-start checks: no throughput yet
    SCP = "scp"  # an iteration of an SCP-family method (scp, paper, taylor-*)
    NLP = "nlp"  # an exchange round of ``default`` (checked by the exact check)
    CONTINUATION = "continuation"  # ``default``'s NLP solves that are not checked, and starts it skipped
    FINAL = "final"  # the final check returned another accepted iterate


@dataclass(frozen=True)
class IterationRecord:
    """One line of progress."""

    iteration: int
    phase: Phase
    min_throughput_bits_per_hz: float  # of the iterate (at the method's own shares); NaN when there is none
    max_crb_m2: float  # whole-region max CRB of the iterate (a value attained in D)
    elapsed_s: float
    solve_s: float
    crb_rows: int  # CRB windows (rows) in the subproblem or the NLP
    reference_targets: int  # |F|
    solver_status: str
    accepted: bool
    note: str = ""
    # the objective of the trajectory the planner would return if it stopped now (the best
    # accepted one, at its returned shares); above min_throughput when ``default`` takes LP shares
    best_min_throughput_bits_per_hz: float = float("nan")
    ipopt_solve: bool = False  # the record stands for one IPOPT solve (``default``'s continuation stages, rounds)

    def to_dict(self) -> dict:
        """Strict JSON types: a non-finite number (no throughput yet in the feasibility phase, or an
        infinite CRB of a trajectory whose echoes cannot localize) becomes None."""
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


ProgressCallback = Callable[[IterationRecord], None]
