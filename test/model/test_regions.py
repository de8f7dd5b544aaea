"""Sensing regions (``regions.py``): validation, membership, projection and sampling."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from uav_isac_ros.model.regions import Circle, Polygon, Region, polygon_area, validate_polygon

HSET = settings(max_examples=60, deadline=None, derandomize=True)

L_SHAPE = ((0.0, 0.0), (40.0, 0.0), (40.0, 10.0), (10.0, 10.0), (10.0, 30.0), (0.0, 30.0))


@st.composite
def star_polygons(draw):
    """Simple polygons: one vertex per equal angular sector (jittered) at a random radius; star-shaped,
    so never self-intersecting; convex or not."""
    n = draw(st.integers(3, 9))
    jit = draw(st.lists(st.floats(0.1, 0.9), min_size=n, max_size=n))
    rad = draw(st.lists(st.floats(5.0, 30.0), min_size=n, max_size=n))
    cx, cy = draw(st.floats(-50, 50)), draw(st.floats(-50, 50))
    ang = 2 * np.pi * (np.arange(n) + np.array(jit)) / n
    return tuple((cx + r * np.cos(a), cy + r * np.sin(a)) for r, a in zip(rad, ang))


# -- validation --------------------------------------------------------------------------------


@pytest.mark.parametrize("verts, words", [
    ([(0, 0), (1, 0)], "at least 3"),
    ([], "vertices"),
    ([(0, 0), (1, 0), (np.nan, 1)], "finite"),
    ([(0, 0), (1, 0), (np.inf, 1)], "finite"),
    ([(0, 0), (1, 0), (1, 0), (0, 1)], "repeated"),
    ([(0, 0), (1, 0), (0, 1), (0, 0)], "repeated"),  # closing vertex repeats the first
    ([(0, 0), (1, 1), (2, 2)], "zero area"),
    # symmetric bow-tie: its signed (shoelace) area is 0 but its true area is 2; what is wrong is the crossing
    pytest.param([(0, 0), (2, 0), (0, 2), (2, 2)], "self-intersecting", id="symmetric-bowtie"),
    ([(0, 0), (3, 0), (0, 2), (1, 2)], "self-intersecting"),  # asymmetric bow-tie
    ([(0, 0), (4, 0), (4, 4), (2, -1), (0, 4)], "self-intersecting"),
    ([(0, 0), (2, 0), (1, 1), (2, 2), (0, 2), (1, 1)], ""),  # pinched at a repeated (non-consecutive) vertex
])
def test_polygon_validation_raises_value_error_naming_the_problem(verts, words):
    with pytest.raises(ValueError) as exc:
        Polygon(tuple(verts))
    assert words in str(exc.value)


def test_polygon_accepts_both_orientations_and_non_convex():
    ccw = Polygon(L_SHAPE)
    cw = Polygon(tuple(reversed(L_SHAPE)))
    area = 40 * 10 + 10 * 20
    assert polygon_area(ccw.vertices) == pytest.approx(area)
    assert polygon_area(cw.vertices) == pytest.approx(-area)
    assert validate_polygon(L_SHAPE).shape == (6, 2)


@pytest.mark.parametrize("center, radius", [((0, 0), 0.0), ((0, 0), -1.0), ((0, 0), np.inf), ((np.nan, 0), 1.0)])
def test_circle_validation_raises(center, radius):
    with pytest.raises(ValueError):
        Circle(center, radius)


def test_region_needs_a_part():
    with pytest.raises(ValueError):
        Region([])


# -- membership --------------------------------------------------------------------------------


def _edge_distance(points, verts):
    v = np.asarray(verts, float)
    a, b = v, np.roll(v, -1, axis=0)
    ab = b - a
    t = np.clip(((points[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    foot = a + t[..., None] * ab
    return np.linalg.norm(points[:, None, :] - foot, axis=-1).min(1)


@HSET
@given(verts=star_polygons(), seed=st.integers(0, 2**31 - 1))
def test_polygon_contains_matches_matplotlib_path(verts, seed):
    poly = Polygon(verts)
    rng = np.random.default_rng(seed)
    lo, hi = poly.vertices.min(0) - 5, poly.vertices.max(0) + 5
    pts = rng.uniform(lo, hi, size=(400, 2))
    far = _edge_distance(pts, poly.vertices) > 1e-6  # matplotlib's answer on an edge is unspecified
    ref = MplPath(poly.vertices).contains_points(pts)
    assert np.array_equal(poly.contains(pts)[far], ref[far])
    # points on an edge (midpoints) and the vertices count as inside
    mids = 0.5 * (poly.vertices + np.roll(poly.vertices, -1, axis=0))
    assert np.all(poly.contains(mids)) and np.all(poly.contains(poly.vertices))


def test_l_shape_membership_and_notch():
    poly = Polygon(L_SHAPE)
    assert poly.contains(np.array([[5.0, 25.0], [35.0, 5.0], [5.0, 5.0]])).all()
    assert not poly.contains(np.array([[25.0, 20.0], [-1.0, 5.0], [41.0, 5.0]])).any()  # notch and outside


def test_region_contains_is_the_union_of_its_parts():
    region = Region([Circle((0.0, 0.0), 10.0), Circle((30.0, 0.0), 5.0), Polygon(L_SHAPE)])
    rng = np.random.default_rng(1)
    pts = rng.uniform(-15, 45, size=(3000, 2))
    union = ((np.linalg.norm(pts, axis=1) <= 10) | (np.linalg.norm(pts - [30, 0], axis=1) <= 5)
             | MplPath(np.array(L_SHAPE)).contains_points(pts))
    near = (np.abs(np.linalg.norm(pts, axis=1) - 10) < 1e-6) | (np.abs(np.linalg.norm(pts - [30, 0], axis=1) - 5) < 1e-6) | (
        _edge_distance(pts, L_SHAPE) < 1e-6)
    assert np.array_equal(region.contains(pts)[~near], union[~near])
    assert region.contains(pts).shape == (3000,)
    assert region.contains(np.zeros((4, 5, 2))).shape == (4, 5)


# -- projection --------------------------------------------------------------------------------


@HSET
@given(verts=star_polygons(), seed=st.integers(0, 2**31 - 1))
def test_polygon_projection_is_inside_nearest_and_idempotent(verts, seed):
    poly = Polygon(verts)
    region = Region([poly, Circle((200.0, 0.0), 3.0)])
    rng = np.random.default_rng(seed)
    pts = rng.uniform(poly.vertices.min(0) - 20, poly.vertices.max(0) + 20, size=(200, 2))
    proj = region.project(pts)
    assert np.all(region.contains(proj))
    assert region.project(proj) == pytest.approx(proj, abs=1e-9)
    inside = region.contains(pts)
    assert np.array_equal(proj[inside], pts[inside])
    # nearest: no dense boundary sample is closer (the boundary is where the nearest point of D lies)
    edges = np.vstack([a + np.linspace(0, 1, 200)[:, None] * (b - a) for a, b in zip(poly.vertices, np.roll(poly.vertices, -1, 0))])
    dmin = np.linalg.norm(pts[:, None, :] - edges[None], axis=-1).min(1)
    seg = max(np.linalg.norm(np.roll(poly.vertices, -1, 0) - poly.vertices, axis=1)) / 199
    assert np.all(np.linalg.norm(proj - pts, axis=1)[~inside] <= dmin[~inside] + 1e-9)
    assert np.all(np.linalg.norm(proj - pts, axis=1)[~inside] >= dmin[~inside] - seg)


def test_circle_projection():
    c = Circle((1.0, 2.0), 3.0)
    pts = np.array([[10.0, 2.0], [1.0, 2.5], [1.0, -10.0]])
    proj = c.project(pts)
    assert proj == pytest.approx(np.array([[4.0, 2.0], [1.0, 2.5], [1.0, -1.0]]))
    assert c.project(proj) == pytest.approx(proj)


def test_region_projection_picks_the_nearest_part():
    region = Region([Circle((0.0, 0.0), 1.0), Circle((10.0, 0.0), 1.0)])
    assert region.project(np.array([[6.0, 0.0], [4.0, 0.0]])) == pytest.approx(np.array([[9.0, 0.0], [1.0, 0.0]]))


# -- sampling ----------------------------------------------------------------------------------


@pytest.mark.parametrize("parts", [
    [Circle((0.0, 0.0), 20.0)],
    [Polygon(L_SHAPE)],
    [Circle((0.0, 0.0), 5.0), Circle((30.0, 30.0), 7.0)],
    [Circle((-10.0, 0.0), 8.0), Polygon(((5.0, 0.0), (25.0, 0.0), (15.0, 18.0)))],
])
def test_dense_samples_and_uniform_samples_are_inside(parts):
    region = Region(parts)
    dense = region.dense_samples(1.0)
    assert dense.shape[1] == 2 and dense.shape[0] > 50
    assert np.all(region.contains(dense))
    # the boundary is included: every part's boundary sample is in the set
    b = region.boundary(1.0)
    assert np.all(np.linalg.norm(dense[None, :, :] - b[:, None, :], axis=-1).min(1) == 0.0)
    for p in region.polygons:  # polygon vertices are samples (where Omega's extreme distances are)
        assert np.all(np.linalg.norm(dense[None, :, :] - p.vertices[:, None, :], axis=-1).min(1) == 0.0)
    u1 = region.sample_uniform(500, np.random.default_rng(7))
    u2 = region.sample_uniform(500, np.random.default_rng(7))
    assert u1.shape == (500, 2) and np.array_equal(u1, u2)
    assert np.all(region.contains(u1))


def test_uniform_samples_are_uniform_over_the_union():
    """Two discs of areas 1:4: a share of 1/5 of the samples in the small one (binomial, 5 sigma)."""
    region = Region([Circle((0.0, 0.0), 1.0), Circle((10.0, 0.0), 2.0)])
    s = region.sample_uniform(20000, np.random.default_rng(3))
    share = np.mean(np.linalg.norm(s, axis=1) <= 1.0)
    assert abs(share - 0.2) <= 5 * np.sqrt(0.2 * 0.8 / 20000)


def test_bounding_box_and_diameter():
    region = Region([Circle((0.0, 0.0), 5.0), Polygon(((10.0, 0.0), (20.0, 0.0), (20.0, 8.0)))])
    lo, hi = region.bounding_box()
    assert lo == pytest.approx([-5.0, -5.0]) and hi == pytest.approx([20.0, 8.0])
    assert region.diameter_m() == pytest.approx(np.hypot(25.0, 13.0))


# -- many vertices: the vectorized validation and the indexed geometry -------------------------


def _reference_first_crossing(v):
    """The O(n^2) scalar check the vectorized one replaced: first (i, j) of touching non-adjacent edges."""
    def orient(a, b, c):
        val = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        scale = max(1.0, abs(b[0] - a[0]) + abs(b[1] - a[1])) * max(1.0, abs(c[0] - a[0]) + abs(c[1] - a[1]))
        return 0 if abs(val) <= 1e-12 * scale else (1 if val > 0 else -1)

    def on_seg(a, b, c):
        return (min(a[0], b[0]) - 1e-12 <= c[0] <= max(a[0], b[0]) + 1e-12
                and min(a[1], b[1]) - 1e-12 <= c[1] <= max(a[1], b[1]) + 1e-12)

    n = len(v)
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            p1, p2, q1, q2 = v[i], v[(i + 1) % n], v[j], v[(j + 1) % n]
            o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
            if (o1 != o2 and o3 != o4) or (o1 == 0 and on_seg(p1, p2, q1)) or (o2 == 0 and on_seg(p1, p2, q2)) or (
                    o3 == 0 and on_seg(q1, q2, p1)) or (o4 == 0 and on_seg(q1, q2, p2)):
                return i, j
    return None


def _star(n, seed, r_lo=30.0, r_hi=50.0):
    rng = np.random.default_rng(seed)
    ang = 2 * np.pi * (np.arange(n) + rng.uniform(0.1, 0.9, n)) / n
    r = rng.uniform(r_lo, r_hi, n)
    return np.column_stack((r * np.cos(ang), r * np.sin(ang)))


def _lobes(n):
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    r = 40.0 + 8.0 * np.sin(5 * ang)
    return np.column_stack((r * np.cos(ang), r * np.sin(ang)))


@HSET
@given(n=st.integers(3, 14), seed=st.integers(0, 2**31 - 1), grid=st.booleans())
def test_self_intersection_check_equals_the_pairwise_reference(n, seed, grid):
    """Random vertex lists (most cross; on a coarse grid many touch or overlap collinearly)."""
    rng = np.random.default_rng(seed)
    v = rng.integers(0, 4, size=(n, 2)).astype(float) if grid else rng.uniform(-10, 10, size=(n, 2))
    if np.any(np.all(v == np.roll(v, -1, axis=0), axis=1)):
        return  # repeated consecutive vertex: refused before the crossing test
    ref = _reference_first_crossing(v)
    if ref is None:
        try:
            validate_polygon(v)
        except ValueError as exc:
            assert "self-intersecting" not in str(exc)
    else:
        with pytest.raises(ValueError, match=rf"self-intersecting \(edges {ref[0]} and {ref[1]} cross\)"):
            validate_polygon(v)


def test_a_1000_vertex_polygon_is_accepted_and_a_crossing_in_it_is_named():
    v = _star(1000, 3)
    assert validate_polygon(v).shape == (1000, 2)
    bad = v.copy()
    bad[[400, 401]] = bad[[401, 400]]  # swapping two neighbours makes edges 399 and 401 cross
    assert _reference_first_crossing(bad[395:407]) is not None
    with pytest.raises(ValueError, match=r"self-intersecting \(edges 399 and 401 cross\)"):
        validate_polygon(bad)


@pytest.mark.parametrize("verts", [_star(1000, 3), _lobes(1000), _star(200, 5, 10.0, 60.0)], ids=["star", "lobes", "spiky"])
def test_indexed_geometry_of_large_polygons_equals_testing_every_edge(verts, monkeypatch):
    """contains, project and boundary of a polygon past DIRECT_EDGES give exactly the all-edges results."""
    from uav_isac_ros.model import regions

    fast = Polygon(tuple(map(tuple, verts)))
    rng = np.random.default_rng(11)
    lo, hi = verts.min(0) - 15, verts.max(0) + 15
    b = fast.boundary(0.7)
    near = b[rng.choice(b.shape[0], 500, replace=False)]
    pts = np.vstack((rng.uniform(lo, hi, size=(1500, 2)), near, verts, 1.002 * near, 0.998 * near, near + 1e-10,
                     rng.uniform(lo - 200, hi + 200, size=(200, 2))))
    got_in, got_proj = fast.contains(pts), fast.project(pts)
    monkeypatch.setattr(regions._Edges, "DIRECT_EDGES", 10**9)
    slow = Polygon(fast.vertices_m)
    assert slow._edges.direct and not fast._edges.direct
    np.testing.assert_array_equal(got_in, slow.contains(pts))
    np.testing.assert_array_equal(got_proj, slow.project(pts))
    np.testing.assert_array_equal(b, slow.boundary(0.7))
    assert got_in.any() and (~got_in).any()
