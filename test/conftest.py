"""Shared fixtures of the ROS-free core tests (test/test_*.py).

Nothing here imports ROS: test/ros/ has its own conftest, and this file is also
loaded for it (pytest applies a conftest to every directory below it), so it only
defines fixtures and the hypothesis profiles, and changes no other global state (no
environment variables). One fixture is autouse: ``_every_published_plan_is_proven``
wraps the planner's packaging step (``scp._final``, restored after each test) and
fails the test if a plan with a trajectory lacks a proven certificate.

The helpers below are *independent* of the core: the exact FIM and CRB are built
from the measurement model of ``eq:local_d`` with explicit 2 x 2 matrices and
``np.linalg.inv``, and the region sampling for brute-force checks does not use
``Region.dense_samples``.

Property tests are reproducible: the ``ci`` hypothesis profile (``derandomize``: the examples
follow from each test's own code, no example database, no deadline) is loaded when ``CI`` is set
(``.ci/run`` sets it) or ``HYPOTHESIS_PROFILE=ci``; elsewhere ``dev`` (random, with the local
database, and the blob to reproduce a failure printed). Every example that ever failed stays in its
test as an explicit ``@example``, so both profiles run it.
"""
from __future__ import annotations

import copy
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import settings

# both from hypothesis's own "default" (hypothesis loads a CI profile of its own when it sees a CI variable)
settings.register_profile("ci", parent=settings.get_profile("default"), derandomize=True, database=None, deadline=None,
                          print_blob=True)
settings.register_profile("dev", parent=settings.get_profile("default"), derandomize=False, print_blob=True)


def _hypothesis_profile() -> str:
    """``HYPOTHESIS_PROFILE`` if given, else ``ci`` when the ``CI`` variable is set (not empty, 0 or false)."""
    if os.environ.get("HYPOTHESIS_PROFILE"):
        return os.environ["HYPOTHESIS_PROFILE"]
    return "ci" if os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no") else "dev"


settings.load_profile(_hypothesis_profile())


def _small_scenario_dict() -> dict:
    """A small, fast scenario: N = 10, L = 3, three users around a 20 m disc.

    With crb_max_m2 = 0.05 the CRB limit binds (the initial circle meets it,
    the unconstrained optimum does not), so every method must respect it.
    """
    return {
        "altitude_m": 20.0,
        "period_s": 40.0,
        "num_slots": 10,
        "max_speed_mps": 10.0,
        "localization_slots": 3,
        "transmit_power_dbm": 20.0,
        "channel_gain_db": -60.0,
        "comm_noise_dbm": -100.0,
        "sensing_noise_dbm": -100.0,
        "rcs_gain_db": 53.0,
        "range_noise_scale": 100.0,
        "crb_max_m2": 0.05,
        "detection_radius_m": 120.0,
        "frame_id": "map",
        "random_seed": 0,
        "users": [[-100.0, 60.0], [90.0, 70.0], [10.0, -110.0]],
        "sensing_regions": [{"circle": {"center": [0.0, 0.0], "radius": 20.0}}],
        "max_iterations": 15,
    }


def _paper_scenario_dict() -> dict:
    """The paper's Section V parameters (users as in config/paper.yaml)."""
    return {
        "altitude_m": 20.0,
        "period_s": 100.0,
        "num_slots": 25,
        "max_speed_mps": 10.0,
        "localization_slots": 5,
        "transmit_power_dbm": 20.0,
        "channel_gain_db": -60.0,
        "comm_noise_dbm": -100.0,
        "sensing_noise_dbm": -100.0,
        "rcs_gain_db": 53.0,
        "range_noise_scale": 100.0,
        "crb_max_m2": 10.0,
        "detection_radius_m": 250.0,
        "frame_id": "map",
        "random_seed": 0,
        "users": [[-150.0, 140.0], [160.0, 150.0], [175.0, -60.0], [60.0, -170.0], [-170.0, -110.0]],
        "sensing_regions": [{"circle": {"center": [0.0, 0.0], "radius": 50.0}}],
    }


