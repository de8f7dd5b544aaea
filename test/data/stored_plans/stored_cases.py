"""The cases of the stored-plan test: a scenario, a method, and (for a re-plan) a warm, pinned start."""
from __future__ import annotations

import platform
import re
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
MACHINES = HERE / "machines"  # machines/<machine_key()>/<case>.json: the plans as made on that machine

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


def machine_key() -> str:
    """What a plan's last bits depend on besides the code and the pinned libraries (``constraints.txt``): the CPU
    (vendor, family, model) and the SIMD targets numpy dispatches to on it. The same code plans the same loops on
    another CPU only to about 1e-4 relative (measured: the stored plans of an earlier machine against an AMD EPYC
    family 26: SCP trajectories 2 mm apart, NLP ones in the last bits), through numpy's and OpenBLAS's
    CPU-specific kernels."""
    fields = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key = key.strip()
            if key in ("vendor_id", "cpu family", "model", "CPU implementer", "CPU part") and key not in fields:
                fields[key] = value.strip()
    except OSError:
        pass
    cpu = "-".join(fields.values()) or platform.processor() or "unknown"
    try:
        from numpy._core import _multiarray_umath as umath
        simd = [t for t in umath.__cpu_dispatch__ if umath.__cpu_features__.get(t)]
    except (ImportError, AttributeError):
        simd = []
    key = "-".join([platform.machine(), cpu] + simd[-1:])
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", key).lower()
