"""Redundant turning-point removal and adaptive cubic Bézier corners (paper section 2.2, (2)-(3)).

Turning-point removal (Fig 2, 3): turning points are the raw grid path's vertices where the
discrete second difference of the cell sequence is non-zero. From the start, link to each
turning point in turn; while the straight link is free, the path between is dropped; at the
first blocked link the last reachable point becomes the new anchor; on to the goal.
"Free" is footprint-aware (ours, as SPEC.md asks): the link is sampled on the clearance map and
every sample must keep ``half_width + safety_margin + corner_allowance`` from obstacles, so
driving straight along it keeps the cart's whole width plus a margin clear, and the corner
curves that follow have room to cut inside the corner. Where the free space is narrower than
that (a tight passage), the required clearance is lowered step by step for that anchor only,
never below the footprint circles' radius (ours). If even the next turning point cannot be linked, it is
taken as it is (the raw path is straight between consecutive turning points).

Smoothing (Eq. 3-7, Fig 4): at each remaining corner B with incoming direction u1 and
outgoing u2, a cubic Bézier ``q(tau) = (1-tau)^3 P0 + 3 tau (1-tau)^2 P1 + 3 tau^2 (1-tau) P2
+ tau^3 P3`` (Eq. 3) with ``P0 = B - d u1``, ``P1 = B - (1-lam) d u1``, ``P2 = B + (1-lam) d u2``,
``P3 = B + d u2``: the ends lie on the adjacent segments and the end tangents along them (Eq. 4,
5), so the path is tangent-continuous by construction. With ``lam = 1`` (P1 = P2 = B) the end
curvature is zero and the path is also curvature-continuous (ours: we try several ``lam``).
Curvature along the curve is Eq. 6, ``k = (x' y'' - y' x'') / (x'^2 + y'^2)^(3/2)``; Eq. 7
as printed has 3/4, we use the cubic's end curvature
``k(0) = (2/3) |(P1 - P0) x (P2 - P1)| / |P1 - P0|^3`` (SPEC.md), which here is
``(2/3) (1-lam) sin(theta) / (lam^2 d)``. "Adaptive" (ours in detail): the spread ``d`` starts
at the most the adjacent segments allow (half of a segment shared by two corners, all of one
that ends at the start or goal) and shrinks geometrically; of the candidates whose peak
curvature (sampled Eq. 6) is within the cart's limit and whose footprint stays clear, the one
with the smallest peak curvature is kept. A corner with no such candidate keeps the least
curved collision-free one, or, if none is collision-free, the sharp vertex itself (peak
curvature reported as infinite), and is counted in ``infeasible_corners`` (never silently).

Corner repair (ours): where A* bent round an obstacle (the U-turn round a bed end), the anchors
lie a few decimetres apart and their corners have no room for the turning radius. Such a run of
anchors is replaced by one vertex where the lines into and out of it meet (one curve with longer
legs), or, for a turn of more than 100 degrees, by a rectangular U-turn whose two corners share
the cross leg; the shortest replacement whose corners are all feasible and whose links keep
their clearance wins (:func:`_repair`). Only what still fails is counted infeasible.

Collision checks use the footprint as circles along the cart's axis (paper Fig 8,
``VehicleGeometry.footprint_circles``) at the sampled pose, plus the reference-point clearance
``half_width + safety_margin`` (relaxed to the adjacent links' own clearance in narrow spaces).
The clearance lookups along links, the candidate evaluation of a corner and the repair's quick
tests of its candidates run as numba kernels (ours, for speed: the same bilinear lookup, the same
choice as the numpy formulation and the same answers as :meth:`_Ctx.room_ok`, the Python
statement of the room test, which the tests compare them with).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from planners.grid import OccupancyGrid
from planners.types import Path, PlanningError, VehicleGeometry
from planners.validation import check_fields

_VEHICLE = VehicleGeometry()  # the default cart (a frozen value, not a tunable)


class SmoothingError(PlanningError):
    """The input polyline cannot be smoothed (too few distinct points, off the map)."""


@dataclass(frozen=True)
class SmoothingConfig:
    """Turning-point removal and Bézier corner settings (all ours where the paper is silent)."""

    #: clearance beyond the half-width the smoothed path keeps where space allows (m);
    #: 0.1 m matches the "dangerous points" threshold of Table 2's reproduction.
    safety_margin_m: float = 0.1
    #: extra clearance the straight links keep, so corner curves have room to cut inside (m).
    corner_allowance_m: float = 0.15
    #: relaxation steps of the link clearance in narrow spaces (fractions of the margin kept).
    relax_fractions: tuple[float, ...] = (1.0, 0.5, 0.0)
    #: sampling step along links and curves for collision checks (m); None: half a grid cell.
    check_step_m: float | None = None
    #: number of footprint circles along the axis for pose checks.
    footprint_circles: int = 7
    #: curvature limit (1/m); None: the vehicle's steering limit.
    max_curvature_per_m: float | None = None
    #: number of candidate spreads per corner and their geometric ratio.
    n_spreads: int = 14
    spread_ratio: float = 0.85
    #: handle ratios lam tried at each corner (1.0: curvature-continuous ends).
    handle_ratios: tuple[float, ...] = (1.0, 0.8, 0.65, 0.55)
    #: tau samples per candidate curve for curvature and collision.
    curve_samples: int = 24
    #: output sample spacing (m).
    sample_spacing_m: float = 0.05
    #: repair infeasible corners by merging them with their neighbours (ours, see ``_repair``).
    repair_corners: bool = True
    #: most consecutive anchors one repair replaces.
    repair_max_window: int = 4
    #: U-turn templates: step (m) and reach beyond the replaced anchors (m) of the turn's far side.
    uturn_step_m: float = 0.2
    uturn_reach_m: float = 2.0
    #: most candidate repairs whose curves are evaluated per infeasible corner, and per call.
    repair_max_evaluations: int = 40
    repair_max_total_evaluations: int = 120
    #: most candidate repairs given the quick room test per call (bounds the time).
    repair_max_checks: int = 1500

    def __post_init__(self) -> None:
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        if self.safety_margin_m < 0 or self.corner_allowance_m < 0:
            raise ValueError("SmoothingConfig margins must be >= 0")
        if self.footprint_circles < 1 or self.n_spreads < 1 or self.curve_samples < 4:
            raise ValueError("SmoothingConfig: footprint_circles, n_spreads >= 1, curve_samples >= 4")
        if not 0 < self.spread_ratio < 1:
            raise ValueError(f"SmoothingConfig.spread_ratio must be in (0, 1), got {self.spread_ratio}")
        if not self.handle_ratios or not all(0 < lam <= 1 for lam in self.handle_ratios):
            raise ValueError("SmoothingConfig.handle_ratios must be non-empty, each in (0, 1]")
        if self.sample_spacing_m <= 0 or (self.check_step_m is not None and self.check_step_m <= 0):
            raise ValueError("SmoothingConfig spacings must be > 0")


@dataclass(frozen=True, eq=False)
class SmoothingResult:
    """The smoothed path and what the two stages did."""

    path: Path
    anchors_xy: np.ndarray  # (K, 2) polyline after turning-point removal
    n_turning_points: int  # in the raw path (second difference non-zero)
    n_corners: int  # corners smoothed
    infeasible_corners: int  # corners where no candidate met both curvature and clearance
    peak_curvature_per_m: float
    time_s: float


# ---------------------------------------------------------------------------- footprint
def footprint_margin(
    grid: OccupancyGrid,
    xy: np.ndarray,
    heading_rad: np.ndarray,
    vehicle: VehicleGeometry,
    n_circles: int = 7,
    s_m: np.ndarray | None = None,
) -> np.ndarray:
    """Per pose, the least ``clearance - radius`` over the footprint circles (m); >= 0 is clear.

    With ``s_m`` (the poses' arc lengths along a route), circles that would lie before the
    route's start or beyond its end are left out: the body over the route is checked, the space
    past the goal is the caller's choice of goal.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    h = np.asarray(heading_rad, dtype=float).reshape(-1)
    offsets, radius = vehicle.footprint_circles(n_circles)
    c = np.cos(h)[:, None]
    s = np.sin(h)[:, None]
    cx = xy[:, 0:1] + offsets[None, :] * c
    cy = xy[:, 1:2] + offsets[None, :] * s
    m = grid.clearance_at(np.stack([cx, cy], axis=-1)) - radius
    if s_m is not None:
        pos = np.asarray(s_m, dtype=float)[:, None] + offsets[None, :]
        m = np.where((pos < -1e-9) | (pos > float(s_m[-1]) + 1e-9), np.inf, m)
    return m.min(axis=1)


def path_footprint_margin(
    grid: OccupancyGrid, path: Path, vehicle: VehicleGeometry, n_circles: int = 7
) -> np.ndarray:
    """:func:`footprint_margin` along a :class:`Path` (body over the route only)."""
    return footprint_margin(grid, path.xy, path.heading_rad, vehicle, n_circles, path.s_m)


# ---------------------------------------------------------------------------- turning points
def turning_point_indices(xy: np.ndarray) -> np.ndarray:
    """Indices of the vertices where the discrete second difference is non-zero (Fig 2).

    For a grid path the step vectors are compared exactly up to rounding: a vertex turns where
    the unit steps before and after it differ by more than :func:`_direction_noise` (summed over
    x and y; a zero step counts as the zero vector). Compiled (:func:`_turning_mask`, ours).
    """
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 3:
        return np.zeros(0, dtype=np.intp)
    return np.flatnonzero(_turning_mask(np.ascontiguousarray(xy), _coordinate_ulp(xy))) + 1


def _coordinate_ulp(xy: np.ndarray) -> float:
    """The rounding of the largest coordinate of ``xy`` (m): ``eps * max |x|, |y|``. Ours: the
    unit steps between points far from the world origin carry it (see :func:`_direction_noise`)."""
    return float(np.finfo(float).eps * np.abs(xy).max()) if xy.size else 0.0


@njit(cache=True, inline="always")
def _direction_noise(ulp, h1, h2):  # pragma: no cover - compiled
    """How far two unit steps of lengths ``h1`` and ``h2`` may differ by rounding alone (summed
    over x and y, or as a cross product): 1e-9, plus ``8 ulp (1/h1 + 1/h2)`` (ours). A point
    ``ulp`` from its intended place turns a 0.1 m step's direction by about ``ulp / 0.1``: at the
    world origin that is 1e-15 and the 1e-9 alone decides, as before; 5300 km from it (UTM
    northings) it is 1e-8, and without the second term every cell of a straight grid run came
    out a turning point (a new user's trial: the same layout's path 21.07 m long there, 21.96 m
    at the origin)."""
    extra = 0.0
    if h1 > 0:
        extra += 1.0 / h1
    if h2 > 0:
        extra += 1.0 / h2
    return 1e-9 + 8.0 * ulp * extra


@njit(cache=True)
def _turning_mask(xy, ulp):  # pragma: no cover - compiled
    """Per inner vertex of ``xy`` (N >= 3), whether it turns (see :func:`turning_point_indices`):
    numpy's ``np.abs(np.diff(u, axis=0)).sum(axis=1) > tol`` on the unit steps ``u``, ``tol``
    :func:`_direction_noise` of the two steps (``ulp``: :func:`_coordinate_ulp` of ``xy``)."""
    n = xy.shape[0]
    u = np.zeros((n - 1, 2))
    length = np.zeros(n - 1)
    for k in range(n - 1):
        dx = xy[k + 1, 0] - xy[k, 0]
        dy = xy[k + 1, 1] - xy[k, 1]
        h = math.hypot(dx, dy)
        length[k] = h
        if h > 0:
            u[k, 0] = dx / h
            u[k, 1] = dy / h
    out = np.empty(n - 2, dtype=np.bool_)
    for k in range(n - 2):
        tol = _direction_noise(ulp, length[k], length[k + 1])
        out[k] = abs(u[k + 1, 0] - u[k, 0]) + abs(u[k + 1, 1] - u[k, 1]) > tol
    return out


class _Clearance:
    """Bilinear clearance lookups without the generality of ``clearance_at`` (ours, for speed).

    Points off the map read the border cells' clearance (about half a cell: blocked for any
    threshold a planner uses).
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        self.ny, self.nx = grid.clearance_m.shape
        if self.nx < 2 or self.ny < 2:
            raise SmoothingError("the grid needs at least 2 x 2 cells")
        self.flat = grid.clearance_m.reshape(-1)
        self.ox, self.oy = grid.origin_m
        self.inv = 1.0 / grid.resolution_m

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        fx = np.clip((x - self.ox) * self.inv - 0.5, 0.0, self.nx - 1.000001)
        fy = np.clip((y - self.oy) * self.inv - 0.5, 0.0, self.ny - 1.000001)
        x0 = fx.astype(np.intp)
        y0 = fy.astype(np.intp)
        tx = fx - x0
        ty = fy - y0
        i = y0 * self.nx + x0
        c = self.flat
        lo = c[i] + (c[i + 1] - c[i]) * tx
        hi = c[i + self.nx] + (c[i + self.nx + 1] - c[i + self.nx]) * tx
        return lo + (hi - lo) * ty

    def links_min(self, a: np.ndarray, b: np.ndarray, step_m: float) -> np.ndarray:
        """Least clearance along each straight link ``a[k] -> b[k]`` ((K, 2) each), sampled at
        most ``step_m`` apart (compiled, ours)."""
        a, b = np.broadcast_arrays(np.atleast_2d(np.asarray(a, dtype=float)), np.atleast_2d(np.asarray(b, dtype=float)))
        return _links_min(self.flat, self.nx, self.ny, self.ox, self.oy, self.inv,
                          np.ascontiguousarray(a), np.ascontiguousarray(b), float(step_m))


@njit(cache=True)
def _bilinear(c, nx, ny, ox, oy, inv, x, y):  # pragma: no cover - compiled
    """:class:`_Clearance` at one point (the same clipping and interpolation)."""
    fx = min(max((x - ox) * inv - 0.5, 0.0), nx - 1.000001)
    fy = min(max((y - oy) * inv - 0.5, 0.0), ny - 1.000001)
    x0 = int(fx)
    y0 = int(fy)
    tx = fx - x0
    ty = fy - y0
    i = y0 * nx + x0
    lo = c[i] + (c[i + 1] - c[i]) * tx
    hi = c[i + nx] + (c[i + nx + 1] - c[i + nx]) * tx
    return lo + (hi - lo) * ty


@njit(cache=True)
def _link_min(c, nx, ny, ox, oy, inv, ax, ay, bx, by, step):  # pragma: no cover - compiled
    """Least clearance along the straight link ``(ax, ay) -> (bx, by)``, sampled at most ``step``
    apart, its ends included."""
    dx = bx - ax
    dy = by - ay
    n = max(2, int(math.ceil(math.hypot(dx, dy) / step)) + 1)
    m = np.inf
    for j in range(n):
        t = j / (n - 1)
        v = _bilinear(c, nx, ny, ox, oy, inv, ax + dx * t, ay + dy * t)
        if v < m:
            m = v
    return m


@njit(cache=True)
def _link_clear(c, nx, ny, ox, oy, inv, ax, ay, bx, by, step, need):  # pragma: no cover - compiled
    """Whether :func:`_link_min` of the link would be at least ``need``: the same samples, looked at
    every eighth first and given up at the first below ``need`` (ours: a link that fails usually
    fails in its middle, and the answer is the same whichever sample shows it)."""
    dx = bx - ax
    dy = by - ay
    n = max(2, int(math.ceil(math.hypot(dx, dy) / step)) + 1)
    for first in range(8):
        for j in range(first, n, 8):
            t = j / (n - 1)
            if _bilinear(c, nx, ny, ox, oy, inv, ax + dx * t, ay + dy * t) < need:
                return False
    return True


@njit(cache=True)
def _links_min(c, nx, ny, ox, oy, inv, a, b, step):  # pragma: no cover - compiled
    out = np.empty(a.shape[0])
    for k in range(a.shape[0]):
        out[k] = _link_min(c, nx, ny, ox, oy, inv, a[k, 0], a[k, 1], b[k, 0], b[k, 1], step)
    return out


@njit(cache=True)
def _reduce_anchors(xy, cand, levels, target, c, nx, ny, ox, oy, inv, step, jog):  # pragma: no cover - compiled
    """:func:`remove_redundant_turning_points`'s two passes over the raw polyline ``xy`` and its
    candidate indices ``cand`` (the turning points and the last point), compiled: the greedy
    links at the first of ``levels`` that reaches past the next candidate, then the second pass
    at ``target``, then the end jogs (:func:`_slide_end_jogs`, ``jog`` a grid cell). Returns the
    anchors (K, 2)."""
    anchors = np.empty(cand.shape[0] + 1, dtype=np.int64)
    anchors[0] = 0
    n_a = 1
    i = 0  # position in cand of the next candidate
    while i < cand.shape[0]:
        ax = xy[anchors[n_a - 1], 0]
        ay = xy[anchors[n_a - 1], 1]
        best = i  # if nothing links, the raw path is straight up to the next turning point
        for level in levels:
            j = i
            while j < cand.shape[0] and _link_clear(c, nx, ny, ox, oy, inv, ax, ay, xy[cand[j], 0], xy[cand[j], 1],
                                                    step, level):
                j += 1
            if j > i:
                best = j - 1
                break
        anchors[n_a] = cand[best]
        n_a += 1
        i = best + 1
    pts = np.empty((n_a, 2))
    for k in range(n_a):
        pts[k] = xy[anchors[k]]
    # second pass: drop anchors whose neighbours see each other at least as safely
    n = n_a
    link = np.empty(max(n - 1, 0))
    changed = True
    while changed and n > 2:
        changed = False
        for k in range(n - 1):
            link[k] = _link_min(c, nx, ny, ox, oy, inv, pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1], step)
        k = 1
        while k < n - 1:
            need = min(target, min(link[k - 1], link[k]))
            if _link_clear(c, nx, ny, ox, oy, inv, pts[k - 1, 0], pts[k - 1, 1], pts[k + 1, 0], pts[k + 1, 1], step,
                           need):
                skip = _link_min(c, nx, ny, ox, oy, inv, pts[k - 1, 0], pts[k - 1, 1], pts[k + 1, 0], pts[k + 1, 1],
                                 step)
                for q in range(k, n - 1):  # drop anchor k: the link k-1 -> k+1 replaces two
                    pts[q] = pts[q + 1]
                for q in range(k, n - 2):
                    link[q] = link[q + 1]
                link[k - 1] = skip
                n -= 1
                changed = True
            else:
                k += 1
    n = _slide_end_jogs(pts, n, target, jog, c, nx, ny, ox, oy, inv, step)
    return pts[:n].copy()


#: bisection steps of an end jog's slide (:func:`_slide_end_jogs`): 1/256 of the link
_JOG_BISECTIONS = 8


@njit(cache=True)
def _end_jog(pts, e, k, m, jog):  # pragma: no cover - compiled
    """Whether anchor ``k``, next to the end ``e`` (then ``m``), is a jog between the exact end and
    the grid (:func:`_slide_end_jogs`): within ``3 jog`` of the end, the end within ``jog`` of the
    line through ``k`` and ``m``, and a turn at ``k``."""
    ex = pts[e, 0] - pts[k, 0]
    ey = pts[e, 1] - pts[k, 1]
    dx = pts[m, 0] - pts[k, 0]
    dy = pts[m, 1] - pts[k, 1]
    h = math.hypot(dx, dy)
    if not (h > 0 and math.hypot(ex, ey) <= 3.0 * jog):
        return False
    off = abs(ex * dy - ey * dx) / h  # the end's distance from the line k -> m
    return 1e-9 < off <= jog


@njit(cache=True)
def _slide_end_jogs(pts, n, target, jog, c, nx, ny, ox, oy, inv, step):  # pragma: no cover - compiled
    """:func:`remove_redundant_turning_points`'s end jogs (ours), on the first ``n`` anchors, in
    place; returns the number of anchors. At each end (the start first), an anchor that is a jog
    (:func:`_end_jog`) is dropped where the link from the end to the next anchor keeps what the
    second pass asks (the least of ``target`` and the two links it replaces), else slid along its
    link to the next anchor as far as the link from the end keeps the clearance of its own link
    (at most ``target``), bisected: the new corner then stands where the corner curve has room to
    cut inside, before the tight spot, not in it."""
    for side in range(2):
        if n < 3:
            return n
        e, k, m = (0, 1, 2) if side == 0 else (n - 1, n - 2, n - 3)
        if not _end_jog(pts, e, k, m, jog):
            continue
        own = min(target, _link_min(c, nx, ny, ox, oy, inv, pts[e, 0], pts[e, 1], pts[k, 0], pts[k, 1], step))
        need = min(own, _link_min(c, nx, ny, ox, oy, inv, pts[k, 0], pts[k, 1], pts[m, 0], pts[m, 1], step))
        if _link_clear(c, nx, ny, ox, oy, inv, pts[e, 0], pts[e, 1], pts[m, 0], pts[m, 1], step, need):
            for q in range(k, n - 1):
                pts[q] = pts[q + 1]
            n -= 1
            continue
        lo = 0.0
        hi = 1.0
        for _ in range(_JOG_BISECTIONS):
            t = 0.5 * (lo + hi)
            if _link_clear(c, nx, ny, ox, oy, inv, pts[e, 0], pts[e, 1], pts[k, 0] + t * (pts[m, 0] - pts[k, 0]),
                           pts[k, 1] + t * (pts[m, 1] - pts[k, 1]), step, own):
                lo = t
            else:
                hi = t
        if lo > 0.0:
            pts[k, 0] = pts[k, 0] + lo * (pts[m, 0] - pts[k, 0])
            pts[k, 1] = pts[k, 1] + lo * (pts[m, 1] - pts[k, 1])
    return n


@njit(cache=True)
def _py_hypot(x, y):  # pragma: no cover - compiled
    """``math.hypot(x, y)`` as CPython 3.11 computes it (``vector_norm`` in its mathmodule.c:
    power-of-two scaling, Veltkamp splits, compensated sums, one correction step), bit for bit.
    Ours: libm's ``hypot`` (numba's, numpy's) differs from it in the last bit for a few inputs in
    a thousand, and the compiled repair test (:func:`_quick_pass`) must decide as its Python
    statement (:meth:`_Ctx.room_ok`) does. CPython 3.12 changed ``math.hypot``'s rounding in a few
    cases; this stays 3.11's on every Python (so do the kernels that call it), while a Python form
    that calls ``math.hypot`` may differ from them there in the last bit (the suite passes on 3.12.1)."""
    ax = abs(x)
    ay = abs(y)
    mx = 0.0  # the largest, NaNs passed over
    if ax > mx:
        mx = ax
    if ay > mx:
        mx = ay
    if math.isinf(mx):
        return mx
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    if mx == 0.0:
        return mx
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    frac3 = 0.0
    _, max_e = math.frexp(mx)
    if max_e < -1023:  # a subnormal largest component: divide by it instead of scaling
        for v in (ax, ay):
            v = v / mx
            v = v * v
            old = csum
            csum += v
            frac1 += (old - csum) + v
        return mx * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    for v in (ax, ay):
        v *= scale
        t = v * 134217729.0  # 2 ** 27 + 1
        hi = t - (t - v)
        lo = v - hi
        v = hi * hi
        old = csum
        csum += v
        frac1 += (old - csum) + v
        v = 2.0 * hi * lo
        old = csum
        csum += v
        frac2 += (old - csum) + v
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * 134217729.0
    hi = t - (t - h)
    lo = h - hi
    v = -hi * hi
    old = csum
    csum += v
    frac1 += (old - csum) + v
    v = -2.0 * hi * lo
    old = csum
    csum += v
    frac2 += (old - csum) + v
    v = -lo * lo
    old = csum
    csum += v
    frac3 += (old - csum) + v
    v = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + v / (2.0 * h)) / scale


def remove_redundant_turning_points(
    grid: OccupancyGrid,
    xy: np.ndarray,
    vehicle: VehicleGeometry = _VEHICLE,
    config: SmoothingConfig = SmoothingConfig(),
) -> np.ndarray:
    """The paper's optimisation (2): the raw polyline reduced to anchor points (K, 2).

    After the paper's greedy pass, a second pass (ours) drops any anchor whose two neighbours
    see each other with at least the clearance of the two links it replaces (or the middle
    relaxation level): it removes the short zig-zags a greedy pass leaves near corners.
    End jogs (ours): the raw path runs from the exact start to a cell centre, and from one to the
    exact goal; where the line of cell centres passes a tight spot, the straight link from the
    exact end reads less clearance on the map than the row it would replace (bilinear between
    rows: 0.40 m against 0.45 m at a 1.03 m gap), the second pass keeps the first (last) cell
    centre, and its kink, a few centimetres across and a cell from the end, has no room for the
    turning radius. Such an anchor (the end within a cell of the line through it and the next
    one) is slid along that line, away from the end, as far as the link from the end keeps the
    clearance of its own (at most the middle level; bisected, :data:`_JOG_BISECTIONS` steps): the
    jog is spread over the free run before the tight spot instead (:func:`_slide_end_jogs`).
    All runs compiled (:func:`_reduce_anchors`, ours); the same in plain Python is
    :func:`_remove_redundant_turning_points_reference`, and the tests check both give the same anchors.
    """
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 3:
        return xy.copy()
    clear, step, levels, cand = _turning_setup(grid, xy, vehicle, config)
    target = levels[len(levels) // 2]
    pts = _reduce_anchors(np.ascontiguousarray(xy), cand.astype(np.int64), np.array(levels, dtype=float),
                          float(target), clear.flat, clear.nx, clear.ny, clear.ox, clear.oy, clear.inv, float(step),
                          float(grid.resolution_m))
    return pts


def _turning_setup(grid: OccupancyGrid, xy: np.ndarray, vehicle: VehicleGeometry, config: SmoothingConfig):
    """Turning-point removal's clearance lookup, check step, clearance levels (the half-width plus
    each relaxation of the margins, at least the footprint circle's radius) and candidate vertices."""
    clear = _Clearance(grid)
    step = config.check_step_m or 0.5 * grid.resolution_m
    extra = config.safety_margin_m + config.corner_allowance_m
    _, r_fp = _footprint(vehicle, config.footprint_circles)
    levels = [max(vehicle.half_width_m + f * extra, r_fp) for f in config.relax_fractions]
    return clear, step, levels, np.concatenate((turning_point_indices(xy), np.array([len(xy) - 1], dtype=np.intp)))


def _remove_redundant_turning_points_reference(
    grid: OccupancyGrid,
    xy: np.ndarray,
    vehicle: VehicleGeometry = _VEHICLE,
    config: SmoothingConfig = SmoothingConfig(),
) -> np.ndarray:
    """:func:`remove_redundant_turning_points` in plain Python with numpy: the readable statement
    of its two passes (the tests check that the compiled one gives the same anchors)."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 3:
        return xy.copy()
    clear, step, levels, cand = _turning_setup(grid, xy, vehicle, config)
    anchors = [0]
    i = 0  # position in cand of the next candidate
    while i < len(cand):
        a = xy[anchors[-1]]
        best = i  # if nothing links, the raw path is straight up to the next turning point
        for level in levels:
            ok = clear.links_min(a, xy[cand[i:]], step) >= level
            j = i + (len(ok) if ok.all() else int(np.argmin(ok)))  # up to the first blocked link
            if j > i:
                best = j - 1
                break
        anchors.append(int(cand[best]))
        i = best + 1
    pts = xy[np.array(anchors)]
    # second pass (ours): drop anchors whose neighbours see each other at least as safely
    target = levels[len(levels) // 2]
    changed = True
    while changed and len(pts) > 2:
        changed = False
        link = clear.links_min(pts[:-1], pts[1:], step)
        k = 1
        while k < len(pts) - 1:
            need = min(target, link[k - 1], link[k])
            if clear.links_min(pts[k - 1], pts[k + 1], step)[0] >= need:
                pts = np.delete(pts, k, axis=0)
                link = clear.links_min(pts[:-1], pts[1:], step)
                changed = True
            else:
                k += 1
    # end jogs (ours): the anchor next to an end, where it is a jog, slid away from the end
    for side in range(2):
        if len(pts) < 3:
            break
        e, k, m = (0, 1, 2) if side == 0 else (len(pts) - 1, len(pts) - 2, len(pts) - 3)
        if not _end_jog(pts, e, k, m, grid.resolution_m):
            continue
        own = min(target, clear.links_min(pts[e], pts[k], step)[0])
        need = min(own, clear.links_min(pts[k], pts[m], step)[0])
        if clear.links_min(pts[e], pts[m], step)[0] >= need:
            pts = np.delete(pts, k, axis=0)
            continue
        lo, hi = 0.0, 1.0
        for _ in range(_JOG_BISECTIONS):
            t = 0.5 * (lo + hi)
            p = np.array([pts[k, 0] + t * (pts[m, 0] - pts[k, 0]), pts[k, 1] + t * (pts[m, 1] - pts[k, 1])])
            lo, hi = (t, hi) if clear.links_min(pts[e], p, step)[0] >= own else (lo, t)
        if lo > 0.0:
            pts[k] = (pts[k, 0] + lo * (pts[m, 0] - pts[k, 0]), pts[k, 1] + lo * (pts[m, 1] - pts[k, 1]))
    return pts


# ---------------------------------------------------------------------------- Bézier corners
def _bezier(ctrl: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, first and second derivatives of cubic Béziers.

    ``ctrl`` (C, 4, 2), ``tau`` (M,) -> arrays (C, M, 2).
    """
    t = tau[None, :, None]
    p0, p1, p2, p3 = (ctrl[:, k, None, :] for k in range(4))
    u = 1.0 - t
    q = u**3 * p0 + 3 * t * u**2 * p1 + 3 * t**2 * u * p2 + t**3 * p3  # Eq. 3
    d1 = 3 * u**2 * (p1 - p0) + 6 * u * t * (p2 - p1) + 3 * t**2 * (p3 - p2)
    d2 = 6 * u * (p2 - 2 * p1 + p0) + 6 * t * (p3 - 2 * p2 + p1)
    return q, d1, d2


def _curvature(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """Eq. 6: signed curvature from first and second derivatives."""
    num = d1[..., 0] * d2[..., 1] - d1[..., 1] * d2[..., 0]
    den = np.maximum(np.hypot(d1[..., 0], d1[..., 1]), 1e-12) ** 3
    return num / den


def end_curvature(ctrl: np.ndarray) -> float:
    """Eq. 7 in SPEC.md's reading: k(0) = (2/3) |(P1 - P0) x (P2 - P1)| / |P1 - P0|^3."""
    a = ctrl[1] - ctrl[0]
    b = ctrl[2] - ctrl[1]
    return float(2.0 / 3.0 * abs(a[0] * b[1] - a[1] * b[0]) / max(np.hypot(*a), 1e-12) ** 3)


@dataclass(frozen=True)
class _Corner:
    ctrl: np.ndarray  # (4, 2)
    peak_k: float
    feasible: bool


def _corner_candidates(b: np.ndarray, u1: np.ndarray, u2: np.ndarray, d_max: float,
                       config: SmoothingConfig, need: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Candidate control polygons: spreads ``d_max r^k``, ``n_spreads`` of them or as many more as
    it takes to come below the spread the curvature limit needs (ours: a long segment must not
    leave the feasible spreads untried), times the handle ratios."""
    n = config.n_spreads
    if d_max > 0 and need > 0 and 0.7 * need < d_max:
        n = max(n, min(60, int(math.ceil(math.log(0.7 * need / d_max) / math.log(config.spread_ratio))) + 1))
    d = d_max * config.spread_ratio ** np.arange(n)
    lam = np.asarray(config.handle_ratios, dtype=float)
    ctrl = np.empty((n * len(lam), 4, 2))
    _fill_ctrl(ctrl, np.asarray(b, dtype=float), np.asarray(u1, dtype=float), np.asarray(u2, dtype=float), d, lam)
    return ctrl, np.repeat(d, len(lam))


@njit(cache=True)
def _fill_ctrl(ctrl, b, u1, u2, d, lam):  # pragma: no cover - compiled
    """Control polygons for every (spread, handle ratio), spread-major: P0 = B - d u1,
    P1 = B - (1 - lam) d u1, P2 = B + (1 - lam) d u2, P3 = B + d u2."""
    k = 0
    for dd in d:
        for ll in lam:
            h = (1.0 - ll) * dd
            for j in range(2):
                ctrl[k, 0, j] = b[j] - dd * u1[j]
                ctrl[k, 1, j] = b[j] - h * u1[j]
                ctrl[k, 2, j] = b[j] + h * u2[j]
                ctrl[k, 3, j] = b[j] + dd * u2[j]
            k += 1


_COS_REVERSAL = math.cos(math.radians(170.0))  # a corner turning by more is (nearly) a reversal


def _choose_corner(
    clear: _Clearance,
    b: np.ndarray,
    u1: np.ndarray,
    u2: np.ndarray,
    d_max: float,
    ref_clearance_m: float,
    k_max: float,
    vehicle: VehicleGeometry,
    config: SmoothingConfig,
    need: float = 0.0,
) -> _Corner:
    """The candidate with the least peak curvature among those within the curvature limit and
    collision-free. Candidates are checked for collision in order of peak curvature; the first
    collision-free one decides: feasible if within the limit, else the least curved
    collision-free curve, reported infeasible. Checked along each candidate: the footprint
    circles at the sampled poses, the reference point's clearance, and the straight approach to
    P0 and departure from P3, where the body sticks out over the corner (front on the way in,
    rear on the way out); they move with the spread (ours). Compiled (:func:`_corner_kernel`);
    :meth:`_Ctx.corners` runs it for all its corners in one compiled call (:func:`_choose_corners`),
    and the tests check that both choose alike."""
    if float(u1 @ u2) < _COS_REVERSAL:
        # (nearly) a reversal: the candidates fold back into a cusp (a spread of tens of metres
        # would be needed for the curvature limit); a U-turn needs two corners (see _repair)
        return _Corner(np.repeat(b[None, :], 4, axis=0), math.inf, False)
    ctrl, _ = _corner_candidates(b, u1, u2, d_max, config, need)
    tau, t_in, t_out, offsets, radius = _corner_samples(vehicle, config)
    peak = np.empty(len(ctrl))
    best = _corner_kernel(clear.flat, clear.nx, clear.ny, clear.ox, clear.oy, clear.inv, ctrl, tau, t_in, t_out,
                          u1, u2, offsets, radius, ref_clearance_m, peak)
    if best >= 0:
        return _Corner(ctrl[best], float(peak[best]), bool(peak[best] <= k_max))
    # nothing is collision-free: keep the sharp vertex (the links themselves are clear)
    return _Corner(np.repeat(b[None, :], 4, axis=0), math.inf, False)


_SAMPLES: dict[tuple[VehicleGeometry, int, int], tuple] = {}


_FOOTPRINTS: dict[tuple[VehicleGeometry, int], tuple[np.ndarray, float]] = {}


def _footprint(vehicle: VehicleGeometry, n: int) -> tuple[np.ndarray, float]:
    """``vehicle.footprint_circles(n)``, made once per (vehicle, n) (read-only offsets)."""
    got = _FOOTPRINTS.get((vehicle, n))
    if got is None:
        offsets, radius = vehicle.footprint_circles(n)
        offsets.flags.writeable = False
        got = _FOOTPRINTS[(vehicle, n)] = (offsets, radius)
    return got


def _corner_samples(vehicle: VehicleGeometry, config: SmoothingConfig) -> tuple:
    """tau samples, approach and departure offsets, footprint circle offsets and radius (cached)."""
    key = (vehicle, config.curve_samples, config.footprint_circles)
    if key not in _SAMPLES:
        offsets, radius = vehicle.footprint_circles(config.footprint_circles)
        # tau = 1/2 too: a symmetric corner is most curved in its middle or at its ends
        _SAMPLES[key] = (np.unique(np.r_[np.linspace(0.0, 1.0, config.curve_samples), 0.5]),
                         np.linspace(0.0, vehicle.front_from_rear_axle_m, 6)[::-1].copy(),
                         np.linspace(0.0, vehicle.rear_overhang_m, 3), offsets, float(radius))
    return _SAMPLES[key]


@njit(cache=True)
def _pose_clear(c, nx, ny, ox, oy, inv, x, y, h, offsets, radius, ref):  # pragma: no cover - compiled
    """Whether the pose keeps the reference clearance ``ref`` (less 1e-9) at its point and every
    footprint circle clear (clearance >= radius); stops at the first that does not."""
    if _bilinear(c, nx, ny, ox, oy, inv, x, y) - ref + 1e-9 < 0.0:
        return False
    ch = math.cos(h)
    sh = math.sin(h)
    for o in offsets:
        if _bilinear(c, nx, ny, ox, oy, inv, x + o * ch, y + o * sh) - radius < 0.0:
            return False
    return True


@njit(cache=True, inline="always")
def _curvature_at(ctrl, k, t):  # pragma: no cover - compiled
    """|Eq. 6| of candidate ``k`` at ``tau = t`` (the expression :func:`_corner_kernel_reference`
    samples)."""
    u = 1.0 - t
    d1x = 3 * u**2 * (ctrl[k, 1, 0] - ctrl[k, 0, 0]) + 6 * u * t * (ctrl[k, 2, 0] - ctrl[k, 1, 0]) \
        + 3 * t**2 * (ctrl[k, 3, 0] - ctrl[k, 2, 0])
    d1y = 3 * u**2 * (ctrl[k, 1, 1] - ctrl[k, 0, 1]) + 6 * u * t * (ctrl[k, 2, 1] - ctrl[k, 1, 1]) \
        + 3 * t**2 * (ctrl[k, 3, 1] - ctrl[k, 2, 1])
    d2x = 6 * u * (ctrl[k, 2, 0] - 2 * ctrl[k, 1, 0] + ctrl[k, 0, 0]) \
        + 6 * t * (ctrl[k, 3, 0] - 2 * ctrl[k, 2, 0] + ctrl[k, 1, 0])
    d2y = 6 * u * (ctrl[k, 2, 1] - 2 * ctrl[k, 1, 1] + ctrl[k, 0, 1]) \
        + 6 * t * (ctrl[k, 3, 1] - 2 * ctrl[k, 2, 1] + ctrl[k, 1, 1])
    return abs(d1x * d2y - d1y * d2x) / max(math.hypot(d1x, d1y), 1e-12) ** 3


@njit(cache=True, inline="always")
def _peak_of(ctrl, k, tau):  # pragma: no cover - compiled
    """The sampled peak of |Eq. 6| of candidate ``k`` (as :func:`_corner_kernel_reference` takes it)."""
    pk = 0.0
    for t in tau:
        kk = _curvature_at(ctrl, k, t)
        if kk > pk:
            pk = kk
    return pk


@njit(cache=True)
def _corner_kernel(c, nx, ny, ox, oy, inv, ctrl, tau, t_in, t_out, u1, u2, offsets, radius, ref,  # noqa: C901 - one flat compiled loop (the heap inline), as _try_repairs
                   peak):  # pragma: no cover - compiled
    """The index of the least curved collision-free candidate (stable order: the least
    ``(peak, index)``), or -1; ``peak`` (sampled Eq. 6) filled for the candidates it looked at, the
    chosen one among them. A candidate is collision-free when every pose along it is clear
    (:func:`_pose_clear`): the curve's, checked from its middle outwards (where a corner that cuts
    too deep meets the obstacle first: the answer is the same in any order, only found sooner),
    then the approach and the departure.

    The same choice as :func:`_corner_kernel_reference` (all peaks, sorted, checked in order) with
    fewer peaks (ours): each candidate's curvature at three of the samples (the ends and the
    middle) bounds its peak from below; the candidates are taken in the order of those bounds,
    their peaks computed as they come, and the least ``(peak, index)`` so far is checked once no
    candidate left can come before it (its bound above that peak). That is the sorted order, so
    the first collision-free one is the reference's; the peaks of the candidates after it are
    never needed. Once one candidate has come out blocked, the next ones are checked as they come,
    before their peaks, and the blocked ones dropped (a corner that cuts into an obstacle tends to
    have every candidate blocked: their peaks are not needed either)."""
    n_c = ctrl.shape[0]
    n_t = tau.shape[0]
    middle_out = np.argsort(np.abs(tau - 0.5), kind="mergesort")
    lb = np.empty(n_c)
    for k in range(n_c):
        v = 0.0
        for q in (0, n_t - 1, middle_out[0]):
            kk = _curvature_at(ctrl, k, tau[q])
            if kk > v:
                v = kk
        lb[k] = v
    by_bound = np.argsort(lb, kind="mergesort")
    hp = np.empty(n_c)  # a binary heap of the candidates whose peak is known, by (peak, index)
    hk = np.empty(n_c, dtype=np.int64)
    n_h = 0
    nxt = 0
    h_in = math.atan2(u1[1], u1[0])
    h_out = math.atan2(u2[1], u2[0])
    first = 0  # the part of a candidate looked at first (:func:`_candidate_blocked`)
    # once a candidate has come out blocked, each next one is checked before its peak is computed,
    # and only the clear ones go on the heap (ours: where one is blocked, most are, and a blocked
    # one is never chosen, so its peak is not needed; the least (peak, index) among the clear ones
    # is the same)
    precheck = False
    clear = np.zeros(n_c, dtype=np.bool_)
    while True:
        while nxt < n_c and (n_h == 0 or not lb[by_bound[nxt]] > hp[0]):
            k = by_bound[nxt]
            nxt += 1
            if precheck:
                blocked = _candidate_blocked(c, nx, ny, ox, oy, inv, ctrl, k, tau, middle_out, t_in, t_out, u1, u2,
                                             h_in, h_out, offsets, radius, ref, first)
                if blocked >= 0:
                    first = blocked
                    continue
                clear[k] = True
            pk = _peak_of(ctrl, k, tau)
            peak[k] = pk
            pos = n_h  # push (pk, k)
            while pos > 0:
                par = (pos - 1) >> 1
                if pk < hp[par] or (pk == hp[par] and k < hk[par]):
                    hp[pos] = hp[par]
                    hk[pos] = hk[par]
                    pos = par
                else:
                    break
            hp[pos] = pk
            hk[pos] = k
            n_h += 1
        if n_h == 0:
            return -1
        k = hk[0]
        n_h -= 1  # pop the least (peak, index)
        f, i = hp[n_h], hk[n_h]
        pos = 0
        while True:
            ch = 2 * pos + 1
            if ch >= n_h:
                break
            if ch + 1 < n_h and (hp[ch + 1] < hp[ch] or (hp[ch + 1] == hp[ch] and hk[ch + 1] < hk[ch])):
                ch += 1
            if hp[ch] < f or (hp[ch] == f and hk[ch] < i):
                hp[pos] = hp[ch]
                hk[pos] = hk[ch]
                pos = ch
            else:
                break
        hp[pos] = f
        hk[pos] = i
        if clear[k]:
            return k
        blocked = _candidate_blocked(c, nx, ny, ox, oy, inv, ctrl, k, tau, middle_out, t_in, t_out, u1, u2, h_in,
                                     h_out, offsets, radius, ref, first)
        if blocked < 0:
            return k
        first = blocked  # the next candidate is looked at there first
        precheck = True


@njit(cache=True)
def _candidate_clear(c, nx, ny, ox, oy, inv, ctrl, k, tau, middle_out, t_in, t_out, u1, u2, h_in, h_out, offsets,
                     radius, ref):  # pragma: no cover - compiled
    """Whether candidate ``k`` is collision-free (:func:`_corner_kernel`'s test, as the reference's)."""
    return _candidate_blocked(c, nx, ny, ox, oy, inv, ctrl, k, tau, middle_out, t_in, t_out, u1, u2, h_in, h_out,
                              offsets, radius, ref, 0) < 0


@njit(cache=True)
def _candidate_blocked(c, nx, ny, ox, oy, inv, ctrl, k, tau, middle_out, t_in, t_out, u1, u2, h_in, h_out, offsets,
                       radius, ref, first):  # pragma: no cover - compiled
    """Which part of candidate ``k`` is blocked (0 the curve, checked from its middle outwards; 1 the
    approach; 2 the departure), -1 where none is: the parts looked at from ``first`` on, in turn
    (ours: the candidates of one corner tend to be blocked in the same part, and whether all three
    are clear does not depend on the order)."""
    for r in range(3):
        part = (first + r) % 3
        if part == 0:
            for q in middle_out:
                t = tau[q]
                u = 1.0 - t
                x = u**3 * ctrl[k, 0, 0] + 3 * t * u**2 * ctrl[k, 1, 0] + 3 * t**2 * u * ctrl[k, 2, 0] \
                    + t**3 * ctrl[k, 3, 0]
                y = u**3 * ctrl[k, 0, 1] + 3 * t * u**2 * ctrl[k, 1, 1] + 3 * t**2 * u * ctrl[k, 2, 1] \
                    + t**3 * ctrl[k, 3, 1]
                d1x = 3 * u**2 * (ctrl[k, 1, 0] - ctrl[k, 0, 0]) + 6 * u * t * (ctrl[k, 2, 0] - ctrl[k, 1, 0]) \
                    + 3 * t**2 * (ctrl[k, 3, 0] - ctrl[k, 2, 0])
                d1y = 3 * u**2 * (ctrl[k, 1, 1] - ctrl[k, 0, 1]) + 6 * u * t * (ctrl[k, 2, 1] - ctrl[k, 1, 1]) \
                    + 3 * t**2 * (ctrl[k, 3, 1] - ctrl[k, 2, 1])
                if not _pose_clear(c, nx, ny, ox, oy, inv, x, y, math.atan2(d1y, d1x), offsets, radius, ref):
                    return 0
        elif part == 1:
            for t in t_in:
                if not _pose_clear(c, nx, ny, ox, oy, inv, ctrl[k, 0, 0] - t * u1[0], ctrl[k, 0, 1] - t * u1[1],
                                   h_in, offsets, radius, ref):
                    return 1
        else:
            for t in t_out:
                if not _pose_clear(c, nx, ny, ox, oy, inv, ctrl[k, 3, 0] + t * u2[0], ctrl[k, 3, 1] + t * u2[1],
                                   h_out, offsets, radius, ref):
                    return 2
    return -1


@njit(cache=True)
def _corner_kernel_reference(c, nx, ny, ox, oy, inv, ctrl, tau, t_in, t_out, u1, u2, offsets, radius, ref,
                   peak):  # pragma: no cover - compiled
    """:func:`_corner_kernel` as first written (ours: kept as its reference; the tests check that
    both choose alike): fill ``peak`` (sampled Eq. 6) per candidate; return the index of the least
    curved collision-free candidate (stable order), or -1. A candidate is collision-free when every pose
    along it is clear (:func:`_pose_clear`): the curve's, checked from its middle outwards (where
    a corner that cuts too deep meets the obstacle first: the answer is the same in any order,
    only found sooner), then the approach and the departure."""
    for k in range(ctrl.shape[0]):
        peak[k] = _peak_of(ctrl, k, tau)
    order = np.argsort(peak, kind="mergesort")
    middle_out = np.argsort(np.abs(tau - 0.5), kind="mergesort")
    h_in = math.atan2(u1[1], u1[0])
    h_out = math.atan2(u2[1], u2[0])
    for k in order:  # the collision test is the kernel's own (:func:`_candidate_clear`)
        if _candidate_clear(c, nx, ny, ox, oy, inv, ctrl, k, tau, middle_out, t_in, t_out, u1, u2, h_in, h_out,
                            offsets, radius, ref):
            return k
    return -1


def smooth_corners(
    grid: OccupancyGrid,
    anchors: np.ndarray,
    vehicle: VehicleGeometry = _VEHICLE,
    config: SmoothingConfig = SmoothingConfig(),
    max_spread_m: np.ndarray | None = None,
    keep_start_heading: bool = False,
    keep_vertices: np.ndarray | None = None,
) -> tuple[Path, int, int, float]:
    """Bézier corners on a polyline of anchors (K, 2).

    ``max_spread_m`` (K,) optionally caps the spread at each vertex (the coverage route keeps
    aisle runs straight this way; :func:`planners.global_planner.plan` keeps its corners near the
    via points, see :func:`spread_within`); a capped vertex is never moved by a repair.
    ``keep_start_heading``: a repair keeps the direction of the first segment (the cart's heading
    at the start). ``keep_vertices`` (K,) bool (ours): vertices kept where the path runs straight
    through them (a via point: dropped, the corners either side could spread across it). Corners
    that come out infeasible are repaired where ``config.repair_corners`` allows (:func:`_repair`).
    Returns (path, corners, infeasible corners, peak curvature).
    """
    pts = np.asarray(anchors, dtype=float)
    d = np.diff(pts, axis=0)
    keep = np.concatenate(([True], np.hypot(d[:, 0], d[:, 1]) > 1e-9))
    pts = pts[keep]
    caps = np.full(len(pts), np.inf) if max_spread_m is None else np.asarray(max_spread_m, dtype=float)[keep]
    if len(pts) < 2:
        raise SmoothingError("smoothing needs at least two distinct points")
    if keep_vertices is None:
        pts, caps = _drop_collinear(pts, caps)
    else:
        pts, caps = _drop_collinear(pts, caps, np.asarray(keep_vertices, dtype=bool)[keep])
    ctx = _Ctx(grid, vehicle, config)
    ctx.keep_start_heading = keep_start_heading
    corners = ctx.corners(pts, caps, range(1, len(pts) - 1))
    if config.repair_corners:
        pts, caps, corners = _repair(ctx, pts, caps, corners)
    n_v = len(pts)
    path = _sample(pts, [corners.get(i) for i in range(n_v)], config.sample_spacing_m)
    peak = max((c.peak_k for c in corners.values()), default=0.0)
    return path, n_v - 2, sum(not c.feasible for c in corners.values()), peak


def _drop_collinear(pts: np.ndarray, caps: np.ndarray,
                    kept: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``pts`` and ``caps`` without the inner vertices where the path runs straight on (unit
    steps before and after with a cross product under :func:`_direction_noise` and a positive
    dot product), those ``kept`` (bool per vertex) apart. A vertex where the path doubles back
    (a negative dot product) is a reversal, never straight."""
    if len(pts) <= 2:
        return pts, caps
    keep = _not_straight(np.ascontiguousarray(pts, dtype=float), _coordinate_ulp(pts))
    if kept is not None:
        keep |= kept
    return pts[keep], caps[keep]


