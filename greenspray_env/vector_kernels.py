"""Compiled kernels of the native vector env (:mod:`greenspray_env.vector`): one call per vector
step does the cart's substeps for every sub-env, and one call the observation, the safety figures
and the reward of every sub-env.

Each kernel calls the single env's own compiled routines (``cart.bicycle_substeps``,
``geometry.scene_cast``, ``geometry.polygon_segments_gap``, ``geometry.actor_gaps``,
``geometry.project_on_polyline``) and repeats the few lines of Python arithmetic of
``GreenhouseEnv._observe`` and ``GreenhouseEnv.step`` operation for operation, so every sub-env's
numbers are the single env's, bit for bit (``tests/env/test_vector.py`` checks it on every id).
Two details keep it so: Python's ``x ** 2`` is libm's ``pow``, which differs from ``x * x`` in
the last bit about once in a thousand, so the kernels raise to a power that is a run-time argument
(``two``), which numba leaves to libm too; and the goal test's ``math.hypot`` (Python's own
algorithm, not libm's) is left to Python (:data:`OUT_NEAR_GOAL` marks the sub-envs that need it).

The cart's pose over a step in which no contact can begin is pymunk's own integration, repeated
exactly (``p += v dt``, ``angle += omega dt`` per substep: Chipmunk's ``cpBodyUpdatePosition`` with
no bias velocity, which no processed collision ever sets here); a step in which a contact could
begin goes through pymunk. "Cannot begin" is proved by :func:`clearance`: the free-space distance
from the cart's footprint to every obstacle, wall and actor (AGVs by their bounding disc, so any
turn of theirs is covered), less what the footprint and the actors can move in the step, stays
above :data:`CLEARANCE_MARGIN_M`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from greenspray_env.cart import bicycle_substeps
from greenspray_env.geometry import (
    _inside_convex,
    _point_seg,
    actor_gaps,
    convex_circle_gap,
    project_on_polyline,
    rect_corners,
    scene_cast,
)

INF = np.inf

#: Free space (m) that must remain, at the worst substep, for a step to skip pymunk: ten million
#: times the rounding error of the geometry, and far below anything a policy could exploit.
CLEARANCE_MARGIN_M = 0.01
#: Obstacles farther than this (m) from the cart are not examined by :func:`clearance` (a step moves
#: the footprint by well under this).
CLEARANCE_CAP_M = 1.0
#: Route samples either side of the cart's previous one searched by its projection (``Route.project``'s default).
PROJECT_WINDOW = 60
LONG_GAP_WINDOW = 120  # greenspray_env.safety.LONG_GAP_WINDOW

#: Columns of the per-sub-env float outputs of :func:`observe_batch`.
(
    OUT_S, OUT_IDX, OUT_LATERAL, OUT_HERR, OUT_GAP_PERSON, OUT_GAP_AGV, OUT_GAP_CROPS, OUT_GAP_STATIC,
    OUT_LONG, OUT_LONG_PERSON, OUT_LONG_AGV, OUT_NEAREST, OUT_COST, OUT_CLEARANCE, OUT_JERK, OUT_STEER_RATE,
    OUT_NEAR_GOAL, OUT_REWARD_NO_GOAL,
) = range(18)
N_OUT = 18
#: Reward terms, in the order ``GreenhouseEnv.step`` sums them.
TERM_NAMES = (
    "progress", "goal", "contact", "safety_zone", "violation", "lateral", "harsh_accel", "harsh_steer", "time",
)
#: Contact classes as codes (``-1``: no contact this episode).
CONTACT_CODES = {"person": 0, "agv": 1, "bed": 2, "pillar": 3, "clutter": 4, "wall": 5, "unknown": 6}


@njit(cache=True)
def _seg_seg(ax, ay, bx, by, cx, cy, dx, dy):  # pragma: no cover - compiled
    """Distance between segments ab and cd (0 where they cross or touch)."""
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    if ((d1 <= 0.0 <= d2) or (d2 <= 0.0 <= d1)) and ((d3 <= 0.0 <= d4) or (d4 <= 0.0 <= d3)):
        return 0.0
    return min(
        min(_point_seg(ax, ay, cx, cy, dx, dy), _point_seg(bx, by, cx, cy, dx, dy)),
        min(_point_seg(cx, cy, ax, ay, bx, by), _point_seg(dx, dy, ax, ay, bx, by)),
    )


@njit(cache=True)
def _aabb_gap(ax0, ay0, ax1, ay1, bx0, by0, bx1, by1):  # pragma: no cover - compiled
    """A lower bound of the distance between two things from their bounding boxes."""
    return max(max(bx0 - ax1, ax0 - bx1), max(by0 - ay1, ay0 - by1), 0.0)


@njit(cache=True)
def clearance(cart, boxes, walls, actors, cap):  # pragma: no cover - compiled
    """Free-space distance (m) from the cart's footprint (corners (4, 2)) to the nearest obstacle
    box (B, 4, 2), wall segment (W, 4) or actor (an actor table; AGVs as their bounding disc), 0 when
    anything overlaps it; ``cap`` when nothing is nearer (things beyond ``cap`` are not examined)."""
    cx0, cy0 = min(cart[0, 0], cart[1, 0], cart[2, 0], cart[3, 0]), min(cart[0, 1], cart[1, 1], cart[2, 1], cart[3, 1])
    cx1, cy1 = max(cart[0, 0], cart[1, 0], cart[2, 0], cart[3, 0]), max(cart[0, 1], cart[1, 1], cart[2, 1], cart[3, 1])
    best = cap
    for b in range(boxes.shape[0]):
        box = boxes[b]
        bx0, by0 = min(box[0, 0], box[1, 0], box[2, 0], box[3, 0]), min(box[0, 1], box[1, 1], box[2, 1], box[3, 1])
        bx1, by1 = max(box[0, 0], box[1, 0], box[2, 0], box[3, 0]), max(box[0, 1], box[1, 1], box[2, 1], box[3, 1])
        if _aabb_gap(cx0, cy0, cx1, cy1, bx0, by0, bx1, by1) >= best:
            continue
        d = INF
        for k in range(4):
            if _inside_convex(cart[k, 0], cart[k, 1], box) or _inside_convex(box[k, 0], box[k, 1], cart):
                d = 0.0
                break
        if d > 0.0:
            for i in range(4):
                for j in range(4):
                    d = min(d, _seg_seg(cart[i, 0], cart[i, 1], cart[(i + 1) % 4, 0], cart[(i + 1) % 4, 1],
                                        box[j, 0], box[j, 1], box[(j + 1) % 4, 0], box[(j + 1) % 4, 1]))
        best = min(best, d)
    for w in range(walls.shape[0]):
        x0, y0, x1, y1 = walls[w, 0], walls[w, 1], walls[w, 2], walls[w, 3]
        if _aabb_gap(cx0, cy0, cx1, cy1, min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)) >= best:
            continue
        d = INF
        for i in range(4):
            d = min(d, _seg_seg(cart[i, 0], cart[i, 1], cart[(i + 1) % 4, 0], cart[(i + 1) % 4, 1], x0, y0, x1, y1))
        best = min(best, d)
    for a in range(actors.shape[0]):
        if actors[a, 0] == 0.0:
            r = actors[a, 6]
        else:
            r = 0.5 * math.hypot(actors[a, 7], actors[a, 8])
        x, y = actors[a, 1], actors[a, 2]
        if _aabb_gap(cx0, cy0, cx1, cy1, x - r, y - r, x + r, y + r) >= best:
            continue
        best = min(best, convex_circle_gap(cart, x, y, r))
    return max(best, 0.0)


@njit(cache=True)
def segments_gap(poly, segments, groups, n_groups, search_m):  # pragma: no cover - compiled
    """``geometry.polygon_segments_gap``, the same numbers, faster: a segment whose bounding box
    alone puts it farther (by more than rounding) than its group's best so far cannot change that minimum, so it is not
    measured (the minimum does not depend on the order or on such segments)."""
    out = np.full(n_groups, INF)
    n = poly.shape[0]
    rx, ry = poly[0, 0], poly[0, 1]
    px0, py0, px1, py1 = poly[0, 0], poly[0, 1], poly[0, 0], poly[0, 1]
    for i in range(1, n):
        px0, py0 = min(px0, poly[i, 0]), min(py0, poly[i, 1])
        px1, py1 = max(px1, poly[i, 0]), max(py1, poly[i, 1])
    for j in range(segments.shape[0]):
        x0, y0, x1, y1 = segments[j, 0], segments[j, 1], segments[j, 2], segments[j, 3]
        g = groups[j]
        if _aabb_gap(px0, py0, px1, py1, min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)) > out[g] + 1e-9:
            continue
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
        if best < out[g]:
            out[g] = best
    return out


@njit(cache=True)
def _with_agv_edges(segments, actors):  # pragma: no cover - compiled
    """Static edges followed by the four edges of every AGV's box (as ``geometry.scene_cast``)."""
    n_box = 0
    for k in range(actors.shape[0]):
        if actors[k, 0] != 0.0:
            n_box += 1
    ns = segments.shape[0]
    segs = np.empty((ns + 4 * n_box, 4))
    segs[:ns] = segments
    j = ns
    for k in range(actors.shape[0]):
        if actors[k, 0] != 0.0:
            half_l = 0.5 * actors[k, 7]
            box = rect_corners(actors[k, 1], actors[k, 2], actors[k, 3], half_l, half_l, 0.5 * actors[k, 8])
            for c in range(4):
                segs[j, 0], segs[j, 1] = box[c, 0], box[c, 1]
                segs[j, 2], segs[j, 3] = box[(c + 1) % 4, 0], box[(c + 1) % 4, 1]
                j += 1
    return segs


