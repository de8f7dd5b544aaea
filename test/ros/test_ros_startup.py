"""A bad parameter at start-up: the node refuses to start, names the parameter, exits with code 2."""
from __future__ import annotations

import subprocess

import pytest

from .rostest_utils import BIN, PARAMS


@pytest.mark.parametrize("exe, override, key", [
    ("planner", "altitude_m:=-1.0", "altitude_m"),
    ("planner", "method:=fastest", "method"),
    ("sensing", "localization_slots:=2", "localization_slots"),
])
def test_bad_parameter_at_start_names_the_key_and_exits_2(exe, override, key):
    run = subprocess.run([str(BIN / exe), "--ros-args", "--params-file", str(PARAMS), "-p", override],
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 2, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}"
    assert f"{exe}: cannot start" in run.stderr and key in run.stderr and "Traceback" not in run.stderr
