"""Can the cart drive from the depot into every aisle and to its far end? A sound check (ours).

Used by :mod:`greenspray_env.procedural` to validate every generated layout, and usable on any
:class:`~greenspray_env.layout.Layout` (:func:`check_reachability`). The env never imports the
planners, so this is a small search of its own. How it works:

* **Footprint test.** The cart's rectangle (SPEC.md: 1.20 m x 0.85 m about the rear axle) is
  covered by five discs along its axis (more for a cart whose five would bulge past its sides
  further than the default's: :func:`n_discs`). A pose is free when every disc is, i.e. when the exact
  distance from its centre to every box (bed, pillar, clutter, partition) and to the hall walls is
  at least its radius plus a sampling margin. Distances are looked up in a clearance grid (0.1 m
  cells, exact distances at the cell centres); since distance is 1-Lipschitz, a lookup decides
  where it is clear of the threshold by more than the distance to the cell centre, and the exact
  distance over all boxes is computed where it is not.
* **Search.** A forward-only hybrid-state breadth-first search over (x, y, heading) from the depot
  pose (:meth:`Layout.depot_pose`): each expansion drives 0.5 m straight or on a full-lock arc
  (the cart's minimum turning radius) left or right; a state is kept per 0.7 m x 0.7 m x 22.5 deg
  cell, with its exact continuous pose, so every path found is a chain of drivable arcs.
  Turns are sampled every 5 cm and the discs inflated by what the body can move between samples.
* **Aisles.** From every expanded state near an aisle mouth, a Dubins path (shortest path at the
  turning radius, the six words) is tried to poses on the aisle's centre line facing into it (the
  front bumper 0.1 m short of the mouth, and 0.5 m, 0.3 m and 1.0 m past it), and from there the
  straight drive along the centre line to the far end is checked exactly (the rectangle the body
  sweeps, against every box by separating axes, and inside the hall). An aisle is
  reached when both are free; it may be entered from either of its open mouths (the far end is
  then the end away from the mouth it was entered by).

The check is sound (a "reachable" answer comes with a drivable path) but not complete: a layout it
rejects might still be drivable by manoeuvres it does not search (reversing, three-point turns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from greenspray_env.cart import CartConfig
from greenspray_env.layout import Layout

GRID_RES_M = 0.1
CELL_M = 0.7
N_HEADINGS = 16
STEP_M = 0.5
SAMPLE_M = 0.05
N_DISCS = 5
MAX_DISCS = 16
#: how far short of the mouth (negative) or into the aisle the search aims, for the rear axle
#: (in addition to the front bumper's distance): see the module docstring
ENTRY_OFFSETS_M = (-0.1, 0.5)
GOAL_NEAR_M = 4.5
#: Dubins tries per goal pose (the states nearest the mouth come first in breadth-first order)
MAX_TRIES_PER_GOAL = 40
MAX_WORDS = 3


@dataclass(frozen=True)
class Reachability:
    """What :func:`check_reachability` found: per aisle, which mouth it was entered by."""

    depot_free: bool
    reached: tuple[bool, ...]
    entered_from: tuple[str, ...]  # "start" / "end" (the aisle's own start_m / end_m side), or ""
    expansions: int

    @property
    def ok(self) -> bool:
        return self.depot_free and all(self.reached)

    def problems(self) -> list[str]:
        out = [] if self.depot_free else ["the cart's footprint does not fit at the depot"]
        out += [
            f"aisle {i}: no collision-free route at the turning radius from the depot to its far end"
            for i, r in enumerate(self.reached)
            if not r
        ]
        return out


def box_table(layout: Layout) -> np.ndarray:
    """(N, 5) rows ``cx, cy, half_length, half_width, heading`` of every obstacle box."""
    rows = [(b.x_m, b.y_m, 0.5 * b.length_m, 0.5 * b.width_m, b.heading_rad) for _, b in layout.obstacles()]
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


# ---------------------------------------------------------------------- distances
@njit(cache=True)
def _box_dist(px, py, boxes, i):  # pragma: no cover - compiled
    c, s = math.cos(boxes[i, 4]), math.sin(boxes[i, 4])
    dx, dy = px - boxes[i, 0], py - boxes[i, 1]
    lx, ly = abs(c * dx + s * dy) - boxes[i, 2], abs(-s * dx + c * dy) - boxes[i, 3]
    if lx <= 0.0 and ly <= 0.0:
        return 0.0
    return math.hypot(max(lx, 0.0), max(ly, 0.0))


@njit(cache=True)
def _exact_clearance(px, py, boxes, hall_l, hall_w):  # pragma: no cover - compiled
    d = min(px, hall_l - px, py, hall_w - py)
    for i in range(boxes.shape[0]):
        d = min(d, _box_dist(px, py, boxes, i))
    return d


@njit(cache=True)
def clearance_grid(boxes, hall_l, hall_w, res, cap):  # pragma: no cover - compiled
    """Exact clearance at every cell centre ((i + 0.5) res, (j + 0.5) res), capped at ``cap``."""
    nx, ny = int(math.ceil(hall_l / res)), int(math.ceil(hall_w / res))
    g = np.empty((nx, ny))
    for i in range(nx):
        x = (i + 0.5) * res
        for j in range(ny):
            y = (j + 0.5) * res
            g[i, j] = min(cap, x, hall_l - x, y, hall_w - y)
    for b in range(boxes.shape[0]):
        c, s = abs(math.cos(boxes[b, 4])), abs(math.sin(boxes[b, 4]))
        ex = c * boxes[b, 2] + s * boxes[b, 3] + cap
        ey = s * boxes[b, 2] + c * boxes[b, 3] + cap
        i0, i1 = max(0, int((boxes[b, 0] - ex) / res)), min(nx, int((boxes[b, 0] + ex) / res) + 1)
        j0, j1 = max(0, int((boxes[b, 1] - ey) / res)), min(ny, int((boxes[b, 1] + ey) / res) + 1)
        for i in range(i0, i1):
            for j in range(j0, j1):
                d = _box_dist((i + 0.5) * res, (j + 0.5) * res, boxes, b)
                if d < g[i, j]:
                    g[i, j] = d
    return g


@njit(cache=True)
def _point_clear(px, py, r, grid, res, boxes, hall_l, hall_w):  # pragma: no cover - compiled
    if px < r or py < r or px > hall_l - r or py > hall_w - r:
        return False
    i, j = int(px / res), int(py / res)
    if i >= grid.shape[0] or j >= grid.shape[1]:
        return False
    slack = math.hypot(px - (i + 0.5) * res, py - (j + 0.5) * res)
    g = grid[i, j]
    if g - slack >= r:
        return True
    if g + slack < r:
        return False
    return _exact_clearance(px, py, boxes, hall_l, hall_w) >= r


@njit(cache=True)
def pose_free(x, y, h, offsets, r, grid, res, boxes, hall_l, hall_w):  # pragma: no cover - compiled
    """Whether the discs covering the cart at rear-axle pose (x, y, h) are all clear."""
    c, s = math.cos(h), math.sin(h)
    for k in range(offsets.shape[0]):
        if not _point_clear(x + c * offsets[k], y + s * offsets[k], r, grid, res, boxes, hall_l, hall_w):
            return False
    return True


@njit(cache=True)
def _rect_hits(cx, cy, hl, hw, h, boxes, hall_l, hall_w):  # pragma: no cover - compiled
    """Whether a rectangle (centre, half length along ``h``, half width) leaves the hall or
    overlaps a box by more than float noise (separating-axis test)."""
    c, s = math.cos(h), math.sin(h)
    ex, ey = abs(c) * hl + abs(s) * hw, abs(s) * hl + abs(c) * hw
    eps = 1e-6
    if cx - ex < -eps or cy - ey < -eps or cx + ex > hall_l + eps or cy + ey > hall_w + eps:
        return True
    for i in range(boxes.shape[0]):
        cb, sb = math.cos(boxes[i, 4]), math.sin(boxes[i, 4])
        dx, dy = boxes[i, 0] - cx, boxes[i, 1] - cy
        separated = False
        for ax, ay in ((c, s), (-s, c), (cb, sb), (-sb, cb)):
            ra = hl * abs(ax * c + ay * s) + hw * abs(-ax * s + ay * c)
            rb = boxes[i, 2] * abs(ax * cb + ay * sb) + boxes[i, 3] * abs(-ax * sb + ay * cb)
            if abs(dx * ax + dy * ay) >= ra + rb - eps:
                separated = True
                break
        if not separated:
            return True
    return False


# ---------------------------------------------------------------------- motions
@njit(cache=True)
def _advance(x, y, h, kappa, ds):  # pragma: no cover - compiled
    if kappa == 0.0:
        return x + ds * math.cos(h), y + ds * math.sin(h), h
    h1 = h + kappa * ds
    return x + (math.sin(h1) - math.sin(h)) / kappa, y - (math.cos(h1) - math.cos(h)) / kappa, h1


@njit(cache=True)
def _segment_free(x, y, h, kappa, length, offsets, r, grid, res, boxes, hall_l, hall_w):  # pragma: no cover
    n = max(1, int(math.ceil(length / SAMPLE_M)))
    ds = length / n
    for k in range(1, n + 1):
        xk, yk, hk = _advance(x, y, h, kappa, ds * k)
        if not pose_free(xk, yk, hk, offsets, r, grid, res, boxes, hall_l, hall_w):
            return False
    return True


@njit(cache=True)
def _mod2pi(a):  # pragma: no cover - compiled
    return a - 2.0 * math.pi * math.floor(a / (2.0 * math.pi))


@njit(cache=True)
def _dubins_words(x0, y0, h0, x1, y1, h1, radius):  # pragma: no cover - compiled
    """The six Dubins words from (x0, y0, h0) to (x1, y1, h1): rows ``length, t, p, q`` in metres
    (inf where a word does not exist); word order LSL, RSR, LSR, RSL, RLR, LRL."""
    dx, dy = (x1 - x0) / radius, (y1 - y0) / radius
    d = math.hypot(dx, dy)
    th = math.atan2(dy, dx)
    a, b = _mod2pi(h0 - th), _mod2pi(h1 - th)
    sa, sb, ca, cb, cab = math.sin(a), math.sin(b), math.cos(a), math.cos(b), math.cos(a - b)
    out = np.full((6, 4), np.inf)
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)  # LSL
    if p2 >= 0:
        tmp = math.atan2(cb - ca, d + sa - sb)
        out[0, 1:] = _mod2pi(-a + tmp), math.sqrt(p2), _mod2pi(b - tmp)
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)  # RSR
    if p2 >= 0:
        tmp = math.atan2(ca - cb, d - sa + sb)
        out[1, 1:] = _mod2pi(a - tmp), math.sqrt(p2), _mod2pi(-b + tmp)
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)  # LSR
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(-ca - cb, d + sa + sb) - math.atan2(-2.0, p)
        out[2, 1:] = _mod2pi(-a + tmp), p, _mod2pi(-_mod2pi(b) + tmp)
    p2 = -2 + d * d + 2 * cab - 2 * d * (sa + sb)  # RSL
    if p2 >= 0:
        p = math.sqrt(p2)
        tmp = math.atan2(ca + cb, d - sa - sb) - math.atan2(2.0, p)
        out[3, 1:] = _mod2pi(a - tmp), p, _mod2pi(b - tmp)
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8.0  # RLR
    if abs(tmp) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(tmp))
        t = _mod2pi(a - math.atan2(ca - cb, d - sa + sb) + p / 2)
        out[4, 1:] = t, p, _mod2pi(a - b - t + p)
    tmp = (6.0 - d * d + 2 * cab + 2 * d * (-sa + sb)) / 8.0  # LRL
    if abs(tmp) <= 1:
        p = _mod2pi(2 * math.pi - math.acos(tmp))
        t = _mod2pi(-a - math.atan2(ca - cb, d + sa - sb) + p / 2)
        out[5, 1:] = t, p, _mod2pi(b - a - t + p)
    for w in range(6):
        if math.isfinite(out[w, 1]):
            out[w, 1:] *= radius
            out[w, 0] = out[w, 1] + out[w, 2] + out[w, 3]
    return out


# the turn of each of a word's three segments: +1 left, -1 right, 0 straight
_WORD_TURNS = np.array([[1, 0, 1], [-1, 0, -1], [1, 0, -1], [-1, 0, 1], [-1, 1, -1], [1, -1, 1]], dtype=np.float64)


@njit(cache=True)
def dubins_free(x0, y0, h0, x1, y1, h1, radius, offsets, r, grid, res, boxes, hall_l, hall_w,
                turns):  # pragma: no cover - compiled
    """Whether some Dubins path from the first pose to the second is collision-free (shortest first)."""
    words = _dubins_words(x0, y0, h0, x1, y1, h1, radius)
    order = np.argsort(words[:, 0])
    for w in order[:MAX_WORDS]:
        if not math.isfinite(words[w, 0]):
            break
        x, y, h = x0, y0, h0
        ok = True
        for k in range(3):
            seg = words[w, k + 1]
            if seg <= 1e-9:
                continue
            kappa = turns[w, k] / radius
            if not _segment_free(x, y, h, kappa, seg, offsets, r, grid, res, boxes, hall_l, hall_w):
                ok = False
                break
            x, y, h = _advance(x, y, h, kappa, seg)
        if ok and math.hypot(x - x1, y - y1) < 1e-3:
            return True
    return False


@njit(cache=True)
def _search(start, goals, goal_aisle, n_aisles, radius, offsets, r, grid, res, boxes, hall_l, hall_w, turns,
            max_expansions, back, front, half_w, cell, n_headings, step, goal_near):  # pragma: no cover - compiled
    """Breadth-first hybrid-state search; returns (the goal index that reached each aisle or -1,
    expansions). ``step``, ``goal_near``: STEP_M and GOAL_NEAR_M scaled to the cart (:func:`search_scale`)."""
    nx, ny = int(math.ceil(hall_l / cell)), int(math.ceil(hall_w / cell))
    seen = np.zeros((nx, ny, n_headings), dtype=np.bool_)
    cap = min(max_expansions, nx * ny * n_headings)
    queue = np.empty((cap + 1, 3))
    reached = np.full(n_aisles, -1, dtype=np.int64)
    usable = np.zeros(goals.shape[0], dtype=np.bool_)
    tries = np.zeros(goals.shape[0], dtype=np.int64)
    for g in range(goals.shape[0]):  # the rectangle swept by the straight drive to the far end
        gc, gs = math.cos(goals[g, 2]), math.sin(goals[g, 2])
        mid = 0.5 * (goals[g, 3] + front - back)
        usable[g] = not _rect_hits(goals[g, 0] + gc * mid, goals[g, 1] + gs * mid, 0.5 * (goals[g, 3] + front + back),
                                   half_w, goals[g, 2], boxes, hall_l, hall_w)
    n_left = 0
    for a in range(n_aisles):
        for g in range(goals.shape[0]):
            if goal_aisle[g] == a and usable[g]:
                n_left += 1
                break
    head, tail = 0, 0
    queue[0, 0], queue[0, 1], queue[0, 2] = start[0], start[1], start[2]
    tail = 1
    dh = 2.0 * math.pi / n_headings
    while head < tail and n_left > 0:
        x, y, h = queue[head, 0], queue[head, 1], queue[head, 2]
        head += 1
        c, s = math.cos(h), math.sin(h)
        for g in range(goals.shape[0]):
            a = goal_aisle[g]
            if reached[a] >= 0 or not usable[g]:
                continue
            gx, gy = goals[g, 0] - x, goals[g, 1] - y
            far = gx * gx + gy * gy > goal_near * goal_near
            if far or c * gx + s * gy < -1.0 or tries[g] >= MAX_TRIES_PER_GOAL:
                continue
            if math.cos(goals[g, 2]) * gx + math.sin(goals[g, 2]) * gy < 0.0:
                continue  # the state is past the goal (in the aisle's direction): not on the headland side
            tries[g] += 1
            if dubins_free(x, y, h, goals[g, 0], goals[g, 1], goals[g, 2], radius, offsets, r, grid, res, boxes,
                           hall_l, hall_w, turns):
                reached[a] = g
                n_left -= 1
        for steer in (-1.0, 0.0, 1.0):
            kappa = steer / radius
            if not _segment_free(x, y, h, kappa, step, offsets, r, grid, res, boxes, hall_l, hall_w):
                continue
            x1, y1, h1 = _advance(x, y, h, kappa, step)
            i, j = int(x1 / cell), int(y1 / cell)
            k = int(_mod2pi(h1 + 0.5 * dh) / dh) % n_headings
            if i < 0 or j < 0 or i >= nx or j >= ny or seen[i, j, k]:
                continue
            seen[i, j, k] = True
            if tail < cap:
                queue[tail, 0], queue[tail, 1], queue[tail, 2] = x1, y1, h1
                tail += 1
    return reached, head, tries.sum()


# ---------------------------------------------------------------------- the check
def footprint_discs(cfg: CartConfig, margin_m: float) -> tuple[np.ndarray, float]:
    """Disc centres (offsets from the rear axle along the heading) and the radius covering the
    cart's rectangle, inflated by ``margin_m``."""
    back, front = cfg.rear_overhang_m, cfg.front_from_rear_axle_m
    n = n_discs(cfg)
    seg = (back + front) / n
    offsets = -back + seg * (np.arange(n) + 0.5)
    return offsets, math.hypot(0.5 * seg, 0.5 * cfg.width_m) + margin_m


