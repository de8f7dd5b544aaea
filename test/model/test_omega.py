"""Omega (Lemma 1, ERRATA 6) against brute force, and the detection constraint (Section III-A).

Brute force: q is in Omega iff every point of D is within the horizontal detection
radius d0_bar of q, i.e. iff max_{s in D} |q - s| <= d0_bar, with the maximum taken
over a dense sampling of D (vertices, boundary and interior). The sampled maximum is
below the true one by at most ``EPS`` (polygon vertices are sampled exactly; a
circle of radius r sampled at angle step a misses at most r*(1 - cos(a/2))), so
points with |max - d0_bar| < ``BAND`` are not classified.
"""
from __future__ import annotations

import zlib

import numpy as np
import pytest

from uav_isac_ros.model.omega import Omega, essential_discs
from uav_isac_ros.scenario import Scenario, parse_regions, model_of
from uav_isac_ros.check.exact import farthest_distance_m, min_echo_snr

SPACING = 0.5  # m; circle boundary error <= 20 m * (2*pi/252)^2/8 = 1.6 mm for the largest circle here
BAND = 0.01  # m

REGIONS = {
    "disc": ([{"circle": {"center": [0.0, 0.0], "radius": 20.0}}], 120.0),
    "triangle": ([{"polygon": [[0.0, 0.0], [40.0, 0.0], [10.0, 30.0]]}], 100.0),
    "l_shape": ([{"polygon": [[0.0, 0.0], [40.0, 0.0], [40.0, 10.0], [10.0, 10.0], [10.0, 30.0], [0.0, 30.0]]}], 80.0),
    "two_discs": ([{"circle": {"center": [-30.0, 0.0], "radius": 10.0}}, {"circle": {"center": [40.0, 20.0], "radius": 5.0}}], 90.0),
    "disc_and_polygon": ([{"circle": {"center": [0.0, 0.0], "radius": 15.0}},
                          {"polygon": [[30.0, -10.0], [50.0, -10.0], [50.0, 5.0], [40.0, -2.0], [30.0, 5.0]]}], 100.0),
}


def _farthest(samples, q):
    """max over samples of |q - s|, for many q (chunked)."""
    out = np.empty(q.shape[0])
    for i in range(0, q.shape[0], 500):
        out[i:i + 500] = np.linalg.norm(q[i:i + 500, None, :] - samples[None, :, :], axis=-1).max(1)
    return out


@pytest.mark.parametrize("name", sorted(REGIONS))
def test_omega_membership_matches_brute_force(name, physics):
    parts, d0 = REGIONS[name]
    region = parse_regions(parts)
    omega = Omega.of(region, d0)
    samples = physics.region_points(parts, SPACING)
    assert np.all(region.contains(samples))
    rng = np.random.default_rng(zlib.crc32(name.encode()))  # stable seed per case
    c0, r0 = omega.chebyshev()
    assert r0 > 0
    box = rng.uniform(c0 - 1.5 * d0, c0 + 1.5 * d0, size=(2000, 2))
    b = omega.boundary_polygon(90)
    shell = np.vstack([c0 + (b - c0) * f for f in (0.999, 0.9999, 1.0001, 1.001)])  # just inside / outside
    q = np.vstack((box, shell))
    far = _farthest(samples, q)
    clear = np.abs(far - d0) > BAND
    inside = far <= d0
    assert np.array_equal(omega.contains(q)[clear], inside[clear])
    assert np.count_nonzero(inside & clear) > 100 and np.count_nonzero(~inside & clear) > 100
    # stronger: the violation is exactly max_{s in D} |q - s| - d0_bar
    assert np.all(np.abs(omega.max_violation_m(q) - (far - d0)) <= BAND)
    # and verify.farthest_distance_m is the same maximum
    assert np.all(np.abs(farthest_distance_m(region, q) - far) <= BAND)


@pytest.mark.parametrize("name", sorted(REGIONS))
def test_boundary_polygon_points_lie_on_the_boundary(name):
    parts, d0 = REGIONS[name]
    omega = Omega.of(parse_regions(parts), d0)
    b = omega.boundary_polygon(120)
    assert b.shape == (120, 2)
    assert np.all(np.abs(omega.max_violation_m(b)) <= 1e-6 * d0)
    c0, _ = omega.chebyshev()
    assert np.all(omega.contains(c0 + (b - c0) * (1 - 1e-4)))
    assert not np.any(omega.contains(c0 + (b - c0) * (1 + 1e-4)))


