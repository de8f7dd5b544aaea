"""Plans with ``max_acceleration_mps2`` (CONTRACT section 6): the commanded spline within the speed and acceleration
limits at every time, planned by ``default`` and ``scp``, proven by the exact check and ``uav-isac-verify``."""
from __future__ import annotations

import contextlib
import io
import json

import casadi as ca
import numpy as np
import pytest
import yaml

from uav_isac_ros.check.audit import RegionAudit
from uav_isac_ros.check.exact import PUBLISHED_TOLERANCE, exact_check
from uav_isac_ros.cli import plan as plan_cli
from uav_isac_ros.cli import verify as verify_cli
from uav_isac_ros.methods.nlp.problem import Layout, build
from uav_isac_ros.model.commanded import CommandedTrajectory, Interpolation
from uav_isac_ros.model.spline_limits import fit_motion, motion_scale, spline_rows_matrix
from uav_isac_ros.operations.switching import decide_switch
from uav_isac_ros.model.loop import Loop
from uav_isac_ros.planner.pipeline import plan
from uav_isac_ros.plan_json import PlanFileError
from uav_isac_ros.planner.restore import result_from_plan_json
from uav_isac_ros.scenario import Scenario, ScenarioError, combination_error, model_of

ACCEL_MPS2 = 3.0


@pytest.fixture(scope="module")
def spline_scenario(scenario_dict_factory) -> Scenario:
    """The paper's scenario (config/paper.yaml) at xi_l = 2.5 m^2 with A = 3 m/s^2."""
    from uav_isac_ros.paths import config_dir

    d = yaml.safe_load((config_dir() / "paper.yaml").read_text())
    d.update(crb_max_m2=2.5, max_acceleration_mps2=ACCEL_MPS2)
    return Scenario.from_dict(d)


@pytest.fixture(scope="module", params=["default", "scp"])
def spline_plan(request, spline_scenario):
    res = plan(spline_scenario, method=request.param)
    assert res.feasible, res.reason
    return res


def _dense_states(xy_m: np.ndarray, slot_s: float, per_slot: int = 400):
    traj = CommandedTrajectory.spline(xy_m, slot_s)
    t = np.linspace(0.0, traj.period_s, traj.num_slots * per_slot, endpoint=False)
    return traj, traj.state_at(t)


def test_the_plan_is_proven_with_every_segment_within_the_limits(spline_plan, spline_scenario):
    model = model_of(spline_scenario)
    chk = exact_check(model, RegionAudit(spline_scenario.region), spline_plan.xy_m, tolerance=PUBLISHED_TOLERANCE)
    assert chk.ok, chk.failures()
    assert chk.motion.interpolation is Interpolation.CUBIC_SPLINE
    traj = CommandedTrajectory.spline(spline_plan.xy_m, model.slot_s)
    assert np.all(traj.speed_bound_mps <= spline_scenario.max_speed_mps)
    assert np.all(traj.acceleration_bound_mps2 <= ACCEL_MPS2)
    np.testing.assert_array_equal(chk.motion.segment_speed_bound_mps, traj.speed_bound_mps)
    # the limits are worth planning for: the linear plan of the same scenario breaks them
    linear = exact_check(model, RegionAudit(spline_scenario.region), _linear_plan_xy(spline_scenario))
    assert not linear.motion_ok and linear.crb_ok


def test_dense_sampling_of_the_commanded_trajectory_agrees_with_the_bounds(spline_plan, spline_scenario):
    slot_s = spline_scenario.period_s / spline_scenario.num_slots
    traj, (p, v, a) = _dense_states(spline_plan.xy_m, slot_s)
    speed, accel = np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)
    seg = np.repeat(np.arange(traj.num_slots), 400)
    assert np.all(speed <= traj.speed_bound_mps[seg]) and np.all(accel <= traj.acceleration_bound_mps2[seg])
    assert speed.max() <= spline_scenario.max_speed_mps and accel.max() <= ACCEL_MPS2
    # the bounds are close to what is flown (a bound, not a loose guess): within 2 % for the speed
    assert speed.max() >= 0.98 * traj.max_speed_bound_mps
    np.testing.assert_allclose(p[::400], spline_plan.xy_m, atol=1e-9)  # through the poses, which the proof covers