def _side_bulge(cfg: CartConfig, n: int) -> float:
    """How far n discs covering the cart reach past its sides."""
    seg = (cfg.rear_overhang_m + cfg.front_from_rear_axle_m) / n
    return math.hypot(0.5 * seg, 0.5 * cfg.width_m) - 0.5 * cfg.width_m


def n_discs(cfg: CartConfig) -> int:
    """N_DISCS, or more where the cart's discs would reach further past its sides than the default
    cart's do (1.7 cm): a 1.3 m x 1.9 m cart's five discs reach 2.7 cm past its sides and, with the
    motion margin, span more than an aisle of its width + 0.15 m (the narrowest a spec may draw)."""
    n = N_DISCS
    while n < MAX_DISCS and _side_bulge(cfg, n) > _REF_BULGE_M + 1e-12:
        n += 1
    return n


def _motion_margin(cfg: CartConfig) -> float:
    """How far any body point moves between two samples SAMPLE_M apart, halved (the disc
    inflation that makes the sampled check hold between samples)."""
    reach = math.hypot(cfg.front_from_rear_axle_m, 0.5 * cfg.width_m)
    return 0.5 * SAMPLE_M * (1.0 + reach / cfg.min_turn_radius_m)


def search_scale(cfg: CartConfig) -> float:
    """How much the search's step (STEP_M) and its reach toward an aisle's goal poses (GOAL_NEAR_M)
    grow for ``cfg``: 1 for the default cart and any cart turning as tight, else the ratio of its
    turning radius to the default's. STEP_M was chosen for the default's 1.13 m radius, where a
    full-lock step turns 25 degrees, more than a heading bin (22.5 degrees); at a wider radius a step
    turns less, two steps of a turn fall in one cell and bin and the second is dropped, so a turn
    dies after a step or two (a 1.71 m radius: 16.7 degrees a step, the search boxed in at the depot
    in every house). Scaled, every cart's step turns the default's 25 degrees."""
    return max(1.0, cfg.min_turn_radius_m / _REF_RADIUS_M)


