"""The cases of the stored-plan test: a scenario, a method, and (for a re-plan) a warm, pinned start."""
from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]

CASES = {
    "paper_default": ("config/paper.yaml", "default", {}),
    "paper_default_xi2.5": ("config/paper.yaml", "default", {"crb_max_m2": 2.5}),
    "paper_scp": ("config/paper.yaml", "scp", {}),
    "paper_paper": ("config/paper.yaml", "paper", {"max_iterations": 4}),
    "paper_taylor-adaptive": ("config/paper.yaml", "taylor-adaptive", {"max_iterations": 6}),
    "paper_taylor-fixed": ("config/paper.yaml", "taylor-fixed", {"max_iterations": 6}),
    "paper_default_replan": ("config/paper.yaml", "default", {"replan": 3}),
    "paper_scp_replan": ("config/paper.yaml", "scp", {"replan": 3}),
    "scale_n50_k8_xi10": ("test/data/stored_plans/scale_n50_k8_xi10.yaml", "default", {}),
    "scale_n50_k8_xi2.5": ("test/data/stored_plans/scale_n50_k8_xi2.5.yaml", "default", {}),
    "scale_n100_k10_xi10": ("test/data/stored_plans/scale_n100_k10_xi10.yaml", "default", {}),
    "scale_n100_k10_xi2.5": ("test/data/stored_plans/scale_n100_k10_xi2.5.yaml", "default", {}),
}
FAST_CASES = [n for n in CASES if not n.startswith("scale_n100")]


def _plan():
    try:
        from uav_isac_ros.planner import plan
    except ImportError:  # before the one-entry layout (how the stored plans were made)
        from uav_isac_ros.scp import plan
    return plan


def _load(path):
    from uav_isac_ros.scenario import load_scenario
    return load_scenario(path)


def run_case(name: str) -> dict:
    """Plan one case with no time limit binding (time_limit_s 1e4), as plain lists."""
    path, method, opts = CASES[name]
    opts = dict(opts)
    shift = opts.pop("replan", None)
    sc = _load(ROOT / path).with_updates(method=method, time_limit_s=1e4, **opts)
    plan = _plan()
    kwargs = {}
    if shift is not None:  # a re-plan as the node makes it: the old loop from pose `shift`, first pose pinned
        first = plan(sc)
        warm = np.roll(first.xy_m, -shift, axis=0)
        kwargs = {"initial_xy_m": warm, "fixed_start_m": warm[0].copy()}
    res = plan(sc, **kwargs)
    return {"status": res.status, "x_m": res.xy_m[:, 0].tolist(), "y_m": res.xy_m[:, 1].tolist(),
            "schedule": res.schedule.tolist(), "min_throughput_bits_per_hz": res.min_throughput_bits_per_hz}
