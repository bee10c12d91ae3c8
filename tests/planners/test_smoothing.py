import math
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from planners.grid import OccupancyGrid
from planners.smoothing import (
    SmoothingConfig,
    SmoothingError,
    _bezier,
    _curvature,
    end_curvature,
    path_footprint_margin,
    remove_redundant_turning_points,
    smooth,
    smooth_corners,
    turning_point_indices,
)
from planners.types import VehicleGeometry

V = VehicleGeometry()


def _l_path(n1=40, n2=40, res=0.1, x0=1.05, y0=1.05):
    a = [(x0 + i * res, y0) for i in range(n1)]
    b = [(x0 + (n1 - 1) * res, y0 + j * res) for j in range(1, n2)]
    return np.array(a + b)


def test_turning_points_are_where_the_second_difference_is_nonzero():
    xy = _l_path(5, 4)
    assert turning_point_indices(xy).tolist() == [4]
    stair = np.array([[0, 0], [1, 0], [2, 1], [3, 1], [4, 1]], dtype=float)
    assert turning_point_indices(stair).tolist() == [1, 2]


def test_removal_straightens_in_open_space():
    g = OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1)
    stair = np.array([[1.05 + 0.1 * i, 1.05 + 0.1 * (i // 2)] for i in range(60)])
    anchors = remove_redundant_turning_points(g, stair, V)
    assert len(anchors) == 2
    assert np.allclose(anchors[[0, -1]], stair[[0, -1]])


def test_removal_keeps_a_corner_around_an_obstacle():
    g = OccupancyGrid.from_polygons([box(0, 3, 6, 10)], (0, 0, 10, 10), 0.1)
    xy = _l_path(70, 70, x0=1.05, y0=1.25)  # along y=1.25 to x=7.95, then up
    anchors = remove_redundant_turning_points(g, xy, V)
    assert len(anchors) == 3
    c = g.clearance_at(np.linspace(anchors[0], anchors[1], 200))
    assert c.min() >= V.half_width_m


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-5, 5), min_size=8, max_size=8))
def test_end_curvature_formula_matches_eq6(values):
    ctrl = np.array(values).reshape(4, 2)
    if np.hypot(*(ctrl[1] - ctrl[0])) < 0.1:
        return
    _, d1, d2 = _bezier(ctrl[None], np.array([0.0]))
    assert abs(_curvature(d1, d2)[0, 0]) == pytest.approx(end_curvature(ctrl), rel=1e-6, abs=1e-9)


def test_corner_respects_the_curvature_limit_and_clearance():
    g = OccupancyGrid.from_polygons([box(0, 3, 6, 10)], (0, 0, 10, 10), 0.1)
    res = smooth(g, _l_path(70, 70, x0=1.05, y0=1.25), V)
    p = res.path
    assert res.infeasible_corners == 0 and res.n_corners == 1
    assert np.abs(p.curvature_per_m).max() <= V.max_curvature_per_m + 1e-9
    assert path_footprint_margin(g, p, V).min() >= 0.0
    assert np.all(np.diff(p.s_m) > 0)
    # tangent-continuous: no heading jump larger than the sampling allows
    dh = np.abs((np.diff(p.heading_rad) + np.pi) % (2 * np.pi) - np.pi)
    assert dh.max() < 0.1
    assert p.total_turning_deg() == pytest.approx(90.0, abs=1.0)
    # curvature-continuous ends (lam = 1) or G1 with nonzero end curvature, but never above k_max
    assert np.allclose(p.xy[0], res.anchors_xy[0]) and np.allclose(p.xy[-1], res.anchors_xy[-1])


def test_spread_cap_keeps_runs_straight():
    g = OccupancyGrid.from_polygons([], (0, 0, 20, 20), 0.1)
    pts = np.array([[2.0, 2.0], [12.0, 2.0], [12.0, 12.0]])
    path, n, bad, peak = smooth_corners(g, pts, V, max_spread_m=np.array([np.inf, 1.5, np.inf]))
    assert n == 1 and bad == 0 and peak <= V.max_curvature_per_m
    straight = path.x_m <= 12.0 - 1.5 - 1e-9
    assert np.allclose(path.y_m[straight], 2.0)


def test_unsmoothable_corner_is_reported():
    g = OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1)
    pts = np.array([[2.0, 2.0], [2.4, 2.0], [2.4, 2.4]])  # 0.4 m legs cannot hold a 1.13 m radius
    _, _, bad, peak = smooth_corners(g, pts, V)
    assert bad == 1 and peak > V.max_curvature_per_m


