"""Lattice planner (Algorithm 1, Eq. 15-18): sampling, collision check, cost, closed-loop behaviour.

Closed-loop runs move the cart along the chosen trajectory each 10 Hz cycle (perfect tracking) at a
speed that follows the planner's limit (point mass, service/emergency deceleration, 0.5 m/s^2 up),
and check the true footprint (a shapely rectangle) against the true obstacles.
"""

import math

import numpy as np
import pytest
from shapely.affinity import rotate, translate
from shapely.geometry import Point, box

from planners.grid import OccupancyGrid
from planners.lattice import LatticeConfig, LatticePlanner
from planners.speed import SpeedReason, longitudinal_gaps
from planners.types import CartState, Path, PerceivedObject, VehicleGeometry

GEO = VehicleGeometry()
CRUISE = 4.0 / 3.6
DT = 0.1


def footprint(x, y, h):
    body = box(-GEO.rear_overhang_m, -GEO.half_width_m, GEO.front_from_rear_axle_m, GEO.half_width_m)
    return translate(rotate(body, h, origin=(0, 0), use_radians=True), x, y)


def straight_ref(y, x0=0.0, x1=40.0):
    n = int(round((x1 - x0) / 0.1)) + 1
    return Path.from_xy(np.column_stack([np.linspace(x0, x1, n), np.full(n, y)]))


def headland():
    """A 4 m wide headland along x: walls at y < 0 and y > 4 (ours: the default house's)."""
    walls = [box(-1, -1, 41, 0), box(-1, 4, 41, 5)]
    return walls, (-1.0, -1.0, 41.0, 5.0)


def aisle():
    """A 1.6 m aisle between two beds 1.0 m wide, along x (the default house's cross-section)."""
    beds = [box(0, -1.0, 40, 0.0), box(0, 1.6, 40, 2.6)]
    return beds, (0.0, -1.0, 40.0, 2.6)


def drive(planner, ref, grid, objects_at, state, t_end):
    """Closed loop at 10 Hz; returns the per-cycle records."""
    rec = []
    t = 0.0
    while t < t_end - 1e-9:
        objs = objects_at(t)
        plan = planner.plan(state, ref, objs, grid)
        lim = plan.speed
        v = state.speed_mps
        v_new = float(np.clip(lim.limit_mps, v - lim.decel_mps2 * DT, v + GEO.max_accel_mps2 * DT))
        rec.append({"t": t, "state": state, "plan": plan, "objs": objs, "v_new": v_new})
        traj = plan.trajectory
        if traj is None:
            break
        d = 0.5 * (v + v_new) * DT
        s = min(d, traj.length_m)
        x = float(np.interp(s, traj.s_m, traj.x_m))
        y = float(np.interp(s, traj.s_m, traj.y_m))
        h = float(np.interp(s, traj.s_m, np.unwrap(traj.heading_rad)))
        k = float(np.interp(s, traj.s_m, traj.curvature_per_m))
        state = CartState(x, y, h, max(v_new, 0.0), math.atan(k * GEO.wheelbase_m))
        t += DT
    return rec


@pytest.mark.parametrize("as_perceived", [False, True], ids=["in-grid", "perceived"])
def test_static_obstacle_in_a_wide_headland_is_passed_with_the_footprint_clear(as_perceived):
    walls, bounds = headland()
    tray = box(11.75, 1.75, 12.25, 2.25)  # 0.5 m tray on the reference
    grid = OccupancyGrid.from_polygons(walls + ([] if as_perceived else [tray]), bounds, 0.1)
    objs = [PerceivedObject(x_m=12.0, y_m=2.0, length_m=0.5, width_m=0.5, kind="clutter")] if as_perceived else []
    ref = straight_ref(2.0, 0.0, 30.0)
    planner = LatticePlanner()
    rec = drive(planner, ref, grid, lambda t: objs, CartState(2.0, 2.0, 0.0, CRUISE), 45.0)
    states = [r["state"] for r in rec]
    assert states[-1].x_m > 25.0  # it got past
    for st in states:
        fp = footprint(st.x_m, st.y_m, st.heading_rad)
        assert not fp.intersects(tray)
        assert all(not fp.intersects(w) for w in walls)
    min_dist = min(footprint(s.x_m, s.y_m, s.heading_rad).distance(tray) for s in states)
    assert min_dist > 0.05
    assert abs(states[-1].y_m - 2.0) < 0.15  # back on the reference
    assert all(r["plan"].feasible for r in rec if r["plan"].trajectory is not None)
    assert rec[-1]["plan"].speed.reason is SpeedReason.END and rec[-1]["state"].speed_mps < 0.1
    assert any(r["plan"].speed.reason is SpeedReason.AVOIDING for r in rec)
    # the candidates passed on to plotting: 7 offsets x 3 horizons, costs finite only where feasible
    cands = rec[0]["plan"].candidates
    assert len(cands) == 21
    assert np.all(np.isfinite(cands.cost) == cands.feasible)


@pytest.mark.parametrize("person_y", [0.8, 0.35], ids=["centre", "near-bed"])
def test_blocked_aisle_stops_rather_than_squeezing_past(person_y):
    beds, bounds = aisle()
    grid = OccupancyGrid.from_polygons(beds, bounds, 0.1)
    ref = straight_ref(0.8)
    who = PerceivedObject(x_m=10.0, y_m=person_y, length_m=0.6, width_m=0.6, radius_m=0.3)
    planner = LatticePlanner()
    rec = drive(planner, ref, grid, lambda t: [who], CartState(2.0, 0.8, 0.0, CRUISE), 15.0)
    last = rec[-1]
    assert last["state"].speed_mps == 0.0
    assert not last["plan"].feasible and "collides" in last["plan"].infeasible_reason
    disc = Point(who.x_m, who.y_m).buffer(0.3)
    for r in rec:
        st = r["state"]
        fp = footprint(st.x_m, st.y_m, st.heading_rad)
        assert all(not fp.intersects(b) for b in beds)
        assert fp.distance(disc) >= 1.2 - 1e-6 or st.speed_mps == 0.0
    gap = longitudinal_gaps(Path.from_xy(np.array([[last["state"].x_m, 0.8], [last["state"].x_m + 10, 0.8]])),
                            [who], GEO).gap_m[0]
    assert 1.2 <= gap <= 1.6
    assert abs(last["state"].y_m - 0.8) < 0.1  # it did not edge toward the gap
    # with the way blocked it slows from the 2 m threshold or earlier (the scenarios' criterion). On
    # the grid without rounding noise (issue 14) the aisle is a cell wider, and with the person by the
    # bed the short candidates, which end before the person, first see a lane beside them: the cart
    # takes the cautious speed for a few cycles from 6.7 m, and stops at the margin all the same
    onset = next(r for r in rec if r["v_new"] < r["state"].speed_mps - 1e-9)
    x = onset["state"].x_m
    onset_gap = longitudinal_gaps(Path.from_xy(np.array([[x, 0.8], [x + 10, 0.8]])), [who], GEO).gap_m[0]
    if person_y == 0.8:
        assert onset_gap == pytest.approx(2.0, abs=0.2)
    else:
        assert onset_gap >= 1.8
    assert last["plan"].speed.reason in (SpeedReason.STOP, SpeedReason.EMERGENCY)


