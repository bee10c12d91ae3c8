import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from planners.astar import (
    _NEAREST_SECTORS,
    _TABLE1_SECTORS,
    AStarConfig,
    GoalOccupiedError,
    NoPathError,
    OffMapError,
    StartOccupiedError,
    _heap_grow,
    _heap_pop,
    _heap_push,
    _search,
    _search_reference,
    astar,
    prepare,
)
from planners.grid import OccupancyGrid
from planners.types import PlanningError, VehicleGeometry

from .house_layouts import house

V = VehicleGeometry()
TRAD = AStarConfig(method="traditional")
IMPR = AStarConfig()


def _open(w=10.0, h=6.0, polys=()):
    return OccupancyGrid.from_polygons(list(polys), (0, 0, w, h), 0.1)


def _check_raw(grid, res, vehicle=V):
    cells = res.cells
    if len(cells) == 2 and (cells[0] == cells[1]).all():  # start and goal in one cell
        return
    steps = np.diff(cells, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1), "8-connected unit steps"
    free = ~grid.inflated(vehicle.half_width_m)
    assert free[cells[:, 1], cells[:, 0]].all(), "every cell free on the inflated grid"
    for (ix, iy), (dx, dy) in zip(cells[:-1], steps, strict=True):
        if dx and dy:  # no corner cutting
            assert free[iy, ix + dx] and free[iy + dy, ix]


def test_traditional_is_optimal_octile_in_open_space():
    g = _open()
    r = astar(g, (1.05, 1.05), (8.05, 4.05), TRAD)
    assert r.length_m == pytest.approx(4.0 + 3.0 * math.sqrt(2), abs=1e-9)
    assert r.cost == pytest.approx(r.length_m)
    assert r.fallback_expansions == 0
    _check_raw(g, r)


def test_no_corner_cutting_between_diagonal_blocks():
    # two blocks touching at a corner leave only a diagonal gap: no path through it
    polys = [box(0, 0, 5, 3), box(5, 3, 10, 6)]
    g = OccupancyGrid.from_polygons(polys, (0, 0, 10, 6), 0.1)
    with pytest.raises(NoPathError):
        astar(g, (7.5, 1.5), (2.5, 4.5), TRAD, VehicleGeometry(width_m=0.05, length_m=0.3,
                                                              wheelbase_m=0.2, rear_overhang_m=0.05))


@pytest.mark.parametrize("cfg", [TRAD, IMPR])
def test_failures_name_the_reason(cfg):
    g = _open(polys=[box(4, 0, 4.5, 6)])  # a wall across the map
    with pytest.raises(StartOccupiedError, match="start"):
        astar(g, (4.2, 3.0), (8.0, 3.0), cfg)
    with pytest.raises(GoalOccupiedError, match="goal"):
        astar(g, (1.0, 3.0), (0.1, 3.0), cfg)  # within the half-width of the border
    with pytest.raises(OffMapError):
        astar(g, (-1.0, 3.0), (8.0, 3.0), cfg)
    with pytest.raises(OffMapError):
        astar(g, (1.0, 3.0), (float("nan"), 3.0), cfg)
    with pytest.raises(NoPathError, match="no path"):
        astar(g, (1.0, 3.0), (8.0, 3.0), cfg)
    assert issubclass(NoPathError, PlanningError)


def test_sector_tables():
    # Table 1 as printed (n1..n8 -> 0..7)
    assert _TABLE1_SECTORS[0] == (0, 1, 2, 3, 4)
    assert _TABLE1_SECTORS[2] == (2, 4, 5, 6, 7)
    for s in _NEAREST_SECTORS + _TABLE1_SECTORS:
        assert len(s) == 5
    # nearest: goal due east (bearing 90 -> n5 at the centre) keeps n2 n3 n5 n8 n7
    assert set(_NEAREST_SECTORS[2]) == {1, 2, 4, 7, 6}
    # the six literal sectors agree with the nearest rule where the centre is a diagonal/axis
    assert _TABLE1_SECTORS[1] == _NEAREST_SECTORS[1]  # centre n3