def test_plan_json_carries_the_spline_and_round_trips(spline_plan, tmp_path):
    doc = json.loads(json.dumps(spline_plan.to_json_dict()))
    traj = doc["trajectory"]
    assert traj["interpolation"] == "cubic_spline" and doc["scenario"]["max_acceleration_mps2"] == ACCEL_MPS2
    ref = CommandedTrajectory.spline(spline_plan.xy_m, spline_plan.slot_s)
    np.testing.assert_array_equal(np.column_stack((traj["vx_mps"], traj["vy_mps"])), ref.pose_velocities_mps)
    np.testing.assert_array_equal(np.column_stack((traj["ax_mps2"], traj["ay_mps2"])), ref.pose_accelerations_mps2)
    back = result_from_plan_json(doc)  # the kept-plan reader proves it again, the spline included
    np.testing.assert_array_equal(back.xy_m, spline_plan.xy_m)
    assert back.to_json_dict()["trajectory"] == traj
    assert back.min_echo_snr_db == spline_plan.min_echo_snr_db  # the check's own minimum, the planner's figure
    edited = json.loads(json.dumps(doc))
    edited["trajectory"]["vx_mps"][3] += 0.5  # a velocity the republished spline would not command
    with pytest.raises(PlanFileError) as err:
        result_from_plan_json(edited)
    assert err.value.field == "trajectory.vx_mps" and "pose 3" in str(err.value)
    path = tmp_path / "PLAN.json"
    path.write_text(json.dumps(doc))
    scen = tmp_path / "scenario.yaml"
    scen.write_text(yaml.safe_dump(doc["scenario"]))
    code, out = _verify(scen, path)
    assert code == verify_cli.EXIT_PROVEN, out


def test_verify_flags_a_spline_that_breaks_the_acceleration_limit(spline_plan, spline_scenario, tmp_path):
    """The plan's poses scaled up about their centroid by 1.5 (the acceleration and the speed scale with them)."""
    xy = spline_plan.xy_m
    big = xy.mean(axis=0) + 1.5 * (xy - xy.mean(axis=0))
    report = verify_cli.verify(spline_scenario, big)
    assert report["status"] == "violated" and not report["motion"]["ok"]
    over = report["motion"]["acceleration_violated_segments"]
    bounds = np.asarray(report["motion"]["per_segment_acceleration_bound_mps2"])
    assert over and np.all(bounds[over] > ACCEL_MPS2) and np.all(np.delete(bounds, over) <= ACCEL_MPS2)
    # the same poses at a generous A: only the speed is over
    relaxed = verify_cli.verify(spline_scenario.with_updates(max_acceleration_mps2=100.0), big)
    assert relaxed["motion"]["acceleration_violated_segments"] == [] and relaxed["motion"]["speed_violated_segments"]
    # through the command line: exit 1 and a line naming the segment, from the file's scenario or interpolation
    doc = spline_plan.to_json_dict()
    doc["trajectory"].update(x_m=big[:, 0].tolist(), y_m=big[:, 1].tolist())
    for key in ("vx_mps", "vy_mps", "ax_mps2", "ay_mps2"):
        doc["trajectory"].pop(key)
    path = tmp_path / "big.json"
    path.write_text(json.dumps(doc))
    scen = tmp_path / "scenario.yaml"
    scen.write_text(yaml.safe_dump(doc["scenario"]))
    code, out = _verify(scen, path)
    assert code == verify_cli.EXIT_VIOLATED and "acceleration" in out and "segment" in out


def test_verify_judges_the_velocities_a_file_carries(spline_plan, spline_scenario, tmp_path):
    """A follower flies the carried pose velocities (Hermite segments): doubled ones break the limits even though
    the poses are the proven plan's."""
    doc = spline_plan.to_json_dict()
    doc["trajectory"]["vx_mps"] = [2.0 * v for v in doc["trajectory"]["vx_mps"]]
    path = tmp_path / "fast.json"
    path.write_text(json.dumps(doc))
    scen = tmp_path / "scenario.yaml"
    scen.write_text(yaml.safe_dump(doc["scenario"]))
    assert _verify(scen, path)[0] == verify_cli.EXIT_VIOLATED
    doc["trajectory"]["interpolation"] = "bezier"
    path.write_text(json.dumps(doc))
    assert _verify(scen, path)[0] == verify_cli.EXIT_BAD_INPUT


