"""A sweep file: parse, validate and expand into runs (CONTRACT section 5, "Sweeps").

    base: paper.yaml            # a scenario file (relative to the sweep file) or a scenario mapping
    grid:                       # scenario key: list of values; the runs are their Cartesian product
      crb_max_m2: [2.5, 5, 10]
    user_drops: {count: 10, seed: 0, box: [-200, -200, 200, 200], users: 5}   # optional random user layouts
    methods: [default]          # optional, default [default]

Every error is a ``SweepError`` naming the key (``grid.crb_max_m2[1]``, ``user_drops.box``, ...),
raised before any run: every run's scenario is validated by ``Scenario.from_dict`` here.
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
import yaml

from uav_isac_ros.scenario import LIST_KEYS, METHODS, SCALAR_KEYS, Scenario, ScenarioError

SWEEP_KEYS = ("base", "grid", "user_drops", "methods")
DROP_KEYS = ("count", "seed", "box", "users")
METHOD_COST = {"paper": 7.5, "scp": 3.0, "taylor-adaptive": 2.0, "taylor-fixed": 2.0, "default": 1.0}


class SweepError(ValueError):
    """Bad sweep input; ``key`` names the key of the sweep file (dotted path for nested items)."""

    def __init__(self, key: str, problem: str):
        self.key = key
        self.problem = problem
        super().__init__(f"sweep key '{key}': {problem}")


@dataclass(frozen=True)
class UserDrops:
    """Random user layouts: drop k places ``users`` users uniformly in ``box_m`` = (xmin, ymin, xmax, ymax),
    drawn from ``numpy.random.default_rng([seed, k])`` (drop k is the same whatever ``count`` is)."""

    count: int
    seed: int
    box_m: tuple[float, float, float, float]
    users: int

    def layout_m(self, drop: int) -> list[list[float]]:
        rng = np.random.default_rng([self.seed, drop])
        xmin, ymin, xmax, ymax = self.box_m
        xy = rng.uniform((xmin, ymin), (xmax, ymax), size=(self.users, 2))
        return [[float(x), float(y)] for x, y in xy]


@dataclass(frozen=True)
class Run:
    """One run: a grid combination, a drop (or None) and a method; ``scenario`` is the whole mapping."""

    run_id: str
    grid: dict
    drop: Optional[int]
    method: str
    scenario: dict
    cost: float


@dataclass(frozen=True)
class Sweep:
    """A validated sweep; ``runs()`` expands it (grid x drops x methods, in that nesting order)."""

    base: dict
    grid: dict
    drops: Optional[UserDrops]
    methods: tuple[str, ...]

    @property
    def grid_keys(self) -> list[str]:
        return list(self.grid)

    def runs(self) -> list[Run]:
        out = []
        drops = range(self.drops.count) if self.drops is not None else [None]
        for combo in itertools.product(*self.grid.values()):
            values = dict(zip(self.grid, combo))
            for drop in drops:
                changes = dict(values)
                if drop is not None:
                    changes["users"] = self.drops.layout_m(drop)
                for method in self.methods:
                    out.append(_make_run(self.base, values, drop, method, changes))
        return out


def _make_run(base: dict, values: dict, drop: Optional[int], method: str, changes: dict) -> Run:
    try:
        sc = Scenario.from_dict(base).with_updates(**changes)
    except ScenarioError as exc:
        where = ", ".join(f"{k}={v!r}" for k, v in values.items()) + ("" if drop is None else f", drop {drop}")
        key = f"grid.{exc.key}" if exc.key in values else "user_drops" if exc.key.startswith("users") else "grid"
        raise SweepError(key, f"the scenario refuses the run {where}: {exc}") from None
    scenario = sc.to_dict()
    scenario["method"] = method
    return Run(run_id=run_id(values, drop, method, scenario), grid=values, drop=drop, method=method, scenario=scenario,
               cost=run_cost(sc, method))


def run_cost(sc: Scenario, method: str) -> float:
    """The relative cost of a run, to start the biggest first: slots x users x window x region parts x method."""
    return float(sc.num_slots * sc.num_users * sc.localization_slots * len(sc.region.parts) * METHOD_COST.get(method, 1.0))


def run_id(values: Mapping[str, Any], drop: Optional[int], method: str, scenario: Mapping[str, Any]) -> str:
    """A readable file name (grid values, drop, method) and a hash of the whole scenario: a plan kept under
    this name is a plan of exactly this scenario, so a second call skips it safely."""
    parts = [f"{k}={_slug(v)}" for k, v in values.items()]
    if drop is not None:
        parts.append(f"drop={drop}")
    parts.append(method)
    digest = hashlib.sha256(json.dumps(scenario, sort_keys=True).encode()).hexdigest()[:10]
    return "_".join(parts)[:120] + "-" + digest


def _slug(v: Any) -> str:
    text = f"{v:g}" if isinstance(v, float) else json.dumps(v, separators=(",", ":")) if not isinstance(v, (int, str)) else str(v)
    return re.sub(r"[^A-Za-z0-9.=+-]+", "-", text).strip("-")[:40] or "v"


# ---------------------------------------------------------------------------------------------------
# parsing
# ---------------------------------------------------------------------------------------------------
def load_sweep(path: str | Path) -> Sweep:
    """Read and validate a sweep YAML file; ``base`` as a file is relative to the sweep file's folder."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise SweepError("<file>", f"cannot read {path}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise SweepError("<file>", f"{path} is not valid YAML: {exc}") from None
    return parse_sweep(data if data is not None else {}, path.parent)


