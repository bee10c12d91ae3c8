"""A new user's trial driving the planners as a library (PaperStack in their own loop, their own
info dicts): a cart standing in an obstacle, perceived objects of nonsense or zero size, a loop
that does not end on arrival, nonsense configs, degenerate routes and headings. Each is refused
with a message naming the argument, or handled, and valid inputs drive as before. (The checks of
the types, the trackers' and the bench's configs at construction: test_input_checks.py.)"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from shapely.geometry import box

from planners.stack import PaperStack, StackConfig

CART = SimpleNamespace(length_m=1.2, width_m=0.85, wheelbase_m=0.79, rear_overhang_m=0.205, max_steer_deg=35.0,
                       max_steer_rate_degps=60.0, max_accel_mps2=0.5, service_brake_mps2=1.0,
                       emergency_brake_mps2=2.5)
#: the trial's layout: two beds in a 24 x 8.8 m hall (plain polygons, unnamed: "obstacle 0", "obstacle 1")
BEDS = [box(4, 2, 20, 3.4), box(4, 5.4, 20, 6.8)]
LAYOUT = SimpleNamespace(bounds_m=(0.0, 0.0, 24.0, 8.8), obstacle_polygons=lambda: BEDS)


def _info(state, waypoints, route_xy=None, t=0.0, perception=(), layout=LAYOUT):
    x, y, h, v, d = state
    wps = None if waypoints is None else np.asarray(waypoints, dtype=float)
    info = {"layout": layout, "cart_config": CART, "cruise_speed_mps": 1.1, "perception": list(perception),
            "route_xy": wps if route_xy is None else route_xy, "time_s": t,
            "cart": {"x_m": x, "y_m": y, "heading_rad": h, "speed_mps": v, "steer_rad": d, "accel_mps2": 0.0}}
    if wps is not None:
        info["route_waypoints"] = wps
    return info


def _step(state, action, dt=0.1, n=5):
    """The user's own loop: a kinematic bicycle at the rear axle, the env's action convention."""
    x, y, h, v, d = state
    acc = action[0] * (CART.max_accel_mps2 if action[0] >= 0 else CART.emergency_brake_mps2)
    target, rate = action[1] * math.radians(CART.max_steer_deg), math.radians(CART.max_steer_rate_degps) * dt / n
    for _ in range(n):
        d += max(-rate, min(rate, target - d))
        v = max(0.0, v + acc * dt / n)
        x, y = x + v * dt / n * math.cos(h), y + v * dt / n * math.sin(h)
        h += v * dt / n * math.tan(d) / CART.wheelbase_m
    return (x, y, h, v, d)


def _drive(start, waypoints, steps, stack=None, perception=lambda s: (), route_xy=None, layout=LAYOUT):
    stack = stack or PaperStack()
    s = start
    stack.reset(None, _info(s, waypoints, route_xy, layout=layout))
    rows = []
    for k in range(steps):
        a = stack.act(None, _info(s, waypoints, route_xy, 0.1 * (k + 1), perception(s), layout=layout))
        rows.append((s, a.copy(), dict(stack.last_timing)))
        s = _step(s, a)
    return stack, rows


# ----------------------------------------------------------------------- 1. a cart inside an obstacle
@pytest.mark.parametrize("waypoints", [[(2, 1), (2, 4.4), (22, 4.4)], [(2, 1), (22, 4.4)]])
def test_a_cart_standing_in_an_obstacle_does_not_drive_whichever_path(waypoints):
    """The trial: the cart at (10, 2.5) stands in bed 0. Its planned path fails ("start ... inside
    obstacle 0") and the task's route, which starts elsewhere, passed its own check: the stack drove
    east through the bed at 0.56 m/s, failure None. The cart's own body is checked now."""
    stack, rows = _drive((10.0, 2.5, 0.0, 0.0, 0.0), waypoints, 20)
    assert stack.failure is not None and stack.failure.startswith(
        "not drivable: the cart's body at its pose (10.00, 2.50), heading 0 deg, comes 0.85 m into obstacle 0"), \
        stack.failure
    assert all(a[0] < 0.0 for _, a, _ in rows)  # never a forward command
    assert {t["speed_reason"] for _, _, t in rows} == {"stop"}
    assert rows[-1][0][:2] == (10.0, 2.5)


def test_the_pose_check_holds_without_the_drivability_check_too():
    stack, _ = _drive((10.0, 2.5, 0.0, 0.0, 0.0), [(2, 1), (2, 4.4), (22, 4.4)], 1,
                      PaperStack(StackConfig(check_drivable=False)))
    assert stack.failure is not None and "obstacle 0" in stack.failure


def test_a_cart_clear_of_the_beds_is_not_refused():
    stack, rows = _drive((2.0, 1.0, math.pi / 2, 0.0, 0.0), [(2, 1), (2, 4.4), (22, 4.4)], 30)
    assert stack.failure is None
    assert rows[-1][0][3] > 0.3  # under way


# ----------------------------------------------------------------------- 2. perceived objects' sizes
def test_the_stack_refuses_a_negative_size_in_its_perception():
    """The trial: with -1 x -1 and 1 x -1 the stack drove into the object."""
    stack = PaperStack()
    start = (2.0, 1.0, math.pi / 2, 0.0, 0.0)
    stack.reset(None, _info(start, [(2, 1), (2, 4.4), (22, 4.4)]))
    bad = {"x_m": 2.0, "y_m": 3.5, "length_m": 1.0, "width_m": -1.0, "kind": "agv"}
    with pytest.raises(ValueError, match="width_m=-1.0 must be >= 0"):
        stack.act(None, _info(start, [(2, 1), (2, 4.4), (22, 4.4)], t=0.1, perception=[bad]))


def test_the_stack_keeps_its_stop_margin_from_a_point():
    """In an aisle (no room to pass), the cart at cruise stops with its bumper the stop margin (1.2 m)
    from a point object, as from a 1 cm or a 0.3 m box."""
    from tests.planners.house_layouts import house

    h = house(n_beds=2, bed_length_m=10.0, pillars=False)
    layout = SimpleNamespace(bounds_m=h.bounds_m, obstacle_polygons=lambda: h.polygons)
    for size in (0.0, 0.3):
        obj = {"x_m": 9.0, "y_m": 0.8, "length_m": size, "width_m": size, "kind": "agv"}
        stack, rows = _drive((2.0, 0.8, 0.0, 1.1, 0.0), [(2, 0.8), (16, 0.8)], 120, perception=lambda s, o=obj: [o],
                             layout=layout)
        x = rows[-1][0][0]
        gap = 9.0 - 0.5 * size - (x + 0.995)
        assert rows[-1][0][3] < 1e-3 and 1.2 <= gap < 1.4, (size, gap)


# ----------------------------------------------------------------------- 3. arrival in the user's loop
TOUR = [(2, 1), (2, 4.4), (22, 4.4), (22, 7.8), (6, 7.8)]


def test_the_stack_holds_at_the_goal_in_its_callers_loop():
    """The trial: the cart reached (6, 7.8), crept on at 0.25 m/s 4.1 m past the goal and gave up
    "stuck". Arrived as the env defines it (<= 0.3 m to go along the route, <= 0.5 m from its end), it
    holds: a stop, speed reason "arrived", ``arrived`` set, and no failure."""
    stack, rows = _drive((2.0, 1.0, math.pi / 2, 0.0, 0.0), TOUR, 700)
    first = next(k for k, r in enumerate(rows) if r[2]["speed_reason"] == "arrived")
    assert stack.arrived and stack.failure is None
    assert all(r[2]["speed_reason"] == "arrived" and r[1][0] < 0 for r in rows[first:])
    x, y, _, v, _ = rows[-1][0]
    assert v == 0.0 and math.hypot(x - 6.0, y - 7.8) <= 0.5
    assert min(r[0][0] for r in rows) >= 1.9  # the start's x: never past the goal's end of the hall
    assert min(r[0][0] for r in rows[first:]) >= 6.0 - 0.3


def test_arrival_changes_nothing_before_it():
    """Up to the arrival, the same actions as with the hold switched off (arrival_to_go_m=None)."""
    on, rows_on = _drive((2.0, 1.0, math.pi / 2, 0.0, 0.0), TOUR, 560)
    off, rows_off = _drive((2.0, 1.0, math.pi / 2, 0.0, 0.0), TOUR, 560, PaperStack(StackConfig(arrival_to_go_m=None)))
    first = next(k for k, r in enumerate(rows_on) if r[2]["speed_reason"] == "arrived")
    assert first > 400 and not off.arrived
    for a, b in zip(rows_on[:first], rows_off[:first], strict=True):
        assert a[1].tobytes() == b[1].tobytes()
    assert rows_off[first][1][0] >= 0  # without the hold it creeps on


def test_the_route_end_reads_the_distance_to_go_as_the_env_does():
    """Arrival's rule on the env's own route (densified, filleted): the distance to go the env's
    projection gives, at points round the goal, on both sides and past it."""
    from greenspray_env.route import Route
    from planners.stack import _RouteEnd

    route = Route(np.array(TOUR, dtype=float), corner_radius_m=1.3)
    end = _RouteEnd(route.xy)
    gx, gy = route.goal_xy
    rng = np.random.default_rng(0)
    for x, y in np.column_stack([gx + rng.uniform(-1.5, 1.0, 400), gy + rng.uniform(-0.6, 0.6, 400)]):
        _, s, _ = route.project(x, y)
        assert end.to_go_m(x, y) == pytest.approx(route.length_m - s, abs=1e-9)


# ----------------------------------------------------------------------- 4. the stack's config
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"tracker": "foo"}, r"tracker='foo' must be one of 'lqr', 'mpc', 'pure_pursuit', 'stanley'"),
    ({"global_method": "dijkstra"}, r"global_method='dijkstra' must be one of 'improved', 'traditional'"),
    ({"global_planner": "improved"}, r"global_planner='improved' must be a GlobalPlannerConfig, got str"),
    ({"lattice": "fine"}, r"lattice='fine' must be None or a LatticeConfig, got str"),
    ({"tracker_config": "default"}, r"tracker_config='default' must be None or a PurePursuitConfig"),
    ({"give_way": "yes"}, r"give_way='yes' must be True or False"),
    ({"check_drivable": 1}, r"check_drivable=1 must be True or False"),
    ({"creep_speed_mps": 0.0}, r"creep_speed_mps=0.0 must be > 0"),
    ({"arrival_offset_m": -1.0}, r"arrival_offset_m=-1.0 must be > 0"),
])
def test_stack_config_refuses_bad_choices_and_configs_at_construction(kwargs, match):
    with pytest.raises(ValueError, match=rf"invalid StackConfig: .*{match}"):
        StackConfig(**kwargs)


