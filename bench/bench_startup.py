"""Start-up benchmark (issue 14, point 3; issue 24, point 5): what a whole process pays before and around the plan.

**imports** (target: ``uav-isac-plan`` imports at most 0.5 s, ``-X importtime``, bytecode cached): the
project's bytecode is compiled first (``compileall``; the child processes run without
``PYTHONDONTWRITEBYTECODE`` and with this tree first on ``PYTHONPATH``) and each command runs once
unmeasured, then ``--imports-repeat`` times, interleaved so that a load that comes and goes hits all
alike. Per run, the sum of the top-level cumulative times of ``-X importtime``:

* ``uav-isac-plan config/paper.yaml --quiet --output PLAN.json`` (``default``, the whole run): every
  import the process pays, the lazy ones inside the plan included (CasADi, numpy.random, SciPy's HiGHS
  extension), and the same without the interpreter's own start-up (the top-level modules a bare
  ``python -c pass`` imports: ``site`` with the venv's ``.pth`` hooks, ``encodings``); the latter is the
  target's figure, the CLI's imports;
* ``uav-isac-plan --help`` (argparse and the method names only);
* the floor: ``import numpy, casadi, yaml`` alone, what a default plan cannot do without.

Min and median are printed against 0.5 s, with the top-level imports of the plan that cost most
(cumulative, the median over the runs), the packages by self time and which heavy modules the
default run loaded (scipy.optimize, scipy.sparse, cvxpy, matplotlib, ...).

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
import importlib.util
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
IMPORT_TARGET_S = 0.5
# what a default plan cannot do without: the arrays, the NLP (CasADi, IPOPT) and the scenario file (the schedule's
# LP is SciPy's HiGHS extension, loaded alone, about 15 ms); imported alone, they are the floor of the import time
FLOOR_MODULES = ("numpy", "casadi", "yaml")
WATCHED = ("cvxpy", "casadi", "scipy.optimize", "scipy.sparse", "scipy.linalg", "scipy.spatial", "scipy.stats", "matplotlib")
READY = {"planner": "planner ready", "sensing": "sensing ready"}
_IMPORT_LINE = re.compile(r"import time:\s+(\d+) \|\s+(\d+) \|( *)(\S+)")


def child_env() -> dict:
    """The environment of the measured processes: this tree first on PYTHONPATH (not the venv's editable
    install of another checkout), bytecode written and read (no PYTHONDONTWRITEBYTECODE)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])
    return env


def command(name: str) -> tuple[list[str], str]:
    """The argv prefix that runs console script ``name`` under this interpreter, and how it was found."""
    module, func = ENTRY_POINTS[name]
    script = Path(sys.executable).parent / name
    if script.is_file() and f"from {module} import {func}" in script.read_text(errors="replace"):
        return [sys.executable, str(script)], str(script)
    code = f"import sys; from {module} import {func}; sys.argv[0] = {name!r}; sys.exit({func}())"
    return [sys.executable, "-c", code], f"python -c 'from {module} import {func}' ({script} is missing or stale)"


def import_times(stderr: str, exclude: frozenset = frozenset()) -> tuple[float, float, Counter, dict]:
    """From ``-X importtime`` output: (sum of the top-level cumulative times, sum of the self times, self time per
    top-level package, cumulative time per top-level module), s; top-level modules in ``exclude`` (and what they
    imported) are left out of all four."""
    top = total_self = 0
    per_package: Counter = Counter()
    per_top: dict = {}
    pending: list = []  # (self, package) of lines below the next top-level one (importtime prints children first)
    for line in stderr.splitlines():
        m = _IMPORT_LINE.match(line)
        if not m:
            continue
        self_us, cumulative_us, indent, name = int(m[1]), int(m[2]), len(m[3]), m[4]
        pending.append((self_us, name.split(".", 1)[0]))
        if indent != 1:
            continue
        if name not in exclude:
            top += cumulative_us
            per_top[name] = per_top.get(name, 0.0) + cumulative_us / 1e6
            for own, package in pending:
                total_self += own
                per_package[package] += own / 1e6
        pending = []
    return top / 1e6, total_self / 1e6, per_package, per_top


def summary(values: list[float]) -> dict:
    return {"min": min(values), "median": statistics.median(values), "max": max(values), "runs": values}


