"""The checked claims: each claim of the seed (and beyond it) with the measured numbers and whether it holds."""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from uav_isac_ros.reproduce.settings import DETECTION_ONLY_XI, METHOD_ORDER, MONOTONE_TOL, SPEED_ONLY_D0_M, Settings


CLAIM_IDS = ("monotone_objective", "whole_region_feasible", "benchmarks_stop_early", "benchmarks_exceed", "adj_vs_fix",
             "grows_with_xi", "saturates", "saturation_cause", "falls_with_region", "beats_benchmarks_xi",
             "beats_benchmarks_region", "benchmarks_sensitive_region", "trajectory_shift", "omega_convex_grows",
             "reference_count", "reference_boundary", "randomized_reference_misses", "certified_check_misses",
             "paper_fixed_reference", "published_never_violate", "default_vs_paper")


def fmt(v: Optional[float], nd: int = 2) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def min_throughput_of(row: Optional[dict]) -> float:
    v = row.get("min_throughput_bits_per_hz") if row else None
    return float("nan") if v is None else float(v)


def _sweep(runs: list[dict], key: str, method: str) -> list[tuple[float, float]]:
    return [(r[key], min_throughput_of(r)) for r in runs if r["method"] == method]


def monotone(series: list[tuple[float, float]], increasing: bool) -> tuple[bool, float, str]:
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
        at = {r["method"]: min_throughput_of(r) for r in runs if r[key] == x}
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
            how = 'interrupted' if r['interrupted'] else 'stopped: ' + (r['stop_note'] or r['status'])
            parts.append(f"xi={xi:g} {m}: {r['iterations']} it, {how}"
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
                         f"accepted trajectory {fmt(r['max_crb_m2'], 3)} m^2")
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
            worse = min_throughput_of(a) <= min_throughput_of(f)
            ok &= faster and worse
            parts.append(f"xi={xi:g}: Adj {a['iterations']} it -> {fmt(min_throughput_of(a))}, "
                         f"Fix {f['iterations']} it -> {fmt(min_throughput_of(f))}")
    add("adj_vs_fix", "Adj gradient descend converges in fewer iterations than Fix but ends at a worse objective "
        "(Section V-B).", "; ".join(parts) + " bits/Hz.", ok)
    # grows with xi
    s = _sweep(xi_runs, "crb_max_m2", "paper")
    h, w, where = monotone(s, increasing=True)
    add("grows_with_xi", f"Min throughput of the proposed scheme grows with xi_l (within {100 * MONOTONE_TOL:g} %).",
        "xi_l -> bits/Hz: " + ", ".join(f"{x:g}: {y:.2f}" for x, y in s)
        + (f"; largest drop {100 * w:.2f} % ({where})" if w < 0 else "; no drop"), h)
    # saturation
    det = exp["crb_value"]["detection_only"]
    d_ref = min_throughput_of(det["paper"])
    sat = [(r["crb_max_m2"], r) for r in xi_runs if r["method"] == "paper"]
    sat_xi = None
    for i, (x, r) in enumerate(sat):
        if all(rr["max_crb_m2"] is not None and rr["max_crb_m2"] < 0.99 * xx and rr["status"] == "converged" for xx, rr in sat[i:]):
            sat_xi = x
            break
    if sat_xi is not None and math.isfinite(d_ref):
        tail_runs = [r for x, r in sat if x >= sat_xi]
        ys = [min_throughput_of(r) for r in tail_runs]
        spread = max(abs(y - d_ref) / d_ref for y in ys)
        meas = (f"`paper` converges with the CRB slack (whole-region max CRB < 0.99 xi_l) for every xi_l >= {sat_xi:g}; there "
                f"the throughput is {min(ys):.2f}-{max(ys):.2f} bits/Hz, within {100 * spread:.2f} % of its detection-only "
                f"value {d_ref:.2f} (xi_l = {DETECTION_ONLY_XI:g}; `default`: {min_throughput_of(det['default']):.2f})")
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
        u_so = min_throughput_of(so["paper"])
        gap = (d_ref - u_so) / u_so
        binds = slack_m < 0.5 and gap < -0.001
        add("saturation_cause", "At saturation the detection constraint (Omega) is what binds (Section V-C).",
            f"for xi_l >= {sat_xi:g} the `paper` trajectories stay at least {slack_m:.2f} m inside Omega (0 = on its boundary) "
            f"and every step is at >= {100 * step:.2f} % of the speed limit; without detection (d0_bar = {SPEED_ONLY_D0_M:g} m, "
            f"Omega holds the whole area) `paper` reaches {u_so:.2f} bits/Hz (with detection {d_ref:.2f}, i.e. {100 * gap:+.2f} %; "
            f"`default` {min_throughput_of(so.get('default')):.2f}). "
            + ("Detection binds." if binds else "In this scenario the speed limit, not detection, is what binds at saturation."),
            binds)
    else:
        add("saturation_cause", "At saturation the detection constraint (Omega) is what binds (Section V-C).",
            "no saturated sweep point (see the previous row)", None)
    # falls with region
    s = _sweep(r_runs, "radius_m", "paper")
    h, w, where = monotone(s, increasing=False)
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
            f"mean distance of the `paper` trajectory to the region centre: {fmt(d0, 1)} m at xi_l = {txs[0]}, "
            f"{fmt(d1, 1)} m at xi_l = {txs[-1]}", d0 is not None and d1 is not None and d0 < d1)
    else:
        add("trajectory_shift", "With a stricter CRB the proposed trajectory is pulled toward the sensing region.",
            "no `paper` trajectory at both limits", None)
    # reference count
    pts = exp["crb_st"]["points"]
    rm = [(p["crb_max_m2"], p["randomized_mean"]) for p in pts]
    cs = [(p["crb_max_m2"], p["certified_size"]) for p in pts]
    inc_r, inc_c = non_increasing([y for _, y in rm]), non_increasing([y for _, y in cs])
    add("reference_count", "The number of reference targets increases as xi_l decreases (non-increasing in xi_l).",
        "randomized |F| (mean over seeds): " + ", ".join(f"{x:g}: {y:.1f}" for x, y in rm)
        + "; certified |F|: " + ", ".join(f"{x:g}: {y}" for x, y in cs)
        + f". Randomized: {yes_no(inc_r).strip('*')}; certified: {yes_no(inc_c).strip('*')}.",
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
            sizes = a["reference_sizes"]
            size = f" (|F| {','.join(map(str, sizes))})" if sizes and sizes[0] is not None else ""
            parts.append(f"xi={p['crb_max_m2']:g}{size}: {a['violate_region']}/{a['accepted']} of {a['drawn']} "
                         f"({fmt(100 * frac, 1)} %)" + (f", up to {_excess(a['max_crb_m2'], p['crb_max_m2'])}" if a["max_crb_m2"] else ""))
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
    both = [(p, d) for p, d in both if d is not None and math.isfinite(min_throughput_of(p)) and math.isfinite(min_throughput_of(d))]
    wins = sum(1 for p, d in both if min_throughput_of(d) >= min_throughput_of(p))
    gain = [100 * (min_throughput_of(d) - min_throughput_of(p)) / min_throughput_of(p) for p, d in both]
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


def non_increasing(ys: list) -> Optional[bool]:
    if any(y is None for y in ys):
        return None
    return all(b <= a for a, b in zip(ys, ys[1:]))


def _xi_of(row: dict) -> float:
    return float(row["crb_max_m2"])

def yes_no(h: Optional[bool]) -> str:
    return "n/a" if h is None else ("yes" if h else "**no**")
