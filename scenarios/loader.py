"""Scenario files (TOML) -> validated, frozen :class:`Scenario` objects the env draws episodes from.

A scenario file says, in plain data, where the cart starts and how fast it cruises, the route it is
asked to drive, the layout (the default house or overrides of :func:`greenspray_env.build_layout`
arguments, plus static clutter), the actors with their routes, speeds and timed events, the episode
length, and randomisation ranges next to the nominal values they vary (``speed_mps = 1.0`` and
``speed_range_mps = [0.9, 1.1]``). Units are in the key names; km/h and degrees only where the
paper speaks in them (``cruise_speed_kmh``, ``heading_deg``).

Validation collects every problem before it raises one :class:`ScenarioError` that names the file,
the field and the problem; a scenario that loads has been checked at the ends of its ranges (the
cart's start footprint at the corners of its start ranges; each actor's start and each leg of its
route, swept over its offset range, in free space; each actor simulated with its nominal and
extreme draws, so step-outs and turns land in free space; event times inside the episode and in
order for every draw), so nothing half-loaded reaches the env.

Randomness: :meth:`Scenario.sample` draws only from the generator it is given (the env's
``np_random``), or from ``numpy.random.default_rng(scenario_seed)`` when a scenario seed is given;
the draw order is fixed by the file, so a seed gives the same episode bit for bit. The env's own
start jitter is switched off: the scenario draws the start itself.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import shapely
import tomllib

from greenspray_env.actors import ACTOR_KINDS, EVENT_ACTIONS, Actor, ActorEvent, ActorSpec
from greenspray_env.cart import CartConfig
from greenspray_env.env import EpisodeSource, EpisodeSpec
from greenspray_env.geometry import rect_corners
from greenspray_env.layout import Box, Layout, LayoutError, build_layout
from greenspray_env.route import Route

TASKS = ("goal", "coverage")
CONTROL_HZ = 10.0  # the env's default control rate: max_episode_steps = episode_length_s * 10
Range = tuple[float, float]


class ScenarioError(ValueError):
    """A scenario file that cannot be used; ``problems`` lists every ``field: problem`` found."""

    def __init__(self, source: str, problems: Sequence[str]) -> None:
        self.source = source
        self.problems = list(problems)
        super().__init__(f"invalid scenario file {source}:\n  - " + "\n  - ".join(self.problems))


# ---------------------------------------------------------------------- typed parts
@dataclass(frozen=True)
class EventTemplate:
    """A timed actor event with optional ranges for its time and value."""

    time_s: float
    action: str
    value: float = 0.0
    distance_m: float = 10.0
    speed_mps: float | None = None
    time_range_s: Range | None = None
    value_range: Range | None = None


@dataclass(frozen=True)
class ActorTemplate:
    """An actor as the file gives it: nominal values plus the ranges drawn per episode."""

    name: str
    kind: str
    route: tuple[tuple[float, float], ...]
    speed_mps: float
    start_time_s: float = 0.0
    events: tuple[EventTemplate, ...] = ()
    radius_m: float = 0.3
    length_m: float = 1.0
    width_m: float = 0.7
    accel_mps2: float = 1.0
    speed_range_mps: Range | None = None
    start_time_range_s: Range | None = None
    offset_x_range_m: Range | None = None
    offset_y_range_m: Range | None = None

    @property
    def sweep_radius_m(self) -> float:
        """Half the width a moving actor sweeps: a person's radius, an AGV's half width."""
        return self.radius_m if self.kind == "person" else 0.5 * self.width_m


@dataclass(frozen=True)
class CartStart:
    """The cart's nominal start (rear axle, world frame) and the ranges of its start offsets."""

    x_m: float
    y_m: float
    heading_deg: float
    start_speed_kmh: float
    cruise_speed_kmh: float
    along_range_m: Range | None = None  # along the start heading
    across_range_m: Range | None = None  # to the left of it
    heading_range_deg: Range | None = None


