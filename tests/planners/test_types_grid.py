import math

import numpy as np
import pytest
from shapely.geometry import box

from planners.grid import OccupancyGrid
from planners.types import Path, VehicleGeometry


def test_vehicle_defaults_match_table5():
    v = VehicleGeometry()
    assert v.min_turn_radius_m == pytest.approx(1.128, abs=1e-3)
    assert v.front_from_rear_axle_m == pytest.approx(0.995)
    offsets, r = v.footprint_circles(3)
    # the circles cover the rectangle's corners
    corners = [(-v.rear_overhang_m, v.half_width_m), (v.front_from_rear_axle_m, -v.half_width_m)]
    for cx, cy in corners:
        assert min(math.hypot(cx - o, cy) for o in offsets) <= r + 1e-12


def test_vehicle_rejects_impossible_geometry():
    with pytest.raises(ValueError, match="rear_overhang_m"):
        VehicleGeometry(length_m=0.5)


def test_path_from_xy_arc_has_constant_curvature():
    t = np.linspace(0, np.pi / 2, 200)
    p = Path.from_xy(np.column_stack([5 * np.cos(t), 5 * np.sin(t)]))
    assert p.length_m == pytest.approx(5 * np.pi / 2, rel=1e-3)
    assert np.allclose(p.curvature_per_m[1:-1], 0.2, rtol=1e-3)
    assert p.total_turning_deg() == pytest.approx(90.0, rel=1e-2)


def test_grid_clearance_in_an_aisle():
    beds = [box(4, 1.6 + i * 2.6, 28, 2.6 + i * 2.6) for i in range(5)]
    g = OccupancyGrid.from_polygons(beds, (0, 0, 32, 14.6), 0.1)
    assert g.shape == (146, 320)
    c = g.clearance_at(np.array([[10.0, 0.8], [10.0, 2.0], [-1.0, 5.0]]))
    # aisle centre: 0.8 m to wall and bed, conservative by at most half a cell
    assert 0.75 - 1e-9 <= c[0] <= 0.8
    assert c[1] == 0.0  # inside a bed
    assert c[2] == 0.0  # off the map
    assert g.occupied[20, 100] and not g.occupied[8, 100]


def _random_house_params(rng):
    """House sizes on a 0.1 m raster, as real houses are given: every edge falls on a cell boundary,
    where rounding decides occupancy unless the grid has a tolerance."""
    hw = float(rng.choice(np.arange(3.0, 5.05, 0.1)))
    return dict(n_beds=int(rng.integers(1, 9)), bed_length_m=float(rng.choice([8.0, 12.0, 18.3, 24.0, 30.5])),
                bed_width_m=float(rng.choice(np.arange(0.6, 1.75, 0.1))),
                aisle_width_m=float(rng.choice(np.arange(1.2, 3.25, 0.1))), headland=hw)


def test_from_layout_and_from_polygons_give_the_same_grid_over_random_houses():
    """Issue 14: the same geometry, once as the env's Layout (Box centres +- half sizes) and once as
    shapely boxes from corner coordinates, differed by up to 1,920 cells (whole 0.1 m rows flipped on
    1e-16 m of rounding)."""
    from greenspray_env.layout import Box, build_layout
    from tests.planners.house_layouts import house

    rng = np.random.default_rng(14)
    for _ in range(40):
        p = _random_house_params(rng)
        hw = p.pop("headland")
        # a box in the east headland beside aisle 0, clear of the depot and the pillars
        clutter = [(hw + p["bed_length_m"] + 0.5 * hw, round(0.5 * p["aisle_width_m"], 1), 0.4, 0.6)]
        lay = build_layout(headland_width_m=hw, pillar_offset_m=hw - 0.5,
                           clutter=[Box(x, y, lx, wy, name="c0") for x, y, lx, wy in clutter], **p)
        h = house(headland_m=hw, pillar_offset_m=hw - 0.5,
                  clutter=[(x - lx / 2, y - wy / 2, x + lx / 2, y + wy / 2) for x, y, lx, wy in clutter],
                  **p)
        a = OccupancyGrid.from_layout(lay, 0.1)
        b = OccupancyGrid.from_polygons(h.polygons, h.bounds_m, 0.1)
        assert a.shape == b.shape, p
        assert np.array_equal(a.occupied, b.occupied), (p, int((a.occupied != b.occupied).sum()))


