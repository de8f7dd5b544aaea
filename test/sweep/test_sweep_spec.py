"""The sweep file (CONTRACT section 5, "Sweeps"): every refusal names its key and comes before any run; the
expansion (grid x drops x methods), reproducible drops, run ids, costs; the rows and the summary plot."""
from __future__ import annotations

import contextlib
import copy
import io
import itertools
from pathlib import Path

import numpy as np
import pytest
import yaml

from uav_isac_ros.scenario import Scenario, load_scenario
from uav_isac_ros.sweep import SweepError, load_sweep, parse_sweep
from uav_isac_ros.cli import sweep as sweep_cli
from uav_isac_ros.sweep.results import FIXED_COLUMNS, failed_row, plot_summary, read_csv, row_from_plan, write_csv

REPO = Path(__file__).resolve().parents[2]
PAPER = str(REPO / "config" / "paper.yaml")
DROPS = {"count": 3, "seed": 1, "box": [-200.0, -150.0, 100.0, 200.0], "users": 4}


def good() -> dict:
    return {"base": PAPER, "grid": {"crb_max_m2": [5, 10], "num_slots": [10, 12]}, "user_drops": copy.deepcopy(DROPS),
            "methods": ["default", "scp"]}


def with_(path: str, value):
    """A copy of the good sweep with one entry (dotted path) set, or removed when ``value`` is ``...``."""
    d = good()
    *head, last = path.split(".")
    node = d
    for k in head:
        node = node[k]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return d


BAD = [
    ("unknown-key", with_("gird", {"crb_max_m2": [1]}), "gird"),
    ("missing-base", with_("base", ...), "base"),
    ("missing-grid", with_("grid", ...), "grid"),
    ("empty-grid", with_("grid", {}), "grid"),
    ("grid-not-a-mapping", with_("grid", [5, 10]), "grid"),
    ("grid-unknown-scenario-key", with_("grid.crb_max", [5]), "grid.crb_max"),
    ("grid-empty-values", with_("grid.crb_max_m2", []), "grid.crb_max_m2"),
    ("grid-values-not-a-list", with_("grid.crb_max_m2", 5), "grid.crb_max_m2"),
    ("grid-value-refused", with_("grid.crb_max_m2", [5, -1]), "grid.crb_max_m2[1]"),
    ("grid-value-wrong-type", with_("grid.num_slots", [10, "many"]), "grid.num_slots[1]"),
    ("grid-combination-refused", with_("grid", {"num_slots": [6, 10], "localization_slots": [3, 8]}), "grid.localization_slots"),
    ("grid-method", with_("grid.method", ["scp"]), "grid.method"),
    ("grid-users-with-drops", with_("grid.users", [[[0, 0]]]), "grid.users"),
    ("grid-repeated-value", with_("grid.crb_max_m2", [5, 5.0]), "grid"),
    ("drops-not-a-mapping", with_("user_drops", 3), "user_drops"),
    ("drops-unknown-key", with_("user_drops.size", 3), "user_drops.size"),
    ("drops-missing-count", with_("user_drops.count", ...), "user_drops.count"),
    ("drops-zero-count", with_("user_drops.count", 0), "user_drops.count"),
    ("drops-fractional-count", with_("user_drops.count", 2.5), "user_drops.count"),
    ("drops-negative-seed", with_("user_drops.seed", -1), "user_drops.seed"),
    ("drops-zero-users", with_("user_drops.users", 0), "user_drops.users"),
    ("drops-box-three-numbers", with_("user_drops.box", [0, 0, 1]), "user_drops.box"),
    ("drops-box-empty-area", with_("user_drops.box", [0, 0, 0, 10]), "user_drops.box"),
    ("drops-box-nan", with_("user_drops.box", [0, 0, float("nan"), 10]), "user_drops.box"),
    ("drops-box-string", with_("user_drops.box", "everywhere"), "user_drops.box"),
    ("methods-unknown", with_("methods", ["default", "fastest"]), "methods[1]"),
    ("methods-empty", with_("methods", []), "methods"),
    ("methods-twice", with_("methods", ["scp", "scp"]), "methods"),
    ("base-missing-file", with_("base", "no-such-scenario.yaml"), "base"),
    ("base-not-a-scenario", with_("base", 3), "base"),
    ("base-bad-key", with_("base", {**load_scenario(PAPER).to_dict(), "altitude_m": -5.0}), "base.altitude_m"),
    ("root-not-a-mapping", [1, 2], "<root>"),
]


@pytest.mark.parametrize("data, key", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_a_bad_sweep_is_refused_naming_the_key(data, key):
    with pytest.raises(SweepError) as info:
        parse_sweep(data, REPO)
    assert info.value.key == key
    assert f"sweep key '{key}'" in str(info.value)


@pytest.mark.parametrize("data, key", [c[1:] for c in BAD if c[0] in ("empty-grid", "grid-value-refused", "unknown-key",
                                                                      "drops-box-empty-area")])
def test_the_command_refuses_a_bad_sweep_with_exit_2_before_any_run(data, key, tmp_path):
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data))
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = sweep_cli.main([str(path), "--output", str(tmp_path / "out")])
    assert code == 2
    assert err.getvalue().count("\n") == 1 and f"sweep key '{key}'" in err.getvalue()
    assert not (tmp_path / "out").exists()  # refused before any run: no cluster, no output


