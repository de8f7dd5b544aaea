"""``uav-isac-verify`` (CONTRACT section 4): every exit code, the failure lines and the report."""
from __future__ import annotations

import contextlib
import io
import json
from importlib.metadata import entry_points

import numpy as np
import pytest
import yaml

from uav_isac_ros.cli import plan as cli
from uav_isac_ros.cli import verify as verify_cli
from uav_isac_ros.methods.scp.initialization import circle


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = verify_cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture
def files(tmp_path, small_scenario_dict):
    """Write the small scenario and a trajectory (top-level x_m/y_m, or under ``trajectory``)."""
    scen = tmp_path / "scenario.yaml"
    scen.write_text(yaml.safe_dump(small_scenario_dict, sort_keys=False))

    def traj(xy, nested=False, name="traj.json", **extra):
        body = {"x_m": np.asarray(xy)[:, 0].tolist(), "y_m": np.asarray(xy)[:, 1].tolist(), **extra}
        path = tmp_path / name
        path.write_text(json.dumps({"trajectory": body} if nested else body))
        return path

    return scen, traj, small_scenario_dict


def _good(n):
    return circle(np.zeros(2), 30.0, n)  # steps 18.5 m < 40 m, inside Omega, CRB well below the limit


def test_console_script_is_declared():
    names = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    assert names.get("uav-isac-verify") == "uav_isac_ros.cli.verify:main"


@pytest.mark.parametrize("nested", [False, True])
def test_a_feasible_trajectory_is_proven_exit_0(files, nested):
    scen, traj, d = files
    code, out, err = _run([scen, traj(_good(d["num_slots"]), nested=nested)])
    assert code == 0, out + err
    assert out.startswith("proven: whole-region max CRB in [") and not err


def test_the_report_json_holds_every_check_and_the_certificate(files, tmp_path):
    scen, traj, d = files
    rep = tmp_path / "report.json"
    code, _, _ = _run([scen, traj(_good(d["num_slots"])), "--json", rep, "--tolerance", "1e-4"])
    assert code == 0
    r = json.loads(rep.read_text())
    assert r["status"] == "proven" and r["exit_code"] == 0 and r["failures"] == []
    assert r["speed"]["ok"] and r["detection"]["ok"] and r["crb"]["ok"]
    cert = r["crb"]["certificate"]
    assert cert["proven"] and cert["tolerance"] == 1e-4
    ub, lb = np.array(cert["per_slot_upper_bound_m2"]), np.array(cert["per_slot_lower_bound_m2"])
    assert np.all(ub <= d["crb_max_m2"]) and np.all(lb <= ub) and np.all(ub <= lb * (1 + 1e-4))


def test_crb_violation_exit_1_one_line_per_start_slot_with_witness_value_and_limit(files):
    scen, traj, d = files
    code, out, _ = _run([scen, traj(circle(np.zeros(2), 1.0, d["num_slots"]))])
    assert code == 1
    lines = [ln for ln in out.splitlines() if ln.startswith("CRB:")]
    assert len(lines) == d["num_slots"]
    for m, ln in enumerate(lines):
        assert f"start slot {m}:" in ln and "m^2 at (" in ln and f"> limit {d['crb_max_m2']:g} m^2" in ln
        value = float(ln.split(": ")[2].split(" m^2")[0])
        assert value > d["crb_max_m2"]
    assert out.splitlines()[-1].startswith("violated:")


def test_speed_violation_exit_1_names_the_step(files):
    scen, traj, d = files
    xy = _good(d["num_slots"])
    xy[3] += [35.0, 0.0]
    code, out, _ = _run([scen, traj(xy)])
    assert code == 1
    speed = [ln for ln in out.splitlines() if ln.startswith("speed:")]
    assert len(speed) == 1  # steps 18.5, 18.5, 16.5, 51.2, 18.5, ... m: only q_3 -> q_4 is too long
    assert speed[0].startswith("speed: slot 3 -> 4: step 51.17") and "> limit 40 m" in speed[0]


def test_detection_violation_exit_1_names_the_slot_and_the_farthest_point(files):
    scen, traj, d = files
    code, out, _ = _run([scen, traj(circle(np.array([95.0, 0.0]), 10.0, d["num_slots"]))])
    assert code == 1
    det = [ln for ln in out.splitlines() if ln.startswith("detection:")]
    assert det and all("dB at (" in ln and "< threshold" in ln for ln in det)
    # the farthest point of the 20 m disc from a slot at x > 0 is on its far side
    assert all(float(ln.split("at (")[1].split(",")[0]) < 0 for ln in det)