def test_bad_inputs():
    g = OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1)
    with pytest.raises(SmoothingError):
        smooth(g, np.zeros((1, 2)), V)
    with pytest.raises(SmoothingError):
        smooth_corners(g, np.array([[1.0, 1.0], [1.0, 1.0]]), V)
    with pytest.raises(ValueError):
        SmoothingConfig(spread_ratio=1.5)
    assert math.isfinite(SmoothingConfig().safety_margin_m)


# ---------------------------------------------------------------------------- compiled repair tests
def _serpentine_case():
    """A U-turn round a bed end: the raw A* path's anchors and corners, and a vertex to repair."""
    from planners.astar import AStarConfig, astar
    from planners.smoothing import _Ctx, _drop_collinear

    from .house_layouts import house

    g = OccupancyGrid.from_layout(house())
    r = astar(g, (16.0, 0.8), (16.0, 3.4), AStarConfig())  # aisle 0 to aisle 1 round the west bed end
    cfg = SmoothingConfig()
    anchors = remove_redundant_turning_points(g, r.xy_m, V, cfg)
    pts, caps = _drop_collinear(anchors, np.full(len(anchors), np.inf))
    ctx = _Ctx(g, V, cfg)
    corners = ctx.corners(pts, caps, range(1, len(pts) - 1))
    bad = [i for i in sorted(corners) if not corners[i].feasible]
    return g, ctx, pts, caps, bad


@settings(max_examples=200, deadline=None)
@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True))
def test_compiled_hypot_is_pythons(x, y):
    """The repair test's compiled hypot is CPython's math.hypot bit for bit (libm's is not)."""
    from planners.smoothing import _py_hypot

    got, want = _py_hypot(x, y), math.hypot(x, y)
    assert (math.isnan(got) and math.isnan(want)) or got.hex() == want.hex()


def test_compiled_hypot_on_many_lengths():
    from numba import njit

    from planners.smoothing import _py_hypot

    @njit
    def many(x, y):
        out = np.empty_like(x)
        for k in range(x.shape[0]):
            out[k] = _py_hypot(x[k], y[k])
        return out

    rng = np.random.default_rng(3)
    x = rng.normal(size=50000) * rng.choice([1e-310, 1e-3, 0.1, 1.0, 30.0, 1e200], 50000)
    y = rng.normal(size=50000) * rng.choice([1e-310, 1e-3, 0.1, 1.0, 30.0], 50000)
    x[:20000], y[:20000] = np.round(x[:20000], 1), np.round(y[:20000], 2)  # grid-like steps
    got = many(x, y)
    interpreted = np.array([_py_hypot.py_func(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)])
    assert np.array_equal(got, interpreted)  # the compiled form is its Python statement, on every Python
    if sys.version_info[:2] == (3, 11):  # CPython 3.11's math.hypot, bit for bit (3.12 changed its rounding)
        want = np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)])
        assert np.array_equal(got, want)
        assert not np.array_equal(np.hypot(x, y), want)  # why it is needed: libm rounds some otherwise


def test_compiled_room_test_equals_the_reference():
    """_room_ok (compiled) answers as _Ctx.room_ok (Python) on random neighbourhoods, both ways."""
    from planners.smoothing import _Ctx, _room_ok, _unit_peak_table

    g = OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1)
    cfg = SmoothingConfig()
    ctx = _Ctx(g, V, cfg)
    grid_a, peak = _unit_peak_table(tuple(cfg.handle_ratios), cfg.curve_samples)
    da = float(grid_a[1] - grid_a[0])
    rng = np.random.default_rng(7)
    answers = []
    for _ in range(3000):
        n = int(rng.integers(3, 9))
        xy = np.cumsum(rng.normal(size=(n, 2)) * rng.choice([0.3, 1.0, 3.0]), axis=0)
        if rng.random() < 0.5:
            xy = np.round(xy, 1)  # grid-like coordinates
        if np.any(np.hypot(*np.diff(xy, axis=0).T) < 1e-6):
            continue
        caps = np.where(rng.random(n) < 0.2, rng.uniform(0.1, 3.0, n), np.inf)
        w_lo = int(rng.integers(1, n - 1))
        w_hi = int(rng.integers(w_lo + 1, n))
        want = ctx.room_ok(xy, caps, list(range(w_lo, w_hi)))
        assert _room_ok(xy, caps, w_lo, w_hi, peak, da, ctx.k_max) == want
        answers.append(want)
    assert any(answers) and not all(answers)


