"""A new user's trial of the grid as a library on their own maps (issue f3): the clearance map's
error against the true distance, turned geometry, coarse and huge grids, obstacles of a grid built
from an array, and construction input the grid took without a word."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import shapely.affinity
from shapely.geometry import Point, box

from planners.fillets import BodyClearance
from planners.global_planner import plan
from planners.grid import CLEARANCE_OVERREAD, MAX_CELLS, MAX_RESOLUTION_M, OccupancyGrid
from planners.types import VehicleGeometry

V = VehicleGeometry()


def _random_obstacles(rng):
    """Boxes turned any way, discs and triangles in a 20 x 12 m map."""
    out = []
    for _ in range(int(rng.integers(3, 9))):
        kind = int(rng.integers(3))
        cx, cy = rng.uniform(2, 18), rng.uniform(2, 10)
        if kind == 0:
            b = box(cx - rng.uniform(0.05, 2), cy - rng.uniform(0.05, 0.5), cx + rng.uniform(0.05, 2),
                    cy + rng.uniform(0.05, 0.5))
            out.append(shapely.affinity.rotate(b, rng.uniform(0, 180)))
        elif kind == 1:
            out.append(Point(cx, cy).buffer(rng.uniform(0.02, 0.8)))
        else:
            out.append(shapely.Polygon(np.c_[cx + rng.uniform(-1, 1, 3), cy + rng.uniform(-1, 1, 3)]).convex_hull)
    return [g for g in out if g.area > 0]


def _true_distance(obstacles, bounds, pts):
    u = shapely.unary_union(obstacles)
    p = shapely.points(pts)
    inside = shapely.contains_xy(u, pts[:, 0], pts[:, 1])
    return np.where(inside, 0.0, np.minimum(shapely.distance(u, p), shapely.distance(box(*bounds).exterior, p)))


@pytest.mark.parametrize("res", [0.05, 0.1])
def test_clearance_reads_at_most_the_documented_bound_above_the_true_distance(res):
    """The grid's doc said the clearance "errs on the safe side"; it reads high, by up to 0.025 m at
    0.1 m inside the map (the trial) and by half a cell along its border. Now: at most
    CLEARANCE_OVERREAD (0.48) x resolution anywhere, 0.25 x resolution at the border, and at most
    (sqrt 2 - 1) / 2 at the cell centres."""
    rng = np.random.default_rng(3)
    for _ in range(6):
        obstacles = _random_obstacles(rng)
        x0, y0 = rng.uniform(-0.5, 0.5, 2)
        bounds = (x0, y0, x0 + 20, y0 + 12)
        g = OccupancyGrid.from_polygons(obstacles, bounds, res)
        pts = np.c_[rng.uniform(bounds[0], bounds[2], 20000), rng.uniform(bounds[1], bounds[3], 20000)]
        over = g.clearance_at(pts) - _true_distance(obstacles, bounds, pts)
        assert over.max() <= CLEARANCE_OVERREAD * res + 1e-9
        ny, nx = g.shape
        iy, ix = np.mgrid[0:ny, 0:nx]
        c = g.cell_to_world(ix, iy).reshape(-1, 2)
        at_centres = g.clearance_m.reshape(-1) - _true_distance(obstacles, bounds, c)
        assert at_centres.max() <= (math.sqrt(2) - 1) / 2 * res + 1e-9
    # the border is a wall like an obstacle's edge: a quarter cell at most there, 0 off the map
    g = OccupancyGrid.from_polygons([], (0, 0, 10, 6), res)
    edge = np.array([[5.0, 0.0], [5.0, 6.0], [0.0, 3.0], [10.0, 3.0], [0.0, 0.0], [5.0, 0.5 * res]])
    got = g.clearance_at(edge)
    assert np.all(got[:5] <= 0.25 * res + 1e-12), got
    assert got[5] <= 0.5 * res + 1e-12
    assert g.clearance_at(np.array([[5.0, 0.5 * res], [5.0, 3 * res]])) == pytest.approx([0.5 * res, 3 * res])


def test_grid_occupies_every_square_a_turned_box_or_a_disc_comes_into():
    """A mitred outline grown by half a cell falls short of the squares a turned edge comes into,
    and missed a small disc between cell centres altogether (at 0.1 m, 22 cells along a box turned
    30 degrees)."""
    res, h = 0.1, 0.05 - 1e-6
    shapes = [shapely.affinity.rotate(box(3, 3, 9, 3.3), a) for a in (10, 30, 37, 60)]
    shapes += [Point(6.0, 6.0).buffer(0.03), shapely.LineString([(1.02, 1.0), (4.0, 2.3)])]
    for s in shapes:
        g = OccupancyGrid.from_polygons([s], (0, 0, 12, 12), res)
        ny, nx = g.shape
        iy, ix = np.mgrid[0:ny, 0:nx]
        cx, cy = (ix + 0.5) * res, (iy + 0.5) * res
        truth = shapely.intersects(s, shapely.box(cx - h, cy - h, cx + h, cy + h))
        assert np.array_equal(g.occupied, truth), (s.wkt[:40], int((g.occupied != truth).sum()))


def _chicane(res):
    walls = [box(8.0, 0, 8.2, 4.0), box(11.0, 2.0, 11.2, 6.0)]
    return walls, OccupancyGrid.from_polygons(walls, (0, 0, 20, 6), res, names=["wall 1", "wall 2"])


def test_a_grid_coarser_than_the_planners_margins_cover_is_refused():
    """At 1.0 m the map read up to 0.45 m high and both methods called a chicane's path drivable with
    the body 3 cm into a wall; at 0.1 m the same chicane's path is drivable and the body clear."""
    with pytest.raises(ValueError, match=r"^resolution_m=1 is coarser than 0.1 m: .* up to 0.48 x resolution "
                                         r"= 0.480 m .* use resolution_m <= 0.1$"):
        _chicane(1.0)
    with pytest.raises(ValueError, match=r"OccupancyGrid.resolution_m=0.25 is coarser than 0.1 m"):
        OccupancyGrid(np.zeros((4, 4), dtype=bool), 0.25, (0.0, 0.0))
    assert MAX_RESOLUTION_M == 0.1
    OccupancyGrid(np.zeros((4, 4), dtype=bool), 0.05, (0.0, 0.0))  # finer is fine
    _walls, g = _chicane(0.1)
    body = BodyClearance(g, V)
    for method in ("improved", "traditional"):
        r = plan(g, (3, 3), (17.5, 3), method, start_heading_rad=0.0)
        assert r.drivable, r.problems
        p = r.path.resample(0.05)
        assert body(p.x_m, p.y_m, p.heading_rad).min() > 0.0