def test_undecided_within_the_cell_budget_exit_3(files):
    scen, traj, d = files
    code, out, _ = _run([scen, traj(_good(d["num_slots"])), "--cell-budget", "170"])
    assert code == 3
    assert "undecided within the cell budget" in out and out.splitlines()[-1].startswith("undecided:")


def test_a_violation_wins_over_undecided_slots(files):
    scen, traj, d = files
    xy = _good(d["num_slots"])
    xy[3] += [35.0, 0.0]  # a speed violation, and a budget too small to decide the CRB
    code, _, _ = _run([scen, traj(xy), "--cell-budget", "170"])
    assert code == 1


@pytest.mark.parametrize("body, key", [
    ({"x_m": [0.0] * 10}, "y_m"),
    ({"x_m": [0.0] * 9, "y_m": [0.0] * 9}, "x_m"),
    ({"x_m": [0.0] * 10, "y_m": [0.0] * 9 + ["a"]}, "y_m[9]"),
    ({"x_m": [0.0] * 10, "y_m": [0.0] * 9 + [True]}, "y_m[9]"),
    ({"x_m": 3.0, "y_m": [0.0] * 10}, "x_m"),
    ({"trajectory": {"x_m": [0.0] * 10, "y_m": [0.0] * 10, "altitude_m": 30.0}}, "trajectory.altitude_m"),
    ({"trajectory": {"x_m": [0.0] * 10, "y_m": [0.0] * 10, "slot_s": 1.0}}, "trajectory.slot_s"),
    ({"status": "infeasible", "reason": "CRB limit"}, "trajectory"),
    ([1, 2, 3], "<file>"),
])
def test_bad_trajectory_exit_2_naming_the_key(files, tmp_path, body, key):
    scen, _, _ = files
    p = tmp_path / "t.json"
    p.write_text(json.dumps(body))
    code, out, err = _run([scen, p])
    assert code == 2 and not out
    assert key in err and len(err.strip().splitlines()) == 1


def test_non_finite_coordinate_exit_2(files, tmp_path):
    scen, _, _ = files
    p = tmp_path / "t.json"
    p.write_text('{"x_m": [0, 1, 2, 3, NaN, 5, 6, 7, 8, 9], "y_m": [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]}')
    code, _, err = _run([scen, p])
    assert code == 2 and "x_m[4]" in err


def test_missing_and_invalid_files_and_bad_options_exit_2(files, tmp_path, small_scenario_dict):
    scen, traj, d = files
    good = traj(_good(d["num_slots"]))
    assert _run([scen, tmp_path / "nope.json"])[0] == 2
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    code, _, err = _run([scen, bad])
    assert code == 2 and "bad.json" in err
    code, _, err = _run([tmp_path / "nope.yaml", good])
    assert code == 2 and "nope.yaml" in err
    del small_scenario_dict["crb_max_m2"]
    broken = tmp_path / "broken.yaml"
    broken.write_text(yaml.safe_dump(small_scenario_dict))
    code, _, err = _run([broken, good])
    assert code == 2 and "crb_max_m2" in err
    for opt in (["--tolerance", "0"], ["--tolerance", "nan"], ["--tolerance", "1e-9"], ["--cell-budget", "0"]):
        code, _, err = _run([scen, good] + opt)
        assert code == 2 and opt[0] in err


def test_an_internal_error_exits_4_not_1(files, monkeypatch):
    """A crash in the check must not read as "violated" (exit 1, Python's own code for an uncaught error)."""
    scen, traj, d = files

    def broken(*args, **kwargs):
        raise RuntimeError("simulated fault")

    monkeypatch.setattr(verify_cli, "verify", broken)
    code, out, err = _run([scen, traj(_good(d["num_slots"]))])
    assert code == 4 and "internal error" in err and "simulated fault" in err and out == ""


def test_a_plan_json_of_the_planner_is_verified_exit_0(tmp_path, small_scenario_dict):
    small_scenario_dict["max_iterations"] = 2
    scen = tmp_path / "s.yaml"
    scen.write_text(yaml.safe_dump(small_scenario_dict))
    plan = tmp_path / "plan.json"
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        assert cli.main([str(scen), "--output", str(plan), "--quiet"]) == 0
    code, out, _ = _run([scen, plan])
    assert code == 0, out
    # and a scenario with a stricter limit refuses the same plan (it is checked against the scenario given)
    small_scenario_dict["crb_max_m2"] = 0.001
    strict = tmp_path / "strict.yaml"
    strict.write_text(yaml.safe_dump(small_scenario_dict))
    assert _run([strict, plan])[0] == 1
