"""The spray cart: a kinematic bicycle at the rear axle (paper Eq. 8, 10, 21) driving a pymunk body.

State: rear-axle position (x, y), heading phi, speed v, front-wheel angle delta. Each physics
substep of length dt the actuators move toward the commands within their limits, then the body is
moved by the exact solution of x' = v cos phi, y' = v sin phi, phi' = v tan(delta) / L over the
substep (constant acceleration, steering angle at its mid-substep value): the body's velocity is
set to that displacement over dt and pymunk integrates it, so pymunk's collision detection sees
the same pose the model has, and a circle at full lock closes on itself instead of spiralling out.

Action mapping (the env's public convention, also used by scripted policies):
``accel = u_a * max_accel`` for ``u_a >= 0`` and ``u_a * emergency_brake`` for ``u_a < 0``;
``steer_target = u_s * max_steer``. Speed stays in ``[0, max_speed]`` (no reverse gear).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
from numba import njit

from greenspray_env.validation import check_fields

CART_COLLISION_TYPE = 10

#: Columns of the table :func:`bicycle_substeps` returns, one row per physics substep.
SUB_VX, SUB_VY, SUB_OMEGA, SUB_SPEED, SUB_STEER, SUB_ACCEL, SUB_ODOMETER = range(7)


@dataclass(frozen=True)
class CartConfig:
    """Geometry and actuator limits. Table 5 / Table 4 of the paper, the rest as SPEC.md marks."""

    length_m: float = 1.20  # Table 5
    width_m: float = 0.85  # Table 5
    wheelbase_m: float = 0.79  # Table 5
    rear_overhang_m: float = 0.205  # assumption: axles centred in the body
    mass_kg: float = 150.0  # Table 5
    max_speed_mps: float = 1.5  # ours: above the 4 km/h cruise, below a walking jog
    max_accel_mps2: float = 0.5  # Table 4
    service_brake_mps2: float = 1.0  # ours (SPEC.md): stops from 4 km/h in 0.62 m
    emergency_brake_mps2: float = 2.5  # assumption
    max_steer_deg: float = 35.0  # assumption: 1.13 m turning radius
    max_steer_rate_degps: float = 60.0  # assumption

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=(
                "length_m",
                "width_m",
                "wheelbase_m",
                "mass_kg",
                "max_speed_mps",
                "max_accel_mps2",
                "service_brake_mps2",
                "emergency_brake_mps2",
                "max_steer_deg",
                "max_steer_rate_degps",
            ),
        )
        bad = []
        if not 0 <= self.rear_overhang_m <= self.length_m - self.wheelbase_m:
            bad.append("rear_overhang_m + wheelbase_m must fit inside length_m")
        if not self.max_steer_deg < 89.0:
            bad.append(f"max_steer_deg={self.max_steer_deg} must be below 89")
        if bad:
            raise ValueError("invalid CartConfig: " + "; ".join(bad))

    @property
    def max_steer_rad(self) -> float:
        return math.radians(self.max_steer_deg)

    @property
    def max_steer_rate_radps(self) -> float:
        return math.radians(self.max_steer_rate_degps)

    @property
    def min_turn_radius_m(self) -> float:
        return self.wheelbase_m / math.tan(self.max_steer_rad)

    @property
    def front_from_rear_axle_m(self) -> float:
        return self.length_m - self.rear_overhang_m

    @property
    def body_centre_from_rear_axle_m(self) -> float:
        return 0.5 * self.length_m - self.rear_overhang_m


def action_to_controls(u_accel: float, u_steer: float, cfg: CartConfig) -> tuple[float, float]:
    """Normalised action in [-1, 1]^2 -> (acceleration command m/s^2, steering target rad)."""
    a = u_accel * (cfg.max_accel_mps2 if u_accel >= 0.0 else cfg.emergency_brake_mps2)
    return a, u_steer * cfg.max_steer_rad


def controls_to_action(accel_mps2: float, steer_rad: float, cfg: CartConfig) -> tuple[float, float]:
    """Inverse of :func:`action_to_controls`, clipped to [-1, 1]."""
    u_a = accel_mps2 / (cfg.max_accel_mps2 if accel_mps2 >= 0.0 else cfg.emergency_brake_mps2)
    u_s = steer_rad / cfg.max_steer_rad
    return max(-1.0, min(1.0, u_a)), max(-1.0, min(1.0, u_s))


class Cart:
    """The cart's state and its pymunk body (reference point = body origin = rear-axle centre)."""

    def __init__(self, cfg: CartConfig, x: float, y: float, heading: float, speed: float = 0.0) -> None:
        self.cfg = cfg
        self._L = cfg.wheelbase_m
        self._steer_max = cfg.max_steer_rad
        self._rate_max = cfg.max_steer_rate_radps
        self.speed = float(speed)
        self.steer = 0.0
        self.accel = 0.0  # realised acceleration over the last substep
        self.odometer_m = 0.0
        self.body = pymunk.Body(cfg.mass_kg, pymunk.moment_for_box(cfg.mass_kg, (cfg.length_m, cfg.width_m)))
        self.body.position = (x, y)
        self.body.angle = heading
        self.body.center_of_gravity = (0.0, 0.0)
        back, front, hw = cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m
        self.shape = pymunk.Poly(self.body, [(-back, -hw), (front, -hw), (front, hw), (-back, hw)])
        self.shape.collision_type = CART_COLLISION_TYPE
        self.shape.filter = pymunk.ShapeFilter(categories=0b1)
        self.x, self.y, self.heading = float(x), float(y), float(heading)

    def set_config(self, cfg: CartConfig) -> None:
        """Drive on ``cfg`` from the next substep (its limits and wheelbase; the body, built from
        the length, width, overhang and mass, stays: the env refuses changes to those mid-episode).
        The state is put inside the new limits at once, as if the episode had run on them: a speed
        above the new top speed becomes it, a steering angle beyond the new lock becomes the lock
        (not driven there: no acceleration or steering rate is realised by the change)."""
        self.cfg = cfg
        self._L = cfg.wheelbase_m
        self._steer_max = cfg.max_steer_rad
        self._rate_max = cfg.max_steer_rate_radps
        self.steer = min(max(self.steer, -self._steer_max), self._steer_max)
        self.speed = min(self.speed, cfg.max_speed_mps)

    def add_to(self, space: pymunk.Space) -> None:
        space.add(self.body, self.shape)

    def substeps(self, accel_cmd: float, steer_target: float, dt: float, n: int) -> list[list[float]]:
        """The next ``n`` substeps of length ``dt`` under constant commands, one row each (columns
        ``SUB_*``): the body velocity and angular velocity for pymunk to integrate, and the state
        after the substep. Nothing changes until :meth:`commit`."""
        cfg = self.cfg
        table = bicycle_substeps(
            self.speed, self.steer, self.heading, self.odometer_m, accel_cmd, steer_target, dt, n,
            self._L, self._steer_max, self._rate_max, cfg.max_accel_mps2, cfg.emergency_brake_mps2, cfg.max_speed_mps,
        )
        return table.tolist()

    def commit(self, row: list[float]) -> None:
        """Take the state after a substep of :meth:`substeps` and read the pose back from pymunk."""
        self.speed = row[SUB_SPEED]
        self.steer = row[SUB_STEER]
        self.accel = row[SUB_ACCEL]
        self.odometer_m = row[SUB_ODOMETER]
        self.sync()

    def sync(self) -> None:
        """Read the pose back from pymunk after a step."""
        p = self.body.position
        self.x, self.y, self.heading = p.x, p.y, self.body.angle

    @property
    def yaw_rate(self) -> float:
        return self.speed * math.tan(self.steer) / self._L


