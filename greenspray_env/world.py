"""The pymunk world: static geometry of a layout, the cart, the actors, and contact events.

A fresh ``pymunk.Space`` is built for every episode. The cart is a dynamic body whose velocity the
kinematic model sets each substep; actors are kinematic bodies moved by their scripts; beds,
pillars, clutter and walls are static shapes. A contact begin-callback records each new contact
as a :class:`Contact` (what the cart touched, and when) and disables the collision response, so
the kinematic model stays the single source of the cart's motion. ``step()`` of the env turns the
recorded events into termination and reward; the callback itself decides nothing.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk

from greenspray_env.actors import Actor, actor_table, update_actor_table
from greenspray_env.cart import CART_COLLISION_TYPE, SUB_OMEGA, SUB_VX, SUB_VY, Cart
from greenspray_env.geometry import polygon_segments
from greenspray_env.layout import Layout

STATIC_COLLISION_TYPES = {"wall": 1, "bed": 2, "pillar": 3, "clutter": 4}

# pymunk.Body's property setters, called directly: ``body.velocity = v`` goes through pymunk's
# typing ``__setattr__`` shim first, which costs a microsecond per call at ~20 calls per step
_set_position = pymunk.Body.position.fset
_set_velocity = pymunk.Body.velocity.fset
_set_angle = pymunk.Body.angle.fset
_set_angular_velocity = pymunk.Body.angular_velocity.fset


@dataclass(frozen=True)
class Contact:
    """One contact of the cart: the class of what it touched, its name, and the sim time."""

    kind: str  # "wall" | "bed" | "pillar" | "clutter" | "person" | "agv"
    name: str
    time_s: float


class World:
    """Owns the space and everything in it; advanced by :meth:`step` in fixed substeps."""

    def __init__(self, layout: Layout, cart: Cart, actors: Sequence[Actor]) -> None:
        self.layout = layout
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.cart = cart
        self.actors = list(actors)
        self.time_s = 0.0
        self._substeps = 0
        self.contacts: list[Contact] = []
        self._labels: dict[pymunk.Shape, tuple[str, str]] = {}
        static = self.space.static_body
        for kind, b in layout.obstacles():
            shape = pymunk.Poly(static, b.corners())
            shape.collision_type = STATIC_COLLISION_TYPES[kind]
            self.space.add(shape)
            self._labels[shape] = (kind, b.name)
        for i, (p0, p1) in enumerate(layout.wall_segments()):
            shape = pymunk.Segment(static, p0, p1, 0.0)
            shape.collision_type = STATIC_COLLISION_TYPES["wall"]
            self.space.add(shape)
            self._labels[shape] = ("wall", f"wall{i}")
        cart.add_to(self.space)
        for a in self.actors:
            a.add_to(self.space)
            self._labels[a.shape] = (a.kind, a.spec.name or f"{a.kind}{a.track_id}")
        self.space.on_collision(CART_COLLISION_TYPE, None, begin=self._on_begin)
        #: the actors' poses, velocities and footprints as one float table (``actors.A_*``), for
        #: the compiled sensing and safety kernels; refreshed by every step
        self.actor_table = actor_table(self.actors)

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
        """
        t0 = self.time_s
        span = substeps * dt
        for a in self.actors:
            x0, y0 = a.x, a.y
            a.advance(t0, span)
            body = a.body
            _set_position(body, (x0, y0))
            _set_velocity(body, (a.vx, a.vy))
            if a.kind == "agv":
                _set_angle(body, a.heading)
        n_contacts = len(self.contacts)
        cart, space, body = self.cart, self.space, self.cart.body
        rows = cart.substeps(accel_cmd, steer_target, dt, substeps)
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
        if self.time_s < t0 + span - 1e-9:  # stopped early: actors are where their bodies are
            for a in self.actors:
                p = a.body.position
                a.x, a.y = p.x, p.y
        update_actor_table(self.actor_table, self.actors)

    # ------------------------------------------------------------------ static data
    def static_segments(self) -> tuple[np.ndarray, list[str]]:
        """Edges (S, 4) of every static obstacle and wall, with the class of each edge."""
        segs, kinds = [], []
        for kind, b in self.layout.obstacles():
            e = polygon_segments(np.asarray(b.corners()))
            segs.append(e)
            kinds += [kind] * len(e)
        for p0, p1 in self.layout.wall_segments():
            segs.append(np.array([[*p0, *p1]], dtype=float))
            kinds.append("wall")
        return np.vstack(segs), kinds