def test_dead_end_needs_the_fallback():
    # a U-shaped trap open to the west; the goal lies east, behind its back wall
    polys = [box(3, 1, 7, 1.3), box(3, 4.7, 7, 5), box(6.7, 1, 7, 5)]
    g = _open(12, 6, polys)
    start, goal = (6.0, 3.0), (9.5, 3.0)
    trad = astar(g, start, goal, TRAD)
    with pytest.raises(NoPathError):
        astar(g, start, goal, AStarConfig(completeness_fallback=False))
    r = astar(g, start, goal, IMPR)
    assert r.fallback_expansions > 0
    _check_raw(g, r)
    assert r.cost >= trad.cost - 1e-9
    assert r.length_m <= 1.05 * trad.length_m + 1e-9  # the fallback's bound


@pytest.mark.parametrize("which", ["serpentine", "serpentine 3 beds", "dead-end", "all closed"])
def test_fallback_stays_within_10_percent_of_the_shortest_path(which):
    """Issue 14: the earlier fallback (dropped directions admitted, five directions and Eq. 2 after)
    wandered: 173.9 m against 150.4 m on the serpentine house, 92.5 against 83.7 m on the 3-bed one."""
    from tests.planners.house_layouts import dead_end_house, serpentine_house

    h, start, goal = {
        "serpentine": (serpentine_house(), (2.0, 0.8), (14.0, 13.8)),
        "serpentine 3 beds": (serpentine_house(n_beds=3, aisle_width_m=2.0), (30.0, 1.0), (2.0, 10.0)),
        "dead-end": (dead_end_house(), (1.5, 7.0), (30.0, 5.0)),
        "all closed": (dead_end_house(closed=(0, 1, 2, 3, 4)), (2.0, 0.8), (30.0, 13.8)),
    }[which]
    g = OccupancyGrid.from_polygons(h.polygons, h.bounds_m)
    trad = astar(g, start, goal, TRAD)
    r = astar(g, start, goal, IMPR)
    _check_raw(g, r)
    assert r.length_m <= 1.10 * trad.length_m, (r.length_m, trad.length_m)
    if which.startswith("serpentine"):
        assert r.fallback_expansions > 0  # the five directions dead-end on a serpentine


def test_no_path_errors_say_why_in_metres_and_names():
    from planners.astar import GoalEnclosedError, NarrowPassageError
    from tests.planners.house_layouts import house

    h = house()
    named = OccupancyGrid.from_polygons(h.polygons, h.bounds_m, 0.1,
                                        names=[f"box{i}" for i in range(len(h.polygons))])
    with pytest.raises(StartOccupiedError, match=r"start \(10.00, 2.10\) is inside box0"):
        astar(named, (10.0, 2.1), (20.0, 0.8), IMPR)
    with pytest.raises(GoalOccupiedError, match=r"goal \(10.00, 1.40\) is too close to box0 \(0.20 m"):
        astar(named, (2.0, 0.8), (10.0, 1.4), IMPR)
    # aisle 2 walled off at both ends: its middle is enclosed
    walls = [box(10, 5.2, 10.3, 6.8), box(20, 5.2, 20.3, 6.8)]
    g = OccupancyGrid.from_polygons(h.polygons + walls, h.bounds_m, 0.1)
    with pytest.raises(GoalEnclosedError, match=r"no path: the goal \(15.00, 6.00\) lies in a region enclosed"):
        astar(g, (2.0, 0.8), (15.0, 6.0), IMPR)
    # the same aisle with a 0.7 m gap in one wall: open, but narrower than the 0.85 m cart
    walls = [box(10, 5.2, 10.3, 5.5), box(10, 6.2, 10.3, 6.8), box(20, 5.2, 20.3, 6.8)]
    g = OccupancyGrid.from_polygons(h.polygons + walls, h.bounds_m, 0.1, names=None)
    for cfg in (IMPR, TRAD):
        with pytest.raises(NarrowPassageError, match="narrows to about 0.70 m") as e:
            astar(g, (2.0, 0.8), (15.0, 6.0), cfg)
        assert e.value.width_m == pytest.approx(0.7, abs=0.1) and e.value.needed_m == pytest.approx(0.85)
        assert abs(e.value.xy_m[0] - 10.15) < 0.2 and 5.5 <= e.value.xy_m[1] <= 6.2


