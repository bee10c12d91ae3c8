"""Scenario templates: each bundled scenario's situation placed on any layout (ours).

A bundled file keeps its nominal staging for the default house; :func:`place` (or a file's
``[layout] generator = { seed = 7, ... }`` table) stages the same situation on another layout,
keeping every distance and time that makes the conflict happen (tests/scenarios/test_conflicts.py
holds them on generated layouts too), and keeping the file's speeds, ranges and events:

* ``lateral-crossing``: a headland stretch the cart drives and an aisle mouth on it; the cart's
  front bumper starts 3.4 m before the mouth's centre line, the worker 1.825 m from the cart's line
  on the beds' side (in the headland, or inside the aisle when the headland is narrower) and walks
  across to 1.3 m beyond it (less where a wall or pillar is nearer, never under 0.95 m);
* ``oncoming``: a headland stretch and an aisle mouth on it; the AGV starts 1.5 m past the mouth
  (the cart's front 3.5 m before the AGV's front) and turns into the aisle, 4 m deep;
* ``operator-following``: a headland stretch; the operator 2.81 m ahead of the front bumper steps
  1.2 m (or 1.0 m) aside to whichever side has room where the step-out lands;
* ``forward-braking`` / ``leader-agv`` / ``codirectional``: an aisle (any, any, one at least 2.4 m
  wide), driven toward an open end; the cart 2.0 m / 1.5 m / 2.0 m inside it, the trolley, leader
  or worker where the file has them relative to the cart; the leader and the worker leave the aisle
  into the headland and turn along it;
* ``route``: from the start of the depot's headland stretch along it, round a parked trolley the
  template puts beside the way (where the headland has room for the swerve), into the farthest
  aisle on the stretch and to its far end;
* ``coverage``: every aisle once, in an order whose consecutive aisles are never neighbours (so each
  headland turn has room for 1.3 m fillets), turning in the headlands' stretches; needs a headland
  at both ends (a house with dead-end aisles raises :class:`TemplateError`).

A route or coverage task's episode length grows with its route: the file's, scaled by the staged
route's length over the file's own.

Where several placements fit, ``choice`` (an int) picks among them. A layout that offers none
raises :class:`TemplateError` naming what the template needs.
"""

from __future__ import annotations

import copy
import functools
import math
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import shapely

from greenspray_env.cart import CartConfig
from greenspray_env.layout import Aisle, Box, Layout, Place
from greenspray_env.limits import LIMITS
from greenspray_env.route import Route

TEMPLATES = (
    "lateral-crossing",
    "forward-braking",
    "codirectional",
    "oncoming",
    "operator-following",
    "leader-agv",
    "route",
    "coverage",
)
_CART = CartConfig()
FRONT = _CART.front_from_rear_axle_m
REAR = _CART.rear_overhang_m


class TemplateError(ValueError):
    """A template that cannot be placed on a layout; the message says what it needs."""


# ---------------------------------------------------------------------- geometry helpers
def _unit(p0, p1) -> tuple[np.ndarray, float]:
    d = np.asarray(p1, float) - np.asarray(p0, float)
    n = float(np.hypot(*d))
    return d / n, n


def _left(u: np.ndarray) -> np.ndarray:
    return np.array([-u[1], u[0]])


def _pt(p) -> list[float]:
    return [round(float(p[0]), 4), round(float(p[1]), 4)]


def _heading_deg(u: np.ndarray) -> float:
    return round(math.degrees(math.atan2(u[1], u[0])), 6)


def _range_xy(along: list | None, across: list | None, u: np.ndarray) -> tuple[list | None, list | None]:
    """Offset ranges given along ``u`` and across it (to its left), as world x and y ranges
    (``u`` is axis-aligned in every layout here)."""
    def signed(r, s):
        return None if r is None else sorted([s * r[0], s * r[1]])

    if abs(u[0]) > 0.5:
        s = math.copysign(1.0, u[0])
        return signed(along, s), signed(across, s)
    s = math.copysign(1.0, u[1])
    return signed(across, -s), signed(along, s)


