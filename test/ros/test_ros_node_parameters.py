"""The nodes' own parameters (``msg_adapters.node_parameters``): the on-set check is read from the descriptors."""
from __future__ import annotations

import math

import pytest

from msg_adapters.node_parameters import (PLANNER_PARAMETERS, counted, descriptor_error, flag, ranged, table_error,
                                          text)


def test_every_planner_row_accepts_its_default_and_every_number_has_a_finite_closed_range():
    for row in PLANNER_PARAMETERS.values():
        assert row.descriptor.name == row.name and descriptor_error(row.descriptor, row.default) is None
        if isinstance(row.default, float):
            r = row.descriptor.floating_point_range[0]
            assert math.isfinite(r.from_value) and math.isfinite(r.to_value) and r.from_value <= row.default <= r.to_value


@pytest.mark.parametrize("name", [n for n, r in PLANNER_PARAMETERS.items() if isinstance(r.default, float)])
def test_a_double_outside_its_descriptor_range_or_not_finite_or_an_int_is_refused(name):
    r = PLANNER_PARAMETERS[name].descriptor.floating_point_range[0]
    for bad in (r.from_value - 1e-6 * max(1.0, abs(r.from_value)), r.to_value * 1.5 + 1.0, math.nan, math.inf,
                -math.inf, int(r.from_value) + 1, "5"):
        assert table_error(PLANNER_PARAMETERS, name, bad), (name, bad)
    assert table_error(PLANNER_PARAMETERS, name, r.from_value) is None
    assert table_error(PLANNER_PARAMETERS, name, r.to_value) is None


def test_the_switch_lead_range_is_the_one_the_job_relies_on():
    r = PLANNER_PARAMETERS["switch_lead_s"].descriptor.floating_point_range[0]
    assert r.from_value == 1.0 and table_error(PLANNER_PARAMETERS, "switch_lead_s", 0.99) is not None


def test_the_other_kinds_check_their_type_and_range():
    assert descriptor_error(flag("f", True, "x").descriptor, 1) is not None
    assert descriptor_error(flag("f", True, "x").descriptor, False) is None
    assert descriptor_error(text("t", "", "x").descriptor, 3) is not None
    n = counted("n", 3, 1, 10, "x").descriptor
    assert descriptor_error(n, 10) is None and descriptor_error(n, 11) is not None
    assert descriptor_error(n, True) is not None and descriptor_error(n, 2.0) is not None
    assert descriptor_error(ranged("d", 1.0, 0.5, 2.0, "x").descriptor, 0.25) is not None
    assert table_error(PLANNER_PARAMETERS, "not_a_row", object()) is None