def compile_bytecode() -> dict:
    """Compile the project's modules (what ``pip install`` does for an installed package) and say whether the
    bytecode of the CLI's module is there and current."""
    subprocess.run([sys.executable, "-m", "compileall", "-q", "uav_isac_ros", "msg_adapters"], cwd=ROOT, env=child_env(),
                   check=True, capture_output=True)
    source = ROOT / "uav_isac_ros" / "cli" / "plan.py"
    cached = Path(importlib.util.cache_from_source(str(source)))
    return {"pyc": str(cached.relative_to(ROOT)), "cached": cached.is_file() and cached.stat().st_mtime >= source.stat().st_mtime}


# the replay: the plan's top-level imports in the plan's order, then SciPy's HiGHS extension as the first schedule
# loads it (from its file, which -X importtime does not see); wall and CPU time of each part, as JSON
_REPLAY = """
import json, sys, time
w0, c0 = time.perf_counter(), time.process_time()
for name in json.loads(sys.argv[1]):
    __import__(name)
w1, c1 = time.perf_counter(), time.process_time()
from uav_isac_ros.model import schedule
w2, c2 = time.perf_counter(), time.process_time()
assert schedule._highs_core() is not None
w3, c3 = time.perf_counter(), time.process_time()
print(json.dumps({"imports_wall_s": w1 - w0 + w2 - w1, "imports_cpu_s": c1 - c0 + c2 - c1, "highs_wall_s": w3 - w2,
                  "highs_cpu_s": c3 - c2}))
"""


def _top_level_order(stderr: str, exclude: frozenset) -> list[str]:
    """The top-level modules of an ``-X importtime`` run in the order they were imported, ``exclude`` left out."""
    names = [m[4] for m in map(_IMPORT_LINE.match, stderr.splitlines()) if m and len(m[3]) == 1]
    return [n for n in dict.fromkeys(names) if n not in exclude]


def bench_imports(repeat: int, workdir: Path) -> dict:
    prefix, how = command("uav-isac-plan")
    env = child_env()
    bytecode = compile_bytecode()
    out = workdir / "imports.json"
    argvs = {"plan": [prefix[0], "-X", "importtime", *prefix[1:], str(SCENARIO), "--quiet", "--output", str(out)],
             "help": [prefix[0], "-X", "importtime", *prefix[1:], "--help"],
             "floor": [sys.executable, "-X", "importtime", "-c", "import " + ", ".join(FLOOR_MODULES)],
             "bare": [sys.executable, "-X", "importtime", "-c", "pass"]}

    def run(key: str) -> str:
        proc = subprocess.run(argvs[key], capture_output=True, text=True, cwd=ROOT, env=env)
        if proc.returncode != 0:
            raise RuntimeError(f"{key} failed (exit {proc.returncode}): {proc.stderr[-2000:]}")
        return proc.stderr

    startup = frozenset(import_times(run("bare"))[3])  # the interpreter's own top-level imports (site, encodings, ...)
    for key in ("plan", "help", "floor"):  # unmeasured: the page cache and any bytecode still missing
        run(key)
    order = _top_level_order(run("plan"), startup)
    argvs["replay"] = [sys.executable, "-c", _REPLAY, json.dumps(order)]
    figures: dict = {"plan": [], "plan_cli": [], "plan_cli_highs": [], "help": [], "floor": [], "highs": [],
                     "replay_wall": [], "replay_cpu": []}
    per_top_runs: dict = {}
    per_package_runs: dict = {}
    modules: set = set()
    for _ in range(repeat):
        err = run("plan")
        total = import_times(err)[0]
        cli, _, per_package, per_top = import_times(err, exclude=startup)
        figures["plan"].append(total)
        figures["plan_cli"].append(cli)
        for name, t in per_top.items():
            per_top_runs.setdefault(name, []).append(t)
        for name, t in per_package.items():
            per_package_runs.setdefault(name, []).append(t)
        modules |= set(re.findall(r"\|\s*(\S+)$", err, re.M))
        replay = subprocess.run(argvs["replay"], capture_output=True, text=True, cwd=ROOT, env=env, check=True)
        replayed = json.loads(replay.stdout.strip().splitlines()[-1])
        figures["highs"].append(replayed["highs_wall_s"])
        figures["plan_cli_highs"].append(cli + replayed["highs_wall_s"])
        figures["replay_wall"].append(replayed["imports_wall_s"] + replayed["highs_wall_s"])
        figures["replay_cpu"].append(replayed["imports_cpu_s"] + replayed["highs_cpu_s"])
        figures["help"].append(import_times(run("help"), exclude=startup)[0])
        figures["floor"].append(import_times(run("floor"), exclude=startup)[0])
    top_modules = sorted(((statistics.median(v), k) for k, v in per_top_runs.items()), reverse=True)[:12]
    packages = sorted(((statistics.median(v), k) for k, v in per_package_runs.items()), reverse=True)[:8]
    return {"command": "python -X importtime uav-isac-plan config/paper.yaml --quiet --output PLAN.json",
            "launcher": how, "bytecode": bytecode, "interpreter_startup_modules": sorted(startup),
            "target_s": IMPORT_TARGET_S,
            "plan_all_top_level_cumulative_s": summary(figures["plan"]),
            "plan_cli_top_level_cumulative_s": summary(figures["plan_cli"]),
            "highs_extension_load_s": summary(figures["highs"]),
            "plan_cli_with_highs_s": summary(figures["plan_cli_highs"]),
            "replayed_modules": order,
            "replay_wall_s": summary(figures["replay_wall"]), "replay_cpu_s": summary(figures["replay_cpu"]),
            "help_cli_top_level_cumulative_s": summary(figures["help"]),
            "floor_modules": list(FLOOR_MODULES), "floor_top_level_cumulative_s": summary(figures["floor"]),
            "top_level_modules_cumulative_median_s": {k: v for v, k in top_modules},
            "packages_self_median_s": {k: v for v, k in packages},
            "loaded": {m: any(x == m or x.startswith(m + ".") for x in modules) for m in WATCHED}}