def test_improved_expands_fewer_nodes_on_the_house():
    h = house()
    g = OccupancyGrid.from_layout(h)
    start, goal = (2.0, 0.8), (27.0, 13.8)
    t = astar(g, start, goal, TRAD)
    for cfg in (IMPR, AStarConfig(sectors="table1"), AStarConfig(weight_mode="normalised")):
        r = astar(g, start, goal, cfg)
        _check_raw(g, r)
        assert r.expanded_nodes < t.expanded_nodes
        assert r.cost >= t.cost - 1e-9  # traditional A* is optimal
    # without Eq. 2, five directions alone still find the optimum here
    r = astar(g, start, goal, AStarConfig(dynamic_weight=False))
    assert r.cost == pytest.approx(t.cost)


def test_clearance_penalty_keeps_away_from_obstacles():
    h = house(n_beds=2, aisle_width_m=2.4)
    g = OccupancyGrid.from_layout(h)
    start, goal = (2.0, 1.2), (20.0, 4.6)
    plain = astar(g, start, goal, AStarConfig(dynamic_weight=False))
    pen = astar(g, start, goal, AStarConfig(dynamic_weight=False, clearance_penalty_weight=2.0,
                                            clearance_penalty_ref_m=1.2))
    c0 = g.clearance_at(plain.xy_m).mean()
    c1 = g.clearance_at(pen.xy_m).mean()
    assert c1 > c0


def test_config_validation():
    with pytest.raises(ValueError):
        AStarConfig(method="dijkstra")
    with pytest.raises(ValueError):
        AStarConfig(beta_per_m=-1)


@st.composite
def random_world(draw):
    n = draw(st.integers(0, 7))
    boxes = []
    for _ in range(n):
        x = draw(st.floats(0.5, 9.0))
        y = draw(st.floats(0.5, 5.0))
        w = draw(st.floats(0.2, 4.0))
        hgt = draw(st.floats(0.2, 4.0))
        boxes.append(box(x, y, min(x + w, 10), min(y + hgt, 6)))
    pts = draw(st.lists(st.tuples(st.floats(0.5, 9.5), st.floats(0.5, 5.5)), min_size=2, max_size=2))
    return boxes, pts[0], pts[1]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_world())
def test_improved_finds_a_path_whenever_traditional_does(world):
    boxes, start, goal = world
    g = _open(10, 6, boxes)
    try:
        t = astar(g, start, goal, TRAD)
    except (StartOccupiedError, GoalOccupiedError):
        return
    except NoPathError:
        with pytest.raises(NoPathError):
            astar(g, start, goal, IMPR)
        return
    _check_raw(g, t)
    for cfg in (IMPR, AStarConfig(sectors="table1")):
        r = astar(g, start, goal, cfg)
        _check_raw(g, r)
        assert np.allclose(r.xy_m[0], start) and np.allclose(r.xy_m[-1], goal)
        assert r.cost >= t.cost - 1e-9  # traditional A* is optimal


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_world(), st.sampled_from([
    TRAD, IMPR, AStarConfig(sectors="table1"), AStarConfig(weight_mode="normalised"),
    AStarConfig(dynamic_weight=False), AStarConfig(completeness_fallback=False),
    AStarConfig(clearance_penalty_weight=2.0, beta_per_m=0.5),
]))
def test_compiled_kernel_matches_the_python_reference(world, cfg):
    """The numba kernel is the Python loop compiled: same path, counts, cost and failures."""
    boxes, start, goal = world
    g = _open(10, 6, boxes)
    space = prepare(g, V.half_width_m)
    s_idx = space.index(*(int(v) for v in g.world_to_cell(np.array(start))))
    g_idx = space.index(*(int(v) for v in g.world_to_cell(np.array(goal))))
    if not (space.free[s_idx] and space.free[g_idx]):
        return
    try:
        ref = _search_reference(space, s_idx, g_idx, cfg)
    except NoPathError:
        with pytest.raises(NoPathError):
            _search(space, s_idx, g_idx, cfg)
        return
    assert _search(space, s_idx, g_idx, cfg) == ref


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([0.0, 0.5, 1.0, 1.5, 2.0]), st.sampled_from([0.0, 0.1, 0.2]),
                          st.integers(0, 5), st.booleans()), min_size=1, max_size=300))