@njit(cache=True)
def _beam_span(px, py, qx, qy, a0, a1, base, step, nb):  # pragma: no cover - compiled
    """Beams ``k0..k1`` (indices modulo ``nb``; beam k points at ``base + k * step``) that can hit
    the segment from P to Q (relative to the mount; ``a0``, ``a1`` their bearings, ``atan2``): those
    in the angle it spans, plus one beam either side for rounding; every beam when its line passes
    (nearly) through the mount. Any superset of the beams that hit gives the same ranges, so the
    tests here may err towards more beams: the near-line test measures with 1-norms (no smaller
    than the lengths) and the span is the bearings' difference, turned the way the cross product
    says (a wrong turn by rounding, at an angle near 0, yields every beam)."""
    cross = px * qy - py * qx
    ll = abs(qx - px) + abs(qy - py)
    if abs(cross) <= 1e-9 * (ll + 1.0) * (abs(px) + abs(py) + abs(qx) + abs(qy) + 1.0):
        return 0, nb - 1
    d = a1 - a0  # the signed angle from P to Q seen from the mount, up to a turn
    if cross > 0.0:
        if d < 0.0:
            d += 2.0 * math.pi
    elif d > 0.0:
        d -= 2.0 * math.pi
    lo = a0 + min(d, 0.0)
    k0 = int(math.floor((lo - base) / step)) - 1
    k1 = int(math.ceil((lo + abs(d) - base) / step)) + 1
    if k1 - k0 >= nb:
        return 0, nb - 1
    return k0, k1


