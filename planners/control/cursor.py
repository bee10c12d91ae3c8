"""The windowed nearest-point search on a reference path that every tracker shares."""

from __future__ import annotations

import math
from bisect import bisect_right

import numpy as np

from planners.control.base import wrap_angle
from planners.types import Path


class PathCursor:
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
        hp = h0 + t * wrap_angle(h1 - h0)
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
