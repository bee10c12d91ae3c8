"""Path tracking: adaptive pure pursuit (paper section 4) and the three controllers of Fig 10.

Every controller turns the cart's state (rear-axle centre, world frame, :class:`CartState`) and a
reference :class:`Path` for the rear axle into a front-wheel angle in radians, inside
``[-max_steer_rad, max_steer_rad]``. They share one interface (:class:`PathTracker`):
``steer(state, path) -> float`` and ``reset()``; each has a frozen config. The path may be a new
object each call (the local planner's trajectory, replaced each cycle) or the same object (the
smoothed global route): the windowed nearest-point search re-seeds at the nearest sample when the
path object changes (what one full scan gives; a :class:`Path` starting near the cart is usually
seeded without one) and otherwise walks from the last index (a :class:`Path` checked its arrays
when it was built; other path-like objects are checked when adopted). Past the path's end every
controller holds the line of its final heading: pure pursuit aims along that extension, the
others measure their errors across it and keep the last curvature as reference. A non-finite
state or a path of fewer than two points or zero length raises ``ValueError``. Driving is
forward; the speed's magnitude sets the gains.

One module per tracker (:mod:`~planners.control.pure_pursuit`, :mod:`~planners.control.stanley`,
:mod:`~planners.control.lqr`, :mod:`~planners.control.mpc`), each with its equations and the
readings chosen; the nearest-point search they share is :mod:`planners.control.cursor`, the
interface :mod:`planners.control.base`. :func:`make_tracker` builds one by name, with its config.
"""

from __future__ import annotations

from planners.control.base import PathTracker
from planners.control.lqr import LQR, LQRConfig, lqr_gain
from planners.control.mpc import MPC, MPCConfig, MPCDiagnostics
from planners.control.pure_pursuit import PurePursuit, PurePursuitConfig, adaptive_lookahead_m
from planners.control.stanley import Stanley, StanleyConfig
from planners.types import VehicleGeometry

TrackerConfig = PurePursuitConfig | StanleyConfig | LQRConfig | MPCConfig

#: tracker name -> (class, config class)
TRACKERS: dict[str, tuple[type, type]] = {
    "pure_pursuit": (PurePursuit, PurePursuitConfig),
    "stanley": (Stanley, StanleyConfig),
    "lqr": (LQR, LQRConfig),
    "mpc": (MPC, MPCConfig),
}


def make_tracker(
    name: str, geometry: VehicleGeometry | None = None, config: TrackerConfig | None = None
) -> PathTracker:
    """A controller by name (pure_pursuit, stanley, lqr or mpc) with ``config`` (its own config
    class; None: that class's defaults) and the cart's ``geometry`` (None: the default cart)."""
    if name not in TRACKERS:
        raise ValueError(f"unknown tracker {name!r}; choose one of {sorted(TRACKERS)}")
    cls, cfg_cls = TRACKERS[name]
    if config is not None and not isinstance(config, cfg_cls):
        raise ValueError(
            f"tracker {name!r} takes a {cfg_cls.__name__}, got a {type(config).__name__}"
        )
    return cls(config=config, geometry=geometry)


__all__ = [
    "LQR",
    "MPC",
    "TRACKERS",
    "LQRConfig",
    "MPCConfig",
    "MPCDiagnostics",
    "PathTracker",
    "PurePursuit",
    "PurePursuitConfig",
    "Stanley",
    "StanleyConfig",
    "TrackerConfig",
    "adaptive_lookahead_m",
    "lqr_gain",
    "make_tracker",
]