@njit(cache=True)
def _cast_discs(best, dxs, dys, ox, oy, actors):  # pragma: no cover - compiled
    """``geometry.ray_cast``'s disc test of every beam against every person of an actor table."""
    for k in range(actors.shape[0]):
        if actors[k, 0] != 0.0:
            continue
        cx = actors[k, 1] - ox
        cy = actors[k, 2] - oy
        r = actors[k, 6]
        for i in range(best.shape[0]):
            b = dxs[i] * cx + dys[i] * cy
            disc = b * b - (cx * cx + cy * cy - r * r)
            if disc < 0.0:
                continue
            sq = math.sqrt(disc)
            t = b - sq
            if t < 0.0:
                t = b + sq  # the origin is inside the circle
            if 0.0 <= t < best[i]:
                best[i] = t


@njit(cache=True)
def lidar_360(ox, oy, heading, angles, max_range, segments, actors):  # pragma: no cover - compiled
    """``geometry.scene_cast`` for beams evenly over 360 degrees (``SensorConfig.beam_angles``),
    the same numbers, faster: each edge is tested only against the beams that point into the
    angle it spans as seen from the mount (plus one beam either side), which are the only beams
    that can hit it; every test is ``geometry.ray_cast``'s own arithmetic, and a beam's range is
    the minimum over its hits, which does not depend on the order of the tests."""
    nb = angles.shape[0]
    best = np.full(nb, max_range)
    dxs = np.empty(nb)
    dys = np.empty(nb)
    for i in range(nb):
        a = angles[i] + heading
        dxs[i] = math.cos(a)
        dys[i] = math.sin(a)
    segs = _with_agv_edges(segments, actors)
    step = 2.0 * math.pi / nb
    base = -math.pi + heading  # beam i points at base + i * step (up to rounding)
    last_x = last_y = last_a = INF  # the previous edge's end and its bearing (a box's edges join)
    for s in range(segs.shape[0]):
        x0, y0, x1, y1 = segs[s, 0], segs[s, 1], segs[s, 2], segs[s, 3]
        if (min(x0, x1) > ox + max_range or max(x0, x1) < ox - max_range
                or min(y0, y1) > oy + max_range or max(y0, y1) < oy - max_range):
            continue  # ray_cast's own range filter
        px, py = x0 - ox, y0 - oy
        qx, qy = x1 - ox, y1 - oy
        ex, ey = x1 - x0, y1 - y0
        a0 = last_a if (x0 == last_x and y0 == last_y) else math.atan2(py, px)
        a1 = math.atan2(qy, qx)
        last_x, last_y, last_a = x1, y1, a1
        k0, k1 = _beam_span(px, py, qx, qy, a0, a1, base, step, nb)
        for kk in range(k0, k1 + 1):
            i = kk % nb
            dx, dy = dxs[i], dys[i]
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            t = (px * ey - py * ex) / den
            if t < 0.0 or t >= best[i]:
                continue
            u = (px * dy - py * dx) / den
            if 0.0 <= u <= 1.0:
                best[i] = t
    _cast_discs(best, dxs, dys, ox, oy, actors)
    return best


