"""The offline CLI (CONTRACT section 2): exit codes, messages, PLAN.json, plot, progress."""
from __future__ import annotations

import contextlib
import io
import json
import math
import re

import numpy as np
import pytest
import yaml

from uav_isac_ros.cli import plan as cli
from uav_isac_ros.scenario import Scenario, model_of

PROGRESS = re.compile(r"iter\s+\d+.*min throughput.*max CRB.*elapsed", re.IGNORECASE)
PLAN_KEYS = {"status", "reason", "method", "scenario", "trajectory", "schedule", "throughput_bits_per_hz",
             "min_throughput_bits_per_hz", "max_crb_m2", "reference_targets_m", "iterations", "elapsed_s"}


def _write(path, data):
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return str(path)


def _run(argv):
    """cli.main with stdout and stderr captured; returns (exit code, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


# -- bad input: exit 2, one message naming the key ------------------------------------------------


def test_bad_input_exits_2_naming_the_key(tmp_path, bad_scenario_case, capsys):
    """``bad_scenario_case`` (conftest), written as YAML: exit 2 and one message naming the key."""
    _, data, key = bad_scenario_case
    code = cli.main([_write(tmp_path / "s.yaml", data), "--output", str(tmp_path / "plan.json"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert key in err
    assert len(err.strip().splitlines()) == 1  # one message
    assert not (tmp_path / "plan.json").exists()  # refused before any solving


@pytest.mark.parametrize("line, key", [
    ("altitude_m: .nan", "altitude_m"),
    ("altitude_m: .inf", "altitude_m"),
    ("crb_max_m2: -.inf", "crb_max_m2"),
    ("num_slots: .inf", "num_slots"),
    ("period_s: true", "period_s"),
    ("max_speed_mps: 'fast'", "max_speed_mps"),
    ("frame_id: yes", "frame_id"),  # YAML 1.1 boolean, not a string
    ("random_seed: 0.5", "random_seed"),
])
def test_yaml_literals_non_finite_and_wrong_type_exit_2(tmp_path, small_scenario_dict, line, key, capsys):
    key0 = line.split(":")[0]
    text = yaml.safe_dump({k: v for k, v in small_scenario_dict.items() if k != key0}, sort_keys=False) + line + "\n"
    p = tmp_path / "s.yaml"
    p.write_text(text)
    assert cli.main([str(p), "--quiet"]) == 2
    assert key in capsys.readouterr().err


def test_missing_file_and_invalid_yaml_exit_2(tmp_path, capsys):
    assert cli.main([str(tmp_path / "nope.yaml")]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    p = tmp_path / "bad.yaml"
    p.write_text("altitude_m: [1, 2\n")
    assert cli.main([str(p)]) == 2
    assert "bad.yaml" in capsys.readouterr().err


def test_unknown_method_option_exits_2(tmp_path, small_scenario_dict, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([_write(tmp_path / "s.yaml", small_scenario_dict), "--method", "fastest"])
    assert exc.value.code == 2
    assert "--method" in capsys.readouterr().err


# -- happy path ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def happy(tmp_path_factory, scenario_dict_factory):
    d = tmp_path_factory.mktemp("cli")
    data = scenario_dict_factory()
    data["max_iterations"] = 4
    scen = _write(d / "scenario.yaml", data)
    code, out, err = _run([scen, "--output", str(d / "plan.json"), "--plot", str(d / "plan.png")])
    def strict(c):  # PLAN.json is JSON: NaN and Infinity are not
        raise ValueError(f"non-JSON constant {c} in PLAN.json")

    return {"dir": d, "scenario": scen, "data": data, "code": code, "out": out, "err": err,
            "plan": json.loads((d / "plan.json").read_text(), parse_constant=strict)}


def test_happy_path_exit_0_and_plan_json_has_every_contract_key(happy):
    assert happy["code"] == 0
    plan = happy["plan"]
    assert PLAN_KEYS <= set(plan)
    assert plan["status"] in ("converged", "iteration_limit", "time_limit")
    assert plan["method"] == "default"
    assert isinstance(plan["reason"], str)
    assert isinstance(plan["elapsed_s"], float) and plan["elapsed_s"] > 0


def test_plan_json_types_and_shapes(happy):
    plan, data = happy["plan"], happy["data"]
    n, k = data["num_slots"], len(data["users"])
    tr = plan["trajectory"]
    assert set(tr) >= {"x_m", "y_m", "altitude_m", "slot_s"}
    assert len(tr["x_m"]) == len(tr["y_m"]) == n
    assert all(isinstance(v, float) for v in tr["x_m"] + tr["y_m"])
    assert tr["altitude_m"] == data["altitude_m"]
    assert tr["slot_s"] == pytest.approx(data["period_s"] / n)
    sched = np.array(plan["schedule"])
    assert sched.shape == (n, k)
    assert np.all(sched >= 0) and sched.sum(1) == pytest.approx(np.ones(n), abs=1e-9)
    u = np.array(plan["throughput_bits_per_hz"])
    assert u.shape == (k,)
    assert plan["min_throughput_bits_per_hz"] == pytest.approx(u.min())
    assert 0 < plan["max_crb_m2"] <= data["crb_max_m2"]
    cert = plan["certificate"]  # CONTRACT section 4: proven, every upper bound within the limit
    assert cert["proven"] is True and cert["tolerance"] == 1e-3 and cert["cells"] > 0
    ub, lb = np.array(cert["per_slot_upper_bound_m2"]), np.array(cert["per_slot_lower_bound_m2"])
    assert ub.shape == lb.shape == (n,) and np.array(cert["per_slot_witness_m"]).shape == (n, 2)
    assert np.all(ub <= data["crb_max_m2"]) and np.all(lb <= ub) and np.all(ub <= lb * (1 + 1e-3))
    assert plan["max_crb_m2"] == lb.max() and plan["per_slot_max_crb_m2"] == cert["per_slot_lower_bound_m2"]
    ref = np.array(plan["reference_targets_m"])
    assert ref.size == 0 or ref.shape[1] == 2
    assert len(plan["iterations"]) >= 2
    for it in plan["iterations"]:  # the method's iterations: every number present, as the contract shows them
        assert {"min_throughput_bits_per_hz", "max_crb_m2", "elapsed_s"} <= set(it)
        assert isinstance(it["min_throughput_bits_per_hz"], float)
        assert isinstance(it["max_crb_m2"], float) and isinstance(it["elapsed_s"], float)
        assert it["phase"] in ("nlp", "final")
    # the NLP's unchecked solves (continuation paths, skipped starts) are kept apart; the seed's feasibility
    # phase runs only when no start passed the check
    assert all(it["phase"] == "continuation" for it in plan["continuation_iterations"])
    assert plan["continuation_iterations"] and all(it["phase"] == "feasibility" for it in plan["feasibility_iterations"])
    # the effective scenario holds every key and reloads to the same scenario
    sc = Scenario.from_dict(plan["scenario"])
    assert sc.to_dict() == plan["scenario"]
    for key, value in data.items():
        assert plan["scenario"][key] == value
    # the numbers are those of the trajectory: U_k recomputed from x, y and the schedule
    xy = np.column_stack((tr["x_m"], tr["y_m"]))
    assert model_of(sc).throughput_bits_per_hz(xy, sched, sc.users_m) == pytest.approx(u, rel=1e-9)


def test_plot_png_is_written(happy):
    png = happy["dir"] / "plan.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000


def test_progress_one_line_per_iteration_on_stderr(happy):
    lines = [ln for ln in happy["err"].splitlines() if PROGRESS.search(ln)]
    plan = happy["plan"]
    assert len(lines) == len(plan["iterations"]) + len(plan["feasibility_iterations"]) + len(plan["continuation_iterations"])
    assert happy["plan"]["status"] in happy["out"]  # the summary goes to stdout
    assert not PROGRESS.search(happy["out"])
    # the last record's "best" is what the plan returned
    last = happy["plan"]["iterations"][-1]
    assert last["best_min_throughput_bits_per_hz"] == pytest.approx(happy["plan"]["min_throughput_bits_per_hz"], rel=1e-12)


def test_quiet_prints_no_progress(happy, tmp_path):
    code, out, err = _run([happy["scenario"], "--quiet", "--output", str(tmp_path / "p.json")])
    assert code == 0
    assert not [ln for ln in err.splitlines() if PROGRESS.search(ln)]
    assert json.loads((tmp_path / "p.json").read_text())["status"] in ("converged", "iteration_limit", "time_limit")


def test_method_option_overrides_the_scenario(tmp_path, small_scenario_dict):
    small_scenario_dict["max_iterations"] = 2
    code, _, _ = _run([_write(tmp_path / "s.yaml", small_scenario_dict), "--method", "taylor-fixed", "--quiet",
                       "--output", str(tmp_path / "p.json")])
    assert code == 0
    assert json.loads((tmp_path / "p.json").read_text())["method"] == "taylor-fixed"


# -- infeasible and failed -----------------------------------------------------------------------


@pytest.mark.parametrize("change, words", [
    ({"crb_max_m2": 1e-4}, ("CRB limit", "crb_max_m2")),
    ({"detection_radius_m": 15.0}, ("deployment region", "detection")),  # region radius 20 m > 15 m
])
def test_infeasible_exits_3_with_status_and_reason_only(tmp_path, small_scenario_dict, change, words):
    small_scenario_dict.update(change)
    code, out, err = _run([_write(tmp_path / "s.yaml", small_scenario_dict), "--quiet", "--output", str(tmp_path / "p.json"),
                           "--plot", str(tmp_path / "p.png")])
    assert code == 3
    plan = json.loads((tmp_path / "p.json").read_text())
    assert set(plan) == {"status", "reason"}
    assert plan["status"] == "infeasible"
    assert all(w in plan["reason"] for w in words)
    assert plan["reason"] in err  # the reason is also printed
    assert not (tmp_path / "p.png").exists()


def test_time_limit_before_any_feasible_trajectory_exits_4(tmp_path, small_scenario_dict):
    small_scenario_dict.update(crb_max_m2=1e-4, time_limit_s=1e-6)
    code, out, err = _run([_write(tmp_path / "s.yaml", small_scenario_dict), "--quiet", "--output", str(tmp_path / "p.json")])
    assert code == 4
    assert "time limit" in err


def test_time_limit_after_a_feasible_start_returns_it_with_exit_0(tmp_path, small_scenario_dict):
    small_scenario_dict.update(time_limit_s=1e-6)
    code, out, err = _run([_write(tmp_path / "s.yaml", small_scenario_dict), "--quiet", "--output", str(tmp_path / "p.json")])
    plan = json.loads((tmp_path / "p.json").read_text())
    assert code == 0 and plan["status"] == "time_limit"
    assert plan["max_crb_m2"] <= small_scenario_dict["crb_max_m2"]
    assert math.isfinite(plan["min_throughput_bits_per_hz"])


def test_a_deployment_region_shrunk_to_a_point_is_infeasible_not_a_crash(tmp_path, small_scenario_dict):
    """d0_bar equal to the region's radius leaves Omega a single point: echoes from one position
    cannot localize. The answer is exit 3 with a reason, not a solver crash (exit 1)."""
    small_scenario_dict["detection_radius_m"] = small_scenario_dict["sensing_regions"][0]["circle"]["radius"]
    code, out, err = _run([_write(tmp_path / "s.yaml", small_scenario_dict), "--quiet", "--output", str(tmp_path / "p.json")])
    assert code == 3
    plan = json.loads((tmp_path / "p.json").read_text())
    assert plan["status"] == "infeasible" and "single point" in plan["reason"]


def test_an_unexpected_planner_error_exits_4_with_the_reason_in_plan_json(tmp_path, small_scenario_dict, monkeypatch):
    import uav_isac_ros.planner as scp

    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(scp, "plan", broken)
    out_json = tmp_path / "p.json"
    out_json.write_text('{"status": "converged"}')  # a stale plan from an earlier run must not survive
    code, out, err = _run([_write(tmp_path / "s.yaml", small_scenario_dict), "--quiet", "--output", str(out_json)])
    assert code == 4
    assert json.loads(out_json.read_text()) == {"status": "failed", "reason": "planner failure: RuntimeError: boom"}
    assert "boom" in err