def _stretches(layout: Layout) -> list[Place]:
    return [p for p in layout.places if p.kind == "stretch"]


def _aisle_end(layout: Layout, a: Aisle, which: str) -> tuple[np.ndarray, np.ndarray, bool]:
    """(mouth point, unit vector into the aisle from it, open) for the aisle's ``start`` / ``end``."""
    limit = layout.hall_length_m if a.axis == "x" else layout.hall_width_m
    along = a.start_m if which == "start" else a.end_m
    other = a.end_m if which == "start" else a.start_m
    u, _ = _unit(a.point(along), a.point(other))
    return np.array(a.point(along)), u, 0.05 < along < limit - 0.05


def _mouths_on(layout: Layout, st: Place) -> list[tuple[int, np.ndarray, np.ndarray, float, float]]:
    """Aisle mouths facing a stretch: (aisle, mouth point, unit into the aisle, s along the stretch,
    depth from the mouth to the stretch's line)."""
    p0 = np.array(st.points[0])
    u, length = _unit(st.points[0], st.points[1])
    out = []
    for i, a in enumerate(layout.aisles):
        for which in ("start", "end"):
            m, v, is_open = _aisle_end(layout, a, which)
            if not is_open:
                continue
            s = float((m - p0) @ u)
            depth = float((m - p0) @ _left(u))  # signed
            # the mouth faces the stretch: the aisle runs away from the stretch's line
            if 0.0 <= s <= length and abs(float(v @ u)) < 1e-6 and float(v @ _left(u)) * depth > 0:
                out.append((i, m, v, s, abs(depth)))
    return out


def _pick(cands: list, choice: int, what: str):
    if not cands:
        raise TemplateError(what)
    return cands[choice % len(cands)]


# ---------------------------------------------------------------------- the templates
def _lane_setup(st: Place, reverse: bool) -> tuple[np.ndarray, np.ndarray, float]:
    p0, p1 = np.array(st.points[0]), np.array(st.points[1])
    if reverse:
        p0, p1 = p1, p0
    u, length = _unit(p0, p1)
    return p0, u, length


def _headland_candidates(layout: Layout, before_m: float, after_m: float) -> list:
    """(stretch, reverse, mouth) where the mouth lies ``before_m`` from the stretch's start and
    ``after_m`` from its end, in the direction driven."""
    out = []
    for st in _stretches(layout):
        for reverse in (False, True):
            p0, u, length = _lane_setup(st, reverse)
            for i, m, v, _, depth in _mouths_on(layout, st):
                s = float((m - p0) @ u)
                if s >= before_m and length - s >= after_m:
                    out.append((st, reverse, (i, m, v, s, depth)))
    return out


def _lane_end(p0: np.ndarray, u: np.ndarray, length: float) -> list[float]:
    """The route's end on a stretch: the cart's front bumper 0.1 m short of the stretch's end (a
    stretch ends where a point, not the whole body, still has the cart's half width clear)."""
    return _pt(p0 + (length - FRONT - 0.1) * u)


def _set_cart(data: dict, pos: np.ndarray, u: np.ndarray) -> None:
    data["cart"]["start_x_m"], data["cart"]["start_y_m"] = _pt(pos)
    data["cart"]["start_heading_deg"] = _heading_deg(u)


def _lateral_crossing(data: dict, layout: Layout, choice: int) -> list[dict]:
    out = []
    for st, reverse, (_, _m, v, s, _depth) in _headland_candidates(layout, 3.4 + FRONT + REAR + 0.4, 3.0 + FRONT):
        p0, u, length = _lane_setup(st, reverse)
        line_pt = p0 + s * u  # where the person's path crosses the cart's line
        for beyond in (1.3, 1.1, 0.95):
            d = copy.deepcopy(data)
            _set_cart(d, line_pt - (3.4 + FRONT) * u, u)
            d["route"]["waypoints"] = [_pt(p0 + 0.1 * u), _lane_end(p0, u, length)]
            person = d["actors"][0]
            person["route"] = [_pt(line_pt + 1.825 * v), _pt(line_pt - beyond * v)]
            # the file's offsets: 0.05 m along the walk, 0.15 m across it (where in the mouth)
            person["offset_x_range_m"], person["offset_y_range_m"] = _range_xy([-0.05, 0.05], [-0.15, 0.15], v)
            out.append(d)
    return out


