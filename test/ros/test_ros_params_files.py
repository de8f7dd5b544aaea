"""One parameter file per node (CONTRACT section 6): ``config/<node>.yaml`` holds every parameter the node declares
and no other key, and the node started with ``--ros-args --params-file config/<node>.yaml`` takes every value.

Each node is built in process in a context of its own (initialized with the ``--ros-args`` of the command
line), read, destroyed and shut down; nothing spins, and lifecycle nodes stay unconfigured. Twice per node: with
the shipped file, and with a copy in which every value is changed to another valid one (a value equal to the
default would pass even if the file were never read).
"""
from __future__ import annotations

import importlib
import inspect
import math
from pathlib import Path
from typing import Any

import pytest
import rclpy
import yaml
from rclpy.node import Node

from .rostest_utils import PARAMS, ROOT

BUILTIN = {"use_sim_time", "start_type_description_service"}  # declared by rclpy for every node, not by ours
NODES = {"planner": "uav_isac_ros.nodes.planner", "sensing": "uav_isac_ros.nodes.sensing",
         "follower": "uav_isac_ros.nodes.follower", "trajectory_server": "uav_isac_ros.nodes.trajectory_server"}
# Keys of CONTRACT section 6 that a branch of this round adds to its node; until it lands the file may hold them
# although the node does not declare them yet (once declared they are checked like every other key). Empty: the
# follower declares vehicle_model, airframe, wind_mps and tilt_max_deg.
PENDING: dict[str, set[str]] = {}
# another valid value for each string parameter (numbers and flags are changed by rule, see _changed)
OTHER_TEXT = {"frame_id": "odom", "method": "scp"}  # vehicle_model stays: rotorpy needs the RotorPy package


def _file(name: str) -> dict[str, Any]:
    data = yaml.safe_load((ROOT / "config" / f"{name}.yaml").read_text())
    assert set(data) == {"/**"} and set(data["/**"]) == {"ros__parameters"}, f"config/{name}.yaml: one /** section"
    return data["/**"]["ros__parameters"]


def _node_class(name: str) -> type:
    try:
        module = importlib.import_module(NODES[name])
    except ModuleNotFoundError:
        pytest.skip(f"{NODES[name]} does not exist on this branch (the server branch adds it)")
    (cls,) = [c for _, c in inspect.getmembers(module, inspect.isclass)
              if issubclass(c, Node) and c.__module__ == module.__name__]
    return cls


def _declared(cls: type, params_file: Path) -> dict[str, Any]:
    """The parameters (name -> value) a node of ``cls`` declares, started with ``--params-file params_file``."""
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(params_file)], context=context)
    node = None
    try:
        node = cls(context=context)
        return {k: p.value for k, p in node.get_parameters_by_prefix("").items() if k not in BUILTIN}
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, (list, tuple)) or hasattr(a, "tolist"):
        return list(a) == list(b)
    return type(a) is type(b) and a == b


def _changed(key: str, value: Any, tmp_path: Path) -> Any:
    """Another valid value of the parameter's type."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        if math.isnan(value):  # unset: an origin, or the SNR threshold in place of the detection radius
            return {"origin_lat_deg": 47.5, "origin_lon_deg": 8.5, "origin_alt_m": 400.0}.get(key, 10.0)
        return value * 1.5 if value > 0 else value - 1.0 if value < 0 else 0.5
    if isinstance(value, list):
        return [float(v) + 1.0 for v in value]
    if key == "state_dir":
        return str(tmp_path / "state")
    return OTHER_TEXT.get(key, value)


def _compare(name: str, file_values: dict[str, Any], declared: dict[str, Any]) -> None:
    missing = sorted(set(declared) - set(file_values))
    assert missing == [], f"config/{name}.yaml lacks parameters its node declares: {missing}"
    unknown = sorted(set(file_values) - set(declared) - PENDING.get(name, set()))
    assert unknown == [], f"config/{name}.yaml holds keys its node does not declare: {unknown}"
    wrong = {k: (file_values[k], declared[k]) for k in file_values if k in declared
             and not _same(file_values[k], declared[k])}
    assert wrong == {}, f"the node did not take these values of its file (file, node): {wrong}"


@pytest.mark.parametrize("name", list(NODES))
def test_the_node_takes_every_value_of_its_parameter_file(name, tmp_path):
    cls = _node_class(name)
    shipped = _file(name)
    if "autostart" in shipped:  # the shipped file starts the node: keep it unconfigured here, with the same keys
        assert shipped["autostart"] is True
        kept = tmp_path / f"{name}_unconfigured.yaml"
        kept.write_text(yaml.safe_dump({"/**": {"ros__parameters": {**shipped, "autostart": False}}}))
        _compare(name, {**shipped, "autostart": False}, _declared(cls, kept))
    else:
        _compare(name, shipped, _declared(cls, ROOT / "config" / f"{name}.yaml"))

    other = {k: _changed(k, v, tmp_path) for k, v in shipped.items()}  # autostart too: false
    unchanged = [k for k in other if _same(other[k], shipped[k])]
    assert all(isinstance(shipped[k], str) for k in unchanged), unchanged  # only a string without another value
    path = tmp_path / f"{name}_other.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": other}}))
    declared = _declared(cls, path)
    _compare(name, {k: v for k, v in other.items() if k in declared or k not in PENDING.get(name, set())}, declared)


@pytest.mark.parametrize("name", [n for n in NODES if n != "follower"])
def test_the_shared_scenario_keys_of_every_node_file_are_params_yaml(name):
    shared = yaml.safe_load(PARAMS.read_text())["/**"]["ros__parameters"]
    values = _file(name)
    common = set(values) & set(shared)
    assert "frame_id" in common
    assert {k: values[k] for k in common} == {k: shared[k] for k in common}


def test_setup_py_installs_every_node_file():
    setup_py = (ROOT / "setup.py").read_text()
    assert 'glob("config/*.yaml")' in setup_py
    assert {p.stem for p in (ROOT / "config").glob("*.yaml")} >= set(NODES)
