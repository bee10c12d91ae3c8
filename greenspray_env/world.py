"""The pymunk world: static geometry of a layout, the cart, the actors, and contact events.

What does not change between episodes of one layout is built once: the obstacles' corners, the
static edges the lidar and the gaps use and their classes (:func:`static_geometry`, per layout),
and the ``pymunk.Space`` with its static shapes, which the next episode's world takes over from
the last one's (``World(..., previous=...)``), its cart and actors replaced. The cart is a
dynamic body whose velocity the kinematic model sets each substep; actors are kinematic bodies
moved by their scripts; beds, pillars, clutter and walls are static shapes. A contact
begin-callback records each new contact as a :class:`Contact` (what the cart touched, and when)
and disables the collision response, so the kinematic model stays the single source of the
cart's motion. ``step()`` of the env turns the recorded events into termination and reward; the
callback itself decides nothing.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pymunk

from greenspray_env.actors import Actor, actor_table, update_actor_table
from greenspray_env.cart import (
    CART_COLLISION_TYPE,
    SUB_ACCEL,
    SUB_ODOMETER,
    SUB_OMEGA,
    SUB_SPEED,
    SUB_STEER,
    SUB_VX,
    SUB_VY,
    Cart,
)
from greenspray_env.geometry import polygon_segments
from greenspray_env.layout import Layout

STATIC_COLLISION_TYPES = {"wall": 1, "bed": 2, "pillar": 3, "clutter": 4}

# pymunk.Body's property setters, called directly: ``body.velocity = v`` goes through pymunk's
# typing ``__setattr__`` shim first, which costs a microsecond per call at ~20 calls per step
_set_position = pymunk.Body.position.fset
_set_velocity = pymunk.Body.velocity.fset
_set_angle = pymunk.Body.angle.fset
_set_angular_velocity = pymunk.Body.angular_velocity.fset


@dataclass(frozen=True, eq=False)
class StaticGeometry:
    """What a layout's static obstacles and walls are, in the forms the world, the lidar, the gaps
    and the vector env's clearance test take; the same for every episode of the layout."""

    obstacles: tuple[tuple[str, str, tuple[tuple[float, float], ...]], ...]  # (kind, name, 4 corners)
    walls: tuple[tuple[tuple[float, float], tuple[float, float]], ...]
    segments: np.ndarray  # (S, 4) every obstacle edge then every wall, rows x0, y0, x1, y1
    kinds: tuple[str, ...]  # the class of each row of ``segments``
    boxes: np.ndarray  # (B, 4, 2) the obstacles' corners, counter-clockwise

    @cached_property
    def wall_rows(self) -> np.ndarray:
        """The walls as rows x0, y0, x1, y1 (W, 4), read-only."""
        rows = np.array([[*p0, *p1] for p0, p1 in self.walls], dtype=float).reshape(-1, 4)
        rows.setflags(write=False)
        return rows


_GEOMETRY: dict[int, tuple[weakref.ref, StaticGeometry]] = {}


def static_geometry(layout: Layout) -> StaticGeometry:
    """The :class:`StaticGeometry` of ``layout``, computed at its first use and cached while the
    layout object lives (layouts are frozen, so a cached entry never goes stale)."""
    key = id(layout)
    hit = _GEOMETRY.get(key)
    if hit is not None and hit[0]() is layout:
        return hit[1]
    obstacles = tuple((kind, b.name, tuple(b.corners())) for kind, b in layout.obstacles())
    walls = tuple((tuple(p0), tuple(p1)) for p0, p1 in layout.wall_segments())
    segs, kinds = [], []
    for kind, _, corners in obstacles:
        e = polygon_segments(np.asarray(corners, dtype=float))
        segs.append(e)
        kinds += [kind] * len(e)
    for p0, p1 in walls:
        segs.append(np.array([[*p0, *p1]], dtype=float))
        kinds.append("wall")
    segments = np.ascontiguousarray(np.vstack(segs), dtype=float)
    segments.setflags(write=False)
    boxes = np.array([c for _, _, c in obstacles], dtype=float).reshape(-1, 4, 2)
    boxes.setflags(write=False)
    geom = StaticGeometry(obstacles, walls, segments, tuple(kinds), boxes)
    _GEOMETRY[key] = (weakref.ref(layout, lambda _, key=key: _GEOMETRY.pop(key, None)), geom)
    return geom


