"""A sweep's outputs (CONTRACT section 5, "Sweeps"): DIR/plans/<run id>.json, DIR/results.csv (one row per
run) and DIR/summary.png (min throughput against the first grid key, a line per method, a band over drops).

A row is read back from its plan file alone (``row_from_plan``), so a second call on the same DIR
rebuilds the whole table from the plans it keeps. A run the engine could not finish (its workers kept
dying, or the task raised) is a row with status ``failed`` and no plan file: the next call runs it again.
"""
from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any, Optional

from uav_isac_ros.sweep.spec import Run, Sweep

FIXED_COLUMNS = ("drop", "method", "status", "min_throughput_bits_per_hz", "max_crb_m2", "proven_bound_m2", "seconds",
                 "worker", "reason")


def plan_path(out_dir: Path, run: Run) -> Path:
    return Path(out_dir) / "plans" / f"{run.run_id}.json"


def write_plan(out_dir: Path, run: Run, plan: dict) -> Path:
    """Write a run's PLAN.json atomically (a crash leaves either the whole file or none)."""
    path = plan_path(out_dir, run)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(plan, indent=1) + "\n")  # as uav-isac-plan writes it
    os.replace(tmp, path)
    return path


def read_plan(out_dir: Path, run: Run) -> Optional[dict]:
    """The kept plan of a run, or None (absent or unreadable: then the run is run again)."""
    try:
        plan = json.loads(plan_path(out_dir, run).read_text())
    except (OSError, ValueError):
        return None
    return plan if isinstance(plan, dict) and "status" in plan else None


def row_from_plan(run: Run, plan: dict) -> dict:
    """One results.csv row (grid values first) from a run's plan."""
    meta = plan.get("sweep", {})
    cert = plan.get("certificate") or {}
    bounds = cert.get("per_slot_upper_bound_m2") or []
    row: dict[str, Any] = {"run_id": run.run_id}
    row.update({k: _cell(v) for k, v in run.grid.items()})
    row.update({
        "drop": "" if run.drop is None else run.drop, "method": run.method, "status": plan.get("status", ""),
        "min_throughput_bits_per_hz": _num(plan.get("min_throughput_bits_per_hz")), "max_crb_m2": _num(plan.get("max_crb_m2")),
        "proven_bound_m2": _num(max(bounds) if bounds else None), "seconds": _num(meta.get("seconds")),
        "worker": meta.get("worker", ""), "reason": plan.get("reason", ""),
    })
    return row


def failed_row(run: Run, reason: str) -> dict:
    """The row of a run the engine lost (no plan file)."""
    return row_from_plan(run, {"status": "failed", "reason": reason})


def write_csv(out_dir: Path, sweep: Sweep, rows: list[dict]) -> Path:
    """DIR/results.csv, rows in the sweep's order, written atomically."""
    path = Path(out_dir) / "results.csv"
    tmp = path.with_suffix(".csv.tmp")
    columns = ["run_id"] + sweep.grid_keys + list(FIXED_COLUMNS)
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)
    return path


def read_csv(path: Path) -> list[dict]:
    with Path(path).open(newline="") as f:
        return list(csv.DictReader(f))


def plot_summary(out_dir: Path, sweep: Sweep, rows: list[dict]) -> Path:
    """DIR/summary.png: min throughput against the first grid key; a line per method (and per value of the
    other grid keys) through the median over drops, a band from the smallest to the largest drop."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    first = sweep.grid_keys[0]
    others = [k for k in sweep.grid_keys[1:] if len(sweep.grid[k]) > 1]  # a key of one value names no line
    xs = sweep.grid[first]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xs)
    pos = {_cell(v): (float(v) if numeric else i) for i, v in enumerate(xs)}
    curves: dict[tuple, dict[float, list[float]]] = {}
    for r in rows:
        label = (r["method"],) + tuple(f"{k}={r[k]}" for k in others)
        y = float(r["min_throughput_bits_per_hz"]) if r["min_throughput_bits_per_hz"] not in ("", None) else math.nan
        curves.setdefault(label, {}).setdefault(pos[r[first]], []).append(y)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, pts in curves.items():
        x = np.array(sorted(pts))
        ys = [np.array(pts[v], float) for v in x]
        ok = [np.isfinite(y) for y in ys]
        med = np.array([np.median(y[m]) if m.any() else np.nan for y, m in zip(ys, ok)])
        line, = ax.plot(x, med, marker="o", label=", ".join(label))
        if sweep.drops is not None:
            lo = np.array([y[m].min() if m.any() else np.nan for y, m in zip(ys, ok)])
            hi = np.array([y[m].max() if m.any() else np.nan for y, m in zip(ys, ok)])
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, lw=0)
    if not numeric:
        ax.set_xticks(range(len(xs)), [_cell(v) for v in xs], rotation=20)
    ax.set_xlabel(first)
    ax.set_ylabel("min throughput [bits/Hz]")
    n = sweep.drops.count if sweep.drops is not None else 0
    ax.set_title((f"median over {n} user drop{'s' if n > 1 else ''} (band: lowest to highest)" if n else "one run per point")
                 + "; infeasible runs left out", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(out_dir) / "summary.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _cell(v: Any) -> str:
    """A grid value as a CSV cell: strings as they are, lists and mappings as JSON, numbers by repr."""
    if isinstance(v, str):
        return v
    return json.dumps(v) if isinstance(v, (list, dict)) else repr(v) if isinstance(v, float) else str(v)


def _num(v: Any) -> Any:
    return "" if v is None or (isinstance(v, float) and not math.isfinite(v)) else v