def test_sampling_follows_algorithm_1():
    cfg = LatticeConfig(lane_width_m=1.6, offset_vehicle_width_m=0.85)  # the literal reading
    planner = LatticePlanner(cfg)
    ref = straight_ref(0.8)
    plan = planner.plan(CartState(2.0, 0.8, 0.0, CRUISE), ref, [], None)
    c = plan.candidates
    d_h = min(max(CRUISE * cfg.horizon_time_s, cfg.min_horizon_m), cfg.max_horizon_m)
    assert plan.horizon_m == pytest.approx(d_h)
    np.testing.assert_allclose(np.unique(np.round(c.horizons_m, 9)), d_h * np.array(cfg.horizon_factors))
    j = np.arange(7)
    delta = -(1.6 - 0.85) / 2 + (1.6 - 0.85) * j / 6
    np.testing.assert_allclose(c.offsets_m[:7], delta)
    # end poses: centre shifted by delta along (-sin phi, cos phi), heading and curvature of the reference
    np.testing.assert_allclose(c.end_states[:7, 1], 0.8 + delta)
    np.testing.assert_allclose(c.end_states[:7, 0], 2.0 + d_h)
    np.testing.assert_allclose(c.end_states[:, 2], 0.0, atol=1e-12)
    assert c.converged.all()
    # on a clear straight road the reference itself is chosen, at cruise
    assert plan.feasible and plan.lateral_offset_m == 0.0
    assert plan.speed.reason is SpeedReason.CRUISE and plan.speed_limit_mps == pytest.approx(CRUISE)
    traj = plan.trajectory
    assert (traj.x_m[0], traj.y_m[0]) == pytest.approx((2.0, 0.8))
    assert np.abs(traj.y_m - 0.8).max() < 1e-6


def test_end_curvature_on_a_curved_reference_and_the_bound():
    r0 = 6.0
    th = np.linspace(0, np.pi / 2, 400)
    ref = Path.from_xy(np.column_stack([r0 * np.sin(th), r0 * (1 - np.cos(th))]))
    planner = LatticePlanner(LatticeConfig(lane_width_m=2.0))
    plan = planner.plan(CartState(0.0, 0.0, 0.0, CRUISE, math.atan(GEO.wheelbase_m / r0)), ref, [], None)
    c = plan.candidates
    delta = c.offsets_m
    np.testing.assert_allclose(c.end_states[:, 3], (1 / r0) / (1 - delta / r0), rtol=2e-2)
    ok = c.valid
    assert ok.sum() >= 7
    bound = min(1 / r0 + 1 / 8, GEO.max_curvature_per_m)
    assert np.all(c.spirals.max_abs_curvature_per_m[ok] <= bound + 1e-3)
    assert plan.speed.reason is SpeedReason.CRUISE  # a 6 m radius is gentle (threshold 5 m, ours)


def test_safety_cost_is_gaussian_over_candidate_index_and_prediction_is_used():
    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls, bounds, 0.1)
    ref = straight_ref(2.0)
    planner = LatticePlanner()
    st = CartState(2.0, 2.0, 0.0, CRUISE)
    # a person beside the path, walking into it: only the prediction makes the centre collide
    walker = PerceivedObject(x_m=5.2, y_m=0.6, vy_mps=0.6, length_m=0.6, width_m=0.6, radius_m=0.3)
    standing = PerceivedObject(x_m=5.2, y_m=0.6, length_m=0.6, width_m=0.6, radius_m=0.3)
    p_walk = planner.plan(st, ref, [walker], grid)
    planner.reset()
    p_stand = planner.plan(st, ref, [standing], grid)
    centre = 3  # offset 0 of the first horizon
    assert p_walk.candidates.collides_objects[centre]
    assert not p_stand.candidates.collides_objects[centre]
    c = p_walk.candidates
    fd = c.collides[:7].astype(float)
    sig = 2.5
    j = np.arange(7)
    g = np.exp(-((j[:, None] - j[None, :]) ** 2) / (2 * sig**2)) / (math.sqrt(2 * math.pi) * sig)
    raw = g @ fd
    v = c.valid[:7]
    np.testing.assert_allclose(c.cost_safety[:7][v], raw[v] / g.sum(axis=1).max(), atol=1e-12)
    assert np.all(c.cost_safety[:7][~v] == 0.0)
    w = LatticeConfig()
    f = c.feasible
    np.testing.assert_allclose(
        c.cost[f], w.weight_safety * c.cost_safety[f] + w.weight_smoothness * c.cost_smoothness[f]
        + w.weight_offset * c.cost_offset[f])


def test_warm_start_state_and_reset():
    ref = straight_ref(2.0)
    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls, bounds, 0.1)
    planner = LatticePlanner()
    st = CartState(2.0, 2.1, 0.05, CRUISE)
    p1 = planner.plan(st, ref, [], grid)
    p2 = planner.plan(st, ref, [], grid)  # warm
    iters_cold = p1.candidates.spirals.iterations.sum()
    iters_warm = p2.candidates.spirals.iterations.sum()
    assert iters_warm < iters_cold
    np.testing.assert_allclose(p1.trajectory.x_m, p2.trajectory.x_m, atol=1e-3)
    planner.reset()
    p3 = planner.plan(st, ref, [], grid)
    assert p3.candidates.spirals.iterations.sum() == iters_cold