def spread_within(turn_rad: float, deviation_m: float, config: SmoothingConfig = SmoothingConfig()) -> float:
    """The largest spread at which every candidate corner of a vertex turning by ``turn_rad``
    passes within ``deviation_m`` of the vertex (ours: the cap of a via point's corner).

    A candidate (Eq. 3 with the control points of the module doc) is its vertex B plus ``d``
    times a curve of unit spread, so its distance to B grows in proportion to the spread ``d``.
    It passes B closest at its middle (the curve is symmetric about the corner's bisector; the
    tests check it against dense samples): ``q(1/2) - B = d (4 - 3 lam) (u2 - u1) / 8``, with
    ``|u2 - u1| = 2 sin(theta / 2)``, i.e. ``d (4 - 3 lam) sin(theta / 2) / 4``, the most at the
    least handle ratio ``lam`` tried. Infinite for a straight vertex.
    """
    lam = min(config.handle_ratios)
    per_m = (4.0 - 3.0 * lam) * math.sin(0.5 * min(abs(turn_rad), math.pi)) / 4.0
    return math.inf if per_m <= 1e-12 else deviation_m / per_m


@njit(cache=True, error_model="numpy")
def _not_straight(pts, ulp):  # pragma: no cover - compiled
    """:func:`_drop_collinear`'s mask: False at the inner vertices where the path runs straight on
    (numpy's error model: a repeated point gives NaN directions and is kept, as with numpy)."""
    n = pts.shape[0]
    u = np.empty((n - 1, 2))
    length = np.empty(n - 1)
    for k in range(n - 1):
        dx = pts[k + 1, 0] - pts[k, 0]
        dy = pts[k + 1, 1] - pts[k, 1]
        h = math.hypot(dx, dy)
        length[k] = h
        u[k, 0] = dx / h
        u[k, 1] = dy / h
    keep = np.ones(n, dtype=np.bool_)
    for k in range(n - 2):
        cross = u[k, 0] * u[k + 1, 1] - u[k, 1] * u[k + 1, 0]
        dot = u[k, 0] * u[k + 1, 0] + u[k, 1] * u[k + 1, 1]
        keep[k + 1] = not (abs(cross) < _direction_noise(ulp, length[k], length[k + 1]) and dot > 0)
    return keep