def test_stack_config_takes_a_tracker_with_its_own_config():
    from planners.control import StanleyConfig

    StackConfig(tracker="stanley", tracker_config=StanleyConfig())
    with pytest.raises(ValueError, match=r"tracker_config=.*must be None or a StanleyConfig"):
        StackConfig(tracker="stanley", tracker_config=StackConfig().global_planner)


# ----------------------------------------------------------------------- 5. routes, speeds, headings
@pytest.mark.parametrize("route", [[(2.0, 1.0)], [(2.0, 1.0), (2.0, 1.0)], np.zeros((0, 2))])
def test_a_route_of_fewer_than_two_distinct_points_is_refused(route):
    """The trial: one point gave "zero-size array to reduction operation minimum which has no identity"."""
    info = _info((2.0, 1.0, 0.0, 0.0, 0.0), None, route_xy=np.asarray(route, dtype=float))
    with pytest.raises(ValueError, match=r"info\['route_xy'\] needs at least two distinct points"):
        PaperStack().reset(None, info)


def test_bad_route_arrays_are_named():
    info = _info((2.0, 1.0, 0.0, 0.0, 0.0), [(2, 1), (2, 4.4)])
    with pytest.raises(ValueError, match=r"info\['route_xy'\] must be an \(N, 2\) array"):
        PaperStack().reset(None, {**info, "route_xy": np.zeros(4)})
    with pytest.raises(ValueError, match=r"info\['route_xy'\] must hold finite numbers"):
        PaperStack().reset(None, {**info, "route_xy": np.array([[2.0, 1.0], [math.nan, 4.4]])})
    with pytest.raises(ValueError, match=r"info\['route_waypoints'\] needs at least two distinct points"):
        PaperStack().reset(None, {**info, "route_waypoints": np.array([[2.0, 1.0]])})


