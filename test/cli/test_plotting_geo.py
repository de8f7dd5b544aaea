"""The geographic grid of the plan figures (issue 17): lines of constant latitude and longitude placed
with ``Origin.to_enu``, at round steps, labelled in degrees; none without an origin."""
from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from uav_isac_ros.cli import plan as plan_cli
from uav_isac_ros.cli import plotting
from uav_isac_ros.geo.origin import Origin
from uav_isac_ros.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]
PAPER_GEO = ROOT / "config" / "paper_geo.yaml"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(PAPER_GEO)


def loop_m(radius_m: float = 150.0, n: int = 25) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return np.column_stack((radius_m * np.cos(t), radius_m * np.sin(t)))


def grid_lines(ax) -> list:
    return [line for line in ax.lines if str(line.get_gid() or "").startswith("geo-grid")]


def test_save_layout_with_an_origin_writes_the_figure_with_the_grid(tmp_path, scenario):
    out = plotting.save_layout(tmp_path / "geo" / "layout.png", "geo grid", xy_m=loop_m(), users_m=scenario.users_m,
                               region=scenario.region, origin=scenario.origin)
    assert out.is_file() and out.read_bytes()[:8] == PNG and out.stat().st_size > 20_000


def test_grid_lines_lie_where_origin_to_enu_puts_their_latitude_and_longitude(scenario):
    origin = scenario.origin
    fig, ax = plt.subplots()
    try:
        plotting.plot_layout(ax, loop_m(), scenario.users_m, scenario.region)  # the view of the paper plan
        view = (*ax.get_xlim(), *ax.get_ylim())
        lines = plotting.draw_geo_grid(ax, origin)
        assert (*ax.get_xlim(), *ax.get_ylim()) == pytest.approx(view)  # the view is kept
        kinds = {g.kind for g in lines}
        assert kinds == {"lat", "lon"}
        for g in lines:
            xy = np.asarray(g.line.get_xydata())
            np.testing.assert_allclose(xy, origin.to_enu(g.latlon_deg[:, 0], g.latlon_deg[:, 1]), rtol=0, atol=1e-9)
            const = g.latlon_deg[:, 0 if g.kind == "lat" else 1]
            assert np.all(const == g.value_deg)
            # independent of the stored samples: the drawn points map back to the line's latitude or longitude
            back = origin.to_geodetic(xy)[:, 0 if g.kind == "lat" else 1]
            np.testing.assert_allclose(back, g.value_deg, rtol=0, atol=1e-10)
            assert g.line.get_gid() == f"geo-grid {g.kind} {g.value_deg!r}"
        for kind in ("lat", "lon"):
            values = sorted(g.value_deg for g in lines if g.kind == kind)
            steps = np.diff(values)
            assert 2 <= len(values) <= plotting.GRID_MAX_LINES
            assert np.allclose(steps, steps[0], rtol=1e-6, atol=0)
            assert any(math.isclose(steps[0], s, rel_tol=1e-6) for s in plotting.GRID_STEPS_DEG)  # 1, 2 or 5 x 10^k
            assert all(math.isclose(v / steps[0], round(v / steps[0]), abs_tol=1e-6) for v in values)  # round values
        # the paper scenario spans about 0.005 deg of longitude: every 0.001 deg, labelled with 3 decimals
        lon_values = sorted(g.value_deg for g in lines if g.kind == "lon")
        assert np.diff(lon_values) == pytest.approx(0.001)
        labels = [t.get_text() for t in ax.texts if "°" in t.get_text()]
        assert f"{lon_values[0]:.3f}° E" in labels and any(label.endswith("° N") for label in labels)
    finally:
        plt.close(fig)


def test_grid_lines_cross_the_view_and_lines_of_latitude_run_east(scenario):
    fig, ax = plt.subplots()
    try:
        ax.set_xlim(-500.0, 500.0)
        ax.set_ylim(-300.0, 300.0)
        lines = plotting.draw_geo_grid(ax, scenario.origin)
        for g in lines:
            xy = np.asarray(g.line.get_xydata())
            if g.kind == "lat":  # spans the view west to east, nearly straight (the paper's extent)
                assert xy[0, 0] <= -500.0 and xy[-1, 0] >= 500.0 and np.ptp(xy[:, 1]) < 0.1
            else:
                assert xy[0, 1] <= -300.0 and xy[-1, 1] >= 300.0 and np.ptp(xy[:, 0]) < 0.1
    finally:
        plt.close(fig)


def test_grid_steps_are_round_and_fit_the_extent():
    assert plotting.grid_step_deg(8.5430, 8.5482) == pytest.approx(0.001)
    assert plotting.grid_step_deg(47.3962, 47.3994) == pytest.approx(0.0005)
    assert plotting.grid_step_deg(0.0, 1.0) == pytest.approx(0.2)
    assert plotting.grid_step_deg(10.0, 10.00004) == pytest.approx(1e-5)
    np.testing.assert_array_equal(plotting.grid_values_deg(8.5431, 8.5459, 0.001), [8.544, 8.545])
    assert plotting.format_deg(47.398, "lat", 0.001) == "47.398° N"
    assert plotting.format_deg(-33.85, "lat", 0.05) == "33.85° S"
    assert plotting.format_deg(-0.1275, "lon", 0.0005) == "0.1275° W"
    assert plotting.format_deg(151.2, "lon", 0.1) == "151.2° E"


def test_no_grid_without_an_origin(tmp_path, scenario):
    fig, ax = plt.subplots()
    try:
        plotting.plot_layout(ax, loop_m(), scenario.users_m, scenario.region)
        assert grid_lines(ax) == [] and not any("°" in t.get_text() for t in ax.texts)
        assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    finally:
        plt.close(fig)
    fig, ax = plt.subplots()
    try:
        plotting.plot_layout(ax, loop_m(), scenario.users_m, scenario.region, origin=Origin(47.3977, 8.5456, 488.0))
        assert len(grid_lines(ax)) >= 4 and ax.get_xlabel() == "x east [m]"
    finally:
        plt.close(fig)
    out = plotting.save_layout(tmp_path / "plain.png", "no origin", xy_m=loop_m(), users_m=scenario.users_m,
                               region=scenario.region)
    assert out.read_bytes()[:8] == PNG


def test_uav_isac_plan_plot_draws_the_grid_for_a_scenario_with_an_origin(tmp_path, monkeypatch):
    drawn = []
    real = plotting.draw_geo_grid

    def spy(ax, origin, *args, **kwargs):
        lines = real(ax, origin, *args, **kwargs)
        drawn.append((origin, lines))
        return lines

    monkeypatch.setattr(plotting, "draw_geo_grid", spy)
    png = tmp_path / "plan.png"
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        code = plan_cli.main([str(PAPER_GEO), "--plot", str(png), "--quiet"])
    assert code == 0
    assert png.read_bytes()[:8] == PNG
    assert len(drawn) == 1 and drawn[0][0] == Origin(47.3977, 8.5456, 488.0) and len(drawn[0][1]) >= 4
