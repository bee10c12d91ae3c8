"""Circular fillets through a route's corners, each radius fitted to the room (planners.fillets)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon, box

from planners.fillets import BodyClearance, FilletConfig, _flat_rings, fillet_path, fit_fillets
from planners.grid import OccupancyGrid
from planners.types import PlanningError, VehicleGeometry

VEH = VehicleGeometry()


def test_a_fillet_path_is_the_polyline_with_exact_arcs():
    pts = np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 5.0], [0.0, 5.0]])
    p = fillet_path(pts, np.array([1.3, 2.0]), 0.05)
    expected = (5 - 1.3) + math.pi / 2 * 1.3 + (5 - 3.3) + math.pi / 2 * 2.0 + (5 - 2.0)
    assert p.length_m == pytest.approx(expected, abs=2e-3)
    assert np.allclose(p.xy[0], pts[0]) and np.allclose(p.xy[-1], pts[-1])
    assert set(np.round(np.unique(p.curvature_per_m), 6)) == {0.0, round(1 / 1.3, 6), 0.5}
    ds = np.diff(p.s_m)
    assert ds.max() <= 0.05 + 1e-9
    # heading continuous and consistent with the samples
    dh = np.abs((np.diff(p.heading_rad) + math.pi) % (2 * math.pi) - math.pi)
    assert dh.max() < 0.05 / 1.3 + 1e-6
    chord = np.arctan2(np.diff(p.y_m), np.diff(p.x_m))
    mid = p.heading_rad[:-1] + 0.5 * ((np.diff(p.heading_rad) + math.pi) % (2 * math.pi) - math.pi)
    assert np.abs((chord - mid + math.pi) % (2 * math.pi) - math.pi).max() < 1e-3
    # every sample at distance r from its arc's centre: (5 - 1.3, 1.3) for the first corner
    on_first = np.isclose(p.curvature_per_m, 1 / 1.3)
    r = np.hypot(p.x_m[on_first] - 3.7, p.y_m[on_first] - 1.3)
    assert np.allclose(r, 1.3, atol=1e-9)


def test_a_right_turn_bends_the_other_way():
    p = fillet_path(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, -4.0]]), np.array([1.5]), 0.05)
    assert p.curvature_per_m.min() == pytest.approx(-1 / 1.5)
    assert p.y_m.max() <= 1e-9 and p.x_m.max() <= 4.0 + 1e-9


def test_fillets_that_do_not_fit_their_legs_are_refused():
    with pytest.raises(ValueError, match="overlap on leg 1"):
        fillet_path(np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 2.0], [0.0, 2.0]]), np.array([1.3, 1.3]))


def _grid(polys, names, bounds=(0.0, 0.0, 12.0, 10.0)):
    return OccupancyGrid.from_polygons(polys, bounds, 0.1, names)


def test_body_clearance_is_the_rectangle_distance_to_named_geometry_and_walls():
    g = _grid([box(6.0, 0.0, 7.0, 10.0)], ["bed 'b'"])
    bc = BodyClearance(g, VEH)
    front = VEH.front_from_rear_axle_m
    # heading east, rear axle at x = 4: the front bumper is 2 - front from the bed
    assert bc(np.array([4.0]), np.array([5.0]), np.array([0.0]))[0] == pytest.approx(2.0 - front)
    # against the south wall: the body's side
    assert bc(np.array([3.0]), np.array([0.6]), np.array([0.0]))[0] == pytest.approx(0.6 - VEH.half_width_m)
    assert bc(np.array([5.5]), np.array([5.0]), np.array([0.0]))[0] == 0.0  # overlapping the bed
    with pytest.raises(PlanningError, match="named geometry"):
        BodyClearance(OccupancyGrid(np.zeros((10, 10), dtype=bool), 0.1, (0.0, 0.0)), VEH)


def _odd_grid():
    """A triangle, a square with a square hole, a two-part multipolygon and a rotated box."""
    odd = [Polygon([(3, 3), (6, 3.5), (4, 6)]),
           Polygon([(8, 2), (14, 2), (14, 8), (8, 8)], [[(10, 4), (12, 4), (12, 6), (10, 6)]]),
           MultiPolygon([box(16, 1, 17, 2), box(18, 5, 19.5, 9)]), Polygon([(3, 9), (4, 8), (6, 10), (5, 11)])]
    return _grid(odd, [f"odd {i}" for i in range(len(odd))], bounds=(0.0, 0.0, 22.0, 13.0))


@pytest.mark.parametrize("house", ["default", "procedural 3", "procedural 17", "odd shapes"])
def test_the_compiled_body_clearance_gives_shapelys_floats_bit_for_bit(house):
    """The kernel against the STRtree (GEOS) form on poses near every edge and at random, headings
    on the axes (parallel edges: where GEOS's bounding-box skips decide the last bit) and anywhere."""
    from greenspray_env.layout import build_layout
    from greenspray_env.procedural import generate_layout

    if house == "odd shapes":
        g = _odd_grid()
    else:
        g = OccupancyGrid.from_layout(build_layout() if house == "default" else generate_layout(int(house.split()[1])))
    bc = BodyClearance(g, VEH)
    rng = np.random.default_rng(7)
    near = np.array([(p.x, p.y) for _, o in g.named_obstacles
                     for p in (o.boundary.interpolate(t, normalized=True) for t in rng.uniform(0, 1, 60))])
    x0, y0, x1, y1 = g.bounds_m
    n_rand = 3000
    x = np.r_[near[:, 0] + rng.normal(0, 0.9, len(near)), rng.uniform(x0, x1, n_rand)]
    y = np.r_[near[:, 1] + rng.normal(0, 0.9, len(near)), rng.uniform(y0, y1, n_rand)]
    h = np.where(rng.uniform(size=len(x)) < 0.5, rng.choice([0.0, np.pi / 2, np.pi, -np.pi / 2], len(x)),
                 rng.uniform(-np.pi, np.pi, len(x)))
    got, want = bc(x, y, h), bc.reference(x, y, h)
    assert ((want > 0) & (want < 0.5)).sum() > 200  # the near misses that matter are there
    assert (want <= 0).sum() > 100
    np.testing.assert_array_equal(got, want)
    # shapes are kept: (N, P) in, (N, P) out
    assert bc(x[:12].reshape(3, 4), y[:12].reshape(3, 4), h[:12].reshape(3, 4)).shape == (3, 4)


def test_geometry_other_than_polygons_is_measured_by_shapely():
    assert _flat_rings([box(0, 0, 1, 1), LineString([(0, 0), (1, 1)])]) is None
    assert _flat_rings([box(0, 0, 1, 1)]) is not None


def _mouth_house():
    """A 4 m headland (x < 5) and a 1.16 m aisle between two beds (x >= 5), like test layout 29."""
    lower, upper = box(5.0, 3.0, 12.0, 4.42), box(5.0, 5.58, 12.0, 8.0)
    return _grid([lower, upper], ["bed 'lower'", "bed 'upper'"]), 5.0


def test_the_fitted_radius_leaves_the_body_more_room_at_a_narrow_aisle_mouth_than_one_radius():
    """Up the headland at x = 3, then right into the aisle (centre y = 5.0): a 1.3 m fillet ends 0.7 m
    before the mouth, still turning; the fitted corner takes a smaller radius and more room."""
    g, _mouth = _mouth_house()
    pts = np.array([[3.0, 0.5], [3.0, 5.0], [9.0, 5.0]])
    bc = BodyClearance(g, VEH)
    fixed = fillet_path(pts, np.array([1.3]))
    fit = fit_fillets(g, pts, VEH)
    assert fit.radii_m[0] < 1.3
    assert fit.radii_m[0] >= VEH.min_turn_radius_m
    room_fixed = bc(fixed.x_m, fixed.y_m, fixed.heading_rad).min()
    room_fit = bc(fit.path.x_m, fit.path.y_m, fit.path.heading_rad).min()
    assert room_fit > room_fixed + 0.02
    assert fit.clearance_m[0] == pytest.approx(room_fit, abs=1e-9)


def test_an_open_corner_keeps_the_gentlest_radius():
    g = _grid([box(10.0, 8.0, 11.0, 9.0)], ["crate"])
    fit = fit_fillets(g, np.array([[1.0, 1.0], [6.0, 1.0], [6.0, 7.0]]), VEH)
    assert fit.radii_m[0] == pytest.approx(VEH.min_turn_radius_m * max(FilletConfig().radius_factors))


def test_a_corner_with_no_room_for_the_turning_radius_gets_what_fits():
    g = _grid([box(10.0, 8.0, 11.0, 9.0)], ["crate"])
    fit = fit_fillets(g, np.array([[1.0, 1.0], [3.0, 1.0], [3.0, 1.8], [1.0, 1.8]]), VEH)
    assert np.all(fit.radii_m < VEH.min_turn_radius_m)  # 0.4 m each: the drivability check will say so
    assert np.all(np.isfinite(fit.radii_m))


def test_fillet_config_rejects_radii_below_the_turning_radius():
    with pytest.raises(ValueError, match="radius_factors"):
        FilletConfig(radius_factors=(0.9, 1.2))
    assert shapely is not None


def test_a_cap_keeps_every_radius_at_or_below_it():
    g = _grid([box(10.0, 8.0, 11.0, 9.0)], ["crate"])
    pts = np.array([[1.0, 1.0], [6.0, 1.0], [6.0, 7.0]])
    assert fit_fillets(g, pts, VEH, max_radius_m=1.3).radii_m[0] == pytest.approx(1.3)  # open: the cap itself
    g2, _ = _mouth_house()
    tight = fit_fillets(g2, np.array([[3.0, 0.5], [3.0, 5.0], [9.0, 5.0]]), VEH, max_radius_m=1.3)
    assert tight.radii_m[0] < 1.3  # the mouth still asks for less
    assert fit_fillets(g, pts, VEH, max_radius_m=0.5).radii_m[0] == pytest.approx(
        VEH.min_turn_radius_m * min(FilletConfig().radius_factors))  # below every candidate: the smallest
