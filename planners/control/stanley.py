"""Stanley steering, one of the Fig 10 comparison controllers.

:class:`Stanley` (form ours, after Hoffmann et al. 2007): at the front axle,
``delta = psi + atan(k e / (k_soft + v))`` with ``psi`` the heading error and ``e`` the
cross-track error (sign: steer towards the path). Reading (ours): the reference is the image of
the rear-axle path at the front axle, ``p(s) + L t(s)``, whose tangent points along
``theta(s) + atan(L kappa(s))``; so the cart's reference point (the rear axle) is the one held on
the path, as for the other three, and ``psi`` carries the curvature feed-forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from planners.control.base import check_state, wrap_angle
from planners.control.cursor import PathCursor
from planners.types import CartState, Path, VehicleGeometry
from planners.validation import check_fields

__all__ = ["Stanley", "StanleyConfig"]


@dataclass(frozen=True)
class StanleyConfig:
    """Stanley at the front axle; the paper gives its form only by name, so all values are ours."""

    cross_track_gain_per_s: float = 1.5  # k (ours)
    softening_mps: float = 0.3  # k_soft (ours): keeps the gain finite at standstill
    search_window: int = 50  # (ours)

    def __post_init__(self) -> None:
        # real, finite numbers, each problem named with its value
        check_fields(self, positive=("cross_track_gain_per_s", "softening_mps"), counts=("search_window",))


class Stanley:
    """Stanley steering on the front-axle image of the rear-axle reference path.

    The image ``p(s) + L t(s)`` is evaluated lazily at the few samples the search visits: the
    rear axle's nearest sample on the path seeds a descent on the image for the front axle (the
    image of the sample under the rear axle is where the front axle would be), so adopting a new
    path costs no more than for the other controllers.
    """

    def __init__(
        self, config: StanleyConfig | None = None, geometry: VehicleGeometry | None = None
    ) -> None:
        self.config = config or StanleyConfig()
        self.geometry = geometry or VehicleGeometry()
        self._L = self.geometry.wheelbase_m
        self._cursor = PathCursor(self.config.search_window)
        self._k = self.config.cross_track_gain_per_s
        self._soft = self.config.softening_mps
        self._dmax = self.geometry.max_steer_rad

    def reset(self) -> None:
        self._cursor.clear()

    def _image_d2(self, k: int, fx: float, fy: float) -> float:
        cur = self._cursor
        h = cur.heading[k]
        dx = cur.x[k] + self._L * math.cos(h) - fx
        dy = cur.y[k] + self._L * math.sin(h) - fy
        return dx * dx + dy * dy

    def _image_nearest(self, i: int, fx: float, fy: float) -> int:
        last = self._cursor.n - 1
        lim = self.config.search_window
        d_i = self._image_d2(i, fx, fy)
        for step in (1, -1):
            moved = 0
            while 0 <= i + step <= last and moved < lim:
                d = self._image_d2(i + step, fx, fy)
                if d >= d_i:
                    break
                i += step
                d_i = d
                moved += 1
            if moved:
                break
        return i

    def _image_project(self, i: int, fx: float, fy: float) -> tuple[float, float]:
        """(signed offset of the front axle from the image, left positive; image heading)."""
        cur = self._cursor
        L = self._L
        last = cur.n - 1
        j = i if i < last else i - 1
        for _ in range(2):
            h0 = cur.heading[j]
            h1 = cur.heading[j + 1]
            x0 = cur.x[j] + L * math.cos(h0)
            y0 = cur.y[j] + L * math.sin(h0)
            sx = cur.x[j + 1] + L * math.cos(h1) - x0
            sy = cur.y[j + 1] + L * math.sin(h1) - y0
            l2 = sx * sx + sy * sy
            t = ((fx - x0) * sx + (fy - y0) * sy) / l2 if l2 > 1e-18 else 0.0
            if t >= 0.0 or j == 0:
                break
            j -= 1
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
        a0 = h0 + math.atan(L * cur.curvature[j])  # the image's tangent turns by atan(L kappa)
        a1 = h1 + math.atan(L * cur.curvature[j + 1])
        hp = a0 + t * wrap_angle(a1 - a0)
        e = -math.sin(hp) * (fx - x0 - t * sx) + math.cos(hp) * (fy - y0 - t * sy)
        return e, hp

    def steer(self, state: CartState, path: Path) -> float:
        x, y, h, v, _ = check_state(state)
        fx = x + self._L * math.cos(h)
        fy = y + self._L * math.sin(h)
        cur = self._cursor
        if path is not cur.path:
            cur.bind(path, x, y)
        i = self._image_nearest(cur.nearest(x, y), fx, fy)
        e, hp = self._image_project(i, fx, fy)
        delta = wrap_angle(hp - h) - math.atan(self._k * e / (self._soft + abs(v)))
        dmax = self._dmax
        if delta > dmax:
            return dmax
        if delta < -dmax:
            return -dmax
        return delta
