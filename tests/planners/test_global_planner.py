import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from planners.astar import NoPathError
from planners.global_planner import GlobalPlannerConfig, body_overlaps, plan, true_peak_curvature
from planners.grid import OccupancyGrid
from planners.smoothing import path_footprint_margin
from planners.types import PlanningError, VehicleGeometry

from .house_layouts import default_house, house

V = VehicleGeometry()


@pytest.fixture(scope="module")
def default_grid():
    return OccupancyGrid.from_layout(house())


def test_table2_shape_on_the_default_house(default_grid):
    g = default_grid
    start, goal = (2.0, 0.8), (27.0, 13.8)
    t = plan(g, start, goal, "traditional")
    i = plan(g, start, goal, "improved")
    rt, ri = t.table2_row(), i.table2_row()
    assert ri["turning_deg"] < 0.5 * rt["turning_deg"]
    assert ri["dangerous_points"] == 0 < rt["dangerous_points"]
    assert ri["expanded_nodes"] < rt["expanded_nodes"]
    assert ri["length_m"] < rt["length_m"] * 1.02
    sm = i.smoothed_metrics
    assert sm.peak_curvature_per_m <= V.max_curvature_per_m + 1e-9
    assert sm.min_footprint_margin_m >= 0.0
    assert i.smoothing.infeasible_corners == 0
    assert i.path is i.smoothed
    with pytest.raises(dataclasses.FrozenInstanceError):
        i.method = "x"


def test_unreachable_goal_raises(default_grid):
    # aisle 2 (y in [5.2, 6.8]) closed at x = 10 and x = 20: its middle is unreachable
    walls = [box(10, 5.2, 10.3, 6.8), box(20, 5.2, 20.3, 6.8)]
    h = house()
    g = OccupancyGrid.from_polygons(h.polygons + walls, h.bounds_m, 0.1)
    with pytest.raises(NoPathError):
        plan(g, (2.0, 0.8), (15.0, 6.0), "improved")
    with pytest.raises(NoPathError):
        plan(g, (2.0, 0.8), (15.0, 6.0), "traditional")
    with pytest.raises(PlanningError, match="coincide"):
        plan(g, (2.0, 0.8), (2.0, 0.8))


def test_method_overrides_config(default_grid):
    cfg = GlobalPlannerConfig(smooth=False)
    r = plan(default_grid, (2.0, 0.8), (16.0, 8.6), "traditional", cfg)
    assert r.method == "traditional" and r.smoothed is None and r.path is r.raw
    assert r.table2_row()["length_m"] == pytest.approx(r.raw.length_m)


@st.composite
def random_house(draw):
    n_beds = draw(st.integers(1, 4))
    aisle = draw(st.floats(1.4, 2.4))
    bed_len = draw(st.floats(8.0, 16.0))
    head = draw(st.floats(3.0, 4.5))
    pillars = draw(st.booleans())
    h = house(n_beds=n_beds, bed_length_m=bed_len, aisle_width_m=aisle, headland_m=head,
              pillars=pillars)
    xmax, ymax = h.bounds_m[2], h.bounds_m[3]
    clutter = []
    for _ in range(draw(st.integers(0, 2))):
        x = draw(st.floats(0.5, xmax - 1.0))
        y = draw(st.floats(0.5, ymax - 1.0))
        clutter.append((x, y, x + draw(st.floats(0.2, 0.8)), y + draw(st.floats(0.2, 0.8))))
    # a dead end (ours): sometimes close an aisle's east end with a wall
    if draw(st.booleans()) and n_beds >= 2:
        k = draw(st.integers(1, n_beds - 1))
        y0, y1 = h.aisles[k][0][1] - 0.5 * aisle, h.aisles[k][0][1] + 0.5 * aisle
        xe = h.aisles[k][1][0]
        clutter.append((xe - 0.3, y0, xe, y1))
    h = house(n_beds=n_beds, bed_length_m=bed_len, aisle_width_m=aisle, headland_m=head,
              pillars=pillars, clutter=tuple(clutter))
    # start and goal on aisle centre lines or in the headlands
    def point():
        if draw(st.booleans()):
            a = h.aisles[draw(st.integers(0, len(h.aisles) - 1))]
            return (draw(st.floats(a[0][0] + 0.5, a[1][0] - 0.5)), a[0][1])
        return (draw(st.sampled_from([1.5, xmax - 1.5])), draw(st.floats(1.0, ymax - 1.0)))
    return h, point(), point()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_house())