@pytest.fixture(autouse=True)
def _every_published_plan_is_proven(monkeypatch):
    """CONTRACT section 4: every plan with a trajectory carries ``certificate.proven`` and every
    per-slot upper bound <= crb_max_m2; checked on every plan a test makes in this process (plans
    made before a test starts, in module-scoped fixtures, are checked by their tests)."""
    import uav_isac_ros.planner.pipeline as scp

    final = scp._final

    def checked(ctx, method, outcome):
        res = final(ctx, method, outcome)
        if res.feasible:
            cert = res.certificate
            assert cert is not None and cert.proven, f"published plan without a proven certificate ({method})"
            assert np.all(cert.per_slot_upper_bound_m2 <= ctx.model.crb_max_m2), cert.per_slot_upper_bound_m2
            assert cert.tolerance == scp.CERTIFICATE_TOLERANCE
            assert res.max_crb_m2 == pytest.approx(cert.max_lower_bound_m2, rel=0, abs=0)
        return res

    monkeypatch.setattr(scp, "_final", checked)


@pytest.fixture
def small_scenario_dict() -> dict:
    """A fresh (mutable) copy of the small scenario mapping."""
    return copy.deepcopy(_small_scenario_dict())


@pytest.fixture
def paper_scenario_dict() -> dict:
    return copy.deepcopy(_paper_scenario_dict())


@pytest.fixture(scope="session")
def small_scenario():
    from uav_isac_ros.scenario import Scenario

    return Scenario.from_dict(_small_scenario_dict())


@pytest.fixture(scope="session")
def paper_model():
    from uav_isac_ros.scenario import Scenario, model_of

    return model_of(Scenario.from_dict(_paper_scenario_dict()))


# ----------------------------------------------------------------------------------------------
# independent exact physics


def exact_fim(positions_m: np.ndarray, target_m: np.ndarray, altitude_m: float, eta_m2: float) -> np.ndarray:
    """J = Q J_d Q^T (``eq:crb_step0``) with J_d = diag(1/var + 1/2 (dvar/dd)^2/var^2), var = d^4/eta."""
    p = np.asarray(positions_m, float)
    diff = p - np.asarray(target_m, float)
    d = np.sqrt((diff**2).sum(1) + altitude_m**2)
    var = d**4 / eta_m2
    dvar = 4.0 * d**3 / eta_m2
    jd = 1.0 / var + 0.5 * dvar**2 / var**2
    q = (diff / d[:, None]).T  # (2, L): d d_n / d s up to the sign, which cancels in Q J_d Q^T
    return q @ np.diag(jd) @ q.T


def exact_crb_grid(xy_m: np.ndarray, points_m: np.ndarray, altitude_m: float, eta_m2: float, window: int) -> np.ndarray:
    """tr(J^-1) for every start slot (rows) and point (columns), by explicit 2 x 2 inverses.

    Vectorized over points; windows are explicit index lists (cyclic), not the core's
    window sums.
    """
    xy = np.asarray(xy_m, float)
    pts = np.atleast_2d(np.asarray(points_m, float))
    n = xy.shape[0]
    out = np.empty((n, pts.shape[0]))
    for m in range(n):
        idx = (m + np.arange(window)) % n
        diff = xy[idx][:, None, :] - pts[None, :, :]  # (L, P, 2)
        d2 = (diff**2).sum(-1) + altitude_m**2
        jd = eta_m2 / d2**2 + 8.0 / d2  # 1/var + 8/d^2
        unit = diff / np.sqrt(d2)[..., None]
        j = np.einsum("lp,lpi,lpj->pij", jd, unit, unit)  # (P, 2, 2)
        det = j[:, 0, 0] * j[:, 1, 1] - j[:, 0, 1] ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            out[m] = np.where(det > 0, (j[:, 0, 0] + j[:, 1, 1]) / np.where(det > 0, det, 1.0), np.inf)
    return out