def test_compiled_quick_tests_pass_what_the_python_tests_pass():
    """_quick_pass yields, in order, exactly the candidates the quick tests written in Python pass
    (room for the new corners, new links as clear as the old), and counts every one it tries."""
    from planners.smoothing import _quick_pass, _repair_candidates, _unit_peak_table

    g, ctx, pts, caps, bad = _serpentine_case()
    assert bad
    cfg, cl = ctx.config, ctx.clear
    grid_a, peak = _unit_peak_table(tuple(cfg.handle_ratios), cfg.curve_samples)
    da = float(grid_a[1] - grid_a[0])
    for i in bad:
        cand = _repair_candidates(ctx, pts, caps, i)
        assert len(cand.a) > 10 and np.all(np.diff(cand.length) >= 0)
        want = []
        for j in range(len(cand.a)):
            a, b, mid = int(cand.a[j]), int(cand.b[j]), cand.mid[j, : cand.nm[j]]
            lo, hi, k0 = a - 1, a + len(mid), max(0, a - 3)
            local = np.vstack([pts[k0:a], mid, pts[b + 1 : b + 4]])
            local_caps = np.concatenate([caps[k0:a], np.full(len(mid), np.inf), caps[b + 1 : b + 4]])
            n_new = len(pts) - (b - a + 1) + len(mid)
            if not ctx.room_ok(local, local_caps, [k - k0 for k in range(max(1, lo), min(hi + 1, n_new - 1))]):
                continue
            old = float(cl.links_min(pts[lo : b + 1], pts[lo + 1 : b + 2], ctx.step).min())
            link = cl.links_min(local[lo - k0 : hi - k0], local[lo - k0 + 1 : hi - k0 + 1], ctx.step)
            if link.min() >= max(ctx.r_fp, min(ctx.target, old)):
                want.append(j)
        got, j, checks = [], 0, 0
        while True:
            j, checks = _quick_pass(pts, caps, cand.a, cand.b, cand.mid, cand.nm, j, checks, 10**9, peak, da,
                                    ctx.k_max, cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, ctx.step, ctx.r_fp,
                                    ctx.target)
            if j < 0:
                break
            got.append(j)
            j += 1
        assert got == want and checks == len(cand.a)
        assert 0 < len(want) < len(cand.a)  # the tests decide both ways here
        # the budget: it stops after max_checks candidates, however many pass
        j, checks = _quick_pass(pts, caps, cand.a, cand.b, cand.mid, cand.nm, 0, 0, 3, peak, da, ctx.k_max,
                                cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, ctx.step, ctx.r_fp, ctx.target)
        assert (j, checks) == ((want[0], want[0] + 1) if want[0] < 3 else (-1, 4))


def test_repair_candidates_are_the_polylines_shortest_first():
    """Each candidate's length is its new polyline's length (to rounding), and they come sorted."""
    from planners.smoothing import _repair_candidates

    g, ctx, pts, caps, bad = _serpentine_case()
    cand = _repair_candidates(ctx, pts, caps, bad[0])
    assert set(cand.nm.tolist()) == {1, 2}
    for j in range(0, len(cand.a), 7):
        a, b, mid = int(cand.a[j]), int(cand.b[j]), cand.mid[j, : cand.nm[j]]
        new = np.vstack([pts[:a], mid, pts[b + 1 :]])
        assert cand.length[j] == pytest.approx(np.hypot(*np.diff(new, axis=0).T).sum(), abs=1e-9)
    assert np.all(np.diff(cand.length) >= 0)


def test_compiled_turning_point_removal_equals_the_reference():
    """remove_redundant_turning_points (compiled) gives the reference's anchors bit for bit on
    A* paths through random clutter (tight places relax the level) and on raw zig-zags."""
    from planners.astar import AStarConfig, PlanningError, astar
    from planners.smoothing import _remove_redundant_turning_points_reference

    rng = np.random.default_rng(11)
    cfg = SmoothingConfig()
    n_removed = n_kept = 0
    for _ in range(25):
        boxes = []
        for _ in range(int(rng.integers(2, 9))):
            x, y = rng.uniform(1.0, 11.0), rng.uniform(1.0, 7.0)
            boxes.append(box(x, y, x + rng.uniform(0.2, 2.5), y + rng.uniform(0.2, 2.5)))
        g = OccupancyGrid.from_polygons(boxes, (0, 0, 12, 8), 0.1)
        start, goal = (0.6, rng.uniform(0.6, 7.4)), (11.4, rng.uniform(0.6, 7.4))
        for method in ("improved", "traditional"):
            try:
                xy = astar(g, start, goal, AStarConfig(method=method), V).xy_m
            except PlanningError:
                continue
            for raw in (xy, xy + rng.normal(scale=0.02, size=xy.shape)):  # on and off the cell centres
                got = remove_redundant_turning_points(g, raw, V, cfg)
                want = _remove_redundant_turning_points_reference(g, raw, V, cfg)
                assert got.shape == want.shape and np.array_equal(got, want)
                n_removed += len(raw) - len(got)
                n_kept += len(got) > 2
    assert n_removed > 0 and n_kept > 0


