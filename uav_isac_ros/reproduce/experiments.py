"""The experiments of Section V: the jobs each needs, and the assembly of their numbers into ``results.json``."""
from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Optional

import numpy as np

from uav_isac_ros.reproduce.jobs import MISS_SETS, plan_job
from uav_isac_ros.reproduce.settings import DETECTION_ONLY_XI, METHOD_ORDER, SPEED_ONLY, SPEED_ONLY_D0_M, Settings, disc, reference_radius
from uav_isac_ros.scenario import Scenario, model_of

def _key(xi: float, radius: float) -> str:
    return f"xi={xi:g},r={radius:g}"


def detection_scenarios(settings: Settings, base: Scenario) -> dict[float, dict]:
    """Two disjoint discs; the echo-SNR threshold is the one that gives d0_bar = 250 m at 20 dBm."""
    xi_d = model_of(base).detection_snr_threshold  # the reference scenario's threshold (its d0_bar at its P)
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
    from uav_isac_ros.model.omega import Omega
    from uav_isac_ros.model.regions import polygon_area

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
        model = model_of(sc)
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
                                              f"{model_of(base).detection_radius_m:g} m at "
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
    omega0 = Omega.of(base.region, model_of(base).detection_radius_m)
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
