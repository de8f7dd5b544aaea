"""colcon builds the package into a temporary install prefix with the layout ``ros2 run`` needs.

colcon comes from PyPI (``colcon-common-extensions``, in the ``test`` extra, so
``make venv`` installs it). The source is copied to a temporary workspace, so the
build never writes into the work tree.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys

from .rostest_utils import BIN, ROOT, NodeProcess

SOURCES = ("setup.py", "setup.cfg", "package.xml", "LICENSE", "CHANGELOG.rst", "resource", "config", "uav_isac_ros", "msg_adapters")


def test_colcon_install_layout_and_the_installed_planner_starts(tmp_path):
    colcon = BIN / "colcon"
    assert colcon.exists(), f"{colcon} not found: `make venv` installs colcon-common-extensions (the test extra of setup.py)"
    src = tmp_path / "ws" / "src" / "uav_isac_ros"
    src.mkdir(parents=True)
    for name in SOURCES:
        p = ROOT / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(p, src / name)
    ws = tmp_path / "ws"
    env = {k: v for k, v in os.environ.items() if k not in ("AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "PYTHONPATH")}
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"  # colcon's python3 is the venv's
    build = subprocess.run([str(colcon), "build", "--merge-install", "--base-paths", "src", "--build-base", "build",
                            "--install-base", "install"], cwd=ws, env=env, capture_output=True, text=True, timeout=180)
    assert build.returncode == 0, f"colcon build failed:\n{build.stdout[-3000:]}\n{build.stderr[-3000:]}"
    prefix = ws / "install"
    for rel in ("lib/uav_isac_ros/planner", "lib/uav_isac_ros/sensing", "lib/uav_isac_ros/follower",
                "lib/uav_isac_ros/trajectory_server",
                "lib/uav_isac_ros/uav-isac-plan",
                "share/ament_index/resource_index/packages/uav_isac_ros", "share/uav_isac_ros/package.xml",
                "share/uav_isac_ros/config/params.yaml", "share/uav_isac_ros/config/paper.yaml"):
        assert (prefix / rel).is_file(), f"{rel} missing from the colcon install prefix"
    for exe in ("planner", "sensing", "follower", "trajectory_server"):
        assert os.access(prefix / "lib/uav_isac_ros" / exe, os.X_OK), f"lib/uav_isac_ros/{exe} is not executable"
    (site,) = list(prefix.glob("lib/python3*/site-packages"))
    assert (site / "uav_isac_ros" / "nodes" / "planner.py").is_file() and (site / "msg_adapters" / "conversions.py").is_file()

    # what `source install/setup.bash` provides for ros2 run: the prefix on AMENT_PREFIX_PATH and its site-packages
    run_env = dict(env, AMENT_PREFIX_PATH=str(prefix), PYTHONPATH=str(site))
    where = subprocess.run([sys.executable, "-c", "import uav_isac_ros.nodes.planner as m, uav_isac_ros.paths as p; "
                            "print(m.__file__); print(p.default_params_path())"],
                           env=run_env, capture_output=True, text=True, timeout=60, cwd=tmp_path)
    module_file, params_path = where.stdout.split()
    assert module_file.startswith(str(site)), f"the installed copy is not the one imported: {module_file}"
    assert params_path == str(prefix / "share/uav_isac_ros/config/params.yaml")

    node = NodeProcess("planner", [], tmp_path, env=run_env, exe=prefix / "lib/uav_isac_ros/planner")
    try:
        node.wait_for_log(f"planner ready (defaults from {prefix}/share/uav_isac_ros/config/params.yaml)", 60.0)
    finally:
        code = node.stop()
    assert code == 0, f"installed planner exited with {code} after SIGINT:\n{node.text()[-3000:]}"
    assert "Traceback" not in node.text()