def test_occupancy_does_not_flip_on_rounding_at_a_cell_boundary():
    for eps in (-1e-15, 0.0, 1e-15, 1e-12):
        g = OccupancyGrid.from_polygons([box(1.0, 2.1 + eps, 3.0, 3.0)], (0, 0, 4, 4), 0.1)
        rows = np.flatnonzero(g.occupied[:, 15])
        assert rows.min() == 21, eps  # the cell [2.1, 2.2) is the first occupied, [2.0, 2.1) stays free
    # an obstacle that really comes into a cell (by far more than the tolerance) occupies it
    g = OccupancyGrid.from_polygons([box(1.0, 2.09, 3.0, 3.0)], (0, 0, 4, 4), 0.1)
    assert g.occupied[20, 15]


def test_grid_names_obstacles_from_a_layout_and_describes_points_in_metres():
    from greenspray_env.layout import default_house

    g = OccupancyGrid.from_layout(default_house(), 0.1)
    assert "bed 'bed0'" in [n for n, _ in g.named_obstacles]
    assert g.describe((10.0, 2.1)) == "(10.00, 2.10) is inside bed 'bed0'"
    assert g.describe((10.0, 1.4), 0.425) == "(10.00, 1.40) is 0.20 m from bed 'bed0', closer than the 0.42 m it needs"
    assert "south wall" in g.describe((20.0, 0.2))
    unnamed = OccupancyGrid.from_polygons([box(1, 1, 2, 2)], (0, 0, 4, 4), 0.1)
    assert unnamed.describe((1.5, 1.5)) == "(1.50, 1.50) is inside obstacle 0"


def _from_xy_numpy(xy):
    """Path.from_xy's arrays as numpy computed them before the kernel (the reference)."""
    def wrap(a):
        return (a + np.pi) % (2.0 * np.pi) - np.pi

    xy = xy[np.r_[True, np.hypot(*np.diff(xy, axis=0).T) > 1e-9]]
    d = np.diff(xy, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    s = np.r_[0.0, np.cumsum(seg)]
    seg_heading = np.arctan2(d[:, 1], d[:, 0])
    heading = np.r_[seg_heading, seg_heading[-1]]
    if len(seg_heading) > 1:
        turn = wrap(np.diff(seg_heading))
        heading[1:-1] = seg_heading[:-1] + 0.5 * turn
        curv_inner = turn / (0.5 * (seg[:-1] + seg[1:]))
        curvature = np.r_[curv_inner[0], curv_inner, curv_inner[-1]]
    else:
        curvature = np.zeros(len(xy))
    return xy[:, 0], xy[:, 1], wrap(heading), curvature, s


def test_compiled_from_xy_equals_numpy():
    """Path.from_xy (compiled) gives the numpy formulation's arrays bit for bit: grid paths with
    repeated points, reversals (turns of pi), random polylines; two points; errors."""
    rng = np.random.default_rng(4)
    for trial in range(200):
        n = int(rng.integers(2, 60))
        if trial % 2:
            xy = 1.05 + np.cumsum(rng.integers(-1, 2, size=(n, 2)) * 0.1, axis=0)  # repeats, reversals
        else:
            xy = np.cumsum(rng.normal(size=(n, 2)) * rng.choice([1e-3, 0.3, 5.0]), axis=0)
        if np.sum(np.hypot(*np.diff(xy, axis=0).T) > 1e-9) < 1:
            with pytest.raises(ValueError):
                Path.from_xy(xy)
            continue
        p = Path.from_xy(xy)
        for got, want in zip((p.x_m, p.y_m, p.heading_rad, p.curvature_per_m, p.s_m), _from_xy_numpy(xy),
                             strict=True):
            assert np.array_equal(got, want)
    with pytest.raises(ValueError):
        Path.from_xy(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        Path.from_xy(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        Path.from_xy(np.zeros((0, 2)))