_PEAK_TABLES: dict[tuple[tuple[float, ...], int], tuple[np.ndarray, np.ndarray]] = {}


def _unit_peak_table(handle_ratios: tuple[float, ...], samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Least sampled peak curvature over the handle ratios of a unit-spread corner, against the
    turning angle (0 .. pi, 0.05 degree steps)."""
    key = (handle_ratios, samples)
    if key not in _PEAK_TABLES:
        ang = np.radians(np.arange(0.0, 180.0 + 1e-9, 0.05))
        lam = np.asarray(handle_ratios)
        u1 = np.array([1.0, 0.0])
        u2 = np.stack([np.cos(ang), np.sin(ang)], axis=1)
        ll = np.repeat(lam, len(ang))[:, None]
        u2r = np.tile(u2, (len(lam), 1))
        ctrl = np.stack([np.broadcast_to(-u1, u2r.shape), -(1.0 - ll) * u1, (1.0 - ll) * u2r, u2r], axis=1)
        _, d1, d2 = _bezier(ctrl, np.linspace(0.0, 1.0, samples))
        peak = np.abs(_curvature(d1, d2)).max(axis=1).reshape(len(lam), len(ang)).min(axis=0)
        _PEAK_TABLES[key] = (ang, peak)
    return _PEAK_TABLES[key]


@njit(cache=True, inline="always")
def _share_c(length, mine, other, other_is_end):  # pragma: no cover - compiled
    """:func:`_share`, compiled."""
    if other_is_end:
        return length
    total = mine + other
    return length * (0.5 if total <= 0 else mine / total)


@njit(cache=True)
def _room_ok(xy, caps, w_lo, w_hi, peak, da, k_max):  # pragma: no cover - compiled
    """:meth:`_Ctx.room_ok` for ``which = range(w_lo, w_hi)`` (not empty), compiled: the same
    operations in the same order (``math.hypot`` as :func:`_py_hypot`), so the same answer."""
    n = xy.shape[0]
    return _room_ok_into(xy, caps, n, w_lo, w_hi, peak, da, k_max, np.empty(n), np.empty(n))


@njit(cache=True)
def _room_ok_into(xy, caps, n, w_lo, w_hi, peak, da, k_max, seg, need):  # pragma: no cover - compiled
    """:func:`_room_ok` on the first ``n`` rows of ``xy`` and ``caps``, with scratch arrays ``seg``
    and ``need`` (n rows at least) instead of new ones."""
    for k in range(n - 1):
        seg[k] = _py_hypot(xy[k + 1, 0] - xy[k, 0], xy[k + 1, 1] - xy[k, 1])
    need[:n] = 0.0
    lo = max(1, w_lo - 1)
    hi = min(n - 2, w_hi)  # max(which) + 1
    n_peak = peak.shape[0]
    for k in range(lo, hi + 1):
        ax = xy[k, 0] - xy[k - 1, 0]
        ay = xy[k, 1] - xy[k - 1, 1]
        bx = xy[k + 1, 0] - xy[k, 0]
        by = xy[k + 1, 1] - xy[k, 1]
        f = abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by)) / da
        j = min(int(f), n_peak - 2)
        need[k] = (peak[j] + (peak[j + 1] - peak[j]) * (f - j)) / k_max
    for k in range(w_lo, w_hi):
        room = min(_share_c(seg[k - 1], need[k], need[k - 1], k - 1 == 0),
                   _share_c(seg[k], need[k], need[k + 1], k + 1 == n - 1))
        if caps[k] < room:
            room = caps[k]
        if room * (1.0 - 1e-6) < need[k]:
            return False
    return True


@njit(cache=True)
def _quick_pass(pts, caps, cand_a, cand_b, cand_mid, cand_nm, j, checks, max_checks, peak, da, k_max,
                c, nx, ny, ox, oy, inv, step, r_fp, target):  # pragma: no cover - compiled
    """The first repair candidate from ``j`` on that passes :func:`_repair`'s quick tests (the
    room each new corner needs, :func:`_room_ok`; the clearance of the new links against the old
    ones), counting each candidate tried in ``checks`` and stopping once it exceeds
    ``max_checks``. Returns (that candidate or -1, checks). (:func:`_quick_pass_into` with a fresh
    cache of the old links' clearance.)"""
    return _quick_pass_into(pts, caps, cand_a, cand_b, cand_mid, cand_nm, j, checks, max_checks, peak, da, k_max,
                            c, nx, ny, ox, oy, inv, step, r_fp, target, np.full(max(pts.shape[0] - 1, 0), np.nan))


@njit(cache=True)
def _quick_pass_into(pts, caps, cand_a, cand_b, cand_mid, cand_nm, j, checks, max_checks, peak, da, k_max,
                     c, nx, ny, ox, oy, inv, step, r_fp, target, old_link):  # pragma: no cover - compiled
    """:func:`_quick_pass` with ``old_link``, the least clearance of each link of ``pts`` (NaN where
    not yet computed; filled as it goes: the candidates of one vertex share the links they
    replace, so :func:`_repair` keeps it from one call to the next for the same ``pts``)."""
    n_v = pts.shape[0]
    local = np.empty((8, 2))  # at most 3 anchors before, 2 new vertices, 3 after
    local_caps = np.empty(8)
    seg = np.empty(8)
    need = np.empty(8)
    while j < cand_a.shape[0]:
        checks += 1
        if checks > max_checks:
            return -1, checks
        a = cand_a[j]
        b = cand_b[j]
        nm = cand_nm[j]
        lo = a - 1
        hi = a + nm  # the new links are lo .. hi (new indices)
        k0 = max(0, a - 3)
        tail = min(b + 4, n_v) - (b + 1)
        n_loc = (a - k0) + nm + tail
        for k in range(a - k0):
            local[k] = pts[k0 + k]
            local_caps[k] = caps[k0 + k]
        for k in range(nm):
            local[a - k0 + k] = cand_mid[j, k]
            local_caps[a - k0 + k] = np.inf
        for k in range(tail):
            local[a - k0 + nm + k] = pts[b + 1 + k]
            local_caps[a - k0 + nm + k] = caps[b + 1 + k]
        n_new = n_v - (b - a + 1) + nm
        # quick necessary test on the neighbourhood (its cut ends count as ends: lenient)
        if _room_ok_into(local, local_caps, n_loc, max(1, lo) - k0, min(hi + 1, n_new - 1) - k0, peak, da, k_max,
                         seg, need):
            old = np.inf  # the least clearance of the links replaced
            for k in range(lo, b + 1):
                v = old_link[k]
                if v != v:  # not yet computed
                    v = _link_min(c, nx, ny, ox, oy, inv, pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1], step)
                    old_link[k] = v
                if v < old:
                    old = v
            need_clear = min(target, old)
            if r_fp > need_clear:
                need_clear = r_fp
            ok = True
            for k in range(lo - k0, hi - k0):
                if not _link_clear(c, nx, ny, ox, oy, inv, local[k, 0], local[k, 1], local[k + 1, 0], local[k + 1, 1],
                                   step, need_clear):
                    ok = False
                    break
            if ok:
                return j, checks
        j += 1
    return -1, checks