def _oncoming(data: dict, layout: Layout, choice: int) -> list[dict]:
    out = []
    for st, reverse, (_, m, v, s, _depth) in _headland_candidates(layout, 3.495 + REAR + 0.4, 1.5 + 0.5 + 0.3 + FRONT):
        p0, u, length = _lane_setup(st, reverse)
        turn_pt = p0 + s * u
        d = copy.deepcopy(data)
        _set_cart(d, turn_pt - 3.495 * u, u)
        d["route"]["waypoints"] = [_pt(p0 + 0.1 * u), _lane_end(p0, u, length)]
        agv = d["actors"][0]
        agv["route"] = [_pt(turn_pt + 1.5 * u), _pt(turn_pt), _pt(m + 4.0 * v)]
        agv.pop("offset_x_range_m", None)
        agv.pop("offset_y_range_m", None)
        ox, oy = _range_xy([-0.1, 0.1], None, u)
        if ox:
            agv["offset_x_range_m"] = ox
        if oy:
            agv["offset_y_range_m"] = oy
        out.append(d)
    return out


def _operator_following(data: dict, layout: Layout, choice: int) -> list[dict]:
    out = []
    for st in _stretches(layout):
        for reverse in (False, True):
            p0, u, length = _lane_setup(st, reverse)
            if length < 11.0 + FRONT:
                continue
            for s_cart in np.arange(REAR + 0.3, length - 10.5 - FRONT, 1.0):
                for step in (1.2, -1.2, 1.0, -1.0):
                    d = copy.deepcopy(data)
                    cart = p0 + s_cart * u
                    _set_cart(d, cart, u)
                    d["route"]["waypoints"] = [_pt(p0 + max(0.1, s_cart - 0.6) * u), _lane_end(p0, u, length)]
                    op = d["actors"][0]
                    op["route"] = [_pt(cart + 3.805 * u), _pt(p0 + min(s_cart + 11.9, length - 0.35) * u)]
                    op["events"][0]["value"] = step
                    ox, oy = _range_xy([-0.1, 0.1], [-0.05, 0.05], u)
                    op["offset_x_range_m"], op["offset_y_range_m"] = ox, oy
                    out.append(d)
                    if len(out) > 40:
                        return out
    return out


def _aisle_runs(layout: Layout, inside_m: float, min_run_m: float, min_width_m: float = 0.0,
                need_open_exit: bool = False) -> list[tuple[int, np.ndarray, np.ndarray, float, bool]]:
    """(aisle, cart start, unit along the drive, length to the exit end, exit open) for each aisle
    driven toward an open end where possible."""
    out = []
    for i, a in enumerate(layout.aisles):
        if a.width_m < min_width_m:
            continue
        for which in ("start", "end"):
            m, v, _ = _aisle_end(layout, a, which)
            exit_, _, exit_open = _aisle_end(layout, a, "end" if which == "start" else "start")
            if need_open_exit and not exit_open:
                continue
            run = float((exit_ - m) @ v) - inside_m
            if run >= min_run_m:
                out.append((i, m + inside_m * v, v, run, exit_open))
    return out


def _aisle_offsets(d_actor: dict, v: np.ndarray, along: list | None, across: list | None) -> None:
    d_actor.pop("offset_x_range_m", None)
    d_actor.pop("offset_y_range_m", None)
    ox, oy = _range_xy(along, across, v)
    if ox:
        d_actor["offset_x_range_m"] = ox
    if oy:
        d_actor["offset_y_range_m"] = oy


