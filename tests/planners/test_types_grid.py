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