def test_omega_of_disc_is_the_disc_of_radius_d0_minus_rho():
    omega = Omega.of(parse_regions([{"circle": {"center": [3.0, -4.0], "radius": 20.0}}]), 120.0)
    c, r = omega.chebyshev()
    assert c == pytest.approx([3.0, -4.0]) and r == pytest.approx(100.0)
    b = omega.boundary_polygon(36)
    assert np.linalg.norm(b - [3.0, -4.0], axis=1) == pytest.approx(np.full(36, 100.0), rel=1e-9)


def test_omega_uses_only_convex_hull_vertices_of_polygons():
    """The L shape's reflex vertex (10, 10) is not a hull vertex: Omega is the same without it."""
    l_shape = [[0.0, 0.0], [40.0, 0.0], [40.0, 10.0], [10.0, 10.0], [10.0, 30.0], [0.0, 30.0]]
    hull = [[0.0, 0.0], [40.0, 0.0], [40.0, 10.0], [10.0, 30.0], [0.0, 30.0]]
    o1 = Omega.of(parse_regions([{"polygon": l_shape}]), 80.0)
    o2 = Omega.of(parse_regions([{"polygon": hull}]), 80.0)
    q = np.random.default_rng(0).uniform(-80, 120, size=(3000, 2))
    assert o1.max_violation_m(q) == pytest.approx(o2.max_violation_m(q), abs=1e-9)


# -- emptiness: chebyshev radius < 0 exactly when Omega is empty ---------------------------------


def _square(a):
    return [{"polygon": [[-a, -a], [a, -a], [a, a], [-a, a]]}]


@pytest.mark.parametrize("parts, threshold, radius_at", [
    # square of half side 10: non-empty iff d0 >= 10*sqrt(2); Chebyshev radius d0 - 10*sqrt(2)
    (_square(10.0), 10.0 * np.sqrt(2), lambda d0: d0 - 10.0 * np.sqrt(2)),
    # two discs (c1, r1), (c2, r2) at distance D: non-empty iff (d0 - r1) + (d0 - r2) >= D
    ([{"circle": {"center": [0.0, 0.0], "radius": 10.0}}, {"circle": {"center": [50.0, 0.0], "radius": 4.0}}],
     (50.0 + 10.0 + 4.0) / 2, lambda d0: ((d0 - 10.0) + (d0 - 4.0) - 50.0) / 2),
    # one disc: non-empty iff d0 >= rho
    ([{"circle": {"center": [5.0, 5.0], "radius": 20.0}}], 20.0, lambda d0: d0 - 20.0),
])
@pytest.mark.parametrize("factor", [0.9, 0.99, 1.01, 1.5])
def test_chebyshev_radius_negative_exactly_when_omega_is_empty(parts, threshold, radius_at, factor):
    d0 = threshold * factor
    omega = Omega.of(parse_regions(parts), d0)
    c, r = omega.chebyshev()
    if factor > 1:
        assert r == pytest.approx(radius_at(d0), rel=1e-5, abs=1e-6 * d0)
        assert omega.max_violation_m(c)[0] == pytest.approx(-r, rel=1e-5, abs=1e-6 * d0)
        assert omega.contains(c)[0]
    else:
        assert r < 0
        assert omega.boundary_polygon().shape == (0, 2)


def test_chebyshev_sign_matches_brute_force_minimum_enclosing_radius(physics):
    """Omega is non-empty iff d0 >= min_q max_{s in D} |q - s| (the minimum enclosing circle of D)."""
    from scipy.optimize import minimize

    parts = REGIONS["disc_and_polygon"][0]
    samples = physics.region_points(parts, SPACING)
    res = minimize(lambda q: _farthest(samples, q[None, :])[0], x0=samples.mean(0), method="Nelder-Mead",
                   options={"xatol": 1e-6, "fatol": 1e-8, "maxiter": 4000})
    r_mec = res.fun  # convex function: Nelder-Mead from the centroid finds the minimum
    for d0, empty in ((r_mec - 0.05, True), (r_mec + 0.05, False)):
        _, r = Omega.of(parse_regions(parts), d0).chebyshev()
        assert (r < 0) == empty


