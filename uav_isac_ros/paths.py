"""Where the installed configuration files are.

Works in three layouts: a colcon install (``AMENT_PREFIX_PATH`` set: the ament
index gives ``share/uav_isac_ros``), a pip install into a venv
(``sys.prefix/share/uav_isac_ros``), and an editable install or source checkout
(the ``config/`` folder beside the package).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "uav_isac_ros"


def config_dir() -> Path:
    """The directory holding ``paper.yaml`` and ``params.yaml``."""
    candidates = []
    if os.environ.get("AMENT_PREFIX_PATH"):
        try:
            from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

            try:
                candidates.append(Path(get_package_share_directory(PACKAGE)) / "config")
            except PackageNotFoundError:
                pass
        except ImportError:
            pass
    candidates.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    candidates.append(Path(__file__).resolve().parent.parent / "config")
    for c in candidates:
        if (c / "paper.yaml").is_file():
            return c
    raise FileNotFoundError("uav_isac_ros config directory not found; looked in: " + ", ".join(str(c) for c in candidates))


def default_scenario_path() -> Path:
    return config_dir() / "paper.yaml"


def default_params_path() -> Path:
    return config_dir() / "params.yaml"
