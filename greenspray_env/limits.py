"""The bounds every layout and scenario is held to (all ours), in one place.

:func:`greenspray_env.build_layout` and the scenario loader (``scenarios/loader.py``) refuse
anything outside them with a message naming the field. They exist so that a typo or a fuzzer's
number (``episode_length_s = 1e300``, ``n_beds = 100000``, a waypoint at 6e6 m, an actor at
1e29 m/s) is refused in well under a second instead of hanging, exhausting memory or loading a
world that cannot happen. Each bound is generous for a real greenhouse and says why:

* a scenario file: at most 256 KiB (the bundled ones are 2-5 KiB; parsing is the one cost that grows
  with the file's size, not its numbers);
* the hall: up to 300 m a side (the largest single glasshouse compartments are about 200 m);
  up to 100 beds and 200 clutter boxes; every size at least 1 cm;
* the episode: up to 1800 s (the longest bundled task, ``coverage``, is 300 s);
* the cart: its start speed and cruise speed within its ``CartConfig.max_speed_mps``; its rear
  axle within 1.0 m of its route at every end of its start ranges; the route at most 500
  waypoints and 5 km long (it is sampled every 0.1 m), corners rounded with radii up to 50 m;
* actors: up to 20, each with up to 100 waypoints and 20 events; a person is a disc of radius
  0.1-0.6 m moving at up to 3.0 m/s (a jog; nobody runs faster in an aisle), an AGV a box of
  0.2-6 m x 0.2-3 m moving at up to 2.0 m/s (industrial AGVs drive 1-2 m/s); accelerations up
  to 5 m/s^2; a step-out up to 20 m sideways, a turn up to 360 degrees;
* nothing overlaps at t = 0: no actor on the cart's start footprint, no two actors on each
  other (over the whole of their start ranges);
* the loader checks each actor's scripted motion by simulating it at the ends of its ranges;
  that check may simulate at most 100,000 actor control steps per file (about 1 s of CPU), so a
  file needing more is refused, naming the actor where the budget ran out (an actor whose script
  has ended, standing for good, costs nothing from then on).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Limits:
    """Bounds on layouts and scenarios (see the module docstring for why each is what it is)."""

    max_file_bytes: int = 256 * 1024
    # the hall (build_layout and the loader's [layout] table)
    max_hall_side_m: float = 300.0
    min_size_m: float = 0.01  # beds, aisles, headlands, pillars, clutter boxes
    max_beds: int = 100
    max_clutter: int = 200
    # the episode
    max_episode_s: float = 1800.0
    # the cart's task
    max_start_offset_m: float = 1.0  # rear axle to the route, at every end of the start ranges
    max_route_waypoints: int = 500
    max_route_length_m: float = 5000.0
    max_corner_radius_m: float = 50.0
    max_heading_deg: float = 360.0  # |start heading|; a heading range lies within +-180
    # actors
    max_actors: int = 20
    max_actor_waypoints: int = 100
    max_events: int = 20
    max_person_speed_mps: float = 3.0
    max_agv_speed_mps: float = 2.0
    person_radius_m: tuple[float, float] = (0.1, 0.6)
    agv_length_m: tuple[float, float] = (0.2, 6.0)
    agv_width_m: tuple[float, float] = (0.2, 3.0)
    max_actor_accel_mps2: float = 5.0
    max_step_out_m: float = 20.0
    max_turn_deg: float = 360.0
    # the loader's simulation of the actors' scripts
    max_script_check_steps: int = 100_000

    def max_speed_mps(self, kind: str) -> float:
        """The fastest an actor of this kind ("person" or "agv") may move."""
        return self.max_person_speed_mps if kind == "person" else self.max_agv_speed_mps


#: The bounds in force (one frozen instance; pass another to the loader to change them).
LIMITS = Limits()