@dataclass(frozen=True, eq=False)
class Scenario(EpisodeSource):
    """A validated scenario: an :class:`~greenspray_env.env.EpisodeSource` the env samples at reset."""

    name: str
    title: str
    paper_section: str
    description: str
    criteria: str
    episode_length_s: float
    layout: Layout
    route: Route
    cart: CartStart
    actors: tuple[ActorTemplate, ...]
    source: str
    layout_overrides: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    task: str = "goal"  # "goal" (drive the route to its end) or "coverage" (cover every aisle)

    @property
    def max_episode_steps(self) -> int:
        """Control steps at 10 Hz in one episode (the registered time limit)."""
        return int(round(self.episode_length_s * CONTROL_HZ))

    @property
    def max_steps(self) -> int:
        """Alias of :attr:`max_episode_steps`."""
        return self.max_episode_steps

    @property
    def cruise_speed_mps(self) -> float:
        return self.cart.cruise_speed_kmh / 3.6

    def sample(self, rng: np.random.Generator, scenario_seed: int | None = None) -> EpisodeSpec:
        """Draw one episode. With ``scenario_seed`` the draw is ``default_rng(scenario_seed)``'s."""
        if scenario_seed is not None:
            rng = np.random.default_rng(scenario_seed)
        return self._episode(lambda r, nominal: nominal if r is None else float(rng.uniform(r[0], r[1])))

    def nominal(self) -> EpisodeSpec:
        """The episode with every randomised value at its nominal value."""
        return self._episode(lambda r, nominal: nominal)

    def judge(self, record: Sequence[Mapping[str, Any]], episode: EpisodeSpec | None = None):
        """This scenario's pass criteria applied to an episode record (see :mod:`scenarios.criteria`)."""
        from scenarios.criteria import judge

        return judge(self, record, episode)

    # ------------------------------------------------------------------ drawing
    def _episode(self, draw) -> EpisodeSpec:
        c = self.cart
        along = draw(c.along_range_m, 0.0)
        across = draw(c.across_range_m, 0.0)
        dh = draw(c.heading_range_deg, 0.0)
        pose = _start_pose(c, along, across, dh)
        actors, drawn = [], {"cart_along_m": along, "cart_across_m": across, "cart_heading_deg": dh}
        for a in self.actors:
            spec, values = _actor_spec(a, draw)
            actors.append(spec)
            drawn.update({f"{a.name}.{k}": v for k, v in values.items()})
        meta = MappingProxyType(
            {
                "scenario": self.name,
                "criteria": self.criteria,
                "task": self.task,
                "paper_section": self.paper_section,
                "episode_length_s": self.episode_length_s,
                "draws": MappingProxyType(drawn),
            }
        )
        return EpisodeSpec(
            layout=self.layout,
            route=self.route,
            start_pose=pose,
            start_speed_mps=c.start_speed_kmh / 3.6,
            actors=tuple(actors),
            cruise_speed_mps=self.cruise_speed_mps,
            name=self.name,
            start_jitter=(0.0, 0.0, 0.0),
            meta=meta,
        )


def _start_pose(c: CartStart, along: float, across: float, dh_deg: float) -> tuple[float, float, float]:
    h = math.radians(c.heading_deg)
    x = c.x_m + along * math.cos(h) - across * math.sin(h)
    y = c.y_m + along * math.sin(h) + across * math.cos(h)
    return (x, y, math.radians(c.heading_deg + dh_deg))


def _actor_spec(a: ActorTemplate, draw) -> tuple[ActorSpec, dict[str, float]]:
    speed = draw(a.speed_range_mps, a.speed_mps)
    t0 = draw(a.start_time_range_s, a.start_time_s)
    dx = draw(a.offset_x_range_m, 0.0)
    dy = draw(a.offset_y_range_m, 0.0)
    values = {"speed_mps": speed, "start_time_s": t0, "offset_x_m": dx, "offset_y_m": dy}
    events = []
    for i, e in enumerate(a.events):
        t = draw(e.time_range_s, e.time_s)
        v = draw(e.value_range, e.value)
        values[f"events[{i}].time_s"] = t
        values[f"events[{i}].value"] = v
        events.append(ActorEvent(t, e.action, v, e.distance_m, e.speed_mps))
    spec = ActorSpec(
        kind=a.kind,
        route=tuple((x + dx, y + dy) for x, y in a.route),
        speed_mps=speed,
        start_time_s=t0,
        events=tuple(events),
        name=a.name,
        radius_m=a.radius_m,
        length_m=a.length_m,
        width_m=a.width_m,
        accel_mps2=a.accel_mps2,
    )
    return spec, values


# ---------------------------------------------------------------------- reading with every problem kept
_MISSING = object()


