"""Small 2-D geometry kernels for the simulator: ray casts and footprint distances.

Pymunk does the contact detection; these routines answer the questions asked every control step
(lidar ranges, free-space gaps between footprints, the nearest route sample) and are compiled
with numba: they loop over beams x edges, which compiled takes microseconds where numpy's
temporaries cost a hundred. ``tests/env/test_world.py`` checks the ray caster against pymunk's
own ``segment_query_first`` on the same world, and the gaps against shapely.

Conventions: segments are rows ``x0, y0, x1, y1``; polygons are counter-clockwise corner arrays.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

INF = np.inf


@njit(cache=True)
def rect_corners(x, y, heading, back, front, half_w):  # pragma: no cover - compiled
    """Corners (4, 2), counter-clockwise, of a rectangle spanning ``[-back, front]`` along
    ``heading`` and ``[-half_w, half_w]`` across it, about the point (x, y)."""
    c, s = math.cos(heading), math.sin(heading)
    out = np.empty((4, 2))
    out[0, 0], out[0, 1] = x - c * back + s * half_w, y - s * back - c * half_w
    out[1, 0], out[1, 1] = x + c * front + s * half_w, y + s * front - c * half_w
    out[2, 0], out[2, 1] = x + c * front - s * half_w, y + s * front + c * half_w
    out[3, 0], out[3, 1] = x - c * back - s * half_w, y - s * back + c * half_w
    return out


def polygon_segments(corners: np.ndarray) -> np.ndarray:
    """Closed polygon (N, 2) -> its edges as (N, 4) rows ``x0, y0, x1, y1``."""
    n = len(corners)
    out = np.empty((n, 4))
    out[:, :2] = corners
    out[:-1, 2:] = corners[1:]
    out[-1, 2:] = corners[0]
    return out


@njit(cache=True, fastmath=False)
def ray_cast(ox, oy, angles, max_range, segments, circles):  # pragma: no cover - compiled
    """Range along each beam angle (world frame) to the first hit, capped at ``max_range``.

    ``segments`` (S, 4); ``circles`` (C, 3) as ``x, y, r``. Segments whose bounding box lies
    beyond ``max_range`` of the origin are skipped.
    """
    nb = angles.shape[0]
    out = np.full(nb, max_range)
    ns = segments.shape[0]
    keep = np.empty(ns, dtype=np.bool_)
    for j in range(ns):
        x0, y0, x1, y1 = segments[j, 0], segments[j, 1], segments[j, 2], segments[j, 3]
        keep[j] = not (
            min(x0, x1) > ox + max_range
            or max(x0, x1) < ox - max_range
            or min(y0, y1) > oy + max_range
            or max(y0, y1) < oy - max_range
        )
    for i in range(nb):
        dx = math.cos(angles[i])
        dy = math.sin(angles[i])
        best = max_range
        for j in range(ns):
            if not keep[j]:
                continue
            px = segments[j, 0] - ox
            py = segments[j, 1] - oy
            ex = segments[j, 2] - segments[j, 0]
            ey = segments[j, 3] - segments[j, 1]
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            t = (px * ey - py * ex) / den
            if t < 0.0 or t >= best:
                continue
            u = (px * dy - py * dx) / den
            if 0.0 <= u <= 1.0:
                best = t
        for j in range(circles.shape[0]):
            cx = circles[j, 0] - ox
            cy = circles[j, 1] - oy
            r = circles[j, 2]
            b = dx * cx + dy * cy
            disc = b * b - (cx * cx + cy * cy - r * r)
            if disc < 0.0:
                continue
            sq = math.sqrt(disc)
            t = b - sq
            if t < 0.0:
                t = b + sq  # the origin is inside the circle
            if 0.0 <= t < best:
                best = t
        out[i] = best
    return out


@njit(cache=True)
def scene_cast(ox, oy, angles, max_range, segments, actors):  # pragma: no cover - compiled
    """:func:`ray_cast` against static ``segments`` and the actors of an actor table
    (``greenspray_env.actors.actor_table``: people as discs, AGVs as boxes)."""
    n_box = 0
    for k in range(actors.shape[0]):
        if actors[k, 0] != 0.0:
            n_box += 1
    ns = segments.shape[0]
    segs = np.empty((ns + 4 * n_box, 4))
    segs[:ns] = segments
    circles = np.empty((actors.shape[0] - n_box, 3))
    j = ns
    c = 0
    for k in range(actors.shape[0]):
        x, y = actors[k, 1], actors[k, 2]
        if actors[k, 0] == 0.0:
            circles[c, 0], circles[c, 1], circles[c, 2] = x, y, actors[k, 6]
            c += 1
        else:
            half_l = 0.5 * actors[k, 7]
            box = rect_corners(x, y, actors[k, 3], half_l, half_l, 0.5 * actors[k, 8])
            for e in range(4):
                segs[j, 0], segs[j, 1] = box[e, 0], box[e, 1]
                segs[j, 2], segs[j, 3] = box[(e + 1) % 4, 0], box[(e + 1) % 4, 1]
                j += 1
    return ray_cast(ox, oy, angles, max_range, segs, circles)


@njit(cache=True)
def _point_seg(px, py, x0, y0, x1, y1):  # pragma: no cover - compiled
    ex = x1 - x0
    ey = y1 - y0
    ll = ex * ex + ey * ey
    t = 0.0
    if ll > 0.0:
        t = ((px - x0) * ex + (py - y0) * ey) / ll
        t = min(max(t, 0.0), 1.0)
    return math.hypot(px - x0 - t * ex, py - y0 - t * ey)


@njit(cache=True)
def _inside_convex(px, py, poly):  # pragma: no cover - compiled
    n = poly.shape[0]
    for k in range(n):
        ax, ay = poly[k, 0], poly[k, 1]
        bx, by = poly[(k + 1) % n, 0], poly[(k + 1) % n, 1]
        if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < -1e-12:
            return False
    return True


@njit(cache=True)
def convex_gap(a, b):  # pragma: no cover - compiled
    """Free-space distance between two convex counter-clockwise polygons (0 when they overlap)."""
    for k in range(a.shape[0]):
        if _inside_convex(a[k, 0], a[k, 1], b):
            return 0.0
    for k in range(b.shape[0]):
        if _inside_convex(b[k, 0], b[k, 1], a):
            return 0.0
    best = INF
    for p, q in ((a, b), (b, a)):
        n = q.shape[0]
        for i in range(p.shape[0]):
            for k in range(n):
                d = _point_seg(p[i, 0], p[i, 1], q[k, 0], q[k, 1], q[(k + 1) % n, 0], q[(k + 1) % n, 1])
                if d < best:
                    best = d
    return best


@njit(cache=True)
def convex_circle_gap(poly, cx, cy, r):  # pragma: no cover - compiled
    """Free-space distance between a convex polygon and a disc (0 when they overlap)."""
    if _inside_convex(cx, cy, poly):
        return 0.0
    n = poly.shape[0]
    best = INF
    for k in range(n):
        d = _point_seg(cx, cy, poly[k, 0], poly[k, 1], poly[(k + 1) % n, 0], poly[(k + 1) % n, 1])
        if d < best:
            best = d
    return max(best - r, 0.0)


@njit(cache=True)
def polygon_segments_gap(poly, segments, groups, n_groups, search_m):  # pragma: no cover - compiled
    """Minimum free-space distance from a convex polygon to the segments of each group.

    ``groups[j]`` names segment j's group; segments whose midpoint is farther than ``search_m``
    (plus half their length) from the polygon's first corner are skipped (their group keeps inf).
    The overlap case is not tested here: pymunk reports contacts.
    """
    out = np.full(n_groups, INF)
    n = poly.shape[0]
    rx, ry = poly[0, 0], poly[0, 1]
    for j in range(segments.shape[0]):
        x0, y0, x1, y1 = segments[j, 0], segments[j, 1], segments[j, 2], segments[j, 3]
        half = 0.5 * math.hypot(x1 - x0, y1 - y0)
        if math.hypot(0.5 * (x0 + x1) - rx, 0.5 * (y0 + y1) - ry) - half > search_m:
            continue
        best = INF
        for i in range(n):
            d = _point_seg(poly[i, 0], poly[i, 1], x0, y0, x1, y1)
            if d < best:
                best = d
        for k in range(n):
            ax, ay = poly[k, 0], poly[k, 1]
            bx, by = poly[(k + 1) % n, 0], poly[(k + 1) % n, 1]
            d = min(_point_seg(x0, y0, ax, ay, bx, by), _point_seg(x1, y1, ax, ay, bx, by))
            if d < best:
                best = d
        g = groups[j]
        if best < out[g]:
            out[g] = best
    return out


@njit(cache=True)
def nearest_index(xy, px, py, lo, hi):  # pragma: no cover - compiled
    """Index of the row of ``xy`` in ``[lo, hi)`` nearest to (px, py)."""
    best = INF
    arg = lo
    for i in range(lo, hi):
        d = (xy[i, 0] - px) ** 2 + (xy[i, 1] - py) ** 2
        if d < best:
            best = d
            arg = i
    return arg


@njit(cache=True)
def actor_gaps(
    cart, actors, route_xy, route_heading, route_s, hint, window, s_front, corridor_half_w, horizon_s
):  # pragma: no cover - compiled
    """Footprint and longitudinal gaps from the cart (corners (4, 2)) to every actor of an actor table.

    Returns ``(A, 2)``: the free-space gap, and the gap along the route from the front bumper (at
    arc length ``s_front``) to where the actor's footprint is or, crossing at constant velocity,
    meets the corridor of half-width ``corridor_half_w`` within ``horizon_s``; inf when it is not
    in the cart's path. The route is given by its samples; the actor is projected on it within
    ``window`` samples of ``hint`` (the cart's own sample), without clamping to the ends.
    ``greenspray_env.safety.longitudinal_gap`` is the readable reference of the second column.
    """
    n_r = route_xy.shape[0]
    length = route_s[n_r - 1]
    lo, hi = max(0, hint - window), min(n_r, hint + window + 1)
    out = np.empty((actors.shape[0], 2))
    for k in range(actors.shape[0]):
        x, y, head, vx, vy = actors[k, 1], actors[k, 2], actors[k, 3], actors[k, 4], actors[k, 5]
        if actors[k, 0] == 0.0:
            r = actors[k, 6]
            out[k, 0] = convex_circle_gap(cart, x, y, r)
            h_along = h_across = r
        else:
            ln, wd = actors[k, 7], actors[k, 8]
            out[k, 0] = convex_gap(cart, rect_corners(x, y, head, 0.5 * ln, 0.5 * ln, 0.5 * wd))
            rel = head - route_heading[hint]
            cr, sr = abs(math.cos(rel)), abs(math.sin(rel))
            h_along = 0.5 * (ln * cr + wd * sr)
            h_across = 0.5 * (ln * sr + wd * cr)
        i = nearest_index(route_xy, x, y, lo, hi)
        h = route_heading[i]
        c, s = math.cos(h), math.sin(h)
        dx, dy = x - route_xy[i, 0], y - route_xy[i, 1]
        lat = -s * dx + c * dy
        s_o = route_s[i] + c * dx + s * dy
        gap = INF
        if s_o - h_along <= length:
            v_s = c * vx + s * vy
            v_lat = -s * vx + c * vy
            outside = abs(lat) - h_across - corridor_half_w
            s_hit = INF
            if outside <= 0.0:
                s_hit = s_o
            elif lat * v_lat < 0.0 and outside < abs(v_lat) * horizon_s:
                s_hit = s_o + v_s * outside / abs(v_lat)
            if s_hit < INF and s_hit + h_along >= s_front:
                gap = max(0.0, s_hit - h_along - s_front)
        out[k, 1] = gap
    return out


@njit(cache=True)
def project_on_polyline(xy, heading, s_m, px, py, lo, hi):  # pragma: no cover - compiled
    """Nearest sample ``i`` in ``[lo, hi)`` of a sampled path to (px, py), the arc length there
    plus the offset along its heading (unclamped), and the signed offset to the left of it."""
    i = nearest_index(xy, px, py, lo, hi)
    c, s = math.cos(heading[i]), math.sin(heading[i])
    dx, dy = px - xy[i, 0], py - xy[i, 1]
    return i, s_m[i] + c * dx + s * dy, -s * dx + c * dy