def parse_sweep(data: Any, folder: str | Path = ".") -> Sweep:
    """Validate a sweep mapping; every run's scenario is built here, so a refused value fails before any run."""
    if not isinstance(data, Mapping):
        raise SweepError("<root>", f"the sweep must be a mapping of keys, got {type(data).__name__}")
    unknown = sorted(set(map(str, data)) - set(SWEEP_KEYS))
    if unknown:
        raise SweepError(unknown[0], "unknown key (allowed: " + ", ".join(SWEEP_KEYS) + ")")
    for key in ("base", "grid"):
        if key not in data:
            raise SweepError(key, "missing (required)")
    base = _parse_base(data["base"], Path(folder))
    drops = _parse_drops(data["user_drops"]) if data.get("user_drops") is not None else None
    grid = _parse_grid(data["grid"], base, drops)
    methods = _parse_methods(data.get("methods", ["default"]))
    sweep = Sweep(base=base, grid=grid, drops=drops, methods=methods)
    runs = sweep.runs()  # validates every combination's scenario (cheap: no planning)
    if len({r.run_id for r in runs}) != len(runs):
        raise SweepError("grid", "two runs have the same scenario and method (a value is repeated)")
    return sweep


def _parse_base(value: Any, folder: Path) -> dict:
    if isinstance(value, str):
        path = Path(value) if Path(value).is_absolute() else folder / value
        try:
            data = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise SweepError("base", f"cannot read the scenario file {path}: {exc.strerror}") from None
        except yaml.YAMLError as exc:
            raise SweepError("base", f"{path} is not valid YAML: {exc}") from None
    elif isinstance(value, Mapping):
        data = dict(value)
    else:
        raise SweepError("base", f"must be a scenario file name or a scenario mapping, got {value!r}")
    try:
        return Scenario.from_dict(data if data is not None else {}).to_dict()
    except ScenarioError as exc:
        raise SweepError(f"base.{exc.key}", exc.problem) from None


def _parse_grid(value: Any, base: dict, drops: Optional[UserDrops]) -> dict:
    if not isinstance(value, Mapping) or not value:
        raise SweepError("grid", f"must be a non-empty mapping of scenario key: list of values, got {value!r}")
    base_sc = Scenario.from_dict(base)
    grid: dict = {}
    for key, values in value.items():
        key = str(key)
        if key not in SCALAR_KEYS and key not in LIST_KEYS:
            allowed = ", ".join(list(SCALAR_KEYS) + list(LIST_KEYS))
            raise SweepError(f"grid.{key}", f"not a scenario key (allowed: {allowed})")
        if key == "method":
            raise SweepError("grid.method", "give the methods under the sweep key 'methods', not in the grid")
        if key == "users" and drops is not None:
            raise SweepError("grid.users", "user_drops already sets the users of every run")
        if not isinstance(values, (list, tuple)) or len(values) == 0:
            raise SweepError(f"grid.{key}", f"must be a non-empty list of values, got {values!r}")
        for i, v in enumerate(values):
            try:
                base_sc.with_updates(**{key: v})
            except ScenarioError as exc:
                raise SweepError(f"grid.{key}[{i}]", f"the scenario refuses {v!r}: {exc}") from None
        grid[key] = list(values)
    return grid


def _parse_drops(value: Any) -> UserDrops:
    if not isinstance(value, Mapping):
        raise SweepError("user_drops", f"must be a mapping {{count, seed, box, users}}, got {value!r}")
    unknown = sorted(set(map(str, value)) - set(DROP_KEYS))
    if unknown:
        raise SweepError(f"user_drops.{unknown[0]}", "unknown key (allowed: " + ", ".join(DROP_KEYS) + ")")
    for key in DROP_KEYS:
        if key not in value:
            raise SweepError(f"user_drops.{key}", "missing (required)")
    count = _int(value["count"], "user_drops.count", 1)
    seed = _int(value["seed"], "user_drops.seed", 0)
    users = _int(value["users"], "user_drops.users", 1)
    box = value["box"]
    if not isinstance(box, (list, tuple)) or len(box) != 4:
        raise SweepError("user_drops.box", f"must be [xmin, ymin, xmax, ymax] in metres, got {box!r}")
    if any(isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(float(c)) for c in box):
        raise SweepError("user_drops.box", f"must be four finite numbers, got {box!r}")
    xmin, ymin, xmax, ymax = (float(c) for c in box)
    if not (xmin < xmax and ymin < ymax):
        raise SweepError("user_drops.box", f"needs xmin < xmax and ymin < ymax, got {box!r}")
    return UserDrops(count=count, seed=seed, box_m=(xmin, ymin, xmax, ymax), users=users)


def _int(value: Any, key: str, lower: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (isinstance(value, float) and not value.is_integer()):
        raise SweepError(key, f"must be an integer, got {value!r}")
    if int(value) < lower:
        raise SweepError(key, f"must be >= {lower}, got {value!r}")
    return int(value)


def _parse_methods(value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, (list, tuple)) or len(value) == 0:
        raise SweepError("methods", f"must be a non-empty list of methods ({', '.join(METHODS)}), got {value!r}")
    for i, m in enumerate(value):
        if m not in METHODS:
            raise SweepError(f"methods[{i}]", f"must be one of {', '.join(METHODS)}, got {m!r}")
    if len(set(value)) != len(value):
        raise SweepError("methods", f"lists a method twice: {value!r}")
    return tuple(value)
