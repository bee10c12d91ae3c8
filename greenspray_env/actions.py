"""Action modes of the env: what action 0 asks for (action 1 is always the steering command).

- ``"accel"`` (default, v0): ``u_0 >= 0`` asks for ``u_0 * max_accel``, ``u_0 < 0`` for ``u_0 *
  emergency_brake`` (:func:`greenspray_env.cart.action_to_controls`).
- ``"speed"`` (ours): ``u_0`` is a speed setpoint, ``(u_0 + 1) / 2 * max_speed`` (-1: stand, 0: half
  the top speed, 1: the top speed), tracked within the cart's limits: the acceleration that
  reaches the setpoint in one control period, clipped to ``[-emergency_brake, max_accel]``. It is
  handed to the cart as the equivalent ``accel`` action (:func:`speed_to_accel_action`), so both
  modes drive the same actuator model. Zero-mean exploration noise then dithers around a speed
  instead of braking on average (+1 asks 0.5 m/s^2, -1 asks 2.5 m/s^2 in ``accel`` mode).
"""

from __future__ import annotations

from typing import Any

ACTION_MODES: tuple[str, ...] = ("accel", "speed")


def check_action_mode(mode: Any) -> str:
    if mode not in ACTION_MODES:
        raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {mode!r}")
    return mode


def speed_setpoint(u: float, cart_config: Any) -> float:
    """The speed (m/s) action ``u`` in [-1, 1] asks for in ``speed`` mode."""
    return 0.5 * (min(max(u, -1.0), 1.0) + 1.0) * cart_config.max_speed_mps


def speed_to_accel_action(u: float, speed_mps: float, cart_config: Any, dt_s: float) -> float:
    """The ``accel``-mode action that tracks the setpoint of ``u`` from ``speed_mps`` over ``dt_s``."""
    accel = (speed_setpoint(u, cart_config) - speed_mps) / dt_s
    if accel >= 0.0:
        return min(accel / cart_config.max_accel_mps2, 1.0)
    return max(accel / cart_config.emergency_brake_mps2, -1.0)