def test_a_heading_that_is_not_a_number_is_named():
    """The trial: start_heading_rad="east" gave "could not convert string to float"."""
    from planners.tracking_sim import straight_path

    stack = PaperStack()
    info = _info((2.0, 1.0, math.pi / 2, 0.0, 0.0), [(2, 1), (2, 4.4), (22, 4.4)])
    stack.reset(None, info)
    with pytest.raises(ValueError, match=r"start_heading_rad='east' must be a finite angle in radians"):
        stack.drivability(straight_path(3.0, x0_m=1.0, y0_m=1.0), start_heading_rad="east")
    assert stack.drivability(straight_path(3.0, x0_m=1.0, y0_m=1.0), start_heading_rad=np.float64(0.0))["drivable"]
    bad = {**info, "cart": {**info["cart"], "heading_rad": "east"}}
    with pytest.raises(ValueError, match=r"info\['cart'\] must hold finite numbers: heading_rad='east'"):
        stack.act(None, bad)


def test_the_stack_reads_a_cart_state_of_numpy_numbers():
    from planners.stack import cart_state

    c = {"x_m": np.float32(1.0), "y_m": 2, "heading_rad": np.float64(0.1), "speed_mps": 1.0, "steer_rad": 0.0,
         "accel_mps2": 0.0}
    assert cart_state({"cart": c}).y_m == 2
    with pytest.raises(ValueError, match=r"info\['cart'\] must hold finite numbers: speed_mps=nan, steer_rad=True"):
        cart_state({"cart": {**c, "speed_mps": math.nan, "steer_rad": True}})


