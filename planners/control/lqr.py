"""LQR steering, one of the Fig 10 comparison controllers.

:class:`LQR` (form ours): path-frame error states ``x = [e, e_psi]`` (lateral offset of the rear
axle, heading error), input ``w = kappa_cmd - kappa_ref`` (curvature about the feed-forward),
small angles: ``e' = v e_psi``, ``e_psi' = v w``; exact zero-order-hold discretisation at the
control period ``dt``: ``A = [[1, v dt], [0, 1]]``, ``B = [v^2 dt^2 / 2, v dt]``. Gains from
the discrete algebraic Riccati equation (``scipy.linalg.solve_discrete_are``), cached per speed
bin; ``delta = atan(L (kappa_ref - K x))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from planners.control.base import check_state, wrap_angle
from planners.control.cursor import PathCursor
from planners.types import CartState, Path, VehicleGeometry
from planners.validation import check_fields

__all__ = ["LQR", "LQRConfig", "lqr_gain"]


@dataclass(frozen=True)
class LQRConfig:
    """LQR on [lateral error, heading error]; the paper names LQR only, so all values are ours."""

    lateral_weight_per_m2: float = 1.0  # Q[0, 0] (ours)
    heading_weight_per_rad2: float = 0.5  # Q[1, 1] (ours)
    curvature_weight_m2: float = 0.5  # R (ours), on curvature about the feed-forward
    control_period_s: float = 0.1  # dt (ours: 10 Hz control)
    speed_bin_mps: float = 0.05  # gains are cached per bin of this width (ours)
    min_speed_mps: float = 0.1  # gains below this speed use this speed (ours)
    search_window: int = 50  # (ours)

    def __post_init__(self) -> None:
        # real, finite numbers, each problem named with its value (heading_weight_per_rad2 >= 0)
        check_fields(self, positive=("lateral_weight_per_m2", "curvature_weight_m2", "control_period_s",
                                     "speed_bin_mps", "min_speed_mps"), counts=("search_window",))


def lqr_gain(speed_mps: float, config: LQRConfig) -> tuple[float, float]:
    """The discrete LQR gain ``K = [k_e, k_psi]`` at one speed, from the Riccati equation."""
    v = max(abs(speed_mps), config.min_speed_mps)
    dt = config.control_period_s
    a = np.array([[1.0, v * dt], [0.0, 1.0]])
    b = np.array([[0.5 * v * v * dt * dt], [v * dt]])
    q = np.diag([config.lateral_weight_per_m2, config.heading_weight_per_rad2])
    r = np.array([[config.curvature_weight_m2]])
    p = scipy.linalg.solve_discrete_are(a, b, q, r)
    k = np.linalg.solve(r + b.T @ p @ b, b.T @ p @ a)
    return float(k[0, 0]), float(k[0, 1])


class LQR:
    """Discrete LQR on the lateral error dynamics with curvature feed-forward."""

    def __init__(
        self, config: LQRConfig | None = None, geometry: VehicleGeometry | None = None
    ) -> None:
        self.config = config or LQRConfig()
        self.geometry = geometry or VehicleGeometry()
        self._cursor = PathCursor(self.config.search_window)
        self._gains: dict[int, tuple[float, float]] = {}
        self._inv_bin = 1.0 / self.config.speed_bin_mps
        self._L = self.geometry.wheelbase_m
        self._dmax = self.geometry.max_steer_rad
        #: how many Riccati solves this controller has made (one per speed bin met)
        self.riccati_solves = 0

    def reset(self) -> None:
        self._cursor.clear()  # the gain cache depends on the config only, so it stays

    def gain(self, speed_mps: float) -> tuple[float, float]:
        """The cached gain for the speed bin of ``speed_mps`` (solved on first use)."""
        b = int(abs(speed_mps) * self._inv_bin + 0.5)
        g = self._gains.get(b)
        if g is None:
            g = lqr_gain(b * self.config.speed_bin_mps, self.config)
            self._gains[b] = g
            self.riccati_solves += 1
        return g

    def steer(self, state: CartState, path: Path) -> float:
        x, y, h, v, _ = check_state(state)
        cur = self._cursor
        if path is not cur.path:
            cur.bind(path, x, y)
        _, e, hp, kp = cur.project(x, y)
        ke, kpsi = self.gain(v)
        kappa = kp - ke * e - kpsi * wrap_angle(h - hp)
        delta = math.atan(self._L * kappa)
        dmax = self._dmax
        if delta > dmax:
            return dmax
        if delta < -dmax:
            return -dmax
        return delta
