"""Walking people and AGVs on scripted motions (SPEC.md "Moving actors").

An actor follows a waypoint route at a speed that ramps toward its target at ``accel_mps2``.
Timed events change the script: ``speed`` (new target speed), ``stop``, ``go`` (back to the
nominal speed), ``step_out`` (walk sideways by ``value`` metres, positive to the left of the
direction of travel, then stand) and ``turn_away`` (turn by ``value`` degrees, positive to the
left, and go straight on for ``distance_m``). Motion is a deterministic function of the spec:
randomisation happens when a scenario draws a spec from the env's generator, never here.
Actors are kinematic pymunk bodies, seen by the lidar, the perception list and the contact test.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pymunk

PERSON_COLLISION_TYPE = 11
AGV_COLLISION_TYPE = 12
#: Columns of :func:`actor_table`: kind (0 person, 1 AGV), pose, velocity, footprint.
A_KIND, A_X, A_Y, A_HEADING, A_VX, A_VY, A_RADIUS, A_LENGTH, A_WIDTH = range(9)
EVENT_ACTIONS = ("speed", "stop", "go", "step_out", "turn_away")
ACTOR_KINDS = ("person", "agv")


@dataclass(frozen=True)
class ActorEvent:
    """A timed change of an actor's script (times from the start of the episode)."""

    time_s: float
    action: str
    value: float = 0.0  # speed (m/s) for "speed"; offset (m) for "step_out"; angle (deg) for "turn_away"
    distance_m: float = 10.0  # "turn_away": how far to go after turning
    speed_mps: float | None = None  # speed of a step_out / turn_away manoeuvre (default: nominal)

    def __post_init__(self) -> None:
        if self.action not in EVENT_ACTIONS:
            raise ValueError(f"unknown actor event action {self.action!r}; valid: {', '.join(EVENT_ACTIONS)}")
        if not (math.isfinite(self.time_s) and self.time_s >= 0):
            raise ValueError(f"actor event time_s must be >= 0, got {self.time_s}")
        if self.action == "speed" and not self.value >= 0:
            raise ValueError(f"a 'speed' event needs value >= 0 (m/s), got {self.value}")


@dataclass(frozen=True)
class ActorSpec:
    """A person (disc of ``radius_m``) or an AGV (box ``length_m`` x ``width_m``) and its script."""

    kind: str
    route: tuple[tuple[float, float], ...]
    speed_mps: float
    start_time_s: float = 0.0
    events: tuple[ActorEvent, ...] = ()
    name: str = ""
    radius_m: float = 0.3
    length_m: float = 1.0
    width_m: float = 0.7
    accel_mps2: float = 1.0  # ours: how fast an actor changes speed
    initial_speed_mps: float = 0.0  # already moving at t = 0 (or at its start time), m/s

    def __post_init__(self) -> None:
        problems = []
        if not (math.isfinite(self.initial_speed_mps) and self.initial_speed_mps >= 0):
            problems.append(f"initial_speed_mps must be >= 0, got {self.initial_speed_mps}")
        if self.kind not in ACTOR_KINDS:
            problems.append(f"kind {self.kind!r} is not one of {ACTOR_KINDS}")
        if len(self.route) < 1:
            problems.append("route needs at least one waypoint")
        if not (math.isfinite(self.speed_mps) and self.speed_mps >= 0):
            problems.append(f"speed_mps must be >= 0, got {self.speed_mps}")
        if not self.accel_mps2 > 0:
            problems.append(f"accel_mps2 must be > 0, got {self.accel_mps2}")
        if self.kind == "person" and not self.radius_m > 0:
            problems.append(f"radius_m must be > 0, got {self.radius_m}")
        if self.kind == "agv" and not (self.length_m > 0 and self.width_m > 0):
            problems.append(f"AGV size must be positive, got {self.length_m} x {self.width_m}")
        if problems:
            raise ValueError(f"invalid actor '{self.name}': " + "; ".join(problems))
        object.__setattr__(self, "route", tuple((float(x), float(y)) for x, y in self.route))
        object.__setattr__(self, "events", tuple(sorted(self.events, key=lambda e: e.time_s)))

    @property
    def bounding_radius_m(self) -> float:
        return self.radius_m if self.kind == "person" else 0.5 * math.hypot(self.length_m, self.width_m)



def start_heading(route: Sequence[tuple[float, float]]) -> float:
    """The heading an actor starts with (:class:`Actor`): along its first leg, else 0."""
    return math.atan2(route[1][1] - route[0][1], route[1][0] - route[0][0]) if len(route) > 1 else 0.0


def start_body_problem(layout: Any, hits: Callable[[Any], list], a: Any, x: float, y: float) -> str | None:
    """What is wrong with actor ``a``'s body (an :class:`ActorSpec` or a scenario file's actor: its
    ``kind``, ``route`` and sizes) at (x, y) at its start, or None: its centre in free space, then its
    disc or its box along its first leg (what the simulation places there) in the hall and off every
    obstacle, touching an edge allowed. ``hits(geom)``: the (kind, box) pairs ``geom`` meets. Ours: the
    half-diagonal disc once refused an AGV 0.2 m clear of a bed as "inside" it."""
    import shapely

    p = layout.point_problem(x, y)
    if p:
        return p
    h = start_heading(a.route)
    if a.kind == "person":
        body, what = shapely.Point(x, y).buffer(a.radius_m), "its body"
    else:
        c, s = math.cos(h), math.sin(h)
        hl, hw = 0.5 * a.length_m, 0.5 * a.width_m
        body = shapely.Polygon([(x + c * u - s * v, y + s * u + c * v)
                                for u, v in ((-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw))])  # the pymunk Poly
        what = f"its body ({a.length_m:g} x {a.width_m:g} m, heading {math.degrees(h):.0f} deg)"
    if not layout.in_hall(body):
        return f"({x:.2f}, {y:.2f}): {what} reaches outside the hall"
    hit = hits(body.buffer(-1e-6))
    return f"({x:.2f}, {y:.2f}): {what} overlaps {hit[0][0]} '{hit[0][1].name}'" if hit else None


