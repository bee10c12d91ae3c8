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
named geometry and to the hall's walls at each pose, vectorised with shapely.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planners.grid import OccupancyGrid
from planners.types import Path, PlanningError, VehicleGeometry
from planners.validation import check_fields

_VEHICLE = VehicleGeometry()


class BodyClearance:
    """The cart body's rectangle (rear axle at the pose) against a grid's named geometry and the
    hall's walls: the clearance in metres at each pose (<= 0: touching or overlapping)."""

    def __init__(self, grid: OccupancyGrid, vehicle: VehicleGeometry = _VEHICLE) -> None:
        import shapely

        if not grid.named_obstacles:
            raise PlanningError("BodyClearance needs a grid with its named geometry (OccupancyGrid.from_layout "
                                "or from_polygons with names)")
        self.grid = grid
        self.tree = shapely.STRtree([g for _, g in grid.named_obstacles])
        rb, fr, hw = vehicle.rear_overhang_m, vehicle.front_from_rear_axle_m, vehicle.half_width_m
        self._a = np.array([-rb, fr, fr, -rb])
        self._b = np.array([-hw, -hw, hw, hw])

    def __call__(self, x: np.ndarray, y: np.ndarray, heading_rad: np.ndarray) -> np.ndarray:
        import shapely

        x, y, h = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(heading_rad, float))
        c, s_ = np.cos(h)[..., None], np.sin(h)[..., None]
        cx = x[..., None] + c * self._a - s_ * self._b  # (..., 4) corners
        cy = y[..., None] + s_ * self._a + c * self._b
        rects = shapely.polygons(np.stack([cx, cy], axis=-1).reshape(-1, 4, 2))
        near, dist = self.tree.query_nearest(rects, return_distance=True, all_matches=False)
        clear = np.full(len(rects), np.inf)
        clear[near[0]] = dist
        x0, y0, x1, y1 = self.grid.bounds_m
        wall = np.minimum(np.minimum(cx.min(axis=-1) - x0, x1 - cx.max(axis=-1)),
                          np.minimum(cy.min(axis=-1) - y0, y1 - cy.max(axis=-1)))
        return np.minimum(clear.reshape(x.shape), wall)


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
