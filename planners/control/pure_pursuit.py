"""Adaptive pure pursuit (paper section 4).

:class:`PurePursuit`, Eq. 19-26. Eq. 19-21: the arc through the rear axle, tangent to the
heading, that meets the pre-aim point at distance ``l_d`` has curvature ``k = 2 sin(alpha) / l_d``
(Eq. 20), and Ackermann gives ``tan(delta) = L k`` (Eq. 21), so
``delta = atan(2 L sin(alpha) / l_d)`` (Eq. 22). ``l_d`` is piecewise in speed (Eq. 25-26):
``l_min`` below ``v1``, ``k_v v + l_d0`` between ``v1`` and ``v2``, ``l_max`` above ``v2``; the
paper gives no numbers, so the defaults are ours, chosen continuous at ``v1`` and ``v2``
(:meth:`PurePursuitConfig.continuous` builds such a config). The pre-aim point is where the
circle of radius ``l_d`` about the rear axle meets the path, interpolated on the path segment the
circle crosses, searching forward from the previous pre-aim index (ours). Readings (ours): when
the path ends inside the circle, the path is extended past its last point along its final
heading and the pre-aim point is where the circle meets that extension (clamping the point to
the path's end instead makes ``sin(alpha)`` blow up as the cart reaches it); when the cart is
farther than ``l_d`` from the path, the pre-aim point is the path point ``l_d`` of arc length
beyond the nearest point (on the same extension if that passes the end).

Curvature feed-forward (ours, ``curvature_feedforward=True``, off by default): Stanley, LQR and MPC
command the path's curvature when the cart is on the path; the paper's pure pursuit has no such
term. The variant commands ``k = kappa_ref + (k_pp - k_nom)``: ``kappa_ref`` the path's curvature
at the cart's projection, ``k_pp = 2 sin(alpha) / l_d`` as above, and ``k_nom`` the curvature pure
pursuit would command toward the same pre-aim point from the projection itself (on the path, along
its heading): ``2 sin(alpha_0) / c``, ``c`` the chord to the point. On the path the feedback term
vanishes and the command is the feed-forward alone, as for the other three; off it, pure
pursuit's geometry is the feedback about it. Used for a like-for-like Fig 10 comparison
(benchmarks/reproduce.py).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from dataclasses import dataclass

import numpy as np

from planners.control.base import check_state
from planners.control.cursor import PathCursor
from planners.types import CartState, Path, VehicleGeometry
from planners.validation import check_fields

__all__ = ["PurePursuit", "PurePursuitConfig", "adaptive_lookahead_m"]


@dataclass(frozen=True)
class PurePursuitConfig:
    """Adaptive look-ahead (Eq. 26). The paper gives no values: every default here is ours.

    The defaults are continuous: ``k_v v1 + l_d0 = l_min`` and ``k_v v2 + l_d0 = l_max``.
    """

    lookahead_gain_s: float = 0.5  # k_v (ours)
    lookahead_offset_m: float = 0.4  # l_d0 (ours)
    lookahead_min_m: float = 0.6  # l_min (ours) = k_v v1 + l_d0
    lookahead_max_m: float = 1.2  # l_max (ours) = k_v v2 + l_d0
    speed_low_mps: float = 0.4  # v1 (ours)
    speed_high_mps: float = 1.6  # v2 (ours)
    search_window: int = 50  # samples the nearest-point search may move per call (ours)
    #: add the path's curvature as feed-forward, as Stanley, LQR and MPC have it (ours; module doc)
    curvature_feedforward: bool = False

    def __post_init__(self) -> None:
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        if not 0.0 < self.lookahead_min_m <= self.lookahead_max_m:
            raise ValueError(
                "PurePursuitConfig needs 0 < lookahead_min_m <= lookahead_max_m, got "
                f"{self.lookahead_min_m}, {self.lookahead_max_m}"
            )
        if not 0.0 <= self.speed_low_mps < self.speed_high_mps:
            raise ValueError(
                "PurePursuitConfig needs 0 <= speed_low_mps < speed_high_mps, got "
                f"{self.speed_low_mps}, {self.speed_high_mps}"
            )
        if self.lookahead_gain_s < 0.0:
            raise ValueError(f"lookahead_gain_s must be >= 0, got {self.lookahead_gain_s}")
        if self.search_window < 1:
            raise ValueError(f"search_window must be >= 1, got {self.search_window}")
        if not isinstance(self.curvature_feedforward, bool | np.bool_):
            raise ValueError(f"invalid PurePursuitConfig: curvature_feedforward={self.curvature_feedforward!r} "
                             "must be True or False")

    @classmethod
    def continuous(
        cls,
        lookahead_min_m: float,
        lookahead_max_m: float,
        speed_low_mps: float,
        speed_high_mps: float,
        search_window: int = 50,
    ) -> PurePursuitConfig:
        """The config whose linear middle piece joins l_min at v1 and l_max at v2."""
        if not speed_high_mps > speed_low_mps:
            raise ValueError("continuous look-ahead needs speed_high_mps > speed_low_mps")
        k_v = (lookahead_max_m - lookahead_min_m) / (speed_high_mps - speed_low_mps)
        return cls(
            lookahead_gain_s=k_v,
            lookahead_offset_m=lookahead_min_m - k_v * speed_low_mps,
            lookahead_min_m=lookahead_min_m,
            lookahead_max_m=lookahead_max_m,
            speed_low_mps=speed_low_mps,
            speed_high_mps=speed_high_mps,
            search_window=search_window,
        )


def adaptive_lookahead_m(speed_mps: float, config: PurePursuitConfig) -> float:
    """Eq. 26: ``l_min`` below v1, ``k_v |v| + l_d0`` on [v1, v2], ``l_max`` above v2."""
    v = abs(speed_mps)
    if v < config.speed_low_mps:
        return config.lookahead_min_m
    if v > config.speed_high_mps:
        return config.lookahead_max_m
    return config.lookahead_gain_s * v + config.lookahead_offset_m


class PurePursuit:
    """Adaptive look-ahead pure pursuit from the rear axle (paper Eq. 19-26)."""

    def __init__(
        self,
        config: PurePursuitConfig | None = None,
        geometry: VehicleGeometry | None = None,
    ) -> None:
        self.config = config or PurePursuitConfig()
        self.geometry = geometry or VehicleGeometry()
        self._cursor = PathCursor(self.config.search_window, full=self.config.curvature_feedforward)
        self._ff = self.config.curvature_feedforward
        self._j = 0
        c = self.config
        self._v1 = c.speed_low_mps
        self._v2 = c.speed_high_mps
        self._lmin = c.lookahead_min_m
        self._lmax = c.lookahead_max_m
        self._kv = c.lookahead_gain_s
        self._l0 = c.lookahead_offset_m
        self._two_l = 2.0 * self.geometry.wheelbase_m
        self._wheelbase = self.geometry.wheelbase_m
        self._dmax = self.geometry.max_steer_rad
        #: the last pre-aim point (world frame, m) and look-ahead used, for inspection
        self.target_xy: tuple[float, float] = (math.nan, math.nan)
        self.lookahead_used_m: float = math.nan

    def reset(self) -> None:
        self._cursor.clear()
        self._j = 0
        self.target_xy = (math.nan, math.nan)
        self.lookahead_used_m = math.nan

    def lookahead_m(self, speed_mps: float) -> float:
        """Eq. 26 with this controller's config."""
        return adaptive_lookahead_m(speed_mps, self.config)

    def steer(self, state: CartState, path: Path) -> float:
        x, y, h, v, _ = check_state(state)
        cur = self._cursor
        if path is cur.path:
            i = cur.nearest(x, y)
        else:
            self._j = 0
            # a seed proved nearest by a margin is where nearest() would stay
            i = cur.i if cur.bind(path, x, y) else cur.nearest(x, y)
        # Eq. 26, inlined
        v = abs(v)
        if v < self._v1:
            ld = self._lmin
        elif v > self._v2:
            ld = self._lmax
        else:
            ld = self._kv * v + self._l0
        tx, ty = self._target(i, x, y, ld)
        dx = tx - x
        dy = ty - y
        dist = math.sqrt(dx * dx + dy * dy)
        self.target_xy = (tx, ty)
        self.lookahead_used_m = ld
        if dist < 1e-9:
            return 0.0
        # sin(alpha) = lateral offset of the target in the cart frame / distance (Eq. 23)
        sin_a = (math.cos(h) * dy - math.sin(h) * dx) / dist
        if self._ff:
            delta = math.atan(self._wheelbase * self._feedforward_curvature(x, y, tx, ty, sin_a, ld))
        else:
            delta = math.atan(self._two_l * sin_a / ld)  # Eq. 22
        dmax = self._dmax
        if delta > dmax:
            return dmax
        if delta < -dmax:
            return -dmax
        return delta

    def _feedforward_curvature(self, x: float, y: float, tx: float, ty: float, sin_a: float, ld: float) -> float:
        """``kappa_ref + (2 sin(alpha) / l_d - k_nom)`` (module doc, ours)."""
        _, e, hp, kp = self._cursor.project(x, y)
        px = x + e * math.sin(hp)  # the projection: the cart moved back onto the path
        py = y - e * math.cos(hp)
        dxn = tx - px
        dyn = ty - py
        chord = math.sqrt(dxn * dxn + dyn * dyn)
        k_nom = 0.0 if chord < 1e-9 else 2.0 * (math.cos(hp) * dyn - math.sin(hp) * dxn) / (chord * chord)
        return kp + 2.0 * sin_a / ld - k_nom

    def _target(self, i: int, x: float, y: float, ld: float) -> tuple[float, float]:
        """Where the look-ahead circle about (x, y) meets the path, first crossing past ``i``."""
        cur = self._cursor
        xs = cur.x
        ys = cur.y
        last = cur.n - 1
        ld2 = ld * ld
        dx = xs[i] - x
        dy = ys[i] - y
        if dx * dx + dy * dy >= ld2:
            if i == last:
                return self._beyond_end(x, y, ld)
            return self._along(i, ld)
        j = self._j
        if j <= i:
            # a fresh path (or a look-ahead index left behind): start where the arc length
            # from the nearest sample reaches l_d, which the circle crossing lies at or before
            j = bisect_left(cur.s, cur.s[i] + ld, i + 1)
            if j > last:
                j = last
        dx = xs[j] - x
        dy = ys[j] - y
        if dx * dx + dy * dy >= ld2:
            # walk back to the first sample outside the circle
            while j - 1 > i:
                dx = xs[j - 1] - x
                dy = ys[j - 1] - y
                if dx * dx + dy * dy < ld2:
                    break
                j -= 1
        else:
            while j < last:
                j += 1
                dx = xs[j] - x
                dy = ys[j] - y
                if dx * dx + dy * dy >= ld2:
                    break
            else:
                self._j = last
                return self._beyond_end(x, y, ld)  # the path ends inside the circle
        self._j = j
        # segment (j-1, j) crosses the circle: |p + t d| = ld, p inside, so one root in [0, 1]
        px = xs[j - 1] - x
        py = ys[j - 1] - y
        sx = xs[j] - xs[j - 1]
        sy = ys[j] - ys[j - 1]
        a = sx * sx + sy * sy
        b = px * sx + py * sy
        c = px * px + py * py - ld2
        disc = b * b - a * c
        t = (-b + math.sqrt(disc if disc > 0.0 else 0.0)) / a if a > 0.0 else 1.0
        return xs[j - 1] + t * sx, ys[j - 1] + t * sy

    def _beyond_end(self, x: float, y: float, ld: float) -> tuple[float, float]:
        """Where the circle meets the ray from the path's end along its final heading.

        If the circle misses the ray (the cart is farther than ``ld`` from it), the point ``ld``
        along the ray beyond the cart's projection on it.
        """
        cur = self._cursor
        last = cur.n - 1
        ex = cur.x[last]
        ey = cur.y[last]
        h = float(cur.path.heading_rad[last])
        ux = math.cos(h)
        uy = math.sin(h)
        px = ex - x
        py = ey - y
        b = px * ux + py * uy  # minus the cart's position along the ray
        disc = b * b - (px * px + py * py - ld * ld)
        if disc >= 0.0:
            t = -b + math.sqrt(disc)
        else:
            t = -b + ld
        if t < 0.0:
            t = 0.0
        return ex + t * ux, ey + t * uy

    def _along(self, i: int, ld: float) -> tuple[float, float]:
        """The path point ``ld`` of arc length past sample ``i`` (the cart is off the path)."""
        cur = self._cursor
        s = cur.s
        goal = s[i] + ld
        last = cur.n - 1
        j = i
        while j < last and s[j + 1] < goal:
            j += 1
        if j >= last:
            h = float(cur.path.heading_rad[last])
            rest = goal - s[last]
            return cur.x[last] + rest * math.cos(h), cur.y[last] + rest * math.sin(h)
        seg = s[j + 1] - s[j]
        t = (goal - s[j]) / seg if seg > 0.0 else 1.0
        self._j = j + 1
        return cur.x[j] + t * (cur.x[j + 1] - cur.x[j]), cur.y[j] + t * (cur.y[j + 1] - cur.y[j])
