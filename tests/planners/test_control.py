"""Tests for planners.control (the four path trackers) and planners.tracking_sim (their bench)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planners.control import (
    LQR,
    MPC,
    LQRConfig,
    PathTracker,
    PurePursuit,
    PurePursuitConfig,
    Stanley,
    StanleyConfig,
    adaptive_lookahead_m,
    lqr_gain,
    make_tracker,
)
from planners.control.cursor import PathCursor
from planners.tracking_sim import (
    SimConfig,
    arc_path,
    lane_change_path,
    lateral_error_m,
    simulate,
    straight_path,
    u_turn_path,
)
from planners.types import CartState, Path, VehicleGeometry

GEOM = VehicleGeometry()
NAMES = ["pure_pursuit", "stanley", "lqr", "mpc"]
CRUISE = 4.0 / 3.6
TURN = 2.0 / 3.6


def _offset_start(path: Path, lateral_m: float, heading_err_rad: float, speed: float) -> CartState:
    h0 = float(path.heading_rad[0])
    return CartState(
        float(path.x_m[0]) - lateral_m * math.sin(h0),
        float(path.y_m[0]) + lateral_m * math.cos(h0),
        h0 + heading_err_rad,
        speed,
    )


# --------------------------------------------------------------------------- Eq. 26


@pytest.mark.parametrize("speed", [0.0, 0.1, 0.39, 0.4, 0.6, 1.0, 1.11, 1.6, 1.61, 3.0, -0.8])
def test_lookahead_follows_eq26(speed):
    c = PurePursuitConfig()
    v = abs(speed)
    if v < c.speed_low_mps:
        expected = c.lookahead_min_m
    elif v > c.speed_high_mps:
        expected = c.lookahead_max_m
    else:
        expected = c.lookahead_gain_s * v + c.lookahead_offset_m
    assert adaptive_lookahead_m(speed, c) == pytest.approx(expected, abs=1e-12)
    assert PurePursuit(c).lookahead_m(speed) == pytest.approx(expected, abs=1e-12)


def test_default_lookahead_is_continuous_at_v1_and_v2():
    c = PurePursuitConfig()
    for v in (c.speed_low_mps, c.speed_high_mps):
        below = adaptive_lookahead_m(v - 1e-9, c)
        above = adaptive_lookahead_m(v + 1e-9, c)
        assert abs(below - above) < 1e-8
    assert c.lookahead_gain_s * c.speed_low_mps + c.lookahead_offset_m == pytest.approx(
        c.lookahead_min_m
    )
    assert c.lookahead_gain_s * c.speed_high_mps + c.lookahead_offset_m == pytest.approx(
        c.lookahead_max_m
    )


@settings(max_examples=60, deadline=None)
@given(
    l_min=st.floats(0.2, 2.0),
    extra=st.floats(0.0, 2.0),
    v1=st.floats(0.0, 1.0),
    dv=st.floats(0.05, 2.0),
    speeds=st.lists(st.floats(0.0, 4.0), min_size=2, max_size=10),
)
def test_continuous_lookahead_is_monotone_and_bounded(l_min, extra, v1, dv, speeds):
    c = PurePursuitConfig.continuous(l_min, l_min + extra, v1, v1 + dv)
    speeds = sorted(speeds)
    ls = [adaptive_lookahead_m(v, c) for v in speeds]
    assert all(l_min - 1e-9 <= x <= l_min + extra + 1e-9 for x in ls)
    assert all(b >= a - 1e-9 for a, b in zip(ls, ls[1:], strict=False))
    for v in (v1, v1 + dv):
        assert abs(adaptive_lookahead_m(v - 1e-9, c) - adaptive_lookahead_m(v + 1e-9, c)) < 1e-6


@pytest.mark.parametrize(
    "kwargs",
    [
        {"lookahead_min_m": 2.0, "lookahead_max_m": 1.0},
        {"speed_low_mps": 1.0, "speed_high_mps": 1.0},
        {"lookahead_gain_s": -0.1},
        {"search_window": 0},
    ],
)
def test_pure_pursuit_config_rejects_nonsense(kwargs):
    with pytest.raises(ValueError):
        PurePursuitConfig(**kwargs)


# --------------------------------------------------------------------------- Eq. 19-23


@pytest.mark.parametrize("offset", [0.3, -0.2, 0.0])
@pytest.mark.parametrize("speed", [0.2, 1.0, 2.0])
def test_pure_pursuit_aims_where_the_circle_meets_the_path(offset, speed):
    path = straight_path(20.0)
    pp = PurePursuit()
    state = CartState(3.0, offset, 0.0, speed)
    delta = pp.steer(state, path)
    ld = adaptive_lookahead_m(speed, pp.config)
    tx, ty = pp.target_xy
    assert math.hypot(tx - 3.0, ty - offset) == pytest.approx(ld, abs=1e-9)
    assert ty == pytest.approx(0.0, abs=1e-12)
    assert tx == pytest.approx(3.0 + math.sqrt(ld * ld - offset * offset), abs=1e-9)
    sin_alpha = -offset / ld  # Eq. 23: e_y / l_d, heading along +x
    expected = math.atan(2 * GEOM.wheelbase_m * sin_alpha / ld)  # Eq. 22
    expected = max(-GEOM.max_steer_rad, min(GEOM.max_steer_rad, expected))
    assert delta == pytest.approx(expected, abs=1e-12)


def test_pure_pursuit_extends_the_path_past_its_end():
    path = straight_path(1.0)
    pp = PurePursuit()
    delta = pp.steer(CartState(0.8, 0.0, 0.0, CRUISE), path)
    ld = adaptive_lookahead_m(CRUISE, pp.config)
    assert pp.target_xy == pytest.approx((0.8 + ld, 0.0))
    assert delta == pytest.approx(0.0, abs=1e-12)


def test_pure_pursuit_far_from_the_path_aims_ahead_along_it():
    path = straight_path(20.0)
    pp = PurePursuit()
    delta = pp.steer(CartState(5.0, 3.0, 0.0, CRUISE), path)
    ld = adaptive_lookahead_m(CRUISE, pp.config)
    assert pp.target_xy == pytest.approx((5.0 + ld, 0.0), abs=0.06)
    assert delta == pytest.approx(-GEOM.max_steer_rad)


# --------------------------------------------------------------------------- the other three


def test_stanley_on_a_straight_line_is_heading_plus_cross_track_term():
    cfg = StanleyConfig()
    path = straight_path(20.0)
    for e, psi, v in [(0.2, 0.0, 1.0), (-0.1, 0.1, 0.5), (0.05, -0.2, 0.0)]:
        # place the front axle at lateral offset e with heading error psi
        h = psi
        fx, fy = 5.0, e
        state = CartState(fx - GEOM.wheelbase_m * math.cos(h), fy - GEOM.wheelbase_m * math.sin(h),
                          h, v)
        delta = Stanley(cfg).steer(state, path)
        expected = -psi - math.atan(cfg.cross_track_gain_per_s * e / (cfg.softening_mps + v))
        expected = max(-GEOM.max_steer_rad, min(GEOM.max_steer_rad, expected))
        assert delta == pytest.approx(expected, abs=1e-9)


def test_stanley_holds_the_rear_axle_on_an_arc_with_the_feedforward_angle():
    r = 3.0
    path = arc_path(r, math.pi)
    i = 40
    state = CartState(float(path.x_m[i]), float(path.y_m[i]), float(path.heading_rad[i]), 1.0)
    assert Stanley().steer(state, path) == pytest.approx(math.atan(GEOM.wheelbase_m / r), abs=2e-3)


def test_lqr_gains_come_from_riccati_and_are_cached_per_speed_bin():
    cfg = LQRConfig()
    lqr = LQR(cfg)
    path = straight_path(20.0)
    for k in range(100):
        lqr.steer(CartState(0.05 * k, 0.1, 0.0, 1.0 + 0.001 * (k % 5)), path)
    assert lqr.riccati_solves == 1
    ke, kp = lqr.gain(1.0)
    assert (ke, kp) == pytest.approx(lqr_gain(1.0, cfg))
    for v in (0.1, 0.5, 1.11, 2.0):
        ke, kp = lqr_gain(v, cfg)
        dt = cfg.control_period_s
        a = np.array([[1.0, v * dt], [0.0, 1.0]])
        b = np.array([[0.5 * v * v * dt * dt], [v * dt]])
        closed = a - b @ np.array([[ke, kp]])
        assert np.max(np.abs(np.linalg.eigvals(closed))) < 1.0
    lqr.reset()
    assert lqr.riccati_solves == 1  # the cache survives reset


def test_lqr_on_the_path_steers_the_feedforward_curvature():
    r = 2.5
    path = arc_path(r, math.pi)
    i = 30
    state = CartState(float(path.x_m[i]), float(path.y_m[i]), float(path.heading_rad[i]), 1.0)
    assert LQR().steer(state, path) == pytest.approx(math.atan(GEOM.wheelbase_m / r), abs=1e-3)


# --------------------------------------------------------------------------- closed loop

CONVERGENCE_PATHS = {
    "straight": lambda: straight_path(15.0),
    "arc_left_R3": lambda: arc_path(3.0, 1.5 * math.pi),
    "arc_right_R2": lambda: arc_path(2.0, 1.5 * math.pi, lead_in_m=1.0, left=False),
    "lane_change": lane_change_path,
}


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("path_name", list(CONVERGENCE_PATHS))
@pytest.mark.parametrize("speed", [TURN, CRUISE])
@pytest.mark.parametrize("offset,heading_err", [(0.5, math.radians(15)), (-0.4, -math.radians(10))])
def test_converges_from_an_offset_start_within_steering_limits(
    name, path_name, speed, offset, heading_err
):
    path = CONVERGENCE_PATHS[path_name]()
    res = simulate(make_tracker(name), path, _offset_start(path, offset, heading_err, speed), speed)
    assert res.reached_end
    err = np.abs(res.lateral_error_m)
    n = len(err)
    assert err[-1] < 0.03, f"final error {err[-1]:.3f} m"
    assert err[3 * n // 4 :].max() < 0.05
    assert err[n // 2 :].max() < 0.6 * abs(offset)
    assert np.all(np.abs(res.steer_cmd_rad) <= GEOM.max_steer_rad + 1e-12)
    assert np.all(np.abs(res.steer_rad) <= GEOM.max_steer_rad + 1e-12)


@pytest.mark.parametrize("name", NAMES)
def test_tracks_the_headland_u_turn_from_on_the_path(name):
    path = u_turn_path()
    res = simulate(make_tracker(name), path, _offset_start(path, 0.0, 0.0, TURN), TURN)
    assert res.reached_end
    assert res.max_abs_lateral_error_m < 0.1
    assert np.all(np.abs(res.steer_cmd_rad) <= GEOM.max_steer_rad + 1e-12)


def _local_window(route: Path, state: CartState, length_m: float = 4.0) -> Path:
    """A fresh path object each call, as the local planner hands over: the route ahead, 4 m."""
    _, s = lateral_error_m(route.xy, state.x_m, state.y_m)
    keep = (route.s_m >= s - 0.3) & (route.s_m <= s + length_m)
    idx = np.nonzero(keep)[0]
    if len(idx) < 2:
        idx = np.arange(len(route) - 2, len(route))
    sub = route.s_m[idx]
    return Path(route.x_m[idx].copy(), route.y_m[idx].copy(), route.heading_rad[idx].copy(),
                route.curvature_per_m[idx].copy(), sub - sub[0])


@pytest.mark.parametrize("name", NAMES)
def test_a_new_path_object_each_call_reseeds_the_search(name):
    route = u_turn_path(lead_in_m=4.0, lead_out_m=4.0)
    start = _offset_start(route, 0.3, 0.0, TURN)
    res = simulate(make_tracker(name), route, start, TURN,
                   path_for_step=lambda _k, s: _local_window(route, s))
    assert res.reached_end
    err = np.abs(res.lateral_error_m)
    assert err[len(err) // 2 :].max() < 0.1
    assert err[-1] < 0.03


@pytest.mark.parametrize("name", NAMES)
def test_driving_past_the_end_of_the_path_stays_finite_and_bounded(name):
    path = straight_path(2.0)
    ctrl = make_tracker(name)
    cfg = SimConfig(max_time_s=6.0, end_tolerance_m=-100.0)  # keep driving past the end
    res = simulate(ctrl, path, _offset_start(path, 0.2, 0.0, CRUISE), CRUISE, config=cfg)
    assert not res.reached_end
    assert np.all(np.isfinite(res.steer_cmd_rad))
    assert np.all(np.abs(res.steer_cmd_rad) <= GEOM.max_steer_rad + 1e-12)
    assert abs(res.lateral_error_m[-1]) < 0.05  # holds the path's extension


# --------------------------------------------------------------------------- MPC bounds


@pytest.mark.parametrize(
    "path_fn,offset,heading_err,speed",
    [
        (u_turn_path, 0.6, math.radians(25), CRUISE),
        (lane_change_path, -0.5, -math.radians(30), CRUISE),
        (lambda: arc_path(1.3, math.pi, left=False), 0.4, math.radians(20), TURN),
    ],
)
def test_mpc_respects_angle_and_rate_bounds_at_every_step(path_fn, offset, heading_err, speed):
    path = path_fn()
    mpc = MPC()
    solver = mpc._solver
    dt = mpc.config.control_period_s
    step = GEOM.max_steer_rate_radps * dt
    res = simulate(mpc, path, _offset_start(path, offset, heading_err, speed), speed)
    cmd = res.steer_cmd_rad
    wheel = res.steer_rad
    assert np.all(np.abs(cmd) <= GEOM.max_steer_rad + 1e-12)
    assert np.all(np.abs(cmd - wheel) <= step + 1e-12)
    assert np.max(np.abs(cmd)) > GEOM.max_steer_rad - 1e-6  # the angle bound was active
    assert np.max(np.abs(np.diff(cmd))) > 0.9 * step  # and so was the rate bound
    assert mpc._solver is solver  # set up once, re-solved each step


def test_mpc_qp_solution_itself_respects_the_bounds():
    path = u_turn_path()
    mpc = MPC()
    kmax = GEOM.max_curvature_per_m
    step = GEOM.max_steer_rate_radps * mpc.config.control_period_s
    state = _offset_start(path, 0.6, math.radians(25), CRUISE)
    raws = []

    class Probe:
        geometry = GEOM

        def reset(self):
            mpc.reset()

        def steer(self, s, p):
            out = mpc.steer(s, p)
            d = mpc.diagnostics
            assert not d.used_fallback, d.status
            assert abs(d.raw_steer_rad - s.steer_rad) <= step + 1e-3
            assert np.all(np.abs(d.planned_curvature_per_m) <= kmax + 1e-3)
            raws.append(d.raw_steer_rad)
            return out

    res = simulate(Probe(), path, state, CRUISE)
    assert res.reached_end
    assert np.max(np.abs(np.asarray(raws) - res.steer_cmd_rad)) < 1e-3


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("field", ["x_m", "y_m", "heading_rad", "speed_mps", "steer_rad"])
def test_non_finite_state_is_a_clear_error(name, field):
    values = {"x_m": 0.0, "y_m": 0.0, "heading_rad": 0.0, "speed_mps": 1.0, "steer_rad": 0.0}
    values[field] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        make_tracker(name).steer(CartState(**values), straight_path(5.0))


def _one_point_path() -> Path:
    """A Path that skipped its own validation (Path itself refuses one point)."""
    p = object.__new__(Path)
    for k in ("x_m", "y_m", "heading_rad", "curvature_per_m", "s_m"):
        object.__setattr__(p, k, np.zeros(1))
    return p


@pytest.mark.parametrize("name", NAMES)
def test_degenerate_paths_are_a_clear_error(name):
    with pytest.raises(ValueError, match=">= 2"):
        Path(np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1))
    state = CartState(0.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match=">= 2 points"):
        make_tracker(name).steer(state, _one_point_path())
    zero = Path(np.ones(2), np.ones(2), np.zeros(2), np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="zero length"):
        make_tracker(name).steer(state, zero)


class _PathLike:
    """Not a Path, so the trackers check its arrays themselves."""

    def __init__(self, x):
        n = len(x)
        self.x_m = np.asarray(x, dtype=float)
        self.y_m = np.zeros(n)
        self.heading_rad = np.zeros(n)
        self.curvature_per_m = np.zeros(n)
        self.s_m = np.abs(self.x_m - self.x_m[0])


@pytest.mark.parametrize("name", NAMES)
def test_path_like_objects_are_checked_for_non_finite_values(name):
    state = CartState(0.0, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        make_tracker(name).steer(state, _PathLike([0.0, 1.0, math.nan, 3.0]))
    assert math.isfinite(make_tracker(name).steer(state, _PathLike([0.0, 1.0, 2.0, 3.0])))


def test_make_tracker_gives_the_interface_and_rejects_unknown_names():
    for name in NAMES:
        assert isinstance(make_tracker(name), PathTracker)
    with pytest.raises(ValueError, match="unknown tracker"):
        make_tracker("pid")


# --------------------------------------------------------------------------- the bench itself


class _Constant:
    geometry = GEOM

    def __init__(self, delta: float) -> None:
        self.delta = delta

    def reset(self) -> None:
        pass

    def steer(self, state: CartState, path: Path) -> float:
        return self.delta


def test_simulator_drives_exact_arcs_and_limits_the_steering_rate():
    r = 2.0
    path = arc_path(r, math.pi)
    delta = math.atan(GEOM.wheelbase_m / r)
    start = CartState(0.0, 0.0, 0.0, 1.0, delta)
    res = simulate(_Constant(delta), path, start, 1.0)
    assert res.reached_end
    assert res.max_abs_lateral_error_m < 1e-3  # chord sagitta of the 0.1 m samples only
    res = simulate(_Constant(1.0), straight_path(5.0), CartState(0.0, 0.0, 0.0, 1.0), 1.0,
                   config=SimConfig(max_time_s=1.0))
    per_step = GEOM.max_steer_rate_radps * 0.1
    np.testing.assert_allclose(res.steer_rad[:5], per_step * np.arange(5), atol=1e-12)
    assert res.steer_rad.max() == pytest.approx(GEOM.max_steer_rad)


def test_u_turn_links_adjacent_aisles_inside_the_headland():
    path = u_turn_path(spacing_m=2.6, ramp_m=0.8, lead_in_m=2.0, lead_out_m=2.0)
    assert path.y_m[-1] == pytest.approx(2.6, abs=1e-3)
    assert abs(math.cos(path.heading_rad[-1]) + 1.0) < 1e-6
    assert np.max(np.abs(path.curvature_per_m)) < GEOM.max_curvature_per_m
    excursion = path.x_m.max()  # the turn starts at x = 0, the aisle's end
    assert excursion + GEOM.front_from_rear_axle_m < 4.0  # the 4 m headland


def _full_scan(path: Path, qx: float, qy: float) -> int:
    return int(np.hypot(path.x_m - qx, path.y_m - qy).argmin())


def test_seed_by_descent_gives_the_full_scan_index_or_declines():
    """The shortcut that seeds a new path's search agrees with the full scan whenever it answers."""
    rng = np.random.default_rng(6)
    answered = declined = 0
    for _ in range(400):
        n = int(rng.integers(2, 60))
        turn = rng.normal(0.0, rng.choice([0.05, 0.5, 2.0]), n)  # from straight to tangled
        heading = np.cumsum(turn)
        step = rng.uniform(0.0, 0.2, n - 1)
        step[rng.random(n - 1) < 0.05] = 0.0  # some repeated samples: exact ties
        x = np.r_[0.0, np.cumsum(step * np.cos(heading[1:]))]
        y = np.r_[0.0, np.cumsum(step * np.sin(heading[1:]))]
        seg = np.hypot(np.diff(x), np.diff(y))
        path = Path(x, y, heading, np.zeros(n), np.r_[0.0, np.cumsum(seg)])
        if not path.s_m[-1] > 0.0:
            continue
        near = int(rng.integers(0, n))
        for qx, qy in [(x[near], y[near]), (x[near] + rng.normal(0, 0.3), y[near] + rng.normal(0, 0.3)),
                       tuple(rng.normal(0.0, 2.0, 2))]:
            cur = PathCursor(50, full=False)
            proved = cur.bind(path, float(qx), float(qy))
            assert cur.i == _full_scan(path, qx, qy)
            i = cur._seed_by_descent(float(qx), float(qy))
            assert proved == (i >= 0)
            if proved:
                answered += 1
                assert cur.nearest(float(qx), float(qy)) == i  # the seed is where nearest() stays
            else:
                declined += 1
    assert answered > 100 and declined > 20  # both code paths are exercised