def _aisle_goals(layout: Layout, cfg: CartConfig) -> tuple[np.ndarray, np.ndarray, list[tuple[int, str]]]:
    """Goal poses (rows ``x, y, heading, straight drive to the far end``) in front of or inside each
    open mouth of each aisle, with the aisle and mouth each belongs to."""
    goals, owner, which = [], [], []
    front = cfg.front_from_rear_axle_m
    limit = layout.hall_length_m if layout.beds_along == "x" else layout.hall_width_m
    for ai, a in enumerate(layout.aisles):
        lo, hi = min(a.start_m, a.end_m), max(a.start_m, a.end_m)
        for side, mouth, far, sign in (("start", lo, hi, 1.0), ("end", hi, lo, -1.0)):
            if not (0.05 < mouth < limit - 0.05):
                continue  # a mouth at the hall wall: a dead end, not a way in
            dead = not (0.05 < far < limit - 0.05)
            far_reach = far - sign * 0.1 if dead else far  # the front bumper drives to here
            if a.axis == "x":
                heading = 0.0 if sign > 0 else math.pi
            else:
                heading = 0.5 * math.pi if sign > 0 else -0.5 * math.pi
            for off in ENTRY_OFFSETS_M:
                along = mouth + sign * (off - front if off < 0 else off)
                drive = sign * (far_reach - (along + sign * front))
                if drive < 0:
                    continue
                x, y = a.point(along)
                goals.append((x, y, heading, drive))
                owner.append(ai)
                which.append((ai, side))
    return np.array(goals, dtype=np.float64).reshape(-1, 4), np.array(owner, dtype=np.int64), which


