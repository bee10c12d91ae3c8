"""The stack's own failures, unit-level (no physics): a path that fails its drivability check is
never driven, and a cart blocked by the map alone replans from its pose, then gives up with a typed
reason ("stuck: ... since t = ... s") once replanning does not free it (issue 14, item 4)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from planners.stack import PaperStack
from tests.planners.house_layouts import house

CART = SimpleNamespace(length_m=1.2, width_m=0.85, wheelbase_m=0.79, rear_overhang_m=0.205, max_steer_deg=35.0,
                       max_steer_rate_degps=60.0, max_accel_mps2=0.5, service_brake_mps2=1.0,
                       emergency_brake_mps2=2.5)


def _info(x, y, heading, route, t=0.0, speed=0.0, clutter=()):
    h = house(n_beds=2, bed_length_m=10.0, clutter=clutter, pillars=False)
    layout = SimpleNamespace(bounds_m=h.bounds_m, obstacle_polygons=lambda: h.polygons,
                             aisle_centrelines=lambda: h.aisles)
    return {"layout": layout, "cart_config": CART, "route_xy": np.asarray(route, dtype=float),
            "route_waypoints": np.asarray(route, dtype=float), "cruise_speed_mps": 1.1, "perception": [],
            "time_s": t, "cart": {"x_m": x, "y_m": y, "heading_rad": heading, "speed_mps": speed,
                                  "steer_rad": 0.0, "accel_mps2": 0.0}}


def test_a_cart_blocked_by_the_map_replans_then_gives_up_with_a_typed_reason():
    from planners.types import Path

    # aisle 0 closed by a box at x = 5.5; the cart at x = 4.3 faces it (nose 0.2 m from it)
    box = (5.5, 0.0, 5.8, 1.6)
    st = PaperStack()
    st.reset(None, _info(2.0, 0.8, 0.0, [(2.0, 0.8), (8.0, 3.4)], clutter=(box,)))
    assert st.failure is None, st.failure
    info = _info(4.3, 0.8, 0.0, [(2.0, 0.8), (8.0, 3.4)], clutter=(box,))
    # as if the plan had led here: the reference runs on through the box
    st.reference = Path.from_xy(np.column_stack([np.linspace(4.3, 12.0, 78), np.full(78, 0.8)]))
    t = 0.0
    while st.failure is None and t < 10.0:
        t += 0.1
        a = st.act(None, {**info, "time_s": t})
        assert a[0] <= 0.0  # never drives on while blocked
    assert st.failure is not None and st.failure.startswith("stuck: every candidate collides"), st.failure
    assert "at (4.30, 0.80) since t = 0.1 s" in st.failure, st.failure
    assert "the replan from there is not drivable" in st.failure, st.failure
    assert "above the cart's steering limit" in st.failure, st.failure
    assert 2.0 < t < 2.5  # after stuck_replan_s of being blocked
    a = st.act(None, {**info, "time_s": t + 0.1})  # giving up holds the cart
    assert a[0] < 0.0 and st.last_timing["speed_reason"] == "stop"


def test_a_path_that_fails_its_check_is_never_driven():
    # the goal's body would stand 0.5 m into the east wall; the task route ends there too
    h = house(n_beds=2, bed_length_m=10.0, pillars=False)
    x_goal = h.bounds_m[2] - 0.5
    st = PaperStack()
    st.reset(None, _info(2.0, 0.8, 0.0, [(2.0, 0.8), (x_goal, 0.8)]))
    assert st.failure is not None and st.failure.startswith("not drivable: ")
    assert "body at the goal" in st.failure and "east wall" in st.failure
    a = st.act(None, _info(2.0, 0.8, 0.0, [(2.0, 0.8), (x_goal, 0.8)], t=0.1, speed=1.0))
    assert a[0] == -1.0  # emergency brake to a standstill, then hold


def test_via_points_are_matched_in_order_on_a_route_that_passes_a_corner_twice():
    """A coverage route comes back along a headland past corners it turned at before. Matched to
    the nearest point of the route, the corner at (9, 1) of coverage@test:47 read as passed, and the
    stack's replan from the next aisle's mouth skipped that aisle (its record: 0 % covered)."""
    import numpy as np

    from planners.stack import via_ahead
    from planners.types import Path

    corners = np.array([[0.0, 1.0], [0.0, 20.0], [6.0, 20.0], [6.0, 1.0], [12.0, 1.0], [12.0, 20.0],
                        [3.0, 20.0], [3.0, 1.0], [9.0, 1.0], [9.0, 20.0]])
    ref = Path.from_xy(corners).resample(0.1)
    via = corners[1:]
    s_mouth = float(ref.s_m[np.argmin(np.hypot(ref.x_m - 3.0, ref.y_m - 19.0) + (ref.s_m < 60) * 1e3)])
    left = via_ahead(ref, via, s_mouth)  # the cart at the mouth of the aisle at x = 3, going south
    assert left.tolist() == [[3.0, 1.0], [9.0, 1.0], [9.0, 20.0]]
    assert via_ahead(ref, via, 0.0).tolist() == via.tolist()
    assert via_ahead(ref, via, float(ref.s_m[-1])).tolist() == [[9.0, 20.0]]  # only the goal