def test_compiled_sampling_equals_the_reference():
    """_sample (compiled) gives _sample_reference's samples bit for bit: straight runs, curves of
    every handle ratio, kept sharp vertices (zero spread) and corners that end on the goal."""
    from planners.smoothing import _Ctx, _drop_collinear, _sample, _sample_reference

    g = OccupancyGrid.from_polygons([box(4.0, 3.0, 6.0, 5.0)], (0, 0, 12, 8), 0.1)
    rng = np.random.default_rng(5)
    n_curves = n_sharp = 0
    for trial in range(60):
        n = int(rng.integers(2, 7))
        pts = np.cumsum(rng.uniform(-2.5, 2.5, size=(n, 2)), axis=0) + (6.0, 4.0)
        pts = np.clip(pts, 0.5, [11.5, 7.5])
        if trial % 3 == 0:
            pts = np.round(pts, 1)
        pts, caps = _drop_collinear(pts, np.full(len(pts), np.inf))
        if len(pts) < 2 or np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-6):
            continue
        cfg = SmoothingConfig(sample_spacing_m=float(rng.choice([0.05, 0.1, 0.37])))
        ctx = _Ctx(g, V, cfg)
        corners = ctx.corners(pts, caps, range(1, len(pts) - 1))
        listed = [corners.get(i) for i in range(len(pts))]
        if trial % 4 == 1 and len(pts) > 2:
            listed[1] = None  # a vertex without a corner
        got, want = _sample(pts, listed, cfg.sample_spacing_m), _sample_reference(pts, listed, cfg.sample_spacing_m)
        for f in ("x_m", "y_m", "heading_rad", "curvature_per_m", "s_m"):
            assert np.array_equal(getattr(got, f), getattr(want, f)), f
        n_curves += sum(c is not None and np.isfinite(c.peak_k) for c in listed)
        n_sharp += sum(c is not None and not np.isfinite(c.peak_k) for c in listed)
    assert n_curves > 20 and n_sharp > 0


def test_compiled_turning_points_and_straight_vertices_equal_numpy():
    """turning_point_indices and _drop_collinear (compiled masks) against their numpy formulas on
    grid paths (exact steps, repeated points) and on jittered polylines."""
    from planners.smoothing import _drop_collinear

    rng = np.random.default_rng(2)
    n_turns = n_dropped = 0
    for trial in range(300):
        n = int(rng.integers(3, 40))
        steps = rng.integers(-1, 2, size=(n - 1, 2)) * 0.1
        if trial % 3 == 0:
            steps = steps + rng.normal(scale=1e-10 if trial % 2 else 1e-3, size=steps.shape)
        xy = np.vstack([[1.05, 2.05], 1.05 + np.cumsum(steps, axis=0)])
        d = np.diff(xy, axis=0)
        nn = np.hypot(d[:, 0], d[:, 1])[:, None]
        u = np.divide(d, nn, out=np.zeros_like(d), where=nn > 0)
        want = np.flatnonzero(np.abs(np.diff(u, axis=0)).sum(axis=1) > 1e-9) + 1
        got = turning_point_indices(xy)
        assert np.array_equal(got, want)
        n_turns += len(got)
        pts = xy[np.r_[True, nn[:, 0] > 1e-9]]  # as smooth_corners passes them: no repeated points
        if len(pts) < 3:
            continue
        caps = rng.uniform(0.5, 2.0, len(pts))
        d = np.diff(pts, axis=0)
        u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
        cross = u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0]
        straight = np.r_[False, (np.abs(cross) < 1e-9) & (np.sum(u[:-1] * u[1:], axis=1) > 0), False]
        got_p, got_c = _drop_collinear(pts, caps)
        assert np.array_equal(got_p, pts[~straight]) and np.array_equal(got_c, caps[~straight])
        n_dropped += int(straight.sum())
    assert n_turns > 100 and n_dropped > 100


