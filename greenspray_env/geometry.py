"""Small vectorised 2-D geometry for the simulator: segments, ray casts, footprint distances.

Pymunk does the contact detection; these routines answer the questions asked every control step
(lidar ranges, free-space gaps between footprints) in a few numpy operations instead of one
Python-level pymunk query per beam. ``tests/env/test_sensors.py`` checks the ray caster against
pymunk's own ``segment_query_first`` on the same world.
"""

from __future__ import annotations

import math

import numpy as np


def rect_corners(x: float, y: float, heading: float, back: float, front: float, half_w: float) -> np.ndarray:
    """Corners (4, 2), counter-clockwise, of a rectangle spanning ``[-back, front]`` along
    ``heading`` and ``[-half_w, half_w]`` across it, about the point (x, y)."""
    c, s = math.cos(heading), math.sin(heading)
    lx = np.array([-back, front, front, -back])
    ly = np.array([-half_w, -half_w, half_w, half_w])
    return np.column_stack([x + c * lx - s * ly, y + s * lx + c * ly])


def polygon_segments(corners: np.ndarray) -> np.ndarray:
    """Closed polygon (N, 2) -> its edges as (N, 4) rows ``x0, y0, x1, y1``."""
    return np.hstack([corners, np.roll(corners, -1, axis=0)])


def ray_cast(
    origin: tuple[float, float],
    directions: np.ndarray,
    max_range: float,
    segments: np.ndarray,
    circles: np.ndarray,
) -> np.ndarray:
    """Range along each unit ``direction`` (B, 2) to the first hit, capped at ``max_range``.

    ``segments`` (S, 4) as ``x0, y0, x1, y1``; ``circles`` (C, 3) as ``x, y, r``.
    """
    ox, oy = origin
    ranges = np.full(len(directions), float(max_range))
    dx = directions[:, 0:1]
    dy = directions[:, 1:2]
    if len(segments):
        px = segments[:, 0] - ox
        py = segments[:, 1] - oy
        ex = segments[:, 2] - segments[:, 0]
        ey = segments[:, 3] - segments[:, 1]
        denom = dx * ey - dy * ex  # (B, S)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (px * ey - py * ex) / denom
            u = (px * dy - py * dx) / denom
        hit = (np.abs(denom) > 1e-12) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
        t = np.where(hit, t, np.inf)
        ranges = np.minimum(ranges, t.min(axis=1))
    if len(circles):
        cx = circles[:, 0] - ox
        cy = circles[:, 1] - oy
        r = circles[:, 2]
        b = dx * cx + dy * cy  # projection of centre on the ray (B, C)
        disc = b * b - (cx * cx + cy * cy - r * r)
        with np.errstate(invalid="ignore"):
            sq = np.sqrt(disc)
        t0 = b - sq
        t1 = b + sq
        # the first non-negative root; the origin inside a circle gives t1
        t = np.where(t0 >= 0.0, t0, t1)
        t = np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)
        ranges = np.minimum(ranges, t.min(axis=1))
    return ranges


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances (P, S) from points (P, 2) to segments (S, 4)."""
    ax = segments[:, 0]
    ay = segments[:, 1]
    ex = segments[:, 2] - ax
    ey = segments[:, 3] - ay
    ll = ex * ex + ey * ey
    qx = points[:, 0:1] - ax
    qy = points[:, 1:2] - ay
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(np.where(ll > 0, (qx * ex + qy * ey) / ll, 0.0), 0.0, 1.0)
    return np.hypot(qx - t * ex, qy - t * ey)


def points_in_convex(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Which points (P, 2) lie inside the counter-clockwise convex polygon ``corners`` (N, 2)."""
    e = np.roll(corners, -1, axis=0) - corners
    rel = points[:, None, :] - corners[None, :, :]
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    return np.all(cross >= -1e-12, axis=1)


def convex_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Free-space distance between two convex counter-clockwise polygons (0 when they overlap)."""
    if points_in_convex(a, b).any() or points_in_convex(b, a).any():
        return 0.0
    d1 = point_segment_distance(a, polygon_segments(b)).min()
    d2 = point_segment_distance(b, polygon_segments(a)).min()
    return float(min(d1, d2))


def convex_circle_gap(corners: np.ndarray, cx: float, cy: float, r: float) -> float:
    """Free-space distance between a convex polygon and a disc (0 when they overlap)."""
    p = np.array([[cx, cy]])
    if points_in_convex(p, corners)[0]:
        return 0.0
    d = point_segment_distance(p, polygon_segments(corners)).min()
    return float(max(d - r, 0.0))


def convex_segments_gap(corners: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Per-segment free-space distance from a convex polygon to segments (S, 4), without the
    overlap test (callers know the polygon is not inside an obstacle: pymunk reports that)."""
    if len(segments) == 0:
        return np.empty(0)
    d1 = point_segment_distance(corners, segments).min(axis=0)
    ends = np.vstack([segments[:, 0:2], segments[:, 2:4]])
    d2 = point_segment_distance(ends, polygon_segments(corners)).min(axis=1)
    n = len(segments)
    return np.minimum(d1, np.minimum(d2[:n], d2[n:]))
