import numpy as np
import pytest

from planners.coverage import CoverageConfig, aisle_order, coverage_route
from planners.grid import OccupancyGrid
from planners.smoothing import path_footprint_margin
from planners.types import PlanningError, VehicleGeometry

from .house_layouts import house

V = VehicleGeometry()


def test_serpentine_order():
    aisles = [((4, y), (28, y)) for y in (3.4, 0.8, 6.0)]  # deliberately unordered
    order, fwd = aisle_order((2.0, 0.8), aisles)
    assert order == (1, 0, 2) and fwd == (True, False, True)
    order, fwd = aisle_order((30.0, 6.0), aisles)
    assert order == (2, 0, 1) and fwd == (False, True, False)
    with pytest.raises(PlanningError):
        aisle_order((0, 0), [])


@pytest.mark.parametrize("kw", [{}, {"n_beds": 3, "aisle_width_m": 1.8, "pillars": False}])
def test_route_covers_every_aisle(kw):
    h = house(**kw)
    g = OccupancyGrid.from_layout(h)
    r = coverage_route(g, (2.0, h.aisles[0][0][1]), h.aisles)
    assert sorted(r.order) == list(range(len(h.aisles)))
    p = r.path
    for (x0, y), (x1, _) in h.aisles:
        on = np.abs(p.y_m - y) < 0.02
        assert p.x_m[on].min() <= x0 + 0.05 and p.x_m[on].max() >= x1 - 0.05, "whole aisle driven"
    assert r.infeasible_corners == 0
    assert np.abs(p.curvature_per_m).max() <= V.max_curvature_per_m + 1e-9
    assert path_footprint_margin(g, p, V).min() >= 0.0
    assert np.all(np.diff(p.s_m) > 0)


def test_config_validation():
    with pytest.raises(ValueError):
        CoverageConfig(lead_m=-1)


def test_a_nan_start_is_refused_not_routed_from_somewhere_else():
    """A new user's trial: a NaN start gave a 145.7 m route from the far end of aisle 0 (an inf
    start was refused)."""
    lay = house()
    g = OccupancyGrid.from_layout(lay)
    for bad in ((np.nan, 0.75), (2.0, np.inf), (1.0, 2.0, 3.0)):
        with pytest.raises(PlanningError, match="coverage start must be a finite"):
            coverage_route(g, bad, lay.aisles)
        with pytest.raises(PlanningError, match="coverage start must be a finite"):
            aisle_order(bad, lay.aisles)
