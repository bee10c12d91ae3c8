import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from planners.grid import OccupancyGrid
from planners.smoothing import (
    SmoothingConfig,
    SmoothingError,
    _bezier,
    _curvature,
    end_curvature,
    path_footprint_margin,
    remove_redundant_turning_points,
    smooth,
    smooth_corners,
    turning_point_indices,
)
from planners.types import VehicleGeometry

V = VehicleGeometry()


def _l_path(n1=40, n2=40, res=0.1, x0=1.05, y0=1.05):
    a = [(x0 + i * res, y0) for i in range(n1)]
    b = [(x0 + (n1 - 1) * res, y0 + j * res) for j in range(1, n2)]
    return np.array(a + b)


def test_turning_points_are_where_the_second_difference_is_nonzero():
    xy = _l_path(5, 4)
    assert turning_point_indices(xy).tolist() == [4]
    stair = np.array([[0, 0], [1, 0], [2, 1], [3, 1], [4, 1]], dtype=float)
    assert turning_point_indices(stair).tolist() == [1, 2]


def test_removal_straightens_in_open_space():
    g = OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1)
    stair = np.array([[1.05 + 0.1 * i, 1.05 + 0.1 * (i // 2)] for i in range(60)])
    anchors = remove_redundant_turning_points(g, stair, V)
    assert len(anchors) == 2
    assert np.allclose(anchors[[0, -1]], stair[[0, -1]])


def test_removal_keeps_a_corner_around_an_obstacle():
    g = OccupancyGrid.from_polygons([box(0, 3, 6, 10)], (0, 0, 10, 10), 0.1)
    xy = _l_path(70, 70, x0=1.05, y0=1.25)  # along y=1.25 to x=7.95, then up
    anchors = remove_redundant_turning_points(g, xy, V)
    assert len(anchors) == 3
    c = g.clearance_at(np.linspace(anchors[0], anchors[1], 200))
    assert c.min() >= V.half_width_m


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=8, max_size=8))
def test_end_curvature_formula_matches_eq6(values):
    ctrl = np.array(values).reshape(4, 2)
    if np.hypot(*(ctrl[1] - ctrl[0])) < 0.1:
        return
    _, d1, d2 = _bezier(ctrl[None], np.array([0.0]))
    assert abs(_curvature(d1, d2)[0, 0]) == pytest.approx(end_curvature(ctrl), rel=1e-6, abs=1e-9)


def test_corner_respects_the_curvature_limit_and_clearance():
    g = OccupancyGrid.from_polygons([box(0, 3, 6, 10)], (0, 0, 10, 10), 0.1)
    res = smooth(g, _l_path(70, 70, x0=1.05, y0=1.25), V)
    p = res.path
    assert res.infeasible_corners == 0 and res.n_corners == 1
    assert np.abs(p.curvature_per_m).max() <= V.max_curvature_per_m + 1e-9
    assert path_footprint_margin(g, p, V).min() >= 0.0
    assert np.all(np.diff(p.s_m) > 0)
    # tangent-continuous: no heading jump larger than the sampling allows
    dh = np.abs((np.diff(p.heading_rad) + np.pi) % (2 * np.pi) - np.pi)
    assert dh.max() < 0.1
    assert p.total_turning_deg() == pytest.approx(90.0, abs=1.0)
    # curvature-continuous ends (lam = 1) or G1 with nonzero end curvature, but never above k_max
    assert np.allclose(p.xy[0], res.anchors_xy[0]) and np.allclose(p.xy[-1], res.anchors_xy[-1])


def test_spread_cap_keeps_runs_straight():
    g = OccupancyGrid.from_polygons([], (0, 0, 20, 20), 0.1)
    pts = np.array([[2.0, 2.0], [12.0, 2.0], [12.0, 12.0]])
    path, n, bad, peak = smooth_corners(g, pts, V, max_spread_m=np.array([np.inf, 1.5, np.inf]))
    assert n == 1 and bad == 0 and peak <= V.max_curvature_per_m
    straight = path.x_m <= 12.0 - 1.5 - 1e-9
    assert np.allclose(path.y_m[straight], 2.0)


def test_unsmoothable_corner_is_reported():
    g = OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1)
    pts = np.array([[2.0, 2.0], [2.4, 2.0], [2.4, 2.4]])  # 0.4 m legs cannot hold a 1.13 m radius
    _, _, bad, peak = smooth_corners(g, pts, V)
    assert bad == 1 and peak > V.max_curvature_per_m


def test_bad_inputs():
    g = OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1)
    with pytest.raises(SmoothingError):
        smooth(g, np.zeros((1, 2)), V)
    with pytest.raises(SmoothingError):
        smooth_corners(g, np.array([[1.0, 1.0], [1.0, 1.0]]), V)
    with pytest.raises(ValueError):
        SmoothingConfig(spread_ratio=1.5)
    assert math.isfinite(SmoothingConfig().safety_margin_m)