def _forward_braking(data: dict, layout: Layout, choice: int) -> list[dict]:
    out = []
    for _, start, v, run, _ in _aisle_runs(layout, 2.0, 12.0):
        d = copy.deepcopy(data)
        _set_cart(d, start, v)
        end = start + (run - 0.5) * v
        d["route"]["waypoints"] = [_pt(start - 1.0 * v), _pt(end)]
        tr = d["actors"][0]
        tr["route"] = [_pt(start + 4.84 * v), _pt(end)]
        _aisle_offsets(tr, v, [-0.1, 0.1], None)
        out.append(d)
    return out


def _exit_leg(layout: Layout, exit_pt: np.ndarray, v: np.ndarray, depth: float, sideways: float) -> list:
    """Out of the aisle ``depth`` into the headland, then ``sideways`` along it: both ways to try."""
    out_pt = exit_pt + depth * v
    return [[_pt(out_pt), _pt(out_pt + s * sideways * _left(v))] for s in (1.0, -1.0)]


def _leader_agv(data: dict, layout: Layout, choice: int) -> list[dict]:
    out = []
    for _, start, v, run, _exit_open in _aisle_runs(layout, 1.5, 13.0, need_open_exit=True):
        run_used = min(run, 24.0)  # a long aisle: start deeper in, 24 m from the exit (the file's 23 m route)
        start = start + (run - run_used) * v
        exit_pt = start + run_used * v
        head = _headland_depth(layout, exit_pt, v)
        for legs in [leg for dep in (min(2.3, head - 0.7), 1.5) for leg in _exit_leg(layout, exit_pt, v, dep, 4.9)]:
            d = copy.deepcopy(data)
            _set_cart(d, start, v)
            d["route"]["waypoints"] = [_pt(start - 1.0 * v), _pt(exit_pt - 0.5 * v)]
            ld = d["actors"][0]
            ld["route"] = [_pt(start + 4.0 * v), *legs]
            _aisle_offsets(ld, v, [-0.2, 0.2], None)
            out.append(d)
    return out


def _headland_depth(layout: Layout, exit_pt: np.ndarray, v: np.ndarray) -> float:
    """Distance from an aisle's end to the hall wall ahead of it."""
    x, y = exit_pt
    if abs(v[0]) > 0.5:
        return layout.hall_length_m - x if v[0] > 0 else x
    return layout.hall_width_m - y if v[1] > 0 else y


def _codirectional(data: dict, layout: Layout, choice: int) -> list[dict]:
    out = []
    for i, start, v, run, _ in _aisle_runs(layout, 2.0, 18.0, min_width_m=2.4, need_open_exit=True):
        half = 0.5 * layout.aisles[i].width_m
        lat0 = min(1.05, half - 0.3 - 0.1)
        exit_pt = start + run * v
        head = _headland_depth(layout, exit_pt, v)
        n = _left(v)
        legs_all = [leg for dep in (min(2.3, head - 0.7), 1.5)
                    for leg in _exit_leg(layout, exit_pt + 0.3 * n, v, dep, 5.9)]
        for legs in legs_all:
            d = copy.deepcopy(data)
            _set_cart(d, start, v)
            d["route"]["waypoints"] = [_pt(start - 1.0 * v), _pt(start + min(run - 1.0, 21.0) * v)]
            w = d["actors"][0]
            w["route"] = [_pt(start + 4.15 * v + lat0 * n), _pt(start + 4.9 * v + 0.3 * n),
                          _pt(exit_pt + 0.5 * v + 0.3 * n), *legs]
            _aisle_offsets(w, v, [-0.15, 0.15], [-0.05, 0.05])
            out.append(d)
    return out


