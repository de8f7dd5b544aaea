"""Plans do not change by accident: every method, a re-plan and the shared scale scenarios, bit for bit.

The stored trajectories and shares (``test/data/stored_plans/*.json``) were made by
``test/data/stored_plans/make_stored_plans.py`` before the one-entry layout (issue 14); a change that
is meant to alter plans regenerates them and says so.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).resolve().parents[1] / "data" / "stored_plans"
sys.path.insert(0, str(DATA))
from stored_cases import CASES, run_case  # noqa: E402


@pytest.mark.parametrize("name", list(CASES))
def test_the_plan_equals_the_stored_plan_bit_for_bit(name):
    stored = json.loads((DATA / f"{name}.json").read_text())
    got = run_case(name)
    assert got["status"] == stored["status"]
    for key in ("x_m", "y_m", "schedule"):
        np.testing.assert_array_equal(np.asarray(got[key]), np.asarray(stored[key]), err_msg=f"{name}: {key}")
    assert got["min_throughput_bits_per_hz"] == stored["min_throughput_bits_per_hz"]
