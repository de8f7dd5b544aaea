"""Work units run in worker processes (plain dicts in and out): a plan, a randomized F, a miss-rate batch."""
from __future__ import annotations

import time
import warnings
from typing import TYPE_CHECKING

import numpy as np

from uav_isac_ros.scenario import Scenario

if TYPE_CHECKING:  # the planner loads in the worker that runs a job
    from uav_isac_ros.planner.problem import PlanProblem

def plan_job(name: str, scenario: dict, method: str, dense_audit_samples: int) -> dict:
    return {"kind": "plan", "name": name, "scenario": scenario, "method": method,
            "dense_audit_samples": dense_audit_samples, "cost": 60.0 if method == "paper" else 8.0}


def run_job(job: dict) -> dict:
    """Worker entry point: one independent unit of work."""
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # solver accuracy warnings would break the progress bar
        out = {"plan": _plan, "reference": _reference, "miss": _miss}[job["kind"]](job)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def _plan(job: dict) -> dict:
    from uav_isac_ros.check.audit import RegionAudit
    from uav_isac_ros.planner import plan
    from uav_isac_ros.planner.problem import PlanProblem

    sc = Scenario.from_dict({**job["scenario"], "workers": 1})  # one process per job: the jobs are the parallelism
    problem = PlanProblem.from_scenario(sc)
    res = plan(problem, method=job["method"])
    recs = [r.to_dict() for r in res.iterations]
    its = [r for r in res.iterations if r.phase in ("scp", "nlp") and r.accepted]
    # the SCP's own objective at each accepted iterate; the NLP runs from several starts, so for it the
    # objective of the plan it would return (which never decreases by construction)
    vals = [r.best_min_throughput_bits_per_hz if r.phase == "nlp" else r.min_throughput_bits_per_hz for r in its]
    decreases = [(b - a) for a, b in zip(vals, vals[1:]) if b < a - 1e-9 * max(1.0, abs(a))]
    last = res.iterations[-1] if res.iterations else None
    out = {
        "method": job["method"], "status": res.status, "reason": res.reason, "feasible": res.feasible,
        "elapsed_s": res.elapsed_s, "iterations": res.accepted_iterations, "records": recs,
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
        model = problem.model
        dense = RegionAudit(problem.region, target_samples=job["dense_audit_samples"]).worst(model, res.xy_m,
                                                                                              refine_above_m2=0.0)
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
            out["refused_step"] = _refused_step(problem, res)
    return out


def _refused_step(problem: "PlanProblem", res) -> dict:
    """Re-derive the benchmark's last (refused) step from its final iterate, checked over the whole region.

    The Taylor iteration is deterministic given the local point, its shares and F
    (the benchmarks never change F after the feasibility phase), so solving the
    same linearised problem again gives the step the scheme refused. Nothing here
    is returned as a plan; it only measures by how much the refused step violates.
    """
    from uav_isac_ros.check.exact import exact_check
    from uav_isac_ros.methods.scp.method import build_subproblem
    from uav_isac_ros.methods.scp.taylor import taylor_step
    from uav_isac_ros.planner.context import PlanContext
    from uav_isac_ros.planner.registry import method_for

    ctx = PlanContext(problem)
    ctx.reference_m = np.asarray(res.reference_targets_m, float).reshape(-1, 2).copy()
    cur = ctx.iterate(res.xy_m, res.schedule, False)
    xy_s, a_s, status, _ = taylor_step(ctx, build_subproblem(ctx), cur)
    if xy_s is None:
        return {"solver_status": status, "steps": []}
    steps = []
    for alpha in method_for(res.method).steps:
        xy = cur.xy_m + alpha * (xy_s - cur.xy_m)
        a = cur.local_schedule + alpha * (a_s - cur.local_schedule)
        chk = exact_check(ctx.model, ctx.audit, xy)
        steps.append({"alpha": alpha, "passes_exact_check": chk.ok, "max_crb_m2": chk.worst.max_crb_m2,
                      "per_slot_max_crb_m2": chk.worst.per_slot_crb_m2.tolist(),
                      "min_throughput_bits_per_hz": float(ctx.model.throughput_bits_per_hz(xy, a, ctx.users_m).min())})
    return {"solver_status": status, "steps": steps}


def _reference(job: dict) -> dict:
    """The seed's randomized F for one scenario and seed."""
    from uav_isac_ros.methods.scp.reference_targets import paper_reference_targets
    from uav_isac_ros.planner.problem import PlanProblem

    problem = PlanProblem.from_scenario(Scenario.from_dict(job["scenario"]))
    f = paper_reference_targets(problem.model, problem.region, problem.omega, np.random.default_rng(job["seed"]))
    return {"reference_targets_m": f.tolist(), "size": int(f.shape[0])}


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
    from uav_isac_ros.model.crb import crb_m2
    from uav_isac_ros.check.audit import RegionAudit
    from uav_isac_ros.methods.scp.reference_targets import paper_reference_targets, random_trajectories
    from uav_isac_ros.planner.problem import PlanProblem

    problem = PlanProblem.from_scenario(Scenario.from_dict(job["scenario"]))
    xi = problem.scenario.crb_max_m2
    model, omega, audit = problem.model, problem.omega, problem.audit
    truth = RegionAudit(problem.region, target_samples=job["truth_samples"])
    f_sets = {"randomized": paper_reference_targets(model, problem.region, omega, np.random.default_rng(job["seed"])),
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