# -- detection SNR ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["disc", "l_shape", "disc_and_polygon"])
def test_min_echo_snr_is_the_minimum_over_dense_samples(name, small_scenario_dict, physics):
    parts, d0 = REGIONS[name]
    small_scenario_dict.update(sensing_regions=parts, detection_radius_m=d0)
    sc = Scenario.from_dict(small_scenario_dict)
    model = model_of(sc)
    rng = np.random.default_rng(5)
    xy = rng.uniform(-60, 60, size=(12, 2))
    samples = physics.region_points(parts, SPACING)
    dense = model.echo_snr(xy, samples).min(axis=1)
    got = min_echo_snr(model, sc.region, xy)
    # the sampled minimum is >= the true one; the gap is the sampling error of the farthest distance
    assert np.all(got <= dense * (1 + 1e-12))
    assert got == pytest.approx(dense, rel=1e-4)
    # and Omega is exactly where this minimum meets the threshold
    omega = Omega.of(sc.region, model.detection_radius_m)
    ok = got >= model.detection_snr_threshold
    clear = np.abs(omega.max_violation_m(xy)) > 1e-6
    assert np.array_equal(ok[clear], omega.contains(xy)[clear])


def test_echo_snr_formula(small_scenario):
    model = model_of(small_scenario)
    xy = np.array([[30.0, 40.0]])
    s = np.array([[0.0, 0.0]])
    d2 = 50.0**2 + model.altitude_m**2
    assert model.echo_snr(xy, s)[0, 0] == pytest.approx(model.radar_m4 / d2**2, rel=1e-14)
    # sigma_r*G_r*beta*P/sigma_0^2: 53 dB - 60 dB + (20 dBm - (-100 dBm)) = 113 dB
    assert model.radar_m4 == pytest.approx(10 ** 11.3, rel=1e-12)


@pytest.mark.parametrize("snr_db", [0.0, 10.0, 17.0, 30.0])
def test_detection_snr_threshold_converts_to_a_consistent_radius(small_scenario_dict, snr_db):
    """Section III-A: d0_bar = sqrt(sqrt(radar/xi_d) - H^2); at that horizontal distance the echo SNR is xi_d."""
    d = dict(small_scenario_dict)
    d.pop("detection_radius_m")
    d["detection_snr_db"] = snr_db
    model = model_of(Scenario.from_dict(d))
    xi_d = 10 ** (snr_db / 10)
    assert model.detection_snr_threshold == pytest.approx(xi_d, rel=1e-12)
    expect = np.sqrt(np.sqrt(model.radar_m4 / xi_d) - model.altitude_m**2)
    assert model.detection_radius_m == pytest.approx(expect, rel=1e-12)
    at = model.echo_snr(np.array([[model.detection_radius_m, 0.0]]), np.zeros((1, 2)))[0, 0]
    assert at == pytest.approx(xi_d, rel=1e-9)
    # the reverse: giving that radius gives back the threshold
    d2 = dict(small_scenario_dict)
    d2["detection_radius_m"] = model.detection_radius_m
    m2 = model_of(Scenario.from_dict(d2))
    assert 10 * np.log10(m2.detection_snr_threshold) == pytest.approx(snr_db, abs=1e-9)


def test_unreachable_detection_threshold_is_refused(small_scenario_dict):
    """An SNR threshold not reached even straight below the UAV (d_max <= H) is bad input."""
    from uav_isac_ros.scenario import ScenarioError

    d = dict(small_scenario_dict)
    d.pop("detection_radius_m")
    d["detection_snr_db"] = 113.0 - 10 * np.log10(20.0**4) + 0.5  # d_max slightly below H = 20 m
    with pytest.raises(ScenarioError) as exc:
        Scenario.from_dict(d)
    assert exc.value.key == "detection_snr_db"


# -- pruning: Omega keeps only the discs that shape it ------------------------------------------


def _near_boundary_points(omega, rng, count=720):
    """Points on rays from the Chebyshev centre just inside and just outside the boundary."""
    c0, _ = omega.chebyshev()
    b = omega.boundary_polygon(count)
    pts = [c0 + (b - c0) * (1.0 + s) for s in (-1e-4, -1e-7, -1e-10, 1e-10, 1e-7, 1e-4)]
    return np.vstack(pts + [b])


def _random_parts(rng):
    parts = []
    for _ in range(rng.integers(1, 4)):
        c = rng.uniform(-40, 40, 2)
        if rng.random() < 0.4:
            parts.append({"circle": {"center": c.tolist(), "radius": float(rng.uniform(2, 20))}})
        else:
            n = int(rng.integers(3, 40))
            ang = 2 * np.pi * (np.arange(n) + rng.uniform(0.1, 0.9, n)) / n
            r = rng.uniform(5, 25, n)
            parts.append({"polygon": np.column_stack((c[0] + r * np.cos(ang), c[1] + r * np.sin(ang))).tolist()})
    return parts