def test_corners_chosen_at_once_equal_the_one_by_one_choice():
    """_Ctx.corners (all corners in one compiled call) chooses as _choose_corner does corner by
    corner: the same control polygon, peak curvature and verdict, reversals and blocked corners
    (the sharp vertex kept) included; _Ctx.all_feasible (stopping at the first infeasible corner)
    answers as the full set of corners does."""
    from planners.smoothing import _choose_corner, _Ctx, _drop_collinear

    g = OccupancyGrid.from_polygons([box(4.0, 3.0, 6.0, 5.0), box(8.0, 1.0, 8.6, 6.0)], (0, 0, 12, 8), 0.1)
    cfg = SmoothingConfig()
    ctx = _Ctx(g, V, cfg)
    rng = np.random.default_rng(9)
    kinds = {"feasible": 0, "infeasible": 0, "sharp": 0}
    verdicts = set()
    for trial in range(80):
        n = int(rng.integers(3, 7))
        pts = np.clip(np.cumsum(rng.uniform(-3.0, 3.0, size=(n, 2)), axis=0) + (6.0, 4.0), 0.4, [11.6, 7.6])
        if trial % 5 == 0:  # a reversal
            pts[2] = pts[0] + (pts[1] - pts[0]) * 0.3
        pts, caps = _drop_collinear(pts, np.where(rng.random(len(pts)) < 0.2, 0.8, np.inf))
        if len(pts) < 3 or np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-3):
            continue
        got = ctx.corners(pts, caps, range(1, len(pts) - 1))
        u, d_max, need = ctx.geometry(pts, caps)
        link = ctx.clear.links_min(pts[:-1], pts[1:], ctx.step)
        for i, c in got.items():
            ref = min(ctx.target, link[i - 1], link[i])
            want = _choose_corner(ctx.clear, pts[i], u[i - 1], u[i], d_max[i], ref, ctx.k_max, V, cfg, need[i])
            assert np.array_equal(c.ctrl, want.ctrl) and c.peak_k == want.peak_k and c.feasible == want.feasible
            kinds["sharp" if not np.isfinite(c.peak_k) else "feasible" if c.feasible else "infeasible"] += 1
        # the repair's test: every corner feasible but the tolerated ones, decided as soon as one is not
        which = list(range(1, len(pts) - 1))
        for tolerated in (set(), {which[0]}, {which[-1]}, set(which)):
            want = all(c.feasible or i in tolerated for i, c in got.items())
            assert ctx.all_feasible(pts, caps, which, tolerated) == want
            verdicts.add(want)
    assert all(v > 0 for v in kinds.values()), kinds
    assert verdicts == {True, False}


def test_compiled_interp_and_geometry_equal_numpy():
    """_interp is np.interp on the peak table (inside, on its knots, beyond both ends) and
    _geometry_kernel is _Ctx.geometry, bit for bit, on random polylines with capped vertices."""
    from planners.smoothing import _Ctx, _geometry_kernel, _interp, _unit_peak_table

    cfg = SmoothingConfig()
    grid_a, peak = _unit_peak_table(tuple(cfg.handle_ratios), cfg.curve_samples)
    rng = np.random.default_rng(8)
    x = np.r_[rng.uniform(-0.1, math.pi + 0.1, 3000), grid_a[::97], 0.0, math.pi, grid_a[-1]]
    assert np.array_equal([_interp(v, grid_a, peak) for v in x], np.interp(x, grid_a, peak))
    ctx = _Ctx(OccupancyGrid.from_polygons([], (0, 0, 10, 10), 0.1), V, cfg)
    for _ in range(200):
        pts = np.cumsum(rng.normal(size=(int(rng.integers(2, 9)), 2)) * rng.choice([0.2, 1.0, 4.0]), axis=0)
        if rng.random() < 0.5:
            pts = np.round(pts, 1)
        if np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-6):
            continue
        caps = np.where(rng.random(len(pts)) < 0.3, rng.uniform(0.1, 2.0, len(pts)), np.inf)
        for got, want in zip(_geometry_kernel(pts, caps, grid_a, peak, ctx.k_max), ctx.geometry(pts, caps),
                             strict=True):
            assert np.array_equal(got, want)