@njit(cache=True)
def substeps_batch(
    envs, cart, commands, clear, actors, act_off, n, dt,
    wheelbase, steer_max, rate_max, accel_max, brake_max, speed_max, reach_m, margin,
):  # pragma: no cover - compiled
    """The cart's ``n`` substeps in the sub-envs ``envs`` (row ``j`` of every argument and result
    is sub-env ``envs[j]``): the substep table of each (``cart.bicycle_substeps``; (m, n, 7)),
    whether the step may skip pymunk, and the pose pymunk would integrate to (m, 3), exactly.

    ``cart`` (m, 6): x, y, heading, speed, steer, odometer; ``commands`` (m, 2): acceleration
    command, steering target; ``clear`` (N,): :func:`clearance` at the step's start (negative:
    unknown); ``actors``: the concatenated actor tables with the velocities of this step (sub-env
    ``e`` owns rows ``act_off[e]:act_off[e + 1]``); ``reach_m``: the farthest point of the footprint
    from the rear axle.
    """
    m = envs.shape[0]
    rows = np.zeros((m, n, 7))
    skip = np.zeros(m, dtype=np.bool_)
    pose = np.zeros((m, 3))
    span = n * dt
    for j in range(m):
        e = envs[j]
        t = bicycle_substeps(
            cart[j, 3], cart[j, 4], cart[j, 2], cart[j, 5], commands[j, 0], commands[j, 1], dt, n,
            wheelbase, steer_max, rate_max, accel_max, brake_max, speed_max,
        )
        rows[j] = t
        x0, y0, a0 = cart[j, 0], cart[j, 1], cart[j, 2]
        x, y, a = x0, y0, a0
        sweep = 0.0
        for k in range(n):
            x = x + t[k, 0] * dt
            y = y + t[k, 1] * dt
            a = a + t[k, 2] * dt
            sweep = max(sweep, math.hypot(x - x0, y - y0) + reach_m * abs(a - a0))
        travel = 0.0
        for q in range(act_off[e], act_off[e + 1]):
            travel = max(travel, (abs(actors[q, 4]) + abs(actors[q, 5])) * span * 1.000001)
        pose[j, 0], pose[j, 1], pose[j, 2] = x, y, a
        skip[j] = clear[e] >= 0.0 and clear[e] - sweep - travel > margin
    return rows, skip, pose


@njit(cache=True)
def _curvature_at(rk, ds, s_m):  # pragma: no cover - compiled
    """``Route.curvature_at_scalar``, operation for operation."""
    f = s_m / ds
    n = rk.shape[0]
    if f <= 0.0:
        return rk[0]
    c = int(f)
    if c >= n - 1:
        return rk[n - 1]
    w = f - c
    return rk[c] * (1.0 - w) + rk[c + 1] * w


@njit(cache=True)
def _safety(corners, segs, groups, act, rxy, rh, rs, i, s, front, half_w, search, horizon, code):  # pragma: no cover
    """``SafetyMonitor.figures`` with the env's contact override: (gap person, gap AGV, gap crops,
    gap static, long gap, long gap person, long gap AGV, nearest track)."""
    gs = segments_gap(corners, segs, groups, 2, search)
    bed, other = gs[0], gs[1]
    gap_p = gap_a = long_p = long_a = best = INF
    nearest = -1
    if act.shape[0] > 0:
        g = actor_gaps(corners, act, rxy, rh, rs, i, LONG_GAP_WINDOW, s + front, half_w, horizon)
        for k in range(act.shape[0]):
            gap, lg = g[k, 0], g[k, 1]
            if act[k, 0] != 0.0:
                gap_a, long_a = min(gap_a, gap), min(long_a, lg)
            else:
                gap_p, long_p = min(gap_p, gap), min(long_p, lg)
            if lg < best:
                best, nearest = lg, k
    crops, static = bed, min(bed, other)
    if code == 0:  # the env's override of the gaps once the episode has a contact
        gap_p = 0.0
    elif code == 1:
        gap_a = 0.0
    elif code == 2:
        crops = 0.0
        static = 0.0
    elif code > 2:
        static = 0.0
    return gap_p, gap_a, crops, static, best, long_p, long_a, nearest