def test_random_houses(world):
    h, start, goal = world
    g = OccupancyGrid.from_layout(h)
    try:
        t = plan(g, start, goal, "traditional", GlobalPlannerConfig(smooth=False))
    except NoPathError:
        with pytest.raises(NoPathError):
            plan(g, start, goal, "improved")
        return
    except PlanningError:  # start or goal inside clutter or a pillar's inflation
        return
    if np.hypot(goal[0] - start[0], goal[1] - start[1]) < 0.2:
        return
    r = plan(g, start, goal, "improved")  # must find one whenever traditional did
    assert r.raw_metrics.min_clearance_m >= V.half_width_m - 0.05
    assert t.raw_metrics.min_clearance_m >= V.half_width_m - 0.05
    p = r.smoothed
    assert g.clearance_at(p.xy).min() >= V.half_width_m - 0.05, "the cart's width stays clear"
    # drivable, or the result says why not (never silently): footprint along the path, the whole
    # body at the start and at the goal (beyond it along the final heading), every corner's curvature
    along = path_footprint_margin(g, p, V).min()
    overlaps = [o for i in (0, -1) for o in body_overlaps(g, p.xy[i], float(p.heading_rad[i]), V)]
    peak = true_peak_curvature(p.resample(0.1))[0]
    k_lim = V.max_curvature_per_m * 1.02
    if r.collision_free:
        assert along >= -1e-3 and not overlaps and peak <= k_lim + 1e-6
    else:
        assert along < 1e-3 or overlaps or peak > 0.99 * k_lim, r.problems
    if r.smoothing.infeasible_corners == 0:
        assert np.abs(p.curvature_per_m).max() <= V.max_curvature_per_m + 1e-9
        # with every corner feasible, only a start or goal too tight for the body can collide
        assert all("at the start" in m or "at the goal" in m or "footprint" in m for m in r.problems), r.problems
    else:  # a corner with no room for the turning radius is reported, never hidden
        assert r.smoothing.peak_curvature_per_m > V.max_curvature_per_m or \
            path_footprint_margin(g, p, V).min() < 0


def test_goal_too_tight_for_the_body_is_reported():
    """A goal whose reference point clears an obstacle by the cart's half-width on the map but
    whose body, arriving, does not (found by the random-house search): the plan says so."""
    h = house(n_beds=1, bed_length_m=8.0, aisle_width_m=2.0, headland_m=4.09375, pillars=False,
              clutter=((15.125, 1.0, 15.625, 1.5),))
    g = OccupancyGrid.from_layout(h)
    r = plan(g, (1.5, 1.0), (14.6875, 1.0), "improved")
    assert r.smoothing.infeasible_corners == 0
    assert path_footprint_margin(g, r.smoothed, V).min() < 0
    assert not r.collision_free
    assert any("body at the goal (14.69, 1.00), heading 0 deg, comes 0.43 m into obstacle 1" in m
               for m in r.problems), r.problems
    clear = plan(g, (1.5, 1.0), (14.0, 1.0), "improved")
    assert clear.collision_free and clear.problems == ()


def _drivable(g, r):
    p = r.smoothed
    assert r.smoothing.infeasible_corners == 0
    assert np.abs(p.curvature_per_m).max() <= V.max_curvature_per_m + 1e-9, "within the turning radius"
    assert path_footprint_margin(g, p, V).min() >= 0.0, "footprint clear"
    dh = np.abs((np.diff(p.heading_rad) + np.pi) % (2 * np.pi) - np.pi)
    assert dh.max() < 0.1, "tangent-continuous"
    assert r.smoothed_metrics.dangerous_points == 0


@pytest.mark.parametrize("pillar_offset_m", [3.5, 1.0], ids=["pillars-by-walls", "pillars-x3-x29"])
def test_default_house_routes_are_drivable(pillar_offset_m):
    """The routes the scripted stack drives: depot to the far end of each aisle, and each aisle's
    end to the adjacent aisle through a headland (U-turn round the bed end), both headlands."""
    h = default_house(pillar_offset_m)
    g = OccupancyGrid.from_layout(h)
    ys = [a[0][1] for a in h.aisles]
    depot = (2.0, ys[0])
    for y in ys:
        _drivable(g, plan(g, depot, (27.0, y)))
    for y0, y1 in zip(ys[:-1], ys[1:], strict=True):
        for x in (27.0, 5.0):  # east and west headlands
            _drivable(g, plan(g, (x, y0), (x, y1)))
            _drivable(g, plan(g, (x, y1), (x, y0)))
    _drivable(g, plan(g, (16.0, ys[1]), (16.0, ys[2])))  # the benchmark's route 2


@pytest.mark.parametrize("pillar_offset_m", [3.5, 1.0], ids=["pillars-by-walls", "pillars-x3-x29"])
def test_default_house_routes_with_a_start_heading(pillar_offset_m):
    """The same routes from a cart with a heading (the depot facing +x, an aisle's end facing
    out of the aisle): the smoothed path leaves the start along the heading and is drivable."""
    h = default_house(pillar_offset_m)
    g = OccupancyGrid.from_layout(h)
    ys = [a[0][1] for a in h.aisles]
    cases = [((2.0, ys[0]), 0.0, (27.0, y)) for y in ys]
    cases += [((27.0, y0), 0.0, (27.0, y1)) for y0, y1 in zip(ys[:-1], ys[1:], strict=True)]
    cases += [((5.0, y1), np.pi, (5.0, y0)) for y0, y1 in zip(ys[:-1], ys[1:], strict=True)]
    for start, heading, goal in cases:
        r = plan(g, start, goal, start_heading_rad=heading)
        _drivable(g, r)
        assert abs((r.smoothed.heading_rad[0] - heading + np.pi) % (2 * np.pi) - np.pi) < 1e-9
        assert np.allclose(r.smoothed.xy[0], start) and np.allclose(r.smoothed.xy[-1], goal)