@njit(cache=True)
def bicycle_substeps(
    speed, steer, heading, odometer, accel_cmd, steer_target, dt, n,
    wheelbase, steer_max, rate_max, accel_max, brake_max, speed_max,
):  # pragma: no cover - compiled
    """``n`` substeps of the kinematic bicycle under constant commands: an (n, 7) table (``SUB_*``).

    Per substep the steering angle moves toward the target at most ``rate_max * dt`` within
    ``+-steer_max``; the speed changes by the commanded acceleration (clamped to
    ``[-brake_max, accel_max]``) within ``[0, speed_max]``, stopping inside the substep when it
    reaches zero; the pose moves along the exact arc of the mean steering angle, expressed as the
    chord velocity and yaw rate that carry the body there in ``dt``.
    """
    out = np.empty((n, 7))
    target = min(max(steer_target, -steer_max), steer_max)
    a = min(max(accel_cmd, -brake_max), accel_max)
    step = rate_max * dt
    for k in range(n):
        d_new = steer + min(max(target - steer, -step), step)
        v_new = min(max(speed + a * dt, 0.0), speed_max)
        if v_new == 0.0 and speed > 0.0 and a < 0.0:
            dist = speed * speed / (-2.0 * a)  # stops inside the substep
        else:
            dist = 0.5 * (speed + v_new) * dt
        theta = dist * math.tan(0.5 * (steer + d_new)) / wheelbase
        chord = dist * (math.sin(0.5 * theta) / (0.5 * theta) if abs(theta) > 1e-9 else 1.0)
        direction = heading + 0.5 * theta
        out[k, 0] = chord * math.cos(direction) / dt
        out[k, 1] = chord * math.sin(direction) / dt
        out[k, 2] = theta / dt
        out[k, 5] = (v_new - speed) / dt
        heading += theta
        speed, steer = v_new, d_new
        odometer += dist
        out[k, 3] = speed
        out[k, 4] = steer
        out[k, 6] = odometer
    return out
