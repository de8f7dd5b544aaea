"""The tracking tolerance eps (CONTRACT section 5, issue 15): planning for it, its inputs, the verifier and the baseline.

Plans of the paper's scenario (``config/paper.yaml``, xi_l 2.5 m^2, where the CRB binds) are made once per module.
The soundness of the robust certificate itself is tested in ``test/certificate/test_robust*.py``.
"""
from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from uav_isac_ros.certificate import certify
from uav_isac_ros.certificate.terms import crb_bounds_of_positions, window_positions
from uav_isac_ros.check.exact import farthest_distance_m
from uav_isac_ros.cli import verify as verify_cli
from uav_isac_ros.planner import plan
from uav_isac_ros.planner.naive_robust import naive_robust_plan, naive_scenario
from uav_isac_ros.planner.problem import PlanProblem
from uav_isac_ros.planner.status import PlanStatus, ReasonCode
from uav_isac_ros.scenario import ScenarioError, load_scenario, model_of

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "config" / "paper.yaml"


@pytest.fixture(scope="module")
def paper():
    return load_scenario(PAPER).with_updates(crb_max_m2=2.5)


@pytest.fixture(scope="module")
def plans(paper):
    """default at eps 0 and 1 m, scp at 1 m."""
    return {"default 0": plan(paper), "default 1": plan(paper.with_updates(tracking_tolerance_m=1.0)),
            "scp 1": plan(paper.with_updates(tracking_tolerance_m=1.0), method="scp")}


@pytest.mark.parametrize("value", [-0.1, float("nan"), float("inf"), 2e6, "1 m", True])
def test_a_bad_tolerance_is_bad_input_naming_the_key(paper, value):
    data = paper.to_dict()
    data["tracking_tolerance_m"] = value
    with pytest.raises(ScenarioError) as err:
        type(paper).from_dict(data)
    assert err.value.key == "tracking_tolerance_m" and "tracking_tolerance_m" in str(err.value)


def test_the_key_is_optional_and_zero_by_default(paper):
    data = paper.to_dict()
    data.pop("tracking_tolerance_m")
    sc = type(paper).from_dict(data)
    assert sc.tracking_tolerance_m == 0.0 and model_of(sc).tracking_tolerance_m == 0.0


@pytest.mark.parametrize("eps_m, text", [(260.0, "not below the detection radius"), (220.0, "less tracking_tolerance_m")])
def test_a_tolerance_that_empties_omega_is_infeasible_naming_the_key(paper, eps_m, text):
    """d0_bar = 250 m and the sensing disc has radius 50 m: Omega shrunk by 220 m (radius 250 - 220 - 50 < 0) is empty."""
    res = plan(paper.with_updates(tracking_tolerance_m=eps_m))
    assert res.status == PlanStatus.INFEASIBLE and res.reason_code == ReasonCode.EMPTY_DEPLOYMENT_REGION
    assert "tracking_tolerance_m" in res.reason and text in res.reason and res.xy_m is None


@pytest.mark.parametrize("key, method", [("default 1", "default"), ("scp 1", "scp")])
def test_a_plan_at_eps_is_proven_for_every_position_within_eps(paper, plans, key, method):
    res = plans[key]
    assert res.feasible and res.method == method
    cert = res.certificate
    assert cert.proven and cert.tracking_tolerance_m == 1.0 and cert.max_upper_bound_m2 <= paper.crb_max_m2
    doc = res.to_json_dict()
    assert doc["certificate"]["tracking_tolerance_m"] == 1.0 and doc["certificate"]["proven"] is True
    # detection from every position within eps: the farthest point of D seen from eps farther still detects
    model = model_of(paper.with_updates(tracking_tolerance_m=1.0))
    far = farthest_distance_m(paper.region, res.xy_m) + 1.0
    assert np.all(model.echo_snr_at_horizontal_distance(far) >= model.detection_snr_threshold)
    # the witnesses are flights within eps of the poses, and their CRB is the reported lower bound
    q = cert.per_slot_witness_positions_m
    poses = window_positions(model, res.xy_m, np.arange(model.num_slots))
    assert q.shape == poses.shape and np.all(np.linalg.norm(q - poses, axis=-1) <= 1.0)
    value = crb_bounds_of_positions(model, q, cert.per_slot_witness_m)[0]
    np.testing.assert_allclose(value, cert.per_slot_lower_bound_m2, rtol=1e-12)
    assert np.all(cert.per_slot_lower_bound_m2 <= cert.per_slot_upper_bound_m2)