@dataclass(frozen=True)
class Contact:
    """One contact of the cart: the class of what it touched, its name, and the sim time."""

    kind: str  # "wall" | "bed" | "pillar" | "clutter" | "person" | "agv"
    name: str
    time_s: float


def _drop_handles(objects) -> None:
    """Break the cycle pymunk 7 gives each body and shape (a cffi handle to itself, the C side's user
    data), for objects no longer in any space: reference counting then frees them at once."""
    for o in objects:
        if isinstance(o, pymunk.Shape):
            o._h = None
        else:
            o._data_handle = None


class World:
    """Owns the space and everything in it; advanced by :meth:`step` in fixed substeps."""

    def __init__(self, layout: Layout, cart: Cart, actors: Sequence[Actor], previous: World | None = None) -> None:
        """``previous``: the world of the episode before; when it has the same layout its space
        and static shapes are taken over (its cart and actors are removed from it), which saves
        most of a reset. ``previous`` must not be stepped afterwards."""
        self.layout = layout
        self.cart = cart
        self.actors = list(actors)
        self.time_s = 0.0
        self._substeps = 0
        self.contacts: list[Contact] = []
        self._pending_pose: tuple[float, float, float] | None = None  # the cart's pose not yet given to pymunk
        self.geometry = geom = static_geometry(layout)
        if previous is not None and previous.layout is layout and previous.space is not None:
            self.space = previous.space
            self.space.remove(*previous._moving)
            _drop_handles(previous._moving)  # the last episode's cart and actors: freed now (issue 15)
            previous.space = None
            self._static_labels = previous._static_labels
        else:
            if previous is not None:
                previous.close()
            self.space = pymunk.Space()
            self.space.gravity = (0.0, 0.0)
            self._static_labels = {}
            static = self.space.static_body
            for kind, name, corners in geom.obstacles:
                shape = pymunk.Poly(static, corners)
                shape.collision_type = STATIC_COLLISION_TYPES[kind]
                self.space.add(shape)
                self._static_labels[shape] = (kind, name)
            for i, (p0, p1) in enumerate(geom.walls):
                shape = pymunk.Segment(static, p0, p1, 0.0)
                shape.collision_type = STATIC_COLLISION_TYPES["wall"]
                self.space.add(shape)
                self._static_labels[shape] = ("wall", f"wall{i}")
        self._labels: dict[pymunk.Shape, tuple[str, str]] = dict(self._static_labels)
        cart.add_to(self.space)
        self._moving: list = [cart.body, cart.shape]
        for a in self.actors:
            a.add_to(self.space)
            self._moving += [a.body, a.shape]
            self._labels[a.shape] = (a.kind, a.spec.name or f"{a.kind}{a.track_id}")
        self.space.on_collision(CART_COLLISION_TYPE, None, begin=self._on_begin)
        #: the actors' poses, velocities and footprints as one float table (``actors.A_*``), for
        #: the compiled sensing and safety kernels; refreshed by every step
        self.actor_table = actor_table(self.actors)

    def close(self) -> None:
        """Free the world now: take everything out of the space and break the reference cycles of
        pymunk's objects, so reference counting frees them at the env's next reset instead of the
        cyclic garbage collector some time later (issue 15: 55 MB over 2,000 resets without it).

        pymunk 7 gives each body, shape and collision handler a cffi handle to itself (the C
        side's user data), and a handler keeps its space and its callbacks, here this world's
        bound ``_on_begin``. Once nothing is in the space, no C code reads those handles again.
        The world cannot be stepped afterwards."""
        space = self.space
        if space is None:
            return
        shapes, bodies = list(space.shapes), list(space.bodies)
        space.remove(*shapes, *bodies)
        for handler in space._handlers.values():
            handler._begin = handler._pre_solve = handler._post_solve = handler._separate = None
            handler._userData = None
        space._handlers.clear()
        _drop_handles([*shapes, *bodies, space.static_body])
        self._labels.clear()
        self.space = None

    def _on_begin(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data) -> None:
        a, b = arbiter.shapes
        other = b if a is self.cart.shape else a
        kind, name = self._labels.get(other, ("unknown", "?"))
        self.contacts.append(Contact(kind, name, self._t_end))
        arbiter.process_collision = False

    def step(self, accel_cmd: float, steer_target: float, dt: float, substeps: int = 1,
             stop_on_contact: bool = False) -> None:
        """One control step of ``substeps`` physics substeps of ``dt`` each.

        Actors' scripts advance once per control step; their bodies then move at the resulting
        constant velocity through the substeps, so they sit exactly where the script puts them at
        each control step. The cart's actuators and kinematics advance every substep. With
        ``stop_on_contact`` the step ends at the substep where a new contact begins.
        (:meth:`advance_actors` then :meth:`run_substeps`; the vector env calls the two halves.)
        """
        t0 = self.time_s
        self.advance_actors(substeps * dt)
        self.run_substeps(self.cart.substeps(accel_cmd, steer_target, dt, substeps), dt, t0 + substeps * dt,
                          stop_on_contact)

    def advance_actors(self, span: float) -> None:
        """First half of :meth:`step`: the actors' scripts over the control step, bodies placed."""
        self.place_actors(self.advance_scripts(span))

    def advance_scripts(self, span: float) -> list[tuple[float, float]]:
        """The actors' scripts over the control step; returns where each actor started it."""
        t0 = self.time_s
        starts = []
        for a in self.actors:
            starts.append((a.x, a.y))
            a.advance(t0, span)
        return starts

    def place_actors(self, starts: Sequence[tuple[float, float]]) -> None:
        """Each actor's body at its start of the step, moving at the velocity of its script (what
        pymunk needs before :meth:`run_substeps`)."""
        for a, start in zip(self.actors, starts, strict=True):
            body = a.body
            _set_position(body, start)
            _set_velocity(body, (a.vx, a.vy))
            if a.kind == "agv":
                _set_angle(body, a.heading)

    def run_substeps(self, rows: list[list[float]], dt: float, t_end: float, stop_on_contact: bool) -> None:
        """Second half of :meth:`step`: pymunk through the cart's substep ``rows`` (``Cart.substeps``)."""
        n_contacts = len(self.contacts)
        cart, space, body = self.cart, self.space, self.cart.body
        if self._pending_pose is not None:  # the pose of the coasted steps before this one
            x, y, heading = self._pending_pose
            _set_angle(body, heading)
            _set_position(body, (x, y))
            self._pending_pose = None
        row = rows[0]
        for row in rows:
            _set_velocity(body, (row[SUB_VX], row[SUB_VY]))
            _set_angular_velocity(body, row[SUB_OMEGA])
            self._t_end = (self._substeps + 1) * dt  # contacts found in this step are stamped with its end
            space.step(dt)
            self._substeps += 1
            if stop_on_contact and len(self.contacts) > n_contacts:
                break
        cart.commit(row)
        self.time_s = self._substeps * dt
        if self.time_s < t_end - 1e-9:  # stopped early: actors are where their bodies are
            for a in self.actors:
                p = a.body.position
                a.x, a.y = p.x, p.y
        update_actor_table(self.actor_table, self.actors)

    def coast(self, row: Sequence[float], x: float, y: float, heading: float, n: int, dt: float) -> None:
        """Second half of :meth:`step` without pymunk, for a step in which no contact can begin
        (the vector env proves that first): the cart ends at the pose (x, y, heading) that pymunk's
        integration of the substeps gives (computed exactly by ``vector_kernels.substeps_batch``),
        with the state of the last substep ``row``; ``n`` substeps of ``dt`` pass. The actors'
        bodies are not moved (pymunk places them again before its next step) and the actor table
        is left to the caller, which refreshes every sub-env's at once. Neither is the cart's body:
        its pose is handed to pymunk at the next :meth:`run_substeps` (pymunk stores the pose it is
        given and reads it back unchanged, the body's centre of gravity being its origin, so the
        cart's pose is the one :meth:`Cart.sync` would read)."""
        self._pending_pose = (x, y, heading)
        self._substeps += n
        cart = self.cart
        cart.speed, cart.steer, cart.accel, cart.odometer_m = (row[SUB_SPEED], row[SUB_STEER], row[SUB_ACCEL],
                                                               row[SUB_ODOMETER])
        cart.x, cart.y, cart.heading = x, y, heading
        self.time_s = self._substeps * dt

    # ------------------------------------------------------------------ static data
    def static_segments(self) -> tuple[np.ndarray, list[str]]:
        """Edges (S, 4) of every static obstacle and wall, with the class of each edge (read-only,
        shared by every world of the layout)."""
        return self.geometry.segments, list(self.geometry.kinds)