def test_no_room_ahead_of_the_start_is_reported(default_grid):
    with pytest.raises(PlanningError, match="lead-in"):
        plan(default_grid, (2.0, 0.8), (27.0, 0.8), start_heading_rad=-np.pi / 2)  # facing the wall


def test_a_reversal_in_an_aisle_is_reported(default_grid):
    """Facing away from the goal in a 1.6 m aisle: no forward path turns round there; the cusp
    is reported as an infeasible corner, never passed off as a smooth path."""
    r = plan(default_grid, (10.0, 3.4), (20.0, 3.4), start_heading_rad=np.pi)
    assert r.smoothing.infeasible_corners >= 1
    assert r.smoothing.peak_curvature_per_m > V.max_curvature_per_m


def test_body_beyond_the_goal_and_sharp_corners_are_reported():
    """Issue 14: a goal near a wall planned "clear" with the front bumper in the wall (the body past
    the goal was not checked); a corner the smoother kept sharp read peak curvature 0.0."""
    g = OccupancyGrid.from_polygons([], (0.0, 0.0, 10.0, 4.0), 0.1, names=[])
    r = plan(g, (2.0, 2.0), (9.5, 2.0), start_heading_rad=0.0)  # front bumper 0.5 m past the goal
    assert not r.collision_free and not r.drivable
    assert any("body at the goal (9.50, 2.00), heading 0 deg" in m and "east wall" in m for m in r.problems), r.problems
    assert plan(g, (2.0, 2.0), (8.5, 2.0), start_heading_rad=0.0).collision_free
    # a reversal: the smoother keeps a cusp; its true curvature is reported, and the corner named
    h = default_house()
    dg = OccupancyGrid.from_layout(h)
    r = plan(dg, (10.0, 3.4), (20.0, 3.4), start_heading_rad=np.pi)
    assert r.smoothed_metrics.peak_curvature_per_m > 2 * V.max_curvature_per_m
    assert any("turns at" in m and "above the cart's steering limit 0.89 /m" in m for m in r.problems), r.problems


def test_multi_leg_plan_passes_the_via_points():
    h = default_house()
    g = OccupancyGrid.from_layout(h)
    via = [(2.2, 6.0), (10.0, 6.0)]
    # no via tolerance (the stack's setting): the smoother may move the corner at (2.2, 6.0)
    r = plan(g, (2.0, 0.8), (27.0, 6.0), via=via, start_heading_rad=0.0,
             config=GlobalPlannerConfig(via_tolerance_m=None))
    for v in via:
        assert np.hypot(*(r.raw.xy - np.asarray(v)).T).min() < 1e-9  # the raw path passes them
    assert r.expanded_nodes > 0 and r.collision_free, r.problems
    assert r.smoothing.anchors_xy.shape[1] == 2
    # with the default tolerance the path passes (2.2, 6.0) within 0.5 m, and the corner after the
    # east lead-in then has no room: reported, not hidden (it passed the point 1.36 m off)
    r = plan(g, (2.0, 0.8), (27.0, 6.0), via=via, start_heading_rad=0.0)
    assert not r.drivable and any("above the cart's steering limit" in m for m in r.problems), r.problems


def test_bad_points_and_headings_are_refused_in_words(default_grid):
    """A new user's trial: a start of three numbers and a string goal reached numpy's reshape and
    float errors, a NaN heading a lead-in error about (nan, nan), and a via point off the map or in
    a bed was called "goal", with the grid's bounds in float noise."""
    g = default_grid
    cases = [
        (dict(start=(2, 0.8, 0), goal=(27, 0.8)), "start must be a finite (x, y) point"),
        (dict(start=(2, 0.8), goal="ab"), "goal must be a finite (x, y) point"),
        (dict(start=(2, float("nan")), goal=(27, 0.8)), "start must be a finite (x, y) point"),
        (dict(start=(2, 0.8), goal=(27, 0.8), via=[(100, 100)]), "via point 0 (100.000, 100.000) m lies outside"),
        (dict(start=(2, 0.8), goal=(27, 0.8), via=[(8, 0.8), (10, 1.9)]), "via point 1 (10.00, 1.90) is inside"),
        (dict(start=(2, 0.8), goal=(27, 0.8), start_heading_rad=float("nan")), "start_heading_rad must be a finite"),
    ]
    for kw, text in cases:
        with pytest.raises(PlanningError) as e:
            plan(g, **kw)
        assert text in str(e.value), (kw, str(e.value))
        assert "000000000" not in str(e.value)