def test_planning_for_eps_costs_throughput_and_the_eps0_plan_fails_at_eps(paper, plans):
    p0, p1 = plans["default 0"], plans["default 1"]
    assert p1.min_throughput_bits_per_hz < p0.min_throughput_bits_per_hz
    assert p1.min_throughput_bits_per_hz > 0.95 * p0.min_throughput_bits_per_hz  # measured: 0.3 % less
    model1 = model_of(paper.with_updates(tracking_tolerance_m=1.0))
    cert = certify(model1, paper.region, p0.xy_m, limit_m2=paper.crb_max_m2)
    assert cert.violated_slots.size > 0
    assert p0.certificate.tracking_tolerance_m == 0.0 and p0.certificate.per_slot_witness_positions_m is None


def test_an_eps0_scenario_plans_as_without_the_key(paper, plans):
    """tracking_tolerance_m: 0 written out is today's plan (the stored plans test compares bit for bit)."""
    res = plan(paper.with_updates(tracking_tolerance_m=0.0))
    np.testing.assert_array_equal(res.xy_m, plans["default 0"].xy_m)


def _verify(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = verify_cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def test_the_verifier_refuses_an_eps0_plan_at_eps_2_with_a_displaced_witness(paper, plans, tmp_path):
    scen = tmp_path / "paper.yaml"
    scen.write_text(yaml.safe_dump(paper.to_dict()))
    traj = tmp_path / "plan.json"
    traj.write_text(json.dumps(plans["default 0"].to_json_dict()))
    code, out, _ = _verify([scen, traj])
    assert code == 0 and out.startswith("proven")
    report = tmp_path / "report.json"
    code, out, _ = _verify([scen, traj, "--tracking-tolerance", 2, "--json", report])
    assert code == 1
    lines = [ln for ln in out.splitlines() if ln.startswith("CRB: start slot")]
    assert lines and all("displaced within 2 m to (" in ln for ln in lines)
    doc = json.loads(report.read_text())
    assert doc["tracking_tolerance_m"] == 2.0 and doc["crb"]["certificate"]["tracking_tolerance_m"] == 2.0
    # the witness of the first line: its slot, target and displaced positions reach a CRB above the limit
    slot = int(lines[0].split("start slot ")[1].split(":")[0])
    cert = doc["crb"]["certificate"]
    q = np.array(cert["per_slot_witness_positions_m"][slot], float)
    s = np.array(cert["per_slot_witness_m"][slot], float)
    model = model_of(paper.with_updates(tracking_tolerance_m=2.0))
    poses = window_positions(model, plans["default 0"].xy_m, np.array([slot]))[0]
    assert np.all(np.linalg.norm(q - poses, axis=-1) <= 2.0)
    assert crb_bounds_of_positions(model, q[None], s[None])[0][0] > paper.crb_max_m2
    # the scenario's key is the default, the option wins over it
    scen2 = tmp_path / "paper_eps.yaml"
    scen2.write_text(yaml.safe_dump({**paper.to_dict(), "tracking_tolerance_m": 2.0}))
    assert _verify([scen2, traj])[0] == 1
    assert _verify([scen2, traj, "--tracking-tolerance", 0])[0] == 0


@pytest.mark.parametrize("value", ["-1", "nan", "2e6"])
def test_the_verifier_refuses_a_bad_tolerance_exit_2(paper, plans, tmp_path, value):
    scen = tmp_path / "paper.yaml"
    scen.write_text(yaml.safe_dump(paper.to_dict()))
    traj = tmp_path / "plan.json"
    traj.write_text(json.dumps(plans["default 0"].to_json_dict()))
    code, _, err = _verify([scen, traj, "--tracking-tolerance", value])
    assert code == 2 and "--tracking-tolerance" in err and "tracking_tolerance_m" in err


def test_the_naive_baseline_finds_the_smallest_passing_margin(paper):
    sc = paper.with_updates(tracking_tolerance_m=0.5)
    lines: list[str] = []
    problem = PlanProblem.from_scenario(sc)
    nv = naive_robust_plan(problem, progress=lines.append)
    assert nv.result is not None and nv.check.ok and nv.margin > 0.0
    assert nv.check.certificate.tracking_tolerance_m == 0.5 and nv.proven_max_crb_m2 <= 2.5
    assert nv.plans == len(lines) and any("refused" in ln for ln in lines) and any("passes" in ln for ln in lines)
    # the plan it returns was made at eps 0 with the tighter limit and Omega shrunk by eps
    ns = naive_scenario(problem, nv.margin)
    assert ns.tracking_tolerance_m == 0.0 and math.isclose(ns.crb_max_m2, 2.5 * (1.0 - nv.margin))
    assert math.isclose(model_of(ns).detection_radius_m, model_of(sc).detection_radius_m - 0.5)
