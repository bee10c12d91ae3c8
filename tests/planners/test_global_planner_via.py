"""plan() with via points: the smoothed path passes them or says why not.

A new user's trial: via points the smoothed path skipped (an out-and-back cut to a straight line,
a via point passed 1.5 m off) while the result said drivable.
"""

import math

import numpy as np
import pytest
from shapely.geometry import box

from planners.global_planner import GlobalPlannerConfig, plan
from planners.grid import OccupancyGrid
from planners.smoothing import SmoothingConfig, _bezier, smooth_corners, spread_within


def _miss(path, v) -> float:
    """Distance (m) from ``v`` to the polyline of ``path``'s samples."""
    a, b = path.xy[:-1], path.xy[1:]
    ab = b - a
    t = np.clip(((v[0] - a[:, 0]) * ab[:, 0] + (v[1] - a[:, 1]) * ab[:, 1]) / np.maximum((ab**2).sum(1), 1e-300), 0, 1)
    return float(np.hypot(a[:, 0] + t * ab[:, 0] - v[0], a[:, 1] + t * ab[:, 1] - v[1]).min())


@pytest.fixture(scope="module")
def hall():
    return OccupancyGrid.from_polygons([], (0, 0, 20, 10), 0.1)


def test_a_reversal_at_a_via_point_is_kept_and_reported(hall):
    """Out and back: the raw path visits 2 -> 12 -> 6 -> 18; the smoother's repair used to replace
    the two cusps by the straight 16 m line, drivable. Now the cusps stay and each is named,
    with or without a via tolerance."""
    via = [(12.0, 5.0), (6.0, 5.0)]
    for cfg in (GlobalPlannerConfig(), GlobalPlannerConfig(via_tolerance_m=None)):
        r = plan(hall, (2, 5), (18, 5), via=via, config=cfg)
        assert not r.drivable
        assert "the path reverses at via point 0 (12.00, 5.00): the cart cannot turn on the spot" in r.problems
        assert "the path reverses at via point 1 (6.00, 5.00): the cart cannot turn on the spot" in r.problems
        assert r.path.length_m > 27.9
        assert max(_miss(r.path, v) for v in via) < 1e-6, [_miss(r.path, v) for v in via]
    # a reversal at the second of two via points (the first a corner)
    r = plan(hall, (2, 5), (18, 5), via=[(18, 2), (18, 8)])
    assert "the path reverses at via point 1 (18.00, 8.00): the cart cannot turn on the spot" in r.problems
    assert not any("via point 0" in m and "reverses" in m for m in r.problems)


@pytest.mark.parametrize("tol", [0.5, 0.25, 0.1])
def test_the_smoothed_path_passes_a_via_point_within_the_tolerance(hall, tol):
    """(10, 8) between (2, 5) and (18, 5): the corner's Bézier used to pass it 1.54 m off."""
    r = plan(hall, (2, 5), (18, 5), via=[(10, 8)], config=GlobalPlannerConfig(via_tolerance_m=tol))
    assert _miss(r.path, (10, 8)) <= tol
    assert r.drivable, r.problems  # a 41 degree corner needs 0.09 m
    assert not any("via point" in m for m in r.problems)
    # None: no bound, the corner as before
    r = plan(hall, (2, 5), (18, 5), via=[(10, 8)], config=GlobalPlannerConfig(via_tolerance_m=None))
    assert _miss(r.path, (10, 8)) > 1.0 and r.drivable


def test_a_capped_corner_too_sharp_for_the_cart_is_reported(hall):
    r = plan(hall, (2, 5), (18, 5), via=[(10, 8)], config=GlobalPlannerConfig(via_tolerance_m=0.03))
    assert _miss(r.path, (10, 8)) <= 0.03
    assert any("above the cart's steering limit" in m for m in r.problems), r.problems
    assert any("the smoother found no room" in m for m in r.problems), r.problems


def test_a_missed_via_point_is_named_with_the_miss_and_the_tolerance(hall):
    """Without keep_via_points turning-point removal drops the via point: the miss is listed."""
    r = plan(hall, (2, 5), (18, 5), via=[(10, 8)], config=GlobalPlannerConfig(keep_via_points=False))
    miss = _miss(r.path, (10, 8))
    assert miss > 0.5
    assert f"the path passes {miss:.2f} m from via point 0 (10.00, 8.00), beyond the via tolerance 0.50 m" \
        in r.problems, r.problems
    assert not r.drivable


def test_no_via_point_is_missed_silently_in_a_chicane():
    """The trial's chicane: traditional raw 37.9 m, smoothed 20.8 m, each via point missed by
    0.9-2.1 m, reported drivable. Each via point is now passed within the tolerance or named."""
    g = OccupancyGrid.from_polygons([box(8, 0, 9, 7), box(14, 3, 15, 10)], (0, 0, 20, 10), 0.1)
    via = [(11.5, 8.0), (4.0, 8.0), (11.5, 2.0)]
    for method in ("traditional", "improved"):
        r = plan(g, (2, 5), (18, 5), method, via=via)
        for k, v in enumerate(via):
            assert _miss(r.path, v) <= 0.5 or any(f"via point {k} " in m for m in r.problems), (method, k)
        assert not r.drivable, method  # it doubles back at (4, 8)
        assert "the path reverses at via point 1 (4.00, 8.00): the cart cannot turn on the spot" in r.problems


def test_a_via_point_on_a_straight_run_is_kept_as_a_vertex():
    """A straight via vertex dropped as collinear let the next corner spread across it."""
    g = OccupancyGrid.from_polygons([], (-5, -5, 15, 15), 0.1)
    pts = np.array([(0.0, 0.0), (4.0, 0.0), (6.0, 0.0), (6.0, 4.0)])
    path, *_ = smooth_corners(g, pts)
    assert _miss(path, (4.0, 0.0)) > 0.05  # the corner at (6, 0) starts before x = 4
    kept = np.array([False, True, False, False])
    path, *_ = smooth_corners(g, pts, keep_vertices=kept)
    assert _miss(path, (4.0, 0.0)) < 1e-9


@pytest.mark.parametrize("deg", [5.0, 30.0, 60.0, 90.0, 135.0, 165.0])
def test_spread_within_bounds_every_candidate_curve(deg):
    """Every handle ratio's curve at the cap passes within the deviation, the least one at it."""
    cfg = SmoothingConfig()
    th = math.radians(deg)
    u1, u2 = np.array([1.0, 0.0]), np.array([math.cos(th), math.sin(th)])
    d = spread_within(th, 0.3, cfg)
    nearest = []
    for lam in cfg.handle_ratios:
        ctrl = np.array([[-d * u1, -(1 - lam) * d * u1, (1 - lam) * d * u2, d * u2]])
        q, _, _ = _bezier(ctrl, np.linspace(0.0, 1.0, 4001))
        nearest.append(np.hypot(q[0, :, 0], q[0, :, 1]).min())
    assert max(nearest) == pytest.approx(0.3, abs=1e-6)
    assert spread_within(0.0, 0.3, cfg) == math.inf


@pytest.mark.parametrize("field,value", [("astar", "improved"), ("smoothing", None), ("metrics", 1),
                                         ("drivability", {}), ("smooth", 1), ("keep_via_points", "yes")])
def test_the_config_refuses_a_wrong_kind_of_part(field, value):
    # (a trial: GlobalPlannerConfig(astar="improved") was accepted and failed deep inside plan())
    with pytest.raises(ValueError, match=f"GlobalPlannerConfig.{field} must be a"):
        GlobalPlannerConfig(**{field: value})
