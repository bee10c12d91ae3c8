"""plan() far from the world origin (UTM-like coordinates) as at it.

A new user's trial: "start and goal coincide" for points metres apart at a northing of 5.3e6 m,
and another path there than at the origin for the same layout.
"""

import numpy as np
import pytest
from shapely import affinity
from shapely.geometry import box

from planners.global_planner import plan
from planners.grid import OccupancyGrid
from planners.smoothing import turning_point_indices
from planners.types import PlanningError

ORIGIN = np.array([500000.0, 5300000.0])  # a UTM-like origin


def test_start_and_goal_metres_apart_far_from_the_origin_do_not_coincide():
    g = OccupancyGrid.from_polygons([], (500000, 5300000, 500040, 5300020), 0.1)
    r = plan(g, (500005, 5300010), (500008, 5300010))
    assert r.drivable and r.path.length_m == pytest.approx(3.0, abs=1e-6)
    with pytest.raises(PlanningError, match="coincide"):
        plan(g, (500005, 5300010), (500005 + 1e-6, 5300010))


def test_the_same_layout_gives_the_same_path_far_from_the_origin():
    """The trial: the chicane's improved path was 21.96 m at the origin and 21.07 m at a UTM
    origin: a straight grid run's cell centres there differ by float rounding (1e-9 m), and every
    cell of it came out a turning point."""
    walls = [box(8, 0, 9, 7), box(14, 3, 15, 10)]
    out = []
    for o in (np.zeros(2), ORIGIN):
        g = OccupancyGrid.from_polygons([affinity.translate(w, *o) for w in walls],
                                        (o[0], o[1], o[0] + 20, o[1] + 10), 0.1)
        out.append((plan(g, o + (2, 5), o + (18, 5)), o))
    (r0, _), (r1, o1) = out
    assert np.abs(r0.raw.xy - (r1.raw.xy - o1)).max() < 1e-6
    assert len(turning_point_indices(r0.raw.xy)) == len(turning_point_indices(r1.raw.xy))
    assert np.abs(r0.smoothing.anchors_xy - (r1.smoothing.anchors_xy - o1)).max() < 1e-6
    assert r1.path.length_m == pytest.approx(r0.path.length_m, abs=1e-6)
    # a straight grid run at the UTM origin has no turning point
    run = ORIGIN + (np.arange(50)[:, None] + 0.5) * np.array([0.1, 0.0]) + (0.0, 10.05)
    assert len(turning_point_indices(run)) == 0