def circle_points(center, radius: float, spacing: float) -> np.ndarray:
    """The boundary (angles at arc spacing <= spacing) and an interior grid of a disc."""
    c = np.asarray(center, float)
    n = max(64, int(np.ceil(2 * np.pi * radius / spacing)))
    ang = 2 * np.pi * np.arange(n) / n
    ring = c + radius * np.column_stack((np.cos(ang), np.sin(ang)))
    g = np.arange(-radius, radius + spacing, spacing)
    gx, gy = np.meshgrid(g, g)
    grid = np.column_stack((gx.ravel(), gy.ravel()))
    grid = c + grid[(grid**2).sum(1) <= radius**2]
    return np.vstack((ring, grid))


def polygon_points(vertices, spacing: float) -> np.ndarray:
    """Every vertex, the edges at the given spacing and an interior grid (matplotlib.path membership)."""
    from matplotlib.path import Path as MplPath

    v = np.asarray(vertices, float)
    edges = []
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.linspace(0.0, 1.0, k + 1)[:, None]
        edges.append(a + t * (b - a))
    lo, hi = v.min(0), v.max(0)
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + spacing, spacing), np.arange(lo[1], hi[1] + spacing, spacing))
    grid = np.column_stack((gx.ravel(), gy.ravel()))
    grid = grid[MplPath(v).contains_points(grid)]
    return np.vstack([v] + edges + [grid])


def region_points(parts: list[dict], spacing: float) -> np.ndarray:
    """Dense samples of a region given in the scenario's list form (circle / polygon dicts)."""
    out = []
    for p in parts:
        if "circle" in p:
            out.append(circle_points(p["circle"]["center"], p["circle"]["radius"], spacing))
        else:
            out.append(polygon_points(p["polygon"], spacing))
    return np.vstack(out)


# ----------------------------------------------------------------------------------------------
# bad scenario inputs (shared by test_scenario.py and test_cli.py)

# the keys CONTRACT section 1 lists without "optional"
REQUIRED_KEYS = ["altitude_m", "period_s", "num_slots", "max_speed_mps", "localization_slots", "transmit_power_dbm",
                 "channel_gain_db", "comm_noise_dbm", "sensing_noise_dbm", "rcs_gain_db", "range_noise_scale", "crb_max_m2",
                 "frame_id", "random_seed", "users", "sensing_regions"]
NUMBER_KEYS = ["altitude_m", "period_s", "max_speed_mps", "transmit_power_dbm", "channel_gain_db", "comm_noise_dbm",
               "sensing_noise_dbm", "rcs_gain_db", "range_noise_scale", "crb_max_m2", "detection_radius_m"]
INT_KEYS = ["num_slots", "localization_slots", "random_seed", "workers"]


def _set(d, key, value):
    d = copy.deepcopy(d)
    d[key] = value
    return d


def _drop(d, key):
    d = copy.deepcopy(d)
    del d[key]
    return d


