"""Entry points: ``reproduce()`` (the whole pipeline), ``render()`` (figures and results.md again from
results.json) and the ``python -m uav_isac_ros.reproduce`` command."""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from uav_isac_ros.jobs import EngineError, hms
from uav_isac_ros.reproduce.claims import evaluate_claims
from uav_isac_ros.reproduce.experiments import assemble, build_jobs, miss_follow_up
from uav_isac_ros.reproduce.figures import make_figures
from uav_isac_ros.reproduce.report import write_markdown
from uav_isac_ros.reproduce.runner import run_jobs
from uav_isac_ros.reproduce.settings import DEFAULT_SCENARIO, FIGURES, REPO_ROOT, Settings, base_scenario
from uav_isac_ros.scenario import Scenario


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
              progress: bool = True, command: str = "python -m uav_isac_ros.reproduce --output docs",
              scheduler: Optional[str] = None) -> dict:
    """Run every experiment and write figures, results.json and results.md under ``output_dir``; returns the data.
    With ``scheduler`` (a Dask scheduler's address) the jobs run on that cluster instead of ``workers`` processes."""
    t0 = time.perf_counter()
    date = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    commit = _git_commit()  # before any output is rewritten (else the tree reads "dirty")
    settings = Settings.quick_ci() if quick else Settings.full()
    base = base_scenario(settings, Path(scenario_path))
    out = Path(output_dir)
    jobs, _ = build_jobs(settings, base)
    follow, n_follow = miss_follow_up(settings, base)
    done = run_jobs(jobs, workers, follow, n_follow, progress=progress, scheduler=scheduler)
    data = assemble(settings, base, done)
    data["claims"] = evaluate_claims(data, settings)
    make_figures(data, base, out / "figures")
    data["meta"] = {
        "date_utc": date, "wall_time_s": time.perf_counter() - t0, "quick": quick, "workers": workers, "scheduler": scheduler,
        "cpu_count": os.cpu_count(), "commit": commit, "command": command,
        "scenario_file": (os.path.relpath(Path(scenario_path).resolve(), REPO_ROOT)
                          if Path(scenario_path).resolve().is_relative_to(REPO_ROOT) else str(scenario_path)),
        "python": platform.python_version(), "numpy": np.__version__, "settings": _json_safe(asdict(settings)),
        "time_limit_s": settings.time_limit_s, "scenario": base.to_dict(),
        "figures": {n: f"figures/{n}.png" for n in FIGURES},
    }
    data = {"meta": data["meta"], "experiments": data["experiments"], "claims": data["claims"], "all_runs": data["all_runs"]}
    write_markdown(data, base, out / "results.md")
    data["meta"]["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(_json_safe(data), indent=1) + "\n")
    return data


def render(output_dir: str | Path) -> dict:
    """Rewrite the figures and results.md of ``output_dir`` from its results.json, planning nothing
    (after a change to a figure or to the report's wording; the numbers stay those of the run)."""
    out = Path(output_dir)
    path = out / "results.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} does not exist: run the reproduction first (without --render-only)")
    data = json.loads(path.read_text())
    base = Scenario.from_dict(data["meta"]["scenario"])
    make_figures(data, base, out / "figures")
    write_markdown(data, base, out / "results.md")
    return data


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m uav_isac_ros.reproduce", description="Reproduce the seed's Section V: figures, "
                                "results.json and results.md with the checked claims.")
    p.add_argument("--output", "-o", default="docs", help="output directory (figures/ and results.* are written there)")
    p.add_argument("--quick", action="store_true", help="CI size: 8 slots, L = 3, 2 users, two sweep points, few iterations")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run the jobs on the Dask cluster of this scheduler "
                   "(e.g. tcp://10.0.0.5:8786; its workers need this package) instead of --workers processes")
    p.add_argument("--scenario", default=str(DEFAULT_SCENARIO), help="reference scenario (default config/paper.yaml)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--render-only", action="store_true",
                   help="rewrite the figures and results.md from OUTPUT/results.json without running anything")
    args = p.parse_args(argv)
    if args.render_only:
        try:
            render(args.output)
        except FileNotFoundError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"rewrote {args.output}/results.md and {len(FIGURES)} figures from {args.output}/results.json", file=sys.stderr)
        return 0
    cmd = "python -m uav_isac_ros.reproduce " + " ".join(argv if argv is not None else sys.argv[1:])
    try:
        data = reproduce(args.output, quick=args.quick, workers=args.workers, scenario_path=args.scenario,
                         progress=not args.no_progress, command=cmd.strip(), scheduler=args.scheduler)
    except EngineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    bad = [c for c in data["claims"] if c["holds"] is False]
    print(f"wrote {args.output}/results.md, results.json and {len(FIGURES)} figures in {hms(data['meta']['wall_time_s'])}; "
          f"{len(data['claims']) - len(bad)}/{len(data['claims'])} claims hold", file=sys.stderr)
    return 0

