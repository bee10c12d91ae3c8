"""The interface every path tracker offers (:class:`PathTracker`) and the checks they share.

See :mod:`planners.control` for the conventions (rear-axle state and path, steering limits, the
behaviour past the path's end).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from planners.types import CartState, Path, VehicleGeometry

_TAU = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """``a`` wrapped into [-pi, pi)."""
    return (a + math.pi) % _TAU - math.pi


def check_state(state: CartState) -> tuple[float, float, float, float, float]:
    """(x, y, heading, speed, steer) of ``state``; ``ValueError`` if any is not finite."""
    x = state.x_m
    y = state.y_m
    h = state.heading_rad
    v = state.speed_mps
    d = state.steer_rad
    if not (
        math.isfinite(x)
        and math.isfinite(y)
        and math.isfinite(h)
        and math.isfinite(v)
        and math.isfinite(d)
    ):
        raise ValueError(f"CartState has a non-finite field: {state}")
    return x, y, h, v, d


@runtime_checkable
class PathTracker(Protocol):
    """What the stack needs of a path-tracking controller."""

    geometry: VehicleGeometry

    def steer(self, state: CartState, path: Path) -> float:
        """Front-wheel angle (rad, within the steering limits) to track ``path`` from ``state``."""
        ...

    def reset(self) -> None:
        """Forget everything kept between calls (search indices, warm starts)."""
        ...
