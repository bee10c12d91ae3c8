"""The trial's straight run through a 1.03 m gap: a 5 cm jog between the exact start (goal) and
the first (last) cell centre was kept as a corner with no room, and the run called undrivable."""

import numpy as np
import pytest
from shapely.geometry import box

from planners.global_planner import plan
from planners.grid import OccupancyGrid
from planners.smoothing import _remove_redundant_turning_points_reference, remove_redundant_turning_points
from planners.types import VehicleGeometry

V = VehicleGeometry()


def _gap(yc: float = 5.037, w: float = 1.03) -> OccupancyGrid:
    wall = [box(10, 0, 10.3, yc - w / 2), box(10, yc + w / 2, 10.3, 10)]
    return OccupancyGrid.from_polygons(wall, (0, 0, 20, 10), 0.1, names=["S", "N"])


@pytest.mark.parametrize("y", [5.0, 5.05, 5.02])
def test_a_straight_run_through_a_gap_is_drivable_from_off_centre_ends(y):
    g = _gap()
    r = plan(g, (2, y), (18, y))
    assert r.problems == (), r.problems
    assert r.smoothing.infeasible_corners == 0
    assert r.smoothed_metrics.peak_curvature_per_m <= V.max_curvature_per_m
    assert np.abs(r.path.y_m - 5.025).max() <= 0.03  # between the exact ends' row and the cells'
    anchors = r.smoothing.anchors_xy
    assert len(anchors) <= 4 and np.hypot(*(anchors[1] - anchors[0])) > 5.0  # no kink a cell from the start


def test_end_jogs_compiled_and_reference_agree():
    g = _gap()
    r = plan(g, (2, 5.0), (18, 5.0))
    got = remove_redundant_turning_points(g, r.raw.xy)
    want = _remove_redundant_turning_points_reference(g, r.raw.xy)
    assert np.array_equal(got, want)
    assert len(got) == 4 and got[1, 0] > 9.0 and got[2, 0] < 11.0  # both jogs slid to the gap
