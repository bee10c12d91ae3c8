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

Equations and the readings chosen (the paper's flattening drops minus signs, roots and norms):

* :class:`PurePursuit`, Eq. 19-26. Eq. 19-21: the arc through the rear axle, tangent to the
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
* :class:`Stanley` (form ours, after Hoffmann et al. 2007): at the front axle,
  ``delta = psi + atan(k e / (k_soft + v))`` with ``psi`` the heading error and ``e`` the
  cross-track error (sign: steer towards the path). Reading (ours): the reference is the image of
  the rear-axle path at the front axle, ``p(s) + L t(s)``, whose tangent points along
  ``theta(s) + atan(L kappa(s))``; so the cart's reference point (the rear axle) is the one held on
  the path, as for the other three, and ``psi`` carries the curvature feed-forward.
* :class:`LQR` (form ours): path-frame error states ``x = [e, e_psi]`` (lateral offset of the rear
  axle, heading error), input ``w = kappa_cmd - kappa_ref`` (curvature about the feed-forward),
  small angles: ``e' = v e_psi``, ``e_psi' = v w``; exact zero-order-hold discretisation at the
  control period ``dt``: ``A = [[1, v dt], [0, 1]]``, ``B = [v^2 dt^2 / 2, v dt]``. Gains from
  the discrete algebraic Riccati equation (``scipy.linalg.solve_discrete_are``), cached per speed
  bin; ``delta = atan(L (kappa_ref - K x))``.
* :class:`MPC` (form ours): the same linearised kinematic bicycle in path coordinates, discretised
  in arc length with a fixed stage length ``ds`` (``e_{k+1} = e_k + ds e_psi_k + ds^2/2 (kappa_k -
  kappa_ref_k)``, ``e_psi_{k+1} = e_psi_k + ds (kappa_k - kappa_ref_k)``), input the path curvature
  ``kappa_k = tan(delta_k) / L``. In arc length the matrices do not depend on speed, so the QP is
  set up once in OSQP and each step only its vectors change (``q``, ``l``, ``u``), with warm start.
  Bounds: ``|kappa_k| <= tan(delta_max) / L`` is exactly ``|delta_k| <= delta_max``; the first
  input lies in ``[tan(delta_now - r dt), tan(delta_now + r dt)] / L``, exactly the steering-rate
  bound over one control period; later stages bound ``|kappa_k - kappa_{k-1}| <= r (ds / v) / L``,
  a conservative image of the rate bound (``|d delta / d kappa| <= L``). Cost: lateral and
  heading error, curvature away from the reference's, and curvature change. The returned angle is
  clamped into both bounds (it already satisfies them up to the solver's tolerance); if OSQP
  reports no solution, the previous plan shifted by one stage is used (``MPC.diagnostics``).
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
import osqp
import scipy.linalg
import scipy.sparse as sp

from planners.types import CartState, Path, VehicleGeometry

_TAU = 2.0 * math.pi

__all__ = [
    "LQR",
    "MPC",
    "LQRConfig",
    "MPCConfig",
    "MPCDiagnostics",
    "PathTracker",
    "PurePursuit",
    "PurePursuitConfig",
    "Stanley",
    "StanleyConfig",
    "adaptive_lookahead_m",
    "lqr_gain",
    "make_tracker",
]


def _wrap(a: float) -> float:
    return (a + math.pi) % _TAU - math.pi


def _check_state(state: CartState) -> tuple[float, float, float, float, float]:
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


class _PathCursor:
    """Windowed nearest-point search on one path, kept as plain Python lists for speed.

    ``full=False`` keeps positions and arc length only (pure pursuit needs no more), which makes
    adopting a new path cheaper.
    """

    __slots__ = ("path", "x", "y", "heading", "curvature", "s", "s_arr", "k_arr", "n", "i",
                 "window", "full")

    def __init__(self, window: int, full: bool = True) -> None:
        self.window = window
        self.full = full
        self.path: Path | None = None
        self.x: list[float] = []
        self.y: list[float] = []
        self.heading: list[float] = []
        self.curvature: list[float] = []
        self.s: list[float] = []
        self.s_arr = np.zeros(0)
        self.k_arr = np.zeros(0)
        self.n = 0
        self.i = 0

    def clear(self) -> None:
        self.path = None

    def bind(self, path: Path, qx: float, qy: float) -> bool:
        """Adopt a new path and seed the search with the sample nearest the query point.

        The seed is what one full scan (``np.hypot(...).argmin()``) gives; for a :class:`Path` it
        is usually found without one (:meth:`_seed_by_descent`). Returns True when the seed was
        proved the nearest sample by a margin, so :meth:`nearest` would not move from it.

        A :class:`Path` checked its own arrays (>= 2 finite samples of equal length) when it was
        built, so only other path-like objects have them checked again here.
        """
        x = path.x_m
        y = path.y_m
        h = path.heading_rad
        k = path.curvature_per_m
        s = path.s_m
        n = len(x)
        if n < 2:
            raise ValueError(f"path tracking needs a path of >= 2 points, got {n}")
        if type(path) is not Path:
            x, y, h, k, s = (np.asarray(a, dtype=float) for a in (x, y, h, k, s))
            if not (len(y) == len(h) == len(k) == len(s) == n):
                raise ValueError("path tracking needs path arrays of equal length")
            if not all(np.isfinite(a).all() for a in (x, y, h, k, s)):
                raise ValueError("path tracking got a path with non-finite values")
        self.x = x.tolist()
        self.y = y.tolist()
        if self.full:
            self.heading = h.tolist()
            self.curvature = k.tolist()
        sl = s.tolist()
        if not sl[-1] > sl[0]:
            raise ValueError("path tracking got a path of zero length")
        self.s = sl
        self.s_arr = s
        self.k_arr = k
        self.n = n
        i = self._seed_by_descent(qx, qy) if type(path) is Path else -1
        self.i = i if i >= 0 else int(np.hypot(x - qx, y - qy).argmin())
        self.path = path
        return i >= 0

    def _seed_by_descent(self, qx: float, qy: float) -> int:
        """The full scan's answer without the full scan, when it can be proved; else -1.

        The local planner's trajectory starts near the cart, so descending from sample 0 to the
        first local minimum of the distance usually finds the nearest sample in a few steps. That
        it is the *global* nearest (so the same index ``np.hypot(...).argmin()`` gives) is then
        proved from the arc length, which a :class:`Path` documents as ``s_m`` (non-decreasing
        and never shorter than the chord; the look-ahead search already relies on this): a sample
        at distance ``D`` from the query bounds every sample within ``D - r`` of arc length of it
        to be farther than ``r``, so the samples past the minimum are covered in jumps that grow
        with the distance (a handful of steps on a window of the path ahead). Samples before the
        minimum are farther by the descent itself. Every comparison keeps a margin ``tol`` above
        rounding, so near-ties (and any sample the bound cannot clear, e.g. a path that comes back
        close to the query) return -1 and the caller does the full scan.
        """
        xs = self.x
        ys = self.y
        s = self.s
        n = self.n
        dx = xs[0] - qx
        dy = ys[0] - qy
        d2 = dx * dx + dy * dy
        prev = math.inf  # squared distance of the sample before i
        i = 0
        while i + 1 < n:
            dx = xs[i + 1] - qx
            dy = ys[i + 1] - qy
            d = dx * dx + dy * dy
            if d >= d2:
                break
            prev = d2
            d2 = d
            i += 1
        r = math.sqrt(d2)
        tol = 1e-9 * (1.0 + abs(qx) + abs(qy) + abs(s[0]) + abs(s[-1]))
        if i > 0 and not math.sqrt(prev) > r + tol:
            return -1  # the samples before i fall strictly in distance, down to prev's
        k = n - 1
        while k > i:
            dx = xs[k] - qx
            dy = ys[k] - qy
            gap = math.sqrt(dx * dx + dy * dy) - r - tol
            if gap <= 0.0:
                return -1
            # every sample i < j < k with s[j] > s[k] - gap is farther than r + tol
            k = bisect_right(s, s[k] - gap, i + 1, k) - 1
        return i

    def nearest(self, qx: float, qy: float) -> int:
        """Index of the nearest sample, by descent from the last one (at most ``window`` moves)."""
        xs = self.x
        ys = self.y
        i = self.i
        dx = xs[i] - qx
        dy = ys[i] - qy
        d_i = dx * dx + dy * dy
        last = self.n - 1
        lim = i + self.window
        moved = False
        while i < last and i < lim:
            dx = xs[i + 1] - qx
            dy = ys[i + 1] - qy
            d = dx * dx + dy * dy
            if d > d_i:
                break
            i += 1
            d_i = d
            moved = True
        if not moved:
            lim = i - self.window
            while i > 0 and i > lim:
                dx = xs[i - 1] - qx
                dy = ys[i - 1] - qy
                d = dx * dx + dy * dy
                if d >= d_i:
                    break
                i -= 1
                d_i = d
        self.i = i
        return i

    def project(self, qx: float, qy: float) -> tuple[float, float, float, float]:
        """Projection on the polyline near the nearest sample.

        Returns (arc length s, signed lateral offset e (left of the path positive), path heading,
        path curvature) at the projected point; past either end it clamps to the end point.
        """
        i = self.nearest(qx, qy)
        xs = self.x
        ys = self.y
        last = self.n - 1
        j = i if i < last else i - 1
        t = self._seg_t(j, qx, qy)
        if t < 0.0 and j > 0:
            j -= 1
            t = self._seg_t(j, qx, qy)
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
        px = xs[j] + t * (xs[j + 1] - xs[j])
        py = ys[j] + t * (ys[j + 1] - ys[j])
        h0 = self.heading[j]
        h1 = self.heading[j + 1]
        k0 = self.curvature[j]
        k1 = self.curvature[j + 1]
        hp = h0 + t * _wrap(h1 - h0)
        kp = k0 + t * (k1 - k0)
        sp_ = self.s[j] + t * (self.s[j + 1] - self.s[j])
        e = -math.sin(hp) * (qx - px) + math.cos(hp) * (qy - py)
        return sp_, e, hp, kp

    def _seg_t(self, j: int, qx: float, qy: float) -> float:
        x0 = self.x[j]
        y0 = self.y[j]
        sx = self.x[j + 1] - x0
        sy = self.y[j + 1] - y0
        l2 = sx * sx + sy * sy
        if l2 <= 1e-18:
            return 0.0
        return ((qx - x0) * sx + (qy - y0) * sy) / l2


# --------------------------------------------------------------------------- pure pursuit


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

    def __post_init__(self) -> None:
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
        self._cursor = _PathCursor(self.config.search_window, full=False)
        self._j = 0
        c = self.config
        self._v1 = c.speed_low_mps
        self._v2 = c.speed_high_mps
        self._lmin = c.lookahead_min_m
        self._lmax = c.lookahead_max_m
        self._kv = c.lookahead_gain_s
        self._l0 = c.lookahead_offset_m
        self._two_l = 2.0 * self.geometry.wheelbase_m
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
        x, y, h, v, _ = _check_state(state)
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
        delta = math.atan(self._two_l * sin_a / ld)  # Eq. 22
        dmax = self._dmax
        if delta > dmax:
            return dmax
        if delta < -dmax:
            return -dmax
        return delta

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


# --------------------------------------------------------------------------- Stanley


@dataclass(frozen=True)
class StanleyConfig:
    """Stanley at the front axle; the paper gives its form only by name, so all values are ours."""

    cross_track_gain_per_s: float = 1.5  # k (ours)
    softening_mps: float = 0.3  # k_soft (ours): keeps the gain finite at standstill
    search_window: int = 50  # (ours)

    def __post_init__(self) -> None:
        if self.cross_track_gain_per_s <= 0.0 or self.softening_mps <= 0.0:
            raise ValueError("StanleyConfig gains must be > 0")
        if self.search_window < 1:
            raise ValueError(f"search_window must be >= 1, got {self.search_window}")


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
        self._cursor = _PathCursor(self.config.search_window)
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
        hp = a0 + t * _wrap(a1 - a0)
        e = -math.sin(hp) * (fx - x0 - t * sx) + math.cos(hp) * (fy - y0 - t * sy)
        return e, hp

    def steer(self, state: CartState, path: Path) -> float:
        x, y, h, v, _ = _check_state(state)
        fx = x + self._L * math.cos(h)
        fy = y + self._L * math.sin(h)
        cur = self._cursor
        if path is not cur.path:
            cur.bind(path, x, y)
        i = self._image_nearest(cur.nearest(x, y), fx, fy)
        e, hp = self._image_project(i, fx, fy)
        delta = _wrap(hp - h) - math.atan(self._k * e / (self._soft + abs(v)))
        dmax = self._dmax
        if delta > dmax:
            return dmax
        if delta < -dmax:
            return -dmax
        return delta


# --------------------------------------------------------------------------- LQR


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
        for name in ("lateral_weight_per_m2", "curvature_weight_m2", "control_period_s",
                     "speed_bin_mps", "min_speed_mps"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"LQRConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.heading_weight_per_rad2 < 0.0:
            raise ValueError("LQRConfig.heading_weight_per_rad2 must be >= 0")
        if self.search_window < 1:
            raise ValueError(f"search_window must be >= 1, got {self.search_window}")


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
        self._cursor = _PathCursor(self.config.search_window)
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
        x, y, h, v, _ = _check_state(state)
        cur = self._cursor
        if path is not cur.path:
            cur.bind(path, x, y)
        _, e, hp, kp = cur.project(x, y)
        ke, kpsi = self.gain(v)
        kappa = kp - ke * e - kpsi * _wrap(h - hp)
        delta = math.atan(self._L * kappa)
        dmax = self._dmax
        if delta > dmax:
            return dmax
        if delta < -dmax:
            return -dmax
        return delta


# --------------------------------------------------------------------------- MPC


@dataclass(frozen=True)
class MPCConfig:
    """Linear MPC in arc length; the paper names MPC only, so all values are ours."""

    horizon_steps: int = 25  # N (ours)
    stage_length_m: float = 0.1  # ds (ours): ~one control period of travel at cruise
    lateral_weight_per_m2: float = 1.0  # (ours)
    heading_weight_per_rad2: float = 0.5  # (ours)
    terminal_weight_factor: float = 5.0  # terminal state weight over the stage weight (ours)
    curvature_weight_m2: float = 0.05  # on kappa - kappa_ref (ours)
    curvature_change_weight_m2: float = 0.5  # on kappa_k - kappa_{k-1} (ours)
    control_period_s: float = 0.1  # time the first input is held (ours: 10 Hz control)
    min_speed_mps: float = 0.1  # speed used for the rate bound below this (ours)
    eps_abs: float = 1e-5  # OSQP tolerances (ours)
    eps_rel: float = 1e-5
    max_iter: int = 400
    check_termination_iters: int = 5  # OSQP checks convergence this often (ours; warm starts
    # usually converge within the first check)
    search_window: int = 50  # (ours)

    def __post_init__(self) -> None:
        if self.horizon_steps < 2:
            raise ValueError(f"MPCConfig.horizon_steps must be >= 2, got {self.horizon_steps}")
        for name in ("stage_length_m", "lateral_weight_per_m2", "control_period_s",
                     "min_speed_mps", "eps_abs", "eps_rel", "curvature_weight_m2"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"MPCConfig.{name} must be > 0, got {getattr(self, name)}")
        if min(self.heading_weight_per_rad2, self.terminal_weight_factor,
               self.curvature_change_weight_m2) < 0.0:
            raise ValueError("MPCConfig weights must be >= 0")
        if min(self.max_iter, self.search_window, self.check_termination_iters) < 1:
            raise ValueError(
                "MPCConfig.max_iter, search_window and check_termination_iters must be >= 1"
            )


@dataclass
class MPCDiagnostics:
    """What the last MPC solve did (for tests and benchmarks)."""

    status: str = ""
    iterations: int = 0
    used_fallback: bool = False
    raw_steer_rad: float = math.nan  # the QP's first input, before the final clamp
    planned_curvature_per_m: np.ndarray = field(default_factory=lambda: np.zeros(0))


class MPC:
    """Linear MPC with steering-angle and steering-rate bounds, one OSQP problem warm-started."""

    def __init__(
        self, config: MPCConfig | None = None, geometry: VehicleGeometry | None = None
    ) -> None:
        self.config = config or MPCConfig()
        self.geometry = geometry or VehicleGeometry()
        c = self.config
        g = self.geometry
        self._cursor = _PathCursor(c.search_window)
        self._L = g.wheelbase_m
        self._dmax = g.max_steer_rad
        self._rate = g.max_steer_rate_radps
        self._kmax = math.tan(g.max_steer_rad) / g.wheelbase_m
        n_h = c.horizon_steps
        self._n_h = n_h
        self._ds = c.stage_length_m
        self._offsets = c.stage_length_m * np.arange(n_h)
        self.diagnostics = MPCDiagnostics()
        self._build()

    # variables z = [e_0..e_N, psi_0..psi_N, kappa_0..kappa_{N-1}]
    def _build(self) -> None:
        c = self.config
        n_h = self._n_h
        ds = self._ds
        nx = n_h + 1
        self._ie = 0
        self._ip = nx
        self._ik = 2 * nx
        nz = 2 * nx + n_h
        # cost 1/2 z' P z + q' z
        w_e = np.full(nx, c.lateral_weight_per_m2)
        w_p = np.full(nx, c.heading_weight_per_rad2)
        w_e[0] = w_p[0] = 0.0
        w_e[-1] *= c.terminal_weight_factor
        w_p[-1] *= c.terminal_weight_factor
        rd = c.curvature_change_weight_m2
        diag_k = np.full(n_h, c.curvature_weight_m2 + 2.0 * rd)
        diag_k[-1] -= rd  # the last input has one change term after it fewer
        p_kk = sp.diags([2.0 * diag_k, np.full(n_h - 1, -2.0 * rd)], [0, 1])
        p_mat = sp.block_diag([sp.diags(2.0 * w_e), sp.diags(2.0 * w_p), p_kk], format="csc")
        p_mat = sp.triu(p_mat, format="csc")
        # dynamics: x_{k+1} - A x_k - B kappa_k = -B kappa_ref_k
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []

        def put(r: int, col: int, val: float) -> None:
            rows.append(r)
            cols.append(col)
            vals.append(val)

        b_e = 0.5 * ds * ds
        b_p = ds
        # rows 0..1: initial state; rows 2..: dynamics, e then psi per stage
        put(0, self._ie, 1.0)
        put(1, self._ip, 1.0)
        for k in range(n_h):
            re = 2 + 2 * k
            rp = re + 1
            put(re, self._ie + k + 1, 1.0)
            put(re, self._ie + k, -1.0)
            put(re, self._ip + k, -ds)
            put(re, self._ik + k, -b_e)
            put(rp, self._ip + k + 1, 1.0)
            put(rp, self._ip + k, -1.0)
            put(rp, self._ik + k, -b_p)
        n_eq = 2 + 2 * n_h
        # curvature bounds, then curvature-change bounds for k >= 1
        for k in range(n_h):
            put(n_eq + k, self._ik + k, 1.0)
        n_rate0 = n_eq + n_h
        for k in range(1, n_h):
            put(n_rate0 + k - 1, self._ik + k, 1.0)
            put(n_rate0 + k - 1, self._ik + k - 1, -1.0)
        m = n_rate0 + n_h - 1
        a_mat = sp.csc_matrix((vals, (rows, cols)), shape=(m, nz))
        self._b_e = b_e
        self._b_p = b_p
        self._n_eq = n_eq
        self._n_rate0 = n_rate0
        self._q = np.zeros(nz)
        self._l = np.zeros(m)
        self._u = np.zeros(m)
        self._l[n_eq:n_rate0] = -self._kmax
        self._u[n_eq:n_rate0] = self._kmax
        self._solver = osqp.OSQP()
        self._solver.setup(
            p_mat, self._q, a_mat, self._l, self._u,
            verbose=False, warm_starting=True, polishing=False,
            eps_abs=c.eps_abs, eps_rel=c.eps_rel, max_iter=c.max_iter,
            check_termination=c.check_termination_iters,
        )
        self._nz = nz
        self._m = m
        self._prev_plan: np.ndarray | None = None

    def reset(self) -> None:
        self._cursor.clear()
        self._solver.warm_start(x=np.zeros(self._nz), y=np.zeros(self._m))
        self._prev_plan = None
        self.diagnostics = MPCDiagnostics()

    def steer(self, state: CartState, path: Path) -> float:
        x, y, h, v, d_now = _check_state(state)
        cur = self._cursor
        if path is not cur.path:
            cur.bind(path, x, y)
        s0, e, hp, _ = cur.project(x, y)
        c = self.config
        n_h = self._n_h
        k_ref = np.interp(s0 + self._offsets, cur.s_arr, cur.k_arr)
        # bounds on the first input: the exact steering-rate window over one control period
        step = self._rate * c.control_period_s
        dmax = self._dmax
        d_now = min(max(d_now, -dmax), dmax)
        lo_d = max(d_now - step, -dmax)
        hi_d = min(d_now + step, dmax)
        lo_k = math.tan(lo_d) / self._L
        hi_k = math.tan(hi_d) / self._L
        k_now = math.tan(d_now) / self._L
        l = self._l
        u = self._u
        q = self._q
        e_psi = _wrap(h - hp)
        l[0] = u[0] = e
        l[1] = u[1] = e_psi
        l[2:self._n_eq:2] = -self._b_e * k_ref
        l[3:self._n_eq:2] = -self._b_p * k_ref
        u[2:self._n_eq] = l[2:self._n_eq]
        n0 = self._n_eq
        l[n0] = lo_k
        u[n0] = hi_k
        dk = self._rate * (self._ds / max(abs(v), c.min_speed_mps)) / self._L
        l[self._n_rate0:] = -dk
        u[self._n_rate0:] = dk
        ik = self._ik
        q[ik:] = -2.0 * c.curvature_weight_m2 * k_ref
        q[ik] -= 2.0 * c.curvature_change_weight_m2 * k_now
        self._solver.update(q=q, l=l, u=u)
        res = self._solver.solve(raise_error=False)
        status = res.info.status_val
        diag = MPCDiagnostics(status=str(res.info.status), iterations=int(res.info.iter))
        if status == 1 or status == 2:  # solved / solved inaccurate
            plan = res.x[ik:ik + n_h]
            kappa = float(plan[0])
            self._prev_plan = plan.copy()
        elif self._prev_plan is not None and len(self._prev_plan) > 1:
            # keep the previous plan, shifted by one stage
            plan = np.r_[self._prev_plan[1:], self._prev_plan[-1]]
            kappa = float(plan[0])
            self._prev_plan = plan
            diag.used_fallback = True
        else:
            plan = k_ref.copy()
            kappa = float(k_ref[0])
            diag.used_fallback = True
        delta = math.atan(self._L * kappa)
        diag.raw_steer_rad = delta
        diag.planned_curvature_per_m = plan
        self.diagnostics = diag
        # the final clamp: the QP already holds these up to its tolerance
        if delta > hi_d:
            return hi_d
        if delta < lo_d:
            return lo_d
        return delta


def make_tracker(name: str, geometry: VehicleGeometry | None = None) -> PathTracker:
    """A controller with its default config, by name: pure_pursuit, stanley, lqr or mpc."""
    kinds: dict[str, type] = {
        "pure_pursuit": PurePursuit,
        "stanley": Stanley,
        "lqr": LQR,
        "mpc": MPC,
    }
    if name not in kinds:
        raise ValueError(f"unknown tracker {name!r}; choose one of {sorted(kinds)}")
    return kinds[name](geometry=geometry)