def test_array_grid_names_its_obstacles_by_where_they_are(array_room):
    """On a grid built from an array every obstacle was blamed on the nearest hall wall: the trial's
    plan reported its footprint "0.43 m into the hall's south wall", 3.5 m off, for a block 0.5 m
    ahead of the cart."""
    g = array_room
    assert g.describe((10.0, 3.0)) == "(10.00, 3.00) is 0.54 m from an obstacle at (10.50, 2.80)"
    assert g.describe((10.6, 1.0)) == "(10.60, 1.00) is inside an obstacle at (10.60, 1.00)"
    assert g.describe((3.0, 0.3)) == "(3.00, 0.30) is 0.30 m from the hall's south wall"  # the map's border
    names = [n for n, _ in g.nearest_obstacles((10.0, 3.15), 3)]
    assert names == ["an obstacle at (10.50, 2.80)", "an obstacle at (10.50, 3.50)", "the hall's south wall"]
    # the trial's plan: the lead-in runs into a block 1.5 m ahead, 3.5 m from the south wall
    occ = np.zeros((80, 250), dtype=bool)
    occ[30:60, 85:90] = True
    r = plan(OccupancyGrid(occ, 0.1, (0, 0)), (7, 3.5), (18, 5), start_heading_rad=0)
    hit = [p for p in r.problems if p.startswith("the cart's footprint")]
    assert hit and "comes 0.43 m into an obstacle at (8.6" in hit[0] and "wall" not in hit[0], r.problems