def _route(data: dict, layout: Layout, choice: int) -> list[dict]:
    out = []
    near = [p for p in _stretches(layout) if p.name.startswith("headland.near")]
    for st in near:
        for reverse in (False, True):
            p0, u, length = _lane_setup(st, reverse)
            mouths = sorted(_mouths_on(layout, st), key=lambda m: -float((m[1] - p0) @ u))
            for i, m, v, _, depth in mouths[:4]:
                s = float((m - p0) @ u)
                if s < 6.0 or depth < 1.6:  # room for the 1.3 m fillet and a straight way in
                    continue
                a = layout.aisles[i]
                far = np.array(a.point(a.end_m if np.allclose(m, a.point(a.start_m)) else a.start_m))
                lane_pt = p0 + s * u
                goal = far - (0.5 if _aisle_end_open(layout, a, far) else FRONT + 0.3) * v
                start = p0 + (REAR + 0.3) * u
                for trolley in (True, False):
                    d = copy.deepcopy(data)
                    _set_cart(d, start, u)
                    pts = [start]
                    d["layout_extra"] = []
                    if trolley and s > 8.0 and st.width_m >= 2.6:
                        # a parked trolley beside the way at s = 4.4 m, reaching 0.12 m into it; swerve 0.7 m
                        side = v  # toward the beds, where the headland is deeper on the cart's line
                        c = start + 4.4 * u - (0.425 - 0.12 + 0.5) * side
                        hd = 0.0 if abs(u[0]) > 0.5 else 0.5 * math.pi
                        d["layout_extra"].append(Box(float(c[0]), float(c[1]), 1.2, 1.0, hd, "parked_trolley"))
                        pts += [start + 2.8 * u, start + 3.8 * u + 0.7 * side, start + 5.0 * u + 0.7 * side,
                                start + 6.0 * u]
                    pts += [lane_pt, goal]
                    d["route"]["waypoints"] = [_pt(p) for p in pts]
                    out.append(d)
    return out


@functools.lru_cache(maxsize=8)
def _obstacle_tree(layout: Layout):
    return shapely.STRtree([b.polygon() for _, b in layout.obstacles()])


def _body_clearance(layout: Layout, route: Mapping[str, Any], headlands_only: bool = False) -> float:
    """The least clearance (m) of the cart's body along a route table, to any obstacle or wall
    (``headlands_only``: where the rear axle is outside every aisle); -inf where the table is not
    a route."""
    from scenarios.loader import route_bodies  # the loader imports this module lazily too

    try:
        r = Route(np.asarray(route["waypoints"], float), corner_radius_m=float(route.get("corner_radius_m", 0.0)))
    except (KeyError, TypeError, ValueError):
        return -math.inf
    bodies = route_bodies(r, _CART)
    if headlands_only:
        inside = np.zeros(len(r.xy), dtype=bool)
        for a in layout.aisles:
            inside |= a.contains(r.xy[:, 0], r.xy[:, 1])
        bodies = bodies[~inside] if (~inside).any() else bodies
    xy = shapely.get_coordinates(bodies)
    wall = min(xy[:, 0].min(), xy[:, 1].min(), layout.hall_length_m - xy[:, 0].max(),
               layout.hall_width_m - xy[:, 1].max())
    _, dist = _obstacle_tree(layout).query_nearest(bodies, return_distance=True, all_matches=False)
    return float(min(wall, dist.min() if len(dist) else math.inf))


def _aisle_end_open(layout: Layout, a: Aisle, pt: np.ndarray) -> bool:
    for which in ("start", "end"):
        m, _, is_open = _aisle_end(layout, a, which)
        if np.allclose(m, pt):
            return is_open
    return False