_REF_RADIUS_M = CartConfig().min_turn_radius_m
_REF_BULGE_M = _side_bulge(CartConfig(), N_DISCS)


def check_reachability(layout: Layout, cart: CartConfig | None = None, max_expansions: int = 400_000,
                       cell_m: float = CELL_M, n_headings: int = N_HEADINGS) -> Reachability:
    """Whether the cart fits at the depot and can drive to every aisle's far end (module docstring)."""
    cfg = cart or CartConfig()
    margin = _motion_margin(cfg)
    offsets, r = footprint_discs(cfg, margin)
    boxes = box_table(layout)
    L, W = float(layout.hall_length_m), float(layout.hall_width_m)
    grid = clearance_grid(boxes, L, W, GRID_RES_M, 2.0)
    x0, y0, h0 = layout.depot_pose()
    depot_ok = bool(pose_free(x0, y0, h0, offsets, r - margin, grid, GRID_RES_M, boxes, L, W))
    n = len(layout.aisles)
    if not depot_ok or n == 0:
        return Reachability(depot_ok, (False,) * n, ("",) * n, 0)
    goals, owner, which = _aisle_goals(layout, cfg)
    scale = search_scale(cfg)
    reached, expansions, tries = _search(
        np.array([x0, y0, h0]), goals, owner, n, cfg.min_turn_radius_m, offsets, r, grid, GRID_RES_M,
        boxes, L, W, _WORD_TURNS, max_expansions, cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m,
        cell_m, n_headings, STEP_M * scale, GOAL_NEAR_M * scale,
    )
    return Reachability(
        True,
        tuple(bool(g >= 0) for g in reached),
        tuple(which[g][1] if g >= 0 else "" for g in reached),
        int(expansions),
    )
