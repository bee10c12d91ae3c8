"""The route the cart is asked to drive: a polyline in the world frame, with arc length.

The env uses it for route-relative observations (cross-track and heading error, curvature ahead,
distance to go), for progress reward, for the goal test and for the longitudinal gaps of SPEC.md
("measured along the cart's path"). Waypoints are densified to ``spacing_m``; curvature is the
heading change over a window of ``curvature_window_m`` (ours), so a corner of the polyline reads
as a finite bend instead of a spike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from greenspray_env.geometry import project_on_polyline


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True, eq=False)
class Route:
    """A densified polyline with arc length ``s_m``, heading and windowed curvature."""

    waypoints: np.ndarray  # (K, 2) as given
    spacing_m: float = 0.1
    curvature_window_m: float = 1.0
    corner_radius_m: float = 0.0  # round each interior corner with an arc of this radius (ours)
    xy: np.ndarray = field(init=False, repr=False)
    s_m: np.ndarray = field(init=False, repr=False)
    heading_rad: np.ndarray = field(init=False, repr=False)
    curvature_per_m: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        r = self.corner_radius_m
        if isinstance(r, bool | np.bool_) or not isinstance(r, int | float | np.integer | np.floating) \
                or not (math.isfinite(r) and r >= 0):  # a trial: -1 and NaN were taken as 0 (no fillets)
            raise ValueError(f"route corner_radius_m must be a finite number of metres >= 0 (0: sharp corners), "
                             f"got {r!r}")
        wp = np.asarray(self.waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2 or len(wp) < 2:
            raise ValueError(f"a route needs at least two (x, y) waypoints, got shape {wp.shape}")
        if not np.all(np.isfinite(wp)):
            raise ValueError("route waypoints must be finite")
        seg = np.hypot(*np.diff(wp, axis=0).T)
        if np.any(seg < 1e-6):
            raise ValueError("route has repeated consecutive waypoints")
        if self.corner_radius_m > 0 and len(wp) > 2:
            wp = _fillet(wp, self.corner_radius_m, self.spacing_m)
            seg = np.hypot(*np.diff(wp, axis=0).T)
        s_wp = np.r_[0.0, np.cumsum(seg)]
        n = max(2, int(math.ceil(s_wp[-1] / self.spacing_m)) + 1)
        s = np.linspace(0.0, s_wp[-1], n)
        xy = np.column_stack([np.interp(s, s_wp, wp[:, 0]), np.interp(s, s_wp, wp[:, 1])])
        d = np.diff(xy, axis=0)
        head = np.arctan2(d[:, 1], d[:, 0])
        head = np.r_[head, head[-1]]
        uw = np.unwrap(head)
        w = max(1, int(round(0.5 * self.curvature_window_m / self.spacing_m)))
        idx = np.arange(n)
        lo, hi = np.clip(idx - w, 0, n - 1), np.clip(idx + w, 0, n - 1)
        curv = (uw[hi] - uw[lo]) / np.maximum(s[hi] - s[lo], 1e-9)
        object.__setattr__(self, "_heading_unwrapped", uw)
        object.__setattr__(self, "_curvature_list", curv.tolist())
        object.__setattr__(self, "_ds", float(s[1] - s[0]))
        given = np.array(self.waypoints, dtype=float)  # the corners as given, not the fillets' samples
        arrays = (("waypoints", given), ("xy", xy), ("s_m", s), ("heading_rad", head), ("curvature_per_m", curv))
        for name, val in arrays:
            val.setflags(write=False)
            object.__setattr__(self, name, val)

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])

    @property
    def goal_xy(self) -> tuple[float, float]:
        return float(self.xy[-1, 0]), float(self.xy[-1, 1])

    def project(
        self, x: float, y: float, hint: int | None = None, window: int = 60, clamp: bool = True
    ) -> tuple[int, float, float]:
        """Nearest route sample to (x, y): ``(index, s_m, signed lateral offset)``.

        The offset is positive to the left of the route. With ``hint`` (the previous index) only
        a window around it is searched, so tracking costs O(window) per step. With ``clamp=False``
        a point before the start or past the end gets an arc length outside ``[0, length]``
        (measured along the first or last heading).
        """
        n = len(self.s_m)
        if hint is None:
            lo, hi = 0, n
        else:
            lo, hi = max(0, hint - window), min(n, hint + window + 1)
        i, s_here, lateral = project_on_polyline(self.xy, self.heading_rad, self.s_m, float(x), float(y), lo, hi)
        if clamp:
            s_here = min(max(s_here, 0.0), self.length_m)
        return i, s_here, lateral

    def project_many(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised :meth:`project` over points (P, 2), full search: (index, s, lateral)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        d2 = ((self.xy[None, :, :] - xy[:, None, :]) ** 2).sum(axis=2)
        i = np.argmin(d2, axis=1)
        h = self.heading_rad[i]
        c, s = np.cos(h), np.sin(h)
        dx, dy = xy[:, 0] - self.xy[i, 0], xy[:, 1] - self.xy[i, 1]
        along = c * dx + s * dy
        lateral = -s * dx + c * dy
        return i, np.clip(self.s_m[i] + along, 0.0, self.length_m), lateral

    def curvature_at(self, s_m: np.ndarray) -> np.ndarray:
        """Curvature (1/m) at arc lengths, clamped to the route."""
        return np.interp(s_m, self.s_m, self.curvature_per_m)

    def curvature_at_scalar(self, s_m: float) -> float:
        """:meth:`curvature_at` for one arc length, without numpy's per-call overhead (the samples
        are evenly spaced, so the interval is found by division)."""
        k = self._curvature_list
        f = s_m / self._ds
        if f <= 0.0:
            return k[0]
        i = int(f)
        if i >= len(k) - 1:
            return k[-1]
        w = f - i
        return k[i] * (1.0 - w) + k[i + 1] * w

    def sample(self, s_m: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Position, heading and curvature at arc length(s), clamped to the route."""
        s_m = np.clip(s_m, 0.0, self.length_m)
        x = np.interp(s_m, self.s_m, self.xy[:, 0])
        y = np.interp(s_m, self.s_m, self.xy[:, 1])
        h = _wrap(np.interp(s_m, self.s_m, self._heading_unwrapped))
        k = np.interp(s_m, self.s_m, self.curvature_per_m)
        return x, y, h, k


