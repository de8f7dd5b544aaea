"""The layers of docs/architecture.md ("Layers (folders) and what may import what"), checked on the source.

Every module of ``uav_isac_ros/`` and ``msg_adapters/`` is parsed (never imported); each of its imports,
at module level, inside a function or under ``TYPE_CHECKING``, and each ``importlib.import_module`` of a
literal name, must run along the arrows below: a layer may use the layers its arrows reach (``nodes``
may use ``model`` directly), never a layer that reaches it. Every module belongs to a layer (a new
folder is placed here and in the doc). The planning core (all but ``nodes/``) imports neither rclpy nor a
ROS message package; ``msg_adapters/`` imports messages, never rclpy. The checker is a pure function of
module sources, so the last tests feed it a synthetic module with a forbidden import and see it reported.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Iterator, Mapping

import pytest

REPO = Path(__file__).resolve().parents[1]
ROOTS = ("uav_isac_ros", "msg_adapters")

#: layer -> the modules it holds (a dotted prefix; the longest matching prefix decides). Kept in step with
#: the drawing of docs/architecture.md.
LAYERS: dict[str, tuple[str, ...]] = {
    "nodes": ("uav_isac_ros.nodes",),
    "msg_adapters": ("msg_adapters",),
    "operations": ("uav_isac_ros.operations",),
    "sweep": ("uav_isac_ros.sweep", "uav_isac_ros.cli.sweep"),  # the sweeps and their command
    "reproduce": ("uav_isac_ros.reproduce",),
    "cli": ("uav_isac_ros.cli",),
    "export": ("uav_isac_ros.export",),
    "jobs": ("uav_isac_ros.jobs",),
    # planner/: the entry (pipeline, worker, restore, the naive baseline, the result) above the methods ...
    "planner": ("uav_isac_ros.planner",),
    # ... and the frame a method implements and works in, below them (a method never imports the pipeline)
    "planner frame": ("uav_isac_ros.planner.context", "uav_isac_ros.planner.registry", "uav_isac_ros.planner.errors",
                      "uav_isac_ros.planner.records", "uav_isac_ros.planner.status", "uav_isac_ros.planner.problem",
                      "uav_isac_ros.planner.clock"),
    "methods/nlp": ("uav_isac_ros.methods.nlp",),
    "methods/scp": ("uav_isac_ros.methods.scp",),
    "method names": ("uav_isac_ros.methods",),  # methods/__init__.py: METHOD_MODULES, data only
    "check": ("uav_isac_ros.check",),
    "certificate": ("uav_isac_ros.certificate",),
    "flight": ("uav_isac_ros.flight",),
    "plan file": ("uav_isac_ros.plan_json",),  # PLAN.json: schema, writer, readers (at the scenario's level)
    "scenario": ("uav_isac_ros.scenario",),
    "geo": ("uav_isac_ros.geo",),
    "scenario errors": ("uav_isac_ros.scenario_errors",),
    "model": ("uav_isac_ros.model",),
    "paths": ("uav_isac_ros.paths",),
    "package": ("uav_isac_ros",),  # uav_isac_ros/__init__.py: the version
}

#: importer -> the layers it may import directly; it may also use whatever those reach (no arrow back).
ARROWS: dict[str, tuple[str, ...]] = {
    "nodes": ("msg_adapters", "paths"),
    "msg_adapters": ("operations",),
    "operations": ("planner", "flight"),
    "sweep": ("cli", "jobs"),  # a run is uav-isac-plan's main (sweep/runs.py)
    "reproduce": ("cli", "jobs"),  # its figures are the CLI's (cli/plotting.py)
    "cli": ("export", "planner"),
    "export": ("planner",),
    "jobs": (),
    "planner": ("methods/nlp", "methods/scp", "planner frame", "plan file"),
    "methods/nlp": ("methods/scp", "planner frame"),  # the NLP's last resort borrows the SCP feasibility phase
    "methods/scp": ("planner frame",),
    "planner frame": ("check", "scenario", "method names"),
    "method names": (),
    "check": ("certificate",),
    "certificate": ("model",),
    "flight": ("model",),
    "plan file": ("scenario",),
    "scenario": ("geo", "method names"),
    "geo": ("scenario errors", "model"),
    "scenario errors": (),
    "model": (),
    "paths": (),
    "package": (),
}

#: Imports against the arrows that are known and being removed, each naming who removes it. Delete the entry
#: once its import is gone (``test_every_allowed_until_fixed_import_is_still_there`` says when).
ALLOWED_UNTIL_FIXED: set[tuple[str, str]] = set()

#: Top-level names of ROS: the client library, its tools and the interface (message) packages.
ROS_NAMES = ("rclpy", "rcl", "rosidl_runtime_py", "rosidl_parser", "launch", "launch_ros", "tf2_ros", "message_filters",
             "ament_index_python", "builtin_interfaces", "rcl_interfaces", "lifecycle_msgs")
ROS_SUFFIXES = ("_msgs", "_srvs", "_actions", "_interfaces")
#: (module, ROS package) pairs of the core that are not the ROS runtime: paths.py asks the ament index where
#: the colcon install put config/ (only with AMENT_PREFIX_PATH set, guarded by ImportError).
ROS_FREE_EXCEPTIONS = {("uav_isac_ros.paths", "ament_index_python")}


@dataclass(frozen=True)
class Violation:
    module: str
    imported: str
    line: int
    why: str

    def __str__(self) -> str:
        return f"{self.module}:{self.line} imports {self.imported}: {self.why}"


def layer_of(module: str, layers: Mapping[str, tuple[str, ...]] = LAYERS) -> str | None:
    """The layer holding ``module`` (longest matching prefix), or None."""
    best, size = None, -1
    for name, prefixes in layers.items():
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > size:
                best, size = name, len(p)
    return best


def reachable(arrows: Mapping[str, tuple[str, ...]] = ARROWS) -> dict[str, set[str]]:
    """layer -> every layer its arrows reach (itself included)."""
    out = {}
    for start in arrows:
        seen, todo = {start}, [start]
        while todo:
            for nxt in arrows[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        out[start] = seen
    return out


def imports_of(module: str, source: str, is_package: bool, known: frozenset[str]) -> Iterator[tuple[str, int]]:
    """(imported module, line) for every import of ``source``, wherever it stands. ``from a import b`` names
    ``a.b`` when that is a module of ``known``; relative imports are resolved against ``module``."""
    for base, sub, line in _raw_imports(module, source, is_package):
        yield (sub if sub is not None and sub in known else base), line


@lru_cache(maxsize=None)
def _raw_imports(module: str, source: str, is_package: bool) -> tuple[tuple[str, str | None, int], ...]:
    package = module if is_package else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(alias.name, None, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found += [(base, f"{base}.{alias.name}", node.lineno) for alias in node.names]
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and ((isinstance(node.func, ast.Attribute) and node.func.attr == "import_module")
                   or (isinstance(node.func, ast.Name) and node.func.id in ("import_module", "__import__")))):
            found.append((node.args[0].value, None, node.lineno))
    return tuple(found)


def is_ros(name: str) -> bool:
    top = name.split(".")[0]
    return top in ROS_NAMES or top.endswith(ROS_SUFFIXES)


def check_sources(sources: Mapping[str, tuple[str, bool]], layers=LAYERS, arrows=ARROWS,
                  allowed=frozenset(ALLOWED_UNTIL_FIXED)) -> list[Violation]:
    """Every import against the arrows in ``sources`` (module -> (source text, is a package ``__init__``))."""
    known = frozenset(sources)
    reach = reachable(arrows)
    found = []
    for module, (source, is_package) in sorted(sources.items()):
        here = layer_of(module, layers)
        if here is None:
            found.append(Violation(module, "-", 0, "the module belongs to no layer (place it in LAYERS and the doc)"))
            continue
        for name, line in imports_of(module, source, is_package, known):
            if is_ros(name):
                top = name.split(".")[0]
                if here == "nodes" or (here == "msg_adapters" and top != "rclpy") or (module, top) in ROS_FREE_EXCEPTIONS:
                    continue
                found.append(Violation(module, name, line, "ROS in the core (only nodes/ import rclpy; msg_adapters/ "
                                                           "imports messages only)"))
                continue
            if name.split(".")[0] not in ROOTS or (module, name) in allowed:
                continue
            there = layer_of(name, layers)
            if there is None:
                found.append(Violation(module, name, line, "imports a module of no layer"))
            elif there not in reach[here]:
                found.append(Violation(module, name, line, f"layer {here!r} may not use layer {there!r}"))
    return found


@lru_cache(maxsize=1)
def package_sources() -> dict[str, tuple[str, bool]]:
    out = {}
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            parts = list(path.relative_to(REPO).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts = parts[:-1]
            out[".".join(parts)] = (path.read_text(), is_package)
    return out


def all_imports() -> set[tuple[str, str]]:
    sources = package_sources()
    known = frozenset(sources)
    return {(m, name) for m, (src, pkg) in sources.items() for name, _ in imports_of(m, src, pkg, known)}


# -- the package ---------------------------------------------------------------------------------------------


def test_every_import_of_the_package_runs_along_the_arrows_of_the_architecture():
    found = check_sources(package_sources())
    assert not found, "imports against docs/architecture.md:\n" + "\n".join(map(str, found))


def test_the_arrows_have_no_circle_and_name_only_layers():
    assert set(ARROWS) == set(LAYERS)
    assert all(set(targets) <= set(LAYERS) for targets in ARROWS.values())
    reach = reachable()
    for a in ARROWS:
        for b in reach[a] - {a}:
            assert a not in reach[b], f"the arrows run both ways between {a!r} and {b!r}"


def import_circles(sources: Mapping[str, tuple[str, bool]]) -> list[list[str]]:
    """The circles between modules (every import, deferred ones included, and the package ``__init__``
    modules Python runs before an imported module), each as its sorted modules."""
    graph: dict[str, set[str]] = {}
    known = frozenset(sources)
    for module, (source, is_package) in sources.items():
        for name, _ in imports_of(module, source, is_package, known):
            parts = name.split(".")
            for target in (".".join(parts[:i]) for i in range(1, len(parts) + 1)):
                if target in sources and target != module and not module.startswith(target + "."):
                    graph.setdefault(module, set()).add(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return circles


def test_no_two_modules_import_each_other_through_a_circle():
    assert import_circles(package_sources()) == []


def test_nothing_in_model_imports_scenario_but_the_known_one():
    found = {(m, n) for m, n in all_imports()
             if layer_of(m) == "model" and layer_of(n) in ("scenario", "scenario errors") and n.startswith("uav_isac_ros")}
    assert found <= ALLOWED_UNTIL_FIXED


def test_every_allowed_until_fixed_import_is_still_there():
    """An entry of ALLOWED_UNTIL_FIXED whose import is gone must leave the list (the exception is not kept)."""
    gone = ALLOWED_UNTIL_FIXED - all_imports()
    assert not gone, f"fixed: delete {sorted(gone)} from ALLOWED_UNTIL_FIXED in test/test_layers.py"


# -- the checker catches what it should ----------------------------------------------------------------------


def with_module(module: str, source: str, is_package: bool = False) -> dict[str, tuple[str, bool]]:
    return {**package_sources(), module: (source, is_package)}


@pytest.mark.parametrize("module, source, imported", [
    # the judge importing a method (module level)
    ("uav_isac_ros.check.bad", "from uav_isac_ros.methods.nlp.exchange import Exchange\n", "uav_isac_ros.methods.nlp.exchange"),
    # a method importing the pipeline, inside a function
    ("uav_isac_ros.methods.scp.bad", "def f():\n    from uav_isac_ros.planner.pipeline import plan\n    return plan\n",
     "uav_isac_ros.planner.pipeline"),
    # model/ importing the input schema, relatively
    ("uav_isac_ros.model.bad", "from ..scenario import Scenario\n", "uav_isac_ros.scenario"),
    # the core using ROS, under an if
    ("uav_isac_ros.operations.bad", "import os\nif os.environ.get('X'):\n    import rclpy.node\n", "rclpy.node"),
    ("uav_isac_ros.planner.bad", "from std_msgs.msg import String\n", "std_msgs.msg"),
    # the adapters may use messages, never rclpy
    ("msg_adapters.bad", "from rclpy.time import Time\n", "rclpy.time"),
    # geo/inputs back to scenario (the circle that was cut), and the jobs engine back to the reproduction
    ("uav_isac_ros.geo.bad", "import uav_isac_ros.scenario as s\n", "uav_isac_ros.scenario"),
    ("uav_isac_ros.jobs.bad", "import importlib\nm = importlib.import_module('uav_isac_ros.reproduce.jobs')\n",
     "uav_isac_ros.reproduce.jobs"),
    # the adapters importing a node
    ("msg_adapters.bad", "from uav_isac_ros.nodes import base\n", "uav_isac_ros.nodes.base"),
])
def test_the_checker_reports_a_forbidden_import(module, source, imported):
    found = check_sources(with_module(module, source))
    assert [(v.module, v.imported) for v in found] == [(module, imported)], found


def test_the_checker_accepts_an_import_along_the_arrows_and_reports_a_module_of_no_layer():
    ok = "from uav_isac_ros.model.crb import crb_m2\nfrom uav_isac_ros.planner.context import PlanContext\n"
    assert check_sources(with_module("uav_isac_ros.methods.scp.fine", ok)) == []
    assert check_sources(with_module("msg_adapters.fine", "from geometry_msgs.msg import Point\n")) == []
    found = check_sources({"uav_isac_ros_extra.thing": ("import os\n", False)})
    assert [v.why for v in found] == ["the module belongs to no layer (place it in LAYERS and the doc)"]


def test_the_circles_that_were_cut_would_be_reported():
    """geo/inputs.py importing ScenarioError from scenario.py again (inside a function: still a circle), and
    the job engine using the reproduction's clock format as sweep/engine.py did."""
    sources = package_sources()
    geo, is_package = sources["uav_isac_ros.geo.inputs"]
    back = with_module("uav_isac_ros.geo.inputs", geo + "\n\ndef f():\n    from uav_isac_ros.scenario import ScenarioError\n", is_package)
    assert any({"uav_isac_ros.geo.inputs", "uav_isac_ros.scenario"} <= set(c) for c in import_circles(back))
    progress, _ = sources["uav_isac_ros.jobs.progress"]
    back = with_module("uav_isac_ros.jobs.progress", progress + "\nfrom uav_isac_ros.reproduce.run import main\n")
    assert any({"uav_isac_ros.jobs.progress", "uav_isac_ros.reproduce.run"} <= set(c) for c in import_circles(back))
    assert [(v.module, v.imported) for v in check_sources(back)] == [("uav_isac_ros.jobs.progress", "uav_isac_ros.reproduce.run")]


def test_the_known_violation_is_reported_without_its_exception():
    found = check_sources(package_sources(), allowed=frozenset())
    assert {(v.module, v.imported) for v in found} == ALLOWED_UNTIL_FIXED