class _Ctx:
    """What every corner of one smoothing call shares: the clearance lookups and the limits."""

    def __init__(self, grid: OccupancyGrid, vehicle: VehicleGeometry, config: SmoothingConfig) -> None:
        self.clear = _Clearance(grid)
        self.vehicle = vehicle
        self.config = config
        self.k_max = config.max_curvature_per_m or vehicle.max_curvature_per_m
        self.step = config.check_step_m or 0.5 * grid.resolution_m
        self.target = vehicle.half_width_m + config.safety_margin_m
        self.r_fp = _footprint(vehicle, config.footprint_circles)[1]
        self.keep_start_heading = False
        self._lam = np.asarray(config.handle_ratios)
        # the corners chosen so far, by their inputs (ours: a repair asks for the same corners
        # again and again; :func:`_choose_corners` looks them up before it evaluates one)
        self._memo = (np.empty((_MEMO_SIZE, 9), dtype=np.int64), np.empty((_MEMO_SIZE, 4, 2)), np.empty(_MEMO_SIZE),
                      np.empty(_MEMO_SIZE, dtype=np.bool_), np.zeros(1, dtype=np.int64))
        # what every compiled corner call takes, looked up once per context
        grid_a, peak_tab = _unit_peak_table(tuple(config.handle_ratios), config.curve_samples)
        tau, t_in, t_out, offsets, radius = _corner_samples(vehicle, config)
        self._peak = peak_tab
        self._da = float(grid_a[1] - grid_a[0])
        self._corner_args = (grid_a, peak_tab, float(self.k_max), float(self.target), float(self.step), _COS_REVERSAL,
                             config.n_spreads, float(config.spread_ratio), self._lam, tau, t_in, t_out, offsets,
                             radius)

    def needs(self, u: np.ndarray) -> np.ndarray:
        """Spread each interior vertex needs for the curvature limit (scale-free peak curvature
        / k_max), zero at the ends; ``u`` (K - 1, 2) the unit segment directions. The scale-free
        peak depends on the turning angle only: it is tabulated once per handle-ratio set."""
        need = np.zeros(len(u) + 1)
        if len(u) > 1:
            cross = u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0]
            ang = np.abs(np.arctan2(cross, np.sum(u[:-1] * u[1:], axis=1)))
            grid_a, peak = _unit_peak_table(tuple(self.config.handle_ratios), self.config.curve_samples)
            need[1:-1] = np.interp(ang, grid_a, peak) / self.k_max
        return need

    def room_ok(self, pts: np.ndarray, caps: np.ndarray, which) -> bool:
        """Whether each vertex in ``which`` has at least the spread its curvature needs: the same
        shares as :meth:`geometry`, in plain Python for the few points of a neighbourhood. The
        readable statement of :func:`_room_ok`, which :func:`_repair` runs (compiled, within
        :func:`_quick_pass`); the tests check that both answer alike."""
        grid_a, peak = _unit_peak_table(tuple(self.config.handle_ratios), self.config.curve_samples)
        xy = pts.tolist()
        n = len(xy)
        seg = [math.hypot(xy[k + 1][0] - xy[k][0], xy[k + 1][1] - xy[k][1]) for k in range(n - 1)]
        need = [0.0] * n
        lo, hi = max(1, min(which) - 1), min(n - 2, max(which) + 1)
        da = float(grid_a[1] - grid_a[0])
        for k in range(lo, hi + 1):
            ax, ay = xy[k][0] - xy[k - 1][0], xy[k][1] - xy[k - 1][1]
            bx, by = xy[k + 1][0] - xy[k][0], xy[k + 1][1] - xy[k][1]
            f = abs(math.atan2(ax * by - ay * bx, ax * bx + ay * by)) / da
            j = min(int(f), len(peak) - 2)
            need[k] = (peak[j] + (peak[j + 1] - peak[j]) * (f - j)) / self.k_max
        for k in which:
            room = min(_share(seg[k - 1], need[k], need[k - 1], k - 1 == 0),
                       _share(seg[k], need[k], need[k + 1], k + 1 == n - 1), caps[k]) * (1.0 - 1e-6)
            if room < need[k]:
                return False
        return True

    def geometry(self, pts: np.ndarray, caps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Unit directions, the largest spread at each vertex, and the needs (ours: shares of a
        segment in proportion to the needs of the corners at its two ends). The readable statement
        of :func:`_geometry_kernel`, which :meth:`corners` runs (the tests compare the two)."""
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        u = seg / seg_len[:, None]
        need = self.needs(u)
        n_v = len(pts)
        d_max = np.zeros(n_v)
        for i in range(1, n_v - 1):
            d_max[i] = min(_share(seg_len[i - 1], need[i], need[i - 1], i - 1 == 0),
                           _share(seg_len[i], need[i], need[i + 1], i + 1 == n_v - 1), caps[i]) * (1.0 - 1e-6)
        return u, d_max, need

    def corners(self, pts: np.ndarray, caps: np.ndarray, which) -> dict[int, _Corner]:
        """The corner chosen at each vertex in ``which``: :meth:`geometry`'s spreads and needs, the
        reference clearance of the links each touches, then :func:`_choose_corner`'s choice, all in
        one compiled call (:func:`_corners_kernel`; the tests compare it with those)."""
        which = list(which)
        if not which:
            return {}
        ctrl, peak, ok, _ = self._kernel(pts, caps, which, np.zeros(len(which), dtype=np.bool_))
        return {i: _Corner(ctrl[q], float(peak[q]), bool(ok[q])) for q, i in enumerate(which)}

    def all_feasible(self, pts: np.ndarray, caps: np.ndarray, which, tolerated: set[int]) -> bool:
        """Whether :meth:`corners` would find every corner in ``which`` feasible, those in
        ``tolerated`` apart; the corners are chosen in order and the first that is not settles it."""
        which = list(which)
        if not which:
            return True
        must = np.array([i not in tolerated for i in which], dtype=np.bool_)
        _, _, ok, done = self._kernel(pts, caps, which, must)
        return done == len(which) and bool(np.all(ok[must]))

    def _kernel(self, pts: np.ndarray, caps: np.ndarray, which: list[int], must: np.ndarray) -> tuple:
        cl = self.clear
        return _corners_kernel(
            cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv, np.ascontiguousarray(pts, dtype=float),
            np.ascontiguousarray(caps, dtype=float), np.array(which, dtype=np.int64), must, *self._corner_args,
            *self._memo)

    def try_repairs(self, pts: np.ndarray, caps: np.ndarray, cand: _Candidates, was_bad: np.ndarray, checks: int,
                    evals: int) -> tuple[int, int, int]:
        """The first of the candidate repairs ``cand`` of ``pts`` that passes the quick tests and whose
        corners all come out feasible (``was_bad``: the corners infeasible before, per vertex), within
        the budgets: (its index or -1, checks, evaluations), the counts carried on. Compiled
        (:func:`_try_repairs`); the same in Python is :meth:`try_repairs_reference`."""
        cl, cfg = self.clear, self.config
        j, checks, evals = _try_repairs(
            np.ascontiguousarray(pts, dtype=float), np.ascontiguousarray(caps, dtype=float), cand.a, cand.b, cand.mid,
            cand.nm, was_bad, checks, cfg.repair_max_checks, evals, cfg.repair_max_evaluations,
            cfg.repair_max_total_evaluations, self._peak, self._da, cl.flat, cl.nx, cl.ny, cl.ox, cl.oy, cl.inv,
            float(self.r_fp), *self._corner_args, *self._memo)
        return int(j), int(checks), int(evals)

    def try_repairs_reference(self, pts: np.ndarray, caps: np.ndarray, cand: _Candidates, was_bad: np.ndarray,
                              checks: int, evals: int) -> tuple[int, int, int]:
        """:meth:`try_repairs` as a Python loop over the compiled quick tests and :meth:`all_feasible`:
        its readable statement (the tests check that both answer alike)."""
        cfg, cl = self.config, self.clear
        old_link = np.full(len(pts) - 1, np.nan)  # the quick tests' cache for this pts
        n_eval, j = 0, 0
        while True:
            # the quick tests (room for each new corner, clearance of the new links), compiled
            j, checks = _quick_pass_into(pts, caps, cand.a, cand.b, cand.mid, cand.nm, j, checks,
                                         cfg.repair_max_checks, self._peak, self._da, self.k_max, cl.flat, cl.nx,
                                         cl.ny, cl.ox, cl.oy, cl.inv, self.step, self.r_fp, self.target, old_link)
            if j < 0:
                return -1, checks, evals
            a, b, mid = int(cand.a[j]), int(cand.b[j]), cand.mid[j, : cand.nm[j]]
            lo, hi = a - 1, a + len(mid)  # the new links are lo .. hi (new indices)
            n_new = len(pts) - (b - a + 1) + len(mid)
            which = list(range(max(1, lo - 1), min(hi + 2, n_new - 1)))  # shares reach one further
            new_pts = np.vstack([pts[:a], mid, pts[b + 1 :]])
            new_caps = np.concatenate([caps[:a], np.full(len(mid), np.inf), caps[b + 1 :]])
            # the window's own corners and its two ends must come out feasible; the corners one
            # further (their shares change) must not get worse
            tolerated = {k for k, bad_before in ((lo - 1, lo - 1 >= 0 and was_bad[lo - 1]),
                                                 (hi + 1, b + 2 < len(pts) and was_bad[b + 2])) if bad_before}
            if self.all_feasible(new_pts, new_caps, which, tolerated):
                return j, checks, evals
            j += 1
            n_eval += 1
            evals += 1
            if n_eval >= cfg.repair_max_evaluations or evals >= cfg.repair_max_total_evaluations:
                return -1, checks, evals


#: corners a :class:`_Ctx` remembers (:func:`_choose_corners`; past that it evaluates the others)
_MEMO_SIZE = 512


@njit(cache=True)
def _interp(x, xp, fp):  # pragma: no cover - compiled
    """``np.interp(x, xp, fp)`` for one ``x`` and an increasing ``xp``, as numpy computes it."""
    n = xp.shape[0]
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    lo = 0
    hi = n
    while lo < hi:  # j: the last index with xp[j] <= x
        mid = (lo + hi) >> 1
        if xp[mid] > x:
            hi = mid
        else:
            lo = mid + 1
    j = lo - 1
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    return slope * (x - xp[j]) + fp[j]


@njit(cache=True, error_model="numpy")
def _unit_steps(pts):  # pragma: no cover - compiled
    """The lengths and unit directions of a polyline's segments, as numpy computes ``np.hypot`` of
    ``np.diff`` and the division (numpy's error model: a repeated point gives NaN, no exception)."""
    n = pts.shape[0]
    seg_len = np.empty(n - 1)
    u = np.empty((n - 1, 2))
    for k in range(n - 1):
        dx = pts[k + 1, 0] - pts[k, 0]
        dy = pts[k + 1, 1] - pts[k, 1]
        seg_len[k] = math.hypot(dx, dy)
        u[k, 0] = dx / seg_len[k]
        u[k, 1] = dy / seg_len[k]
    return seg_len, u


@njit(cache=True, error_model="numpy")
def _geometry_kernel(pts, caps, grid_a, peak_tab, k_max):  # pragma: no cover - compiled
    """:meth:`_Ctx.geometry`, compiled: unit directions, largest spreads and needs, with numpy's
    arithmetic element by element (``u1 @ u2`` and ``np.sum(u1 * u2)`` are both the two products'
    sum, ``np.interp`` as :func:`_interp`; numpy's error model, as with the arrays)."""
    n_v = pts.shape[0]
    seg_len, u = _unit_steps(pts)
    need = np.zeros(n_v)
    for i in range(1, n_v - 1):
        cross = u[i - 1, 0] * u[i, 1] - u[i - 1, 1] * u[i, 0]
        dot = u[i - 1, 0] * u[i, 0] + u[i - 1, 1] * u[i, 1]
        need[i] = _interp(abs(math.atan2(cross, dot)), grid_a, peak_tab) / k_max
    d_max = np.zeros(n_v)
    for i in range(1, n_v - 1):
        room = min(_share_c(seg_len[i - 1], need[i], need[i - 1], i - 1 == 0),
                   _share_c(seg_len[i], need[i], need[i + 1], i + 1 == n_v - 1))
        if caps[i] < room:
            room = caps[i]
        d_max[i] = room * (1.0 - 1e-6)
    return u, d_max, need


@njit(cache=True)
def _corners_kernel(c, nx, ny, ox, oy, inv, pts, caps, which, must, grid_a, peak_tab, k_max, target, step,
                    cos_reversal, n_spreads, ratio, lam, tau, t_in, t_out, offsets, radius, memo_keys, memo_ctrl,
                    memo_peak, memo_ok, memo_n):  # pragma: no cover - compiled
    """:meth:`_Ctx.corners`: the geometry (:func:`_geometry_kernel`), the least clearance of the
    links the corners touch (the reference clearance of each corner: of its two links, at most
    ``target``), then the choice (:func:`_choose_corners`, stopping as ``must`` says)."""
    u, d_max, need = _geometry_kernel(pts, caps, grid_a, peak_tab, k_max)
    m = which.shape[0]
    lo = which.min() - 1
    hi = which.max() + 1
    link = np.full(pts.shape[0] - 1, np.inf)
    for k in range(lo, hi):
        link[k] = _link_min(c, nx, ny, ox, oy, inv, pts[k, 0], pts[k, 1], pts[k + 1, 0], pts[k + 1, 1], step)
    refs = np.empty(m)
    dots = np.empty(m)
    for q in range(m):
        i = which[q]
        refs[q] = min(target, min(link[i - 1], link[i]))
        dots[q] = u[i - 1, 0] * u[i, 0] + u[i - 1, 1] * u[i, 1]
    return _choose_corners(c, nx, ny, ox, oy, inv, pts, u, d_max, need, refs, dots, which, must, k_max,
                           cos_reversal, n_spreads, ratio, lam, tau, t_in, t_out, offsets, radius, memo_keys,
                           memo_ctrl, memo_peak, memo_ok, memo_n)


@njit(cache=True)
def _choose_corners(c, nx, ny, ox, oy, inv, pts, u, d_max, need, refs, dots, which, must, k_max, cos_reversal,
                    n_spreads, ratio, lam, tau, t_in, t_out, offsets, radius, memo_keys, memo_ctrl, memo_peak,
                    memo_ok, memo_n):  # pragma: no cover - compiled
    """:func:`_choose_corner` at each vertex ``which[q]`` (its reference clearance ``refs[q]``, its
    ``u1 @ u2`` in ``dots[q]``), compiled: the same candidates (:func:`_corner_candidates`, the
    spreads as numpy's ``ratio ** arange(n)``, i.e. ``pow``) and the same choice
    (:func:`_corner_kernel`). Stops after the first corner that comes out infeasible where
    ``must[q]``. Returns (control polygons (m, 4, 2), peak curvatures, feasible, corners done).

    The memo (ours): the choice is a function of the vertex, its two directions, its largest
    spread, its need and its reference clearance (``dots[q]`` follows from the directions), the
    context's settings apart; ``memo_keys[:memo_n[0]]`` holds those nine numbers' bits for the
    corners chosen so far, ``memo_ctrl``, ``memo_peak``, ``memo_ok`` the choices. A corner found
    there is taken from it, else chosen and added while there is room."""
    m = which.shape[0]
    out_ctrl = np.empty((m, 4, 2))
    out_peak = np.empty(m)
    out_ok = np.zeros(m, dtype=np.bool_)
    n_lam = lam.shape[0]
    key = np.empty(9)
    key_bits = key.view(np.int64)
    for q in range(m):
        i = which[q]
        key[0] = pts[i, 0]
        key[1] = pts[i, 1]
        key[2] = u[i - 1, 0]
        key[3] = u[i - 1, 1]
        key[4] = u[i, 0]
        key[5] = u[i, 1]
        key[6] = d_max[i]
        key[7] = need[i]
        key[8] = refs[q]
        hit = -1
        for e in range(memo_n[0]):
            same = True
            for t in range(9):
                if memo_keys[e, t] != key_bits[t]:
                    same = False
                    break
            if same:
                hit = e
                break
        if hit >= 0:
            out_ctrl[q] = memo_ctrl[hit]
            out_peak[q] = memo_peak[hit]
            out_ok[q] = memo_ok[hit]
            if must[q] and not out_ok[q]:
                return out_ctrl, out_peak, out_ok, q + 1
            continue
        best = -1
        if not dots[q] < cos_reversal:
            dm = d_max[i]
            nd = need[i]
            n = n_spreads
            if dm > 0 and nd > 0 and 0.7 * nd < dm:
                n = max(n, min(60, int(math.ceil(math.log(0.7 * nd / dm) / math.log(ratio))) + 1))
            d = np.empty(n)
            for k in range(n):
                d[k] = dm * math.pow(ratio, float(k))
            ctrl = np.empty((n * n_lam, 4, 2))
            _fill_ctrl(ctrl, pts[i], u[i - 1], u[i], d, lam)
            peak = np.empty(n * n_lam)
            best = _corner_kernel(c, nx, ny, ox, oy, inv, ctrl, tau, t_in, t_out, u[i - 1], u[i], offsets, radius,
                                  refs[q], peak)
        if best >= 0:
            out_ctrl[q] = ctrl[best]
            out_peak[q] = peak[best]
            out_ok[q] = peak[best] <= k_max
        else:  # a reversal, or nothing collision-free: the sharp vertex
            for k in range(4):
                out_ctrl[q, k] = pts[i]
            out_peak[q] = np.inf
        e = memo_n[0]
        if e < memo_keys.shape[0]:
            memo_keys[e] = key_bits
            memo_ctrl[e] = out_ctrl[q]
            memo_peak[e] = out_peak[q]
            memo_ok[e] = out_ok[q]
            memo_n[0] = e + 1
        if must[q] and not out_ok[q]:
            return out_ctrl, out_peak, out_ok, q + 1
    return out_ctrl, out_peak, out_ok, m


@njit(cache=True)
def _try_repairs(pts, caps, cand_a, cand_b, cand_mid, cand_nm, was_bad, checks, max_checks, evals, max_evals,
                 max_total, peak, da, c, nx, ny, ox, oy, inv, r_fp, grid_a, peak_tab, k_max, target, step, cos_reversal,
                 n_spreads, ratio, lam, tau, t_in, t_out, offsets, radius, memo_keys, memo_ctrl, memo_peak, memo_ok,
                 memo_n):  # pragma: no cover - compiled
    """:meth:`_Ctx.try_repairs_reference`, compiled: the same quick tests (:func:`_quick_pass_into`),
    the same new polylines and the same corners (:func:`_corners_kernel`, stopping at the first
    infeasible one that must not be), so the same answer. Returns (candidate or -1, checks, evals)."""
    n_v = pts.shape[0]
    old_link = np.full(n_v - 1, np.nan)
    n_eval = 0
    j = 0
    while True:
        j, checks = _quick_pass_into(pts, caps, cand_a, cand_b, cand_mid, cand_nm, j, checks, max_checks, peak, da,
                                     k_max, c, nx, ny, ox, oy, inv, step, r_fp, target, old_link)
        if j < 0:
            return -1, checks, evals
        a = cand_a[j]
        b = cand_b[j]
        nm = cand_nm[j]
        lo = a - 1
        hi = a + nm  # the new links are lo .. hi (new indices)
        n_new = n_v - (b - a + 1) + nm
        w_lo = max(1, lo - 1)
        w_hi = min(hi + 2, n_new - 1)  # shares reach one further
        m = max(w_hi - w_lo, 0)
        ok_all = True
        if m > 0:
            new_pts = np.empty((n_new, 2))
            new_caps = np.empty(n_new)
            for k in range(a):
                new_pts[k] = pts[k]
                new_caps[k] = caps[k]
            for k in range(nm):
                new_pts[a + k] = cand_mid[j, k]
                new_caps[a + k] = np.inf
            for k in range(b + 1, n_v):
                new_pts[k - b - 1 + a + nm] = pts[k]
                new_caps[k - b - 1 + a + nm] = caps[k]
            tol_lo = lo - 1 >= 0 and was_bad[lo - 1]
            tol_hi = b + 2 < n_v and was_bad[b + 2]
            which = np.arange(w_lo, w_hi)
            must = np.ones(m, dtype=np.bool_)
            for q in range(m):
                if (which[q] == lo - 1 and tol_lo) or (which[q] == hi + 1 and tol_hi):
                    must[q] = False
            _, _, ok, done = _corners_kernel(c, nx, ny, ox, oy, inv, new_pts, new_caps, which, must, grid_a, peak_tab,
                                             k_max, target, step, cos_reversal, n_spreads, ratio, lam, tau, t_in,
                                             t_out, offsets, radius, memo_keys, memo_ctrl, memo_peak, memo_ok, memo_n)
            ok_all = done == m
            for q in range(m):
                if must[q] and not ok[q]:
                    ok_all = False
        if ok_all:
            return j, checks, evals
        j += 1
        n_eval += 1
        evals += 1
        if n_eval >= max_evals or evals >= max_total:
            return -1, checks, evals


def _repair(
    ctx: _Ctx, pts: np.ndarray, caps: np.ndarray, corners: dict[int, _Corner]
) -> tuple[np.ndarray, np.ndarray, dict[int, _Corner]]:
    """Replace runs of anchors around infeasible corners by simpler corners (ours).

    Turning-point removal leaves the anchors where A* bent round an obstacle; close together,
    their corners have too little room for the turning radius (typically the U-turn round a bed
    end: four or five anchors a few decimetres apart), or a corner sits where its curve cannot
    clear the obstacle. For the first infeasible corner, every window of up to
    ``repair_max_window`` consecutive anchors holding it is replaced by
    (a) one vertex where the lines into and out of the window meet (the corners merged into one
    curve with longer legs), or one vertex slid along either of those lines;
    (b) when the window turns by more than 100 degrees, a rectangular U-turn: two vertices at
    the same depth along the turn's axis (across the entry-exit line, the bisector of the
    entry and exit directions, or the straight run before or after the window), sharing the
    cross leg, at depths within ``uturn_reach_m`` of the window's farthest anchor;
    (c) when the lines into and out of the window are (nearly) parallel, a jog: two vertices at
    the same depth along either line, at depths within ``uturn_reach_m`` of the window's
    anchors. With a kept start heading, a window that starts at the lead-in point only gets
    options on the heading's line.
    Candidates are tried shortest polyline first. One is taken when its new links keep the
    clearance of the links it replaces (at most half-width + margin, at least the footprint
    circles' radius), the corners of the window and its two ends have the spread the curvature
    limit needs and feasible curves (curvature and footprint, as always), and the corners one
    further, whose shares change, are no worse than before. Vertices with a
    spread cap (the coverage route's run ends) are never replaced. Repeats while corners get
    repaired, within a budget of candidates (``repair_max_checks``, ``repair_max_evaluations``
    per corner, ``repair_max_total_evaluations``); what is left is reported as before.
    Implementation (ours): the candidates come as arrays (:func:`_repair_candidates`); the quick
    tests (room, link clearance, :func:`_quick_pass`) and the curves of those that pass
    (:func:`_corners_kernel`) run in one compiled call per vertex (:meth:`_Ctx.try_repairs`, the
    loop of :meth:`_Ctx.try_repairs_reference`, which the tests compare it with).
    """
    cfg = ctx.config
    skip = 0
    checks = evals = 0
    for _ in range(4 * len(pts)):
        if checks >= cfg.repair_max_checks or evals >= cfg.repair_max_total_evaluations:
            break  # the time budget is spent: what is left stays reported
        bad = [i for i in sorted(corners) if not corners[i].feasible]
        if len(bad) <= skip:
            break
        i = bad[skip]
        cand = _repair_candidates(ctx, pts, caps, i)
        was_bad = np.zeros(len(pts), dtype=np.bool_)  # the corners infeasible before
        for k, c in corners.items():
            was_bad[k] = not c.feasible
        j, checks, evals = ctx.try_repairs(pts, caps, cand, was_bad, checks, evals)
        if j < 0:
            skip += 1  # leave this one, try the next
            continue
        a, b, mid = int(cand.a[j]), int(cand.b[j]), cand.mid[j, : cand.nm[j]]
        pts, caps = np.vstack([pts[:a], mid, pts[b + 1 :]]), np.concatenate([caps[:a], np.full(len(mid), np.inf),
                                                                             caps[b + 1 :]])
        corners = ctx.corners(pts, caps, range(1, len(pts) - 1))
    return pts, caps, corners


@dataclass(frozen=True, eq=False)
class _Candidates:
    """Repairs of one vertex, shortest polyline first: each replaces the vertices ``a .. b`` by
    the first ``nm`` (1 or 2) rows of ``mid``."""

    length: np.ndarray  # (C,) polyline length after the repair
    a: np.ndarray  # (C,) int
    b: np.ndarray  # (C,) int
    mid: np.ndarray  # (C, 2, 2) new vertices
    nm: np.ndarray  # (C,) int: how many of them


def _repair_candidates(ctx: _Ctx, pts: np.ndarray, caps: np.ndarray, i: int) -> _Candidates:
    """Each repair of vertex ``i`` that replaces the vertices ``a .. b`` (:class:`_Candidates`),
    shortest polyline first (stable: options of equal length in the order generated). Compiled
    (:func:`_candidates_kernel`, ours: the windows' options in one call); the same in Python is
    :func:`_repair_candidates_reference`."""
    cfg = ctx.config
    pts = np.ascontiguousarray(pts, dtype=float)
    length, a, b, mid, nm = _candidates_kernel(pts, np.isfinite(caps), int(i), int(cfg.repair_max_window),
                                               bool(ctx.keep_start_heading), float(cfg.uturn_step_m),
                                               float(cfg.uturn_reach_m))
    return _Candidates(length, a, b, mid, nm)


def _repair_candidates_reference(ctx: _Ctx, pts: np.ndarray, caps: np.ndarray, i: int) -> _Candidates:
    """:func:`_repair_candidates` in Python over the option makers (:func:`_window_options`): its
    readable statement (the tests check that both give the same candidates, bit for bit)."""
    cfg = ctx.config
    n_v = len(pts)
    seg = np.diff(pts, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    u = seg / seg_len[:, None]
    turn = np.arctan2(u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0], np.sum(u[:-1] * u[1:], axis=1))
    total = seg_len.sum()
    capped = np.isfinite(caps).tolist()
    parts: list[tuple[np.ndarray, np.ndarray, int, int, float]] = []
    for a in range(max(1, i - cfg.repair_max_window + 1), i + 1):
        for b in range(i, min(n_v - 2, a + cfg.repair_max_window - 1) + 1):
            if any(capped[a : b + 1]):
                continue  # a capped vertex (a coverage run's end) stays where it is
            swept = float(turn[a - 1 : b].sum())  # signed turn over the window's vertices
            mid, nm = _window_options(pts, u, seg_len, a, b, swept, cfg, ctx.keep_start_heading and a == 1)
            if not len(nm):
                continue
            parts.append((mid, nm, a, b, float(total - seg_len[a - 1 : b + 1].sum())))
    if not parts:
        return _Candidates(np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2, 2)),
                           np.zeros(0, np.int64))
    # the options of all windows at once (ours: one compiled call; each option's length as before)
    mid = np.concatenate([p[0] for p in parts])
    nm = np.concatenate([p[1] for p in parts])
    a_of = np.concatenate([np.full(len(p[1]), p[2], dtype=np.int64) for p in parts])
    b_of = np.concatenate([np.full(len(p[1]), p[3], dtype=np.int64) for p in parts])
    base = np.concatenate([np.full(len(p[1]), p[4]) for p in parts])
    length, ok = _option_lengths_of(mid, nm, pts, a_of, b_of, base)
    order = np.flatnonzero(ok)[np.argsort(length[ok], kind="stable")]
    return _Candidates(length[order], a_of[order], b_of[order], np.ascontiguousarray(mid[order]), nm[order])


