"""The "cruise blind" baseline: follows the route at cruise speed and ignores every obstacle.

It shows what the scenarios do to a careless cart: a scenario that this policy passes tests
nothing. It tracks the env's route with the paper's adaptive pure pursuit and holds the cruise
speed; it never brakes except to stop at the route's end.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planners.control import make_tracker
from planners.stack import cart_state, to_action, vehicle_from_config
from planners.types import Path


class BlindCruise:
    def __init__(self, speed_gain_per_s: float = 2.0) -> None:
        self.k = speed_gain_per_s
        self.last_timing: dict[str, Any] = {}

    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        self.vehicle = vehicle_from_config(info["cart_config"])
        self.path = Path.from_xy(np.asarray(info["route_xy"], dtype=float))
        self.cruise = float(info.get("cruise_speed_mps", 4.0 / 3.6))
        self.tracker = make_tracker("pure_pursuit", self.vehicle)

    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        state = cart_state(info)
        to_go = info["route"]["length_m"] - info["route"]["s_m"]
        v_target = min(self.cruise, math.sqrt(2 * self.vehicle.service_brake_mps2 * max(to_go, 0.0)) + 0.1)
        accel = min(
            max(self.k * (v_target - state.speed_mps), -self.vehicle.service_brake_mps2), self.vehicle.max_accel_mps2
        )
        return to_action(accel, self.tracker.steer(state, self.path), self.vehicle)
