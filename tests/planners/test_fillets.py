"""Circular fillets through a route's corners, each radius fitted to the room (planners.fillets)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import box

from planners.fillets import BodyClearance, FilletConfig, fillet_path, fit_fillets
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