class _Reader:
    """Typed access to a TOML table that records problems instead of raising on the first."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems

    def bad(self, where: str, problem: str) -> None:
        self.problems.append(f"{where}: {problem}")

    def table(self, data: Mapping[str, Any], key: str, where: str, required: bool = True) -> Mapping[str, Any]:
        v = data.get(key, _MISSING)
        if v is _MISSING:
            if required:
                self.bad(where, "missing table")
            return {}
        if not isinstance(v, Mapping):
            self.bad(where, f"must be a table, got {type(v).__name__}")
            return {}
        return v

    def unknown(self, data: Mapping[str, Any], allowed: set[str], where: str) -> None:
        for k in sorted(set(data) - allowed):
            prefix = f"{where}." if where else ""
            self.bad(f"{prefix}{k}", f"unknown key (valid: {', '.join(sorted(allowed))})")

    def number(
        self,
        data: Mapping[str, Any],
        key: str,
        where: str,
        default: Any = _MISSING,
        minimum: float | None = None,
        positive: bool = False,
    ) -> float | None:
        v = data.get(key, _MISSING)
        name = f"{where}.{key}" if where else key
        if v is _MISSING:
            if default is _MISSING:
                self.bad(name, "missing field")
                return None
            return default
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.bad(name, f"must be a number, got {type(v).__name__} {v!r}")
            return None
        v = float(v)
        if not math.isfinite(v):
            self.bad(name, f"must be finite, got {v}")
            return None
        if positive and not v > 0:
            self.bad(name, f"must be > 0, got {v:g}")
            return None
        if minimum is not None and v < minimum:
            what = "negative speeds are not allowed" if "speed" in key else f"must be >= {minimum:g}"
            self.bad(name, f"{what}, got {v:g}")
            return None
        return v

    def string(self, data: Mapping[str, Any], key: str, where: str, default: Any = _MISSING) -> str | None:
        v = data.get(key, _MISSING)
        name = f"{where}.{key}" if where else key
        if v is _MISSING:
            if default is _MISSING:
                self.bad(name, "missing field")
                return None
            return default
        if not isinstance(v, str):
            self.bad(name, f"must be a string, got {type(v).__name__} {v!r}")
            return None
        return v

    def boolean(self, data: Mapping[str, Any], key: str, where: str, default: bool) -> bool:
        v = data.get(key, default)
        if not isinstance(v, bool):
            self.bad(f"{where}.{key}", f"must be true or false, got {type(v).__name__} {v!r}")
            return default
        return v

    def range_(
        self, data: Mapping[str, Any], key: str, where: str, contains: float | None, minimum: float | None = None
    ) -> Range | None:
        v = data.get(key, _MISSING)
        if v is _MISSING:
            return None
        name = f"{where}.{key}"
        numbers = isinstance(v, list) and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
        if not (numbers and len(v) == 2):
            self.bad(name, f"must be a range [low, high] of two numbers, got {v!r}")
            return None
        lo, hi = float(v[0]), float(v[1])
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            self.bad(name, f"must be [low, high] with low <= high, got {v!r}")
            return None
        if minimum is not None and lo < minimum:
            what = "negative speeds are not allowed" if "speed" in key else f"must be >= {minimum:g}"
            self.bad(name, f"{what}, got low = {lo:g}")
            return None
        if contains is not None and not lo - 1e-12 <= contains <= hi + 1e-12:
            self.bad(name, f"[{lo:g}, {hi:g}] does not contain the nominal value {contains:g}")
            return None
        return (lo, hi)

    def points(self, data: Mapping[str, Any], key: str, where: str, min_len: int) -> tuple[tuple[float, float], ...]:
        v = data.get(key, _MISSING)
        name = f"{where}.{key}"
        if v is _MISSING:
            self.bad(name, "missing field")
            return ()
        ok = isinstance(v, list) and all(
            isinstance(p, list)
            and len(p) == 2
            and all(isinstance(c, int | float) and not isinstance(c, bool) and math.isfinite(c) for c in p)
            for p in v
        )
        if not ok:
            self.bad(name, f"must be a list of [x_m, y_m] pairs, got {v!r}")
            return ()
        if len(v) < min_len:
            self.bad(name, f"needs at least {min_len} waypoint(s), got {len(v)}")
            return ()
        pts = tuple((float(p[0]), float(p[1])) for p in v)
        for i in range(1, len(pts)):
            if math.dist(pts[i - 1], pts[i]) < 1e-6:
                self.bad(f"{name}[{i}]", "repeats the previous waypoint")
                return ()
        return pts


# ---------------------------------------------------------------------- the schema
TOP_KEYS = {
    "name",
    "title",
    "paper_section",
    "description",
    "criteria",
    "task",
    "episode_length_s",
    "layout",
    "cart",
    "route",
    "actors",
}
LAYOUT_NUMBERS = {
    "bed_length_m",
    "bed_width_m",
    "aisle_width_m",
    "headland_width_m",
    "pillar_size_m",
    "pillar_offset_m",
}
LAYOUT_KEYS = LAYOUT_NUMBERS | {"n_beds", "pillars", "clutter", "beds_along"}
BOX_KEYS = {"name", "x_m", "y_m", "length_m", "width_m", "heading_deg"}
CART_KEYS = {
    "start_x_m",
    "start_y_m",
    "start_heading_deg",
    "start_speed_kmh",
    "cruise_speed_kmh",
    "start_along_range_m",
    "start_across_range_m",
    "start_heading_range_deg",
}
ROUTE_KEYS = {"waypoints", "corner_radius_m"}
ACTOR_KEYS = {
    "name",
    "kind",
    "route",
    "speed_mps",
    "start_time_s",
    "events",
    "radius_m",
    "length_m",
    "width_m",
    "accel_mps2",
    "speed_range_mps",
    "start_time_range_s",
    "offset_x_range_m",
    "offset_y_range_m",
}
EVENT_KEYS = {"time_s", "action", "value", "distance_m", "speed_mps", "time_range_s", "value_range"}


def _read_clutter(rd: _Reader, t: Mapping[str, Any]) -> list[Box]:
    clutter: list[Box] = []
    raw = t.get("clutter", [])
    if not isinstance(raw, list):
        rd.bad("layout.clutter", f"must be an array of tables ([[layout.clutter]]), got {type(raw).__name__}")
        raw = []
    for i, c in enumerate(raw):
        w = f"layout.clutter[{i}]"
        if not isinstance(c, Mapping):
            rd.bad(w, f"must be a table, got {type(c).__name__}")
            continue
        rd.unknown(c, BOX_KEYS, w)
        vals = [
            rd.number(c, "x_m", w),
            rd.number(c, "y_m", w),
            rd.number(c, "length_m", w, positive=True),
            rd.number(c, "width_m", w, positive=True),
            rd.number(c, "heading_deg", w, default=0.0),
        ]
        name = rd.string(c, "name", w, default=f"clutter{i}")
        if all(v is not None for v in vals) and name is not None:
            x, y, ln, wd, h = vals
            clutter.append(Box(x, y, ln, wd, math.radians(h), name=name))
    return clutter


def _read_layout(rd: _Reader, data: Mapping[str, Any]) -> tuple[Layout | None, dict[str, Any]]:
    n_before = len(rd.problems)
    t = rd.table(data, "layout", "layout", required=False)
    rd.unknown(t, LAYOUT_KEYS, "layout")
    kwargs: dict[str, Any] = {}
    for k in sorted(LAYOUT_NUMBERS & set(t)):
        v = rd.number(t, k, "layout", positive=True)
        if v is not None:
            kwargs[k] = v
    if "n_beds" in t:
        n = t["n_beds"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            rd.bad("layout.n_beds", f"must be a whole number >= 1, got {n!r}")
        else:
            kwargs["n_beds"] = n
    if "pillars" in t:
        kwargs["pillars"] = rd.boolean(t, "pillars", "layout", True)
    if "beds_along" in t:
        along = rd.string(t, "beds_along", "layout")
        if along not in ("x", "y"):
            rd.bad("layout.beds_along", f"must be 'x' or 'y', got {along!r}")
        else:
            kwargs["beds_along"] = along
    clutter = _read_clutter(rd, t)
    overrides = dict(kwargs)
    if clutter:
        overrides["clutter"] = tuple(clutter)
    if len(rd.problems) > n_before:  # a broken override: no layout to check the rest against
        return None, overrides
    try:
        return build_layout(**overrides), overrides
    except LayoutError as e:
        for p in e.problems:
            rd.bad("layout", p)
        return None, overrides


def _read_cart(rd: _Reader, data: Mapping[str, Any]) -> CartStart | None:
    t = rd.table(data, "cart", "cart")
    if not t and "cart" not in data:
        return None
    rd.unknown(t, CART_KEYS, "cart")
    x = rd.number(t, "start_x_m", "cart")
    y = rd.number(t, "start_y_m", "cart")
    h = rd.number(t, "start_heading_deg", "cart")
    v0 = rd.number(t, "start_speed_kmh", "cart", minimum=0.0)
    vc = rd.number(t, "cruise_speed_kmh", "cart", positive=True)
    along = rd.range_(t, "start_along_range_m", "cart", 0.0)
    across = rd.range_(t, "start_across_range_m", "cart", 0.0)
    dh = rd.range_(t, "start_heading_range_deg", "cart", 0.0)
    if None in (x, y, h, v0, vc):
        return None
    return CartStart(x, y, h, v0, vc, along, across, dh)


def _read_event(rd: _Reader, e: Any, w: str) -> EventTemplate | None:
    if not isinstance(e, Mapping):
        rd.bad(w, f"must be a table, got {type(e).__name__}")
        return None
    rd.unknown(e, EVENT_KEYS, w)
    t = rd.number(e, "time_s", w, minimum=0.0)
    action = rd.string(e, "action", w)
    if action is not None and action not in EVENT_ACTIONS:
        rd.bad(f"{w}.action", f"unknown action {action!r} (valid: {', '.join(EVENT_ACTIONS)})")
        action = None
    is_speed = action == "speed"
    value = rd.number(e, "value", w, default=0.0, minimum=0.0 if is_speed else None)
    dist = rd.number(e, "distance_m", w, default=10.0, positive=True)
    speed = rd.number(e, "speed_mps", w, default=None, minimum=0.0)
    tr = rd.range_(e, "time_range_s", w, t, minimum=0.0)
    vr = rd.range_(e, "value_range", w, value, minimum=0.0 if is_speed else None)
    if None in (t, action, value, dist):
        return None
    return EventTemplate(t, action, value, dist, speed, tr, vr)


def _read_actor(rd: _Reader, a: Any, w: str) -> ActorTemplate | None:
    if not isinstance(a, Mapping):
        rd.bad(w, f"must be a table, got {type(a).__name__}")
        return None
    rd.unknown(a, ACTOR_KEYS, w)
    name = rd.string(a, "name", w)
    kind = rd.string(a, "kind", w)
    if kind is not None and kind not in ACTOR_KINDS:
        rd.bad(f"{w}.kind", f"must be one of {', '.join(ACTOR_KINDS)}, got {kind!r}")
        kind = None
    route = rd.points(a, "route", w, 1)
    speed = rd.number(a, "speed_mps", w, minimum=0.0)
    t0 = rd.number(a, "start_time_s", w, default=0.0, minimum=0.0)
    radius = rd.number(a, "radius_m", w, default=0.3, positive=True)
    length = rd.number(a, "length_m", w, default=1.0, positive=True)
    width = rd.number(a, "width_m", w, default=0.7, positive=True)
    accel = rd.number(a, "accel_mps2", w, default=1.0, positive=True)
    sr = rd.range_(a, "speed_range_mps", w, speed, minimum=0.0)
    tr = rd.range_(a, "start_time_range_s", w, t0, minimum=0.0)
    ox = rd.range_(a, "offset_x_range_m", w, 0.0)
    oy = rd.range_(a, "offset_y_range_m", w, 0.0)
    raw = a.get("events", [])
    if not isinstance(raw, list):
        rd.bad(f"{w}.events", f"must be an array of tables ([[actors.events]]), got {type(raw).__name__}")
        raw = []
    events = [_read_event(rd, e, f"{w}.events[{i}]") for i, e in enumerate(raw)]
    if None in (name, kind, speed, t0, radius, length, width, accel) or not route or None in events:
        return None
    return ActorTemplate(
        name, kind, route, speed, t0, tuple(events), radius, length, width, accel, sr, tr, ox, oy  # type: ignore[arg-type]
    )


# ---------------------------------------------------------------------- checks that need geometry
def _corners(r: Range | None) -> tuple[float, ...]:
    return (0.0,) if r is None else (r[0], r[1])


def _check_cart(rd: _Reader, layout: Layout, c: CartStart, cfg: CartConfig) -> None:
    obstacles = layout.obstacles()
    seen: set[str] = set()
    for along in _corners(c.along_range_m):
        for across in _corners(c.across_range_m):
            for dh in _corners(c.heading_range_deg):
                x, y, h = _start_pose(c, along, across, dh)
                fp = shapely.Polygon(
                    rect_corners(x, y, h, cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m)
                )
                msgs = []
                if not layout.in_hall(fp):
                    msgs.append("puts the cart's footprint outside the hall")
                msgs += [f"puts the cart inside {k} '{b.name}'" for k, b in obstacles if b.polygon().intersects(fp)]
                for m in msgs:
                    if m not in seen:
                        seen.add(m)
                        rd.bad(
                            "cart.start_x_m/start_y_m",
                            f"the start ({x:.2f}, {y:.2f}, {math.degrees(h):.0f} deg, at the ends of the start "
                            f"ranges) {m}",
                        )


def _check_cart_route(rd: _Reader, layout: Layout, route: Route, cfg: CartConfig) -> None:
    """The route's corridor (half the cart's width either side) must stay in free space."""
    half_w = 0.5 * cfg.width_m
    line = shapely.LineString(route.xy)
    corridor = line.buffer(half_w - 1e-6)
    if not layout.in_hall(corridor):
        rd.bad("route.waypoints", f"the route's corridor ({half_w:.3f} m either side) runs through a wall")
    for kind, b in layout.obstacles():
        if b.polygon().intersects(corridor):
            rd.bad("route.waypoints", f"the route runs through {kind} '{b.name}' (corridor {half_w:.3f} m either side)")


def _check_actor(rd: _Reader, layout: Layout, a: ActorTemplate, w: str, episode_s: float) -> None:
    obstacles = layout.obstacles()
    offsets = [(dx, dy) for dx in _corners(a.offset_x_range_m) for dy in _corners(a.offset_y_range_m)]
    start_r = a.radius_m if a.kind == "person" else 0.5 * math.hypot(a.length_m, a.width_m)
    for dx, dy in offsets:
        x, y = a.route[0][0] + dx, a.route[0][1] + dy
        p = layout.point_problem(x, y, radius_m=start_r)
        if p:
            rd.bad(f"{w}.route[0]", f"the actor starts at an invalid place (offset {dx:+.2f}, {dy:+.2f} m): {p}")
            break
    r = a.sweep_radius_m
    for i in range(1, len(a.route)):
        pts = [(x + dx, y + dy) for dx, dy in offsets for x, y in (a.route[i - 1], a.route[i])]
        swept = shapely.MultiPoint(pts).convex_hull.buffer(r)
        where = f"{w}.route[{i}]"
        if not layout.in_hall(swept):
            rd.bad(where, f"the leg {a.route[i - 1]} -> {a.route[i]} runs through a wall (swept {r:.2f} m either side)")
        for kind, b in obstacles:
            if b.polygon().intersects(swept):
                rd.bad(where, f"the leg {a.route[i - 1]} -> {a.route[i]} runs through {kind} '{b.name}'")
    t0_hi = a.start_time_s if a.start_time_range_s is None else a.start_time_range_s[1]
    if t0_hi > episode_s:
        rd.bad(f"{w}.start_time_s", f"the actor starts at {t0_hi:g} s, after the episode ends ({episode_s:g} s)")
    prev_hi, prev_i = -math.inf, -1
    for i, e in enumerate(a.events):
        lo, hi = (e.time_s, e.time_s) if e.time_range_s is None else e.time_range_s
        if hi > episode_s:
            rd.bad(f"{w}.events[{i}].time_s", f"the event at {hi:g} s is past the episode end ({episode_s:g} s)")
        if lo < prev_hi:
            rd.bad(
                f"{w}.events[{i}].time_s",
                f"may come before events[{prev_i}] (times overlap): give events in time order with disjoint ranges",
            )
        prev_hi, prev_i = max(prev_hi, hi), i


def _check_actor_motion(rd: _Reader, layout: Layout, a: ActorTemplate, w: str, episode_s: float) -> None:
    """Simulate the actor with its nominal draw and with every range at each end: it must stay in
    free space (catches a step-out or turn into a bed or a wall)."""
    free = layout.free_space().buffer(-(a.sweep_radius_m - 1e-6))
    shapely.prepare(free)
    ranges: list[tuple[str, Range | None]] = [
        ("speed", a.speed_range_mps),
        ("start", a.start_time_range_s),
        ("dx", a.offset_x_range_m),
        ("dy", a.offset_y_range_m),
    ]
    for i, e in enumerate(a.events):  # the order _actor_spec draws in
        ranges += [(f"t{i}", e.time_range_s), (f"v{i}", e.value_range)]
    live = [(k, r) for k, r in ranges if r is not None and r[1] > r[0]]
    picks: list[dict[str, int]] = [{}]
    picks += [{k: side for k, _ in live} for side in (0, 1)]
    picks += [{k: side} for k, _ in live for side in (0, 1)]
    n = int(round(episode_s * CONTROL_HZ))
    dt = 1.0 / CONTROL_HZ
    for pick in picks:
        keys = iter(k for k, _ in ranges)

        def draw(r, nominal, _pick=pick, _keys=keys):
            k = next(_keys)
            if r is None or k not in _pick:
                return nominal
            return r[_pick[k]]

        spec, _ = _actor_spec(a, draw)
        act = Actor(spec, track_id=0)
        xs, ys = np.empty(n), np.empty(n)
        for k in range(n):
            act.advance(k * dt, dt)
            xs[k], ys[k] = act.x, act.y
        inside = shapely.contains_xy(free, xs, ys)
        if not inside.all():
            k = int(np.argmin(inside))
            p = layout.point_problem(float(xs[k]), float(ys[k]), radius_m=a.sweep_radius_m) or "leaves free space"
            rd.bad(f"{w}.events", f"its scripted motion reaches an invalid place at t = {(k + 1) * dt:.1f} s: {p}")
            return


def _read_route(rd: _Reader, data: Mapping[str, Any], cfg: CartConfig) -> Route | None:
    rt = rd.table(data, "route", "route")
    rd.unknown(rt, ROUTE_KEYS, "route")
    waypoints = rd.points(rt, "waypoints", "route", 2) if rt else ()
    corner = rd.number(rt, "corner_radius_m", "route", default=0.0, minimum=0.0) if rt else None
    if corner is not None and 0.0 < corner < cfg.min_turn_radius_m - 1e-9:
        rd.bad(
            "route.corner_radius_m",
            f"{corner:g} m is tighter than the cart's turning radius ({cfg.min_turn_radius_m:.2f} m)",
        )
    if not (waypoints and corner is not None):
        return None
    try:
        return Route(np.asarray(waypoints, float), corner_radius_m=corner)
    except ValueError as e:
        rd.bad("route.waypoints", str(e))
        return None


def _check_geometry(
    rd: _Reader,
    layout: Layout,
    cart: CartStart | None,
    route: Route | None,
    actors: Sequence[ActorTemplate | None],
    episode_s: float | None,
    cfg: CartConfig,
) -> None:
    if cart is not None:
        _check_cart(rd, layout, cart, cfg)
    if route is not None:
        _check_cart_route(rd, layout, route, cfg)
    if episode_s is None:
        return
    for i, a in enumerate(actors):
        if a is not None:
            n_before = len(rd.problems)
            _check_actor(rd, layout, a, f"actors[{i}]", episode_s)
            if len(rd.problems) == n_before:  # its motion is only simulated once its script is sound
                _check_actor_motion(rd, layout, a, f"actors[{i}]", episode_s)


# ---------------------------------------------------------------------- public API
def parse(
    data: Mapping[str, Any],
    source: str = "<scenario>",
    cart_config: CartConfig | None = None,
    layout: Layout | None = None,
) -> Scenario:
    """A :class:`Scenario` from parsed TOML data; raises :class:`ScenarioError` listing every problem.

    ``layout``: a ready layout to stage the file on (its own ``[layout]`` table must then be absent).
    A ``[layout]`` table with ``generator = { seed = 7, ... }`` (a seed and any
    :class:`~greenspray_env.procedural.LayoutSpec` fields) draws the layout with
    :func:`~greenspray_env.procedural.generate_layout` and places the file's situation on it with
    its template (:mod:`scenarios.templates`, picked by the file's ``criteria``).
    """
    cfg = cart_config or CartConfig()
    generated = _generated_layout(data, source, cfg) if layout is None else None
    if generated is not None:
        from scenarios.templates import TemplateError, place

        try:
            return place(data, generated, source=source, cart_config=cfg)
        except TemplateError as e:
            raise ScenarioError(source, [f"layout.generator: {e}"]) from e
    if layout is not None and "layout" in data:
        raise ScenarioError(source, ["layout: the file has its own [layout] table; give a layout or the table"])
    problems: list[str] = []
    rd = _Reader(problems)
    rd.unknown(data, TOP_KEYS, "")
    name = rd.string(data, "name", "")
    title = rd.string(data, "title", "", default="")
    section = rd.string(data, "paper_section", "", default="")
    description = rd.string(data, "description", "", default="")
    criteria = rd.string(data, "criteria", "")
    if criteria is not None:
        from scenarios.criteria import CRITERIA

        if criteria not in CRITERIA:
            rd.bad("criteria", f"unknown criteria {criteria!r} (valid: {', '.join(sorted(CRITERIA))})")
    task = rd.string(data, "task", "", default="goal")
    if task is not None and task not in TASKS:
        rd.bad("task", f"must be one of {', '.join(TASKS)}, got {task!r}")
    episode_s = rd.number(data, "episode_length_s", "", positive=True)
    if layout is None:
        layout, overrides = _read_layout(rd, data)
    else:
        overrides = {}
    cart = _read_cart(rd, data)
    route = _read_route(rd, data, cfg)
    raw = data.get("actors", [])
    if not isinstance(raw, list):
        rd.bad("actors", f"must be an array of tables ([[actors]]), got {type(raw).__name__}")
        raw = []
    actors = [_read_actor(rd, a, f"actors[{i}]") for i, a in enumerate(raw)]
    names = [a.name for a in actors if a is not None]
    for n in sorted({n for n in names if names.count(n) > 1}):
        rd.bad("actors", f"the name {n!r} is used more than once")
    if layout is not None:
        _check_geometry(rd, layout, cart, route, actors, episode_s, cfg)
    if problems:
        raise ScenarioError(source, problems)
    assert name is not None and criteria is not None and episode_s is not None and layout is not None
    assert route is not None and cart is not None
    return Scenario(
        name=name,
        title=title or name,
        paper_section=section or "",
        description=description or "",
        criteria=criteria,
        episode_length_s=episode_s,
        layout=layout,
        route=route,
        cart=cart,
        actors=tuple(a for a in actors if a is not None),
        source=source,
        layout_overrides=MappingProxyType(overrides),
        task=task or "goal",
    )


def _generated_layout(data: Mapping[str, Any], source: str, cfg: CartConfig) -> Layout | None:
    """The layout a ``[layout] generator = {seed = ..., ...}`` table asks for, or None without one."""
    t = data.get("layout")
    if not isinstance(t, Mapping) or "generator" not in t:
        return None
    from greenspray_env.procedural import LayoutSpecError, generate_layout, spec_from_mapping

    g = t["generator"]
    problems = [f"layout.{k}: not allowed beside layout.generator (the generator draws the whole layout)"
                for k in sorted(set(t) - {"generator"})]
    if not isinstance(g, Mapping):
        raise ScenarioError(source, [f"layout.generator: must be a table {{ seed = 7, ... }}, got {g!r}", *problems])
    seed = g.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        problems.append(f"layout.generator.seed: must be a whole number >= 0, got {seed!r}")
    if problems:
        raise ScenarioError(source, problems)
    try:
        spec = spec_from_mapping({k: v for k, v in g.items() if k != "seed"}, cart=cfg)
        return generate_layout(seed, spec)
    except (LayoutSpecError, TypeError) as e:
        raise ScenarioError(source, [f"layout.generator: {p}" for p in getattr(e, "problems", [str(e)])]) from e


def _data_dir():
    return resources.files("scenarios") / "data"


def available() -> list[str]:
    """The bundled scenario names, sorted."""
    return sorted(p.name[: -len(".toml")] for p in _data_dir().iterdir() if p.name.endswith(".toml"))


def load(name_or_path: str | Path, cart_config: CartConfig | None = None) -> Scenario:
    """A bundled scenario by name (``"oncoming"``) or a scenario file by path."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    text_name = str(name_or_path)
    if "@" in text_name and not text_name.endswith(".toml"):  # "oncoming@test:12": a template on a generated layout
        from scenarios.procedural import load_placed

        return load_placed(text_name)
    bundled = _data_dir() / f"{text_name}.toml"
    if not text_name.endswith(".toml") and "/" not in text_name and bundled.is_file():
        source, raw = f"{text_name}.toml (bundled)", bundled.read_bytes()
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise FileNotFoundError(
                f"no scenario named {text_name!r} and no such file; bundled: {', '.join(available())}"
            )
        source, raw = str(path), path.read_bytes()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ScenarioError(source, [f"not valid TOML: {e}"]) from e
    return parse(data, source=source, cart_config=cart_config)
