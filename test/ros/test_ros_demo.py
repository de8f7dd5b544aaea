"""``make demo`` end to end: nodes as subprocesses, the ground station, a clean stop, exit code 0, and the
plan it received exported (issue 17: origin, trajectory_timed, .plan, WPL and GeoJSON beside the plot), and the
follower's flight (RotorPy's multirotor, the demo's default vehicle, on the trajectory server's setpoint_trajectory)
judged by the server's tracking status (the flight issue)."""
from __future__ import annotations

import json
import re
import subprocess
import sys

from .rostest_utils import ROOT


def test_run_demo_plans_answers_and_stops_cleanly(tmp_path):
    run = subprocess.run([sys.executable, str(ROOT / "examples" / "run_demo.py"), "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)  # 92 to 125 s measured under load
    assert run.returncode == 0, f"run_demo failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    out = run.stdout
    assert "plan: converged" in out or "plan: iteration_limit" in out or "plan: time_limit" in out, out
    table = [line for line in out.splitlines() if line.strip() and line.split()[0].replace(".", "").lstrip("-").isdigit()]
    assert len(table) == 9, out  # 3 points x 3 times
    inside = [line.split() for line in table if line.split()[-1] == "true"]
    assert len(inside) == 6 and all(row[6] == "true" and row[10] == "true" for row in inside), out  # guaranteed over D
    assert "check_region: pass" in out and "nodes stopped cleanly" in out
    # the follower flew the server's setpoints: the server judged its poses against the demo's eps (run_demo.TRACKING_TOLERANCE_M)
    tracking = re.search(r"tracking: (OK|WARN|STALE) .*\(error_m ([\d.]+), max_error_m ([\d.]+), tolerance_m 3, "
                         r"slots_outside \[([\d, ]*)\], (\d+) poses\)", out)
    assert tracking and int(tracking.group(5)) > 0 and float(tracking.group(2)) <= float(tracking.group(3)), out
    assert tracking.group(1) != "STALE", out
    covered = tracking.group(4).strip() == ""
    assert (tracking.group(1) == "OK") == covered, out
    if covered:  # poses at 20 Hz for the ~16 s of the first window; RotorPy flies the spline about 1 m behind
        assert int(tracking.group(5)) > 100 and float(tracking.group(3)) < 10.0, out
    else:  # an honest WARN: the demo must say why (a node held up on a loaded machine, setpoints that stopped)
        assert re.search(r"node warnings \(\d+\):\n(  .*\n)*  (trajectory_server|follower): \[WARN\].*(held up|no setpoint)", out), out
    assert ("flight: every slot judged so far was flown within 3 m" in out) == covered, out
    assert ("flight: WARN: slots " in out) == (not covered), out
    # the flown answers of the first window (slots 0..4, flown by then) at the two points of D
    assert "flown answers for t-start 0 s (slot 0; localization window of 5 slots, flown by now; tracking_tolerance_m 3.0)" \
        in out, out
    det = re.findall(r"  detection    at \(([-\d.]+), ([-\d.]+)\) m, slot 0: snr_db ([-\d.]+) planned, snr_flown_db "
                     r"([-\d.]+|nan) flown, flown (\w+), within_tolerance (\w+): (OK|WARN)", out)
    loc = re.findall(r"  localization at \(([-\d.]+), ([-\d.]+)\) m, slots 0,1,2,3,4: crb_m2 ([\d.]+) planned, "
                     r"crb_flown_m2 ([\d.]+|nan) flown, flown (\w+), within_tolerance (\w+): (OK|WARN)", out)
    assert len(det) == 2 and len(loc) == 2, out
    threshold_db = float(table[0].split()[5])
    for rows in (det, loc):
        for _, _, _, _, flown, within, level in rows:
            assert flown in ("complete", "partial", "none") and within in ("true", "false"), out
            assert (level == "OK") == (within == "true"), out
    if covered:  # flown within eps: the plan's proof covers the flown positions (both points are in D)
        assert all(r[4] == "complete" and r[5] == "true" for r in det + loc), out
        assert all(float(r[3]) >= threshold_db for r in det) and all(float(r[3]) <= 10.0 for r in loc), out
    png = tmp_path / "demo_plan.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # the geo topics: the origin of config/paper_geo.yaml, the timed loop of 25 points over one period
    assert "origin: 47.39770000 deg N, 8.54560000 deg E, 488 m AMSL" in out, out
    timed = re.search(r"trajectory_timed: 25 points every 4 s, lap ([\d.]+) s .*max leg speed ([\d.]+) m/s", out)
    assert timed and float(timed.group(1)) == 100.0 and 0.0 < float(timed.group(2)) <= 10.0 + 1e-9, out
    # the plan received, written for uav-isac-export, and the three exports beside the plot
    plan = json.loads((tmp_path / "demo_plan.json").read_text())
    assert plan["origin"] == {"lat_deg": 47.3977, "lon_deg": 8.5456, "alt_m": 488.0}
    assert len(plan["trajectory"]["x_m"]) == 25 and plan["trajectory"]["slot_s"] == 4.0
    assert plan["scenario"]["origin_lat_deg"] == 47.3977 and len(plan["scenario"]["users"]) == 5
    for suffix, fmt in ((".plan", "qgc"), (".waypoints", "wpl"), (".geojson", "geojson")):
        assert f"export: wrote {tmp_path / ('demo_plan' + suffix)} ({fmt}, 25 poses" in out, out
    assert (tmp_path / "demo_plan.waypoints").read_text().startswith("QGC WPL 110\n")
    assert json.loads((tmp_path / "demo_plan.plan").read_text())["fileType"] == "Plan"
    assert json.loads((tmp_path / "demo_plan.geojson").read_text())["type"] == "FeatureCollection"
    assert re.search(r"export: predicted lap [\d.]+ s against the period 100\.00 s", out), out
