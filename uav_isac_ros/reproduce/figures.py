"""One PNG per experiment, named as the seed's figure labels."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from uav_isac_ros.reproduce.claims import min_throughput_of
from uav_isac_ros.reproduce.settings import LABELS, METHOD_ORDER, STYLES
from uav_isac_ros.scenario import Scenario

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
    centers = np.array([d["circle"]["center"] for d in discs], float)
    radii = np.array([d["circle"]["radius"] for d in discs], float)[:, None]
    lo, hi = np.min(centers - radii, axis=0), np.max(centers + radii, axis=0)
    pad = 0.12 * float(np.max(hi - lo))
    axz.set_xlim(lo[0] - pad, hi[0] + pad)
    axz.set_ylim(lo[1] - pad, hi[1] + pad)
    axz.set_title("zoom on D and the reference targets F", fontsize=10)
    ax.set_title("detection_st: deployment region $\\Omega$ for two disjoint sensing discs\n"
                 f"(echo-SNR threshold {e['inputs']['detection_snr_db']:.1f} dB, "
                 f"$\\xi_l$ = {e['inputs']['crb_max_m2']:g} m$^2$)", fontsize=10)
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
            x = np.arange(len(recs))  # accepted iterations in order (the NLP numbers its rounds per start)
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
        y = [min_throughput_of(r) for r in rr]
        st = STYLES[m]
        ax.plot(x, y, color=st["color"], ls=st["ls"], marker=st["marker"], ms=5, label=LABELS[m])
        lim = [(a, b) for a, b, r in zip(x, y, rr) if r["status"] == "time_limit"]
        if lim:
            ax.plot(*zip(*lim), "o", mfc="none", mec="k", ms=11, label=f"{m}: hit the time limit")


def _relative_panel(ax, runs: list[dict], key: str) -> None:
    """Each scheme relative to the best scheme at that point [%], so that sub-percent gaps show."""
    xs = sorted({r[key] for r in runs})
    best = {x: max((min_throughput_of(r) for r in runs if r[key] == x and math.isfinite(min_throughput_of(r))),
                   default=float("nan")) for x in xs}
    for m in METHOD_ORDER:
        rr = [r for r in runs if r["method"] == m]
        st = STYLES[m]
        ax.plot([r[key] for r in rr], [100 * (min_throughput_of(r) / best[r[key]] - 1) for r in rr], color=st["color"], ls=st["ls"],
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
    from uav_isac_ros.cli.plotting import plot_layout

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
                    label=f"{LABELS[m]}: {min_throughput_of(r):.1f} bits/Hz")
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