def test_the_quick_tests_with_the_repairs_cache_pass_what_they_pass_without():
    """(ours) _repair keeps the old links' clearance from one _quick_pass_into call to the next for
    one pts: the same candidates pass, in the same order, with the same counts, as with a fresh
    cache each call (_quick_pass)."""
    from planners.smoothing import _quick_pass, _quick_pass_into, _repair_candidates, _unit_peak_table

    g, ctx, pts, caps, bad = _serpentine_case()
    cfg, cl = ctx.config, ctx.clear
    grid_a, peak = _unit_peak_table(tuple(cfg.handle_ratios), cfg.curve_samples)
    da = float(grid_a[1] - grid_a[0])
    args = (peak, da, ctx.k_max, cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, ctx.step, ctx.r_fp, ctx.target)
    for i in bad:
        cand = _repair_candidates(ctx, pts, caps, i)
        old_link = np.full(len(pts) - 1, np.nan)
        for budget in (10**9, 40):
            j = k = checks = checks2 = 0
            while True:
                j, checks = _quick_pass(pts, caps, cand.a, cand.b, cand.mid, cand.nm, j, checks, budget, *args)
                k, checks2 = _quick_pass_into(pts, caps, cand.a, cand.b, cand.mid, cand.nm, k, checks2, budget, *args,
                                              old_link)
                assert (j, checks) == (k, checks2)
                if j < 0:
                    break
                j, k = j + 1, k + 1
        filled = ~np.isnan(old_link)
        assert filled.any()
        assert np.array_equal(old_link[filled], cl.links_min(pts[:-1], pts[1:], ctx.step)[filled])


def test_a_contexts_memo_of_corners_chooses_as_a_fresh_context(monkeypatch):
    """(ours) _Ctx remembers the corners it chose (by their inputs' bits): asking again, for the
    same, moved or other vertices, in any order, stopping early or not, answers as a fresh context
    does, with a memo of the default size, of 2 (full at once) and of 0; and smooth() gives the same
    path with a memo of 1 as with the default on the U-turns a repair works on."""
    import planners.smoothing as sm
    from planners.smoothing import _Ctx, _drop_collinear

    g = OccupancyGrid.from_polygons([box(4.0, 3.0, 6.0, 5.0), box(8.0, 1.0, 8.6, 6.0)], (0, 0, 12, 8), 0.1)
    cfg = SmoothingConfig()
    rng = np.random.default_rng(3)
    polylines = []
    while len(polylines) < 25:
        n = int(rng.integers(3, 7))
        pts = np.clip(np.cumsum(rng.uniform(-3.0, 3.0, size=(n, 2)), axis=0) + (6.0, 4.0), 0.4, [11.6, 7.6])
        pts, caps = _drop_collinear(pts, np.full(len(pts), np.inf))
        if len(pts) >= 3 and not np.any(np.hypot(*np.diff(pts, axis=0).T) < 1e-3):
            polylines.append((pts, caps))
    for size in (sm._MEMO_SIZE, 2, 0):
        monkeypatch.setattr(sm, "_MEMO_SIZE", size)
        ctx = _Ctx(g, V, cfg)
        for _ in range(3):
            for q in rng.permutation(len(polylines)):
                pts, caps = polylines[q]
                if rng.random() < 0.3:  # one vertex moved a little: some corners the same, some not
                    pts = pts.copy()
                    pts[int(rng.integers(0, len(pts)))] += rng.uniform(-0.05, 0.05, 2)
                which = list(range(1, len(pts) - 1))
                fresh = _Ctx(g, V, cfg)
                got, want = ctx.corners(pts, caps, which), fresh.corners(pts, caps, which)
                for i in which:
                    assert np.array_equal(got[i].ctrl, want[i].ctrl) and got[i].peak_k == want[i].peak_k
                    assert got[i].feasible == want[i].feasible
                for tolerated in (set(), {which[0]}):
                    assert ctx.all_feasible(pts, caps, which, tolerated) == _Ctx(g, V, cfg).all_feasible(
                        pts, caps, which, tolerated)
        assert int(ctx._memo[4][0]) <= size
    monkeypatch.setattr(sm, "_MEMO_SIZE", 512)
    from planners.astar import AStarConfig, astar

    g, ctx, pts, caps, bad = _serpentine_case()
    raw = astar(g, (16.0, 0.8), (16.0, 3.4), AStarConfig()).xy_m
    want = [smooth(g, xy, V) for xy in (raw, pts)]
    monkeypatch.setattr(sm, "_MEMO_SIZE", 1)
    for w, xy in zip(want, (raw, pts), strict=True):
        got = smooth(g, xy, V)
        assert np.array_equal(got.path.xy, w.path.xy) and np.array_equal(got.path.heading_rad, w.path.heading_rad)
        assert got.infeasible_corners == w.infeasible_corners