def test_end_of_reference_and_bad_input():
    ref = straight_ref(0.8, 0.0, 5.0)
    planner = LatticePlanner()
    near_end = planner.plan(CartState(3.0, 0.8, 0.0, 0.5), ref, [], None)
    assert near_end.feasible
    assert near_end.speed.limit_mps <= math.sqrt(2 * 1.0 * 2.0) + 1e-9
    done = planner.plan(CartState(4.8, 0.8, 0.0, 0.0), ref, [], None)
    assert done.trajectory is None and done.speed.reason is SpeedReason.END and done.speed.limit_mps == 0.0
    with pytest.raises(ValueError, match="non-finite"):
        planner.plan(CartState(float("nan"), 0.8, 0.0, 0.5), ref, [], None)
    with pytest.raises(ValueError, match="empty"):
        planner.plan(CartState(1.0, 0.8, 0.0, 0.5), None, [], None)
    with pytest.raises(TypeError):
        planner.plan(CartState(1.0, 0.8, 0.0, 0.5), np.zeros((3, 2)), [], None)
    with pytest.raises(ValueError):
        LatticeConfig(n_offsets=0)
    # perception dicts as the env gives them are accepted
    p = planner.plan(CartState(1.0, 0.8, 0.0, 0.5), ref, [{"x_m": 3.0, "y_m": 0.8, "radius_m": 0.3}], None)
    assert not p.feasible


def test_oncoming_person_in_an_aisle_cart_stands_before_the_gap_falls_below_1_2m():
    beds, bounds = aisle()
    grid = OccupancyGrid.from_polygons(beds, bounds, 0.1)
    ref = straight_ref(0.8)

    def walker(t):
        return [PerceivedObject(x_m=16.0 - 1.0 * t, y_m=0.8, vx_mps=-1.0, length_m=0.6, width_m=0.6, radius_m=0.3)]

    rec = drive(LatticePlanner(), ref, grid, walker, CartState(2.0, 0.8, 0.0, CRUISE), 9.0)
    gaps = np.array([r["objs"][0].x_m - 0.3 - (r["state"].x_m + GEO.front_from_rear_axle_m) for r in rec])
    below = np.flatnonzero(gaps < 1.2)
    assert len(below) > 0  # the person does come that close: it is their doing
    assert rec[below[0]]["state"].speed_mps == 0.0
    assert gaps[:below[0]].min() >= 1.2
    # braking began well before the 2 m threshold: the closing speed is in the limit
    onset = next(i for i, r in enumerate(rec) if r["v_new"] < r["state"].speed_mps - 1e-9)
    assert gaps[onset] > 2.0


def test_compiled_collision_check_equals_the_array_reference():
    """planners.collision.candidate_collisions against LatticePlanner._collisions_reference (the
    numpy form it replaced), cycle by cycle through a closed-loop drive past a tray, a standing
    box and a crossing person, with the cart sometimes already inside a margin."""
    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls + [box(11.75, 1.75, 12.25, 2.25)], bounds, 0.1)
    ref = straight_ref(2.0)

    def objects_at(t):
        return [PerceivedObject(x_m=20.0, y_m=1.2, length_m=1.0, width_m=0.5, heading_rad=0.3, kind="clutter"),
                PerceivedObject(x_m=26.0, y_m=-0.5 + 0.8 * t, vy_mps=0.8, radius_m=0.3, length_m=0.6, width_m=0.6)]

    planner = LatticePlanner()
    compared = hits = 0
    for r in drive(planner, ref, grid, objects_at, CartState(2.0, 1.4, 0.1, CRUISE), 25.0):
        c = r["plan"].candidates
        ok = c.converged & c.within_bound
        if not ok.any():
            continue
        args = (c.x_m[ok], c.y_m[ok], c.heading_rad[ok], c.s_m[ok], np.ones(int(ok.sum()), dtype=bool),
                r["state"].speed_mps, r["objs"], grid, (r["state"].x_m, r["state"].y_m))
        got, want = planner._collisions(*args), planner._collisions_reference(*args)
        for g, w in zip(got[:4], want[:4], strict=True):
            np.testing.assert_array_equal(g, w)
        np.testing.assert_array_equal(got[4][0], want[4][0])
        np.testing.assert_array_equal(got[4][1], want[4][1])
        compared += 1
        hits += int(got[0].any() or got[2].any())
    assert compared > 100 and hits > 10  # the drive checks plenty of cycles, colliding candidates among them


def test_compiled_reference_lookup_equals_numpy():
    """LatticePlanner._interp (compiled) against _interp_reference on a curved reference with a
    repeated sample, at arc lengths before, along and past it."""
    t = np.linspace(0.0, 1.5 * np.pi, 200)
    xy = np.column_stack([5 * np.cos(t), 5 * np.sin(t)])
    ref = Path.from_xy(xy)
    planner = LatticePlanner()
    planner._use_reference(ref)
    sq = np.random.default_rng(0).uniform(-2.0, ref.length_m + 2.0, (7, 13))
    for got, want in zip(planner._interp(sq), planner._interp_reference(sq), strict=True):
        assert got.shape == sq.shape
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def _narrow_aisle(width, x0=3.0):
    beds = [box(x0, -1.0, 40, 0.0), box(x0, width, 40, width + 1.0)]
    names = ["bed 'south'", "bed 'north'"]
    return OccupancyGrid.from_polygons(beds, (0.0, -1.0, 40.0, width + 1.0), 0.1, names)


def test_a_narrow_aisle_the_circles_refuse_is_crept_into_on_the_bodys_rectangle():
    """A 0.96 m aisle leaves the 0.85 m body 0.055 m a side: from its mouth the footprint circles
    (radius 0.47 m) on the 0.1 m clearance map reach into the static margin, so every candidate
    "collides" and the cart stood at the mouths of narrow aisles (coverage on generated houses).
    The body's rectangle on the named geometry decides there, and the cart creeps."""
    width = 0.96
    grid = _narrow_aisle(width)
    ref = straight_ref(width / 2)
    state = CartState(1.0, width / 2, 0.0, 0.3, 0.0)
    circles_only = LatticePlanner(LatticeConfig(exact_static_check=False)).plan(state, ref, (), grid)
    assert not circles_only.feasible and circles_only.infeasible_reason.startswith("every candidate collides")
    plan = LatticePlanner().plan(state, ref, (), grid)
    assert plan.feasible, plan.infeasible_reason
    assert plan.speed.reason == SpeedReason.TIGHT and plan.speed.limit_mps == pytest.approx(0.3)
    traj = plan.trajectory
    for x, y, h in zip(traj.x_m, traj.y_m, traj.heading_rad, strict=True):  # the body is clear all along
        assert min(footprint(x, y, h).distance(b) for _, b in grid.named_obstacles) > 0.0
    # a 0.88 m aisle leaves 0.015 m a side, inside the static margin: the rectangle refuses it too
    narrow = LatticePlanner().plan(CartState(1.0, 0.44, 0.0, 0.3, 0.0), straight_ref(0.44), (), _narrow_aisle(0.88))
    assert not narrow.feasible