@pytest.mark.parametrize("seed", range(12))
def test_pruned_omega_equals_the_full_one_on_random_and_near_boundary_points(seed):
    rng = np.random.default_rng(seed)
    region = parse_regions(_random_parts(rng))
    d0 = float(rng.uniform(60, 140))
    full, pruned = Omega.of(region, d0, prune=False), Omega.of(region, d0)
    assert pruned.radii_m.size <= full.radii_m.size
    if full.chebyshev()[1] <= 0:
        assert pruned.radii_m.size == full.radii_m.size  # empty or a point: nothing pruned
        return
    lo, hi = region.bounding_box()
    q = np.vstack((rng.uniform(lo - d0, hi + d0, size=(20000, 2)), _near_boundary_points(full, rng)))
    np.testing.assert_array_equal(pruned.contains(q), full.contains(q))
    # the kept discs are the ones that shape the boundary: on it, the full violation is zero
    assert np.abs(full.max_violation_m(pruned.boundary_polygon(360))).max() <= 1e-6 * d0


def test_pruning_drops_the_discs_that_contain_the_others_intersection():
    """Two discs of radius 10 at distance 12, and a third of radius 10 centred between them: the
    lens of the first two lies inside the third (its points are within 8 of the midpoint)."""
    centers = np.array([[-6.0, 0.0], [6.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
    radii = np.array([10.0, 10.0, 10.0, 30.0])
    assert essential_discs(centers, radii).tolist() == [0, 1]
    # the lens has corners (0, +-8): a disc of radius 10 centred at (0, -2.01) cuts a sliver off it
    # (kept), one centred at (0, -1.99) contains it (dropped)
    assert essential_discs(np.array([[-6.0, 0.0], [6.0, 0.0], [0.0, -2.01]]), np.full(3, 10.0)).tolist() == [0, 1, 2]
    assert essential_discs(np.array([[-6.0, 0.0], [6.0, 0.0], [0.0, -1.99]]), np.full(3, 10.0)).tolist() == [0, 1]


@pytest.mark.parametrize("centers, radii", [
    ([[0.0, 0.0], [30.0, 0.0], [15.0, 40.0]], [10.0, 10.0, 10.0]),  # pairwise disjoint: empty
    ([[0.0, 0.0], [20.0, 0.0], [10.0, 50.0]], [10.0, 10.0, 60.0]),  # two touch at one point
    ([[0.0, 0.0], [5.0, 0.0], [9.0, 0.0]], [4.0, 4.0, -1.0]),  # a negative radius (circle larger than d0)
])
def test_nothing_is_pruned_from_an_empty_or_degenerate_omega(centers, radii):
    assert essential_discs(np.array(centers), np.array(radii)).tolist() == [0, 1, 2]


def test_a_1000_vertex_polygon_keeps_few_discs_and_the_same_omega():
    rng = np.random.default_rng(3)
    n = 1000
    ang = 2 * np.pi * (np.arange(n) + rng.uniform(0.1, 0.9, n)) / n
    r = rng.uniform(30, 50, n)
    region = parse_regions([{"polygon": np.column_stack((r * np.cos(ang), r * np.sin(ang))).tolist()}])
    full, pruned = Omega.of(region, 250.0, prune=False), Omega.of(region, 250.0)
    assert pruned.radii_m.size < full.radii_m.size <= 60  # the hull already drops most vertices
    q = np.vstack((rng.uniform(-300, 300, size=(20000, 2)), _near_boundary_points(full, rng)))
    np.testing.assert_array_equal(pruned.contains(q), full.contains(q))


def test_the_chebyshev_centre_without_a_conic_solver_is_at_least_as_good_as_the_conic_one():
    """SLSQP (no CVXPY) against Clarabel on random disc intersections: the same emptiness verdict, a radius as
    large up to 1e-7 of the radii (both solvers stop at about 1e-8 relative), the centre where Omega's slack is that radius."""
    rng = np.random.default_rng(7)
    for _ in range(60):
        k = int(rng.integers(2, 30))
        centers, radii = rng.uniform(-100, 100, (k, 2)), rng.uniform(80, 400, k)
        om = Omega(centers, radii)
        fast = om._chebyshev_slsqp()
        conic = om._chebyshev_conic()
        assert fast is not None
        assert (fast[1] < 0) == (conic[1] < 0)
        true_r = np.min(radii - np.linalg.norm(centers - fast[0], axis=1))
        assert true_r == pytest.approx(fast[1], abs=1e-9)
        assert fast[1] >= conic[1] - 1e-7 * radii.max()
