"""The planner's active plan on disk, so that a restarted planner continues it (CONTRACT section 5, "Faults").

One file, ``<state_dir>/plan.json``, written atomically at every publication (a temporary file in the
same folder, flushed and fsynced, then renamed over the old one: a reader sees the old plan or the
new one, never a part). It holds the PLAN.json of the published plan and the period start of its
loop, so the restored loop goes on in time: same stamps, same poses. Loading it judges everything
again: a file that is unreadable, partial, of another version, planned with other parameters than
the node's, or whose trajectory no longer passes the exact check is refused with the reason.

``PlanStore`` is the node's handle on its ``state_dir``: ``save`` at every publication, ``load`` at
activation, answering a typed ``KeptLoad`` (``KeptState.NONE``: nothing kept, ``RESTORED``, or
``IGNORED`` with the reason); loading never raises.
"""
from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, Mapping, Optional

from uav_isac_ros.planner.restore import result_from_plan_json
from uav_isac_ros.planner.result import PlanResult

PLAN_FILE = "plan.json"
FORMAT = "uav_isac_ros kept plan"
VERSION = 1


@dataclass(frozen=True)
class KeptPlan:
    """A restored plan: the result (proven again) and when its period started."""

    result: PlanResult
    start_ns: int


class KeptState(StrEnum):
    """What ``PlanStore.load`` found."""

    NONE = "none"  # no kept plan (a first start)
    RESTORED = "restored"  # a kept plan, proven again
    IGNORED = "ignored"  # a kept plan that is unreadable, of another version, other parameters, or not proven


@dataclass(frozen=True)
class KeptLoad:
    """The answer of ``PlanStore.load``: the kept plan (``RESTORED`` only) or why there is none."""

    state: KeptState
    plan: Optional[KeptPlan] = None
    why: str = ""


class PlanStore:
    """The kept plan of one node: ``<directory>/plan.json``."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)

    def save(self, result: PlanResult, start_ns: int) -> Path:
        """Write the published plan and its period start atomically (raises ``OSError`` on a full disk)."""
        return save_plan(self.directory, result, start_ns)

    def load(self, node_values: Mapping[str, Any]) -> KeptLoad:
        """The kept plan if it is readable, planned with ``node_values`` and proven again; never raises."""
        if not (self.directory / PLAN_FILE).exists():
            return KeptLoad(KeptState.NONE, why=f"no kept plan in {self.directory}")
        try:
            kept, why = load_plan(self.directory, node_values)
        except Exception as exc:  # noqa: BLE001 - a kept plan never stops the node
            return KeptLoad(KeptState.IGNORED, why=f"kept plan in {self.directory} could not be read: {exc!r}; ignored")
        if kept is None:
            return KeptLoad(KeptState.IGNORED, why=why)
        return KeptLoad(KeptState.RESTORED, kept)


def default_state_dir(node_fqn: str, environ: Optional[Mapping[str, str]] = None) -> Path:
    """``$ROS_HOME/uav_isac_ros/<node's fully qualified name>/`` (``ROS_HOME`` defaults to ``~/.ros``)."""
    env = os.environ if environ is None else environ
    home = Path(env.get("ROS_HOME") or Path(env.get("HOME") or Path.home()) / ".ros")
    return home / "uav_isac_ros" / node_fqn.strip("/")


def save_plan(directory: Path, result: PlanResult, start_ns: int) -> Path:
    """Write the published plan and its period start atomically; returns the file."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    body = {"format": FORMAT, "version": VERSION, "period_start_ns": int(start_ns), "plan": result.to_json_dict()}
    fd, tmp = tempfile.mkstemp(prefix=".plan-", suffix=".json", dir=directory)
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(body, fh)
            fh.flush()
            os.fsync(fh.fileno())
        target = directory / PLAN_FILE
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


def parameter_mismatches(scenario_values: Mapping[str, Any], node_values: Mapping[str, Any]) -> list[str]:
    """The keys of ``node_values`` the kept plan's scenario has with another value ("key: kept vs node")."""
    out = []
    for key, mine in node_values.items():
        kept = scenario_values.get(key)
        same = (kept == mine or isinstance(kept, float) and isinstance(mine, float)
                and (math.isclose(kept, mine, rel_tol=1e-12) or math.isnan(kept) and math.isnan(mine)))
        if not same and not (kept is None and isinstance(mine, float) and math.isnan(mine)):
            out.append(f"{key}: {kept!r} in the kept plan, {mine!r} here")
    return out


def load_plan(directory: Path, node_values: Mapping[str, Any]) -> tuple[Optional[KeptPlan], str]:
    """The kept plan, or (None, why there is none or why it is ignored). ``node_values``: the node's
    parameters a kept plan must have been planned with (scenario keys)."""
    path = Path(directory) / PLAN_FILE
    if not path.exists():
        return None, f"no kept plan in {directory}"
    try:
        body = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"kept plan {path} is unreadable ({exc}); ignored"
    if not isinstance(body, dict) or body.get("format") != FORMAT or body.get("version") != VERSION:
        return None, f"kept plan {path} is not a version-{VERSION} kept plan; ignored"
    start = body.get("period_start_ns")
    if isinstance(start, bool) or not isinstance(start, int):
        return None, f"kept plan {path}: 'period_start_ns' is not an integer; ignored"
    plan = body.get("plan")
    scenario = plan.get("scenario") if isinstance(plan, dict) else None
    if isinstance(scenario, dict):
        wrong = parameter_mismatches(scenario, node_values)
        if wrong:
            return None, f"kept plan {path} was planned with other parameters ({'; '.join(wrong)}); ignored"
    try:
        result = result_from_plan_json(plan)
    except ValueError as exc:
        return None, f"kept plan {path}: {exc}; ignored"
    return KeptPlan(result, start), ""