def corner_arcs(wp: np.ndarray, radius: float) -> list[tuple[int, float, float, float] | None]:
    """Per interior waypoint ``i`` (1 .. n-2), its fillet as :class:`Route` rounds it: (i, turn,
    tangent length, arc radius), or None where the route runs straight on. The tangent length is
    ``radius * tan(turn / 2)`` clipped to half of each leg, so neighbouring arcs never overlap, and
    corners close together get arcs tighter than ``radius`` (the scenario loader refuses those
    below the cart's turning radius)."""
    seg = np.diff(wp, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    u = seg / seg_len[:, None]
    out: list[tuple[int, float, float, float] | None] = []
    for i in range(1, len(wp) - 1):
        u1, u2 = u[i - 1], u[i]
        turn = math.atan2(u1[0] * u2[1] - u1[1] * u2[0], float(u1 @ u2))
        if abs(turn) < 1e-6:
            out.append(None)
            continue
        t = min(radius * math.tan(0.5 * abs(turn)), 0.5 * seg_len[i - 1], 0.5 * seg_len[i])
        out.append((i, turn, t, t / math.tan(0.5 * abs(turn))))
    return out


def _fillet(wp: np.ndarray, radius: float, spacing: float) -> np.ndarray:
    """Replace each interior corner by a tangent circular arc (:func:`corner_arcs`)."""
    seg = np.diff(wp, axis=0)
    u = seg / np.hypot(seg[:, 0], seg[:, 1])[:, None]
    out = [wp[0]]
    for k, arc in enumerate(corner_arcs(wp, radius)):
        i = k + 1
        if arc is None:
            out.append(wp[i])
            continue
        _, turn, t, r = arc
        u1 = u[i - 1]
        a = wp[i] - t * u1
        left = np.array([-u1[1], u1[0]]) * math.copysign(1.0, turn)
        centre = a + r * left
        n = max(2, int(math.ceil(r * abs(turn) / spacing)) + 1)
        phi0 = math.atan2(a[1] - centre[1], a[0] - centre[0])
        phis = phi0 + np.linspace(0.0, turn, n)
        out.extend(np.column_stack([centre[0] + r * np.cos(phis), centre[1] + r * np.sin(phis)]))
    out.append(wp[-1])
    pts = np.asarray(out)
    keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-9]
    return pts[keep]


def route_from(waypoints: Sequence[Sequence[float]] | np.ndarray | Route, corner_radius_m: float = 0.0) -> Route:
    """A :class:`Route` from waypoints (or the route itself)."""
    if isinstance(waypoints, Route):
        return waypoints
    return Route(np.asarray(waypoints, float), corner_radius_m=corner_radius_m)