@njit(cache=True)
def _np_block_sum(x, lo, hi):  # pragma: no cover - compiled
    """numpy's pairwise sum of a run of at most 128: sequential below 8, else eight partial sums
    combined as a tree, the rest added in turn."""
    n = hi - lo
    if n < 8:
        s = 0.0
        for k in range(lo, hi):
            s += x[k]
        return s
    r = np.empty(8)
    for q in range(8):
        r[q] = x[lo + q]
    i = 8
    while i < n - n % 8:
        for q in range(8):
            r[q] += x[lo + i + q]
        i += 8
    s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        s += x[lo + i]
        i += 1
    return s


@njit(cache=True)
def _np_sum(x, lo, hi):  # pragma: no cover - compiled
    """``x[lo:hi].sum()`` as numpy adds a contiguous float64 run, bit for bit (ours; the tests compare
    the two): runs of up to 128 by :func:`_np_block_sum`, longer ones split in two (the first part
    a multiple of 8 long) and the halves added, numpy's recursion on a stack of our own (a recursive
    function in numba's cache can crash on loading)."""
    if hi - lo <= 128:
        return _np_block_sum(x, lo, hi)
    s_lo = np.empty(64, dtype=np.int64)
    s_hi = np.empty(64, dtype=np.int64)
    stage = np.empty(64, dtype=np.int64)  # 0 new, 1 waits for its first half, 2 has it, 3 waits for its second
    left = np.empty(64)
    s_lo[0], s_hi[0], stage[0] = lo, hi, 0
    sp = 1
    while True:
        t = sp - 1
        l, h = s_lo[t], s_hi[t]
        if h - l <= 128:
            v = _np_block_sum(x, l, h)
            sp -= 1
            while True:  # hand the value up
                if sp == 0:
                    return v
                p = sp - 1
                if stage[p] == 1:
                    left[p] = v
                    stage[p] = 2
                    break
                v = left[p] + v
                sp -= 1
            continue
        n2 = (h - l) // 2
        n2 -= n2 % 8
        if stage[t] == 0:
            stage[t] = 1
            s_lo[sp], s_hi[sp], stage[sp] = l, l + n2, 0
        else:  # stage 2
            stage[t] = 3
            s_lo[sp], s_hi[sp], stage[sp] = l + n2, h, 0
        sp += 1


