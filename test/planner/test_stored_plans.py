"""Plans do not change by accident: every method, a re-plan and the shared scale scenarios, bit for bit.

The stored trajectories and shares were made by ``test/data/stored_plans/make_stored_plans.py``; a change that is
meant to alter plans regenerates them and says so. A plan's last bits depend on the CPU as well as the code
(numpy's and OpenBLAS's CPU-specific kernels): ``machines/<machine key>/`` holds the plans as made on each machine
that ran the suite (``stored_cases.machine_key``), compared bit for bit. On a machine without its own, the plans
are compared with the reference (the top-level files) to what a change of CPU alone moves them: the small paper
cases by at most 1e-5 relative in min throughput (measured), so 1e-4; the scale cases find another local optimum
of the same NLP (measured: -1.5 % to +0.14 % in min throughput, trajectories up to 316 m apart), so 3 % and the
same status, and a warning says to store this machine's plans.
"""
from __future__ import annotations

import json
import platform
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / "data" / "stored_plans"
sys.path.insert(0, str(DATA))
from stored_cases import CASES, MACHINES, machine_key, run_case  # noqa: E402

NEAR_REL = {"paper": 1e-4, "scale": 3e-2}  # another CPU, no plans of its own: min throughput within this of the reference


@pytest.mark.parametrize("name", list(CASES))
def test_the_plan_equals_the_stored_plan_bit_for_bit(name):
    own = MACHINES / machine_key() / f"{name}.json"
    got = run_case(name)
    if not own.exists():
        stored = json.loads((DATA / f"{name}.json").read_text())
        warnings.warn(f"no stored plans for machine {machine_key()}: {name} compared with the reference to "
                      f"{NEAR_REL[name.split('_')[0]]:g} relative (make_stored_plans.py stores this machine's)")
        assert got["status"] == stored["status"]
        assert got["min_throughput_bits_per_hz"] == pytest.approx(stored["min_throughput_bits_per_hz"],
                                                                  rel=NEAR_REL[name.split("_")[0]])
        return
    stored = json.loads(own.read_text())
    assert got["status"] == stored["status"]
    for key in ("x_m", "y_m", "schedule"):
        np.testing.assert_array_equal(np.asarray(got[key]), np.asarray(stored[key]), err_msg=f"{name}: {key}")
    assert got["min_throughput_bits_per_hz"] == stored["min_throughput_bits_per_hz"]


def test_the_machine_key_names_the_cpu():
    key = machine_key()
    assert key and "/" not in key and key == key.lower()
    assert key.startswith(platform.machine().lower())
