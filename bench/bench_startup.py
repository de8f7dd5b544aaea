"""Start-up benchmark (issue 14, point 3): what a whole process pays before and around the plan.

**imports**: ``python -X importtime uav-isac-plan config/paper.yaml --quiet --output PLAN.json``
(``default``, the whole run), ``--imports-repeat`` times; per run the sum of the top-level cumulative
times (the figure of the target, <= 0.5 s) and the sum of the self times, min and median, and the
top-level packages that cost most (self times, in the fastest run).

**wall**: the whole process (``uav-isac-plan ... --quiet --output``), median of ``--repeat`` runs, of
``default`` on ``config/paper.yaml`` and of the seed's algorithm as published (``--method paper``
on a temporary copy with ``max_iterations: 15``), the runs interleaved so that a load shared by
both is shared fairly. The ratio is paper's median over default's: default's whole run is the time
it takes to reach paper's 15-iteration value, provided its min throughput is at least paper's (both
values are printed; the target is >= 20x).

**nodes**: ``planner`` and ``sensing`` started as users start them (``--ros-args --params-file
config/params.yaml``), each on its own free ROS domain with discovery on this machine only
(``nodes.domain.isolated_env``): the time from the start of the process to its "ready" log line,
median of ``--node-repeat``; then SIGINT and wait for the exit.

The console scripts of ``.venv/bin`` are used when they point at the modules of this layout
(``setup.py``); a script left from an older install (``pip install -e .`` not re-run after the
reorganization) is replaced by ``python -c "from MODULE import main; ..."``, which is what the
script would run, and the output says so. Prints a markdown table; results go to
``bench/startup_results.json``. Seconds depend on the machine and on its load (printed).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import re
import resource
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from uav_isac_ros.nodes.domain import free_domain_id, isolated_env  # noqa: E402

SCENARIO = ROOT / "config" / "paper.yaml"
PARAMS = ROOT / "config" / "params.yaml"
ENTRY_POINTS = {"uav-isac-plan": ("uav_isac_ros.cli.plan", "main"), "planner": ("uav_isac_ros.nodes.launch", "planner"),
                "sensing": ("uav_isac_ros.nodes.launch", "sensing")}  # as setup.py's console_scripts
PAPER_ITERATIONS = 15
# what a default plan cannot do without: the arrays, the LP of the schedule (scipy.optimize.linprog, HiGHS),
# the NLP (CasADi, IPOPT) and the scenario file; imported alone, they are the floor of the import time
FLOOR_MODULES = ("numpy", "scipy.optimize", "casadi", "yaml")
READY = {"planner": "planner ready", "sensing": "sensing ready"}
_IMPORT_LINE = re.compile(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)")


def command(name: str) -> tuple[list[str], str]:
    """The argv prefix that runs console script ``name`` under this interpreter, and how it was found."""
    module, func = ENTRY_POINTS[name]
    script = Path(sys.executable).parent / name
    if script.is_file() and f"from {module} import {func}" in script.read_text(errors="replace"):
        return [sys.executable, str(script)], str(script)
    code = f"import sys; from {module} import {func}; sys.argv[0] = {name!r}; sys.exit({func}())"
    return [sys.executable, "-c", code], f"python -c 'from {module} import {func}' ({script} is missing or stale)"


def import_times(stderr: str) -> tuple[float, float, Counter]:
    """(sum of the top-level cumulative times, sum of the self times, self time per top-level package), s."""
    top = total_self = 0
    per_package: Counter = Counter()
    for line in stderr.splitlines():
        m = _IMPORT_LINE.match(line)
        if not m:
            continue
        self_us, cumulative_us, indent, name = int(m[1]), int(m[2]), len(m[3]), m[4]
        total_self += self_us
        per_package[name.split(".", 1)[0]] += self_us
        if indent == 1:
            top += cumulative_us
    return top / 1e6, total_self / 1e6, Counter({k: v / 1e6 for k, v in per_package.items()})


def summary(values: list[float]) -> dict:
    return {"min": min(values), "median": statistics.median(values), "max": max(values), "runs": values}


def bench_imports(repeat: int, workdir: Path) -> dict:
    prefix, how = command("uav-isac-plan")
    argv = [prefix[0], "-X", "importtime", *prefix[1:], str(SCENARIO), "--quiet", "--output", str(workdir / "imports.json")]
    floor_argv = [sys.executable, "-X", "importtime", "-c", "import " + ", ".join(FLOOR_MODULES)]
    tops, selfs, floors, best = [], [], [], None
    for _ in range(repeat):  # interleaved with the floor, so that both see the same load
        proc = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT)
        if proc.returncode != 0:
            raise RuntimeError(f"uav-isac-plan failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
        top, total_self, per_package = import_times(proc.stderr)
        tops.append(top)
        selfs.append(total_self)
        if best is None or top < best[0]:
            best = (top, per_package)
        floor = subprocess.run(floor_argv, capture_output=True, text=True, cwd=ROOT)
        floors.append(import_times(floor.stderr)[0])
    modules = sorted(set(re.findall(r"\|\s*(\S+)$", proc.stderr, re.M)))
    watched = ("cvxpy", "casadi", "scipy.optimize", "scipy.spatial", "scipy.stats", "matplotlib")
    return {"command": "python -X importtime uav-isac-plan config/paper.yaml --quiet --output PLAN.json",
            "launcher": how, "top_level_cumulative_s": summary(tops), "self_sum_s": summary(selfs),
            "floor_modules": list(FLOOR_MODULES), "floor_top_level_cumulative_s": summary(floors),
            "packages_self_s": dict(best[1].most_common(8)),
            "loaded": {m: any(x == m or x.startswith(m + ".") for x in modules) for m in watched}}


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_plan(prefix: list[str], scenario: Path, method: str, out: Path) -> tuple[float, float, dict]:
    """Wall time and CPU time (user + system) of one whole ``uav-isac-plan`` process, and its PLAN.json."""
    cpu0 = _children_cpu_s()
    t0 = time.perf_counter()
    proc = subprocess.run([*prefix, str(scenario), "--method", method, "--quiet", "--output", str(out)],
                          capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    cpu = _children_cpu_s() - cpu0
    if proc.returncode != 0:
        raise RuntimeError(f"uav-isac-plan --method {method} failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
    return wall, cpu, json.loads(out.read_text())


def bench_wall(repeat: int, workdir: Path) -> dict:
    prefix, how = command("uav-isac-plan")
    data = yaml.safe_load(SCENARIO.read_text())
    data["max_iterations"] = PAPER_ITERATIONS
    paper_scenario = workdir / "paper_15_iterations.yaml"
    paper_scenario.write_text(yaml.safe_dump(data))
    walls = {"default": [], "paper": []}
    cpus = {"default": [], "paper": []}
    plans = {}
    for _ in range(repeat):  # interleaved: a load that comes and goes hits both methods alike
        for method, scenario in (("default", SCENARIO), ("paper", paper_scenario)):
            wall, cpu, plan = run_plan(prefix, scenario, method, workdir / f"{method}.json")
            walls[method].append(wall)
            cpus[method].append(cpu)
            plans[method] = plan
    u = {m: plans[m]["min_throughput_bits_per_hz"] for m in plans}
    med = {m: statistics.median(walls[m]) for m in walls}
    reaches = u["default"] >= u["paper"]
    return {"launcher": how, "paper_max_iterations": PAPER_ITERATIONS,
            "wall_s": {m: summary(walls[m]) for m in walls}, "cpu_s": {m: summary(cpus[m]) for m in cpus},
            "min_throughput_bits_per_hz": u, "status": {m: plans[m]["status"] for m in plans},
            "paper_iterations": max((r["iteration"] for r in plans["paper"]["iterations"] if r["phase"] == "scp"), default=0),
            "default_reaches_paper": reaches,
            "ratio_median": med["paper"] / med["default"] if reaches else None,
            "ratio_of_minima": min(walls["paper"]) / min(walls["default"]) if reaches else None,
            "cpu_ratio_median": statistics.median(cpus["paper"]) / statistics.median(cpus["default"]) if reaches else None}


def _watch(proc: subprocess.Popen, pattern: str, t0: float, seen: dict, lines: list) -> None:
    for line in proc.stdout:
        lines.append(line.rstrip())
        if "ready_s" not in seen and pattern in line:
            seen["ready_s"] = time.perf_counter() - t0
            seen["event"].set()
    seen["event"].set()  # the process ended (with or without the line)


def start_to_ready(name: str, log_dir: Path, timeout_s: float) -> dict:
    prefix, how = command(name)
    domain = free_domain_id(seed=os.getpid() + int(time.time() * 1000))
    env = isolated_env(domain)
    env["ROS_LOG_DIR"] = str(log_dir)
    seen: dict = {"event": threading.Event()}
    lines: list[str] = []
    t0 = time.perf_counter()
    proc = subprocess.Popen([*prefix, "--ros-args", "--params-file", str(PARAMS)], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
    reader = threading.Thread(target=_watch, args=(proc, READY[name], t0, seen, lines), daemon=True)
    reader.start()
    seen["event"].wait(timeout_s)
    ready = seen.get("ready_s")
    t_stop = time.perf_counter()
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        code = proc.wait(timeout=20.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        code = proc.wait()
    reader.join(timeout=5.0)
    if ready is None:
        raise RuntimeError(f"{name} did not log {READY[name]!r} within {timeout_s} s (exit {code}):\n" + "\n".join(lines[-20:]))
    return {"ready_s": ready, "stop_s": time.perf_counter() - t_stop, "exit_code": code, "domain": domain, "launcher": how}


def bench_nodes(repeat: int, timeout_s: float, workdir: Path) -> dict:
    out = {}
    for name in ("planner", "sensing"):
        runs = [start_to_ready(name, workdir, timeout_s) for _ in range(repeat)]
        out[name] = {"launcher": runs[0]["launcher"], "ready_s": summary([r["ready_s"] for r in runs]),
                     "stop_s": summary([r["stop_s"] for r in runs]), "exit_codes": [r["exit_code"] for r in runs]}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="*", default=["imports", "wall", "nodes"], choices=["imports", "wall", "nodes"])
    ap.add_argument("--imports-repeat", type=int, default=5)
    ap.add_argument("--repeat", type=int, default=5, help="runs of each method for the wall times (median)")
    ap.add_argument("--node-repeat", type=int, default=3)
    ap.add_argument("--node-timeout", type=float, default=60.0, help="seconds to wait for a node's ready line")
    ap.add_argument("--output", default=str(Path(__file__).with_name("startup_results.json")))
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    results: dict = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"), "machine": platform.machine(),
                     "cpus": os.cpu_count(), "python": platform.python_version(), "load_average_before": load_before}
    print(f"# bench_startup, {results['date']}, {results['machine']}, {results['cpus']} CPUs, python {results['python']}, "
          f"load average {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}")
    with tempfile.TemporaryDirectory(prefix="bench_startup_") as tmp:
        workdir = Path(tmp)
        if "imports" in args.parts:
            results["imports"] = bench_imports(args.imports_repeat, workdir)
        if "wall" in args.parts:
            results["wall"] = bench_wall(args.repeat, workdir)
        if "nodes" in args.parts:
            results["nodes"] = bench_nodes(args.node_repeat, args.node_timeout, workdir)
    results["load_average_after"] = os.getloadavg()

    print("\n| figure | min | median | target | runs |")
    print("|---|---|---|---|---|")
    if "imports" in results:
        r = results["imports"]
        n = len(r["top_level_cumulative_s"]["runs"])
        top, own = r["top_level_cumulative_s"], r["self_sum_s"]
        print(f"| `-X importtime` uav-isac-plan (default), sum of top-level cumulative [s] | {top['min']:.3f} | "
              f"{top['median']:.3f} | <= 0.5 | {n} |")
        print(f"| `-X importtime` uav-isac-plan (default), sum of self times [s] | {own['min']:.3f} | "
              f"{own['median']:.3f} | | {n} |")
        fl = r["floor_top_level_cumulative_s"]
        print(f"| `-X importtime` of `import {', '.join(FLOOR_MODULES)}` alone (the floor) [s] | {fl['min']:.3f} | "
              f"{fl['median']:.3f} | | {n} |")
    if "wall" in results:
        r = results["wall"]
        for m in ("default", "paper"):
            w = r["wall_s"][m]
            label = "default" if m == "default" else f"paper (max_iterations {PAPER_ITERATIONS})"
            print(f"| whole process, {label} [s] | {w['min']:.2f} | {w['median']:.2f} | | {len(w['runs'])} |")
        ratio = "-" if r["ratio_median"] is None else f"{r['ratio_median']:.1f}x"
        ratio_min = "-" if r["ratio_of_minima"] is None else f"{r['ratio_of_minima']:.1f}x"
        for m in ("default", "paper"):
            w = r["cpu_s"][m]
            print(f"| CPU time (user + system), {m} [s] | {w['min']:.2f} | {w['median']:.2f} | | {len(w['runs'])} |")
        print(f"| paper / default (time to reach paper's {PAPER_ITERATIONS}-iteration value) | {ratio_min} (of minima) | "
              f"{ratio} | >= 20x | {len(r['wall_s']['default']['runs'])} |")
        if r["cpu_ratio_median"] is not None:
            print(f"| paper / default, CPU time | | {r['cpu_ratio_median']:.1f}x | | {len(r['cpu_s']['default']['runs'])} |")
    if "nodes" in results:
        for name, r in results["nodes"].items():
            w = r["ready_s"]
            print(f"| `{name}` start to ready [s] | {w['min']:.2f} | {w['median']:.2f} | | {len(w['runs'])} |")
    if "imports" in results:
        r = results["imports"]
        pk = ", ".join(f"{k} {v:.3f}" for k, v in r["packages_self_s"].items())
        print(f"\nimports: {r['launcher']}; self time per package (fastest run) [s]: {pk}")
        print("loaded by the default run: " + ", ".join(f"{k} {'yes' if v else 'no'}" for k, v in r["loaded"].items()))
    if "wall" in results:
        r = results["wall"]
        print(f"wall: {r['launcher']}; min throughput default {r['min_throughput_bits_per_hz']['default']:.4f}, "
              f"paper {r['min_throughput_bits_per_hz']['paper']:.4f} bits/Hz ({r['paper_iterations']} iterations, "
              f"{r['status']['paper']}); default reaches paper's value: {'yes' if r['default_reaches_paper'] else 'no'}")
    if "nodes" in results:
        for name, r in results["nodes"].items():
            print(f"{name}: {r['launcher']}; exit codes after SIGINT {r['exit_codes']}, "
                  f"SIGINT to exit median {r['stop_s']['median']:.2f} s")
    la = results["load_average_after"]
    print(f"load average after: {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}")
    Path(args.output).write_text(json.dumps(results, indent=1) + "\n")
    print(f"results: {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
