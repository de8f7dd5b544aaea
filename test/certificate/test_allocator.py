"""``certificate/allocator.py``: glibc's thresholds set once per process by the first certificate, or not at all."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from uav_isac_ros.certificate import allocator

PAPER = Path(__file__).resolve().parents[2] / "config" / "paper.yaml"
_PROBE = f"""
import numpy as np
from uav_isac_ros.certificate import allocator
assert allocator._state == {{}}, "set before the first certificate"
from uav_isac_ros.certificate import certify
from uav_isac_ros.model.regions import Circle, Region
from uav_isac_ros.scenario import load_scenario, model_of
model = model_of(load_scenario({str(PAPER)!r}))
ang = 2 * np.pi * np.arange(model.num_slots) / model.num_slots
certify(model, Region((Circle(np.zeros(2), 50.0),)), 60.0 * np.column_stack((np.cos(ang), np.sin(ang))), limit_m2=10.0)
print(allocator._state.get("done"))
"""


def _run(env_value):
    env = dict(os.environ)
    env.pop(allocator.ENV_SWITCH, None)
    if env_value is not None:
        env[allocator.ENV_SWITCH] = env_value
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_the_first_certificate_sets_the_thresholds_and_the_switch_turns_it_off():
    assert _run(None) == "True"
    assert _run("0") == "False"


def test_it_is_done_once_and_says_so(monkeypatch):
    monkeypatch.setattr(allocator, "_state", {})
    first = allocator.tune_allocator()
    assert allocator._state == {"done": first}
    monkeypatch.setattr(allocator, "_state", {"done": False})
    assert allocator.tune_allocator() is False  # a process tunes at most once: the recorded answer stands
