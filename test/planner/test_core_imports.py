"""What the core loads (issue 14, points 3 and 5): no ROS in the core, and each method only its own solver.

Every check runs in a fresh interpreter (``sys.executable``), so what other tests imported into this
process cannot hide a stray import:

* importing every module of ``uav_isac_ros`` (found with ``pkgutil``, except the ROS glue below)
  leaves no ROS package in ``sys.modules`` (``rclpy``, ``rcl_interfaces``, the ``*_msgs`` /
  ``*_srvs`` / ``*_interfaces`` message packages, ``rosidl*``, ``rmw*``);
* a ``default`` plan (the NLP, CasADi) never imports ``cvxpy``, with a disc or a polygon region (Omega's
  Chebyshev centre is solved by SLSQP; its conic fallback would load CVXPY only if SLSQP failed);
* an ``scp`` plan (CVXPY) never imports ``casadi``;
* a ``default`` plan of a disc region imports none of ``scipy.optimize``, ``scipy.sparse``, ``scipy.linalg``,
  ``scipy.spatial`` (the start-up budget of issue 24: its LP runs SciPy's HiGHS extension alone).
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
import yaml

# The ROS glue: these import rclpy and the message packages by design (they are the nodes).
ROS_GLUE = ("uav_isac_ros.nodes.planner", "uav_isac_ros.nodes.sensing", "uav_isac_ros.nodes.follower",
            "uav_isac_ros.nodes.trajectory_server", "uav_isac_ros.nodes.base")
# Modules that run something when imported (``python -m`` entries), not imported by the walk.
NOT_IMPORTED = ("uav_isac_ros.reproduce.__main__",)

ROS_PACKAGES = ("rclpy", "rcl_interfaces", "builtin_interfaces", "rpyutils", "ament_index_python", "launch", "launch_ros")
ROS_PREFIXES = ("rosidl", "rmw", "rcl_", "rclpy")
ROS_SUFFIXES = ("_msgs", "_srvs", "_interfaces")

_WALK = textwrap.dedent("""
    import importlib, json, pkgutil, sys

    skip = set(json.loads(sys.argv[1]))
    import uav_isac_ros
    names, errors = [], {}
    def onerror(name):  # a package that fails to import while walking
        errors[name] = repr(sys.exc_info()[1])
    for info in pkgutil.walk_packages(uav_isac_ros.__path__, "uav_isac_ros.", onerror=onerror):
        if info.name in skip or any(info.name.startswith(s + ".") for s in skip):
            continue
        names.append(info.name)
        try:
            importlib.import_module(info.name)
        except Exception as exc:
            errors[info.name] = f"{type(exc).__name__}: {exc}"
    print(json.dumps({"imported": names, "errors": errors, "modules": sorted(sys.modules)}))
""")

_PLAN = textwrap.dedent("""
    import json, sys

    from uav_isac_ros.planner import plan
    from uav_isac_ros.scenario import load_scenario

    result = plan(load_scenario(sys.argv[1]), method=sys.argv[2])
    print(json.dumps({"status": str(result.status), "feasible": bool(result.feasible), "modules": sorted(sys.modules)}))
""")


def is_ros_module(name: str) -> bool:
    top = name.split(".", 1)[0]
    return top in ROS_PACKAGES or top.startswith(ROS_PREFIXES) or top.endswith(ROS_SUFFIXES)


def _run(code: str, *args: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"subprocess failed (exit {proc.returncode}):\n{proc.stderr[-4000:]}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_the_ros_module_filter_knows_ros_packages():
    for name in ("rclpy", "rclpy.node", "rcl_interfaces.msg", "geometry_msgs.msg", "std_srvs.srv", "diagnostic_msgs",
                 "rosidl_runtime_py", "type_description_interfaces.msg", "builtin_interfaces"):
        assert is_ros_module(name), name
    for name in ("numpy", "casadi", "cvxpy", "yaml", "uav_isac_ros.nodes.domain", "uav_isac_ros.model.system"):
        assert not is_ros_module(name), name


def test_importing_every_core_module_loads_no_ros():
    out = _run(_WALK, json.dumps(ROS_GLUE + NOT_IMPORTED))
    assert not out["errors"], f"core modules that do not import: {out['errors']}"
    imported = set(out["imported"])
    # the walk really covered the layers (a broken walk must not pass by importing nothing)
    for layer in ("uav_isac_ros.model.system", "uav_isac_ros.planner.pipeline", "uav_isac_ros.methods.nlp.method",
                  "uav_isac_ros.methods.scp.method", "uav_isac_ros.check.exact", "uav_isac_ros.certificate",
                  "uav_isac_ros.cli.plan", "uav_isac_ros.nodes.domain", "uav_isac_ros.scenario",
                  "uav_isac_ros.flight.follower_dynamics", "uav_isac_ros.flight.tracking_monitor"):
        assert layer in imported, f"{layer} not found by the walk"
    ros = [m for m in out["modules"] if is_ros_module(m)]
    assert not ros, f"importing the core loaded ROS modules: {ros[:20]}"


@pytest.fixture
def small_scenario_file(tmp_path, small_scenario_dict):
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(small_scenario_dict))
    return str(path)


def test_a_default_plan_never_imports_cvxpy(small_scenario_file):
    out = _run(_PLAN, small_scenario_file, "default")
    assert out["feasible"], out["status"]
    assert "casadi" in out["modules"]  # the method really ran
    loaded = [m for m in out["modules"] if m.split(".", 1)[0] == "cvxpy"]
    assert not loaded, f"'default' imported cvxpy: {loaded[:10]}"
    # the start-up budget (issue 24, point 5): scipy.optimize and scipy.sparse cost more than numpy itself; the
    # schedule's LP runs SciPy's HiGHS extension alone and the NLP's scatter matrices are CasADi's
    assert "scipy.optimize._highspy._core" in out["modules"]  # the schedule's LP really ran
    heavy = [m for m in out["modules"] if m in ("scipy.optimize", "scipy.sparse", "scipy.linalg", "scipy.spatial")]
    assert not heavy, f"a 'default' plan of a disc region imported {heavy}"


def test_a_default_plan_of_a_polygon_region_never_imports_cvxpy(tmp_path, small_scenario_dict):
    small_scenario_dict["sensing_regions"] = [{"polygon": [[-15.0, -15.0], [15.0, -15.0], [15.0, 15.0], [-15.0, 15.0]]}]
    path = tmp_path / "polygon.yaml"
    path.write_text(yaml.safe_dump(small_scenario_dict))
    out = _run(_PLAN, str(path), "default")
    assert out["feasible"], out["status"]
    loaded = [m for m in out["modules"] if m.split(".", 1)[0] == "cvxpy"]
    assert not loaded, f"'default' imported cvxpy: {loaded[:10]}"


def test_an_scp_plan_never_imports_casadi(small_scenario_file):
    out = _run(_PLAN, small_scenario_file, "scp")
    assert out["feasible"], out["status"]
    assert "cvxpy" in out["modules"]  # the method really ran
    loaded = [m for m in out["modules"] if m.split(".", 1)[0] == "casadi"]
    assert not loaded, f"'scp' imported casadi: {loaded[:10]}"