def _children_cpu_s() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_plan(prefix: list[str], scenario: Path, method: str, out: Path) -> tuple[float, float, dict]:
    """Wall time and CPU time (user + system) of one whole ``uav-isac-plan`` process, and its PLAN.json."""
    cpu0 = _children_cpu_s()
    t0 = time.perf_counter()
    proc = subprocess.run([*prefix, str(scenario), "--method", method, "--quiet", "--output", str(out)],
                          capture_output=True, text=True, cwd=ROOT, env=child_env())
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
    env["PYTHONPATH"] = child_env()["PYTHONPATH"]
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
        n = len(r["plan_cli_top_level_cumulative_s"]["runs"])
        rows = (("plan_cli_with_highs_s", "uav-isac-plan config/paper.yaml (default, whole run), the CLI's imports "
                 "and SciPy's HiGHS extension", f"<= {IMPORT_TARGET_S}"),
                ("plan_cli_top_level_cumulative_s", "the same without the extension (what -X importtime shows)", ""),
                ("highs_extension_load_s", "SciPy's HiGHS extension, loaded from its file (not seen by -X importtime)", ""),
                ("plan_all_top_level_cumulative_s", "the plan's imports with the interpreter's start-up (site, encodings), "
                 "without the extension", ""),
                ("replay_wall_s", "(no -X importtime) the plan's top-level imports replayed in order + the extension, wall",
                 f"<= {IMPORT_TARGET_S}"),
                ("replay_cpu_s", "the same, CPU time (less sensitive to the load)", ""),
                ("help_cli_top_level_cumulative_s", "uav-isac-plan --help, the CLI's imports", f"<= {IMPORT_TARGET_S}"),
                ("floor_top_level_cumulative_s", f"`import {', '.join(FLOOR_MODULES)}` alone (the floor)", ""))
        for key, label, target in rows:
            f = r[key]
            tool = "" if label.startswith(("(no", "the same, CPU", "SciPy's")) else "`-X importtime` "
            print(f"| {tool}{label.removeprefix('(no -X importtime) ')} [s] | {f['min']:.3f} | {f['median']:.3f} | {target} | {n} |")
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
        met = r["plan_cli_with_highs_s"]["median"] <= IMPORT_TARGET_S
        print(f"\nimports: {r['launcher']}; bytecode {r['bytecode']['pyc']} "
              f"{'cached' if r['bytecode']['cached'] else 'NOT cached'}; target {IMPORT_TARGET_S} s on the median: "
              f"{'met' if met else 'not met'} (the machine's load: see the load averages)")
        print("top-level imports of the plan, cumulative, median [s]: "
              + ", ".join(f"{k} {v:.3f}" for k, v in r["top_level_modules_cumulative_median_s"].items()))
        print("self time per package, median [s]: " + ", ".join(f"{k} {v:.3f}" for k, v in r["packages_self_median_s"].items()))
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
