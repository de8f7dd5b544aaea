"""``PlanProblem``: one scenario's model, canonical region, Omega, audit, users and pin, built once."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import uav_isac_ros.planner.pipeline as pipeline
import uav_isac_ros.planner.problem as problem_module
from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.model.omega import Omega
from uav_isac_ros.model.regions import canonical_region
from uav_isac_ros.model.system import MODEL_VALUE_NAMES, Model
from uav_isac_ros.model.units import db_to_linear, dbm_to_watt
from uav_isac_ros.planner.context import PlanContext
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.scenario import Scenario, model_of


@pytest.fixture
def scenario(small_scenario_dict):
    """Two parts written out of canonical order (a clockwise polygon first), so canonical_region matters."""
    small_scenario_dict["sensing_regions"] = [{"polygon": [[5.0, 0.0], [5.0, 8.0], [12.0, 0.0]]},
                                              {"circle": {"center": [-4.0, 1.0], "radius": 6.0}}]
    return Scenario.from_dict(small_scenario_dict)


def _same_omega(a: Omega, b: Omega) -> None:
    np.testing.assert_array_equal(a.centers_m, b.centers_m)
    np.testing.assert_array_equal(a.radii_m, b.radii_m)


def test_the_problem_holds_what_each_set_up_site_computed_before(scenario):
    """The model, region, Omega and audit equal the ones every site built by hand (bit for bit)."""
    p = PlanProblem.from_scenario(scenario)
    model = model_of(scenario)
    region = canonical_region(scenario.region)
    assert p.model == model and p.scenario is scenario and p.fixed_start_m is None
    assert p.region.parts == region.parts and p.region.parts != scenario.region.parts  # canonical, not as written
    _same_omega(p.omega, Omega.of(region, model.guaranteed_detection_radius_m))
    np.testing.assert_array_equal(p.audit.samples_m, RegionAudit(region).samples_m)
    assert p.audit.spacing_m == RegionAudit(region).spacing_m
    np.testing.assert_array_equal(p.users_m, scenario.users_m)


def test_omega_is_shrunk_by_the_tracking_tolerance(scenario):
    robust = PlanProblem.from_scenario(scenario.with_updates(tracking_tolerance_m=1.5))
    plain = PlanProblem.from_scenario(scenario)
    assert robust.model.guaranteed_detection_radius_m == plain.model.detection_radius_m - 1.5
    _same_omega(robust.omega, Omega.of(plain.region, plain.model.detection_radius_m - 1.5))
    assert np.all(robust.omega.radii_m < plain.omega.radii_m)


def test_it_is_frozen_and_a_new_pin_shares_everything_else(scenario):
    p = PlanProblem.from_scenario(scenario)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.model = None  # type: ignore[misc]
    pinned = p.with_fixed_start([1.0, 2])
    assert pinned.fixed_start_m.dtype == float and pinned.fixed_start_m.tolist() == [1.0, 2.0]
    assert pinned.model is p.model and pinned.omega is p.omega and pinned.audit is p.audit and pinned.region is p.region
    assert p.fixed_start_m is None and pinned.with_fixed_start(None).fixed_start_m is None


@pytest.mark.parametrize("pin", [[1.0], [1.0, 2.0, 3.0], [np.nan, 0.0], [0.0, np.inf]])
def test_a_bad_pin_is_a_value_error_naming_fixed_start_m(scenario, pin):
    with pytest.raises(ValueError, match="fixed_start_m"):
        PlanProblem.from_scenario(scenario, fixed_start_m=pin)
    with pytest.raises(ValueError, match="fixed_start_m"):
        PlanProblem.from_scenario(scenario).with_fixed_start(pin)


def test_a_plan_builds_its_problem_once_and_the_context_reads_it(scenario, monkeypatch):
    built, contexts = [], []
    original = PlanProblem.from_scenario.__func__

    def counting(cls, *args, **kwargs):
        built.append(original(cls, *args, **kwargs))
        return built[-1]

    class Spy(PlanContext):
        def __post_init__(self):
            super().__post_init__()
            contexts.append(self)

    monkeypatch.setattr(problem_module.PlanProblem, "from_scenario", classmethod(counting))
    monkeypatch.setattr(pipeline, "PlanContext", Spy)
    res = pipeline.plan(scenario.with_updates(max_iterations=2), method="scp")
    assert len(built) == 1 and len(contexts) == 1
    ctx, p = contexts[0], built[0]
    assert ctx.problem is p and ctx.model is p.model and ctx.omega is p.omega and ctx.audit is p.audit
    assert ctx.region is p.region and ctx.users_m is p.users_m and ctx.scenario is p.scenario
    assert res.omega is p.omega


def test_a_prebuilt_problem_plans_as_its_scenario_does(scenario):
    """plan(problem) and plan(scenario) give the same trajectory; a pin passed with a problem replaces its own."""
    sc = scenario.with_updates(max_iterations=2)
    p = PlanProblem.from_scenario(sc)
    a, b = pipeline.plan(sc, method="scp"), pipeline.plan(p, method="scp")
    assert a.feasible and a.status == b.status
    np.testing.assert_array_equal(a.xy_m, b.xy_m)
    np.testing.assert_array_equal(a.schedule, b.schedule)
    far = p.omega.chebyshev()[0] + 1e6
    out = pipeline.plan(p, method="scp", fixed_start_m=far)
    assert out.reason_code == "fixed_start_outside"


def test_model_from_values_is_the_model_of_the_scenario_values(scenario):
    """``Model.from_values`` takes explicit physical values; the scenario helper passes exactly its keys."""
    values = {k: getattr(scenario, k) for k in MODEL_VALUE_NAMES}
    m = Model.from_values(**values)
    assert m == model_of(scenario)
    assert m.slot_s == scenario.period_s / scenario.num_slots
    assert m.g0_m2 == db_to_linear(scenario.channel_gain_db) * dbm_to_watt(scenario.transmit_power_dbm) / dbm_to_watt(
        scenario.comm_noise_dbm)
    # a threshold instead of a radius: d0_bar is where the echo SNR equals it
    snr = Model.from_values(**dict(values, detection_radius_m=None, detection_snr_db=10.0))
    assert snr.detection_snr_threshold == 10.0
    d2 = snr.detection_radius_m ** 2 + snr.altitude_m ** 2
    assert math.isclose(snr.radar_m4 / d2 ** 2, 10.0, rel_tol=1e-12)
