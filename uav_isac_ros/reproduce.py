"""Reproduce Section V of the seed: every figure, the numbers behind it, and checked claims.

    python -m uav_isac_ros.reproduce --output docs [--quick] [--workers 2] [--scenario config/paper.yaml]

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
"""
from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import json
import math
import os
import platform
import subprocess
import sys
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Optional, Sequence

import numpy as np

from .scenario import Scenario, load_scenario

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_SCENARIO = REPO_ROOT / "config" / "paper.yaml"
METHOD_ORDER = ("paper", "default", "taylor-adaptive", "taylor-fixed")
LABELS = {
    "paper": "proposed (paper)",
    "default": "project default",
    "taylor-adaptive": "Adj gradient descend (taylor-adaptive)",
    "taylor-fixed": "Fix gradient descend (taylor-fixed)",
}
STYLES = {
    "paper": dict(color="tab:red", marker="o", ls="-"),
    "default": dict(color="black", marker="s", ls="--"),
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
    time_limit_s: dict = field(default_factory=lambda: {"paper": 900.0, "default": 300.0,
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
            time_limit_s={"paper": 6.0, "default": 6.0, "taylor-adaptive": 6.0, "taylor-fixed": 6.0},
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


# ---------------------------------------------------------------------------------------------------
# jobs (run in worker processes; plain dicts in and out)
# ---------------------------------------------------------------------------------------------------
def plan_job(name: str, scenario: dict, method: str, dense_audit_samples: int) -> dict:
    return {"kind": "plan", "name": name, "scenario": scenario, "method": method,
            "dense_audit_samples": dense_audit_samples, "cost": 60.0 if method == "paper" else 8.0}


def _run_job(job: dict) -> dict:
    """Worker entry point: one independent unit of work."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # solver accuracy warnings would break the progress bar
        out = {"plan": _plan, "reference": _reference, "miss": _miss}[job["kind"]](job)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _plan(job: dict) -> dict:
    from .reference_targets import RegionAudit
    from .scp import plan

    sc = Scenario.from_dict(job["scenario"])
    res = plan(sc, method=job["method"])
    recs = [r.to_dict() for r in res.iterations]
    its = [r for r in res.iterations if r.phase == "scp" and r.accepted]
    vals = [r.min_throughput_bits_per_hz for r in its]
    decreases = [(b - a) for a, b in zip(vals, vals[1:]) if b < a - 1e-9 * max(1.0, abs(a))]
    last = res.iterations[-1] if res.iterations else None
    out = {
        "method": job["method"], "status": res.status, "reason": res.reason, "feasible": res.feasible,
        "elapsed_s": res.elapsed_s, "iterations": res.scp_iterations, "records": recs,
        "objective_decreases": len(decreases), "accepted_iterations": len(its),
        "stop_note": last.note if last is not None else "",
        "interrupted": bool(last is not None and "interrupted" in last.note),
        "rejected_max_crb_m2": res.rejected_max_crb_m2,
        "randomized_reference_size": int(res.iterations[0].reference_targets) if res.iterations else 0,
        "reference_targets_m": res.reference_targets_m.tolist(),
        "repaired_iterations": sum(1 for r in res.iterations if "re-solved" in r.note),
        "crb_max_m2": sc.crb_max_m2,
    }
    if res.feasible:
        from .model import Model

        model = Model.from_scenario(sc)
        dense = RegionAudit(sc.region, target_samples=job["dense_audit_samples"]).worst(model, res.xy_m, refine_above_m2=0.0)
        out.update({
            "min_throughput_bits_per_hz": res.min_throughput_bits_per_hz,
            "throughput_bits_per_hz": res.throughput_bits_per_hz.tolist(),
            "max_crb_m2": res.max_crb_m2, "dense_max_crb_m2": dense.max_crb_m2,
            "per_slot_max_crb_m2": res.per_slot_max_crb_m2.tolist(),
            "xy_m": res.xy_m.tolist(), "schedule": res.schedule.tolist(),
            "omega_slack_m": float(-res.omega.max_violation_m(res.xy_m).max()),
            "min_step_over_limit": float(model.step_lengths_m(res.xy_m).min() / model.max_step_m),
        })
        if (job["method"].startswith("taylor") and last is not None and not last.accepted
                and "final check refused" not in res.reason):
            # (when the final check returned an earlier iterate there is no refused step to re-derive)
            out["refused_step"] = _refused_step(sc, res)
    return out


def _refused_step(sc: Scenario, res) -> dict:
    """Re-derive the benchmark's last (refused) step from its final iterate, checked over the whole region.

    The Taylor iteration is deterministic given the local point, its shares and F
    (the benchmarks never change F after the feasibility phase), so solving the
    same linearised problem again gives the step the scheme refused. Nothing here
    is returned as a plan; it only measures by how much the refused step violates.
    """
    from .baselines import ADAPTIVE_STEPS, FIXED_STEP, taylor_step
    from .context import PlanContext
    from .verify import exact_check

    ctx = PlanContext(sc)
    ctx.reference_m = np.asarray(res.reference_targets_m, float).reshape(-1, 2).copy()
    cur = ctx.iterate(res.xy_m, res.schedule, False)
    xy_s, a_s, status, _ = taylor_step(ctx, cur)
    if xy_s is None:
        return {"solver_status": status, "steps": []}
    steps = []
    for alpha in (ADAPTIVE_STEPS if res.method == "taylor-adaptive" else (FIXED_STEP,)):
        xy = cur.xy_m + alpha * (xy_s - cur.xy_m)
        a = cur.local_schedule + alpha * (a_s - cur.local_schedule)
        chk = exact_check(ctx.model, ctx.audit, xy)
        steps.append({"alpha": alpha, "passes_exact_check": chk.ok, "max_crb_m2": chk.worst.max_crb_m2,
                      "per_slot_max_crb_m2": chk.worst.per_slot_crb_m2.tolist(),
                      "min_throughput_bits_per_hz": float(ctx.model.throughput_bits_per_hz(xy, a, ctx.users_m).min())})
    return {"solver_status": status, "steps": steps}


def _reference(job: dict) -> dict:
    """The seed's randomized F for one scenario and seed."""
    from .deployment import Omega
    from .model import Model
    from .reference_targets import paper_reference_targets

    sc = Scenario.from_dict(job["scenario"])
    model = Model.from_scenario(sc)
    omega = Omega.of(sc.region, model.detection_radius_m)
    f = paper_reference_targets(model, sc.region, omega, np.random.default_rng(job["seed"]))
    return {"reference_targets_m": f.tolist(), "size": int(f.shape[0])}


def _whole_region_max(model, audit, xy_m: np.ndarray, xi: float) -> tuple[float, bool]:
    """(max CRB over D, refined?) with the verdict rule of the core's exact check.

    A grid value above xi already proves a violation (the value is then a lower
    estimate of the maximum); otherwise the grid maxima within 10 % of xi are
    refined by pattern search, as ``verify.exact_check`` does.
    """
    from .crb import crb_m2

    grid = float(np.nanmax(crb_m2(model, xy_m, audit.samples_m)))
    if grid > xi:
        return grid, False
    return audit.worst(model, xy_m, refine_above_m2=0.9 * xi).max_crb_m2, True


MISS_SETS = ("randomized", "loop_check", "final_check", "certified")


def _miss(job: dict) -> dict:
    """How often does a certificate accept a random feasible trajectory that violates the CRB somewhere in D?

    Trajectories meet the speed limit and stay in Omega (``random_trajectories``).
    Three certificates are compared on the same trajectories:

    * ``randomized``: ``Phi <= xi`` for every start slot at every point of the seed's randomized F;
    * ``loop_check``: the whole-region check with partial refinement (only grid maxima within 10 % of
      xi refined), the core's in-iteration rule until commit 9d90f0b, which this experiment showed
      to miss narrow CRB ridges; kept as the measurement behind that change;
    * ``final_check``: the core's check (``verify.exact_check``: every slot's maxima refined), which
      every accepted and every published trajectory passes;
    * ``certified``: the certified F of a ``default`` plan used alone like the randomized F.

    The truth is a grid value above xi on the core's grid (a proven violation;
    the value is a lower estimate of the maximum), else the maximum over a 16x
    denser grid with every slot's maxima refined.
    """
    from .crb import crb_m2
    from .deployment import Omega
    from .model import Model
    from .reference_targets import RegionAudit, paper_reference_targets, random_trajectories

    sc = Scenario.from_dict(job["scenario"])
    xi = sc.crb_max_m2
    model = Model.from_scenario(sc)
    omega = Omega.of(sc.region, model.detection_radius_m)
    audit = RegionAudit(sc.region)
    truth = RegionAudit(sc.region, target_samples=job["truth_samples"])
    f_sets = {"randomized": paper_reference_targets(model, sc.region, omega, np.random.default_rng(job["seed"])),
              "certified": np.asarray(job["certified_reference_m"], float).reshape(-1, 2)}
    trajs = random_trajectories(model, omega, np.random.default_rng(10_000 + job["seed"]), job["count"])
    stats = {k: {"reference_size": int(f_sets[k].shape[0]) if k in f_sets else None, "drawn": int(trajs.shape[0]),
                 "accepted": 0, "violate_region": 0, "max_crb_m2": None, "crb_of_violators_m2": []} for k in MISS_SETS}
    for q in trajs:
        grid_max = float(np.nanmax(crb_m2(model, q, audit.samples_m)))
        ok = {k: not (f.shape[0] and np.nanmax(crb_m2(model, q, f)) > xi) for k, f in f_sets.items()}
        ok["loop_check"] = grid_max <= xi and audit.worst(model, q, refine_above_m2=0.9 * xi).max_crb_m2 <= xi
        # refining more candidates can only raise the maximum, so the final check implies the loop check
        ok["final_check"] = ok["loop_check"] and audit.worst(model, q, refine_above_m2=0.0).max_crb_m2 <= xi
        if not any(ok.values()):
            continue
        true_max = grid_max if grid_max > xi else truth.worst(model, q, refine_above_m2=0.0).max_crb_m2
        for k in MISS_SETS:
            if not ok[k]:
                continue
            st = stats[k]
            st["accepted"] += 1
            if true_max > xi:
                st["violate_region"] += 1
                st["crb_of_violators_m2"].append(true_max)
                st["max_crb_m2"] = max(st["max_crb_m2"] or 0.0, true_max)
    return {"xi": xi, "seed": job["seed"], "stats": stats, "randomized_reference_m": f_sets["randomized"].tolist()}


# ---------------------------------------------------------------------------------------------------
# running jobs in parallel with a progress bar
# ---------------------------------------------------------------------------------------------------
class ProgressBar:
    """A one-line text progress bar on stderr (a line per update when stderr is not a terminal).

    The bar counts jobs; the time left is estimated from the jobs' expected costs
    (``total_cost``), since the long runs go first.
    """

    def __init__(self, total: int, enabled: bool = True, stream=None, width: int = 28, total_cost: Optional[float] = None):
        self.total, self.done, self.enabled, self.width = total, 0, enabled, width
        self.total_cost = float(total_cost) if total_cost else float(total)
        self.done_cost = 0.0
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()

    def update(self, label: str, cost: float = 1.0) -> None:
        self.done += 1
        self.done_cost += cost
        if not self.enabled:
            return
        frac = self.done / max(self.total, 1)
        fill = int(round(self.width * frac))
        el = time.perf_counter() - self.t0
        cfrac = min(self.done_cost / max(self.total_cost, 1e-9), 1.0)
        eta = el / cfrac - el if cfrac > 0 else 0.0
        line = (f"[{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total} {100 * frac:3.0f}% "
                f"{_hms(el)} elapsed, ~{_hms(eta)} left | {label}")
        if self.tty:
            self.stream.write("\r" + line[:160].ljust(160) + ("\n" if self.done >= self.total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600:d}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60:d}:{s % 60:02d}"


def _job_label(job: dict, out: dict) -> str:
    tail = f"{out.get('wall_time_s', 0.0):.1f} s"
    if job["kind"] == "plan":
        return f"{job['name']} {job['method']}: {out['status']} ({tail})"
    return f"{job['kind']} {job.get('name', '')} seed {job.get('seed', '')} ({tail})"


def run_jobs(jobs: list[dict], workers: int, follow_up: Optional[Callable[[dict, dict], list[dict]]] = None,
             expected_follow_ups: int = 0, progress: bool = True) -> list[tuple[dict, dict]]:
    """Run independent jobs (longest first) on ``workers`` processes; ``follow_up`` may add jobs as results arrive."""
    follow_cost = 30.0 * expected_follow_ups
    bar = ProgressBar(len(jobs) + expected_follow_ups, enabled=progress,
                      total_cost=sum(j.get("cost", 1.0) for j in jobs) + follow_cost)
    pending = sorted(jobs, key=lambda j: -j.get("cost", 1.0))
    done: list[tuple[dict, dict]] = []
    if workers <= 1:
        while pending:
            job = pending.pop(0)
            out = _run_job(job)
            done.append((job, out))
            bar.update(_job_label(job, out), job.get("cost", 1.0))
            if follow_up:
                pending.extend(follow_up(job, out))
        return done
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")  # one BLAS thread per worker: the workers already use every core
    import multiprocessing as mp

    fn = importlib.import_module("uav_isac_ros.reproduce")._run_job  # picklable by its module name, even under -m
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
        futures = {ex.submit(fn, j): j for j in pending}
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for fut in finished:
                job = futures.pop(fut)
                out = fut.result()
                done.append((job, out))
                bar.update(_job_label(job, out), job.get("cost", 1.0))
                for nj in (follow_up(job, out) if follow_up else []):
                    futures[ex.submit(fn, nj)] = nj
    return done


# ---------------------------------------------------------------------------------------------------
# the experiments: jobs, then assembly of their numbers
# ---------------------------------------------------------------------------------------------------
def _key(xi: float, radius: float) -> str:
    return f"xi={xi:g},r={radius:g}"


def detection_scenarios(settings: Settings, base: Scenario) -> dict[float, dict]:
    """Two disjoint discs; the echo-SNR threshold is the one that gives d0_bar = 250 m at 20 dBm."""
    from .model import Model

    xi_d = Model.from_scenario(base).detection_snr_threshold  # the reference scenario's threshold (its d0_bar at its P)
    regions = [{"circle": {"center": [cx, cy], "radius": r}} for cx, cy, r in settings.detection_discs]
    out = {}
    for p in settings.detection_powers_dbm:
        sc = base.with_updates(transmit_power_dbm=p, sensing_regions=regions, detection_snr_db=10.0 * math.log10(xi_d))
        out[p] = sc.to_dict()
    return out


def build_jobs(settings: Settings, base: Scenario) -> tuple[list[dict], dict]:
    """All independent jobs of the reproduction; returns (jobs, plan index: name -> scenario dict)."""
    jobs: list[dict] = []
    r0 = reference_radius(base)
    xi0 = base.crb_max_m2
    plans: dict[str, dict] = {}

    def add_plan(name: str, sc: Scenario | dict, methods: Iterable[str]) -> None:
        scd = sc.to_dict() if isinstance(sc, Scenario) else dict(sc)
        for m in methods:
            if (name, m) in plans:
                continue
            scd_m = dict(scd, time_limit_s=settings.time_limit_s[m])
            plans[(name, m)] = scd_m
            jobs.append(plan_job(name, scd_m, m, settings.dense_audit_samples))

    for xi in settings.xi_sweep:
        add_plan(_key(xi, r0), base.with_updates(crb_max_m2=xi), METHOD_ORDER)
    for r in settings.radius_sweep:
        add_plan(_key(xi0, r), base.with_updates(sensing_regions=disc(r)), METHOD_ORDER)
    add_plan(_key(DETECTION_ONLY_XI, r0), base.with_updates(crb_max_m2=DETECTION_ONLY_XI), ("paper", "default"))
    add_plan(SPEED_ONLY, base.with_updates(crb_max_m2=DETECTION_ONLY_XI, detection_radius_m=SPEED_ONLY_D0_M), ("paper", "default"))
    det = detection_scenarios(settings, base)
    for p in settings.detection_powers_dbm:
        add_plan(f"detection,P={p:g}", det[p], ("default",))
        jobs.append({"kind": "reference", "name": f"detection,P={p:g}", "scenario": det[p], "seed": 0, "cost": 3.0})
    for xi in settings.xi_sweep:
        sc = base.with_updates(crb_max_m2=xi).to_dict()
        for seed in range(settings.reference_seeds):
            jobs.append({"kind": "reference", "name": f"crb_st,xi={xi:g}", "scenario": sc, "seed": seed, "xi": xi, "cost": 2.0})
    return jobs, plans


def miss_follow_up(settings: Settings, base: Scenario) -> tuple[Callable[[dict, dict], list[dict]], int]:
    """Miss-rate jobs start when the ``default`` plan that gives their certified F has finished."""
    r0 = reference_radius(base)
    wanted = {_key(xi, r0): xi for xi in settings.miss_xis}

    def follow(job: dict, out: dict) -> list[dict]:
        if job["kind"] != "plan" or job["method"] != "default" or job["name"] not in wanted:
            return []
        xi = wanted[job["name"]]
        sc = base.with_updates(crb_max_m2=xi).to_dict()
        return [{"kind": "miss", "name": f"xi={xi:g}", "scenario": sc, "seed": s, "count": settings.miss_trajectories,
                 "certified_reference_m": out["reference_targets_m"], "truth_samples": settings.truth_samples, "cost": 30.0}
                for s in range(settings.miss_seeds)]

    return follow, len(wanted) * settings.miss_seeds


RUN_FIELDS = ("method", "status", "reason", "min_throughput_bits_per_hz", "max_crb_m2", "dense_max_crb_m2", "iterations",
              "wall_time_s", "elapsed_s", "stop_note", "interrupted", "rejected_max_crb_m2", "objective_decreases",
              "accepted_iterations", "randomized_reference_size", "repaired_iterations")


def run_row(out: dict, **extra) -> dict:
    """The per-scheme, per-sweep-point record of results.json."""
    row = dict(extra)
    for k in RUN_FIELDS:
        row[k] = out.get(k)
    row["reference_size"] = len(out.get("reference_targets_m", []))
    row["omega_slack_m"] = out.get("omega_slack_m")  # distance of the slot closest to Omega's boundary [m]
    row["min_step_over_limit"] = out.get("min_step_over_limit")  # shortest step / (delta V): 1 = every step at the speed limit
    return row


def assemble(settings: Settings, base: Scenario, done: list[tuple[dict, dict]]) -> dict:
    """Turn the finished jobs into one entry per experiment."""
    from .deployment import Omega
    from .model import Model
    from .regions import polygon_area

    plans = {(j["name"], j["method"]): o for j, o in done if j["kind"] == "plan"}
    refs = [(j, o) for j, o in done if j["kind"] == "reference"]
    misses = [o for j, o in done if j["kind"] == "miss"]
    r0, xi0 = reference_radius(base), base.crb_max_m2
    get = lambda xi, r, m: plans.get((_key(xi, r), m))  # noqa: E731
    exp: dict[str, Any] = {}

    # 1. detection_st
    det = detection_scenarios(settings, base)
    entries = []
    for p in settings.detection_powers_dbm:
        sc = Scenario.from_dict(det[p])
        model = Model.from_scenario(sc)
        omega = Omega.of(sc.region, model.detection_radius_m)
        bnd = omega.boundary_polygon(360)
        rnd = next(o for j, o in refs if j["name"] == f"detection,P={p:g}")
        pl = plans[(f"detection,P={p:g}", "default")]
        entries.append({"transmit_power_dbm": p, "detection_radius_m": model.detection_radius_m,
                        "omega_area_m2": abs(polygon_area(bnd)), "omega_hull_area_m2": _hull_area(bnd),
                        "omega_boundary_m": bnd.tolist(), "randomized_reference_m": rnd["reference_targets_m"],
                        "certified_reference_m": pl["reference_targets_m"], "plan": run_row(pl)})
    exp["detection_st"] = {"inputs": {"sensing_regions": det[settings.detection_powers_dbm[0]]["sensing_regions"],
                                      "detection_snr_db": det[settings.detection_powers_dbm[0]]["detection_snr_db"],
                                      "transmit_power_dbm": list(settings.detection_powers_dbm), "crb_max_m2": xi0,
                                      "note": "echo-SNR threshold xi_d fixed at the value that gives d0_bar = "
                                              f"{Model.from_scenario(base).detection_radius_m:g} m at "
                                              f"{base.transmit_power_dbm:g} dBm; F randomized with seed 0, certified F "
                                              "from a `default` plan"},
                           "powers": entries}

    # 2. crb_st
    pts = []
    for xi in settings.xi_sweep:
        sizes = [o["size"] for j, o in sorted(((j, o) for j, o in refs if j.get("xi") == xi and j["name"].startswith("crb_st")),
                                              key=lambda t: t[0]["seed"])]
        d, pa = get(xi, r0, "default"), get(xi, r0, "paper")
        pts.append({"crb_max_m2": xi, "randomized_sizes": sizes, "randomized_mean": float(np.mean(sizes)),
                    "certified_size": len(d["reference_targets_m"]) if d else None,
                    "paper_final_size": len(pa["reference_targets_m"]) if pa else None})
    insets = {}
    for xi in settings.inset_xis:
        rnd = next(o for j, o in refs if j.get("xi") == xi and j["seed"] == 0 and j["name"].startswith("crb_st"))
        insets[f"{xi:g}"] = {"randomized_reference_m": rnd["reference_targets_m"],
                             "certified_reference_m": get(xi, r0, "default")["reference_targets_m"]}
    exp["crb_st"] = {"inputs": {"crb_max_m2": list(settings.xi_sweep), "seeds": settings.reference_seeds,
                                "sensing_regions": base.to_dict()["sensing_regions"]},
                     "points": pts, "insets": insets}

    # 3-6. from the xi sweep
    def runs_at(xis):
        return {f"{xi:g}": {m: get(xi, r0, m) for m in METHOD_ORDER if get(xi, r0, m)} for xi in xis}

    conv = runs_at(settings.convergence_xis)
    exp["convergence"] = {"inputs": {"crb_max_m2": list(settings.convergence_xis), "methods": list(METHOD_ORDER)},
                          "runs": {xi: {m: dict(run_row(o), records=[r for r in o["records"] if r["phase"] != "feasibility"])
                                        for m, o in ms.items()} for xi, ms in conv.items()}}
    exp["optimized_crb"] = {"inputs": {"crb_max_m2": list(settings.convergence_xis), "methods": list(METHOD_ORDER)},
                            "runs": {xi: {m: dict(run_row(o), per_slot_max_crb_m2=o.get("per_slot_max_crb_m2"),
                                                  refused_step=o.get("refused_step"))
                                          for m, o in ms.items()} for xi, ms in conv.items()}}
    rows = []
    for xi in settings.xi_sweep:
        for m in METHOD_ORDER:
            o = get(xi, r0, m)
            rows.append(run_row(o, crb_max_m2=xi, radius_m=r0))
    det_only = {m: run_row(get(DETECTION_ONLY_XI, r0, m), crb_max_m2=DETECTION_ONLY_XI, radius_m=r0) for m in ("paper", "default")}
    exp["crb_value"] = {"inputs": {"crb_max_m2": list(settings.xi_sweep), "radius_m": r0, "methods": list(METHOD_ORDER),
                                   "detection_only_crb_max_m2": DETECTION_ONLY_XI},
                        "runs": rows, "detection_only": det_only}
    traj = runs_at(settings.trajectory_xis)
    omega0 = Omega.of(base.region, Model.from_scenario(base).detection_radius_m)
    exp["trajectory"] = {"inputs": {"crb_max_m2": list(settings.trajectory_xis), "users_m": base.users_m.tolist(),
                                    "sensing_regions": base.to_dict()["sensing_regions"]},
                         "omega_boundary_m": omega0.boundary_polygon(360).tolist(),
                         "runs": {xi: {m: dict(run_row(o), xy_m=o.get("xy_m"), schedule=o.get("schedule"),
                                               mean_distance_to_region_center_m=_mean_dist(o.get("xy_m"), base))
                                       for m, o in ms.items()} for xi, ms in traj.items()}}
    rows = []
    for r in settings.radius_sweep:
        for m in METHOD_ORDER:
            rows.append(run_row(get(xi0, r, m), crb_max_m2=xi0, radius_m=r))
    exp["targeted_region_value"] = {"inputs": {"radius_m": list(settings.radius_sweep), "crb_max_m2": xi0,
                                               "methods": list(METHOD_ORDER)}, "runs": rows}

    # beyond the paper
    miss_rows = []
    for xi in settings.miss_xis:
        sel = sorted((o for o in misses if o["xi"] == xi), key=lambda o: o["seed"])
        agg = {}
        for k in MISS_SETS:
            st = [o["stats"][k] for o in sel]
            viol = [v for q in st for v in q["crb_of_violators_m2"]]
            agg[k] = {"reference_sizes": [q["reference_size"] for q in st], "drawn": sum(q["drawn"] for q in st),
                      "accepted": sum(q["accepted"] for q in st), "violate_region": sum(q["violate_region"] for q in st),
                      "max_crb_m2": max(viol) if viol else None,
                      "median_crb_of_violators_m2": float(np.median(viol)) if viol else None}
        miss_rows.append({"crb_max_m2": xi, **agg})
    exp["reference_miss"] = {"inputs": {"crb_max_m2": list(settings.miss_xis), "seeds": settings.miss_seeds,
                                        "trajectories_per_seed": settings.miss_trajectories,
                                        "truth_samples": settings.truth_samples},
                             "points": miss_rows}
    exp["speed_only"] = {"inputs": {"crb_max_m2": DETECTION_ONLY_XI, "detection_radius_m": SPEED_ONLY_D0_M,
                                    "note": "neither the CRB nor detection can bind: only the speed limit"},
                         "runs": {m: run_row(o) for m in ("paper", "default") if (o := plans.get((SPEED_ONLY, m)))}}
    all_runs = [dict(run_row(o), name=j["name"], crb_max_m2=j["scenario"]["crb_max_m2"]) for j, o in done if j["kind"] == "plan"]
    all_runs.sort(key=lambda r: (r["name"], METHOD_ORDER.index(r["method"])))
    return {"experiments": exp, "all_runs": all_runs}


def _hull_area(pts: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    return float(ConvexHull(np.asarray(pts)).volume)


def _mean_dist(xy: Optional[list], sc: Scenario) -> Optional[float]:
    if xy is None:
        return None
    c = np.asarray(sc.region.circles[0].center_m)
    return float(np.linalg.norm(np.asarray(xy) - c, axis=1).mean())


# ---------------------------------------------------------------------------------------------------
# claims
# ---------------------------------------------------------------------------------------------------
CLAIM_IDS = ("monotone_objective", "whole_region_feasible", "benchmarks_stop_early", "benchmarks_exceed", "adj_vs_fix",
             "grows_with_xi", "saturates", "saturation_cause", "falls_with_region", "beats_benchmarks_xi",
             "beats_benchmarks_region", "benchmarks_sensitive_region", "trajectory_shift", "omega_convex_grows",
             "reference_count", "reference_boundary", "randomized_reference_misses", "certified_check_misses",
             "paper_fixed_reference", "published_never_violate", "default_vs_paper")


def _fmt(v: Optional[float], nd: int = 2) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def _thr(row: Optional[dict]) -> float:
    v = row.get("min_throughput_bits_per_hz") if row else None
    return float("nan") if v is None else float(v)


def _sweep(runs: list[dict], key: str, method: str) -> list[tuple[float, float]]:
    return [(r[key], _thr(r)) for r in runs if r["method"] == method]


def _monotone(series: list[tuple[float, float]], increasing: bool) -> tuple[bool, float, str]:
    """(holds within MONOTONE_TOL, worst relative step against the trend, where)."""
    worst, where = 0.0, ""
    for (x0, y0), (x1, y1) in zip(series, series[1:]):
        if not (math.isfinite(y0) and math.isfinite(y1)):
            return False, float("nan"), f"no feasible plan at {x0:g} or {x1:g}"
        rel = (y1 - y0) / abs(y0) if increasing else (y0 - y1) / abs(y0)
        if rel < worst:
            worst, where = rel, f"{x0:g} -> {x1:g}: {y0:.2f} -> {y1:.2f}"
    return worst >= -MONOTONE_TOL, worst, where


def _dominance(runs: list[dict], key: str, proposed: str = "paper") -> tuple[int, int, list[str]]:
    pts = sorted({r[key] for r in runs})
    ok, short = 0, []
    for x in pts:
        at = {r["method"]: _thr(r) for r in runs if r[key] == x}
        bench = [at[m] for m in ("taylor-adaptive", "taylor-fixed") if m in at and math.isfinite(at[m])]
        best_b = max(bench) if bench else float("nan")
        p = at.get(proposed, float("nan"))
        if math.isfinite(p) and (not math.isfinite(best_b) or p >= best_b):
            ok += 1
        else:
            who = max(("taylor-adaptive", "taylor-fixed"), key=lambda m: at[m] if math.isfinite(at.get(m, math.nan)) else -math.inf)
            short.append(f"{x:g}: {p:.2f} vs {who} {best_b:.2f} ({100 * (p - best_b) / best_b:+.2f} %)")
    return ok, len(pts), short


def evaluate_claims(data: dict, settings: Settings) -> list[dict]:
    """One row per claim of the issue (and of Section V): the claim, what was measured, whether it holds."""
    exp = data["experiments"]
    xi_runs, r_runs = exp["crb_value"]["runs"], exp["targeted_region_value"]["runs"]
    allr = data["all_runs"]
    rows: list[dict] = []

    def add(cid: str, claim: str, measured: str, holds: Optional[bool]) -> None:
        rows.append({"id": cid, "claim": claim, "measured": measured, "holds": holds})

    # objective never decreases
    pr = [r for r in allr if r["method"] == "paper"]
    dr = [r for r in allr if r["method"] == "default"]
    dec_p = sum(r["objective_decreases"] or 0 for r in pr)
    dec_d = sum(r["objective_decreases"] or 0 for r in dr)
    add("monotone_objective", "The proposed scheme's objective never decreases over iterations.",
        f"{dec_p} decreases in {sum(r['accepted_iterations'] or 0 for r in pr)} accepted iterations of {len(pr)} `paper` runs "
        f"(all experiments); `default`: {dec_d} in {sum(r['accepted_iterations'] or 0 for r in dr)} of {len(dr)} runs.",
        dec_p == 0)
    # whole region feasible
    fp = [r for r in pr if r["max_crb_m2"] is not None]
    ratio = lambda r: max(r["max_crb_m2"], r["dense_max_crb_m2"] or 0.0) / _xi_of(r)  # noqa: E731
    worst = max(fp, key=ratio) if fp else None
    add("whole_region_feasible", "The proposed scheme's final trajectories never exceed xi_l anywhere in the region "
        "(whole-region check, every start slot).",
        (f"largest whole-region max CRB / xi_l over {len(fp)} feasible `paper` plans: {ratio(worst):.5f} "
         f"({worst['name']}; core check {worst['max_crb_m2']:.4f} m^2, 4x denser re-audit {worst['dense_max_crb_m2']:.4f} m^2); "
         f"{len(pr) - len(fp)} runs without a plan.") if worst else "no feasible `paper` plan",
        bool(worst) and ratio(worst) <= 1.0 + 1e-9)
    # benchmarks stop early
    cx = settings.convergence_xis
    conv = exp["convergence"]["runs"]
    parts, ok = [], True
    for xi in cx:
        c = conv[f"{xi:g}"]
        p_it = c["paper"]["iterations"] if "paper" in c else None
        for m in ("taylor-adaptive", "taylor-fixed"):
            if m not in c:
                continue
            r = c[m]
            early = bool(r["interrupted"]) or (p_it is not None and r["iterations"] < p_it)
            ok &= early
            parts.append(f"xi={xi:g} {m}: {r['iterations']} it, {'interrupted' if r['interrupted'] else 'stopped: ' + (r['stop_note'] or r['status'])}"
                         f" (paper: {p_it} it)")
    bench = [r for r in allr if r["method"].startswith("taylor")]
    n_int = sum(1 for r in bench if r["interrupted"])
    add("benchmarks_stop_early", "The Taylor benchmarks stop early (iterations interrupted because the step fails the "
        "exact check).", "; ".join(parts) + f". Over all sweeps {n_int}/{len(bench)} benchmark runs end interrupted.", ok)
    # benchmarks exceed
    parts, ok = [], True
    for xi in cx:
        for m in ("taylor-adaptive", "taylor-fixed"):
            r = exp["optimized_crb"]["runs"][f"{xi:g}"].get(m)
            if r is None:
                continue
            rej = r["rejected_max_crb_m2"]
            ok &= rej is not None and rej > xi
            steps = [st for st in ((r.get("refused_step") or {}).get("steps") or []) if not st["passes_exact_check"]]
            at_stop = ""
            if steps:
                lo_s = min(steps, key=lambda st: st["alpha"])
                at_stop = f"refused step at the stop (alpha = {lo_s['alpha']:g}) {_excess(lo_s['max_crb_m2'], xi)}; "
            parts.append(f"xi={xi:g} {m}: {at_stop}largest refused over the run {_excess(rej, xi)}; "
                         f"accepted trajectory {_fmt(r['max_crb_m2'], 3)} m^2")
    over = [(r["rejected_max_crb_m2"] / _xi_of(r), r) for r in bench if r["rejected_max_crb_m2"] and r["rejected_max_crb_m2"] > _xi_of(r)]
    tail = ""
    if over:
        top = max(over, key=lambda t: t[0])
        tail = (f". Over all sweeps {len(over)}/{len(bench)} benchmark runs refused a step above xi_l (median "
                f"{np.median([t[0] for t in over]):.2f}x xi_l, largest {top[0]:.3g}x: {top[1]['name']} {top[1]['method']})")
    add("benchmarks_exceed", "The Taylor benchmarks' steps exceed xi_l at some slot; by how much, over the whole region "
        "(the accepted trajectories never do: the core refuses such a step).", "; ".join(parts) + tail, ok)
    # Adj vs Fix
    parts, ok = [], True
    for xi in cx:
        c = conv[f"{xi:g}"]
        a, f = c.get("taylor-adaptive"), c.get("taylor-fixed")
        if a and f:
            faster = a["iterations"] <= f["iterations"]
            worse = _thr(a) <= _thr(f)
            ok &= faster and worse
            parts.append(f"xi={xi:g}: Adj {a['iterations']} it -> {_fmt(_thr(a))}, Fix {f['iterations']} it -> {_fmt(_thr(f))}")
    add("adj_vs_fix", "Adj gradient descend converges in fewer iterations than Fix but ends at a worse objective "
        "(Section V-B).", "; ".join(parts) + " bits/Hz.", ok)
    # grows with xi
    s = _sweep(xi_runs, "crb_max_m2", "paper")
    h, w, where = _monotone(s, increasing=True)
    add("grows_with_xi", f"Min throughput of the proposed scheme grows with xi_l (within {100 * MONOTONE_TOL:g} %).",
        "xi_l -> bits/Hz: " + ", ".join(f"{x:g}: {y:.2f}" for x, y in s)
        + (f"; largest drop {100 * w:.2f} % ({where})" if w < 0 else "; no drop"), h)
    # saturation
    det = exp["crb_value"]["detection_only"]
    d_ref = _thr(det["paper"])
    sat = [(r["crb_max_m2"], r) for r in xi_runs if r["method"] == "paper"]
    sat_xi = None
    for i, (x, r) in enumerate(sat):
        if all(rr["max_crb_m2"] is not None and rr["max_crb_m2"] < 0.99 * xx and rr["status"] == "converged" for xx, rr in sat[i:]):
            sat_xi = x
            break
    if sat_xi is not None and math.isfinite(d_ref):
        tail_runs = [r for x, r in sat if x >= sat_xi]
        ys = [_thr(r) for r in tail_runs]
        spread = max(abs(y - d_ref) / d_ref for y in ys)
        meas = (f"`paper` converges with the CRB slack (whole-region max CRB < 0.99 xi_l) for every xi_l >= {sat_xi:g}; there "
                f"the throughput is {min(ys):.2f}-{max(ys):.2f} bits/Hz, within {100 * spread:.2f} % of its detection-only "
                f"value {d_ref:.2f} (xi_l = {DETECTION_ONLY_XI:g}; `default`: {_thr(det['default']):.2f})")
        hold = spread <= 0.01
    else:
        meas, hold = ("no sweep point from which on `paper` converges with the CRB slack: the CRB binds (or the run did not "
                      "converge) up to the largest xi_l of the sweep"), False
    add("saturates", "Min throughput saturates once the CRB stops binding (large xi_l; within 1 % of the value without "
        "a CRB limit).", meas, hold)
    so = exp["speed_only"]["runs"]
    if sat_xi is not None and so.get("paper") and math.isfinite(d_ref):
        tail_runs = [r for x, r in sat if x >= sat_xi]
        slack_m = min((r["omega_slack_m"] for r in tail_runs if r["omega_slack_m"] is not None), default=float("nan"))
        step = min((r["min_step_over_limit"] for r in tail_runs if r["min_step_over_limit"] is not None), default=float("nan"))
        u_so = _thr(so["paper"])
        gap = (d_ref - u_so) / u_so
        binds = slack_m < 0.5 and gap < -0.001
        add("saturation_cause", "At saturation the detection constraint (Omega) is what binds (Section V-C).",
            f"for xi_l >= {sat_xi:g} the `paper` trajectories stay at least {slack_m:.2f} m inside Omega (0 = on its boundary) "
            f"and every step is at >= {100 * step:.2f} % of the speed limit; without detection (d0_bar = {SPEED_ONLY_D0_M:g} m, "
            f"Omega holds the whole area) `paper` reaches {u_so:.2f} bits/Hz (with detection {d_ref:.2f}, i.e. {100 * gap:+.2f} %; "
            f"`default` {_thr(so.get('default')):.2f}). "
            + ("Detection binds." if binds else "In this scenario the speed limit, not detection, is what binds at saturation."),
            binds)
    else:
        add("saturation_cause", "At saturation the detection constraint (Omega) is what binds (Section V-C).",
            "no saturated sweep point (see the previous row)", None)
    # falls with region
    s = _sweep(r_runs, "radius_m", "paper")
    h, w, where = _monotone(s, increasing=False)
    pr_r = [r for r in r_runs if r["method"] == "paper"]
    om_b = [f"{r['radius_m']:g}" for r in pr_r if r["omega_slack_m"] is not None and r["omega_slack_m"] < 0.5]
    crb_b = [f"{r['radius_m']:g}" for r in pr_r if r["max_crb_m2"] is not None and r["max_crb_m2"] >= 0.99 * r["crb_max_m2"]]
    add("falls_with_region", f"Min throughput of the proposed scheme falls as the sensing region grows (within {100 * MONOTONE_TOL:g} %).",
        "radius m -> bits/Hz: " + ", ".join(f"{x:g}: {y:.2f}" for x, y in s)
        + (f"; largest rise {-100 * w:.2f} % ({where})" if w < 0 else "; no rise")
        + f". Omega binds (a slot within 0.5 m of its boundary) at radius {', '.join(om_b) or 'none'}; the CRB binds "
          f"(>= 0.99 xi_l) at radius {', '.join(crb_b) or 'none'}", h)
    # dominance
    for cid, runs, key, what in (("beats_benchmarks_xi", xi_runs, "crb_max_m2", "xi_l sweep"),
                                 ("beats_benchmarks_region", r_runs, "radius_m", "region-radius sweep")):
        ok_n, n, short = _dominance(runs, key)
        ok_d, _, short_d = _dominance(runs, key, proposed="default")
        add(cid, f"The proposed scheme is at least as good as both benchmarks at every point of the {what} (no tolerance).",
            f"`paper` >= both at {ok_n}/{n} points" + (f"; short at {'; '.join(short)}" if short else "")
            + f". `default` >= both at {ok_d}/{n}" + (f" (short at {'; '.join(short_d)})" if short_d else ""), ok_n == n)
    # benchmarks more sensitive to region size
    drops = {}
    for m in METHOD_ORDER:
        s = _sweep(r_runs, "radius_m", m)
        if s and math.isfinite(s[0][1]) and math.isfinite(s[-1][1]):
            drops[m] = (s[0][1] - s[-1][1]) / s[0][1]
    add("benchmarks_sensitive_region", "The benchmarks are more sensitive to the region size than the proposed scheme "
        "(relative drop from the smallest to the largest radius).",
        ", ".join(f"{m}: {100 * d:.1f} %" for m, d in drops.items()),
        all(drops.get(m, -1.0) >= drops["paper"] for m in ("taylor-adaptive", "taylor-fixed")) if "paper" in drops else None)
    # trajectory shift
    tr = exp["trajectory"]["runs"]
    txs = list(tr)
    if len(txs) >= 2 and "paper" in tr[txs[0]] and "paper" in tr[txs[-1]]:
        d0, d1 = tr[txs[0]]["paper"]["mean_distance_to_region_center_m"], tr[txs[-1]]["paper"]["mean_distance_to_region_center_m"]
        add("trajectory_shift", f"With a stricter CRB (xi_l = {txs[0]}) the proposed trajectory is pulled toward the sensing "
            f"region, compared with xi_l = {txs[-1]}.",
            f"mean distance of the `paper` trajectory to the region centre: {_fmt(d0, 1)} m at xi_l = {txs[0]}, "
            f"{_fmt(d1, 1)} m at xi_l = {txs[-1]}", d0 is not None and d1 is not None and d0 < d1)
    else:
        add("trajectory_shift", "With a stricter CRB the proposed trajectory is pulled toward the sensing region.",
            "no `paper` trajectory at both limits", None)
    # reference count
    pts = exp["crb_st"]["points"]
    rm = [(p["crb_max_m2"], p["randomized_mean"]) for p in pts]
    cs = [(p["crb_max_m2"], p["certified_size"]) for p in pts]
    inc_r, inc_c = _non_increasing([y for _, y in rm]), _non_increasing([y for _, y in cs])
    add("reference_count", "The number of reference targets increases as xi_l decreases (non-increasing in xi_l).",
        "randomized |F| (mean over seeds): " + ", ".join(f"{x:g}: {y:.1f}" for x, y in rm)
        + "; certified |F|: " + ", ".join(f"{x:g}: {y}" for x, y in cs)
        + f". Randomized: {_yes(inc_r).strip('*')}; certified: {_yes(inc_c).strip('*')}.",
        inc_r)
    # Omega
    pw = exp["detection_st"]["powers"]
    conv_ok = all(abs(p["omega_hull_area_m2"] - p["omega_area_m2"]) <= 1e-3 * p["omega_hull_area_m2"] for p in pw)
    grows = all(b["omega_area_m2"] > a["omega_area_m2"] for a, b in zip(pw, pw[1:]))
    add("omega_convex_grows", "For a non-convex D (two disjoint discs) Omega is convex (Lemma 1) and grows with P.",
        "; ".join(f"P = {p['transmit_power_dbm']:g} dBm: d0_bar {p['detection_radius_m']:.1f} m, area {p['omega_area_m2'] / 1e4:.2f} ha "
                  f"(convex hull {p['omega_hull_area_m2'] / 1e4:.2f} ha)" for p in pw), conv_ok and grows)
    # reference boundary (crb_st)
    c0 = exp["crb_st"]["inputs"]["sensing_regions"][0]["circle"]
    circ = (c0["center"], c0["radius"])
    for_b = []
    for k in ("randomized", "certified"):
        pts_all = [p for ins in exp["crb_st"]["insets"].values() for p in ins[f"{k}_reference_m"]]
        if pts_all:
            d = np.linalg.norm(np.asarray(pts_all) - np.asarray(circ[0]), axis=1)
            for_b.append((k, float(np.mean(d >= 0.9 * circ[1])), len(pts_all)))
    share = {k: v for k, v, _ in for_b}
    add("reference_boundary", "Reference targets concentrate near the region boundary, where localization is worst "
        "(share of F in the outer 10 % of the radius, which is 19 % of the disc's area).",
        "; ".join(f"{k} F: {100 * v:.0f} % of {n} points (the insets' xi_l)" for k, v, n in for_b),
        share["certified"] > 0.19 if "certified" in share else None)
    # reference miss
    mp_ = exp["reference_miss"]["points"]

    def miss_text(k: str, skip_empty: bool = False) -> tuple[str, int, int]:
        parts, tv, tp = [], 0, 0
        for p in mp_:
            a = p[k]
            if skip_empty and not any(a["reference_sizes"]):
                parts.append(f"xi={p['crb_max_m2']:g}: F empty")
                continue
            tv += a["violate_region"]
            tp += a["accepted"]
            frac = a["violate_region"] / a["accepted"] if a["accepted"] else float("nan")
            size = f" (|F| {','.join(map(str, a['reference_sizes']))})" if a["reference_sizes"] and a["reference_sizes"][0] is not None else ""
            parts.append(f"xi={p['crb_max_m2']:g}{size}: {a['violate_region']}/{a['accepted']} of {a['drawn']} "
                         f"({_fmt(100 * frac, 1)} %)" + (f", up to {_excess(a['max_crb_m2'], p['crb_max_m2'])}" if a["max_crb_m2"] else ""))
        return "; ".join(parts), tv, tp

    t, tv, tp = miss_text("randomized")
    add("randomized_reference_misses", "Beyond the paper: the seed's randomized F represents the whole region (a random "
        "feasible trajectory that meets the CRB at every point of F meets it everywhere in D).",
        f"violating somewhere in D / accepted by F / drawn: {t}", tp > 0 and tv == 0)
    t, tv, tp = miss_text("final_check")
    t_loop, lv, lp = miss_text("loop_check")
    t2, _, _ = miss_text("certified", skip_empty=True)
    add("certified_check_misses", "Beyond the paper, against the certified procedure: the core's whole-region check "
        "(every slot's maxima refined; every published trajectory passes it) accepts no random trajectory that exceeds xi_l "
        "somewhere in D (16x denser audit).",
        f"violating / accepted by the check / drawn: {t}. Partial refinement (only grid maxima >= 0.9 xi_l refined, the "
        f"core's in-iteration rule until commit 9d90f0b, changed after this measurement) is weaker: {t_loop} (narrow CRB "
        f"ridges between grid points; the final check, which always refined every slot, caught them before anything was "
        f"published). The certified F of a `default` plan used alone, without the check, is no "
        f"certificate either: {t2}.", tp > 0 and tv == 0)
    bad = [r for r in pr if r["rejected_max_crb_m2"] is not None and r["rejected_max_crb_m2"] > _xi_of(r)]
    add("paper_fixed_reference", "Beyond the paper: the seed's algorithm with its randomized F kept fixed would only accept "
        "trajectories that meet xi_l over the whole region.",
        f"{len(bad)}/{len(pr)} `paper` runs produced a (P2) candidate that met every CRB constraint at F but failed the "
        "whole-region check (the core adds the failing points to F and re-solves)" + (": " if bad else "")
        + "; ".join(f"{r['name']}: |F| {r['randomized_reference_size']} -> {r['reference_size']}, {r['repaired_iterations']} "
                    f"re-solved iterations, worst candidate {_excess(r['rejected_max_crb_m2'], _xi_of(r))}" for r in bad),
        not bad)
    feas = [r for r in allr if r["max_crb_m2"] is not None]
    worst_all = max((max(r["max_crb_m2"], r["dense_max_crb_m2"] or 0) / _xi_of(r) for r in feas), default=float("nan"))
    add("published_never_violate", "Beyond the paper: no published trajectory of any method exceeds xi_l anywhere in D "
        "(certified pipeline).", f"{len(feas)} published trajectories, largest whole-region max CRB / xi_l = {worst_all:.5f} "
        "(max of the core check and a 4x denser re-audit)", worst_all <= 1.0 + 1e-9)
    # default vs paper
    both = [(r, next((q for q in allr if q["name"] == r["name"] and q["method"] == "default"), None)) for r in pr]
    both = [(p, d) for p, d in both if d is not None and math.isfinite(_thr(p)) and math.isfinite(_thr(d))]
    wins = sum(1 for p, d in both if _thr(d) >= _thr(p))
    gain = [100 * (_thr(d) - _thr(p)) / _thr(p) for p, d in both]
    tp_, td_ = sum(p["wall_time_s"] for p, _ in both), sum(d["wall_time_s"] for _, d in both)
    add("default_vs_paper", "Beyond the paper: the project's `default` method is at least as good as `paper` at every "
        "sweep point, and faster.",
        f"`default` >= `paper` in {wins}/{len(both)} runs (gain {min(gain, default=0):+.2f} % to {max(gain, default=0):+.2f} %); "
        f"total wall time {td_:.0f} s vs {tp_:.0f} s ({tp_ / max(td_, 1e-9):.1f}x faster)", wins == len(both) and td_ < tp_)
    order = {c: i for i, c in enumerate(CLAIM_IDS)}
    rows.sort(key=lambda r: order[r["id"]])
    return rows


def _excess(v: Optional[float], xi: float) -> str:
    """A CRB against its limit: percent over it when close, a factor when far."""
    if v is None:
        return "none"
    r = v / xi
    return f"{v:.3g} m^2 ({100 * (r - 1):+.1f} % of xi_l)" if r < 2 else f"{v:.3g} m^2 ({r:.3g}x xi_l)"


def _non_increasing(ys: list) -> Optional[bool]:
    if any(y is None for y in ys):
        return None
    return all(b <= a for a, b in zip(ys, ys[1:]))


def _xi_of(row: dict) -> float:
    return float(row["crb_max_m2"])


# ---------------------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------------------
def make_figures(data: dict, base: Scenario, fig_dir: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig_dir.mkdir(parents=True, exist_ok=True)
    exp = data["experiments"]
    paths: dict[str, Path] = {}

    def save(fig, name: str) -> None:
        p = fig_dir / f"{name}.png"
        fig.savefig(p, dpi=120)
        plt.close(fig)
        paths[name] = p

    for name, fn in (("detection_st", _fig_detection), ("crb_st", _fig_crb_st), ("convergence", _fig_convergence),
                     ("optimized_crb", _fig_optimized_crb), ("crb_value", _fig_crb_value), ("trajectory", _fig_trajectory),
                     ("targeted_region_value", _fig_region_value), ("reference_miss", _fig_reference_miss)):
        save(fn(plt, exp[name], base), name)
    return paths


def _draw_discs(ax, plt, regions: list[dict], label: str = "sensing region D") -> None:
    for i, part in enumerate(regions):
        c = part["circle"]
        ax.add_patch(plt.Circle(c["center"], c["radius"], facecolor="tab:orange", alpha=0.3, edgecolor="tab:orange",
                                lw=1.5, label=label if i == 0 else None))


def _fig_detection(plt, e: dict, base: Scenario):
    fig, (ax, axz) = plt.subplots(1, 2, figsize=(13, 6.4), gridspec_kw={"width_ratios": [1.1, 1]})
    _detection_panel(ax, plt, e, legend=True)
    _detection_panel(axz, plt, e, legend=False)
    discs = e["inputs"]["sensing_regions"]
    lo = np.min([[d["circle"]["center"][0] - d["circle"]["radius"], d["circle"]["center"][1] - d["circle"]["radius"]] for d in discs], axis=0)
    hi = np.max([[d["circle"]["center"][0] + d["circle"]["radius"], d["circle"]["center"][1] + d["circle"]["radius"]] for d in discs], axis=0)
    pad = 0.12 * float(np.max(hi - lo))
    axz.set_xlim(lo[0] - pad, hi[0] + pad)
    axz.set_ylim(lo[1] - pad, hi[1] + pad)
    axz.set_title("zoom on D and the reference targets F", fontsize=10)
    ax.set_title("detection_st: deployment region $\\Omega$ for two disjoint sensing discs\n"
                 f"(echo-SNR threshold {e['inputs']['detection_snr_db']:.1f} dB, $\\xi_l$ = {e['inputs']['crb_max_m2']:g} m$^2$)", fontsize=10)
    fig.tight_layout()
    return fig


def _detection_panel(ax, plt, e: dict, legend: bool) -> None:
    fills = ["tab:green", "tab:pink", "tab:purple"]
    for i, p in enumerate(e["powers"]):
        b = np.asarray(p["omega_boundary_m"])
        ax.fill(b[:, 0], b[:, 1], color=fills[i % 3], alpha=0.25 if i == 0 else 0.18, zorder=1 if i == 0 else 0,
                label=f"$\\Omega$ at P = {p['transmit_power_dbm']:g} dBm ($\\bar d_0$ = {p['detection_radius_m']:.0f} m)")
        ax.plot(np.r_[b[:, 0], b[:1, 0]], np.r_[b[:, 1], b[:1, 1]], color=fills[i % 3], lw=1.2)
    _draw_discs(ax, plt, e["inputs"]["sensing_regions"])
    marks = [("k.", 6), ("b+", 7)]
    for i, p in enumerate(e["powers"]):
        f = np.asarray(p["randomized_reference_m"]).reshape(-1, 2)
        mk, ms = marks[i % 2]
        ax.plot(f[:, 0], f[:, 1], mk, ms=ms, label=f"randomized F, P = {p['transmit_power_dbm']:g} dBm ({len(f)})", zorder=4)
        c = np.asarray(p["certified_reference_m"]).reshape(-1, 2)
        if len(c):
            ax.plot(c[:, 0], c[:, 1], "x", color=["tab:red", "tab:blue"][i % 2], ms=7,
                    label=f"certified F, P = {p['transmit_power_dbm']:g} dBm ({len(c)})", zorder=5)
    ax.plot([-200, 200, 200, -200, -200], [-200, -200, 200, 200, -200], color="0.5", lw=0.8, ls=":", label="400 m x 400 m area")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(fontsize=7, loc="upper left")


def _fig_crb_st(plt, e: dict, base: Scenario):
    fig = plt.figure(figsize=(11, 8))
    n_in = len(e["insets"])
    gs = fig.add_gridspec(2, n_in, height_ratios=[1.15, 1])
    ax = fig.add_subplot(gs[0, :])
    xs = [p["crb_max_m2"] for p in e["points"]]
    mean = [p["randomized_mean"] for p in e["points"]]
    lo = [min(p["randomized_sizes"]) for p in e["points"]]
    hi = [max(p["randomized_sizes"]) for p in e["points"]]
    ax.fill_between(xs, lo, hi, color="tab:red", alpha=0.15, label=f"randomized F: range over {e['inputs']['seeds']} seeds")
    ax.plot(xs, mean, "o-", color="tab:red", label="randomized F (seed's procedure): mean")
    ax.plot(xs, [p["certified_size"] for p in e["points"]], "s--", color="black", label="certified F (`default` plan)")
    ax.plot(xs, [p["paper_final_size"] for p in e["points"]], "^:", color="tab:purple",
            label="`paper` plan: randomized F + points added by the whole-region check")
    ax.set_xscale("log")
    ax.set_xticks(xs)
    ax.set_xticklabels([f"{x:g}" for x in xs])
    ax.set_xlabel("CRB limit $\\xi_l$ [m$^2$]")
    ax.set_ylabel("number of reference targets |F|")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("crb_st: reference targets versus $\\xi_l$", fontsize=10)
    circ = base.region.circles[0]
    for i, (xi, ins) in enumerate(e["insets"].items()):
        a = fig.add_subplot(gs[1, i])
        a.add_patch(plt.Circle(circ.center_m, circ.radius_m, facecolor="tab:orange", alpha=0.25, edgecolor="tab:orange"))
        f = np.asarray(ins["randomized_reference_m"]).reshape(-1, 2)
        c = np.asarray(ins["certified_reference_m"]).reshape(-1, 2)
        a.plot(f[:, 0], f[:, 1], "o", color="tab:red", ms=4, label=f"randomized ({len(f)})")
        if len(c):
            a.plot(c[:, 0], c[:, 1], "kx", ms=6, label=f"certified ({len(c)})")
        else:
            a.plot([], [], "kx", label="certified (0)")
        lim = 1.15 * circ.radius_m
        a.set_xlim(circ.center_m[0] - lim, circ.center_m[0] + lim)
        a.set_ylim(circ.center_m[1] - lim, circ.center_m[1] + lim)
        a.set_aspect("equal")
        a.set_title(f"F at $\\xi_l$ = {xi} m$^2$", fontsize=9)
        a.set_xlabel("x [m]", fontsize=8)
        a.tick_params(labelsize=7)
        a.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def _fig_convergence(plt, e: dict, base: Scenario):
    runs = e["runs"]
    fig, axes = plt.subplots(1, len(runs), figsize=(6.2 * len(runs), 4.8), squeeze=False)
    for ax, (xi, ms) in zip(axes[0], runs.items()):
        for m in METHOD_ORDER:
            if m not in ms:
                continue
            # the value the plan returns if it stops at that iteration (default: at the exact LP shares)
            recs = [r for r in ms[m]["records"] if r["accepted"] and r["best_min_throughput_bits_per_hz"] is not None]
            if not recs:
                continue
            y = [r["best_min_throughput_bits_per_hz"] for r in recs]
            x = np.asarray([r["iteration"] for r in recs])
            st = STYLES[m]
            ax.plot(x, y, color=st["color"], ls=st["ls"], marker=st["marker"], ms=4,
                    label=f"{LABELS[m]}: {ms[m]['iterations']} it" + (", interrupted" if ms[m]["interrupted"] else ""))
            if ms[m]["interrupted"]:
                ax.plot(x[-1], y[-1], "X", color=st["color"], ms=11, mec="k")
        ax.set_xlabel("iteration")
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.set_ylabel("min throughput over users [bits/Hz]")
        ax.set_title(f"$\\xi_l$ = {xi} m$^2$", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("convergence: objective after each iteration (X: the next step failed the exact check)", fontsize=10)
    fig.tight_layout()
    return fig


def _fig_optimized_crb(plt, e: dict, base: Scenario):
    runs = e["runs"]
    fig, axes = plt.subplots(1, len(runs), figsize=(6.2 * len(runs), 4.8), squeeze=False)
    for ax, (xi, ms) in zip(axes[0], runs.items()):
        vals = []
        for m in METHOD_ORDER:
            r = ms.get(m)
            if not r or r["per_slot_max_crb_m2"] is None:
                continue
            y = np.asarray(r["per_slot_max_crb_m2"])
            st = STYLES[m]
            ax.plot(np.arange(1, len(y) + 1), y, color=st["color"], ls=st["ls"], marker=st["marker"], ms=4,
                    label=f"{LABELS[m]} (final)")
            vals.extend(y)
            rs = r.get("refused_step")
            if rs and rs["steps"]:
                bad = [s for s in rs["steps"] if not s["passes_exact_check"]]
                if bad:
                    s = min(bad, key=lambda s: s["alpha"])
                    y2 = np.asarray(s["per_slot_max_crb_m2"])
                    ax.plot(np.arange(1, len(y2) + 1), y2, color=st["color"], ls=":", marker=st["marker"], ms=3, mfc="none",
                            label=f"{m}: refused step ($\\alpha$ = {s['alpha']:g})")
                    vals.extend(y2)
        xv = float(xi)
        ax.axhline(xv, color="r", ls="--", lw=1.2, label=f"limit $\\xi_l$ = {xi} m$^2$")
        if vals and max(vals) / max(min(vals), 1e-12) > 30:
            ax.set_yscale("log")
        ax.set_xlabel("start slot m")
        ax.set_ylabel("max CRB over the whole region D [m$^2$]")
        ax.set_title(f"$\\xi_l$ = {xi} m$^2$", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6.5, loc="best")
    fig.suptitle("optimized_crb: whole-region localization CRB per start slot of the final trajectories", fontsize=10)
    fig.tight_layout()
    return fig


def _sweep_plot(ax, runs: list[dict], key: str) -> None:
    for m in METHOD_ORDER:
        rr = [r for r in runs if r["method"] == m]
        x = [r[key] for r in rr]
        y = [_thr(r) for r in rr]
        st = STYLES[m]
        ax.plot(x, y, color=st["color"], ls=st["ls"], marker=st["marker"], ms=5, label=LABELS[m])
        lim = [(a, b) for a, b, r in zip(x, y, rr) if r["status"] == "time_limit"]
        if lim:
            ax.plot(*zip(*lim), "o", mfc="none", mec="k", ms=11, label=f"{m}: hit the time limit")


def _relative_panel(ax, runs: list[dict], key: str) -> None:
    """Each scheme relative to the best scheme at that point [%], so that sub-percent gaps show."""
    xs = sorted({r[key] for r in runs})
    best = {x: max((_thr(r) for r in runs if r[key] == x and math.isfinite(_thr(r))), default=float("nan")) for x in xs}
    for m in METHOD_ORDER:
        rr = [r for r in runs if r["method"] == m]
        st = STYLES[m]
        ax.plot([r[key] for r in rr], [100 * (_thr(r) / best[r[key]] - 1) for r in rr], color=st["color"], ls=st["ls"],
                marker=st["marker"], ms=4)
    ax.set_ylim(-1.0, 0.1)
    ax.set_ylabel("vs best scheme [%]\n(clipped at -1 %)", fontsize=8)
    ax.grid(True, alpha=0.3)


def _fig_crb_value(plt, e: dict, base: Scenario):
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]})
    _sweep_plot(ax, e["runs"], "crb_max_m2")
    _relative_panel(ax2, e["runs"], "crb_max_m2")
    ax.set_xscale("log")
    xs = sorted({r["crb_max_m2"] for r in e["runs"]})
    ax2.set_xticks(xs)
    ax2.set_xticklabels([f"{x:g}" for x in xs])
    ax2.minorticks_off()
    for m, ls in (("paper", ":"), ("default", "-.")):
        d = e["detection_only"].get(m)
        if d and d["min_throughput_bits_per_hz"] is not None:
            ax.axhline(d["min_throughput_bits_per_hz"], color=STYLES[m]["color"], ls=ls, lw=1,
                       label=f"detection only ($\\xi_l$ = $10^6$), {m}")
    ax2.set_xlabel("CRB limit $\\xi_l$ [m$^2$]")
    ax.set_ylabel("min throughput over users [bits/Hz]")
    ax.set_title(f"crb_value: min throughput versus $\\xi_l$ (sensing disc radius {e['inputs']['radius_m']:g} m)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    return fig


def _fig_region_value(plt, e: dict, base: Scenario):
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(7.5, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.2]})
    _sweep_plot(ax, e["runs"], "radius_m")
    _relative_panel(ax2, e["runs"], "radius_m")
    ax2.set_xlabel("sensing-region radius [m]")
    ax.set_ylabel("min throughput over users [bits/Hz]")
    ax.set_title(f"targeted_region_value: min throughput versus region size ($\\xi_l$ = {e['inputs']['crb_max_m2']:g} m$^2$)",
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def _fig_trajectory(plt, e: dict, base: Scenario):
    from .plotting import plot_layout

    runs = e["runs"]
    fig, axes = plt.subplots(1, len(runs), figsize=(6.8 * len(runs), 6.4), squeeze=False)
    users = np.asarray(e["inputs"]["users_m"])
    for ax, (xi, ms) in zip(axes[0], runs.items()):
        plot_layout(ax, None, users, base.region, np.asarray(e["omega_boundary_m"]))
        for m in METHOD_ORDER:
            r = ms.get(m)
            if not r or r["xy_m"] is None:
                continue
            xy = np.asarray(r["xy_m"])
            loop = np.vstack((xy, xy[:1]))
            st = STYLES[m]
            ax.plot(loop[:, 0], loop[:, 1], color=st["color"], ls=st["ls"], marker=st["marker"], ms=4, lw=1.3,
                    label=f"{LABELS[m]}: {_thr(r):.1f} bits/Hz")
        ax.set_title(f"$\\xi_l$ = {xi} m$^2$", fontsize=10)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2)
    fig.suptitle("trajectory: final UAV trajectories of every scheme (users as triangles)", fontsize=10)
    fig.tight_layout()
    return fig


def _fig_reference_miss(plt, e: dict, base: Scenario):
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    pts = e["points"]
    x = np.arange(len(pts))
    for off, k, col, lab in ((-0.27, "randomized", "tab:red", "randomized F (seed's procedure)"),
                             (0.0, "loop_check", "0.65", "whole-region check, partial refinement (maxima >= 0.9 $\\xi_l$)"),
                             (0.27, "final_check", "0.2", "whole-region check of the core (every slot refined)")):
        fr = [100 * p[k]["violate_region"] / p[k]["accepted"] if p[k]["accepted"] else 0.0 for p in pts]
        bars = ax.bar(x + off, fr, width=0.26, color=col, alpha=0.85, label=lab)
        for b, p in zip(bars, pts):
            ax.annotate(f"{p[k]['violate_region']}/{p[k]['accepted']}", (b.get_x() + b.get_width() / 2, b.get_height()),
                        ha="center", va="bottom", fontsize=8)
    ax.set_xticks(x)
    ax.set_xticklabels([f"{p['crb_max_m2']:g}" for p in pts])
    ax.set_xlabel("CRB limit $\\xi_l$ [m$^2$]")
    ax.set_ylabel("exceed $\\xi_l$ somewhere in D [% of accepted]")
    ax.set_ylim(0, 105)
    ax.set_title("reference_miss (beyond the paper): random feasible trajectories accepted by each certificate\n"
                 "that exceed $\\xi_l$ somewhere in D (16x denser audit); labels: violating/accepted", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return fig


# ---------------------------------------------------------------------------------------------------
# results.md
# ---------------------------------------------------------------------------------------------------
def _yes(h: Optional[bool]) -> str:
    return "n/a" if h is None else ("yes" if h else "**no**")


def write_markdown(data: dict, base: Scenario, path: Path) -> None:
    exp, meta = data["experiments"], data["meta"]
    s: list[str] = []
    w = s.append
    w("# Reproduction of the seed's Section V\n")
    w(f"Generated by `make reproduce` (`{meta['command']}`) on **{meta['date_utc']}**; wall time **{_hms(meta['wall_time_s'])}** "
      f"({meta['wall_time_s']:.0f} s) with {meta['workers']} worker processes on {meta['cpu_count']} cores; commit `{meta['commit']}`"
      f"{' (quick CI size, not the paper size)' if meta['quick'] else ''}. The numbers behind every figure are in "
      "[`results.json`](results.json).\n")
    held = [c for c in data["claims"] if c["holds"] is True]
    failed = [c for c in data["claims"] if c["holds"] is False]
    w(f"**Summary.** {len(held)} of {len(data['claims'])} checked claims hold; the table below gives the measured numbers of "
      "each. Not reproduced, or only in part: " + ("; ".join(f"*{c['claim']}*" for c in failed) if failed else "nothing")
      + ".\n")
    from .model import Model

    sc = base
    w(f"**Scenario** (`{meta['scenario_file']}`, the paper's Section V parameters): {sc.num_slots} slots over T = {sc.period_s:g} s, "
      f"V = {sc.max_speed_mps:g} m/s, H = {sc.altitude_m:g} m, L = {sc.localization_slots}, P = {sc.transmit_power_dbm:g} dBm, "
      f"beta = {sc.channel_gain_db:g} dB, sigma^2 = sigma_0^2 = {sc.comm_noise_dbm:g} dBm, sigma_r G_r = {sc.rcs_gain_db:g} dB, "
      f"alpha_t = {sc.range_noise_scale:g}, xi_l = {sc.crb_max_m2:g} m^2 unless varied, d0_bar = "
      f"{Model.from_scenario(sc).detection_radius_m:g} m, a sensing disc of radius "
      f"{reference_radius(sc):g} m at the centre, {sc.num_users} users at the project's positions (the paper gives none). "
      f"Every plan has an iteration cap of {sc.max_iterations}, a relative stopping tolerance of {sc.tolerance:g} and a time limit "
      f"of {meta['time_limit_s']['paper']:g} s (`paper`) or {meta['time_limit_s']['default']:g} s (others).\n")
    w("## Schemes and definitions\n")
    w("| label | method | what it is |\n|---|---|---|")
    w("| proposed (paper) | `paper` | the seed's Algorithm 1 as published: full (P2) over every start slot of every point of F, "
      "F from the seed's randomized procedure (Section III-B), shares from (P2). One departure: a (P2) candidate that fails the "
      "whole-region check is not accepted; its failing points join F and (P2) is re-solved (counted below: without it the "
      "seed's algorithm would accept trajectories that violate the CRB off F). |")
    w("| project default | `default` | the same surrogates and guarantees; lazy CRB windows, certified F, extrapolated steps, "
      "exact LP schedule at the end. |")
    w("| Adj gradient descend | `taylor-adaptive` | first-order Taylor expansion of the CRB at the local point, step in "
      "{1, 1/2, ..., 1/16} with the best exact objective among the steps that pass the exact check. |")
    w("| Fix gradient descend | `taylor-fixed` | the same with a fixed step 1/4. |\n")
    w("- **Whole-region max CRB**: the largest localization CRB over every start slot and every point of D (grid plus "
      "boundary, each slot's maxima refined by pattern search). Every published trajectory passed it; each is also "
      "re-audited on a 4x denser grid (`dense_max_crb_m2`).")
    w("- **Interrupted**: a benchmark iteration whose every step fails the exact check; the scheme stops there "
      "(the seed's \"interrupted iterations\"). Its refused step's whole-region max CRB is `rejected_max_crb_m2` "
      "(\"exceeds xi_l by how much\"); the core never returns that trajectory.")
    w("- **Randomized F**: `paper_reference_targets` (the seed's procedure), seed 0 unless stated (the F the `paper` and "
      "Taylor plans start from). **Certified F**: the F that a `default` plan ends with: the whole-region worst points "
      "that came within 10 % of xi_l, or violated it, at some iterate; it is empty when the CRB never comes near the limit. "
      "It is not a stand-alone certificate: the guarantee is the whole-region check of every accepted trajectory "
      "(the *certified procedure*).")
    w("- **Throughput**: U_k = sum_n a_{n,k} delta R_{n,k} in bits/Hz over one period; the objective is min_k U_k.\n")
    w("## Claims\n")
    w("| claim | measured | holds |\n|---|---|---|")
    for c in data["claims"]:
        w(f"| {c['claim']} | {c['measured']} | {_yes(c['holds'])} |")
    w("")
    w("## Figures\n")
    for name in FIGURES:
        title, text = _figure_text(name, exp, data)
        w(f"### {title}\n")
        w(f"![{name}](figures/{name}.png)\n")
        w(text + "\n")
    w("## Every run\n")
    w("| experiment point | method | status | min throughput [bits/Hz] | whole-region max CRB [m^2] | iterations | wall time [s] | stop |")
    w("|---|---|---|---|---|---|---|---|")
    for r in data["all_runs"]:
        w(f"| {r['name']} | `{r['method']}` | {r['status']} | {_fmt(r['min_throughput_bits_per_hz'])} | {_fmt(r['max_crb_m2'], 4)} | "
          f"{r['iterations']} | {r['wall_time_s']:.1f} | {(r['stop_note'] or r['reason'] or '').replace('|', '/')[:70]} |")
    lim = [r for r in data["all_runs"] if r["status"] == "time_limit"]
    w(f"\nRuns that hit their time limit: {', '.join(r['name'] + ' ' + r['method'] for r in lim) if lim else 'none'}.\n")
    w("Regenerate with `make reproduce` (full size, written here) or, at CI size, "
      "`python -m uav_isac_ros.reproduce --quick --output /tmp/repro` (what `test/test_reproduce.py` runs).\n")
    path.write_text("\n".join(s))


def _figure_text(name: str, exp: dict, data: dict) -> tuple[str, str]:
    """The heading and the sentences under one figure, from the measured numbers."""
    claims = {c["id"]: dict(c, measured=c["measured"][:1].upper() + c["measured"][1:]) for c in data["claims"]}
    if name == "detection_st":
        pw = exp[name]["powers"]
        return ("1. detection_st: deployment region Omega for a non-convex sensing region",
                "Two disjoint sensing discs; Omega (Lemma 1, the intersection of the detection discs) is convex for both "
                "powers and grows with P: " + "; ".join(f"{p['transmit_power_dbm']:g} dBm: d0_bar {p['detection_radius_m']:.0f} m, "
                f"{p['omega_area_m2'] / 1e4:.1f} ha, randomized |F| = {len(p['randomized_reference_m'])}, certified |F| = "
                f"{len(p['certified_reference_m'])}" for p in pw) + ". Dots and pluses: the seed's randomized F at each power; "
                "crosses: the certified F of a `default` plan at that power (empty when the CRB never comes within 10 % of xi_l).")
    if name == "crb_st":
        pts = exp[name]["points"]
        inc_r = _non_increasing([p["randomized_mean"] for p in pts])
        inc_c = _non_increasing([p["certified_size"] for p in pts])
        why = ("" if inc_r else " The randomized procedure as published drops every random trajectory that fails at a point "
               "already in F; at a strict limit almost every random trajectory fails at the first point added, so few are "
               "left to reveal further points and the procedure stops with a small F: the seed's trend does not reproduce "
               "for the randomized F.")
        cert = (" The certified F does follow the seed's trend (non-increasing in xi_l)." if inc_c else
                " The certified F is not monotone in xi_l either: it holds the points that became near-binding along the "
                "particular iterates of one plan.") if inc_c is not None else ""
        return ("2. crb_st: number of reference targets versus xi_l",
                claims["reference_count"]["measured"] + why + cert + " The purple curve adds to the randomized F the points the "
                "`paper` plan's whole-region check had to add. Bottom: the sets at three limits (red: randomized, seed 0; "
                "black crosses: certified).")
    if name == "convergence":
        return ("3. convergence: objective per iteration",
                claims["benchmarks_stop_early"]["measured"] + " " + claims["adj_vs_fix"]["measured"] + " The proposed scheme's "
                "objective is non-decreasing (" + claims["monotone_objective"]["measured"] + ")")
    if name == "optimized_crb":
        return ("4. optimized_crb: whole-region CRB per start slot of the final trajectories",
                "Solid: the final (published) trajectory of each scheme, all below xi_l by construction. Dotted (only where a "
                "benchmark was interrupted): its refused last step, re-derived from its final iterate (the smallest step size "
                "it tried), which exceeds xi_l at some start slots: the reason the benchmark stopped. "
                + claims["benchmarks_exceed"]["measured"] + ".")
    if name == "crb_value":
        return ("5. crb_value: min throughput versus xi_l",
                "Bottom panel: each scheme relative to the best one at that xi_l. " + claims["grows_with_xi"]["measured"] + ". "
                + claims["saturates"]["measured"] + ". " + claims["saturation_cause"]["measured"] + " "
                + claims["beats_benchmarks_xi"]["measured"] + ".")
    if name == "trajectory":
        t = claims.get("trajectory_shift")
        return ("6. trajectory: final trajectories",
                "Users (triangles), the sensing disc, Omega (dashed green) and the final trajectory of every scheme. "
                + (t["measured"] + "." if t else ""))
    if name == "targeted_region_value":
        return ("7. targeted_region_value: min throughput versus the sensing-region radius",
                "Bottom panel: each scheme relative to the best one at that radius. " + claims["falls_with_region"]["measured"] + ". " + claims["beats_benchmarks_region"]["measured"] + ". "
                + "Relative drop from the smallest to the largest radius: " + claims["benchmarks_sensitive_region"]["measured"] + ".")
    if name == "reference_miss":
        e = exp[name]
        return ("Beyond the paper: reference_miss (does F represent the whole region?)",
                f"For each xi_l, {e['inputs']['seeds']} randomized F (seeds 0..{e['inputs']['seeds'] - 1}) and "
                f"{e['inputs']['trajectories_per_seed']} random feasible trajectories each (speed limit and Omega met, "
                "`random_trajectories`). Red: among those that meet the CRB at every start slot and every point of the "
                "randomized F, the share that exceeds xi_l somewhere in D. Dark grey: the same for the trajectories the "
                "core's whole-region check accepts (every slot's maxima refined; the certified procedure). Light grey: the "
                "same check with partial refinement (only maxima >= 0.9 xi_l), the core's in-iteration rule before this "
                "experiment. Truth: a value above xi_l on the core's grid (a proven "
                f"violation) or else the maximum over a {e['inputs']['truth_samples']}-sample grid with every slot's maxima "
                "refined; so the counts are lower bounds. " + claims["randomized_reference_misses"]["measured"] + ". "
                + claims["certified_check_misses"]["measured"] + " In the plans: " + claims["paper_fixed_reference"]["measured"] + ".")
    raise KeyError(name)


# ---------------------------------------------------------------------------------------------------
# entry points
# ---------------------------------------------------------------------------------------------------
def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO_ROOT, capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.ndarray):
        return _json_safe(obj.tolist())
    return obj


def reproduce(output_dir: str | Path, quick: bool = False, workers: int = 2, scenario_path: str | Path = DEFAULT_SCENARIO,
              progress: bool = True, command: str = "python -m uav_isac_ros.reproduce --output docs") -> dict:
    """Run every experiment and write figures, results.json and results.md under ``output_dir``; returns the data."""
    t0 = time.perf_counter()
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    commit = _git_commit()  # before any output is rewritten (else the tree reads "dirty")
    settings = Settings.quick_ci() if quick else Settings.full()
    base = base_scenario(settings, Path(scenario_path))
    out = Path(output_dir)
    jobs, _ = build_jobs(settings, base)
    follow, n_follow = miss_follow_up(settings, base)
    done = run_jobs(jobs, workers, follow, n_follow, progress=progress)
    data = assemble(settings, base, done)
    data["claims"] = evaluate_claims(data, settings)
    make_figures(data, base, out / "figures")
    data["meta"] = {
        "date_utc": date, "wall_time_s": time.perf_counter() - t0, "quick": quick, "workers": workers,
        "cpu_count": os.cpu_count(), "commit": commit, "command": command,
        "scenario_file": os.path.relpath(Path(scenario_path).resolve(), REPO_ROOT) if Path(scenario_path).resolve().is_relative_to(REPO_ROOT) else str(scenario_path),
        "python": platform.python_version(), "numpy": np.__version__, "settings": _json_safe(asdict(settings)),
        "time_limit_s": settings.time_limit_s, "scenario": base.to_dict(),
        "figures": {n: f"figures/{n}.png" for n in FIGURES},
    }
    data = {"meta": data["meta"], "experiments": data["experiments"], "claims": data["claims"], "all_runs": data["all_runs"]}
    write_markdown(data, base, out / "results.md")
    data["meta"]["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(_json_safe(data), indent=1) + "\n")
    return data


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m uav_isac_ros.reproduce", description="Reproduce the seed's Section V: figures, "
                                "results.json and results.md with the checked claims.")
    p.add_argument("--output", "-o", default="docs", help="output directory (figures/ and results.* are written there)")
    p.add_argument("--quick", action="store_true", help="CI size: 8 slots, L = 3, 2 users, two sweep points, few iterations")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help="reference scenario (default config/paper.yaml)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    args = p.parse_args(argv)
    cmd = "python -m uav_isac_ros.reproduce " + " ".join(argv if argv is not None else sys.argv[1:])
    data = reproduce(args.output, quick=args.quick, workers=args.workers, scenario_path=args.scenario,
                     progress=not args.no_progress, command=cmd.strip())
    bad = [c for c in data["claims"] if c["holds"] is False]
    print(f"wrote {args.output}/results.md, results.json and {len(FIGURES)} figures in {_hms(data['meta']['wall_time_s'])}; "
          f"{len(data['claims']) - len(bad)}/{len(data['claims'])} claims hold", file=sys.stderr)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