@njit(cache=True)
def observe_batch(
    envs, cart, prev, contact, obs,
    route_xy, route_h, route_s, route_k, route_off, route_ds,
    segs, groups, seg_off, boxes, box_off, walls, wall_off, actors, act_off,
    angles, noise, params, reward_w, two, scan,
):  # pragma: no cover - compiled
    """Observation, safety figures and reward of every sub-env of ``envs`` after a step: what
    ``GreenhouseEnv._observe`` and ``GreenhouseEnv.step`` compute, operation for operation.

    Row ``j`` of ``cart``, ``prev``, ``contact``, ``noise`` and of the results is sub-env
    ``envs[j]``; ``obs`` (N, n_obs) is filled at the sub-envs' rows. ``cart`` (m, 6): x, y, heading,
    speed, steer, accel after the step; ``prev`` (m, 4): the route index and arc length before the
    step, the acceleration and steering angle before it; ``contact`` (m, 2): a new contact in this
    step (0/1), the episode's first contact class (:data:`CONTACT_CODES`, -1 none). Routes, static
    edges (with their gap group), obstacle boxes, walls and actor tables of all sub-envs are
    concatenated, sub-env ``e`` owning rows ``off[e]:off[e + 1]``. ``noise`` (m, n_beams) is
    added to the ranges when ``params[17] > 0``; ``scan`` (m, n_beams) receives the ranges in metres
    (what the env renders) unless it has no rows. Returns the figures (m, :data:`N_OUT`) and the
    reward terms (m, 9).
    """
    (max_range, mount_x, back, front, half_w, max_speed, max_steer, brake, cross_scale, r_min, search,
     horizon, cost_gap, cost_speed, safety_d, dtc, goal_tol, noisy, max_rate, cap) = (
        params[0], params[1], params[2], params[3], params[4], params[5], params[6], params[7], params[8],
        params[9], params[10], params[11], params[12], params[13], params[14], params[15], params[16],
        params[17], params[18], params[19])
    nb = angles.shape[0]
    m = envs.shape[0]
    out = np.zeros((m, N_OUT))
    terms = np.zeros((m, 9))
    for j in range(m):
        e = envs[j]
        x, y, h, speed, steer, accel = cart[j, 0], cart[j, 1], cart[j, 2], cart[j, 3], cart[j, 4], cart[j, 5]
        r0, r1 = route_off[e], route_off[e + 1]
        rxy, rh, rs, rk = route_xy[r0:r1], route_h[r0:r1], route_s[r0:r1], route_k[r0:r1]
        length = rs[r1 - r0 - 1]
        hint = int(prev[j, 0])  # Route.project(x, y, hint=previous index)
        i, s, lateral = project_on_polyline(rxy, rh, rs, x, y, max(0, hint - PROJECT_WINDOW),
                                            min(r1 - r0, hint + PROJECT_WINDOW + 1))
        s = min(max(s, 0.0), length)
        herr = (h - rh[i] + math.pi) % (2 * math.pi) - math.pi
        act = actors[act_off[e]:act_off[e + 1]]
        e_segs = segs[seg_off[e]:seg_off[e + 1]]
        ox, oy = x + mount_x * math.cos(h), y + mount_x * math.sin(h)  # Lidar.scan
        if params[23] > 0.0:
            ranges = lidar_360(ox, oy, h, angles, max_range, e_segs, act)
        else:
            ranges = scene_cast(ox, oy, angles + h, max_range, e_segs, act)
        if noisy > 0.0:
            for b in range(nb):
                ranges[b] = min(max(ranges[b] + noise[j, b], 0.0), max_range)
        for b in range(nb):
            obs[e, b] = ranges[b] / max_range
        if scan.shape[0] > 0:
            scan[j] = ranges
        obs[e, nb] = speed / max_speed
        obs[e, nb + 1] = steer / max_steer
        obs[e, nb + 2] = min(max(accel / brake, -1.0), 1.0)
        obs[e, nb + 3] = min(max(lateral / cross_scale, -1.0), 1.0)
        obs[e, nb + 4] = math.sin(herr)
        obs[e, nb + 5] = math.cos(herr)
        for q in range(3):
            obs[e, nb + 6 + q] = min(max(_curvature_at(rk, route_ds[e], s + params[20 + q]) * r_min, -1.0), 1.0)
        obs[e, nb + 9] = (length - s) / length
        corners = rect_corners(x, y, h, back, front, half_w)
        code = contact[j, 1]
        gap_p, gap_a, crops, static, best, long_p, long_a, nearest = _safety(
            corners, e_segs, groups[seg_off[e]:seg_off[e + 1]], act, rxy, rh, rs, i, s, front, half_w, search,
            horizon, code,
        )
        near = min(gap_p, gap_a)
        cost = 1.0 if code >= 0 or (near < cost_gap and speed > cost_speed) else 0.0
        # GreenhouseEnv.step's reward (the goal term is Python's: see OUT_NEAR_GOAL)
        jerk = (accel - prev[j, 2]) / dtc
        steer_rate = (steer - prev[j, 3]) / dtc
        zone = 0.0
        if best < safety_d:
            zone = (safety_d - best) / safety_d * speed / max_speed
        t = terms[j]
        t[0] = reward_w[0] * (s - prev[j, 1])
        t[1] = 0.0
        t[2] = -reward_w[2] if contact[j, 0] > 0 else 0.0
        t[3] = -reward_w[3] * zone * dtc
        t[4] = -reward_w[4] * cost * dtc
        t[5] = -reward_w[5] * lateral**two * dtc
        t[6] = -reward_w[6] * jerk * jerk * dtc
        t[7] = -reward_w[7] * (steer_rate / max_rate) ** two * dtc
        t[8] = -reward_w[8] * dtc
        total = 0.0
        for q in range(9):
            total = total + t[q]
        o = out[j]
        o[OUT_S], o[OUT_IDX], o[OUT_LATERAL], o[OUT_HERR] = s, i, lateral, herr
        o[OUT_GAP_PERSON], o[OUT_GAP_AGV], o[OUT_GAP_CROPS], o[OUT_GAP_STATIC] = gap_p, gap_a, crops, static
        o[OUT_LONG], o[OUT_LONG_PERSON], o[OUT_LONG_AGV], o[OUT_NEAREST] = best, long_p, long_a, nearest
        o[OUT_COST], o[OUT_JERK], o[OUT_STEER_RATE] = cost, jerk, steer_rate
        o[OUT_NEAR_GOAL] = 1.0 if length - s <= goal_tol else 0.0
        o[OUT_REWARD_NO_GOAL] = total
        o[OUT_CLEARANCE] = clearance(corners, boxes[box_off[e]:box_off[e + 1]], walls[wall_off[e]:wall_off[e + 1]],
                                     act, cap)
    return out, terms


