"""Circular fillets through a route's corners, each radius fitted to the room there (ours).

A task's route (the env's :class:`~greenspray_env.route.Route`) rounds every corner with one
radius, 1.3 m in the bundled files. Into a narrow aisle that radius can be the wrong one: a fillet
that ends 0.7 m before the mouth of a 1.16 m aisle brings the cart's front corner to the far
bed's corner still turning, 3 cm clear, and the cart, a degree or two behind the path's heading,
touches it. :func:`fit_fillets` rounds each corner of the route's polyline with the radius, among
a few from just above the cart's turning radius to 2 m, whose stretch keeps the body's rectangle
farthest from the named geometry and the hall's walls (ties within ``tie_m``: the larger radius,
the gentler turn); a route judged on a corridor round it caps the radii at its own. Corners are
independent: a fillet never takes more than half of a leg it shares with the next corner.

:class:`BodyClearance` is the exact body check shared with the lattice's tight spots
(:meth:`planners.lattice.LatticePlanner._exact_static`): the rectangle's distance to the grid's
named geometry and to the hall's walls at each pose. It runs as a numba kernel over the polygons'
rings (:func:`_rect_clearance`, GEOS's distance formulas, bounding boxes to skip far polygons);
:meth:`BodyClearance.reference` is the same with shapely's STRtree (the tests check that both give
the same floats).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planners.grid import OccupancyGrid
from planners.types import Path, PlanningError, VehicleGeometry
from planners.validation import check_fields

_VEHICLE = VehicleGeometry()


class BodyClearance:
    """The cart body's rectangle (rear axle at the pose) against a grid's named geometry and the
    hall's walls: the clearance in metres at each pose (<= 0: touching or overlapping)."""

    def __init__(self, grid: OccupancyGrid, vehicle: VehicleGeometry = _VEHICLE) -> None:
        if not grid.named_obstacles:
            raise PlanningError("BodyClearance needs a grid with its named geometry (OccupancyGrid.from_layout "
                                "or from_polygons with names)")
        self.grid = grid
        self._tree = None  # shapely's STRtree, built for the reference or geometry the kernel does not take
        self._rings = _flat_rings([g for _, g in grid.named_obstacles])
        rb, fr, hw = vehicle.rear_overhang_m, vehicle.front_from_rear_axle_m, vehicle.half_width_m
        self._a = np.array([-rb, fr, fr, -rb])
        self._b = np.array([-hw, -hw, hw, hw])

    def _corners(self, x, y, heading_rad):
        x, y, h = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(heading_rad, float))
        c, s_ = np.cos(h)[..., None], np.sin(h)[..., None]
        cx = x[..., None] + c * self._a - s_ * self._b  # (..., 4) corners
        cy = y[..., None] + s_ * self._a + c * self._b
        return x.shape, cx, cy

    def _walls(self, cx, cy) -> np.ndarray:
        x0, y0, x1, y1 = self.grid.bounds_m
        return np.minimum(np.minimum(cx.min(axis=-1) - x0, x1 - cx.max(axis=-1)),
                          np.minimum(cy.min(axis=-1) - y0, y1 - cy.max(axis=-1)))

    def __call__(self, x: np.ndarray, y: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
        if self._rings is None:  # geometry other than polygons: shapely
            return self.reference(x, y, heading_rad)
        shape, cx, cy = self._corners(x, y, heading_rad)
        fx = np.ascontiguousarray(cx.reshape(-1, 4))
        fy = np.ascontiguousarray(cy.reshape(-1, 4))
        clear = _rect_clearance(fx, fy, *self._rings)
        return np.minimum(clear.reshape(shape), self._walls(cx, cy))

    def reference(self, x: np.ndarray, y: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
        """:meth:`__call__` with shapely: the rectangles' distance to the nearest named geometry by
        its STRtree (GEOS), then the walls."""
        import shapely

        if self._tree is None:
            self._tree = shapely.STRtree([g for _, g in self.grid.named_obstacles])
        shape, cx, cy = self._corners(x, y, heading_rad)
        rects = shapely.polygons(np.stack([cx, cy], axis=-1).reshape(-1, 4, 2))
        near, dist = self._tree.query_nearest(rects, return_distance=True, all_matches=False)
        clear = np.full(len(rects), np.inf)
        clear[near[0]] = dist
        return np.minimum(clear.reshape(shape), self._walls(cx, cy))


def _flat_rings(geoms) -> tuple[np.ndarray, ...] | None:
    """The geometries' rings as flat arrays for :func:`_rect_clearance`: vertex x and y (each ring
    closed, as shapely stores it); per ring its first and one-past-last vertex and its bounding box;
    per polygon part its rings (the shell first); per geometry its parts and bounding box. None where
    a geometry is not a (multi)polygon."""
    import shapely

    vx, vy, r_lo, r_hi, r_box, p_lo, p_hi, g_lo, g_hi, g_box = [], [], [], [], [], [], [], [], [], []
    n = 0
    for g in geoms:
        parts = list(g.geoms) if g.geom_type == "MultiPolygon" else [g] if g.geom_type == "Polygon" else None
        if parts is None:
            return None
        parts = [q for q in parts if not q.is_empty]
        if not parts:
            continue
        g_lo.append(len(p_lo))
        for part in parts:
            p_lo.append(len(r_lo))
            for ring in [part.exterior, *part.interiors]:
                xy = shapely.get_coordinates(ring)
                vx.append(xy[:, 0])
                vy.append(xy[:, 1])
                r_lo.append(n)
                n += len(xy)
                r_hi.append(n)
                r_box.append(ring.bounds)
            p_hi.append(len(r_lo))
        g_hi.append(len(p_lo))
        g_box.append(g.bounds)
    if not g_box:
        return None
    i8 = np.int64
    return (np.concatenate(vx), np.concatenate(vy), np.array(r_lo, i8), np.array(r_hi, i8),
            np.array(r_box, dtype=float), np.array(p_lo, i8), np.array(p_hi, i8), np.array(g_lo, i8),
            np.array(g_hi, i8), np.array(g_box, dtype=float))


@njit(cache=True, inline="always")
def _pt_dist(px, py, qx, qy):  # pragma: no cover - compiled
    dx = px - qx
    dy = py - qy
    return math.sqrt(dx * dx + dy * dy)


@njit(cache=True)
def _pt_seg(px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    """Distance from p to the segment ab, as GEOS computes it (algorithm::Distance::pointToSegment)."""
    if ax == bx and ay == by:
        return _pt_dist(px, py, ax, ay)
    len2 = (bx - ax) * (bx - ax) + (by - ay) * (by - ay)
    r = ((px - ax) * (bx - ax) + (py - ay) * (by - ay)) / len2
    if r <= 0.0:
        return _pt_dist(px, py, ax, ay)
    if r >= 1.0:
        return _pt_dist(px, py, bx, by)
    s = ((ay - py) * (bx - ax) - (ax - px) * (by - ay)) / len2
    return abs(s) * math.sqrt(len2)


@njit(cache=True)
def _seg_seg(ax, ay, bx, by, cx, cy, dx, dy):  # pragma: no cover - compiled
    """Distance between the segments ab and cd, as GEOS computes it (Distance::segmentToSegment):
    0 where they cross, else the least of the four end-to-segment distances."""
    if ax == bx and ay == by:
        return _pt_seg(ax, ay, cx, cy, dx, dy)
    if cx == dx and cy == dy:
        return _pt_seg(dx, dy, ax, ay, bx, by)
    crossing = False
    if not (max(ax, bx) < min(cx, dx) or min(ax, bx) > max(cx, dx)
            or max(ay, by) < min(cy, dy) or min(ay, by) > max(cy, dy)):
        denom = (bx - ax) * (dy - cy) - (by - ay) * (dx - cx)
        if denom != 0.0:
            r = ((ay - cy) * (dx - cx) - (ax - cx) * (dy - cy)) / denom
            s = ((ay - cy) * (bx - ax) - (ax - cx) * (by - ay)) / denom
            crossing = 0.0 <= r <= 1.0 and 0.0 <= s <= 1.0
    if crossing:
        return 0.0
    return min(min(_pt_seg(ax, ay, cx, cy, dx, dy), _pt_seg(bx, by, cx, cy, dx, dy)),
               min(_pt_seg(cx, cy, ax, ay, bx, by), _pt_seg(dx, dy, ax, ay, bx, by)))


@njit(cache=True)
def _in_ring(px, py, vx, vy, lo, hi):  # pragma: no cover - compiled
    """Whether p lies inside the closed ring vx, vy[lo:hi] (crossing number)."""
    inside = False
    for k in range(lo, hi - 1):
        x0, y0, x1, y1 = vx[k], vy[k], vx[k + 1], vy[k + 1]
        if (y0 > py) != (y1 > py) and px < x0 + (py - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside


@njit(cache=True, inline="always")
def _box_dist2(ax0, ay0, ax1, ay1, bx0, by0, bx1, by1):  # pragma: no cover - compiled
    """Squared distance between two bounding boxes, as GEOS's Envelope::distanceSquared computes it
    (its rounding decides which segment pairs DistanceOp skips, and so the last bit of the result)."""
    dx = max(0.0, max(ax1, bx1) - min(ax0, bx0) - (ax1 - ax0) - (bx1 - bx0))
    dy = max(0.0, max(ay1, by1) - min(ay0, by0) - (ay1 - ay0) - (by1 - by0))
    return dx * dx + dy * dy


@njit(cache=True)
def _in_polygon(px, py, vx, vy, r_lo, r_hi, first, last):  # pragma: no cover - compiled
    """Whether p lies in the polygon part of rings ``first:last``: inside its shell (the first) and
    in none of its holes."""
    if not _in_ring(px, py, vx, vy, r_lo[first], r_hi[first]):
        return False
    for h in range(first + 1, last):
        if _in_ring(px, py, vx, vy, r_lo[h], r_hi[h]):
            return False
    return True


@njit(cache=True)
def _touches(cx, cy, i, vx, vy, r_lo, r_hi, p_lo, p_hi, lo, hi):  # pragma: no cover - compiled
    """GEOS's containment test of rectangle ``i`` against the parts ``lo:hi`` of one geometry: the
    rectangle's first corner in a part, or a part's first vertex in the rectangle."""
    for p in range(lo, hi):
        if _in_polygon(cx[i, 0], cy[i, 0], vx, vy, r_lo, r_hi, p_lo[p], p_hi[p]):
            return True
    for p in range(lo, hi):
        qx, qy = vx[r_lo[p_lo[p]]], vy[r_lo[p_lo[p]]]
        inside = False
        for k in range(4):
            k1 = (k + 1) % 4
            x0, y0, x1, y1 = cx[i, k], cy[i, k], cx[i, k1], cy[i, k1]
            if (y0 > qy) != (y1 > qy) and qx < x0 + (qy - y0) * (x1 - x0) / (y1 - y0):
                inside = not inside
        if inside:
            return True
    return False


@njit(cache=True)
def _facet_distance(cx, cy, i, box, vx, vy, r_lo, r_hi, r_box, lo, hi):  # pragma: no cover - compiled
    """GEOS's facet distance (DistanceOp::computeMinDistance over lines) of rectangle ``i`` (its
    bounding box ``box``) to the rings ``lo:hi``: its edges against theirs in GEOS's order, with
    GEOS's bounding-box skips against the least so far; 0 at the first crossing."""
    d = np.inf
    for r in range(lo, hi):
        rb = r_box[r]
        if math.sqrt(_box_dist2(box[0], box[1], box[2], box[3], rb[0], rb[1], rb[2], rb[3])) > d:
            continue
        for k in range(4):
            k1 = (k + 1) % 4
            ax, ay, ex, ey = cx[i, k], cy[i, k], cx[i, k1], cy[i, k1]
            sx0, sx1 = min(ax, ex), max(ax, ex)
            sy0, sy1 = min(ay, ey), max(ay, ey)
            if _box_dist2(sx0, sy0, sx1, sy1, rb[0], rb[1], rb[2], rb[3]) > d * d:
                continue
            for m in range(r_lo[r], r_hi[r] - 1):
                ux, uy, wx, wy = vx[m], vy[m], vx[m + 1], vy[m + 1]
                if _box_dist2(sx0, sy0, sx1, sy1, min(ux, wx), min(uy, wy), max(ux, wx), max(uy, wy)) > d * d:
                    continue
                e = _seg_seg(ax, ay, ex, ey, ux, uy, wx, wy)
                if e < d:
                    d = e
                if d <= 0.0:
                    return 0.0
    return d


@njit(cache=True)
def _rect_clearance(cx, cy, vx, vy, r_lo, r_hi, r_box, p_lo, p_hi, g_lo, g_hi, g_box):  # pragma: no cover
    """Each rectangle's (corners ``cx, cy[i]``, (R, 4)) distance to the nearest geometry, as GEOS's
    DistanceOp(rectangle, geometry) computes it: 0 where one holds the other's first vertex
    (:func:`_touches`), else the facet distance (:func:`_facet_distance`). A geometry whose bounding
    box lies farther than the best so far is skipped (its distance cannot be less)."""
    n = cx.shape[0]
    out = np.full(n, np.inf)
    box = np.empty(4)
    for i in range(n):
        box[0] = min(min(cx[i, 0], cx[i, 1]), min(cx[i, 2], cx[i, 3]))
        box[1] = min(min(cy[i, 0], cy[i, 1]), min(cy[i, 2], cy[i, 3]))
        box[2] = max(max(cx[i, 0], cx[i, 1]), max(cx[i, 2], cx[i, 3]))
        box[3] = max(max(cy[i, 0], cy[i, 1]), max(cy[i, 2], cy[i, 3]))
        best = np.inf
        for q in range(g_lo.shape[0]):
            gb = g_box[q]
            if math.sqrt(_box_dist2(box[0], box[1], box[2], box[3], gb[0], gb[1], gb[2], gb[3])) > best:
                continue
            if _touches(cx, cy, i, vx, vy, r_lo, r_hi, p_lo, p_hi, g_lo[q], g_hi[q]):
                best = 0.0
                break
            d = _facet_distance(cx, cy, i, box, vx, vy, r_lo, r_hi, r_box, p_lo[g_lo[q]], p_hi[g_hi[q] - 1])
            if d < best:
                best = d
            if best == 0.0:
                break
        out[i] = best
    return out


@dataclass(frozen=True)
class FilletConfig:
    """Settings of :func:`fit_fillets` (ours)."""

    #: candidate radii as multiples of the cart's turning radius (1.13 m: 1.18 ... 2.26 m)
    radius_factors: tuple[float, ...] = (1.04, 1.08, 1.15, 1.25, 1.4, 1.6, 1.8, 2.0)
    #: clearances this close to the best count as equal; the larger radius is taken
    tie_m: float = 0.01
    #: pose spacing of the clearance check and of the returned path (m)
    spacing_m: float = 0.05
    #: the stretch checked round a corner reaches this far along each leg past the fillet (m)
    reach_m: float = 1.5

    def __post_init__(self) -> None:
        check_fields(self, positive=("tie_m", "spacing_m", "reach_m"))
        if not self.radius_factors or any(not f >= 1.0 for f in self.radius_factors):
            raise ValueError("FilletConfig.radius_factors must be non-empty, each >= 1 (the turning radius)")


@dataclass(frozen=True, eq=False)
class FilletResult:
    path: Path
    radii_m: np.ndarray  # (corners,) the radius chosen at each interior corner (nan: a straight one)
    clearance_m: np.ndarray  # (corners,) the body's least clearance over each corner's stretch


def _corners(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    d = np.diff(pts, axis=0)
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / length[:, None]
    cross = u[:-1, 0] * u[1:, 1] - u[:-1, 1] * u[1:, 0]
    turn = np.arctan2(cross, np.einsum("ij,ij->i", u[:-1], u[1:]))  # signed, (K - 2,)
    return length, u, turn


def fillet_path(points, radii_m, spacing_m: float = 0.05) -> Path:
    """The polyline ``points`` (K, 2) with a circular arc of ``radii_m[i]`` at interior corner i
    (nan or 0: the corner kept sharp), sampled about ``spacing_m`` apart, heading and curvature exact.
    Raises ValueError where two fillets overlap on a leg."""
    pts = np.asarray(points, dtype=float)
    keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-9]
    pts = pts[keep]
    if len(pts) < 2:
        raise ValueError("fillet_path needs at least two distinct points")
    length, u, turn = _corners(pts)
    radii = np.nan_to_num(np.asarray(radii_m, dtype=float)[keep[1:-1]] if len(pts) > 2 else np.zeros(0))
    tang = radii * np.tan(np.abs(turn) / 2.0)
    used = np.r_[0.0, tang] + np.r_[tang, 0.0]
    if (used > length + 1e-9).any():
        i = int(np.argmax(used - length))
        raise ValueError(f"fillets overlap on leg {i}: they need {used[i]:.2f} m of its {length[i]:.2f} m")
    xs, ys, hs, ks = [], [], [], []

    def line(p0: np.ndarray, p1: np.ndarray, h: float) -> None:
        n = max(1, int(math.ceil(float(np.hypot(*(p1 - p0))) / spacing_m)))
        t = np.arange(n) / n
        xs.append(p0[0] + t * (p1[0] - p0[0]))
        ys.append(p0[1] + t * (p1[1] - p0[1]))
        hs.append(np.full(n, h))
        ks.append(np.zeros(n))

    cur = pts[0]
    for i in range(1, len(pts) - 1):
        h_in = math.atan2(u[i - 1, 1], u[i - 1, 0])
        if tang[i - 1] <= 1e-9 or abs(turn[i - 1]) < 1e-9:
            line(cur, pts[i], h_in)
            cur = pts[i]
            continue
        a = pts[i] - tang[i - 1] * u[i - 1]  # the arc's start
        line(cur, a, h_in)
        sgn = 1.0 if turn[i - 1] > 0 else -1.0
        r = radii[i - 1]
        centre = a + sgn * r * np.array([-u[i - 1, 1], u[i - 1, 0]])
        n = max(2, int(math.ceil(r * abs(turn[i - 1]) / spacing_m)))
        phi = np.arange(n) / n * turn[i - 1]
        h = h_in + phi
        xs.append(centre[0] + sgn * r * np.sin(h))
        ys.append(centre[1] - sgn * r * np.cos(h))
        hs.append(h)
        ks.append(np.full(n, sgn / r))
        cur = pts[i] + tang[i - 1] * u[i]
    line(cur, pts[-1], math.atan2(u[-1, 1], u[-1, 0]))
    x = np.concatenate([*xs, [pts[-1, 0]]])
    y = np.concatenate([*ys, [pts[-1, 1]]])
    h = np.concatenate([*hs, [math.atan2(u[-1, 1], u[-1, 0])]])
    k = np.concatenate([*ks, [0.0]])
    s = np.r_[0.0, np.cumsum(np.hypot(np.diff(x), np.diff(y)))]
    keep = np.r_[True, np.diff(s) > 1e-9]
    return Path(x[keep], y[keep], (h[keep] + math.pi) % (2 * math.pi) - math.pi, k[keep], s[keep])


def fit_fillets(grid: OccupancyGrid, points, vehicle: VehicleGeometry = _VEHICLE,
                config: FilletConfig = FilletConfig(), max_radius_m: float | None = None) -> FilletResult:
    """Round each interior corner of ``points`` with the candidate radius whose stretch keeps the
    body's rectangle farthest from the grid's named geometry and the hall's walls (module doc).
    ``max_radius_m`` caps the candidates (a route judged on a corridor round its own fillets: the
    fitted corners may tighten, never widen past it, and so stay within centimetres of the route).
    A corner whose legs leave room for no candidate gets the largest radius that fits (below the
    cart's turning radius: the path's drivability check then says so)."""
    pts = np.asarray(points, dtype=float)
    keep = np.r_[True, np.hypot(*np.diff(pts, axis=0).T) > 1e-9]
    pts = pts[keep]
    if len(pts) < 3:
        return FilletResult(fillet_path(pts, np.zeros(0), config.spacing_m), np.zeros(0), np.zeros(0))
    body = BodyClearance(grid, vehicle)
    length, u, turn = _corners(pts)
    n_c = len(turn)
    # each fillet may take all of an end leg, half of a shared one
    room_in = np.where(np.arange(n_c) == 0, length[:-1], 0.5 * length[:-1])
    room_out = np.where(np.arange(n_c) == n_c - 1, length[1:], 0.5 * length[1:])
    cands = vehicle.min_turn_radius_m * np.asarray(sorted(config.radius_factors))
    if max_radius_m is not None:
        cands = np.r_[cands[cands < max_radius_m], max_radius_m] if max_radius_m > cands[0] else cands[:1]
    radii = np.full(n_c, np.nan)
    clear = np.full(n_c, np.inf)
    for i in range(n_c):
        half = math.tan(abs(turn[i]) / 2.0)
        if half < 1e-6:
            continue
        fits = cands[cands * half <= min(room_in[i], room_out[i]) + 1e-9]
        if not len(fits):
            radii[i] = min(room_in[i], room_out[i]) / half
            continue
        corner = pts[i + 1]
        scores = []
        for r in fits:  # the corner's stretch: the fillet and reach_m of each leg beyond it
            t = r * half
            lo = corner - min(t + config.reach_m, length[i]) * u[i]
            hi = corner + min(t + config.reach_m, length[i + 1]) * u[i + 1]
            piece = fillet_path(np.array([lo, corner, hi]), np.array([r]), config.spacing_m)
            scores.append(float(body(piece.x_m, piece.y_m, piece.heading_rad).min()))
        scores = np.asarray(scores)
        ok = np.flatnonzero(scores >= scores.max() - config.tie_m)
        radii[i] = float(fits[ok[-1]])
        clear[i] = float(scores[ok[-1]])
    return FilletResult(fillet_path(pts, radii, config.spacing_m), radii, clear)