def test_the_rectangle_check_keeps_the_circles_margin_rule():
    """Contact always counts; the static margin only deeper than where the cart already is."""
    planner = LatticePlanner()
    grid = _narrow_aisle(1.02)
    # from the aisle's centre line, turning into the north bed: contact within the horizon
    X = np.array([[4.0, 4.5, 5.0, 5.5]])
    Y = np.array([[0.51, 0.61, 0.71, 0.81]])
    H = np.array([[0.0, 0.2, 0.2, 0.2]])
    S = np.array([[0.0, 0.51, 1.02, 1.53]])
    hit, first = planner._exact_static(grid, X, Y, H, S)
    assert hit[0] and first[0] == pytest.approx(0.51)
    straight = planner._exact_static(grid, X, np.full_like(Y, 0.51), np.zeros_like(H), S)
    assert not straight[0][0] and math.isinf(straight[1][0])
    # a cart already 0.02 m from the north bed (inside the 0.05 m margin) may stay as near, not nearer
    y0 = 1.02 - 0.02 - GEO.half_width_m
    stay = planner._exact_static(grid, X, np.full_like(Y, y0), np.zeros_like(H), S)
    assert not stay[0][0]
    closer = planner._exact_static(grid, X, np.array([[y0, y0, y0 + 0.04, y0 + 0.04]]), np.zeros_like(H), S)
    assert closer[0][0] and closer[1][0] == pytest.approx(1.02)


def _curved_planner_and_spirals(seed):
    """A planner on a curved reference and a spiral set with some candidates that did not converge."""
    t = np.linspace(0.0, 1.5 * np.pi, 200)
    ref = Path.from_xy(np.column_stack([5 * np.cos(t), 5 * np.sin(t)]))
    planner = LatticePlanner()
    planner._use_reference(ref)
    rng = np.random.default_rng(seed)
    n_h, n_l = 3, LatticeConfig().n_offsets
    s_c = np.sort(rng.uniform(2.0, ref.length_m - 3.0, n_h))
    cx, cy, ch, ck = planner._interp(s_c)
    offsets = rng.uniform(-0.6, 0.6, (n_h, n_l))
    offsets[0, 3] = 0.0
    goals, _ok = planner._end_states_reference(cx, cy, ch, ck, offsets)
    goals[::5, 0] += 40.0  # far loops: some do not converge
    spirals = planner.solver.solve((5.0, -0.3, 1.6, 0.1), goals)
    return planner, ref, rng, spirals, offsets, s_c


def test_compiled_end_states_and_candidate_arrays_equal_numpy():
    """planners.lattice._end_state_kernel and _candidate_kernel against their numpy forms
    (LatticePlanner._end_states_reference, _candidates_reference), bit for bit, with end
    curvatures near the reference's centre of curvature and non-converged spirals."""
    from planners.lattice import _candidate_kernel, _end_state_kernel

    planner, ref, rng, spirals, offsets, s_c = _curved_planner_and_spirals(1)
    cx, cy, ch, ck = rng.uniform(-5, 5, 3), rng.uniform(-5, 5, 3), rng.uniform(-7, 7, 3), np.array([0.1, 2.0, -3.0])
    for got, want in zip(_end_state_kernel(cx, cy, ch, ck, offsets),
                         planner._end_states_reference(cx, cy, ch, ck, offsets), strict=True):
        np.testing.assert_array_equal(got, want)
    assert not _end_state_kernel(cx, cy, ch, ck, offsets)[1].all()  # the curvature test does reject some
    conv = spirals.converged
    assert 0 < conv.sum() < len(conv)
    se = s_c[:, None] + np.linspace(0.0, 2.0, 6)[None, 1:]
    sx, sy, sh, sk = planner._interp(se)
    sk = sk.copy()
    sk[1, 2] = 1.0 / offsets[1, 4]  # 1 - k delta = 0: the extension's curvature is 0 there
    sk[2, 0] = np.inf
    got = _candidate_kernel(spirals.x_m, spirals.y_m, spirals.heading_rad, spirals.curvature_per_m,
                            spirals.s_m, spirals.s_f_m, conv, sx, sy, sh, sk, offsets, se, s_c)
    want = planner._candidates_reference(spirals, conv, sx, sy, sh, sk, offsets, se, s_c)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_array_equal(g, w)
    assert np.isnan(got[0][~conv]).all() and np.isfinite(got[3][conv]).all()


def test_compiled_offset_cost_equals_numpy():
    """planners.lattice._offset_integrand (Ce's trapezoid terms) against
    LatticePlanner._offset_integrand_reference, bit for bit, on a curved and on a straight reference
    frame, with invalid candidates among them."""
    from planners.lattice import _offset_integrand

    planner, ref, rng, spirals, _offsets, _s_c = _curved_planner_and_spirals(2)
    n = len(spirals)
    valid = spirals.converged & (rng.random(n) < 0.8)
    h_of = np.repeat(rng.uniform(1.0, 8.0, 3), n // 3)
    s0 = 3.0
    for straight in (False, True):
        got = _offset_integrand(spirals.x_m, spirals.y_m, spirals.s_m, spirals.s_f_m, valid, h_of, s0, straight,
                                planner._ref_s, planner._ref_table)
        want = planner._offset_integrand_reference(spirals, valid, h_of, s0, straight)
        assert got.shape == (n, 15)
        np.testing.assert_array_equal(got, want)
        assert (got[valid] > 0).any() and (got[~valid] == 0).all()


def test_compiled_clearance_and_turn_samples_equal_numpy():
    """LatticePlanner._clearance (compiled) against _clearance_reference, bit for bit, on and off the
    map and in several shapes; the turn's samples are numpy's linspace."""
    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls + [box(11.75, 1.75, 12.25, 2.25)], bounds, 0.1)
    planner = LatticePlanner()
    rng = np.random.default_rng(4)
    x0, y0, x1, y1 = grid.bounds_m
    for shape in ((7,), (3, 12), (5, 4, 3)):
        x = rng.uniform(x0 - 1.0, x1 + 1.0, shape)
        y = rng.uniform(y0 - 1.0, y1 + 1.0, shape)
        got, want = planner._clearance(grid, x, y), planner._clearance_reference(grid, x, y)
        assert got.shape == shape
        np.testing.assert_array_equal(got, want)
        assert (got == 0).any() and (got > 0.5).any()
    for d in (0.0, 1e-3, 4.0, 10.0 / 3.0, 20.0):
        sq = planner._turn_u * (d / 40.0)
        sq[-1] = d
        np.testing.assert_array_equal(sq, np.linspace(0.0, d, 41))