# ---------------------------------------------------------------------------- observation blocks
#: codes of ``observation.OBS_BLOCKS`` in :func:`blocks_batch`'s ``blocks`` argument
BLOCK_CODES = {"lookahead": 0, "objects": 1, "prev_action": 2, "cruise": 3}
#: columns of :func:`blocks_batch`'s ``objects`` rows: offsets from the cart (dx, dy), velocity,
#: footprint length and width, is person, is AGV
OBJ_DX, OBJ_DY, OBJ_VX, OBJ_VY, OBJ_LEN, OBJ_WID, OBJ_PERSON, OBJ_AGV = range(8)


@njit(cache=True)
def np_interp1(x, xp, fp, lo, hi):  # pragma: no cover - compiled
    """``numpy.interp(x, xp[lo:hi], fp[lo:hi])`` at one finite ``x``, for strictly increasing
    ``xp``: numpy's own cases and formula (compiled_base.c's ``arr_interp``), so the same float:
    the end values outside, the table's value on a knot, else ``slope * (x - xp[j]) + fp[j]``
    (the other end's form where that is NaN)."""
    if x <= xp[lo]:
        return fp[lo]  # left of the table (lval) or on its first knot
    if x >= xp[hi - 1]:
        return fp[hi - 1]  # right of it (rval) or on its last knot
    j = lo + np.searchsorted(xp[lo:hi], x, side="right") - 1  # xp[j] <= x < xp[j + 1]
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    r = slope * (x - xp[j]) + fp[j]
    if math.isnan(r):
        r = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(r) and fp[j] == fp[j + 1]:
            r = fp[j]
    return r


@njit(cache=True)
def lookahead_batch(pose, s_m, d, rs, rx, ry, rh, lo, hi, scale):  # pragma: no cover - compiled
    """The ``lookahead`` block's route points of every sub-env (rows of ``pose``: x, y, wrapped
    heading; ``s_m`` its arc length on the route; the routes' tables concatenated, sub-env ``j``'s at
    ``lo[j]:hi[j]``): (m, D, 2) of the point's x and y in the cart's frame over ``scale``, and
    (m, D) of the route's heading there minus the cart's, as ``ObservationBlocks.fill`` computes
    them, before the sines, cosines and clipping."""
    m, nd = pose.shape[0], d.shape[0]
    out = np.empty((m, nd, 2))
    dh = np.empty((m, nd))
    for j in range(m):
        x, y, h = pose[j, 0], pose[j, 1], pose[j, 2]
        c, s = math.cos(h), math.sin(h)
        a, b = lo[j], hi[j]
        end = rs[b - 1]
        for i in range(nd):
            sq = min(s_m[j] + d[i], end)  # np.minimum (no NaN here)
            px = np_interp1(sq, rs, rx, a, b) - x
            py = np_interp1(sq, rs, ry, a, b) - y
            out[j, i, 0] = (c * px + s * py) / scale
            out[j, i, 1] = (-s * px + c * py) / scale
            dh[j, i] = np_interp1(sq, rs, rh, a, b) - h
    return out, dh