@njit(cache=True)
def _np_arange(start, stop, step):  # pragma: no cover - compiled
    """``np.arange(start, stop, step)`` for floats, bit for bit: numpy sets the first two values and
    fills the rest as ``start + i * (second - start)`` (ours; the tests compare the two)."""
    n = math.ceil((stop - start) / step)
    if not n > 0:
        return np.empty(0)
    out = np.empty(int(n))
    out[0] = start
    if out.shape[0] > 1:
        out[1] = start + step
        delta = out[1] - start
        for k in range(2, out.shape[0]):
            out[k] = start + k * delta
    return out


@njit(cache=True, inline="always")
def _dot2(px, py, ax, ay):  # pragma: no cover - compiled
    return px * ax + py * ay


@njit(cache=True)
def _push_option(buf, n, x0, y0, x1, y1):  # pragma: no cover - compiled
    """Row ``n`` of the (C, 2, 2) option buffer, grown (doubled) where it is full; returns the buffer."""
    if n >= buf.shape[0]:
        grown = np.zeros((2 * buf.shape[0], 2, 2))
        grown[:n] = buf[:n]
        buf = grown
    buf[n, 0, 0] = x0
    buf[n, 0, 1] = y0
    buf[n, 1, 0] = x1
    buf[n, 1, 1] = y1
    return buf