def test_array_heap_pops_as_heapq_does(ops):
    """The kernel's open list (three arrays, grown by doubling) pops what ``heapq`` pops from the
    same ``(f, h, index)`` tuples, ties on f and h included (few values: many ties)."""
    import heapq

    hf, hh, hi = np.empty(2), np.empty(2), np.empty(2, dtype=np.int64)
    n, ref = 0, []
    for f, h, i, pop in ops:
        if pop and ref:
            assert (hf[0], hh[0], hi[0]) == heapq.heappop(ref)
            n = _heap_pop(hf, hh, hi, n)
        else:
            if n + 1 > len(hf):
                hf, hh, hi = _heap_grow(hf, hh, hi, n)
            n = _heap_push(hf, hh, hi, n, f, h, i)
            heapq.heappush(ref, (f, h, i))
        assert n == len(ref)
    while ref:
        assert (hf[0], hh[0], hi[0]) == heapq.heappop(ref)
        n = _heap_pop(hf, hh, hi, n)
    assert n == 0


def test_compiled_kernel_matches_on_the_house():
    g = OccupancyGrid.from_layout(house())
    space = prepare(g, V.half_width_m)
    for (sx, sy), (gx, gy) in (((2.0, 0.8), (27.0, 13.8)), ((16.0, 3.4), (16.0, 6.0))):
        s_idx = space.index(*(int(v) for v in g.world_to_cell(np.array((sx, sy)))))
        g_idx = space.index(*(int(v) for v in g.world_to_cell(np.array((gx, gy)))))
        for cfg in (TRAD, IMPR, AStarConfig(sectors="table1"), AStarConfig(weight_mode="normalised")):
            assert _search(space, s_idx, g_idx, cfg) == _search_reference(space, s_idx, g_idx, cfg)


def _indices(space, g, xy):
    return space.index(*(int(v) for v in g.world_to_cell(np.array(xy))))


def _buffers_clean(space):
    b = space.buffers
    return (np.all(np.isinf(b["g"])) and np.all(b["parent"] == -1)
            and np.array_equal(b["state"], space.free_u8))