def test_compiled_projection_sample_equals_numpy():
    """planners.lattice._nearest_sample against LatticePlanner._nearest_sample_reference on a
    U-turn reference (the far leg nearby, heading the other way), windows and ties included."""
    from planners.lattice import _nearest_sample

    t = np.linspace(0.0, np.pi, 60)
    leg = np.linspace(0.0, 10.0, 50)
    xy = np.concatenate([np.column_stack([leg, np.zeros(50)]),
                         np.column_stack([10.0 + 1.5 * np.sin(t[1:]), 1.5 - 1.5 * np.cos(t[1:])]),
                         np.column_stack([leg[::-1][1:], np.full(49, 3.0)])])
    ref = Path.from_xy(xy)
    rng = np.random.default_rng(9)
    flips = 0
    for _ in range(400):
        x, y, h = rng.uniform(-1, 12), rng.uniform(-1, 4), rng.uniform(-np.pi, np.pi)
        lo = int(rng.integers(0, len(ref.x_m) - 2))
        hi = int(rng.integers(lo + 1, len(ref.x_m) + 1))
        got = _nearest_sample(ref.x_m, ref.y_m, ref.heading_rad, x, y, h, lo, hi)
        want = LatticePlanner._nearest_sample_reference(ref, x, y, h, lo, hi)
        assert got[0] == want[0] and got[1] == want[1]
        flips += got[1] >= 4.0
    assert flips > 10  # the heading term decides some
    tie = Path.from_xy(np.array([[0.0, 1.0], [1.0, 0.0], [2.0, 1.0]]))  # equal distances: the first
    assert _nearest_sample(tie.x_m, tie.y_m, tie.heading_rad, 1.0, 1.0, 0.0, 0, 3)[0] == \
        LatticePlanner._nearest_sample_reference(tie, 1.0, 1.0, 0.0, 0, 3)[0]


def test_back_on_line_past_the_objects_the_return_runs_at_the_tasks_speed():
    """0.2 m off the reference on a straight, a candidate back onto it chosen: an object beside or
    ahead keeps the avoiding cap; one behind the rear bumper does not (test layout 7's lateral
    crossing returned 0.2 m at the cautious speed for 10 s)."""
    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls, bounds, 0.1)
    ref = straight_ref(2.0, 0.0, 30.0)
    st = CartState(10.0, 2.2, 0.0, 0.55)
    behind = PerceivedObject(x_m=8.5, y_m=0.9, radius_m=0.3)
    beside = PerceivedObject(x_m=10.5, y_m=0.9, radius_m=0.3)
    for obj, avoiding in ((behind, False), (beside, True)):
        planner = LatticePlanner()
        planner._avoided = True  # it swerved for the object (as the closed loop in test_stack sets it)
        plan = planner.plan(st, ref, [obj], grid)
        assert abs(plan.lateral_offset_m) <= 0.1
        assert (plan.speed.reason is SpeedReason.AVOIDING) == avoiding, (obj, plan.speed)
    # off the line for another reason (a turn's tracking error), or with return_clear_m off: the cap
    for cfg, avoided in ((LatticeConfig(), False), (LatticeConfig(return_clear_m=None), True)):
        planner = LatticePlanner(cfg)
        planner._avoided = avoided
        assert planner.plan(st, ref, [behind], grid).speed.reason is SpeedReason.AVOIDING


def test_compiled_bound_and_costs_equal_numpy():
    """planners.lattice._bound_kernel and _cost_kernel against their numpy forms
    (LatticePlanner._bound_reference, _cost_terms_reference), bit for bit, with invalid and
    infeasible candidates, both normalisations, a straight and a curved reference."""
    from planners.lattice import _bound_kernel, _cost_kernel

    rng = np.random.default_rng(6)
    n_h, n_l = 3, 7
    for trial in range(300):
        rk = rng.normal(0, 0.3, (n_h, 12)) * (trial % 3 != 0)
        qh = rng.normal(0, 1e-3, (n_h, 18)) * (trial % 2) + 0.4
        peak = np.abs(rng.normal(0, 0.4, n_h * n_l))
        peak[rng.random(n_h * n_l) < 0.1] = np.nan
        curv_ok = rng.random((n_h, n_l)) < 0.9
        conv = rng.random(n_h * n_l) < 0.8
        k_start = float(rng.normal(0, 0.3))
        args = (rk, qh, 0.125, 0.886, k_start, curv_ok, peak, conv)
        got, want = _bound_kernel(*args), LatticePlanner._bound_reference(*args)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g, w)
        valid = got[1]
        feasible = valid & (rng.random(n_h * n_l) < 0.7)
        h_of = np.repeat(np.sort(rng.uniform(1, 10, n_h)), n_l)
        cs, cr, ce = rng.random(n_h * n_l), rng.random(n_h * n_l), rng.random(n_h * n_l)
        cr[~conv] = np.nan
        end_k, offsets = rng.normal(0, 0.2, n_h * n_l), rng.uniform(-0.7, 0.7, n_h * n_l)
        for set_max in (False, True):
            targs = (cs, cr, ce, valid, feasible, end_k, offsets, h_of, float(h_of.max()), set_max,
                     2.1, 0.4 * (trial % 4 != 1), 0.6, 0.3, 0.3, 0.4)
            got, want = _cost_kernel(*targs), LatticePlanner._cost_terms_reference(*targs)
            for g, w in zip(got, want, strict=True):
                assert g.tobytes() == w.tobytes()


def test_compiled_turn_horizon_equals_numpy():
    """LatticePlanner._turn_horizon (compiled) against _turn_horizon_reference, exactly, along a
    reference of straights, a U-turn and a corner."""
    t = np.linspace(0.0, np.pi, 60)
    leg = np.linspace(0.0, 10.0, 101)
    xy = np.concatenate([np.column_stack([leg, np.zeros(101)]),
                         np.column_stack([10.0 + 1.5 * np.sin(t[1:]), 1.5 - 1.5 * np.cos(t[1:])]),
                         np.column_stack([leg[::-1][1:], np.full(100, 3.0)]),
                         np.column_stack([np.zeros(30), 3.0 + np.linspace(0.1, 3.0, 30)])])
    ref = Path.from_xy(xy).resample(0.1)
    planner = LatticePlanner()
    planner._use_reference(ref)
    rng = np.random.default_rng(3)
    shorter = 0
    for _ in range(2000):
        s0, d_max = float(rng.uniform(-1.0, ref.length_m + 1.0)), float(rng.choice([rng.uniform(0.0, 20.0), 20.0]))
        got, want = planner._turn_horizon(s0, d_max), planner._turn_horizon_reference(s0, d_max)
        assert got == want and type(got) is float
        shorter += got < d_max
    assert shorter > 200