@njit(cache=True)
def _push_pairs(buf, n, ax, ay, p_in, p_out, c_lo, c_hi, step):  # pragma: no cover - compiled
    """:func:`_pairs_at` at the depths ``np.arange(c_lo, c_hi + 1e-9, step)`` along (ax, ay), pushed
    as two-vertex options; returns (buffer, count)."""
    in_ax = _dot2(p_in[0], p_in[1], ax, ay)
    out_ax = _dot2(p_out[0], p_out[1], ax, ay)
    depths = _np_arange(c_lo, c_hi + 1e-9, step)
    for k in range(depths.shape[0]):
        di = depths[k] - in_ax
        do = depths[k] - out_ax
        buf = _push_option(buf, n, p_in[0] + di * ax, p_in[1] + di * ay, p_out[0] + do * ax, p_out[1] + do * ay)
        n += 1
    return buf, n


@njit(cache=True)
def _push_depths(buf, n, pts, ax, ay, a, b, p_in, p_out, step, reach):  # pragma: no cover - compiled
    """:func:`_depths`: pairs within ``reach`` of the window's farthest anchor along (ax, ay)."""
    far = -np.inf
    for k in range(a, b + 1):
        v = _dot2(pts[k, 0], pts[k, 1], ax, ay)
        if v > far:
            far = v
    in_ax = _dot2(p_in[0], p_in[1], ax, ay)
    out_ax = _dot2(p_out[0], p_out[1], ax, ay)
    c_lo = max(in_ax + step, out_ax + step, far - reach)
    return _push_pairs(buf, n, ax, ay, p_in, p_out, c_lo, far + reach, step)


@njit(cache=True)
def _window_options_into(buf, n, pts, u, seg_len, a, b, swept, entry, step, reach):  # noqa: C901  # pragma: no cover - compiled (the three option makers in turn, as _window_options calls them)
    """:func:`_window_options` of the window ``a .. b`` pushed onto the buffer from row ``n``: the
    single vertices (nm 1, second row zero), then the U-turn pairs, then the jogs, each in the
    order :func:`_vertex_options`, :func:`_uturn_options` and :func:`_jog_options` make them.
    Returns (buffer, rows, of which single)."""
    p_in = pts[a - 1]
    p_out = pts[b + 1]
    ux_in, uy_in = u[a - 1, 0], u[a - 1, 1]
    ux_out, uy_out = u[b, 0], u[b, 1]
    n0 = n
    if abs(swept) < math.radians(150.0) or entry:  # (a) vertices
        den = ux_in * uy_out - uy_in * ux_out
        if abs(den) > 1e-9 and a < b:
            wx = p_out[0] - p_in[0]
            wy = p_out[1] - p_in[1]
            t = (wx * uy_out - wy * ux_out) / den
            s_ = (wx * uy_in - wy * ux_in) / den
            if t > 1e-3 and s_ > 1e-3:
                buf = _push_option(buf, n, p_in[0] + t * ux_in, p_in[1] + t * uy_in, 0.0, 0.0)
                n += 1
        if not entry:
            d = _np_arange(max(step, seg_len[b] - reach), seg_len[b] + reach + 1e-9, step)
            for k in range(d.shape[0]):
                buf = _push_option(buf, n, p_out[0] - d[k] * ux_out, p_out[1] - d[k] * uy_out, 0.0, 0.0)
                n += 1
        lo = step if entry else max(step, seg_len[a - 1] - reach)
        d = _np_arange(lo, seg_len[a - 1] + reach + 1e-9, step)
        for k in range(d.shape[0]):
            buf = _push_option(buf, n, p_in[0] + d[k] * ux_in, p_in[1] + d[k] * uy_in, 0.0, 0.0)
            n += 1
    singles = n - n0
    if abs(swept) > math.radians(100.0):  # (b) U-turns
        if entry:
            buf, n = _push_depths(buf, n, pts, ux_in, uy_in, a, b, p_in, p_out, step, reach)
        else:
            axes = np.empty((4, 2))
            given = np.empty(4)  # the axis' component along u_in where known, else NaN
            n_ax = 0
            vx = p_out[0] - p_in[0]
            vy = p_out[1] - p_in[1]
            v_len = np.hypot(vx, vy)
            if v_len > 1e-9:
                ax, ay = vy / v_len, -vx / v_len
                along_in = _dot2(ax, ay, ux_in, uy_in)
                if not along_in > 0:
                    ax, ay = -ax, -ay
                    along_in = _dot2(ax, ay, ux_in, uy_in)
                if along_in > 0.7:
                    axes[n_ax, 0], axes[n_ax, 1], given[n_ax] = ax, ay, along_in
                    n_ax += 1
            bx = ux_in - ux_out
            by = uy_in - uy_out
            bis_len = np.hypot(bx, by)
            if bis_len > 1e-9:
                axes[n_ax, 0], axes[n_ax, 1], given[n_ax] = bx / bis_len, by / bis_len, np.nan
                n_ax += 1
            if a >= 2:
                axes[n_ax, 0], axes[n_ax, 1], given[n_ax] = u[a - 2, 0], u[a - 2, 1], np.nan
                n_ax += 1
            if b + 1 < u.shape[0]:
                axes[n_ax, 0], axes[n_ax, 1], given[n_ax] = -u[b + 1, 0], -u[b + 1, 1], np.nan
                n_ax += 1
            for q in range(n_ax):
                ax, ay = axes[q, 0], axes[q, 1]
                along = _dot2(ax, ay, ux_in, uy_in) if np.isnan(given[q]) else given[q]
                if along <= 0.0 or _dot2(ax, ay, ux_out, uy_out) >= 0.0:
                    continue
                buf, n = _push_depths(buf, n, pts, ax, ay, a, b, p_in, p_out, step, reach)
    if abs(swept) < math.radians(30.0) and a < b:  # (c) jogs
        for q in range(1 if entry else 2):
            ax, ay = (ux_in, uy_in) if q == 0 else (ux_out, uy_out)
            in_ax = _dot2(p_in[0], p_in[1], ax, ay)
            out_ax = _dot2(p_out[0], p_out[1], ax, ay)
            if out_ax - in_ax < 2 * step:
                continue
            lo_v, hi_v = np.inf, -np.inf
            for k in range(a, b + 1):
                v = _dot2(pts[k, 0], pts[k, 1], ax, ay)
                lo_v = min(lo_v, v)
                hi_v = max(hi_v, v)
            c_lo = max(in_ax + step, lo_v - reach)
            c_hi = min(out_ax - step, hi_v + reach)
            buf, n = _push_pairs(buf, n, ax, ay, p_in, p_out, c_lo, c_hi, step)
    return buf, n, singles


@njit(cache=True)
def _candidates_kernel(pts, capped, i, max_window, keep_start_heading, step, reach):  # pragma: no cover - compiled
    """:func:`_repair_candidates_reference` compiled: every window's options in the same order, their
    lengths as :func:`_option_lengths_of` measures them, the usable ones sorted (stable) by length.
    Returns (length, a, b, mid, nm)."""
    n_v = pts.shape[0]
    seg_len, u = _unit_steps(pts)
    turn = np.empty(max(n_v - 2, 0))
    for k in range(n_v - 2):
        turn[k] = math.atan2(u[k, 0] * u[k + 1, 1] - u[k, 1] * u[k + 1, 0],
                             _np_sum2(u[k, 0] * u[k + 1, 0], u[k, 1] * u[k + 1, 1]))
    total = _np_sum(seg_len, 0, n_v - 1)
    buf = np.zeros((256, 2, 2))
    nm_l = np.empty(0, dtype=np.int64)
    a_l = np.empty(0, dtype=np.int64)
    b_l = np.empty(0, dtype=np.int64)
    base_l = np.empty(0)
    n = 0
    for a in range(max(1, i - max_window + 1), i + 1):
        for b in range(i, min(n_v - 2, a + max_window - 1) + 1):
            skip = False
            for k in range(a, b + 1):
                if capped[k]:
                    skip = True
            if skip:
                continue  # a capped vertex (a coverage run's end) stays where it is
            swept = _np_sum(turn, a - 1, b)
            n0 = n
            buf, n, singles = _window_options_into(buf, n, pts, u, seg_len, a, b, swept,
                                                   keep_start_heading and a == 1, step, reach)
            if n == n0:
                continue
            m = n - n0
            nm_w = np.full(m, 2, dtype=np.int64)
            nm_w[:singles] = 1
            nm_l = np.concatenate((nm_l, nm_w))
            a_l = np.concatenate((a_l, np.full(m, a, dtype=np.int64)))
            b_l = np.concatenate((b_l, np.full(m, b, dtype=np.int64)))
            base_l = np.concatenate((base_l, np.full(m, total - _np_sum(seg_len, a - 1, b + 1))))
    mid = buf[:n]
    length, ok = _option_lengths_of(mid, nm_l, pts, a_l, b_l, base_l)
    keep = np.flatnonzero(ok)
    order = keep[np.argsort(length[keep], kind="mergesort")]
    return length[order], a_l[order], b_l[order], np.ascontiguousarray(mid[order]), nm_l[order]


@njit(cache=True, inline="always")
def _np_sum2(x, y):  # pragma: no cover - compiled
    """``np.sum`` of a row of two products (``np.sum(u[:-1] * u[1:], axis=1)``): ``x + y``."""
    return x + y


@njit(cache=True)
def _option_lengths_of(mid, nm, pts, a_of, b_of, base):  # pragma: no cover - compiled
    """:func:`_option_lengths` of options from several windows: option ``k`` replaces the vertices
    ``a_of[k] .. b_of[k]`` of ``pts``, the rest of the polyline measuring ``base[k]``."""
    n = nm.shape[0]
    length = np.empty(n)
    ok = np.empty(n, dtype=np.bool_)
    for k in range(n):
        legs, ok[k] = _option_legs(mid, nm, k, pts[a_of[k] - 1], pts[b_of[k] + 1])
        length[k] = base[k] + legs
    return length, ok


@njit(cache=True)
def _option_lengths(mid, nm, p_in, p_out, base):  # pragma: no cover - compiled
    """Per option, the polyline's length with it (``base`` plus its legs, summed as Python sums
    the list of legs; ``math.hypot`` as :func:`_py_hypot`) and whether no leg is degenerate (two
    vertices in one place)."""
    n = nm.shape[0]
    length = np.empty(n)
    ok = np.empty(n, dtype=np.bool_)
    for k in range(n):
        legs, ok[k] = _option_legs(mid, nm, k, p_in, p_out)
        length[k] = base + legs
    return length, ok


@njit(cache=True)
def _option_legs(mid, nm, k, p_in, p_out):  # pragma: no cover - compiled
    """Option ``k``'s legs from ``p_in`` through its ``nm[k]`` vertices to ``p_out``: their length
    (added in order) and whether none is degenerate."""
    last = nm[k] - 1
    l0 = _py_hypot(mid[k, 0, 0] - p_in[0], mid[k, 0, 1] - p_in[1])
    l1 = _py_hypot(p_out[0] - mid[k, last, 0], p_out[1] - mid[k, last, 1])
    legs = l0 + l1
    shortest = min(l0, l1)
    if nm[k] == 2:
        l2 = _py_hypot(mid[k, 1, 0] - mid[k, 0, 0], mid[k, 1, 1] - mid[k, 0, 1])
        legs += l2
        shortest = min(shortest, l2)
    return legs, not shortest < 1e-6