def bad_scenario_cases(base=None):
    """(case id, scenario mapping, key the error must name) for every kind of bad input (CONTRACT section 1)."""
    base = _small_scenario_dict() if base is None else base
    out = [("unknown-key", _set(base, "altitude", 20.0), "altitude")]
    out += [(f"missing-{k}", _drop(base, k), k) for k in REQUIRED_KEYS]
    out += [(f"string-{k}", _set(base, k, "ten"), k) for k in NUMBER_KEYS + INT_KEYS]
    out += [(f"bool-{k}", _set(base, k, True), k) for k in NUMBER_KEYS + INT_KEYS]
    out += [(f"nan-{k}", _set(base, k, math.nan), k) for k in NUMBER_KEYS + INT_KEYS]
    out += [(f"inf-{k}", _set(base, k, math.inf), k) for k in NUMBER_KEYS + INT_KEYS]
    out += [
        ("list-for-number", _set(base, "altitude_m", [20.0]), "altitude_m"),
        ("fractional-int", _set(base, "num_slots", 10.5), "num_slots"),
        ("frame-not-string", _set(base, "frame_id", 3), "frame_id"),
        ("frame-empty", _set(base, "frame_id", ""), "frame_id"),
        ("L-below-3", _set(base, "localization_slots", 2), "localization_slots"),
        ("L-above-N", _set(base, "localization_slots", 11), "localization_slots"),
        ("negative-altitude", _set(base, "altitude_m", -20.0), "altitude_m"),
        ("zero-period", _set(base, "period_s", 0.0), "period_s"),
        ("negative-crb", _set(base, "crb_max_m2", -1.0), "crb_max_m2"),
        ("negative-seed", _set(base, "random_seed", -1), "random_seed"),
        ("both-detection", _set(base, "detection_snr_db", 10.0), "detection_radius_m"),  # message names both
        ("neither-detection", _drop(base, "detection_radius_m"), "detection_radius_m"),
        ("no-users", _set(base, "users", []), "users"),
        ("user-not-a-point", _set(base, "users", [[1.0, 2.0, 3.0]]), "users[0]"),
        ("user-nan", _set(base, "users", [[0.0, 0.0], [math.nan, 1.0]]), "users[1]"),
        ("users-not-a-list", _set(base, "users", "0,0"), "users"),
        ("no-region", _set(base, "sensing_regions", []), "sensing_regions"),
        ("region-unknown-kind", _set(base, "sensing_regions", [{"square": [0, 0]}]), "sensing_regions[0]"),
        ("polygon-two-vertices", _set(base, "sensing_regions", [{"polygon": [[0, 0], [1, 0]]}]), "sensing_regions[0].polygon"),
        ("polygon-bowtie", _set(base, "sensing_regions", [{"polygon": [[0, 0], [10, 0], [0, 10], [10, 10]]}]),
         "sensing_regions[0].polygon"),
        ("polygon-inf-vertex", _set(base, "sensing_regions", [{"polygon": [[0, 0], [10, 0], [math.inf, 10]]}]),
         "sensing_regions[0].polygon[2]"),
        ("negative-radius", _set(base, "sensing_regions", [{"circle": {"center": [0, 0], "radius": -5.0}}]),
         "sensing_regions[0].circle.radius"),
        ("zero-radius", _set(base, "sensing_regions", [{"circle": {"center": [0, 0], "radius": 0.0}}]),
         "sensing_regions[0].circle.radius"),
        ("nan-radius", _set(base, "sensing_regions", [{"circle": {"center": [0, 0], "radius": math.nan}}]),
         "sensing_regions[0].circle.radius"),
        ("circle-missing-center", _set(base, "sensing_regions", [{"circle": {"radius": 5.0}}]), "sensing_regions[0].circle"),
        ("second-region-bad", _set(base, "sensing_regions", [{"circle": {"center": [0, 0], "radius": 5.0}},
                                                             {"circle": {"center": [0, 0], "radius": -1.0}}]),
         "sensing_regions[1].circle.radius"),
        ("bad-method", _set(base, "method", "fastest"), "method"),
        ("zero-iterations", _set(base, "max_iterations", 0), "max_iterations"),
        ("negative-time-limit", _set(base, "time_limit_s", -1.0), "time_limit_s"),
        ("zero-workers", _set(base, "workers", 0), "workers"),
        ("fractional-workers", _set(base, "workers", 1.5), "workers"),
        ("too-many-workers", _set(base, "workers", 10**6), "workers"),
    ]
    return out


def pytest_generate_tests(metafunc):
    """Parametrize any test that takes ``bad_scenario_case`` over every bad input (ids name the case)."""
    if "bad_scenario_case" in metafunc.fixturenames:
        cases = bad_scenario_cases()
        metafunc.parametrize("bad_scenario_case", cases, ids=[c[0] for c in cases])


@pytest.fixture(scope="session")
def scenario_dict_factory():
    """A function returning a fresh copy of the small scenario mapping (for module-scoped fixtures)."""
    return _small_scenario_dict


@pytest.fixture(scope="session")
def physics() -> SimpleNamespace:
    """The independent helpers above, as a fixture (test modules do not import conftest)."""
    return SimpleNamespace(exact_fim=exact_fim, exact_crb_grid=exact_crb_grid, circle_points=circle_points,
                           polygon_points=polygon_points, region_points=region_points,
                           bad_scenario_cases=bad_scenario_cases, required_keys=REQUIRED_KEYS)
