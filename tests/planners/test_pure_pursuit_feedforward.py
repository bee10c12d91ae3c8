"""Pure pursuit's curvature feed-forward variant (ours, for a like-for-like Fig 10 comparison).

On the path it commands the path's curvature at the cart, as Stanley, LQR and MPC do; off a
straight path it is plain pure pursuit; in the loop it tracks a lane change it was not tuned on.
"""

from __future__ import annotations

import math

import numpy as np

from planners.control import PurePursuit, PurePursuitConfig, make_tracker
from planners.tracking_sim import lane_change_path, simulate, straight_path, u_turn_path
from planners.types import CartState, VehicleGeometry

FF = PurePursuitConfig(curvature_feedforward=True)


def _on_path(path, k: int, speed: float = 1.1) -> CartState:
    return CartState(float(path.x_m[k]), float(path.y_m[k]), float(path.heading_rad[k]), speed)


def test_default_is_the_papers_pure_pursuit():
    assert PurePursuitConfig().curvature_feedforward is False


def test_on_the_path_it_commands_the_paths_curvature_where_plain_pure_pursuit_anticipates():
    wheelbase = VehicleGeometry().wheelbase_m
    for path in (lane_change_path(offset_m=1.0, change_length_m=4.0), u_turn_path()):
        diffs = []
        for k in range(5, len(path) - 20, 7):
            ff = PurePursuit(FF).steer(_on_path(path, k), path)
            plain = PurePursuit().steer(_on_path(path, k), path)
            want = math.atan(wheelbase * path.curvature_per_m[k])
            assert abs(ff - want) < 2e-3, (k, ff, want)
            diffs.append(abs(plain - want))
        assert max(diffs) > 0.02  # plain pure pursuit steers for the curve ahead: the variant differs


def test_off_a_straight_path_it_is_plain_pure_pursuit():
    path = straight_path(10.0)
    for dy, dh in ((0.3, 0.0), (-0.5, 0.1), (0.2, -0.2)):
        st = CartState(2.0, dy, dh, 1.1)
        assert abs(PurePursuit(FF).steer(st, path) - PurePursuit().steer(st, path)) < 1e-9


def test_closed_loop_lane_change_and_offset_start():
    lane = lane_change_path(offset_m=1.0, change_length_m=4.0)
    res = simulate(make_tracker("pure_pursuit", config=FF), lane, _on_path(lane, 0), 4.0 / 3.6)
    plain = simulate(make_tracker("pure_pursuit"), lane, _on_path(lane, 0), 4.0 / 3.6)
    assert res.reached_end
    assert res.max_abs_lateral_error_m < plain.max_abs_lateral_error_m
    aisle = straight_path(15.0)
    res = simulate(PurePursuit(FF), aisle, CartState(0.0, 0.5, math.radians(15.0), 1.1), 1.1)
    assert res.reached_end and abs(res.lateral_error_m[-1]) < 0.02
    assert np.all(np.abs(res.steer_cmd_rad) <= VehicleGeometry().max_steer_rad + 1e-12)