def test_compiled_collision_check_of_some_rows_equals_the_array_reference():
    """candidate_collisions with only some rows checked (the others NaN) against
    LatticePlanner._collisions_reference with the same rows, objects near and far."""
    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls + [box(11.75, 1.75, 12.25, 2.25)], bounds, 0.1)
    ref = straight_ref(2.0)
    planner = LatticePlanner()
    rng = np.random.default_rng(12)
    compared = 0
    for trial in range(60):
        state = CartState(float(rng.uniform(2, 14)), float(rng.uniform(1.0, 3.0)), float(rng.normal(0, 0.2)), CRUISE)
        objs = [PerceivedObject(x_m=state.x_m + float(rng.uniform(1, 9)), y_m=float(rng.uniform(0.5, 3.5)),
                                vx_mps=float(rng.normal(0, 0.5)), vy_mps=float(rng.normal(0, 0.5)), radius_m=0.3),
                PerceivedObject(x_m=state.x_m + float(rng.uniform(2, 12)), y_m=float(rng.uniform(0.5, 3.5)),
                                length_m=1.2, width_m=0.5, heading_rad=float(rng.uniform(-3, 3)), kind="clutter")]
        c = planner.plan(state, ref, objs[: trial % 3], grid).candidates
        mask = c.converged & (rng.random(len(c)) < 0.6)
        args = (c.x_m, c.y_m, c.heading_rad, c.s_m, mask, state.speed_mps, objs[: trial % 3], grid,
                (state.x_m, state.y_m))
        got, want = planner._collisions(*args), planner._collisions_reference(*args)
        for g, w in zip(got[:4], want[:4], strict=True):
            np.testing.assert_array_equal(g, w)
        np.testing.assert_array_equal(got[4][0], want[4][0])
        np.testing.assert_array_equal(got[4][1], want[4][1])
        compared += int(mask.any() and not mask.all())
    assert compared > 30


def test_compiled_cycle_setup_equals_numpy():
    """The cycle's set-up kernels against their numpy forms, bit for bit: _horizon_kernel
    (horizons, extensions, reference lookups) vs _horizon_samples_reference, _lane_kernel and
    _offsets_kernel vs _offsets_reference, _start_clearance_kernel vs _clearance's minimum,
    _near_kernel vs _near_reference, _centre_and_offset_free and _narrow_ahead vs their statements."""
    from planners.lattice import (
        _centre_and_offset_free,
        _horizon_kernel,
        _lane_kernel,
        _narrow_ahead,
        _near_kernel,
        _offsets_kernel,
        _start_clearance_kernel,
    )

    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls + [box(11.75, 1.75, 12.25, 2.25)], bounds, 0.1)
    planner, ref, rng, _spirals, _offsets, _s_c = _curved_planner_and_spirals(3)
    cfg = planner.config
    planner._use_grid(grid)
    ny2, nx2 = planner._pad_shape
    gargs = (planner._padded, nx2, ny2, grid.resolution_m, float(grid.origin_m[0]), float(grid.origin_m[1]))
    for _ in range(300):
        s0 = float(rng.uniform(-1.0, ref.length_m + 1.0))
        d_h, cap, remaining = float(rng.uniform(1, 10)), float(rng.uniform(1, 20)), float(rng.uniform(0.3, 30))
        got = _horizon_kernel(planner._ref_s, planner._ref_table, s0, d_h, planner._factors, cap, remaining,
                              planner._span_u[0], cfg.extension_m, planner._ext_u)
        want = planner._horizon_samples_reference(s0, d_h, cap, remaining)
        for g, w in zip(got[:3], want[:3], strict=True):
            assert g.tobytes() == w.tobytes()
        for g, w in zip(got[3], want[3], strict=True):
            assert g.tobytes() == w.tobytes()
        rx, ry = rng.uniform(-2, 42, (3, 12)), rng.uniform(-2, 6, (3, 12))
        lane = _lane_kernel(*gargs, rx, ry)
        want = planner._offsets_reference(grid, rx, ry)
        assert _offsets_kernel(lane, planner._offset_width, cfg.max_lane_width_m, planner._unit_offsets).tobytes() \
            == want.tobytes()
        fixed = rng.uniform(0.0, 6.0, 3)
        assert _offsets_kernel(fixed, planner._offset_width, cfg.max_lane_width_m, planner._unit_offsets).tobytes() \
            == planner._offsets_reference(grid, rx, ry, fixed).tobytes()
        x, y, h = float(rng.uniform(-2, 42)), float(rng.uniform(-2, 6)), float(rng.uniform(-4, 4))
        c, s = math.cos(h), math.sin(h)
        assert _start_clearance_kernel(*gargs, x, y, c, s, planner._foot_off) == float(
            planner._clearance(grid, x + planner._foot_off * c, y + planner._foot_off * s).min())
        k = int(rng.integers(0, 6))
        centres, vel = rng.uniform(-10, 10, (k, 2)), rng.normal(0, 1, (k, 2))
        radii, margin = rng.uniform(0.2, 0.6, k), rng.uniform(0.2, 0.5, k)
        reach = float(rng.uniform(2, 12))
        np.testing.assert_array_equal(_near_kernel(centres, vel, radii, margin, reach, 3.0, x, y),
                                      LatticePlanner._near_reference(centres, vel, radii, margin, reach, 3.0, x, y))
        offsets = np.where(rng.random(21) < 0.3, 0.0, rng.normal(0, 0.3, 21))
        feasible = rng.random(21) < 0.4
        centre = offsets == 0.0
        assert _centre_and_offset_free(offsets, feasible) == bool(feasible[centre].any() and feasible[~centre].any())
        narrow = rng.random(len(ref.s_m)) < 0.02
        s1 = s0 + float(rng.uniform(0, 6))
        i0, i1 = np.searchsorted(ref.s_m, (s0, s1))
        assert _narrow_ahead(ref.s_m, narrow, s0, s1) == bool(narrow[max(i0 - 1, 0):i1 + 1].any())