BAD_GRIDS = [
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), math.inf, (0, 0)), r"^OccupancyGrid.resolution_m must be a finite"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), math.nan, (0, 0)), r"^OccupancyGrid.resolution_m must be a finite"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), 0.0, (0, 0)), r"^OccupancyGrid.resolution_m must be a finite"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), "0.1", (0, 0)), r"^OccupancyGrid.resolution_m must be a finite"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), True, (0, 0)), r"^OccupancyGrid.resolution_m must be a finite"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), 0.1, (math.nan, 0)), r"^OccupancyGrid.origin_m must be a pair"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), 0.1, (0, 0, 0)), r"^OccupancyGrid.origin_m must be a pair"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), 0.1, None), r"^OccupancyGrid.origin_m must be a pair"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), 0.1, "ab"), r"^OccupancyGrid.origin_m must be a pair"),
    (lambda: OccupancyGrid(np.zeros((0, 0), bool), 0.1, (0, 0)), r"^OccupancyGrid.occupied must have at least one"),
    (lambda: OccupancyGrid(np.zeros(4, bool), 0.1, (0, 0)), r"^OccupancyGrid.occupied must be a 2-D numpy bool"),
    (lambda: OccupancyGrid(np.zeros((4, 4)), 0.1, (0, 0)), r"^OccupancyGrid.occupied must be a 2-D numpy bool"),
    (lambda: OccupancyGrid([[False]], 0.1, (0, 0)), r"^OccupancyGrid.occupied must be a 2-D numpy bool array, got li"),
    (lambda: OccupancyGrid(np.zeros((4, 4), bool), 0.1, (0, 0), (("x", 3),)), r"^OccupancyGrid.named_obstacles"),
    (lambda: OccupancyGrid.from_polygons([], (0, 0, math.inf, 5)), r"^bounds_m must be \(xmin, ymin, xmax, ymax\)"),
    (lambda: OccupancyGrid.from_polygons([], (0, 0, 10)), r"^bounds_m must be"),
    (lambda: OccupancyGrid.from_polygons([], (10, 0, 0, 5)), r"^bounds_m must be"),
    (lambda: OccupancyGrid.from_polygons([], (0, 0, 10, 5), math.inf), r"^resolution_m must be a finite"),
    (lambda: OccupancyGrid.from_polygons(["bed"], (0, 0, 10, 5)), r"^from_polygons: polygons\[0\] must be a shapely"),
]


@pytest.mark.parametrize("make, match", BAD_GRIDS)
def test_grid_refuses_bad_construction_input_in_one_line(make, match):
    """resolution_m=inf "planned", a NaN origin was kept, a 3-tuple origin failed seven frames deep in
    the smoother, a 0 x 0 array was taken, inf bounds raised OverflowError."""
    with pytest.raises(ValueError, match=match) as e:
        make()
    assert "\n" not in str(e.value)


def test_grid_refuses_a_grid_too_large_saying_the_cells_memory_and_resolution_it_needs():
    """resolution_m=1e-4 on a greenhouse failed with a bare MemoryError (149 GiB)."""
    with pytest.raises(ValueError) as e:
        OccupancyGrid.from_polygons([box(4, 1, 28, 2)], (0, 0, 32, 14.6), 1e-4)
    msg = str(e.value)
    assert "\n" not in msg and "320000 x 146000 = 4.67e+10 cells at resolution_m=0.0001, about 2.61e+03 GiB" in msg
    assert f"at most {MAX_CELLS:.3g} cells" in msg and msg.endswith("use resolution_m >= 0.0031")
    with pytest.raises(ValueError, match=r"the map is too large even at 0.1 m"):
        OccupancyGrid.from_polygons([], (0, 0, 1000, 1000), 0.1)
    with pytest.raises(ValueError, match=r"^OccupancyGrid.occupied is 8000 x 8000 = 6.4e\+07 cells"):
        OccupancyGrid(np.zeros((8000, 8000), dtype=bool), 0.1, (0.0, 0.0))


def test_grid_takes_numpy_numbers_and_keeps_plain_ones():
    g = OccupancyGrid(np.zeros((4, 5), bool), np.float64(0.1), (np.float32(1.5), np.int64(2)))
    assert type(g.resolution_m) is float and g.origin_m == (1.5, 2.0)
    assert all(type(v) is float for v in g.origin_m)
    h = OccupancyGrid.from_polygons([box(1, 1, 2, 2)], np.array([0.0, 0.0, 4.0, 4.0]), np.float64(0.1))
    assert h.shape == (40, 40) and type(h.resolution_m) is float and h.occupied[15, 15]