def _coverage(data: dict, layout: Layout, choice: int) -> list[dict]:
    n = len(layout.aisles)
    if any(p.kind == "dead_end" for p in layout.places) or any(
        not _aisle_end(layout, a, w)[2] for a in layout.aisles for w in ("start", "end")
    ):
        raise TemplateError("coverage needs a headland at both ends of the aisles (this house has dead-end aisles)")
    if n < 4:
        raise TemplateError("coverage needs at least 4 aisles (so that no turn joins neighbouring aisles)")
    order = [*range(0, n, 2), *range(1, n, 2)] if n >= 5 else [1, 3, 0, 2]
    lanes = {}
    for st in _stretches(layout):
        lanes.setdefault(st.name.split(".")[1], []).append(st)
    ends = []
    for k, i in enumerate(order):
        a = layout.aisles[i]
        entry_side = "start" if k % 2 == 0 else "end"
        m_in, v_in, _ = _aisle_end(layout, a, entry_side)
        m_out, v_out, _ = _aisle_end(layout, a, "end" if entry_side == "start" else "start")
        ends.append((m_in, v_in, m_out, v_out))  # v_in, v_out point into the aisle
    depths = (3.2, 2.9, 2.6, 2.3, 2.0, 1.7, 1.5)  # deeper turns first: a straighter way into each aisle
    radius = data.get("route", {}).get("corner_radius_m", 0.0)

    def turn_room(k: int, depth: float) -> float:
        """The body's least clearance round turn k (aisle k's exit to aisle k+1's entry) at ``depth``."""
        _, _, m_out, v_out = ends[k]
        m_in, v_in, _, _ = ends[k + 1]
        pts = [m_out + 2.0 * v_out, m_out - depth * v_out, m_in - depth * v_in, m_in + 2.0 * v_in]
        return _body_clearance(layout, {"waypoints": [_pt(p) for p in pts], "corner_radius_m": radius},
                               headlands_only=True)

    # one depth for every turn, or each turn at its own roomiest depth
    plans = [[d] * (n - 1) for d in depths]
    plans.insert(0, [max(depths, key=lambda d: turn_room(k, d)) for k in range(n - 1)])
    out = []
    for turn_depths in plans:
        pts = []
        x, y, h = layout.depot_pose()
        pts.append(np.array([x, y]))
        for k, (m_in, v_in, m_out, v_out) in enumerate(ends):  # corners only at the headland lane
            if k > 0:
                pts.append(m_in - turn_depths[k - 1] * v_in)
            pts.append(m_out - (turn_depths[k] if k < n - 1 else 0.3) * v_out)
        d = copy.deepcopy(data)
        _set_cart(d, pts[0], _unit(pts[0], pts[1])[0])
        clean = [pts[0]]
        for p in pts[1:]:
            if float(np.hypot(*(p - clean[-1]))) > 1e-6:
                clean.append(p)
        d["route"]["waypoints"] = [_pt(p) for p in clean]
        if d["route"]["waypoints"] not in [o["route"]["waypoints"] for o in out]:
            out.append(d)
    # the roomiest turns first: the loader only asks the body to fit, the stack's lattice keeps a
    # margin (in the aisles the room is the aisle's, the same for every candidate)
    return sorted(out, key=lambda d: -_body_clearance(layout, d["route"], headlands_only=True))


_STAGERS = {
    "lateral-crossing": _lateral_crossing,
    "forward-braking": _forward_braking,
    "codirectional": _codirectional,
    "oncoming": _oncoming,
    "operator-following": _operator_following,
    "leader-agv": _leader_agv,
    "route": _route,
    "coverage": _coverage,
}
_NEEDS = {
    "lateral-crossing": "a headland stretch with an aisle mouth 5 m from one end and 4 m from the other",
    "forward-braking": "an aisle at least 14 m long",
    "codirectional": "an aisle at least 2.4 m wide and 20 m long, open at one end",
    "oncoming": "a headland stretch with an aisle mouth 4.1 m from one end and 3.3 m from the other",
    "operator-following": "a headland stretch at least 12 m long with room to step aside",
    "leader-agv": "an aisle at least 14.5 m long, open at one end",
    "route": "a stretch of the depot's headland with an aisle mouth at least 6 m along it",
    "coverage": "headlands at both ends",
}


# ---------------------------------------------------------------------- public API
def bundled_data(template: str) -> dict:
    """The bundled file of a template, as TOML data."""
    from scenarios.loader import _data_dir

    if template not in TEMPLATES:
        raise KeyError(f"unknown template {template!r}; valid: {', '.join(TEMPLATES)}")
    return tomllib.loads((_data_dir() / f"{template}.toml").read_text())