@njit(cache=True)
def _clip(v, lo, hi):  # pragma: no cover - compiled
    return min(max(v, lo), hi)  # np.clip on finite values


@njit(cache=True)
def blocks_batch(obs, envs, col, blocks, pose, speed, look, look_sin, look_cos, objects, n_seen, prev_action, cruise,
                 n_objects, obj_scale, speed_scale, size_scale):  # pragma: no cover - compiled
    """Write the observation blocks of sub-envs ``envs`` into ``obs`` (float32 rows, from column
    ``col``), in the order of ``blocks`` (:data:`BLOCK_CODES`): what ``ObservationBlocks.fill`` writes,
    value for value. ``look``: :func:`lookahead_batch`'s, with the sines and cosines of its headings
    taken by numpy (``look_sin``, ``look_cos``: numpy's and the single env's own functions);
    ``objects`` (m, n_objects, 8): the nearest perceived objects, nearest first, as :data:`OBJ_DX`...
    (``n_seen`` of them real); ``prev_action`` (m, 2) and ``cruise`` (m,): the values to write."""
    for j in range(envs.shape[0]):
        e = envs[j]
        h, v = pose[j, 2], speed[j]
        c, s = math.cos(h), math.sin(h)
        k = col
        for b in blocks:
            if b == 0:
                for i in range(look.shape[1]):
                    obs[e, k] = _clip(look[j, i, 0], -1.0, 1.0)
                    obs[e, k + 1] = _clip(look[j, i, 1], -1.0, 1.0)
                    obs[e, k + 2] = _clip(look_sin[j, i], -1.0, 1.0)
                    obs[e, k + 3] = _clip(look_cos[j, i], -1.0, 1.0)
                    k += 4
            elif b == 1:
                vcx, vcy = v * c, v * s
                for i in range(n_objects):
                    if i < n_seen[j]:
                        o = objects[j, i]
                        dx, dy = o[OBJ_DX], o[OBJ_DY]
                        rvx, rvy = o[OBJ_VX] - vcx, o[OBJ_VY] - vcy
                        obs[e, k] = 1.0
                        obs[e, k + 1] = _clip((c * dx + s * dy) / obj_scale, -1.0, 1.0)
                        obs[e, k + 2] = _clip((-s * dx + c * dy) / obj_scale, -1.0, 1.0)
                        obs[e, k + 3] = _clip((c * rvx + s * rvy) / speed_scale, -1.0, 1.0)
                        obs[e, k + 4] = _clip((-s * rvx + c * rvy) / speed_scale, -1.0, 1.0)
                        obs[e, k + 5] = _clip(o[OBJ_LEN] / size_scale, 0.0, 1.0)
                        obs[e, k + 6] = _clip(o[OBJ_WID] / size_scale, 0.0, 1.0)
                        obs[e, k + 7] = o[OBJ_PERSON]
                        obs[e, k + 8] = o[OBJ_AGV]
                    else:
                        for q in range(9):
                            obs[e, k + q] = 0.0
                    k += 9
            elif b == 2:
                obs[e, k] = prev_action[j, 0]
                obs[e, k + 1] = prev_action[j, 1]
                k += 2
            else:
                obs[e, k] = cruise[j]
                k += 1


# ---------------------------------------------------------------------------- the criteria reward
#: the order of :func:`criteria_batch`'s ``params`` (``CriteriaRewardConfig`` fields, then the
#: cart's max steering rate and the control step)
CRITERIA_PARAMS = ("progress_per_m", "tracking_per_m", "tracking_scale_m", "overspeed_per_mps", "stop_gap_m",
                   "slow_gap_m", "goal", "contact", "violation", "harsh_accel", "harsh_steer", "time",
                   "stall_truncate_s", "stall_speed_mps")