def test_compiled_projection_window_equals_numpy():
    from planners.lattice import _projection_window

    s = np.cumsum(np.r_[0.0, np.random.default_rng(1).uniform(0.0, 0.2, 300)])
    rng = np.random.default_rng(2)
    for _ in range(2000):
        a = float(rng.uniform(-2, s[-1] + 2))
        b = a + float(rng.uniform(0, 6))
        lo = int(np.searchsorted(s, a))
        hi = int(np.searchsorted(s, b)) + 1
        assert _projection_window(s, a, b) == (max(lo, 0), min(max(hi, lo + 2), len(s)))


def test_compiled_rows_max_equals_numpy():
    from planners.lattice import _rows_max

    rng = np.random.default_rng(5)
    for _ in range(500):
        a = rng.uniform(0, 12, (21, 36)) * (rng.random() < 0.9)
        rows = rng.random(21) < 0.6
        a[~rows & (rng.random(21) < 0.5)] = np.nan
        assert _rows_max(a, rows) == float(np.max(a, where=rows[:, None], initial=0.0))


def test_no_candidate_far_off_or_facing_away_stops_instead_of_cruising():
    """A new user's trial: a cart facing backwards on the reference, or 5 m off it in another aisle,
    got no valid candidate and yet the cruise (or avoiding) speed along the reference tail."""
    ref = Path.from_xy(np.array([[0.0, 0.8], [30.0, 0.8]]))
    for state in (CartState(10.0, 0.8, math.pi, 1.1), CartState(3.0, 6.0, 0.0, 1.1)):
        plan = LatticePlanner().plan(state, ref)
        assert not plan.feasible and plan.chosen_index is None
        assert plan.speed.limit_mps == 0.0 and plan.speed.reason == SpeedReason.STOP, plan.speed
        assert "off the reference" in plan.speed.detail
    on_line = LatticePlanner().plan(CartState(10.0, 0.8, 0.0, 1.1), ref)
    assert on_line.feasible and on_line.speed.limit_mps > 1.0


def test_a_standing_person_beside_the_line_the_circles_refuse_is_passed_on_the_bodys_rectangle():
    """Test layout 5's lateral crossing, seed 1: the worker ends her crossing standing 1.1 m beside
    the stopped cart's axis, 2.48 m ahead of its rear axle (the wheels 0.006 rad toward her). Within
    the 1/8 m^-1 bound no candidate's footprint circles keep the 0.5 m a standing person is given
    (the circles overhang the body's sides by 4.5 cm): every candidate "collides" and the cart
    waited for good. The body's rectangle decides against the objects there, by the same margin
    rule, and the cart passes her with the 0.5 m (less the 0.03 m tolerance) of footprint gap."""
    walls, bounds = headland()
    grid = OccupancyGrid.from_polygons(walls, bounds, 0.1)
    ref = straight_ref(2.0, 0.0, 30.0)
    who = PerceivedObject(x_m=12.48, y_m=3.1, length_m=0.6, width_m=0.6, radius_m=0.3, kind="person")
    state = CartState(10.0, 2.0, 0.0, 0.0, 0.006)
    circles_only = LatticePlanner(LatticeConfig(exact_object_check=False)).plan(state, ref, [who], grid)
    assert not circles_only.feasible and circles_only.infeasible_reason.startswith("every candidate collides")
    plan = LatticePlanner().plan(state, ref, [who], grid)
    assert plan.feasible, plan.infeasible_reason
    assert circles_only.candidates.collides_objects[plan.chosen_index]  # the rectangle decided
    assert plan.speed.limit_mps > 0.0 and plan.speed.reason is SpeedReason.AVOIDING
    disc = Point(who.x_m, who.y_m).buffer(0.3, 64)
    traj = plan.trajectory
    assert min(footprint(x, y, h).distance(disc) for x, y, h in zip(traj.x_m, traj.y_m, traj.heading_rad,
                                                                     strict=True)) >= 0.5 - 0.03 - 1e-3
    # in the loop it gets past her, the footprint gap kept all the way
    rec = drive(LatticePlanner(), ref, grid, lambda t: [who], state, 20.0)
    states = [r["state"] for r in rec]
    assert states[-1].x_m > who.x_m + 3.0
    assert min(footprint(s.x_m, s.y_m, s.heading_rad).distance(disc) for s in states) >= 0.5 - 0.03 - 1e-3
    # nearer the line she is not passed by her footprint gap either: the cart holds
    near = PerceivedObject(x_m=12.48, y_m=3.02, length_m=0.6, width_m=0.6, radius_m=0.3, kind="person")
    assert not LatticePlanner().plan(state, ref, [near], grid).feasible


def _exact_objects_by_shapely(planner, X, Y, H, S, v, objects, start_xy):
    """The rectangle check of the objects by shapely footprints, sample by sample (the definition)."""
    cfg = planner.config
    centres, vel, radii, owner, margin = planner._near_circles(objects, float(S.max()), start_xy)
    moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.05
    n, p = X.shape
    col, first = np.zeros(n, dtype=bool), np.full(n, np.inf)
    first_k = np.full((n, len(radii)), np.inf)
    v_pred = max(v, cfg.min_prediction_speed_mps)
    for i in range(n):
        allowed = None
        for j in range(p):
            t_raw = S[i, j] / v_pred
            t = min(t_raw, cfg.speed.prediction_horizon_s)
            fp = footprint(X[i, j], Y[i, j], H[i, j])
            gaps = np.array([fp.distance(Point(*(centres[k] + vel[k] * t))) - radii[k] for k in range(len(radii))])
            if allowed is None:
                allowed = np.maximum(margin - gaps, 0.0) + cfg.margin_tolerance_m
            hit = ((gaps < 0.0) | (margin - gaps > allowed)) & (~moving | (t_raw < cfg.speed.prediction_horizon_s))
            if hit.any():
                col[i] = True
                first[i] = min(first[i], S[i, j])
                first_k[i, hit] = np.minimum(first_k[i, hit], S[i, j])
    return col, first, first_k[:, ~moving], owner[~moving]