def test_a_search_space_reuses_its_arrays_and_gives_what_fresh_ones_give():
    """(ours) ``_search`` runs the kernel on the space's own arrays, reset by each search to what
    they were: many searches on one space, dead ends (the fallback), failed searches and searches
    that grow the heap from a tiny one among them, give what a fresh space gives, and what the
    kernel gives with arrays of its own."""
    from planners.astar import _MOVE_DX, _MOVE_DY, _SECTOR_ARRAYS, _kernel

    g = OccupancyGrid.from_layout(house())
    walled = OccupancyGrid.from_polygons([box(3.0, 0.0, 3.4, 5.0), box(6.0, 1.0, 6.4, 6.0), box(0.0, 3.0, 1.5, 3.2)],
                                         (0, 0, 10, 6), 0.1)
    cases = [(g, (2.0, 0.8), (27.0, 13.8)), (g, (16.0, 3.4), (16.0, 6.0)), (g, (27.0, 13.8), (2.0, 0.8)),
             (walled, (1.0, 1.0), (9.0, 1.0)), (walled, (1.0, 5.5), (9.0, 5.5)), (walled, (8.0, 5.5), (1.0, 1.0))]
    # a closed pocket: no path from outside it
    pocket = OccupancyGrid.from_polygons([box(4.0, 2.0, 6.0, 2.2), box(4.0, 3.8, 6.0, 4.0), box(4.0, 2.0, 4.2, 4.0),
                                          box(5.8, 2.0, 6.0, 4.0)], (0, 0, 10, 6), 0.1)
    cases += [(pocket, (1.0, 1.0), (5.0, 3.0)), (pocket, (1.0, 1.0), (9.0, 5.0))]
    configs = (TRAD, IMPR, AStarConfig(sectors="table1"), AStarConfig(weight_mode="normalised"),
               AStarConfig(clearance_penalty_weight=2.0), AStarConfig(completeness_fallback=False))
    spaces = {}
    for tiny in (False, True):
        for grid, s, t in cases * 2:  # twice: the second round on arrays used by all the others
            space = spaces.setdefault(id(grid), prepare(grid, V.half_width_m))
            s_idx, g_idx = _indices(space, grid, s), _indices(space, grid, t)
            for cfg in configs:
                if tiny and space.buffers:  # a heap of 2 entries: the search grows it as it goes
                    space.buffers["heap"] = (np.empty(2), np.empty(2), np.empty(2, dtype=np.int64))
                fresh = prepare(grid, V.half_width_m)
                try:
                    want = _search(fresh, s_idx, g_idx, cfg)
                except NoPathError:
                    with pytest.raises(NoPathError):
                        _search(space, s_idx, g_idx, cfg)
                else:
                    assert _search(space, s_idx, g_idx, cfg) == want
                assert _buffers_clean(space)
                kept, dropped = _SECTOR_ARRAYS[cfg.sectors if cfg.method == "improved" else "all"]
                if cfg == IMPR:  # the kernel with arrays of its own: the first search alone
                    own = _kernel(space.free_u8, space.clearance_f8, space.width, s_idx, g_idx, 0.1, _MOVE_DX,
                                  _MOVE_DY, kept, dropped, 45.0, 22.5, True, True, True, 0.1, 2.0, 0.0, 0.8, 1.0)
                    if own[4]:
                        path = _search(space, s_idx, g_idx, AStarConfig(fallback_suboptimality=0.0,
                                                                         fallback_keep_ratio=1e9))
                        assert path[0] == own[0].tolist() and path[1] == own[1]
    assert all(s.buffers for s in spaces.values())
    # a space made from another shares its hypot table and makes the rest itself (as plan()'s
    # forward spaces do): the same searches again
    from planners.astar import SearchSpace, hypot_table

    for grid, s, t in cases:
        space = spaces[id(grid)]
        table = hypot_table(space)
        known = np.flatnonzero(~np.isnan(table))
        assert len(known) and np.array_equal(table[known], np.hypot(known % space.width, known // space.width))
        twin = SearchSpace(grid, space.inflation_m, space.free, space.clearance, space.width, space.free_u8,
                           space.clearance_f8, {"hypot": table})
        s_idx, g_idx = _indices(space, grid, s), _indices(space, grid, t)
        for cfg in configs:
            try:
                want = _search(prepare(grid, V.half_width_m), s_idx, g_idx, cfg)
            except NoPathError:
                continue
            assert _search(twin, s_idx, g_idx, cfg) == want
        assert hypot_table(twin) is table


def test_a_search_space_pickles_without_its_arrays():
    import pickle

    g = _open()
    space = prepare(g, V.half_width_m)
    astar(g, (1.0, 1.0), (8.0, 4.0), IMPR, space=space)
    assert space.buffers
    back = pickle.loads(pickle.dumps(space))
    assert back.buffers == {} and back.width == space.width and bytes(back.free) == bytes(space.free)
    assert astar(g, (1.0, 1.0), (8.0, 4.0), IMPR, space=back).cells.tolist() == \
        astar(g, (1.0, 1.0), (8.0, 4.0), IMPR, space=space).cells.tolist()


def test_the_kernels_sector_is_the_float_formulas():
    """(ours) the kernel's sector, by whole numbers within ``_SECTOR_EXACT`` cells and without the
    float modulo and floor division beyond, is the formula's
    (``int(((degrees(atan2(dx, dy)) % 360 + shift) % 360) // width) % n``) for every whole offset
    within a few cells more than ``_SECTOR_EXACT`` and random ones up to a million, for both tables."""
    from numba import njit

    from planners.astar import _SECTOR_EXACT, _sector

    @njit(cache=False)
    def formula(dx, dy, width, shift, n_sec):
        a = math.degrees(math.atan2(dx, dy)) % 360.0
        return int(((a + shift) % 360.0) // width) % n_sec

    @njit(cache=False)
    def box_mismatches(r, width, shift, n_sec):
        bad = 0
        for dx in range(-r, r + 1):
            for dy in range(-r, r + 1):
                if (dx != 0 or dy != 0) and _sector(0, 0, dx, dy, width, shift, n_sec) != formula(
                        dx, dy, width, shift, n_sec):
                    bad += 1
        return bad

    @njit(cache=False)
    def mismatches(offsets, width, shift, n_sec):
        bad = 0
        for q in range(offsets.shape[0]):
            dx, dy = offsets[q, 0], offsets[q, 1]
            if (dx != 0 or dy != 0) and _sector(3, -7, dx + 3, dy - 7, width, shift, n_sec) != formula(
                    dx, dy, width, shift, n_sec):
                bad += 1
        return bad

    rnd = np.random.default_rng(0).integers(-10**6, 10**6, size=(200_000, 2))
    for width, shift, n_sec in ((45.0, 22.5, 8), (60.0, 30.0, 6)):
        assert box_mismatches(_SECTOR_EXACT + 4, width, shift, n_sec) == 0
        assert mismatches(rnd, width, shift, n_sec) == 0