def test_a_grid_coarser_than_the_lattice_margin_covers_is_refused_up_front():
    # (the grid refuses it too, but only when the stack builds it at reset)
    from planners.stack import StackConfig

    with pytest.raises(ValueError, match="grid_resolution_m=0.2 is coarser"):
        StackConfig(grid_resolution_m=0.2)
    StackConfig(grid_resolution_m=0.05)


def test_a_float32_resolution_of_0_1_is_0_1():
    import numpy as np

    from planners.grid import OccupancyGrid
    from planners.stack import StackConfig

    StackConfig(grid_resolution_m=np.float32(0.1))
    OccupancyGrid.from_polygons([], (0, 0, 2, 2), np.float32(0.1))


def test_the_task_s_own_arrival_rule_stands_in_for_the_config_s():
    """An env with a tighter goal tolerance says so at reset (info["arrival"]); the stack holds only
    where that rule calls it arrived (with its own 0.3 m it held where such an env would never end)."""
    rule = {"to_go_m": 0.05, "offset_m": 0.2}

    class Told(PaperStack):
        def reset(self, obs, info):
            super().reset(obs, {**info, "arrival": rule})

    told, rows = _drive((2.0, 1.0, math.pi / 2, 0.0, 0.0), TOUR, 700, Told())
    _, rows_own = _drive((2.0, 1.0, math.pi / 2, 0.0, 0.0), TOUR, 700)
    first = next(k for k, r in enumerate(rows) if r[2]["speed_reason"] == "arrived")
    first_own = next(k for k, r in enumerate(rows_own) if r[2]["speed_reason"] == "arrived")
    assert told.arrived and first > first_own
    x, y = rows[first][0][:2]
    assert math.hypot(x - 6.0, y - 7.8) <= 0.2 and x <= 6.0 + 0.05
    with pytest.raises(ValueError, match="info\\['arrival'\\]"):
        PaperStack().reset(None, {**_info((2.0, 1.0, math.pi / 2, 0.0, 0.0), TOUR), "arrival": {"to_go_m": -1}})