@dataclass
class Actor:
    """Run-time state of one scripted actor and its kinematic pymunk body."""

    spec: ActorSpec
    track_id: int
    x: float = field(init=False)
    y: float = field(init=False)
    heading: float = field(init=False)
    speed: float = 0.0
    vx: float = 0.0
    vy: float = 0.0

    def __post_init__(self) -> None:
        s = self.spec
        self.x, self.y = s.route[0]
        self._route: list[tuple[float, float]] = list(s.route)
        self._next = 1
        self.heading = start_heading(s.route)
        self._target = s.speed_mps
        self.speed = s.initial_speed_mps
        self._events = list(s.events)
        self._ev = 0
        self.body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.body.position = (self.x, self.y)
        self.body.angle = self.heading
        if s.kind == "person":
            self.shape: pymunk.Shape = pymunk.Circle(self.body, s.radius_m)
            self.shape.collision_type = PERSON_COLLISION_TYPE
        else:
            hl, hw = 0.5 * s.length_m, 0.5 * s.width_m
            self.shape = pymunk.Poly(self.body, [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)])
            self.shape.collision_type = AGV_COLLISION_TYPE

    @property
    def kind(self) -> str:
        return self.spec.kind

    def add_to(self, space: pymunk.Space) -> None:
        space.add(self.body, self.shape)

    @property
    def at_rest_for_good(self) -> bool:
        """Standing at the end of its route with every event applied: it will not move again."""
        return self._ev >= len(self._events) and self._next >= len(self._route) and self.speed == 0.0

    def _apply_event(self, ev: ActorEvent) -> None:
        nominal = self.spec.speed_mps
        if ev.action == "speed":
            self._target = ev.value
        elif ev.action == "stop":
            self._target = 0.0
        elif ev.action == "go":
            self._target = nominal
        else:
            if ev.action == "step_out":
                ang = self.heading + (math.pi / 2 if ev.value >= 0 else -math.pi / 2)
                dist = abs(ev.value)
            else:  # turn_away
                ang = self.heading + math.radians(ev.value)
                dist = ev.distance_m
            goal = (self.x + dist * math.cos(ang), self.y + dist * math.sin(ang))
            self._route = [(self.x, self.y), goal]
            self._next = 1
            self.heading = ang
            self._target = nominal if ev.speed_mps is None else ev.speed_mps
            if self.speed == 0.0 and self._target > 0.0:
                self.speed = 0.0

    def advance(self, t: float, dt: float) -> None:
        """Move the script from time t to t + dt (the world calls it once per control step and
        lets pymunk move the body at the resulting constant velocity through the substeps)."""
        while self._ev < len(self._events) and self._events[self._ev].time_s <= t + 1e-9:
            self._apply_event(self._events[self._ev])
            self._ev += 1
        x0, y0 = self.x, self.y
        if t + 1e-9 >= self.spec.start_time_s:
            dv = self.spec.accel_mps2 * dt
            self.speed += min(max(self._target - self.speed, -dv), dv)
            travel = self.speed * dt
            while travel > 1e-12 and self._next < len(self._route):
                gx, gy = self._route[self._next]
                dx, dy = gx - self.x, gy - self.y
                d = math.hypot(dx, dy)
                if d <= travel:
                    self.x, self.y = gx, gy
                    travel -= d
                    self._next += 1
                else:
                    self.x += dx / d * travel
                    self.y += dy / d * travel
                    travel = 0.0
                if d > 1e-9:
                    self.heading = math.atan2(dy, dx)
            if self._next >= len(self._route):
                self.speed = 0.0
        self.vx, self.vy = (self.x - x0) / dt, (self.y - y0) / dt

    def as_perceived(self) -> dict:
        """The perception entry for this actor (plain data, world frame)."""
        s = self.spec
        is_person = s.kind == "person"
        return {
            "track_id": self.track_id,
            "kind": s.kind,
            "x_m": self.x,
            "y_m": self.y,
            "vx_mps": self.vx,
            "vy_mps": self.vy,
            "heading_rad": self.heading,
            "length_m": 2 * s.radius_m if is_person else s.length_m,
            "width_m": 2 * s.radius_m if is_person else s.width_m,
            "radius_m": s.radius_m if is_person else None,
        }


def make_actors(specs: Sequence[ActorSpec]) -> list[Actor]:
    return [Actor(spec, track_id=i) for i, spec in enumerate(specs)]


def actor_table(actors: Sequence[Actor]) -> np.ndarray:
    """The actors as an (A, 9) float table (columns ``A_*``), the form the compiled sensing and
    safety kernels take. :func:`update_actor_table` refreshes the moving columns in place."""
    tab = np.zeros((len(actors), 9))
    for i, a in enumerate(actors):
        s = a.spec
        tab[i, A_KIND] = 0.0 if s.kind == "person" else 1.0
        tab[i, A_RADIUS], tab[i, A_LENGTH], tab[i, A_WIDTH] = s.radius_m, s.length_m, s.width_m
    update_actor_table(tab, actors)
    return tab


def update_actor_table(tab: np.ndarray, actors: Sequence[Actor]) -> None:
    for i, a in enumerate(actors):
        tab[i, A_X:A_VY + 1] = (a.x, a.y, a.heading, a.vx, a.vy)