def _polyline_m(points) -> float:
    xy = np.asarray(points, dtype=float).reshape(-1, 2)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def _scaled_episode(data: Mapping[str, Any], staged: dict) -> None:
    """A route or coverage task on a bigger house gets the time its length needs: the file's
    episode length scaled by the staged route's length over the file's own (in whole 10 s, at
    most the loader's limit), never shortened."""
    try:
        ep = float(data["episode_length_s"])
        ratio = _polyline_m(staged["route"]["waypoints"]) / _polyline_m(data["route"]["waypoints"])
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return  # the loader names what is wrong with the file
    if math.isfinite(ep) and math.isfinite(ratio) and ratio > 1.0:
        staged["episode_length_s"] = min(10.0 * math.ceil(ep * ratio / 10.0), LIMITS.max_episode_s)


def candidates(data: Mapping[str, Any], layout: Layout) -> list[dict]:
    """Every staging of the file's situation the template finds on the layout (unvalidated)."""
    kind = data.get("criteria")
    if kind not in _STAGERS:
        raise TemplateError(f"no template for criteria {kind!r}; templates: {', '.join(TEMPLATES)}")
    base = {k: copy.deepcopy(v) for k, v in data.items() if k != "layout"}
    out = _STAGERS[kind](base, layout, 0)
    if kind in ("route", "coverage"):
        for d in out:
            _scaled_episode(data, d)
    return out


def place(template: str | Mapping[str, Any], layout: Layout, choice: int = 0, source: str | None = None,
          cart_config: CartConfig | None = None):
    """The template's situation on ``layout``, as a validated :class:`~scenarios.loader.Scenario`.

    ``template``: a template name (its bundled file) or a file's TOML data. The placements the
    template finds are validated in turn (as the loader validates a file), starting at ``choice``;
    the first valid one is returned. Raises :class:`TemplateError` when none is valid.
    """
    from scenarios.loader import ScenarioError, parse

    data = bundled_data(template) if isinstance(template, str) else dict(template)
    name = data.get("name", "?")
    src = source or f"{name} (template on a generated layout)"
    cands = candidates(data, layout)
    last = None
    faults: list[tuple[str, ...]] = []  # each placement's problems, where the loader refused it
    for k in range(len(cands)):
        d = cands[(choice + k) % len(cands)]
        extra = d.pop("layout_extra", [])
        lay = layout
        if extra:
            from dataclasses import replace

            try:
                lay = replace(layout, clutter=(*layout.clutter, *extra))
            except ValueError as e:
                last = e
                continue
        try:
            return parse(d, source=src, cart_config=cart_config, layout=lay)
        except ScenarioError as e:
            last = e
            faults.append(tuple(e.problems))
    if len(faults) >= 2 and len(faults) == len(cands) and len(set(faults)) == 1:
        # the same problems at every placement: the file's own (a wrong type, an unknown key, a speed
        # over its limit), not the layout's; said as the loader says them (a trial found them
        # reported as "no valid placement")
        raise ScenarioError(src, list(faults[0]))
    needs = _NEEDS.get(data.get("criteria"), "its situation")
    if not faults:
        why = f"; the last placement tried failed: {last}" if last is not None else ""
        raise TemplateError(f"template {name!r} found no valid placement on this layout: it needs {needs}{why}")
    raise TemplateError(f"template {name!r} found no valid placement on this layout ({len(cands)} tried): "
                        f"{_fault_summary(faults)} (the template needs {needs})")


def _fault_summary(faults: Sequence[tuple[str, ...]]) -> str:
    """What the loader refused the placements for, by field: how many placements each field's
    problem refused and the first such problem in full (ours: a trial found the template's need
    given as the reason where the placements failed on something else, e.g. the episode's time)."""
    by_field: dict[str, list[str]] = {}  # field -> its first problem in each placement it refused
    for problems in faults:
        first: dict[str, str] = {}
        for p in problems:
            first.setdefault(p.split(":", 1)[0], p)
        for field_name, p in first.items():
            by_field.setdefault(field_name, []).append(p)
    parts = sorted(by_field.items(), key=lambda kv: -len(kv[1]))
    return "; ".join(f"{len(ps)} of {len(faults)} refused on {ps[0]}" for _, ps in parts[:3])