def test_a_continuous_switch_re_plans_the_spline_from_the_old_loop(spline_plan, spline_scenario):
    """The warm start of a switch is the old loop re-sampled (at a pose time: the old poses, shifted), pinned at
    the commanded position; the re-plan meets the limits too."""
    old = Loop(spline_plan.xy_m, 0, spline_plan.slot_s, Interpolation.CUBIC_SPLINE)
    dec = decide_switch(old, spline_scenario.frame_id, spline_scenario, now_ns=3 * 10**9, switch_lead_s=5.0,
                        overrun_s=0.0)
    sw = dec.switch
    res = plan(spline_scenario.with_updates(time_limit_s=30.0), method=spline_plan.method, initial_xy_m=sw.warm_xy_m,
               fixed_start_m=sw.fixed_start_m)
    assert res.feasible, res.reason
    np.testing.assert_allclose(res.xy_m[0], sw.fixed_start_m, atol=1e-6)
    assert res.min_throughput_bits_per_hz >= spline_plan.min_throughput_bits_per_hz * (1.0 - 1e-3)  # the warm start
    model = model_of(spline_scenario)
    assert exact_check(model, RegionAudit(spline_scenario.region), res.xy_m).motion_ok


def _linear_plan_xy(scenario: Scenario) -> np.ndarray:
    res = plan(scenario.with_updates(max_acceleration_mps2=None), method="default")
    assert res.feasible and res.to_json_dict()["trajectory"]["interpolation"] == "linear"
    return res.xy_m


def _verify(scenario_path, traj_path) -> tuple[int, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = verify_cli.main([str(scenario_path), str(traj_path)])
    return code, out.getvalue() + err.getvalue()


# -- the key, without planning ------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["paper", "taylor-adaptive", "taylor-fixed"])
def test_the_seed_methods_refuse_the_key(small_scenario_dict, method, tmp_path):
    small_scenario_dict.update(max_acceleration_mps2=3.0, method=method)
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(small_scenario_dict)
    assert exc.value.key == "max_acceleration_mps2"
    small_scenario_dict.pop("method")
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(small_scenario_dict))
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        code = plan_cli.main([str(path), "--method", method, "--quiet"])
    assert code == 2 and "max_acceleration_mps2" in err.getvalue()
    assert combination_error({"method": method, "max_acceleration_mps2": float("nan")}) is None  # a NaN parameter: unset


@pytest.mark.parametrize("bad", [0.0, -1.0, float("inf"), "3"])
def test_a_bad_value_names_the_key(small_scenario_dict, bad):
    small_scenario_dict["max_acceleration_mps2"] = bad
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(small_scenario_dict)
    assert exc.value.key == "max_acceleration_mps2"


def test_without_the_key_nothing_is_added(small_scenario_dict):
    sc = Scenario.from_dict(small_scenario_dict)
    assert "max_acceleration_mps2" not in sc.to_dict() and not model_of(sc).spline
    with_key = sc.with_updates(max_acceleration_mps2=2.0)
    assert with_key.to_dict()["max_acceleration_mps2"] == 2.0 and model_of(with_key).spline
    assert with_key.with_updates(max_acceleration_mps2=None) == sc


def test_a_linear_plan_json_has_the_leg_velocities_and_no_acceleration(small_scenario_dict):
    res = plan(Scenario.from_dict(small_scenario_dict), method="default")
    traj = res.to_json_dict()["trajectory"]
    legs = (np.roll(res.xy_m, -1, axis=0) - res.xy_m) / res.slot_s
    assert traj["interpolation"] == "linear"
    np.testing.assert_array_equal(np.column_stack((traj["vx_mps"], traj["vy_mps"])), legs)
    assert traj["ax_mps2"] == [0.0] * res.xy_m.shape[0] == traj["ay_mps2"]
    # a file without the new keys (an older PLAN.json) is read as ever
    doc = res.to_json_dict()
    for key in ("interpolation", "vx_mps", "vy_mps", "ax_mps2", "ay_mps2"):
        doc["trajectory"].pop(key)
    np.testing.assert_array_equal(result_from_plan_json(doc).xy_m, res.xy_m)


