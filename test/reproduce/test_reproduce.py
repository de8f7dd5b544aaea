"""The Section V reproduction pipeline at CI size (``--quick``): same code path as ``make reproduce``.

One run of ``python -m uav_isac_ros.reproduce --quick`` (8 slots, L = 3, 2 users,
two sweep points, capped iterations, two worker processes) writes every figure,
results.json and results.md; the tests check their structure, so the script
cannot rot. ``make reproduce`` itself (the full size) is not part of ``make test``.
"""
from __future__ import annotations

import json
import math
import time

import pytest

from uav_isac_ros import reproduce as rp

EXPERIMENTS = ("detection_st", "crb_st", "convergence", "optimized_crb", "crb_value", "trajectory", "targeted_region_value")
RUN_KEYS = ("method", "status", "min_throughput_bits_per_hz", "max_crb_m2", "iterations", "wall_time_s")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    t0 = time.perf_counter()
    code = rp.main(["--quick", "--output", str(out), "--workers", "2", "--no-progress"])
    wall = time.perf_counter() - t0
    data = json.loads((out / "results.json").read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    return out, code, data, (out / "results.md").read_text(), wall


def test_exit_code_and_wall_time(quick_run):
    _, code, data, _, wall = quick_run
    assert code == 0
    assert data["meta"]["quick"] is True
    assert wall < 300.0  # a rot guard, not a benchmark (about a minute on two cores)


def test_render_only_rewrites_the_report_and_figures_from_results_json(quick_run, tmp_path):
    out, _, _, md, _ = quick_run
    copy = tmp_path / "copy"
    copy.mkdir()
    (copy / "results.json").write_text((out / "results.json").read_text())
    assert rp.main(["--output", str(copy), "--render-only"]) == 0
    assert (copy / "results.md").read_text() == md  # the same report from the same numbers
    for name in rp.FIGURES:
        assert (copy / "figures" / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert rp.main(["--output", str(tmp_path / "empty"), "--render-only"]) == 2  # no results.json: a clear error


def test_every_figure_is_a_png(quick_run):
    out = quick_run[0]
    for name in rp.FIGURES:
        p = out / "figures" / f"{name}.png"
        assert p.is_file(), name
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert p.stat().st_size > 10_000


def test_results_json_has_an_entry_per_experiment_with_inputs(quick_run):
    exp = quick_run[2]["experiments"]
    for name in EXPERIMENTS:
        assert name in exp and "inputs" in exp[name], name
    st = rp.Settings.quick_ci()
    for name, key, points in (("crb_value", "crb_max_m2", st.xi_sweep), ("targeted_region_value", "radius_m", st.radius_sweep)):
        runs = exp[name]["runs"]
        assert len(runs) == len(points) * len(rp.METHOD_ORDER)
        assert sorted({r[key] for r in runs}) == sorted(points)
        for r in runs:
            for k in RUN_KEYS:
                assert k in r, (name, k)
            assert r["status"] in ("converged", "iteration_limit", "time_limit", "infeasible", "failed")
    for xi, ms in exp["convergence"]["runs"].items():
        assert set(ms) == set(rp.METHOD_ORDER)
        for m, r in ms.items():
            its = [q for q in r["records"] if q["accepted"] and q["min_throughput_bits_per_hz"] is not None]
            assert its, (xi, m)
    for xi, ms in exp["optimized_crb"]["runs"].items():
        for m, r in ms.items():
            if r["max_crb_m2"] is not None:
                assert len(r["per_slot_max_crb_m2"]) == 8
                assert max(r["per_slot_max_crb_m2"]) <= float(xi) * (1 + 1e-9)  # published trajectories meet xi_l
    assert len(exp["detection_st"]["powers"]) == 2
    assert len(exp["crb_st"]["points"]) == len(st.xi_sweep)


def test_claims_table_has_a_row_per_claim(quick_run):
    _, _, data, md, _ = quick_run
    claims = data["claims"]
    assert [c["id"] for c in claims] == list(rp.CLAIM_IDS)
    for c in claims:
        assert c["claim"] and c["measured"] and c["holds"] in (True, False, None)
    table = md.split("## Claims", 1)[1].split("\n## ", 1)[0]
    rows = [ln for ln in table.splitlines() if ln.startswith("| ") and not ln.startswith("| claim |")]
    assert len(rows) == len(rp.CLAIM_IDS)
    by_id = {c["id"]: c for c in claims}
    # guarantees that do not depend on the problem size
    assert by_id["monotone_objective"]["holds"] is True
    assert by_id["published_never_violate"]["holds"] is True
    assert by_id["whole_region_feasible"]["holds"] is True


def test_markdown_shows_every_figure_and_the_run(quick_run):
    md = quick_run[3]
    for name in rp.FIGURES:
        assert f"](figures/{name}.png)" in md
    assert "wall time" in md and "UTC" in md
    assert "## Every run" in md


def test_monotone_tolerance():
    ok, worst, _ = rp.monotone([(1, 100.0), (2, 99.95), (3, 101.0)], increasing=True)
    assert ok and worst < 0
    ok, _, where = rp.monotone([(1, 100.0), (2, 90.0)], increasing=True)
    assert not ok and "1 -> 2" in where
    ok, _, _ = rp.monotone([(1, 100.0), (2, math.nan)], increasing=False)
    assert not ok
