"""Scripted drivers for the scenario tests (test helpers, not library code).

* ``blind``: holds the cruise speed with a P controller and steers toward the route with a
  pure-pursuit law; it ignores every actor, so it shows what happens if nobody reacts.
* ``hold``: brakes as hard as it can from the first step (the cart "holding still").
* ``careful``: the blind driver plus a speed limit from the longitudinal gap: it stops 1.3 m
  short of whatever is in (or predicted into) its path, allowing for the gap's closing rate.
  A crude reactive driver, used to show a scenario can be passed, not a reference policy.
"""

from __future__ import annotations

import math

import numpy as np

from greenspray_env.cart import controls_to_action
from scenarios.criteria import step_record


class Driver:
    def __init__(self, env, mode: str = "blind", lookahead_m: float = 1.2, kp: float = 2.0) -> None:
        self.env = env.unwrapped
        self.mode = mode
        self.lookahead_m = lookahead_m
        self.kp = kp
        self._prev_gap = math.inf

    def act(self, info) -> np.ndarray:
        u = self.env
        cfg = u.cart_config
        if self.mode == "hold":
            return np.array([-1.0, 0.0], dtype=np.float32)
        c = info["cart"]
        x, y, h, v = c["x_m"], c["y_m"], c["heading_rad"], c["speed_mps"]
        route = u.route
        s = info["route"]["s_m"]
        tx, ty, _, _ = route.sample(s + self.lookahead_m)
        alpha = math.atan2(ty - y, tx - x) - h
        alpha = (alpha + math.pi) % (2 * math.pi) - math.pi
        ld = max(math.hypot(tx - x, ty - y), 0.3)
        steer = math.atan2(2 * cfg.wheelbase_m * math.sin(alpha), ld)
        target = u.episode.cruise_speed_mps
        left = route.length_m - s
        target = min(target, math.sqrt(max(0.0, 2 * 0.8 * max(left - 0.1, 0.0))) + 0.05)
        if self.mode == "careful":
            gap = info["safety"]["long_gap_m"]
            known = math.isfinite(gap) and math.isfinite(self._prev_gap)
            closing = (self._prev_gap - gap) / 0.1 if known else 0.0
            closing_obj = max(0.0, closing - v)  # the object's own closing speed
            self._prev_gap = gap
            room = gap - 1.6 - closing_obj * (v / cfg.service_brake_mps2 + 0.6)
            target = min(target, math.sqrt(max(0.0, 2 * cfg.service_brake_mps2 * max(room, 0.0))))
            if gap < 2.0:
                target = min(target, 2.0 / 3.6)
        accel = self.kp * (target - v)
        accel = max(-cfg.service_brake_mps2 * (2.0 if self.mode == "careful" else 1.0), min(cfg.max_accel_mps2, accel))
        ua, us = controls_to_action(accel, steer, cfg)
        return np.array([ua, us], dtype=np.float32)


def drive(env, mode: str, seed: int | None = None, scenario_seed: int | None = None, max_steps: int | None = None):
    """Run one episode with a scripted driver; returns the record (a list of flat steps)."""
    options = None if scenario_seed is None else {"scenario_seed": scenario_seed}
    _, info = env.reset(seed=seed, options=options)
    d = Driver(env, mode)
    n = max_steps or env.unwrapped.episode.meta["episode_length_s"] * 10
    rec = []
    for _ in range(int(round(n))):
        _, _, term, trunc, info = env.step(d.act(info))
        rec.append(step_record(info))
        if term or trunc:
            break
    return rec