def test_compiled_repair_tries_answer_as_the_python_loop():
    """(ours) _Ctx.try_repairs (the quick tests and the corners of each candidate in one compiled
    call) answers as try_repairs_reference (the Python loop over the compiled quick tests and
    all_feasible): the same candidate, checks and evaluations, for every infeasible vertex of the
    house's U-turn, with ample and with tight budgets, tolerated corners (infeasible before) included."""
    from dataclasses import replace

    from planners.smoothing import _Ctx, _repair_candidates

    g, ctx0, pts, caps, bad = _serpentine_case()
    assert bad
    corners = ctx0.corners(pts, caps, range(1, len(pts) - 1))
    seen = set()
    base = SmoothingConfig()
    for cfg in (base, replace(base, repair_max_checks=5), replace(base, repair_max_evaluations=1),
                replace(base, repair_max_total_evaluations=2)):
        for was_bad in ({k: not c.feasible for k, c in corners.items()}, {k: True for k in corners}):
            flags = np.zeros(len(pts), dtype=np.bool_)
            for k, v in was_bad.items():
                flags[k] = v
            for i in bad:
                cand = _repair_candidates(ctx0, pts, caps, i)
                for checks, evals in ((0, 0), (3, 1)):
                    got = _Ctx(g, V, cfg).try_repairs(pts, caps, cand, flags, checks, evals)
                    want = _Ctx(g, V, cfg).try_repairs_reference(pts, caps, cand, flags, checks, evals)
                    assert got == want
                    seen.add(got[0] >= 0)
    assert seen == {True, False}


def test_the_corner_kernel_chooses_as_its_reference():
    """(ours) _corner_kernel (peaks computed as the candidates' lower bounds call for them; after a
    blocked one, the next checked before their peaks) chooses the candidate _corner_kernel_reference
    (all peaks, sorted, checked in order) chooses, with the same peak, on random corners near
    obstacles: clear, blocked and partly blocked ones, ties of peak among them (the same candidate
    twice)."""
    from planners.smoothing import (
        _Clearance,
        _corner_candidates,
        _corner_kernel,
        _corner_kernel_reference,
        _corner_samples,
    )

    g = OccupancyGrid.from_polygons([box(4.0, 3.0, 6.0, 5.0), box(8.0, 1.0, 8.6, 6.0), box(1.0, 6.0, 3.0, 6.4)],
                                    (0, 0, 12, 8), 0.1)
    cl, cfg = _Clearance(g), SmoothingConfig()
    tau, t_in, t_out, offsets, radius = _corner_samples(V, cfg)
    rng = np.random.default_rng(5)
    outcomes: dict[str, int] = {}
    for trial in range(400):
        b = rng.uniform((0.5, 0.5), (11.5, 7.5))
        a1, a2 = rng.uniform(0, 2 * np.pi, 2)
        u1, u2 = np.array([np.cos(a1), np.sin(a1)]), np.array([np.cos(a2), np.sin(a2)])
        ctrl, _ = _corner_candidates(b, u1, u2, float(rng.uniform(0.2, 4.0)), cfg, float(rng.uniform(0.0, 6.0)))
        if trial % 7 == 0:  # duplicated candidates: ties of peak, decided by index
            ctrl = np.ascontiguousarray(np.concatenate([ctrl, ctrl[::-1]]))
        ref = float(rng.uniform(0.3, 0.6))
        p_ref, p_new = np.full(len(ctrl), -1.0), np.full(len(ctrl), -1.0)
        want = _corner_kernel_reference(cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, ctrl, tau, t_in, t_out, u1, u2,
                                        offsets, radius, ref, p_ref)
        got = _corner_kernel(cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, ctrl, tau, t_in, t_out, u1, u2, offsets,
                             radius, ref, p_new)
        assert got == want
        if want >= 0:
            assert p_new[got] == p_ref[want]
        seen = p_new >= 0
        assert np.array_equal(p_new[seen], p_ref[seen])  # the peaks it computed are the reference's
        outcome = "none" if want < 0 else "first" if want == int(np.argmin(p_ref)) else "later"
        outcomes[outcome] = outcomes.get(outcome, 0) + 1
    assert set(outcomes) == {"none", "first", "later"} and min(outcomes.values()) >= 10, outcomes


