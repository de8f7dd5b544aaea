"""Figures of a plan: users, sensing region D, Omega, F and the trajectory coloured by user.

``plot_plan`` draws a ``PlanResult``; ``plot_layout`` draws the same picture from
plain arrays (what a ground station receives over ROS). With an origin (CONTRACT
section 5) both add the geographic grid (``draw_geo_grid``): thin lines of constant
latitude and longitude at a round step, computed exactly with ``Origin.to_enu``.
Uses the Agg backend: no display needed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uav_isac_ros.geo.origin import Origin  # noqa: E402
from uav_isac_ros.model.regions import Circle, Region  # noqa: E402

GRID_STEPS_DEG = tuple(m * 10.0 ** e for e in range(-6, 1) for m in (1.0, 2.0, 5.0))  # 1e-6 ... 5 deg
GRID_MAX_LINES = 6  # per direction: the smallest step with at most this many lines across the view
GRID_SAMPLES = 41  # points per grid line (the lines are not straight in the tangent plane)
GRID_STYLE = dict(color="0.55", lw=0.5, ls="-", alpha=0.8, zorder=0.5)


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
                schedule: Optional[np.ndarray] = None, label: str = "trajectory", origin: Optional[Origin] = None) -> None:
    """Draw one plan on ``ax``; slots are coloured by the user with the largest share. With ``origin`` (the
    plan frame's, so x east and y north) the geographic grid is drawn over the view (``draw_geo_grid``)."""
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
    ax.set_xlabel("x [m]" if origin is None else "x east [m]")
    ax.set_ylabel("y [m]" if origin is None else "y north [m]")
    if origin is None:
        ax.grid(True, alpha=0.3)
    else:
        draw_geo_grid(ax, origin)


@dataclass(frozen=True)
class GridLine:
    """One line of the geographic grid: constant ``kind`` ("lat" or "lon") = ``value_deg``, drawn as ``line``
    through the plan positions of ``latlon_deg`` (k, 2)."""

    kind: str
    value_deg: float
    latlon_deg: np.ndarray
    line: object  # matplotlib Line2D


def grid_step_deg(lo_deg: float, hi_deg: float, max_lines: int = GRID_MAX_LINES) -> float:
    """The smallest round step (1, 2 or 5 x 10^k deg) with at most ``max_lines`` multiples in [lo, hi]."""
    for step in GRID_STEPS_DEG:
        if math.floor(hi_deg / step) - math.ceil(lo_deg / step) + 1 <= max_lines:
            return step
    return GRID_STEPS_DEG[-1]


def grid_values_deg(lo_deg: float, hi_deg: float, step: float) -> np.ndarray:
    """The multiples of ``step`` in [lo, hi], rounded to the step's decimals (0.001 deg: 47.398, not 47.39800000001)."""
    k = np.arange(math.ceil(lo_deg / step), math.floor(hi_deg / step) + 1)
    return np.round(k * step, _decimals(step))


def _decimals(step: float) -> int:
    return max(0, -math.floor(math.log10(step) + 1e-9))


def format_deg(value_deg: float, kind: str, step: float) -> str:
    """``47.398° N``, ``8.545° E`` (S, W below 0) with the step's decimals."""
    hemi = ("N" if value_deg >= 0 else "S") if kind == "lat" else ("E" if value_deg >= 0 else "W")
    return f"{abs(value_deg):.{_decimals(step)}f}° {hemi}"


def draw_geo_grid(ax, origin: Origin, max_lines: int = GRID_MAX_LINES) -> list[GridLine]:
    """Thin lines of constant latitude and longitude over the current view of ``ax`` (a plan in the ENU
    plane of ``origin``), each through ``GRID_SAMPLES`` points placed with ``Origin.to_enu``, at a round step
    per direction (``grid_step_deg``), labelled in degrees at the left (latitude) and bottom (longitude)
    edges. The view is kept. Returns the lines drawn."""
    ax.autoscale_view()
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    border = np.array([(x, y) for t in np.linspace(0.0, 1.0, 9)
                       for x, y in ((x0 + t * (x1 - x0), y0), (x0 + t * (x1 - x0), y1), (x0, y0 + t * (y1 - y0)),
                                    (x1, y0 + t * (y1 - y0)))])
    ll = origin.to_geodetic(border)  # the view's extent in degrees (its edges, the lines are slightly curved)
    lat_lo, lat_hi = float(ll[:, 0].min()), float(ll[:, 0].max())
    lon_lo, lon_hi = float(ll[:, 1].min()), float(ll[:, 1].max())
    out: list[GridLine] = []
    for kind, (lo, hi), (olo, ohi) in (("lat", (lat_lo, lat_hi), (lon_lo, lon_hi)), ("lon", (lon_lo, lon_hi), (lat_lo, lat_hi))):
        step = grid_step_deg(lo, hi, max_lines)
        along = np.linspace(olo, ohi, GRID_SAMPLES)
        for i, value in enumerate(grid_values_deg(lo, hi, step)):
            latlon = np.column_stack((np.full_like(along, value), along) if kind == "lat" else (along, np.full_like(along, value)))
            xy = origin.to_enu(latlon[:, 0], latlon[:, 1])
            name = "parallels" if kind == "lat" else "meridians"
            (line,) = ax.plot(xy[:, 0], xy[:, 1], gid=f"geo-grid {kind} {float(value)!r}",
                              label=f"{name} every {step:.{_decimals(step)}f}°" if i == 0 else None, **GRID_STYLE)
            out.append(GridLine(kind, float(value), latlon, line))
            _label_grid_line(ax, xy, kind, format_deg(float(value), kind, step), (x0, x1, y0, y1))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    return out


def _label_grid_line(ax, xy: np.ndarray, kind: str, text: str, view: tuple[float, float, float, float]) -> None:
    """Write ``text`` just inside the left edge (a latitude line) or the bottom edge (a longitude line)."""
    x0, x1, y0, y1 = view
    if kind == "lat":  # x increases along a parallel drawn west to east
        y = float(np.interp(x0, xy[:, 0], xy[:, 1]))
        if y0 < y < y1:
            ax.annotate(text, (x0, y), xytext=(2, 1), textcoords="offset points", fontsize=6, color="0.35",
                        ha="left", va="bottom", annotation_clip=False)
    else:  # y increases along a meridian drawn south to north
        x = float(np.interp(y0, xy[:, 1], xy[:, 0]))
        if x0 < x < x1:
            ax.annotate(text, (x, y0), xytext=(1, 2), textcoords="offset points", fontsize=6, color="0.35",
                        ha="left", va="bottom", rotation=90, annotation_clip=False)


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
    """Figure of a ``PlanResult``: layout plus per-slot CRB and convergence panels; the layout has the
    geographic grid when the plan's scenario has an origin."""
    sc = result.scenario
    fig, axes = plt.subplots(1, 3, figsize=(16, 5.2), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    plot_layout(axes[0], result.xy_m, sc.users_m, sc.region, result.omega.boundary_polygon(), result.reference_targets_m,
                result.schedule, origin=getattr(sc, "origin", None))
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
