"""Figures of a plan: users, sensing region D, Omega, F and the trajectory coloured by user.

``plot_plan`` draws a ``PlanResult``; ``plot_layout`` draws the same picture from
plain arrays (what a ground station receives over ROS). Uses the Agg backend:
no display needed.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uav_isac_ros.model.regions import Circle, Region  # noqa: E402


def draw_region(ax, region: Region, **kw) -> None:
    style = dict(facecolor="tab:orange", alpha=0.25, edgecolor="tab:orange", linewidth=1.5)
    style.update(kw)
    for i, part in enumerate(region.parts):
        label = "sensing region D" if i == 0 else None
        if isinstance(part, Circle):
            ax.add_patch(plt.Circle(part.center_m, part.radius_m, label=label, **style))
        else:
            ax.add_patch(plt.Polygon(part.vertices, closed=True, label=label, **style))


def plot_layout(ax, xy_m: Optional[np.ndarray], users_m: np.ndarray, region: Optional[Region] = None,
                omega_boundary_m: Optional[np.ndarray] = None, reference_m: Optional[np.ndarray] = None,
                schedule: Optional[np.ndarray] = None, label: str = "trajectory") -> None:
    """Draw one plan on ``ax``; slots are coloured by the user with the largest share."""
    colors = plt.get_cmap("tab10")
    if omega_boundary_m is not None and len(omega_boundary_m):
        b = np.vstack((omega_boundary_m, omega_boundary_m[:1]))
        ax.plot(b[:, 0], b[:, 1], "g--", lw=1.2, label="deployment region $\\Omega$")
    if region is not None:
        draw_region(ax, region)
    if reference_m is not None and len(reference_m):
        ax.plot(reference_m[:, 0], reference_m[:, 1], "k.", ms=4, label=f"reference targets F ({len(reference_m)})")
    for k, (ux, uy) in enumerate(users_m):
        ax.plot(ux, uy, "^", color=colors(k % 10), ms=10, mec="k")
        ax.annotate(f"user {k}", (ux, uy), textcoords="offset points", xytext=(5, 5), fontsize=8)
    if xy_m is not None:
        loop = np.vstack((xy_m, xy_m[:1]))
        ax.plot(loop[:, 0], loop[:, 1], "-", color="0.4", lw=1, label=label)
        if schedule is not None:
            owner = np.argmax(schedule, axis=1)
            ax.scatter(xy_m[:, 0], xy_m[:, 1], c=[colors(k % 10) for k in owner], s=30, zorder=3, edgecolors="k", linewidths=0.5)
        else:
            ax.plot(xy_m[:, 0], xy_m[:, 1], "o", color="0.4", ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)


def save_layout(path: str | Path, title: str, **kw) -> Path:
    """A one-panel figure of ``plot_layout(**kw)`` written to ``path`` (PNG)."""
    fig, ax = plt.subplots(figsize=(7, 6.5))
    plot_layout(ax, **kw)
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper right", fontsize=7)
    return save_figure(fig, path, dpi=130)


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Lay out, write (creating the folder) and close a figure."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def plot_plan(result, path: str | Path, extra_title: str = "") -> Path:
    """Figure of a ``PlanResult``: layout plus per-slot CRB and convergence panels."""
    sc = result.scenario
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    plot_layout(axes[0], result.xy_m, sc.users_m, sc.region, result.omega.boundary_polygon(), result.reference_targets_m,
                result.schedule)
    axes[0].legend(loc="upper right", fontsize=7)
    title = f"method {result.method}: {result.status}"
    if result.feasible:
        title += f", min U = {result.min_throughput_bits_per_hz:.3f} bits/Hz"
        slots = np.arange(1, sc.num_slots + 1)
        axes[1].bar(slots, result.per_slot_max_crb_m2, color="tab:blue")
        axes[1].axhline(sc.crb_max_m2, color="r", ls="--", label=f"limit $\\xi_l$ = {sc.crb_max_m2:g} m$^2$")
        axes[1].set_xlabel("start slot m")
        axes[1].set_ylabel("max CRB over D [m$^2$]")
        axes[1].legend(fontsize=8)
    its = [r for r in result.iterations if r.phase in ("scp", "nlp") and math.isfinite(r.best_min_throughput_bits_per_hz)]
    if its:
        axes[2].plot([r.elapsed_s for r in its], [r.best_min_throughput_bits_per_hz for r in its], "o-")
        axes[2].set_xlabel("elapsed [s]")
        axes[2].set_ylabel("min throughput [bits/Hz]")
    for ax in axes[1:]:
        ax.grid(True, alpha=0.3)
    fig.suptitle(title + (f" {extra_title}" if extra_title else ""), fontsize=11)
    return save_figure(fig, path)