def test_compiled_repair_candidates_equal_the_reference():
    """(ours) _repair_candidates (one compiled call over every window) gives the reference's
    candidates bit for bit: the same options in the same order, lengths, windows and vertex counts,
    on random polylines (U-turns, jogs, near-straight runs, capped vertices, a kept start heading)
    with the default and other window, step and reach settings; every kind of option occurs."""
    from dataclasses import replace

    from planners.smoothing import _Ctx, _repair_candidates, _repair_candidates_reference

    g = OccupancyGrid.from_polygons([box(4.0, 3.0, 6.0, 5.0)], (0, 0, 12, 8), 0.1)
    rng = np.random.default_rng(5)
    base = SmoothingConfig()
    configs = [base, replace(base, repair_max_window=2), replace(base, repair_max_window=6),
               replace(base, uturn_step_m=0.15, uturn_reach_m=1.3)]
    kinds: set = set()
    n_cases = 0
    for trial in range(300):
        n = int(rng.integers(3, 12))
        shape = trial % 3
        if shape == 0:  # a random walk on a 0.1 m lattice
            xy = np.round(np.cumsum(rng.normal(size=(n, 2)) * rng.uniform(0.3, 3.0), axis=0), 1)
        elif shape == 1:  # serpentine-like: long runs joined by short turns
            ys = np.repeat(np.arange(n // 2 + 1) * rng.uniform(1.0, 3.0), 2)[:n]
            xs = np.where((np.arange(n) // 2 + np.arange(n)) % 2 == 0, 0.0, rng.uniform(3, 12))
            xy = np.column_stack([xs, ys]) + rng.normal(size=(n, 2)) * 0.05
        else:  # nearly straight with small jogs
            xy = np.column_stack([np.arange(n) * rng.uniform(0.5, 2.0), rng.normal(size=n) * 0.2])
        if np.any(np.hypot(*np.diff(xy, axis=0).T) < 1e-6):
            continue
        caps = np.where(rng.random(n) < 0.15, rng.uniform(0.1, 3.0, n), np.inf)
        cfg = configs[trial % len(configs)]
        ctx = _Ctx(g, V, cfg)
        ctx.keep_start_heading = bool(rng.random() < 0.3)
        for i in range(1, n - 1):
            got = _repair_candidates(ctx, xy, caps, i)
            want = _repair_candidates_reference(ctx, xy, caps, i)
            for f in ("length", "a", "b", "mid", "nm"):
                x, y = getattr(got, f), getattr(want, f)
                assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), (trial, i, f)
            n_cases += 1
            kinds |= {(shape, int(k)) for k in got.nm} if len(got.a) else {"none"}
    # single vertices everywhere; pairs: U-turns on the serpentines, jogs on the near-straight runs
    assert n_cases > 500 and {(0, 1), (1, 1), (1, 2), (2, 1), (2, 2), "none"} <= kinds
    # the house's U-turn: the case the smoothing repairs
    g2, ctx2, pts, caps2, bad = _serpentine_case()
    for i in bad:
        got, want = _repair_candidates(ctx2, pts, caps2, i), _repair_candidates_reference(ctx2, pts, caps2, i)
        assert all(np.array_equal(getattr(got, f), getattr(want, f)) for f in ("length", "a", "b", "mid", "nm"))


def test_compiled_sum_and_arange_are_numpys():
    """(ours) the candidates kernel's sums and ranges are numpy's bit for bit: ``x[lo:hi].sum()``
    (pairwise: short runs, blocks of 8, halves above 128) and ``np.arange`` of floats."""
    from planners.smoothing import _np_arange, _np_sum

    rng = np.random.default_rng(2)
    for _ in range(3000):
        n = int(rng.choice([rng.integers(0, 20), rng.integers(0, 2000)]))
        x = rng.normal(size=n + 4) * rng.choice([1.0, 1e3, 1e-3])
        lo = int(rng.integers(0, 4))
        assert _np_sum(x, lo, lo + n) == x[lo : lo + n].sum()
        start = rng.uniform(-5, 5)
        stop = start + rng.uniform(-1, 6)
        step = float(rng.choice([0.2, 0.1, rng.uniform(0.05, 1.0)]))
        want = np.arange(start, stop, step)
        got = _np_arange(start, stop, step)
        assert got.shape == want.shape and np.array_equal(got, want)


def test_link_clear_answers_as_link_min():
    """(ours) _link_clear (every eighth sample first, given up at the first below) says whether
    _link_min's least clearance reaches the threshold, on links near and through obstacles."""
    from planners.smoothing import _Clearance, _link_clear, _link_min

    g = OccupancyGrid.from_polygons([box(4.0, 3.0, 6.0, 5.0), box(8.0, 1.0, 8.6, 6.0)], (0, 0, 12, 8), 0.1)
    cl = _Clearance(g)
    rng = np.random.default_rng(4)
    both = set()
    for _ in range(2000):
        a, b = rng.uniform((0, 0), (12, 8)), rng.uniform((0, 0), (12, 8))
        step = float(rng.choice([0.05, 0.1, 0.37]))
        m = _link_min(cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, a[0], a[1], b[0], b[1], step)
        for need in (m, np.nextafter(m, np.inf), rng.uniform(0.0, 1.5)):
            got = _link_clear(cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, a[0], a[1], b[0], b[1], step, need)
            assert got == (m >= need)
            both.add(got)
    assert both == {True, False}