def test_seed_by_descent_declines_when_the_path_comes_back_near_the_query():
    # the nearest sample is on the way back of a U-turn, past a local minimum at the start
    turn = u_turn_path(spacing_m=0.6, ramp_m=0.2, lead_in_m=2.0, lead_out_m=2.0)
    qx, qy = float(turn.x_m[0]), float(turn.y_m[0]) + 0.45
    cur = PathCursor(50, full=False)
    assert not cur.bind(turn, qx, qy)
    assert cur.i == _full_scan(turn, qx, qy) > len(turn) // 2
    # a Path copied into another path-like type always gets the full scan
    assert not cur.bind(SimpleNamespace(**{f: getattr(turn, f) for f in
                                           ("x_m", "y_m", "heading_rad", "curvature_per_m", "s_m")}),
                        float(turn.x_m[3]), float(turn.y_m[3]))
    assert cur.i == 3


def test_make_tracker_takes_the_trackers_config_and_rejects_another_trackers():
    cfg = PurePursuitConfig.continuous(0.8, 1.5, 0.3, 1.5)
    pp = make_tracker("pure_pursuit", GEOM, cfg)
    assert isinstance(pp, PurePursuit) and pp.config is cfg and pp.geometry is GEOM
    lqr = make_tracker("lqr", config=LQRConfig(lateral_weight_per_m2=3.0))
    assert isinstance(lqr, LQR) and lqr.config.lateral_weight_per_m2 == 3.0
    with pytest.raises(ValueError, match="'stanley' takes a StanleyConfig, got a LQRConfig"):
        make_tracker("stanley", config=LQRConfig())