def test_expansion_is_the_product_of_grid_drops_and_methods():
    sweep = parse_sweep(good(), REPO)
    runs = sweep.runs()
    assert len(runs) == 2 * 2 * 3 * 2
    combos = [(r.grid["crb_max_m2"], r.grid["num_slots"], r.drop, r.method) for r in runs]
    assert combos == list(itertools.product([5, 10], [10, 12], range(3), ["default", "scp"]))
    assert len({r.run_id for r in runs}) == len(runs)
    base = load_scenario(PAPER)
    for r in runs:
        sc = Scenario.from_dict(r.scenario)  # the whole mapping: uav-isac-plan can redo the run from it alone
        assert sc.to_dict() == r.scenario
        assert sc.crb_max_m2 == r.grid["crb_max_m2"] and sc.num_slots == r.grid["num_slots"] and sc.method == r.method
        assert sc.altitude_m == base.altitude_m and r.scenario["sensing_regions"] == base.to_dict()["sensing_regions"]
        assert sc.users_m.tolist() == sweep.drops.layout_m(r.drop)


def test_user_drops_are_reproducible_inside_the_box_and_differ_between_drops():
    a, b = parse_sweep(good(), REPO), parse_sweep(good(), REPO)
    assert [r.run_id for r in a.runs()] == [r.run_id for r in b.runs()]  # same file, same runs
    layouts = [np.array(a.drops.layout_m(k)) for k in range(DROPS["count"])]
    xmin, ymin, xmax, ymax = DROPS["box"]
    for xy in layouts:
        assert xy.shape == (DROPS["users"], 2)
        assert np.all((xy[:, 0] >= xmin) & (xy[:, 0] <= xmax) & (xy[:, 1] >= ymin) & (xy[:, 1] <= ymax))
    assert not np.allclose(layouts[0], layouts[1])
    more = with_("user_drops.count", 5)  # drop k does not depend on how many drops there are
    assert parse_sweep(more, REPO).drops.layout_m(2) == a.drops.layout_m(2)
    other = with_("user_drops.seed", 2)
    assert parse_sweep(other, REPO).drops.layout_m(0) != a.drops.layout_m(0)


def test_run_ids_change_with_the_scenario_so_a_kept_plan_is_of_this_scenario():
    a = parse_sweep(good(), REPO).runs()[0]
    d = good()
    d["base"] = {**load_scenario(PAPER).to_dict(), "altitude_m": 25.0}
    b = parse_sweep(d, REPO).runs()[0]
    assert a.grid == b.grid and a.drop == b.drop and a.method == b.method
    assert a.run_id != b.run_id
    assert a.run_id.startswith("crb_max_m2=5_num_slots=10_drop=0_default-")


def test_costs_rank_bigger_runs_first():
    runs = {(r.grid["num_slots"], r.method): r.cost for r in parse_sweep(good(), REPO).runs()}
    assert runs[(12, "default")] > runs[(10, "default")]
    assert runs[(10, "scp")] > runs[(10, "default")]


def test_base_file_is_relative_to_the_sweep_file_and_methods_default(tmp_path):
    (tmp_path / "sc").mkdir()
    (tmp_path / "sc" / "paper.yaml").write_text(Path(PAPER).read_text())
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump({"base": "sc/paper.yaml", "grid": {"crb_max_m2": [2.5, 5]}}))
    sweep = load_sweep(path)
    assert sweep.methods == ("default",) and sweep.drops is None
    runs = sweep.runs()
    assert [r.drop for r in runs] == [None, None]
    assert runs[0].scenario["users"] == load_scenario(PAPER).to_dict()["users"]


def test_example_sweep_is_valid():
    sweep = load_sweep(REPO / "examples" / "sweep.yaml")
    assert sweep.grid_keys[0] == "crb_max_m2" and sweep.drops is not None and sweep.drops.count == 10
    assert len(sweep.runs()) == len(sweep.grid["crb_max_m2"]) * 10 * len(sweep.methods)


def test_rows_csv_and_summary_plot(tmp_path):
    sweep = parse_sweep(good(), REPO)
    runs = sweep.runs()
    rows = []
    for i, r in enumerate(runs):
        if i % 5 == 4:
            rows.append(failed_row(r, "engine: KilledWorker: died"))
            continue
        plan = {"status": "converged", "reason": "", "min_throughput_bits_per_hz": 100.0 + i, "max_crb_m2": 1.0 + i,
                "certificate": {"per_slot_upper_bound_m2": [0.5, 1.5 + i]}, "sweep": {"seconds": 0.25, "worker": "tcp://w:1"}}
        rows.append(row_from_plan(r, plan))
    write_csv(tmp_path, sweep, rows)
    back = read_csv(tmp_path / "results.csv")
    assert list(back[0]) == ["run_id", "crb_max_m2", "num_slots", *FIXED_COLUMNS]
    assert len(back) == len(runs)
    assert back[0]["proven_bound_m2"] == "1.5" and back[0]["worker"] == "tcp://w:1" and back[0]["crb_max_m2"] == "5"
    assert back[4]["status"] == "failed" and back[4]["min_throughput_bits_per_hz"] == "" and "KilledWorker" in back[4]["reason"]
    png = plot_summary(tmp_path, sweep, rows)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000