def test_the_rectangle_check_of_objects_keeps_the_circles_margin_rule():
    """LatticePlanner._exact_objects against shapely footprints on random arcs among a standing
    person (0.5 m margin), a walking one and a box (0.25 m): contact always counts, a margin only
    deeper than at the first pose (plus the tolerance), a moving object's prediction ends at the
    horizon; and the cases one by one."""
    planner = LatticePlanner()
    rng = np.random.default_rng(3)
    objects = [
        PerceivedObject(x_m=6.0, y_m=1.3, length_m=0.6, width_m=0.6, radius_m=0.3, kind="person"),
        PerceivedObject(x_m=4.0, y_m=-2.0, vx_mps=0.0, vy_mps=1.0, length_m=0.6, width_m=0.6, radius_m=0.3,
                        kind="person"),
        PerceivedObject(x_m=9.0, y_m=-1.2, heading_rad=0.3, length_m=1.2, width_m=0.7, kind="agv"),
    ]
    n, p = 40, 30
    s = np.linspace(0.0, 10.0, p)
    k = rng.uniform(-0.15, 0.15, (n, 1))
    h0 = rng.uniform(-0.2, 0.2, (n, 1))
    y0 = rng.uniform(-1.0, 1.0, (n, 1))
    H = h0 + k * s
    X = np.where(np.abs(k) > 1e-9, (np.sin(H) - np.sin(h0)) / k, s * np.cos(h0))
    Y = y0 + np.where(np.abs(k) > 1e-9, -(np.cos(H) - np.cos(h0)) / k, s * np.sin(h0))
    S = np.broadcast_to(s, (n, p)).copy()
    rows = np.ones(n, dtype=bool)
    for v in (0.0, 1.1):
        col, first, (first_k, owner) = planner._exact_objects(X, Y, H, S, rows, v, objects, CartState(0.0, 0.0, 0.0, v))
        want = _exact_objects_by_shapely(planner, X, Y, H, S, v, objects, (0.0, 0.0))
        assert 0 < col.sum() < n
        np.testing.assert_array_equal(col, want[0])
        np.testing.assert_array_equal(first, want[1])
        np.testing.assert_array_equal(first_k, want[2])
        np.testing.assert_array_equal(owner, want[3])
    # the cases: a straight run along y = 0 past the standing person, her near edge g beside the body
    person = lambda g: PerceivedObject(x_m=5.0, y_m=GEO.half_width_m + 0.3 + g, radius_m=0.3,  # noqa: E731
                                       length_m=0.6, width_m=0.6, kind="person")
    Xs = np.linspace(0.0, 8.0, 81)[None, :]
    Zs, Ss = np.zeros_like(Xs), Xs.copy()
    st = CartState(0.0, 0.0, 0.0, 0.0)
    assert not planner._exact_objects(Xs, Zs, Zs, Ss, np.ones(1, bool), 0.0, [person(0.48)], st)[0][0]  # 0.5 - 0.03
    hit, first, _ = planner._exact_objects(Xs, Zs, Zs, Ss, np.ones(1, bool), 0.0, [person(0.46)], st)
    assert hit[0] and 2.0 < first[0] < 5.0 - GEO.front_from_rear_axle_m
    # a cart already 0.3 m from her (inside the margin) may stay as near, not nearer; contact always counts
    beside = CartState(4.0, 0.0, 0.0, 0.0)
    assert not planner._exact_objects(Xs + 4.0, Zs, Zs, Ss, np.ones(1, bool), 0.0, [person(0.3)], beside)[0][0]
    nearer = np.where(Ss > 0.5, 0.05, 0.0)
    assert planner._exact_objects(Xs + 4.0, nearer, Zs, Ss, np.ones(1, bool), 0.0, [person(0.3)], beside)[0][0]
    touching = PerceivedObject(x_m=5.0, y_m=GEO.half_width_m + 0.29, radius_m=0.3, length_m=0.6, width_m=0.6)
    assert planner._exact_objects(Xs + 4.0, Zs, Zs, Ss, np.ones(1, bool), 0.0, [touching], beside)[0][0]


def test_only_standing_objects_are_judged_on_the_body_and_only_where_that_frees_a_candidate():
    """A straight run past a trolley whose near edge is 0.24 m beside the body: its 0.25 m margin
    (less the 0.03 m tolerance) is kept by the body, not by the circles, which overhang the side by
    4.5 cm. Standing, the body's answer frees the candidate; moving (a moving object's predicted
    footprint keeps the circles' cushion, and never keeps the cart waiting for good), or where the
    body frees nothing, the circles' answer stands."""
    planner = LatticePlanner()
    X = np.linspace(0.0, 8.0, 81)[None, :]
    Z, S = np.zeros_like(X), X.copy()
    rows, clear = np.ones(1, dtype=bool), np.zeros(1, dtype=bool)
    st = CartState(0.0, 0.0, 0.0, 1.0)
    y = GEO.half_width_m + 0.3 + 0.24
    for vx, body_decides in ((0.0, True), (0.1, False)):
        trolley = PerceivedObject(x_m=3.0, y_m=y, vx_mps=vx, length_m=0.6, width_m=0.6, radius_m=0.3, kind="trolley")
        _cs, _fs, col, first, standing = planner._collisions(X, Z, Z, S, rows, 1.0, [trolley], None, (0.0, 0.0))
        assert col[0]  # the circles refuse it
        assert not planner._exact_objects(X, Z, Z, S, rows, 1.0, [trolley], st)[0][0]  # the body keeps the margin
        circles = (col, first, standing)
        got = planner._objects_on_the_body(X, Z, Z, S, rows, 1.0, [trolley], st, clear, circles)
        assert (got is not circles) == body_decides
        assert got[0][0] == (not body_decides)
        if body_decides:  # the standing object's contact per circle, owners indexing the perception list
            far = PerceivedObject(x_m=30.0, y_m=5.0, vx_mps=1.0, length_m=0.6, width_m=0.6, radius_m=0.3)
            _cs, _fs, col2, first2, standing2 = planner._collisions(X, Z, Z, S, rows, 1.0, [far, trolley], None,
                                                                    (0.0, 0.0))
            both = planner._objects_on_the_body(X, Z, Z, S, rows, 1.0, [far, trolley], st, clear,
                                                (col2, first2, standing2))
            assert not both[0][0] and both[2][1].tolist() == [1] and np.isinf(both[2][0]).all()
    # the body frees nothing (a static block on the only candidate): the circles' answer stands
    trolley = PerceivedObject(x_m=3.0, y_m=y, length_m=0.6, width_m=0.6, radius_m=0.3, kind="trolley")
    circles = planner._collisions(X, Z, Z, S, rows, 1.0, [trolley], None, (0.0, 0.0))[2:]
    assert planner._objects_on_the_body(X, Z, Z, S, rows, 1.0, [trolley], st, ~clear, circles) is circles
    assert planner._objects_on_the_body(X, Z, Z, S, rows, 1.0, [trolley], st, clear, circles) is not circles
    off = LatticePlanner(LatticeConfig(exact_object_check=False))
    assert off._objects_on_the_body(X, Z, Z, S, rows, 1.0, [trolley], st, clear, circles) is circles
