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

import functools
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import shapely
import shapely.affinity

from greenspray_env.actors import ACTOR_KINDS, EVENT_ACTIONS, Actor, ActorEvent, ActorSpec, start_body_problem
from greenspray_env.cart import CartConfig
from greenspray_env.env import EpisodeSource, EpisodeSpec
from greenspray_env.geometry import rect_corners
from greenspray_env.layout import TOLERANCE_M, Box, Layout, LayoutError, build_layout
from greenspray_env.limits import LIMITS, Limits
from greenspray_env.route import Route, corner_arcs

TASKS = ("goal", "coverage")
CONTROL_HZ = 10.0  # the env's default control rate: max_episode_steps = episode_length_s * 10
Range = tuple[float, float]


class FrozenMapping(Mapping):
    """A read-only mapping that pickles and deep-copies (``types.MappingProxyType`` does neither, and
    a scenario env must: SB3's subprocess envs and ``copy.deepcopy`` both need it)."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, Any] | None = None) -> None:
        self._data = dict(data or {})

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"FrozenMapping({self._data!r})"

    def __reduce__(self):
        return (FrozenMapping, (self._data,))


class ScenarioError(ValueError):
    """A scenario file that cannot be used; ``problems`` lists every ``field: problem`` found."""

    def __init__(self, source: str, problems: Sequence[str]) -> None:
        self.source = source
        self.problems = list(problems)
        super().__init__(f"invalid scenario file {source}:\n  - " + "\n  - ".join(self.problems))

    def __reduce__(self):  # picklable: a worker process hands it back to the sweep that ran it
        return (type(self), (self.source, self.problems))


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
    layout_overrides: Mapping[str, Any] = field(default_factory=FrozenMapping)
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
        meta = FrozenMapping(
            {
                "scenario": self.name,
                "criteria": self.criteria,
                "task": self.task,
                "paper_section": self.paper_section,
                "episode_length_s": self.episode_length_s,
                "draws": FrozenMapping(drawn),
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


def _finite(v: float | int) -> float | None:
    """``float(v)`` when it is finite (TOML integers may be too large for a float), else None."""
    try:
        f = float(v)
    except OverflowError:
        return None
    return f if math.isfinite(f) else None


def _short(v: Any, n: int = 80) -> str:
    """``repr(v)`` cut to ``n`` characters, so a huge value keeps the message one readable line."""
    r = repr(v)
    return r if len(r) <= n else r[: n - 4] + " ..."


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
        maximum: float | None = None,
        why: str = "",
    ) -> float | None:
        """A finite number; ``maximum`` (and ``why``, the reason for it) bounds it from above."""
        v = data.get(key, _MISSING)
        name = f"{where}.{key}" if where else key
        if v is _MISSING:
            if default is _MISSING:
                self.bad(name, "missing field")
                return None
            return default
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.bad(name, f"must be a number, got {type(v).__name__} {_short(v)}")
            return None
        v = _finite(v)
        if v is None:
            self.bad(name, f"must be finite, got {_short(data[key])}")
            return None
        if positive and not v > 0:
            self.bad(name, f"must be > 0, got {v:g}")
            return None
        if minimum is not None and v < minimum:
            what = "negative speeds are not allowed" if "speed" in key else f"must be >= {minimum:g}"
            self.bad(name, f"{what}, got {v:g}")
            return None
        if maximum is not None and v > maximum:
            self.bad(name, f"must be <= {maximum:g}{' (' + why + ')' if why else ''}, got {v:g}")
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
        self,
        data: Mapping[str, Any],
        key: str,
        where: str,
        contains: float | None,
        minimum: float | None = None,
        maximum: float | None = None,
        why: str = "",
        of: str = "",
    ) -> Range | None:
        """A range ``[low, high]`` that contains the nominal value ``contains`` (``of`` names the
        field that gives it, for the message)."""
        v = data.get(key, _MISSING)
        if v is _MISSING:
            return None
        name = f"{where}.{key}"
        numbers = isinstance(v, list) and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
        if not (numbers and len(v) == 2):
            self.bad(name, f"must be a range [low, high] of two numbers, got {_short(v)}")
            return None
        lo, hi = _finite(v[0]), _finite(v[1])
        if lo is None or hi is None or lo > hi:
            self.bad(name, f"must be [low, high] of finite numbers with low <= high, got {_short(v)}")
            return None
        if minimum is not None and lo < minimum:
            what = "negative speeds are not allowed" if "speed" in key else f"must be >= {minimum:g}"
            self.bad(name, f"{what}, got low = {lo:g}")
            return None
        if maximum is not None and hi > maximum:
            self.bad(name, f"must be <= {maximum:g}{' (' + why + ')' if why else ''}, got high = {hi:g}")
            return None
        if contains is not None and not lo - 1e-12 <= contains <= hi + 1e-12:
            whose = f" of {of}" if of else ""
            self.bad(name, f"[{lo:g}, {hi:g}] does not contain the nominal value {contains:g}{whose}")
            return None
        return (lo, hi)

    def points(
        self,
        data: Mapping[str, Any],
        key: str,
        where: str,
        min_len: int,
        max_len: int,
        bounds: tuple[float, float] | None = None,
    ) -> tuple[tuple[float, float], ...]:
        """Waypoints ``[[x_m, y_m], ...]``; with ``bounds`` (the hall's length and width) each inside it."""
        v = data.get(key, _MISSING)
        name = f"{where}.{key}"
        if v is _MISSING:
            self.bad(name, "missing field")
            return ()
        if isinstance(v, list) and len(v) > max_len:
            self.bad(name, f"{len(v)} waypoints, at most {max_len} (greenspray_env.limits)")
            return ()
        ok = isinstance(v, list) and all(
            isinstance(p, list)
            and len(p) == 2
            and all(isinstance(c, int | float) and not isinstance(c, bool) and _finite(c) is not None for c in p)
            for p in v
        )
        if not ok:
            self.bad(name, f"must be a list of [x_m, y_m] pairs of finite numbers, got {_short(v)}")
            return ()
        if len(v) < min_len:
            self.bad(name, f"needs at least {min_len} waypoint(s), got {len(v)}")
            return ()
        pts = tuple((float(p[0]), float(p[1])) for p in v)
        if bounds is not None:
            for i, (x, y) in enumerate(pts):
                if not (0.0 <= x <= bounds[0] and 0.0 <= y <= bounds[1]):
                    hall = f"0..{bounds[0]:g} x 0..{bounds[1]:g} m"
                    self.bad(name, f"[{i}] = ({x:g}, {y:g}) is outside the hall ({hall}): it runs through a wall")
                    return ()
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


_HALL_WHY = "no hall side is longer; greenspray_env.limits"


def _read_clutter(rd: _Reader, t: Mapping[str, Any], lim: Limits) -> list[Box]:
    side = lim.max_hall_side_m
    clutter: list[Box] = []
    raw = t.get("clutter", [])
    if not isinstance(raw, list):
        rd.bad("layout.clutter", f"must be an array of tables ([[layout.clutter]]), got {type(raw).__name__}")
        raw = []
    if len(raw) > lim.max_clutter:
        rd.bad("layout.clutter", f"{len(raw)} boxes, at most {lim.max_clutter} (greenspray_env.limits)")
        raw = []
    for i, c in enumerate(raw):
        w = f"layout.clutter[{i}]"
        if not isinstance(c, Mapping):
            rd.bad(w, f"must be a table, got {type(c).__name__}")
            continue
        rd.unknown(c, BOX_KEYS, w)
        vals = [
            rd.number(c, "x_m", w, minimum=0.0, maximum=side, why=_HALL_WHY),
            rd.number(c, "y_m", w, minimum=0.0, maximum=side, why=_HALL_WHY),
            rd.number(c, "length_m", w, positive=True, maximum=side, why=_HALL_WHY),
            rd.number(c, "width_m", w, positive=True, maximum=side, why=_HALL_WHY),
            rd.number(c, "heading_deg", w, default=0.0, minimum=-lim.max_heading_deg, maximum=lim.max_heading_deg),
        ]
        name = rd.string(c, "name", w, default=f"clutter{i}")
        if all(v is not None for v in vals) and name is not None:
            x, y, ln, wd, h = vals
            clutter.append(Box(x, y, ln, wd, math.radians(h), name=name))
    return clutter


def _read_layout(rd: _Reader, data: Mapping[str, Any], lim: Limits) -> tuple[Layout | None, dict[str, Any]]:
    n_before = len(rd.problems)
    t = rd.table(data, "layout", "layout", required=False)
    rd.unknown(t, LAYOUT_KEYS, "layout")
    kwargs: dict[str, Any] = {}
    side = lim.max_hall_side_m
    for k in sorted(LAYOUT_NUMBERS & set(t)):
        v = rd.number(t, k, "layout", positive=True, maximum=side, why=_HALL_WHY)
        if v is not None:
            kwargs[k] = v
    if "n_beds" in t:
        n = t["n_beds"]
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= lim.max_beds:
            rd.bad(
                "layout.n_beds", f"must be a whole number in 1..{lim.max_beds} (greenspray_env.limits), got {_short(n)}"
            )
        else:
            kwargs["n_beds"] = n
    if "pillars" in t:
        kwargs["pillars"] = rd.boolean(t, "pillars", "layout", True)
    if "beds_along" in t:
        along = rd.string(t, "beds_along", "layout")
        if along not in ("x", "y"):
            rd.bad("layout.beds_along", f"must be 'x' or 'y', got {_short(along)}")
        else:
            kwargs["beds_along"] = along
    clutter = _read_clutter(rd, t, lim)
    overrides = dict(kwargs)
    if clutter:
        overrides["clutter"] = tuple(clutter)
    if len(rd.problems) > n_before:  # a broken override: no layout to check the rest against
        return None, overrides
    try:
        return build_layout(**overrides), overrides
    except LayoutError as e:
        problems = e.problems
    headland = kwargs.get("headland_width_m")
    depot_m = _depot_length_m()
    if headland is not None and headland < depot_m - TOLERANCE_M and any(p.startswith("depot ") for p in problems):
        # the depot is no key of the file: build_layout centres it in the headland (a trial was told
        # "depot at (0.75, 0.8) is not inside the hall" for headland_width_m = 1.5)
        rd.bad("layout.headland_width_m", f"{headland:g} m is too narrow for the depot, which sits in the headland "
               f"(centred {0.5 * headland:g} m from the end wall, {depot_m:g} m long along the beds: it would reach "
               f"into the wall and the beds); at least {depot_m:g} m")
        problems = [p for p in problems if not p.startswith("depot ")]
    for p in problems:
        where = " (the depot, where the cart parks, is the layout's, not a key of the file: centred in the " \
                "headland on aisle 0)" if p.startswith("depot ") else ""
        rd.bad(_layout_field(p, clutter), p + where)
    return None, overrides


@functools.cache
def _depot_length_m() -> float:
    """How long the depot :func:`~greenspray_env.layout.build_layout` places is along the beds (the
    same for every house it builds: the default house's)."""
    return build_layout().depot.length_m


def _layout_field(problem: str, clutter: Sequence[Box]) -> str:
    """The field a :class:`LayoutError` problem belongs to: the clutter entries it names
    (``layout.clutter[2]``, a trial was told ``layout: bed 'bed3' overlaps clutter 'tray_stack_north'``),
    else ``layout``."""
    hit = [i for i, c in enumerate(clutter) if f"clutter '{c.name}'" in problem]
    return "layout." + "/".join(f"clutter[{i}]" for i in hit) if hit else "layout"


def _read_cart(rd: _Reader, data: Mapping[str, Any], cfg: CartConfig, lim: Limits) -> CartStart | None:
    t = rd.table(data, "cart", "cart")
    if not t and "cart" not in data:
        return None
    rd.unknown(t, CART_KEYS, "cart")
    side, hmax = lim.max_hall_side_m, lim.max_heading_deg
    x = rd.number(t, "start_x_m", "cart", minimum=0.0, maximum=side, why=_HALL_WHY)
    y = rd.number(t, "start_y_m", "cart", minimum=0.0, maximum=side, why=_HALL_WHY)
    h = rd.number(t, "start_heading_deg", "cart", minimum=-hmax, maximum=hmax)
    vmax_kmh = cfg.max_speed_mps * 3.6
    why = f"the cart's top speed, CartConfig.max_speed_mps = {cfg.max_speed_mps:g} m/s"
    v0 = rd.number(t, "start_speed_kmh", "cart", minimum=0.0, maximum=vmax_kmh + 1e-9, why=why)
    vc = rd.number(t, "cruise_speed_kmh", "cart", positive=True, maximum=vmax_kmh + 1e-9, why=why)
    along = rd.range_(t, "start_along_range_m", "cart", 0.0, -side, side, _HALL_WHY)
    across = rd.range_(t, "start_across_range_m", "cart", 0.0, -side, side, _HALL_WHY)
    dh = rd.range_(t, "start_heading_range_deg", "cart", 0.0, -180.0, 180.0)
    if None in (x, y, h, v0, vc):
        return None
    return CartStart(x, y, h, v0, vc, along, across, dh)


def _event_value_bounds(action: str | None, vmax: float, lim: Limits) -> tuple[float | None, float | None, str]:
    """(minimum, maximum, why) of an event's ``value``: a speed, a sideways step (m) or a turn (deg)."""
    if action == "speed":
        return 0.0, vmax, "the fastest such an actor moves; greenspray_env.limits"
    if action == "step_out":
        return -lim.max_step_out_m, lim.max_step_out_m, "greenspray_env.limits"
    if action == "turn_away":
        return -lim.max_turn_deg, lim.max_turn_deg, "greenspray_env.limits"
    return None, None, ""


def _read_event(rd: _Reader, e: Any, w: str, vmax: float, lim: Limits) -> EventTemplate | None:
    if not isinstance(e, Mapping):
        rd.bad(w, f"must be a table, got {type(e).__name__}")
        return None
    rd.unknown(e, EVENT_KEYS, w)
    ep_why = "the longest episode; greenspray_env.limits"
    t = rd.number(e, "time_s", w, minimum=0.0, maximum=lim.max_episode_s, why=ep_why)
    action = rd.string(e, "action", w)
    if action is not None and action not in EVENT_ACTIONS:
        rd.bad(f"{w}.action", f"unknown action {action!r} (valid: {', '.join(EVENT_ACTIONS)})")
        action = None
    lo, hi, why = _event_value_bounds(action, vmax, lim)
    value = rd.number(e, "value", w, default=0.0, minimum=lo, maximum=hi, why=why)
    side_why = "twice the longest hall side; greenspray_env.limits"
    dist = rd.number(e, "distance_m", w, default=10.0, positive=True, maximum=2 * lim.max_hall_side_m, why=side_why)
    v_why = "the fastest such an actor moves; greenspray_env.limits"
    speed = rd.number(e, "speed_mps", w, default=None, minimum=0.0, maximum=vmax, why=v_why)
    tr = rd.range_(e, "time_range_s", w, t, 0.0, lim.max_episode_s, ep_why, of=f"{w}.time_s")
    vr = rd.range_(e, "value_range", w, value, lo, hi, why, of=f"{w}.value")
    if None in (t, action, value, dist):
        return None
    return EventTemplate(t, action, value, dist, speed, tr, vr)


def _read_actor(rd: _Reader, a: Any, w: str, lim: Limits) -> ActorTemplate | None:
    if not isinstance(a, Mapping):
        rd.bad(w, f"must be a table, got {type(a).__name__}")
        return None
    rd.unknown(a, ACTOR_KEYS, w)
    name = rd.string(a, "name", w)
    kind = rd.string(a, "kind", w)
    if kind is not None and kind not in ACTOR_KINDS:
        rd.bad(f"{w}.kind", f"must be one of {', '.join(ACTOR_KINDS)}, got {_short(kind)}")
        kind = None
    route = rd.points(a, "route", w, 1, lim.max_actor_waypoints)  # in the hall: _check_actor
    vmax = lim.max_speed_mps(kind or "person")
    v_why = f"the fastest a{'n AGV' if kind == 'agv' else ' person'} moves here; greenspray_env.limits"
    speed = rd.number(a, "speed_mps", w, minimum=0.0, maximum=vmax, why=v_why)
    ep_why = "the longest episode; greenspray_env.limits"
    t0 = rd.number(a, "start_time_s", w, default=0.0, minimum=0.0, maximum=lim.max_episode_s, why=ep_why)
    size_why = "greenspray_env.limits"
    r_lo, r_hi = lim.person_radius_m if kind == "person" else (lim.min_size_m, lim.max_hall_side_m)
    l_lo, l_hi = lim.agv_length_m if kind == "agv" else (lim.min_size_m, lim.max_hall_side_m)
    w_lo, w_hi = lim.agv_width_m if kind == "agv" else (lim.min_size_m, lim.max_hall_side_m)
    radius = rd.number(a, "radius_m", w, default=0.3, minimum=r_lo, maximum=r_hi, why=size_why)
    length = rd.number(a, "length_m", w, default=1.0, minimum=l_lo, maximum=l_hi, why=size_why)
    width = rd.number(a, "width_m", w, default=0.7, minimum=w_lo, maximum=w_hi, why=size_why)
    accel = rd.number(a, "accel_mps2", w, default=1.0, positive=True, maximum=lim.max_actor_accel_mps2, why=size_why)
    who = f" ({_short(name)})" if name is not None else ""
    # the range draws every episode's speed; the nominal must lie in it (it is Scenario.nominal()'s)
    sr = rd.range_(a, "speed_range_mps", w, speed, 0.0, vmax, v_why, of=f"{w}.speed_mps{who}")
    tr = rd.range_(a, "start_time_range_s", w, t0, 0.0, lim.max_episode_s, ep_why, of=f"{w}.start_time_s{who}")
    side = lim.max_hall_side_m
    ox = rd.range_(a, "offset_x_range_m", w, 0.0, -side, side, _HALL_WHY)
    oy = rd.range_(a, "offset_y_range_m", w, 0.0, -side, side, _HALL_WHY)
    raw = a.get("events", [])
    if not isinstance(raw, list):
        rd.bad(f"{w}.events", f"must be an array of tables ([[actors.events]]), got {type(raw).__name__}")
        raw = []
    if len(raw) > lim.max_events:
        rd.bad(f"{w}.events", f"{len(raw)} events, at most {lim.max_events} (greenspray_env.limits)")
        raw = []
    events = [_read_event(rd, e, f"{w}.events[{i}]", vmax, lim) for i, e in enumerate(raw)]
    if None in (name, kind, speed, t0, radius, length, width, accel) or not route or None in events:
        return None
    return ActorTemplate(
        name,
        kind,
        route,
        speed,
        t0,
        tuple(events),
        radius,
        length,
        width,
        accel,
        sr,
        tr,
        ox,
        oy,  # type: ignore[arg-type]
    )


# ---------------------------------------------------------------------- checks that need geometry
def _corners(r: Range | None) -> tuple[float, ...]:
    return (0.0,) if r is None else (r[0], r[1])


class _Scene:
    """The layout's static geometry built once per file: the hall, the obstacles in an STRtree (so a
    check costs O(log n) per shape, not one shapely call per obstacle) and free space per radius."""

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        self.hall = layout.hall_polygon()
        shapely.prepare(self.hall)
        self.obstacles = layout.obstacles()
        self.tree = shapely.STRtree([b.polygon() for _, b in self.obstacles])
        self._free: dict[float, Any] = {}

    def hits(self, geom) -> list[tuple[str, Box]]:
        """The obstacles ``geom`` touches, in the layout's order."""
        return [self.obstacles[i] for i in sorted(self.tree.query(geom, predicate="intersects").tolist())]

    def disc_problem(self, x: float, y: float, r: float) -> str | None:
        """:meth:`Layout.point_problem`'s answer, through the tree."""
        disc = shapely.Point(x, y).buffer(r) if r > 0 else shapely.Point(x, y)
        lay = self.layout
        if not lay.in_hall(disc):
            return f"({x:.2f}, {y:.2f}) is outside the hall (0..{lay.hall_length_m} x 0..{lay.hall_width_m} m)"
        hit = self.hits(disc)
        return f"({x:.2f}, {y:.2f}) is inside {hit[0][0]} '{hit[0][1].name}'" if hit else None

    def free(self, r: float):
        """Free space shrunk by ``r`` (where the centre of a disc of radius ``r`` may be), prepared."""
        if r not in self._free:
            f = self.layout.free_space().buffer(-(r - 1e-6))
            shapely.prepare(f)
            self._free[r] = f
        return self._free[r]


def _cart_starts(c: CartStart) -> list[tuple[float, float, float]]:
    """The cart's start pose at every corner of its start ranges."""
    return [
        _start_pose(c, along, across, dh)
        for along in _corners(c.along_range_m)
        for across in _corners(c.across_range_m)
        for dh in _corners(c.heading_range_deg)
    ]


def _cart_footprint(cfg: CartConfig, x: float, y: float, h: float):
    return shapely.Polygon(rect_corners(x, y, h, cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m))


def _check_cart(rd: _Reader, scene: _Scene, c: CartStart, cfg: CartConfig) -> None:
    seen: set[str] = set()
    for x, y, h in _cart_starts(c):
        fp = _cart_footprint(cfg, x, y, h)
        msgs = []
        if not scene.layout.in_hall(fp):
            msgs.append("puts the cart's footprint outside the hall")
        msgs += [f"puts the cart inside {k} '{b.name}'" for k, b in scene.hits(fp)]
        for m in msgs:
            if m not in seen:
                seen.add(m)
                rd.bad(
                    "cart.start_x_m/start_y_m",
                    f"the start ({x:.2f}, {y:.2f}, {math.degrees(h):.0f} deg, at the ends of the start ranges) {m}",
                )


def _check_cart_route(rd: _Reader, scene: _Scene, route: Route, cfg: CartConfig) -> None:
    """The route's corridor (half the cart's width either side) must stay in free space."""
    half_w = 0.5 * cfg.width_m
    corridor = shapely.LineString(route.xy).buffer(half_w - 1e-6)
    if not scene.layout.in_hall(corridor):
        rd.bad("route.waypoints", f"the route's corridor ({half_w:.3f} m either side) runs through a wall")
    for kind, b in scene.hits(corridor):
        rd.bad("route.waypoints", f"the route runs through {kind} '{b.name}' (corridor {half_w:.3f} m either side)")


def route_bodies(route: Route, cfg: CartConfig) -> np.ndarray:
    """The cart's rectangle at every sample of ``route`` (rear axle on it, heading along it), as an
    array of shapely polygons."""
    xy = route.xy
    d = np.diff(xy, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    h = np.r_[h, h[-1]]
    c, s_ = np.cos(h)[:, None], np.sin(h)[:, None]
    rb, fr, hw = cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m
    la = np.array([-rb, fr, fr, -rb])
    lc = np.array([-hw, -hw, hw, hw])
    return shapely.polygons(np.stack([xy[:, :1] + c * la - s_ * lc, xy[:, 1:] + s_ * la + c * lc], axis=-1))


def _check_cart_body_along(rd: _Reader, scene: _Scene, route: Route, cfg: CartConfig) -> None:
    """The cart's body can follow the route: its rectangle at every sample (rear axle on the
    route, heading along it) stays in the hall and off every obstacle. The corridor check above
    misses the body's overhangs swinging out at a corner (a crate at an aisle mouth, a trolley
    beside a U-turn)."""
    xy = route.xy
    bodies = route_bodies(route, cfg)
    s_m = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    seen: dict[str, int] = {}
    ip, io = scene.tree.query(bodies, predicate="intersects")
    for i, j in sorted(zip(ip.tolist(), io.tolist(), strict=True)):
        kind, b = scene.obstacles[j]
        seen.setdefault(f"{kind} '{b.name}'", i)
    e = TOLERANCE_M
    hall = shapely.box(-e, -e, scene.layout.hall_length_m + e, scene.layout.hall_width_m + e)
    out = np.flatnonzero(~shapely.covers(hall, bodies))
    if len(out):
        seen.setdefault("the hall's wall", int(out[0]))
    k = np.abs(np.asarray(route.curvature_per_m, dtype=float))
    for what, i in sorted(seen.items(), key=lambda t: t[1]):
        # (a trial: "swing out at a corner" was said on straight stretches too)
        turning = k[max(0, i - 20):i + 21].max() > 1e-3 if len(k) == len(xy) else True
        why = "its overhangs swing out at a corner" if turning else "on a straight stretch"
        rd.bad("route.waypoints", f"the cart's body following the route meets {what} at ({xy[i, 0]:.2f}, "
               f"{xy[i, 1]:.2f}), {s_m[i]:.1f} m along it ({why}): route the cart farther from it")


def _check_cart_goal(rd: _Reader, scene: _Scene, route: Route, cfg: CartConfig) -> None:
    """The cart can stand at the route's end: its whole body there (rear axle on the last
    waypoint, heading along the last leg, the front bumper beyond it) in the hall and clear."""
    xy = route.xy
    d = xy[-1] - xy[-2]
    x, y, h = float(xy[-1, 0]), float(xy[-1, 1]), math.atan2(float(d[1]), float(d[0]))
    fp = _cart_footprint(cfg, x, y, h)
    msgs = [] if scene.layout.in_hall(fp) else ["the hall's wall"]
    msgs += [f"{k} '{b.name}'" for k, b in scene.hits(fp)]
    for m in msgs:
        rd.bad("route.waypoints", f"the route ends at ({x:.2f}, {y:.2f}), heading {math.degrees(h):.0f} deg, where "
               f"the cart's body (front bumper {cfg.front_from_rear_axle_m:.3f} m beyond the rear axle) runs into "
               f"{m}: end the route farther from it")


def _check_cart_on_route(rd: _Reader, c: CartStart, route: Route, lim: Limits) -> None:
    """The cart starts on its task: its rear axle near the route at every end of its start ranges."""
    line = shapely.LineString(route.xy)
    worst = max(_cart_starts(c), key=lambda p: line.distance(shapely.Point(p[0], p[1])))
    d = line.distance(shapely.Point(worst[0], worst[1]))
    if d > lim.max_start_offset_m:
        rd.bad(
            "cart.start_x_m/start_y_m",
            f"the start ({worst[0]:.2f}, {worst[1]:.2f}) is {d:.2f} m from the route; the cart must start within "
            f"{lim.max_start_offset_m:g} m of it (rear axle, at every end of the start ranges; greenspray_env.limits)",
        )


def _actor_start_region(a: ActorTemplate):
    """Everything the actor's footprint covers at t = 0 over its offset ranges (it stands at route[0],
    an AGV facing its first leg, as :class:`~greenspray_env.actors.Actor` puts it)."""
    x0, y0 = a.route[0]
    if a.kind == "person":
        shape = shapely.Point(x0, y0).buffer(a.radius_m)
    else:
        h = math.atan2(a.route[1][1] - y0, a.route[1][0] - x0) if len(a.route) > 1 else 0.0
        shape = shapely.Polygon(rect_corners(x0, y0, h, 0.5 * a.length_m, 0.5 * a.length_m, 0.5 * a.width_m))
    ox, oy = a.offset_x_range_m or (0.0, 0.0), a.offset_y_range_m or (0.0, 0.0)
    if ox == (0.0, 0.0) and oy == (0.0, 0.0):
        return shape
    # the footprint swept over the offset rectangle: the hull of its four corner copies (it is convex)
    moved = [shapely.affinity.translate(shape, dx, dy) for dx in ox for dy in oy]
    return shapely.MultiPolygon(moved).convex_hull


def _check_start_overlaps(
    rd: _Reader, cart: CartStart | None, actors: Sequence[ActorTemplate | None], cfg: CartConfig
) -> None:
    """Nothing overlaps the cart or each other at t = 0, wherever the start ranges put them."""
    regions = [(i, a, _actor_start_region(a)) for i, a in enumerate(actors) if a is not None]
    if cart is not None:
        starts = _cart_starts(cart)
        fps = [_cart_footprint(cfg, *p) for p in starts]
        # small heading ranges bulge the swept footprint a little past the hull of its corner poses
        cart_region = shapely.MultiPolygon(fps).convex_hull.buffer(0.01) if len(fps) > 1 else fps[0]
        for i, a, reg in regions:
            if reg.intersects(cart_region):
                rd.bad(
                    f"actors[{i}].route[0]",
                    f"'{a.name}' stands on the cart's start footprint at t = 0 (somewhere in its offset ranges "
                    "and the cart's start ranges): a contact before the first step",
                )
    tree = shapely.STRtree([r for _, _, r in regions])
    for k, (i, a, reg) in enumerate(regions):
        for m in sorted(tree.query(reg, predicate="intersects").tolist()):
            if m < k:
                j, b, _ = regions[m]
                rd.bad(
                    f"actors[{i}].route[0]",
                    f"'{a.name}' overlaps actors[{j}] '{b.name}' at t = 0 (somewhere in their offset ranges)",
                )


def _check_actor(rd: _Reader, scene: _Scene, a: ActorTemplate, w: str, episode_s: float) -> None:
    offsets = [(dx, dy) for dx in _corners(a.offset_x_range_m) for dy in _corners(a.offset_y_range_m)]
    for dx, dy in offsets:
        x, y = a.route[0][0] + dx, a.route[0][1] + dy
        p = start_body_problem(scene.layout, scene.hits, a, x, y)
        if p:
            rd.bad(f"{w}.route[0]", f"the actor starts at an invalid place (offset {dx:+.2f}, {dy:+.2f} m): {p}")
            break
    r = a.sweep_radius_m
    for i in range(1, len(a.route)):
        pts = [(x + dx, y + dy) for dx, dy in offsets for x, y in (a.route[i - 1], a.route[i])]
        swept = shapely.MultiPoint(pts).convex_hull.buffer(r)
        where = f"{w}.route[{i}]"
        if not scene.layout.in_hall(swept):
            rd.bad(where, f"the leg {a.route[i - 1]} -> {a.route[i]} runs through a wall (swept {r:.2f} m either side)")
        for kind, b in scene.hits(swept):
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


class _Budget:
    """How many actor control steps the motion check may still simulate (``Limits.max_script_check_steps``)."""

    def __init__(self, steps: int) -> None:
        self.total = self.left = steps


def _check_actor_motion(
    rd: _Reader, scene: _Scene, a: ActorTemplate, w: str, episode_s: float, budget: _Budget
) -> bool:
    """Simulate the actor with its nominal draw and with every range at each end: it must stay in
    free space (catches a step-out or turn into a bed or a wall). False when the budget ran out."""
    free = scene.free(a.sweep_radius_m)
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
        xs, ys = [], []
        for k in range(n):
            if budget.left <= 0:
                rd.bad(
                    f"{w}.events",
                    f"checking the actors' scripted motion at the ends of their ranges needs more than the "
                    f"{budget.total:,} simulated steps a file may use (greenspray_env.limits): fewer actors or "
                    "randomised ranges, or a shorter episode_length_s",
                )
                return False
            budget.left -= 1
            act.advance(k * dt, dt)
            xs.append(act.x)
            ys.append(act.y)
            if act.at_rest_for_good:  # it stands where it is until the episode ends
                break
        inside = shapely.contains_xy(free, np.asarray(xs), np.asarray(ys))
        if not inside.all():
            k = int(np.argmin(inside))
            p = scene.disc_problem(xs[k], ys[k], a.sweep_radius_m) or "leaves free space"
            rd.bad(f"{w}.events", f"its scripted motion reaches an invalid place at t = {(k + 1) * dt:.1f} s: {p}")
            return True
    return True


def _read_route(
    rd: _Reader, data: Mapping[str, Any], cfg: CartConfig, lim: Limits, bounds: tuple[float, float] | None
) -> Route | None:
    if not isinstance(data.get("route"), Mapping):
        rd.table(data, "route", "route")  # says what is wrong with it
        return None
    rt = data["route"]
    rd.unknown(rt, ROUTE_KEYS, "route")
    side = lim.max_hall_side_m
    waypoints = rd.points(rt, "waypoints", "route", 2, lim.max_route_waypoints, bounds or (side, side))
    why = "greenspray_env.limits"
    corner = rd.number(
        rt, "corner_radius_m", "route", default=0.0, minimum=0.0, maximum=lim.max_corner_radius_m, why=why
    )
    if corner is not None and 0.0 < corner < cfg.min_turn_radius_m - 1e-9:
        rd.bad(
            "route.corner_radius_m",
            f"{corner:g} m is tighter than the cart's turning radius ({cfg.min_turn_radius_m:.2f} m)",
        )
    if not (waypoints and corner is not None):
        return None
    length = sum(math.dist(p, q) for p, q in zip(waypoints, waypoints[1:], strict=False))
    if length > lim.max_route_length_m:
        rd.bad("route.waypoints", f"the route is {length:.0f} m long, at most {lim.max_route_length_m:g} m ({why})")
        return None
    try:
        route = Route(np.asarray(waypoints, float), corner_radius_m=corner)
    except ValueError as e:
        rd.bad("route.waypoints", str(e))
        return None
    sharp = _sharp_corners(waypoints) if corner == 0.0 else []
    if sharp:
        (x, y), turn = max(sharp, key=lambda c: c[1])
        more = f" (and {len(sharp) - 1} more corner{'s' if len(sharp) > 2 else ''})" if len(sharp) > 1 else ""
        given = "corner_radius_m = 0" if "corner_radius_m" in rt else "corner_radius_m not given (0)"
        rd.bad("route.corner_radius_m", f"{given} leaves the route's corners sharp, but it turns {turn:.0f} deg at "
               f"({x:g}, {y:g}){more}, more than the {SHARP_TURN_DEG:g} deg a sharp corner may turn (the cart turns no "
               f"tighter than its {cfg.min_turn_radius_m:.2f} m turning radius): give corner_radius_m >= "
               f"{cfg.min_turn_radius_m:.2f} to round them")
    for (x, y), r, legs in _shrunk_corners(waypoints, corner, cfg.min_turn_radius_m):
        rd.bad("route.waypoints", f"the corner at ({x:g}, {y:g}) gets a {r:.2f} m arc, tighter than the cart's "
               f"turning radius ({cfg.min_turn_radius_m:.2f} m): its legs ({legs[0]:.2f} m, {legs[1]:.2f} m) leave "
               f"room for only half of each to the {corner:g} m fillet (move the waypoints apart)")
    return route


#: the largest turn (degrees) a route may make at a sharp corner (``corner_radius_m = 0``, ours): the
#: cart's tightest arc (1.13 m radius) through a 5 deg corner stays within 1 mm of it and takes 5 cm
#: of each leg; a sharper corner is a real one, which the cart overshoots (a trial: a 90 deg corner
#: at 0 was accepted where 0.5 m is refused, and the blind policy ran into a bed)
SHARP_TURN_DEG = 5.0


def _sharp_corners(waypoints) -> list[tuple[tuple[float, float], float]]:
    """The interior waypoints where the route turns by more than :data:`SHARP_TURN_DEG`: (waypoint, turn deg)."""
    wp = np.asarray(waypoints, float)
    out = []
    for arc in corner_arcs(wp, 1.0):  # its turn angles (the radius does not change them)
        if arc is not None and math.degrees(abs(arc[1])) > SHARP_TURN_DEG + 1e-9:
            i = arc[0]
            out.append(((float(wp[i][0]), float(wp[i][1])), math.degrees(abs(arc[1]))))
    return out


def _shrunk_corners(waypoints, corner: float, min_radius: float) -> list[tuple[tuple[float, float], float, tuple]]:
    """The corners whose fillet (:func:`greenspray_env.route.corner_arcs`) comes out below
    ``min_radius``: corners close together get tighter arcs than ``corner_radius_m`` (ours: a trial's
    route came out with 0.60 m arcs the cart cannot drive, accepted, where ``corner_radius_m = 0.6``
    itself is refused). (waypoint, arc radius, legs)."""
    if not corner > 0:
        return []
    wp = np.asarray(waypoints, float)
    legs = np.hypot(*np.diff(wp, axis=0).T)
    out = []
    for arc in corner_arcs(wp, corner):
        if arc is not None and arc[3] < min_radius - 1e-9:
            i = arc[0]
            out.append(((float(wp[i][0]), float(wp[i][1])), arc[3], (float(legs[i - 1]), float(legs[i]))))
    return out


#: the criteria that pass only where the goal is reached (the route's end, every aisle of a coverage)
GOAL_CRITERIA = ("route", "coverage")


def _check_time_to_goal(rd: _Reader, criteria: str | None, route: Route | None, cart: CartStart | None,
                        episode_s: float | None) -> None:
    """A task judged on reaching its goal (:data:`GOAL_CRITERIA`) must leave the time to drive its route
    at the cruise speed it asks for (ours; a trial's 2,706 m coverage ran into the 1,800 s limit, and a
    35 m route was given 20 s: every policy failed, on the file's account). Nothing to check where a
    part could not be read (its own problem is named)."""
    if criteria not in GOAL_CRITERIA or route is None or cart is None or episode_s is None:
        return
    v = cart.cruise_speed_kmh / 3.6
    need = float(route.s_m[-1]) / v
    if need > episode_s:
        rd.bad("episode_length_s", f"{episode_s:g} s is too short to reach the goal: the route is "
               f"{float(route.s_m[-1]):.1f} m, {need:.0f} s at the cruise speed of {cart.cruise_speed_kmh:g} km/h "
               "(no policy driving the task as asked can pass)")


def _check_coverage_route(rd: _Reader, criteria: str | None, layout: Layout | None, route: Route | None) -> None:
    """A coverage task asks for the aisles its own route traverses (:func:`scenarios.criteria.route_aisles`,
    the criterion's measure); a route that traverses none leaves nothing to judge."""
    if criteria != "coverage" or layout is None or route is None:
        return
    from scenarios.criteria import route_aisles
    from scenarios.record import CriteriaConfig

    if not route_aisles(layout.aisles, route):
        pct = 100 * CriteriaConfig().aisle_coverage_fraction
        rd.bad("route.waypoints", f"the coverage task's route traverses no aisle (>= {pct:.0f} % of an aisle's "
               "length, inside it): it leaves nothing to cover")


def _check_geometry(
    rd: _Reader,
    layout: Layout,
    cart: CartStart | None,
    route: Route | None,
    actors: Sequence[ActorTemplate | None],
    episode_s: float | None,
    cfg: CartConfig,
    lim: Limits,
) -> None:
    scene = _Scene(layout)
    if cart is not None:
        _check_cart(rd, scene, cart, cfg)
    if route is not None:
        _check_cart_route(rd, scene, route, cfg)
        _check_cart_goal(rd, scene, route, cfg)
        _check_cart_body_along(rd, scene, route, cfg)
        if cart is not None:
            _check_cart_on_route(rd, cart, route, lim)
    _check_start_overlaps(rd, cart, actors, cfg)
    if episode_s is None:
        return
    budget = _Budget(lim.max_script_check_steps)
    for i, a in enumerate(actors):
        if a is not None:
            n_before = len(rd.problems)
            _check_actor(rd, scene, a, f"actors[{i}]", episode_s)
            # its motion is only simulated once its script is sound; the budget is the file's
            if len(rd.problems) == n_before and not _check_actor_motion(
                rd, scene, a, f"actors[{i}]", episode_s, budget
            ):
                return


def _episode_length(rd: _Reader, data: Mapping[str, Any], lim: Limits) -> float | None:
    """``episode_length_s``: positive, within the limits, and at least one control step long."""
    v = rd.number(data, "episode_length_s", "", positive=True, maximum=lim.max_episode_s, why="greenspray_env.limits")
    if v is not None and int(round(v * CONTROL_HZ)) < 1:
        rd.bad("episode_length_s", f"must last at least one control step ({1.0 / CONTROL_HZ:g} s at "
               f"{CONTROL_HZ:g} Hz), got {_short(v)}")
        return None
    return v


# ---------------------------------------------------------------------- public API
def parse(
    data: Mapping[str, Any],
    source: str = "<scenario>",
    cart_config: CartConfig | None = None,
    layout: Layout | None = None,
    limits: Limits | None = None,
) -> Scenario:
    """A :class:`Scenario` from parsed TOML data; raises :class:`ScenarioError` listing every problem.

    ``layout``: a ready layout to stage the file on (its own ``[layout]`` table must then be absent).
    A ``[layout]`` table with ``generator = { seed = 7, ... }`` (a seed and any
    :class:`~greenspray_env.procedural.LayoutSpec` fields) draws the layout with
    :func:`~greenspray_env.procedural.generate_layout` and places the file's situation on it with
    its template (:mod:`scenarios.templates`, picked by the file's ``criteria``). ``limits`` (default
    :data:`greenspray_env.limits.LIMITS`) bounds every size, count, duration and speed, so that any
    file is answered quickly.
    """
    cfg = cart_config or CartConfig()
    lim = limits or LIMITS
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
            rd.bad("criteria", f"unknown criteria {_short(criteria)} (valid: {', '.join(sorted(CRITERIA))})")
            criteria = None
    task = rd.string(data, "task", "", default="goal")
    if task is not None and task not in TASKS:
        rd.bad("task", f"must be one of {', '.join(TASKS)}, got {_short(task)}")
    episode_s = _episode_length(rd, data, lim)
    if layout is None:
        layout, overrides = _read_layout(rd, data, lim)
    else:
        overrides = {}
    bounds = (layout.hall_length_m, layout.hall_width_m) if layout is not None else None
    cart = _read_cart(rd, data, cfg, lim)
    route = _read_route(rd, data, cfg, lim, bounds)
    raw = data.get("actors", [])
    if not isinstance(raw, list):
        rd.bad("actors", f"must be an array of tables ([[actors]]), got {type(raw).__name__}")
        raw = []
    if len(raw) > lim.max_actors:
        rd.bad("actors", f"{len(raw)} actors, at most {lim.max_actors} (greenspray_env.limits)")
        raw = []
    actors = [_read_actor(rd, a, f"actors[{i}]", lim) for i, a in enumerate(raw)]
    names = [a.name for a in actors if a is not None]
    for n in sorted({n for n in names if names.count(n) > 1}):
        rd.bad("actors", f"the name {_short(n)} is used more than once")
    if layout is not None:
        _check_geometry(rd, layout, cart, route, actors, episode_s, cfg, lim)
    _check_time_to_goal(rd, criteria, route, cart, episode_s)
    _check_coverage_route(rd, criteria, layout, route)
    # every missing part has been named above; this only guards the invariant (an assert would vanish
    # under python -O and let a half-read file through)
    for field_name, value in (
        ("name", name),
        ("criteria", criteria),
        ("episode_length_s", episode_s),
        ("layout", layout),
        ("route", route),
        ("cart", cart),
    ):
        if value is None and not problems:
            rd.bad(field_name, "could not be read")
    if problems:
        raise ScenarioError(source, problems)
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
        layout_overrides=FrozenMapping(overrides),
        task=task or "goal",
    )


def _generated_layout(data: Mapping[str, Any], source: str, cfg: CartConfig) -> Layout | None:
    """The layout a ``[layout] generator = {seed = ..., ...}`` table asks for, or None without one."""
    t = data.get("layout")
    if not isinstance(t, Mapping) or "generator" not in t:
        return None
    from greenspray_env.procedural import LayoutSpecError, generate_layout, spec_from_mapping

    g = t["generator"]
    problems = [
        f"layout.{k}: not allowed beside layout.generator (the generator draws the whole layout)"
        for k in sorted(set(t) - {"generator"})
    ]
    if not isinstance(g, Mapping):
        raise ScenarioError(source, [f"layout.generator: must be a table {{ seed = 7, ... }}, got {g!r}", *problems])
    seed = g.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        problems.append(f"layout.generator.seed: must be a whole number >= 0, got {seed!r}")
    try:  # every problem of the table in one answer: the seed's, the other tables', the spec's fields
        spec = spec_from_mapping({k: v for k, v in g.items() if k != "seed"}, cart=cfg)
    except (LayoutSpecError, TypeError) as e:
        problems += [f"layout.generator: {p}" for p in getattr(e, "problems", [str(e)])]
    if problems:
        raise ScenarioError(source, problems)
    try:
        return generate_layout(seed, spec)
    except (LayoutSpecError, TypeError) as e:
        raise ScenarioError(source, [f"layout.generator: {p}" for p in getattr(e, "problems", [str(e)])]) from e


def _data_dir():
    return resources.files("scenarios") / "data"


def available() -> list[str]:
    """The bundled scenario names, sorted."""
    return sorted(p.name[: -len(".toml")] for p in _data_dir().iterdir() if p.name.endswith(".toml"))


def load(name_or_path: str | Path, cart_config: CartConfig | None = None, limits: Limits | None = None) -> Scenario:
    """A bundled scenario by name (``"oncoming"``) or a scenario file by path."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    if not isinstance(name_or_path, str | os.PathLike):
        raise TypeError(f"a scenario is a bundled name ({', '.join(available())}) or the path of a .toml file, "
                        f"got {type(name_or_path).__name__} {name_or_path!r:.60}")
    text_name = str(name_or_path)
    if "@" in text_name and not text_name.endswith(".toml"):  # "oncoming@test:12": a template on a generated layout
        from scenarios.procedural import load_placed

        return load_placed(text_name)
    bundled = _data_dir() / f"{text_name}.toml"
    if not text_name.endswith(".toml") and "/" not in text_name and bundled.is_file():
        source, raw = f"{text_name}.toml (bundled)", bundled.read_bytes()
    else:
        path = Path(name_or_path)
        if path.is_dir():
            raise IsADirectoryError(f"{text_name} is a folder, not a scenario file: give a .toml file's path")
        if not path.is_file():
            raise FileNotFoundError(
                f"no scenario named {text_name!r} and no such file; bundled: {', '.join(available())}"
            )
        source, raw = str(path), path.read_bytes()
    return loads(raw, source, cart_config, limits)


def loads(
    text: str | bytes, source: str = "<string>", cart_config: CartConfig | None = None, limits: Limits | None = None
) -> Scenario:
    """A scenario from the text of a scenario file; ``source`` names it in the error."""
    raw = text.encode("utf-8") if isinstance(text, str) else text
    lim = limits or LIMITS
    if len(raw) > lim.max_file_bytes:
        raise ScenarioError(
            source, [f"file: {len(raw):,} bytes, at most {lim.max_file_bytes:,} (greenspray_env.limits)"]
        )
    try:
        data = tomllib.loads(raw.decode("utf-8-sig"))  # a byte-order mark (Windows editors) is read past
    except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise ScenarioError(source, [f"not valid TOML: {e}"]) from e
    return parse(data, source=source, cart_config=cart_config, limits=limits)