def test_the_spline_rows_are_the_models_maps():
    """G of ``spline_rows_matrix`` at delta = 1 scales to any slot: v and c1 as 1/delta, M as 1/delta^2."""
    rng = np.random.default_rng(3)
    xy, slot = rng.uniform(-50, 50, (11, 2)), 2.5
    g = spline_rows_matrix(11)
    traj = CommandedTrajectory.spline(xy, slot)
    np.testing.assert_allclose(g[:11] @ xy / slot, traj.pose_velocities_mps, atol=1e-10)
    np.testing.assert_allclose(g[11:22] @ xy / slot, traj.velocity_control_points_mps[:, 1], atol=1e-10)
    np.testing.assert_allclose(g[22:] @ xy / slot**2, traj.pose_accelerations_mps2, atol=1e-10)


def test_motion_scale_shrinks_a_loop_onto_the_limits(small_scenario_dict):
    rng = np.random.default_rng(4)
    xy = rng.uniform(-200, 200, (10, 2))
    lam = motion_scale(xy, 4.0, 10.0, 3.0)
    assert 0.0 < lam < 1.0
    model = model_of(Scenario.from_dict({**small_scenario_dict, "max_acceleration_mps2": 3.0}))
    anchor = np.array([5.0, -3.0])
    fit = fit_motion(model, xy, anchor)
    traj = CommandedTrajectory.spline(fit, model.slot_s)
    assert traj.max_speed_bound_mps <= 10.0 and traj.max_acceleration_bound_mps2 <= 3.0
    assert max(traj.max_speed_bound_mps / 10.0, traj.max_acceleration_bound_mps2 / 3.0) > 0.99  # on a limit
    np.testing.assert_allclose(fit - anchor, lam * (xy - anchor))
    linear = model_of(Scenario.from_dict(small_scenario_dict))
    assert fit_motion(linear, xy, anchor) is xy or np.array_equal(fit_motion(linear, xy, anchor), xy)


def test_motion_scale_widens_the_bounds_once():
    """The spline's bounds carry ``BOUND_SAFETY`` already: ``motion_scale`` puts them at ``SHRINK`` times the limits,
    not ``SHRINK / BOUND_SAFETY`` (a second widening only makes the loop smaller)."""
    from uav_isac_ros.model.spline_limits import SHRINK

    rng = np.random.default_rng(5)
    xy = rng.uniform(-200, 200, (10, 2))
    traj = CommandedTrajectory.spline(xy, 4.0)
    lam = motion_scale(xy, 4.0, 10.0, 3.0)
    assert lam == min(SHRINK * 10.0 / traj.max_speed_bound_mps, SHRINK * 3.0 / traj.max_acceleration_bound_mps2)


def test_the_nlp_spline_rows_have_exact_derivatives(monkeypatch):
    """The hand-assembled Jacobian and Hessian given to IPOPT equal CasADi's automatic ones (spline rows on). The
    graph is built with the SX kernels (``UAV_ISAC_NATIVE_KERNELS=0``): CasADi differentiates it here, and a
    compiled kernel has no derivatives (``methods/nlp/native.py``)."""
    monkeypatch.setenv("UAV_ISAC_NATIVE_KERNELS", "0")
    lay = Layout(7, 2, 3, 1, (), (), spline=True)
    comp = build(lay)
    rng = np.random.default_rng(0)
    z = rng.normal(size=lay.num_variables)
    p = np.abs(rng.normal(size=lay.num_parameters)) + 0.5
    zs = ca.MX.sym("z", lay.num_variables)
    g_sym = comp.jac_g(zs, p)[0]
    jac = np.array(comp.jac_g(z, p)[1])
    np.testing.assert_allclose(jac, np.array(ca.Function("j", [zs], [ca.jacobian(g_sym, zs)])(z)), atol=1e-10)
    lam = rng.normal(size=lay.num_constraints)
    hess = np.array(comp.hess_lag(z, p, 0.0, lam))
    ad = np.array(ca.Function("h", [zs], [ca.hessian(ca.dot(ca.DM(lam), g_sym), zs)[0]])(z))
    np.testing.assert_allclose(np.triu(hess), np.triu(ad), atol=1e-10)
    assert lay.g_motion.stop - lay.g_motion.start == 21
    assert Layout(7, 2, 3, 1, (), ()).g_motion.stop == Layout(7, 2, 3, 1, (), ()).g_speed.stop  # none without
