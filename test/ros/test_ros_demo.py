"""``make demo`` end to end: nodes as subprocesses, the ground station, a clean stop, exit code 0."""
from __future__ import annotations

import subprocess
import sys

from .rostest_utils import ROOT


def test_run_demo_plans_answers_and_stops_cleanly(tmp_path):
    run = subprocess.run([sys.executable, str(ROOT / "examples" / "run_demo.py"), "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=180, cwd=ROOT)  # run_demo's own worst case ~111 s
    assert run.returncode == 0, f"run_demo failed:\n{run.stdout[-3000:]}\n{run.stderr[-3000:]}"
    out = run.stdout
    assert "plan: converged" in out or "plan: iteration_limit" in out or "plan: time_limit" in out, out
    table = [line for line in out.splitlines() if line.strip() and line.split()[0].replace(".", "").lstrip("-").isdigit()]
    assert len(table) == 9, out  # 3 points x 3 times
    inside = [line.split() for line in table if line.split()[-1] == "true"]
    assert len(inside) == 6 and all(row[6] == "true" and row[10] == "true" for row in inside), out  # guaranteed over D
    assert "check_region: pass" in out and "nodes stopped cleanly" in out
    png = tmp_path / "demo_plan.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