def _window_options(pts: np.ndarray, u: np.ndarray, seg_len: np.ndarray, a: int, b: int, swept: float,
                    cfg: SmoothingConfig, on_entry_line: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """New vertices for the window ``a .. b`` (see :func:`_repair`): (C, 2, 2) with the number
    of vertices of each, 1 or 2; ``on_entry_line``: only single vertices on the line into the
    window (a kept start heading)."""
    singles: list[np.ndarray] = []  # (m, 2) each
    pairs: list[np.ndarray] = []  # (m, 2, 2) each, after the singles
    if abs(swept) < math.radians(150.0) or on_entry_line:
        singles += _vertex_options(pts, u, seg_len, a, b, cfg, on_entry_line)
    if abs(swept) > math.radians(100.0):
        pairs += _uturn_options(pts, u, a, b, cfg, on_entry_line)
    if abs(swept) < math.radians(30.0) and a < b:
        pairs += _jog_options(pts, u, a, b, cfg, on_entry_line)
    one = np.concatenate(singles) if singles else np.zeros((0, 2))
    two = np.concatenate(pairs) if pairs else np.zeros((0, 2, 2))
    mid = np.zeros((len(one) + len(two), 2, 2))
    mid[: len(one), 0] = one
    mid[len(one) :] = two
    nm = np.full(len(mid), 2, dtype=np.int64)
    nm[: len(one)] = 1
    return mid, nm


def _along(pts: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """Each point's component along ``ax`` as ``x * ax_x + y * ax_y`` (ours: not ``pts @ ax``, whose
    BLAS kernel may fuse the multiply-adds differently from machine to machine)."""
    return pts[:, 0] * ax[0] + pts[:, 1] * ax[1]


def _pairs_at(p_in: np.ndarray, p_out: np.ndarray, ax: np.ndarray, depths: np.ndarray, in_ax=None,
              out_ax=None) -> np.ndarray:
    """Vertex pairs at each depth along ``ax``, one on the line through ``p_in``, one on the line
    through ``p_out`` (both across ``ax``): (m, 2, 2). ``in_ax``, ``out_ax``: ``p_in @ ax`` and
    ``p_out @ ax`` where the caller has them."""
    in_ax = p_in @ ax if in_ax is None else in_ax
    out_ax = p_out @ ax if out_ax is None else out_ax
    out = np.empty((len(depths), 2, 2))
    out[:, 0] = p_in + (depths - in_ax)[:, None] * ax
    out[:, 1] = p_out + (depths - out_ax)[:, None] * ax
    return out


def _jog_options(pts: np.ndarray, u: np.ndarray, a: int, b: int, cfg: SmoothingConfig,
                 on_entry_line: bool) -> list[np.ndarray]:
    """(c): a jog between (nearly) parallel lines in and out: two vertices at the same depth
    along the line in (or out), sharing the cross leg, at depths around the window's anchors."""
    p_in, p_out = pts[a - 1], pts[b + 1]
    step, reach = cfg.uturn_step_m, cfg.uturn_reach_m
    options: list[np.ndarray] = []
    for ax in ((u[a - 1],) if on_entry_line else (u[a - 1], u[b])):
        in_ax, out_ax = p_in @ ax, p_out @ ax
        if out_ax - in_ax < 2 * step:
            continue
        along = _along(pts[a : b + 1], ax)
        lo, hi = float(along.min()), float(along.max())
        c_lo, c_hi = max(in_ax + step, lo - reach), min(out_ax - step, hi + reach)
        options.append(_pairs_at(p_in, p_out, ax, np.arange(c_lo, c_hi + 1e-9, step), in_ax, out_ax))
    return options


def _vertex_options(pts: np.ndarray, u: np.ndarray, seg_len: np.ndarray, a: int, b: int,
                    cfg: SmoothingConfig, on_entry_line: bool) -> list[np.ndarray]:
    """(a): where the lines into and out of the window meet, and slides along either line."""
    p_in, p_out = pts[a - 1], pts[b + 1]
    u_in, u_out = u[a - 1], u[b]
    step, reach = cfg.uturn_step_m, cfg.uturn_reach_m
    options: list[np.ndarray] = []
    den = u_in[0] * u_out[1] - u_in[1] * u_out[0]
    if abs(den) > 1e-9 and a < b:
        w = p_out - p_in
        t = (w[0] * u_out[1] - w[1] * u_out[0]) / den
        s_ = (w[0] * u_in[1] - w[1] * u_in[0]) / den
        if t > 1e-3 and s_ > 1e-3:
            options.append((p_in + t * u_in)[None])
    if not on_entry_line:
        d = np.arange(max(step, seg_len[b] - reach), seg_len[b] + reach + 1e-9, step)
        options.append(p_out - d[:, None] * u_out)
    lo = step if on_entry_line else max(step, seg_len[a - 1] - reach)
    d = np.arange(lo, seg_len[a - 1] + reach + 1e-9, step)
    options.append(p_in + d[:, None] * u_in)
    return options


def _uturn_options(pts: np.ndarray, u: np.ndarray, a: int, b: int, cfg: SmoothingConfig,
                   on_entry_line: bool = False) -> list[np.ndarray]:
    """(b): rectangular U-turns about an axis: across the entry-exit line, the bisector of the
    entry and exit directions, or the straight run before or after the window (only the line
    into the window with ``on_entry_line``)."""
    p_in, p_out = pts[a - 1], pts[b + 1]
    u_in, u_out = u[a - 1], u[b]
    step, reach = cfg.uturn_step_m, cfg.uturn_reach_m
    if on_entry_line:
        return [_depths(pts, u_in, a, b, p_in, p_out, step, reach)]
    axes = []  # (axis, its ``@ u_in`` where known)
    v = p_out - p_in
    v_len = np.hypot(*v)
    if v_len > 1e-9:
        ax = np.array([v[1], -v[0]]) / v_len
        along_in = ax @ u_in
        if not along_in > 0:
            ax = -ax
            along_in = ax @ u_in
        if along_in > 0.7:
            axes.append((ax, along_in))
    bis = u_in - u_out
    bis_len = np.hypot(*bis)
    if bis_len > 1e-9:
        axes.append((bis / bis_len, None))
    if a >= 2:
        axes.append((u[a - 2], None))
    if b + 1 < len(u):
        axes.append((-u[b + 1], None))
    options: list[np.ndarray] = []
    for ax, along_in in axes:
        if (ax @ u_in if along_in is None else along_in) <= 0.0 or ax @ u_out >= 0.0:
            continue
        options.append(_depths(pts, ax, a, b, p_in, p_out, step, reach))
    return options


def _depths(pts: np.ndarray, ax: np.ndarray, a: int, b: int, p_in: np.ndarray, p_out: np.ndarray, step: float,
            reach: float) -> np.ndarray:
    """Vertex pairs at each depth along ``ax`` within ``reach`` of the window's farthest anchor."""
    far = float(_along(pts[a : b + 1], ax).max())
    in_ax, out_ax = p_in @ ax, p_out @ ax
    c_lo = max(in_ax + step, out_ax + step, far - reach)
    return _pairs_at(p_in, p_out, ax, np.arange(c_lo, far + reach + 1e-9, step), in_ax, out_ax)


def _share(length: float, mine: float, other: float, other_is_end: bool) -> float:
    """How much of a segment a corner may use: all of it if the other end is the path's start
    or goal, else a part in proportion to the two corners' needs (half if both need nothing)."""
    if other_is_end:
        return length
    total = mine + other
    return length * (0.5 if total <= 0 else mine / total)


def _sample(pts: np.ndarray, corners: list[_Corner | None], ds: float) -> Path:
    """Straight runs and corner curves sampled at about ``ds``, with analytic heading/curvature:
    from each vertex's corner start, the curve (Eq. 3, tau = k / n, n from the control polygon's
    length) with its heading and Eq. 6 curvature, then the straight run to the next corner start;
    the goal closes it. Compiled (:func:`_sample_kernel`, ours); :func:`_sample_reference` is the
    same with numpy, piece by piece."""
    n_v = len(pts)
    ctrl = np.zeros((n_v, 4, 2))
    has = np.zeros(n_v, dtype=np.bool_)
    for i in range(1, n_v - 1):
        c = corners[i]
        if c is not None:
            ctrl[i] = c.ctrl
            has[i] = True
    x, y, heading, curv, s = _sample_kernel(np.ascontiguousarray(pts, dtype=float), ctrl, has, float(ds))
    return Path(x, y, heading, curv, s)


@njit(cache=True)
def _sample_pieces(pts, ctrl, has, ds, out_xy, out_h, out_k):  # pragma: no cover - compiled
    """The samples of :func:`_sample` before duplicates are dropped; with ``out_xy`` of size 0
    only counted. Returns their number. The arithmetic is numpy's in :func:`_bezier` and
    :func:`_curvature`, element by element (``x ** 3`` as ``pow``, ``math.hypot`` as CPython's)."""
    n_v = pts.shape[0]
    fill = out_xy.shape[0] > 0
    m = 0
    cx = pts[0, 0]
    cy = pts[0, 1]
    for i in range(1, n_v):
        curve = False
        if i < n_v - 1 and has[i]:
            curve = _py_hypot(ctrl[i, 3, 0] - ctrl[i, 0, 0], ctrl[i, 3, 1] - ctrl[i, 0, 1]) >= 1e-9
        ex = ctrl[i, 0, 0] if curve else pts[i, 0]
        ey = ctrl[i, 0, 1] if curve else pts[i, 1]
        sx = ex - cx
        sy = ey - cy
        length = _py_hypot(sx, sy)
        if length > 1e-9:
            n = max(1, int(math.ceil(length / ds)))
            if fill:
                h = math.atan2(sy, sx)
                for k in range(n):
                    t = k / n  # excludes the end (the next piece starts there)
                    out_xy[m + k, 0] = cx + t * sx
                    out_xy[m + k, 1] = cy + t * sy
                    out_h[m + k] = h
                    out_k[m + k] = 0.0
            m += n
        if curve:
            approx = 0.0
            for j in range(3):
                approx += math.hypot(ctrl[i, j + 1, 0] - ctrl[i, j, 0], ctrl[i, j + 1, 1] - ctrl[i, j, 1])
            n = max(4, int(math.ceil(approx / ds)))
            if fill:
                p = ctrl[i]
                d = np.empty(4)  # first and second derivative
                for k in range(n):
                    t = k / n
                    u = 1.0 - t
                    for j in range(2):
                        out_xy[m + k, j] = math.pow(u, 3.0) * p[0, j] + 3 * t * u**2 * p[1, j] \
                            + 3 * t**2 * u * p[2, j] + math.pow(t, 3.0) * p[3, j]
                        d[j] = 3 * u**2 * (p[1, j] - p[0, j]) + 6 * u * t * (p[2, j] - p[1, j]) \
                            + 3 * t**2 * (p[3, j] - p[2, j])
                        d[2 + j] = 6 * u * (p[2, j] - 2 * p[1, j] + p[0, j]) + 6 * t * (p[3, j] - 2 * p[2, j] + p[1, j])
                    out_h[m + k] = math.atan2(d[1], d[0])
                    out_k[m + k] = (d[0] * d[3] - d[1] * d[2]) / math.pow(max(math.hypot(d[0], d[1]), 1e-12), 3.0)
            m += n
            cx = ctrl[i, 3, 0]
            cy = ctrl[i, 3, 1]
        else:
            cx = pts[i, 0]
            cy = pts[i, 1]
    if fill:
        # the goal, heading from the last sample (or the one before where they coincide)
        dx = pts[n_v - 1, 0] - out_xy[m - 1, 0]
        dy = pts[n_v - 1, 1] - out_xy[m - 1, 1]
        out_xy[m] = pts[n_v - 1]
        out_h[m] = math.atan2(dy, dx) if _py_hypot(dx, dy) > 1e-12 else out_h[m - 1]
        out_k[m] = 0.0
    return m + 1


@njit(cache=True)
def _sample_kernel(pts, ctrl, has, ds):  # pragma: no cover - compiled
    """:func:`_sample`'s arrays: x, y, heading, curvature and arc length, duplicates dropped."""
    n = _sample_pieces(pts, ctrl, has, ds, np.zeros((0, 2)), np.zeros(0), np.zeros(0))
    xy = np.empty((n, 2))
    h = np.empty(n)
    k = np.empty(n)
    _sample_pieces(pts, ctrl, has, ds, xy, h, k)
    keep = np.empty(n, dtype=np.bool_)
    keep[0] = True
    n_keep = 1
    for j in range(1, n):
        keep[j] = math.hypot(xy[j, 0] - xy[j - 1, 0], xy[j, 1] - xy[j - 1, 1]) > 1e-12
        n_keep += keep[j]
    x = np.empty(n_keep)
    y = np.empty(n_keep)
    hh = np.empty(n_keep)
    kk = np.empty(n_keep)
    s = np.empty(n_keep)
    q = 0
    for j in range(n):
        if keep[j]:
            x[q] = xy[j, 0]
            y[q] = xy[j, 1]
            hh[q] = h[j]
            kk[q] = k[j]
            s[q] = 0.0 if q == 0 else s[q - 1] + math.hypot(x[q] - x[q - 1], y[q] - y[q - 1])
            q += 1
    return x, y, hh, kk, s


def _sample_reference(pts: np.ndarray, corners: list[_Corner | None], ds: float) -> Path:
    """:func:`_sample` with numpy, piece by piece: its readable statement (the tests check that
    both give the same samples)."""
    xs: list[np.ndarray] = []
    hs: list[np.ndarray] = []
    ks: list[np.ndarray] = []
    cur = pts[0]
    n_v = len(pts)
    for i in range(1, n_v):
        c = corners[i] if i < n_v - 1 else None
        if c is not None and math.hypot(*(c.ctrl[3] - c.ctrl[0])) < 1e-9:
            c = None  # a zero-spread corner (a straight vertex, or a kept sharp one): no curve
        end = c.ctrl[0] if c is not None else pts[i]
        seg = end - cur
        length = math.hypot(seg[0], seg[1])
        if length > 1e-9:
            n = max(1, int(math.ceil(length / ds)))
            t = np.arange(n) / n  # excludes the end (the next piece starts there)
            xs.append(cur[None, :] + t[:, None] * seg[None, :])
            hs.append(np.full(n, math.atan2(seg[1], seg[0])))
            ks.append(np.zeros(n))
        if c is not None:
            approx = float(np.sum(np.hypot(*np.diff(c.ctrl, axis=0).T)))
            n = max(4, int(math.ceil(approx / ds)))
            tau = np.arange(n) / n
            q, d1, d2 = _bezier(c.ctrl[None], tau)
            xs.append(q[0])
            hs.append(np.arctan2(d1[0, :, 1], d1[0, :, 0]))
            ks.append(_curvature(d1, d2)[0])
            cur = c.ctrl[3]
        else:
            cur = pts[i]
    last_dir = xs[-1][-1] if xs else pts[0]
    d = pts[-1] - last_dir
    xs.append(pts[-1][None, :])
    hs.append(np.array([math.atan2(d[1], d[0]) if math.hypot(*d) > 1e-12 else hs[-1][-1]]))
    ks.append(np.zeros(1))
    xy = np.vstack(xs)
    heading = np.concatenate(hs)
    curv = np.concatenate(ks)
    keep = np.r_[True, np.hypot(*np.diff(xy, axis=0).T) > 1e-12]
    xy, heading, curv = xy[keep], heading[keep], curv[keep]
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    return Path(xy[:, 0].copy(), xy[:, 1].copy(), heading, curv, s)


def smooth(
    grid: OccupancyGrid,
    raw_xy: np.ndarray,
    vehicle: VehicleGeometry = _VEHICLE,
    config: SmoothingConfig = SmoothingConfig(),
    keep_start_heading: bool = False,
) -> SmoothingResult:
    """Turning-point removal, then Bézier corners: the paper's optimisations (2) and (3).

    ``keep_start_heading`` (ours): the first raw segment is the cart's heading at the start (a
    lead-in point ahead of it); the path then leaves the start along it: turning-point removal
    starts from the second point, and a corner repair moves that point only along the heading.
    """
    t0 = time.perf_counter()
    raw_xy = np.asarray(raw_xy, dtype=float)
    if raw_xy.ndim != 2 or raw_xy.shape[1] != 2 or len(raw_xy) < 2:
        raise SmoothingError(f"smooth needs an (N >= 2, 2) polyline, got shape {raw_xy.shape}")
    n_tp = len(turning_point_indices(raw_xy))
    if keep_start_heading and len(raw_xy) > 2:
        anchors = np.vstack([raw_xy[:1], remove_redundant_turning_points(grid, raw_xy[1:], vehicle, config)])
    else:
        anchors = remove_redundant_turning_points(grid, raw_xy, vehicle, config)
    path, n_corners, n_bad, peak = smooth_corners(grid, anchors, vehicle, config,
                                                  keep_start_heading=keep_start_heading)
    return SmoothingResult(path, anchors, n_tp, n_corners, n_bad, peak, time.perf_counter() - t0)