@njit(cache=True)
def criteria_batch(ds_m, speed, cruise, lateral, gap, cost, jerk, rate, success, contact, stood, params, max_rate,
                   dt, two, stop_on_contact):  # pragma: no cover - compiled
    """``CriteriaReward.terms`` summed as ``GreenhouseEnv.step`` sums them, the termination and the
    stall clock (``stood``, advanced in place as ``CriteriaReward.stalled`` advances it) of every
    sub-env, operation for operation (Python's ``min``/``max`` keep their first argument on ties;
    ``** 2`` is libm's ``pow`` through ``two``). Returns (reward, terminated, stalled)."""
    (progress_w, tracking_w, scale, over_w, stop_gap, slow_gap, goal_w, contact_w, violation_w, accel_w, steer_w,
     time_w, stall_s, stall_v) = (params[0], params[1], params[2], params[3], params[4], params[5], params[6],
                                  params[7], params[8], params[9], params[10], params[11], params[12], params[13])
    m = ds_m.shape[0]
    reward = np.empty(m)
    term = np.zeros(m, dtype=np.bool_)
    stalled = np.zeros(m, dtype=np.bool_)
    for j in range(m):
        c = cruise[j]
        cap = c * dt
        ds = cap if cap < ds_m[j] else ds_m[j]  # min(ds_m, cruise dt)
        g = gap[j]
        if g >= slow_gap:  # gap_speed_limit
            lim = c
        elif g <= stop_gap:
            lim = 0.0
        else:
            lim = c * (g - stop_gap) / (slow_gap - stop_gap)
        over = speed[j] - lim
        excess = over if over > 0.0 else 0.0  # max(0.0, ...)
        e = lateral[j] / scale
        total = 0.0
        total += progress_w * ds
        total += tracking_w * math.exp(-e * e) * (0.0 if 0.0 > ds else ds)
        total += -over_w * excess * dt
        total += goal_w if success[j] else 0.0
        total += -contact_w if contact[j] else 0.0
        total += -violation_w * cost[j] * dt
        total += -accel_w * jerk[j] * jerk[j] * dt
        total += -steer_w * (rate[j] / max_rate) ** two * dt
        total += -time_w * dt
        reward[j] = total
        term[j] = success[j] or (contact[j] and stop_on_contact)
        if not term[j] and stall_s > 0:
            if speed[j] < stall_v and g >= slow_gap:
                stood[j] += dt
            else:
                stood[j] = 0.0
            stalled[j] = stood[j] >= stall_s - 1e-9
    return reward, term, stalled


#: Slack (m) of :func:`perceived_batch`'s tests: far beyond the last-bit difference between libm's
#: ``hypot`` and Python's ``math.hypot`` (its own algorithm), far below anything physical.
PERCEPTION_SLACK_M = 1e-9


@njit(cache=True)
def perceived_batch(envs, cart_xy, heading, mount_x, actors, act_off, bound_r, reach, n_obj):  # pragma: no cover
    """The ``objects`` block's rows of sub-envs ``envs`` (``vector._perceived_rows``): the actors whose
    footprint (bounding disc ``bound_r``) is within ``reach`` of the mount (``mount_x`` ahead of the
    rear axle at ``cart_xy``, ``heading``: ``Lidar.mount``), nearest to the cart first,
    as (dx, dy, vx, vy, length, width, is person, is AGV) in ``objects`` (m, n_obj, 8), their count
    (at most ``n_obj``) in ``n_seen``. Distances are libm's ``hypot``, not Python's: a sub-env where an
    actor is within :data:`PERCEPTION_SLACK_M` of the reach, or two perceived ones as near each other's
    distance, is marked in ``unsure`` (its rows are left to Python, which decides as the env does)."""
    m = envs.shape[0]
    objects = np.zeros((m, n_obj, 8))
    n_seen = np.zeros(m, dtype=np.int64)
    unsure = np.zeros(m, dtype=np.bool_)
    for j in range(m):
        e = envs[j]
        a0, a1 = act_off[e], act_off[e + 1]
        x, y = cart_xy[j, 0], cart_xy[j, 1]
        ox, oy = x + mount_x * math.cos(heading[j]), y + mount_x * math.sin(heading[j])
        idx = np.empty(a1 - a0, dtype=np.int64)
        dist = np.empty(a1 - a0)
        n = 0
        for k in range(a0, a1):
            v = math.hypot(actors[k, 1] - ox, actors[k, 2] - oy) - bound_r[k]
            if abs(v - reach) <= PERCEPTION_SLACK_M:
                unsure[j] = True
            if v <= reach:
                idx[n] = k
                dist[n] = math.hypot(actors[k, 1] - x, actors[k, 2] - y)
                n += 1
        order = np.argsort(dist[:n], kind="mergesort")  # stable, as Python's sort
        for q in range(1, n):
            if dist[order[q]] - dist[order[q - 1]] <= PERCEPTION_SLACK_M:
                unsure[j] = True
        if unsure[j]:
            continue
        n_seen[j] = min(n, n_obj)
        for q in range(n_seen[j]):
            k = idx[order[q]]
            o = objects[j, q]
            person = actors[k, 0] == 0.0
            o[0], o[1] = actors[k, 1] - x, actors[k, 2] - y
            o[2], o[3] = actors[k, 4], actors[k, 5]
            o[4] = 2 * actors[k, 6] if person else actors[k, 7]
            o[5] = 2 * actors[k, 6] if person else actors[k, 8]
            o[6] = 1.0 if person else 0.0
            o[7] = 0.0 if person else 1.0
    return objects, n_seen, unsure
