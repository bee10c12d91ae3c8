"""The paper's whole stack as a policy: improved A* + Bézier smoothing once per episode, then each
control step the state lattice, the speed limit of Table 3 and a path tracker (section 4).

:class:`PaperStack` offers the harness's policy interface (``reset(obs, info)``,
``act(obs, info) -> action``). It reads only what a real cart would have: at reset the static map
it is given (``info["layout"]``: anything with ``bounds_m`` and ``obstacle_polygons()``; the
route's end as its goal; the cart's geometry and limits in ``info["cart_config"]``), and at each
step its own state (``info["cart"]``) and the perception list (``info["perception"]``). It never
sees the actors' scripts, and this module never imports the environment.

Action convention (the env's, documented in ``greenspray_env.cart``): ``u_accel = a / a_max`` for
``a >= 0`` and ``a / a_emergency`` for braking; ``u_steer = delta / delta_max``.

Speed tracking (ours): the commanded acceleration reaches the planner's speed limit within one
control period where the actuator allows, ``a = clip((v_lim - v) / dt, -b, a_max)`` with ``b`` the
deceleration the speed limiter asks for (service or emergency); when the lattice reports the end
of the reference the cart creeps to the goal along the global path.

Arrival and refusals (ours): once the cart has arrived as the env defines it (within
``StackConfig.arrival_to_go_m`` of the route's end along it and ``arrival_offset_m`` of that end)
the stack holds it there, ``arrived`` set and the speed reason "arrived" (the env ends the episode
there; a caller's own loop need not). A cart whose body already overlaps an obstacle at reset is
never driven ("not drivable: the cart's body at its pose ..."), whichever path would be followed.
A route of fewer than two distinct points, a perceived object of negative or non-finite size and
a cart state that is not finite numbers are refused with errors naming them.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numba import njit
from shapely.geometry import Point, Polygon

from planners.astar import prepare
from planners.control import TRACKERS, PurePursuitConfig, TrackerConfig, make_tracker
from planners.coverage import coverage_route
from planners.fillets import BodyClearance, fit_fillets
from planners.global_planner import (
    GlobalPlannerConfig,
    LeadInError,
    PlanResult,
    body_overlaps,
    drivability,
    plan,
)
from planners.grid import MAX_RESOLUTION_M, OccupancyGrid
from planners.lattice import LatticeConfig, LatticePlanner, LocalPlan
from planners.speed import SpeedLimit, SpeedReason, corridor_gaps
from planners.types import (
    MIN_OBJECT_EXTENT_M,
    CartState,
    Path,
    PerceivedObject,
    PlanningError,
    VehicleGeometry,
    is_real_number,
)
from planners.validation import check_fields

#: the global search's methods (planners.astar.AStarConfig.method)
GLOBAL_METHODS = ("improved", "traditional")


@dataclass(frozen=True)
class StackConfig:
    tracker: str = "pure_pursuit"  # the paper's choice; "stanley", "lqr", "mpc" for Fig 10's others
    tracker_config: TrackerConfig | None = None  # the tracker's own config (None: its defaults)
    global_method: str = "improved"  # or "traditional"
    grid_resolution_m: float = 0.1
    reference_spacing_m: float = 0.1
    control_period_s: float = 0.1  # the env's control step (10 Hz)
    speed_gain_per_s: float = 1.0 / 0.1  # (ours) reach the limit in one period where possible
    creep_speed_mps: float = 0.25  # (ours) approach to the goal past the lattice's end of reference
    #: (ours) arrival, as the env defines it (its SimConfig's goal_tolerance_m and goal_max_offset_m):
    #: the rear axle at most arrival_to_go_m short of the task route's end along it and at most
    #: arrival_offset_m from that end. From then on the stack holds the cart (a stop, speed reason
    #: "arrived", PaperStack.arrived). Inside the env the episode ends there; in a caller's own loop
    #: the creep past the end of reference used to go on past the goal (its limit sqrt(2 b d) grows
    #: again with the distance d once the goal is behind). The env gives its own rule at reset
    #: (info["arrival"]), which then stands in for these two; they serve callers without it.
    #: None: never holds
    arrival_to_go_m: float | None = 0.3
    arrival_offset_m: float = 0.5
    check_drivable: bool = True  # (ours) fall back to the task's route where the plan is not drivable
    #: (ours) the planned path is driven when it is drivable with its peak curvature within this
    #: fraction of the steering limit; else the task's route where that is drivable. A drivable
    #: corner close to the limit leaves the lattice no room for its offsets (issue 7, route seed 15:
    #: two corners at the mouth of aisle 4, peak 0.85 /m against the limit's 0.89 /m)
    planned_curvature_fraction: float = 0.9
    #: (ours) the task's route is where the cart is asked to drive (the judge keeps every policy's
    #: rear axle within 0.5 m of it): a planned path that strays farther than this from it (the
    #: shortest path cuts an open headland corner by 0.8-1.4 m on generated houses) gives way to
    #: the route where that is drivable. 0.05 m inside the judge's corridor: the bundled route's
    #: planned corner into aisle 4 strays 0.41 m and is driven within the corridor. None: the
    #: planned path is driven wherever it goes
    route_deviation_m: float | None = 0.45
    #: the global pipeline (planners.global_planner.plan): its lead_in_m is the plan's lead-in ahead
    #: of the cart, keep_via_points keeps the route's waypoints as corners; the drivability check
    #: uses the lattice's footprint circles (its footprint_circles is replaced by the lattice's);
    #: no via tolerance (the route's fallback and deviation checks judge the planned corners)
    global_planner: GlobalPlannerConfig = field(default_factory=lambda: GlobalPlannerConfig(via_tolerance_m=None))
    #: (ours) emergency brake from the first cycle an object is inside the stopping distance along
    #: the cart's present motion, even where the chosen candidate swerves (issue 14)
    emergency_on_motion: bool = True
    #: (ours) recovery: blocked by static geometry alone (every lattice candidate collides with the
    #: map, none with an object, no object near) for longer than this, the stack replans globally
    #: from its pose; after max_replans such replans, or when a replan fails, it gives up with a
    #: "stuck: ..." failure the record keeps
    #: (ours) a coverage plan must end this close to the task's goal, else the task's route is driven
    goal_tolerance_m: float = 0.5
    stuck_replan_s: float = 2.0
    max_replans: int = 2
    stuck_object_clearance_m: float = 2.5  # no object closer than this to the cart counts as "none near"
    lattice: LatticeConfig | None = None  # None: defaults with the cart's geometry and cruise speed
    #: (ours) where the task's route is driven instead of the plan, its corners are rounded anew, each
    #: with the radius that keeps the body farthest from the geometry (planners.fillets), not the
    #: route's one radius (1.3 m fillets end too close to the mouth of a 1.2 m aisle)
    fit_route_fillets: bool = True
    #: (ours) where the lattice creeps through a tight spot (LocalPlan.tight), pure pursuit aims
    #: this close (m) instead of its adaptive look-ahead (0.6 m at a creep): a look-ahead that long
    #: cuts the end of a turn into a 1.2 m aisle by a few degrees, and the nose meets the far bed's
    #: corner. None: the one look-ahead everywhere (and for the other trackers)
    tight_lookahead_m: float | None = 0.4
    #: (ours) give way to an oncoming vehicle: a moving object (>= 0.2 m/s) coming at the cart along
    #: its lane (heading within give_way_heading_deg of the opposite, passing closer than
    #: give_way_gap_m) within give_way_range_m, far enough ahead that the manoeuvre is done before it
    #: arrives: the cart shifts aside by what the gap needs (after a straight run from
    #: give_way_delays_m, a quintic lane change over one of give_way_shift_m, the shortest whose body's
    #: rectangle clears the map by the lattice's margin rule and whose curvature stays within 90 % of
    #: the steering limit; the side with more room), at up to give_way_speed_mps with pure pursuit's
    #: tight look-ahead, stops 1 m into the offset lane and waits until the vehicle has passed its
    #: rear; then the lattice takes it back to its path. Where no shift fits, it brakes and waits as
    #: before. The lattice's candidates cannot do this: their 1/8 m^-1 bound reaches the offset only
    #: over 8.8 m, where the vehicle is met (issue 14). None of this is the paper's.
    give_way: bool = True
    give_way_gap_m: float = 0.52
    give_way_shift_m: tuple[float, ...] = (3.0, 3.25, 3.5, 3.75, 4.0, 4.5, 5.0, 6.0)  # tried shortest first
    give_way_delays_m: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0, 1.5)  # straight run before the shift
    give_way_speed_mps: float = 2.0 / 3.6  # Table 4 v_max, the cautious speed the limiter holds it to in the shift
    give_way_heading_deg: float = 30.0
    give_way_range_m: float = 15.0
    #: (ours) a parked vehicle: where the cart stands blocked by perceived objects (a candidate
    #: collides with one) and a vehicle among them (any kind but "person") has stood still, at
    #: the same place, for this long, the stack plans past it as map geometry: its footprint
    #: drawn into a copy of the grid, so the lattice keeps the static margin to it (not the
    #: object margin) and the speed limit no longer stops for it; taken only where the lattice
    #: then finds a free candidate, else the cart waits as before. The vehicle is an object again
    #: from the cycle it moves or leaves its place (parked_tolerance_m). A standing person is
    #: never parked: the cart waits for them. None: no vehicle is ever parked (issue 14's
    #: behaviour: waiting for good beside an AGV parked 0.4 m from the way)
    parked_after_s: float | None = 5.0
    parked_tolerance_m: float = 0.05

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("grid_resolution_m", "reference_spacing_m", "control_period_s", "speed_gain_per_s",
                      "creep_speed_mps", "arrival_to_go_m", "arrival_offset_m",
                      "route_deviation_m", "goal_tolerance_m", "tight_lookahead_m", "give_way_gap_m",
                      "give_way_shift_m", "give_way_speed_mps", "give_way_range_m", "parked_after_s",
                      "parked_tolerance_m"),
            ranges={"planned_curvature_fraction": (1e-6, 1.0), "give_way_heading_deg": (0.0, 90.0)},
        )
        # (ours) the choices, flags and configs are checked here too, not first at reset() (a trial:
        # tracker='foo' and global_method='dijkstra' were taken, a string for a config failed deep inside)
        problems = []
        if self.grid_resolution_m > MAX_RESOLUTION_M * (1.0 + 1e-6):  # (the grid's own refusal, said up front)
            problems.append(f"grid_resolution_m={self.grid_resolution_m!r} is coarser than the {MAX_RESOLUTION_M} m "
                            "the lattice's margin covers (planners.grid.MAX_RESOLUTION_M)")
        for name, choices in (("tracker", tuple(sorted(TRACKERS))), ("global_method", GLOBAL_METHODS)):
            v = getattr(self, name)
            if not (isinstance(v, str) and v in choices):
                problems.append(f"{name}={v!r} must be one of {', '.join(map(repr, choices))}")
        for name in ("check_drivable", "emergency_on_motion", "fit_route_fillets", "give_way"):
            v = getattr(self, name)
            if not isinstance(v, bool | np.bool_):
                problems.append(f"{name}={v!r} must be True or False")
        tracker_cfg = TRACKERS[self.tracker][1] if self.tracker in TRACKERS else TrackerConfig
        for name, cls, optional in (("tracker_config", tracker_cfg, True),
                                    ("global_planner", GlobalPlannerConfig, False), ("lattice", LatticeConfig, True)):
            v = getattr(self, name)
            if not (isinstance(v, cls) or (optional and v is None)):
                what = cls.__name__ if isinstance(cls, type) else "a tracker's config"
                extra = f" (the config of tracker {self.tracker!r})" if name == "tracker_config" else ""
                problems.append(f"{name}={v!r} must be {'None or ' if optional else ''}a {what}{extra}, "
                                f"got {type(v).__name__}")
        if problems:
            raise ValueError("invalid StackConfig: " + "; ".join(problems))


def vehicle_from_config(cfg: Any) -> VehicleGeometry:
    """The planners' view of the env's cart config (duck-typed: length_m, width_m, ...)."""
    return VehicleGeometry(
        length_m=cfg.length_m,
        width_m=cfg.width_m,
        wheelbase_m=cfg.wheelbase_m,
        rear_overhang_m=cfg.rear_overhang_m,
        max_steer_rad=math.radians(cfg.max_steer_deg),
        max_steer_rate_radps=math.radians(cfg.max_steer_rate_degps),
        max_accel_mps2=cfg.max_accel_mps2,
        service_brake_mps2=cfg.service_brake_mps2,
        emergency_brake_mps2=cfg.emergency_brake_mps2,
    )


def to_action(accel_mps2: float, steer_rad: float, vehicle: VehicleGeometry) -> np.ndarray:
    """(acceleration, front-wheel angle) -> the env's normalised action in [-1, 1]^2."""
    ua = accel_mps2 / (vehicle.max_accel_mps2 if accel_mps2 >= 0 else vehicle.emergency_brake_mps2)
    us = steer_rad / vehicle.max_steer_rad
    # np.clip(np.array([ua, us], dtype=np.float32), -1.0, 1.0) in floats: each rounded to float32
    # first, then clipped (float32 values and the bounds are exact in float64)
    return np.array([min(max(float(np.float32(u)), -1.0), 1.0) for u in (ua, us)], dtype=np.float32)


def _max_distance_to(path: Path, xy: np.ndarray) -> float:
    """The farthest any point of ``path`` lies from the polyline ``xy`` (m)."""
    a, b = xy[:-1], xy[1:]
    ab = b - a
    ab2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    p = path.xy[:, None, :]
    t = np.clip(((p - a) * ab).sum(axis=2) / ab2, 0.0, 1.0)
    d = np.hypot(*(p - (a + t[..., None] * ab)).transpose(2, 0, 1))
    return float(d.min(axis=1).max())


@dataclass(eq=False)
class GiveWay:
    """A give-way manoeuvre (ours): the path aside, where its shift ends, the vehicle it waits for."""

    path: Path
    shift_end_s_m: float
    target: PerceivedObject
    why: str


def _same_object(prev: PerceivedObject, objects: list[PerceivedObject]) -> PerceivedObject | None:
    """``prev`` in this cycle's perception: the same track, else the nearest within 1 m of it."""
    if prev.track_id >= 0:
        return next((o for o in objects if o.track_id == prev.track_id), None)
    near = min(objects, key=lambda o: math.hypot(o.x_m - prev.x_m, o.y_m - prev.y_m), default=None)
    return near if near is not None and math.hypot(near.x_m - prev.x_m, near.y_m - prev.y_m) < 1.0 else None


def footprint_polygon(o: PerceivedObject) -> Polygon:
    """An object's footprint as perception reports it: the disc of its radius, else its rectangle
    (a size below MIN_OBJECT_EXTENT_M taken as that, as its circles are: a point is a small disc,
    never an empty polygon)."""
    if o.radius_m is not None:
        return Point(o.x_m, o.y_m).buffer(max(o.radius_m, 0.5 * MIN_OBJECT_EXTENT_M), 16)
    c, s = math.cos(o.heading_rad), math.sin(o.heading_rad)
    hl, hw = 0.5 * max(o.length_m, MIN_OBJECT_EXTENT_M), 0.5 * max(o.width_m, MIN_OBJECT_EXTENT_M)
    return Polygon([(o.x_m + c * dx - s * dy, o.y_m + s * dx + c * dy)
                    for dx, dy in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))])


def _arc_position(path: Path, state: CartState) -> float:
    """Arc length of the point of ``path`` nearest the cart's rear axle."""
    i = int(np.argmin((path.x_m - state.x_m) ** 2 + (path.y_m - state.y_m) ** 2))
    return float(path.s_m[i])


def _shift_path(ref: Path, heading_u: np.ndarray, s0: float, state: CartState, offset_m: float, shift_m: float,
                hold_m: float, delay_m: float = 0.0) -> Path | None:
    """From the cart, ``delay_m`` along ``ref`` (``heading_u``: its heading unwrapped), a quintic lane
    change to ``offset_m`` beside it over ``shift_m``, then ``hold_m`` along it (ours; None where the
    reference ends first)."""
    if s0 + delay_m + shift_m + hold_m > ref.s_m[-1]:
        return None
    u = np.arange(0.0, delay_m + shift_m + hold_m + 1e-9, 0.05)
    s = s0 + u
    x, y = np.interp(s, ref.s_m, ref.x_m), np.interp(s, ref.s_m, ref.y_m)
    h = np.interp(s, ref.s_m, heading_u)
    nx, ny = -np.sin(h), np.cos(h)
    lat0 = (state.x_m - x[0]) * nx[0] + (state.y_m - y[0]) * ny[0]
    t = np.clip((u - delay_m) / shift_m, 0.0, 1.0)
    blend = t**3 * (10.0 - 15.0 * t + 6.0 * t * t)
    e = lat0 + (offset_m - lat0) * blend
    return Path.from_xy(np.column_stack([x + e * nx, y + e * ny]))


def _fillet_radius(route: Path) -> float:
    """The corner radius of a route sampled from straight legs and circular fillets (0: sharp corners)."""
    k = np.abs(route.curvature_per_m)
    curved = k[(k > 0.05) & np.isfinite(k)]
    return float(1.0 / np.median(curved)) if len(curved) >= 3 else 0.0


def cart_state(info: dict[str, Any]) -> CartState:
    """The cart's state from the env's step ``info`` (its ``cart`` entry, ``info_level="full"``)."""
    c = info.get("cart") if isinstance(info, dict) else None
    if c is None:
        keys = sorted(info) if isinstance(info, dict) else info
        raise KeyError(f"the env's info has no 'cart' entry (keys: {keys!r}): the stack and the scripted policies "
                       "read the full info; make the env with info_level='full' (the default), not 'minimal'")
    x, y, h, v, d, a = c["x_m"], c["y_m"], c["heading_rad"], c["speed_mps"], c["steer_rad"], c["accel_mps2"]
    # (ours) a string heading failed deep inside with "could not convert string to float". Each
    # cycle: the common case (Python floats, their sum finite) is one test, else field by field
    if not (type(x) is float and type(y) is float and type(h) is float and type(v) is float and type(d) is float
            and type(a) is float and math.isfinite(x + y + h + v + d + a)):
        bad = [f"{k}={c[k]!r}" for k in _CART_FIELDS if not (is_real_number(c[k]) and math.isfinite(c[k]))]
        if bad:
            raise ValueError(f"info['cart'] must hold finite numbers: {', '.join(bad)}")
    return CartState(x, y, h, v, d, a)


#: the cart's state in the env's info["cart"], each a finite number
_CART_FIELDS = ("x_m", "y_m", "heading_rad", "speed_mps", "steer_rad", "accel_mps2")


def via_ahead(ref: Path, via: np.ndarray, s_m: float, min_ahead_m: float = 0.5) -> np.ndarray:
    """The via points (rows of ``via``, the last one the goal) that ``ref`` passes more than
    ``min_ahead_m`` beyond arc length ``s_m``, and the goal. Each via point is matched where the
    reference passes it, in their order: a coverage route passes some corners twice (the way back
    along a headland), and the nearest pass can be the earlier one."""
    idx, start = [], 0
    for v in via[:-1]:
        start += int(np.argmin(np.hypot(ref.x_m[start:] - v[0], ref.y_m[start:] - v[1])))
        idx.append(start)
    ahead = [v for v, i in zip(via[:-1], idx, strict=True) if ref.s_m[i] > s_m + min_ahead_m]
    return np.vstack(ahead + [via[-1]]) if ahead else via[-1:]


def route_points(value: Any, name: str = "route_xy") -> np.ndarray:
    """``info[name]`` as an (N, 2) float array of finite points with at least two distinct ones (a
    start and a goal); else a ``ValueError`` naming it (ours: a one-point route failed with numpy's
    "zero-size array to reduction operation minimum")."""
    try:
        xy = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"info[{name!r}] must be an (N, 2) array of (x, y) points in metres, got {value!r}") from None
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise ValueError(f"info[{name!r}] must be an (N, 2) array of (x, y) points in metres, got shape {xy.shape}")
    if not np.isfinite(xy).all():
        i = int(np.flatnonzero(~np.isfinite(xy).all(axis=1))[0])
        raise ValueError(f"info[{name!r}] must hold finite numbers, got point {i} = {xy[i].tolist()!r}")
    if len(xy) < 2 or not (np.hypot(*np.diff(xy, axis=0).T) > 1e-9).any():
        what = f", all at {xy[0].tolist()!r}" if len(xy) else ""
        raise ValueError(f"info[{name!r}] needs at least two distinct points (a start and a goal), got "
                         f"{len(xy)} point(s){what}")
    return xy


def _arrival_rule(given: Any, cfg: StackConfig) -> tuple[float, float] | None:
    """(to go, offset) in metres that count as arrived: the task's own rule where ``info["arrival"]``
    gives it (the env's SimConfig tolerances: a tighter env tolerance would otherwise never see the
    held cart arrive), else StackConfig's; None where ``arrival_to_go_m`` is None (never holds)."""
    if cfg.arrival_to_go_m is None:
        return None
    if given is None:
        return cfg.arrival_to_go_m, cfg.arrival_offset_m
    try:
        rule = float(given["to_go_m"]), float(given["offset_m"])
    except (TypeError, KeyError, ValueError):
        raise ValueError(f"info['arrival'] must be {{'to_go_m': m, 'offset_m': m}}, got {given!r}") from None
    if not all(math.isfinite(v) and v > 0 for v in rule):
        raise ValueError(f"info['arrival'] must hold finite distances > 0, got {given!r}")
    return rule


class _RouteEnd:
    """Distance to go along the task's route near its end, as the env measures arrival on it (ours):
    the route sample nearest the rear axle, the arc length from it to the end less the axle's offset
    along that sample's heading (the direction to the next sample; the last one's, the last
    segment's), at least 0. Only the route's last ``tail_m`` are searched (the env's window of 60
    samples of 0.1 m round its running projection there), so a route that passes its goal earlier
    does not read as ended."""

    def __init__(self, xy: np.ndarray, tail_m: float = 6.0) -> None:
        keep = np.r_[True, np.hypot(*np.diff(xy, axis=0).T) > 1e-9]  # repeated points dropped
        xy = xy[keep]
        d = np.diff(xy, axis=0)
        s = np.r_[0.0, np.cumsum(np.hypot(d[:, 0], d[:, 1]))]
        head = np.arctan2(d[:, 1], d[:, 0])
        head = np.r_[head, head[-1]]
        tail = s >= s[-1] - tail_m
        self.xy = xy[tail]
        self.to_end_m = s[-1] - s[tail]
        self.cos, self.sin = np.cos(head[tail]), np.sin(head[tail])

    def to_go_m(self, x: float, y: float) -> float:
        dx, dy = x - self.xy[:, 0], y - self.xy[:, 1]
        i = int(np.argmin(dx * dx + dy * dy))
        return max(float(self.to_end_m[i] - (self.cos[i] * dx[i] + self.sin[i] * dy[i])), 0.0)


class PaperStack:
    """Hierarchical planner-in-the-loop policy (global plan, local lattice, speed limit, tracker).

    After each :meth:`act`: ``failure`` (None, or why it has given up and holds the cart),
    ``arrived`` (whether it has arrived at the goal and holds the cart there, StackConfig's
    arrival_to_go_m and arrival_offset_m) and ``last_timing`` (the cycle's times, its speed limit and
    speed reason: "stop" once given up, "arrived" once arrived).
    """

    def __init__(self, config: StackConfig | None = None) -> None:
        self.config = config or StackConfig()
        #: why this policy has given up, in words (None while it drives): the harness ends the
        #: episode on it and keeps it in the record
        self.failure: str | None = None
        #: whether it has arrived at the goal (StackConfig.arrival_to_go_m): from then on it holds the cart
        self.arrived = False
        self._arrival: tuple[float, float] | None = None  # (to go, offset) that count as arrived (reset)
        self.global_path: Path | None = None
        self.last_plan: LocalPlan | None = None
        self.last_timing: dict[str, Any] = {}

    # ------------------------------------------------------------------ episode start
    def reset(self, obs: np.ndarray, info: dict[str, Any]) -> None:
        cfg = self.config
        t0 = time.perf_counter()
        self.vehicle = vehicle_from_config(info["cart_config"])
        self.grid = OccupancyGrid.from_layout(info["layout"], cfg.grid_resolution_m)
        start = cart_state(info)
        route_xy = route_points(info.get("route_xy"), "route_xy")
        waypoints = None if info.get("route_waypoints") is None else route_points(info["route_waypoints"],
                                                                                  "route_waypoints")
        goal = route_xy[-1].copy()
        self._route = _RouteEnd(route_xy)
        self.arrived = False
        self._arrival = _arrival_rule(info.get("arrival"), cfg)
        self.failure: str | None = None
        self.global_result: PlanResult | None = None
        self._t = 0.0
        self._stuck_since: float | None = None
        self._replans = 0
        self.replans: list[str] = []  # what each recovery replan did, in words
        if info.get("task") == "coverage":
            aisles = info["layout"].aisle_centrelines()
            route = coverage_route(self.grid, start.xy, aisles, vehicle=self.vehicle)
            # (ours) no recovery replan on the stack's own coverage plan: a replan "from the pose to the
            # goal" would skip the serpentine's aisles (and drove into wall 3 at the first U-turn);
            # blocked by the map, it gives up with a "stuck: ..." reason instead
            self._via = None
            self.global_path = route.path
            self.global_report = {"source": "planned", **self.drivability(self.global_path)}
            end = self.global_path.xy[-1]
            miss = float(np.hypot(*(end - goal)))
            if miss > cfg.goal_tolerance_m:
                # (ours) the serpentine ends where its last aisle does; a task that ends elsewhere
                # is driven on its own route (below), never by creeping from one end to the other
                self.global_report = {**self.global_report, "drivable": False, "problems": [
                    *self.global_report["problems"], f"the coverage plan ends at ({end[0]:.2f}, {end[1]:.2f}), "
                    f"{miss:.2f} m from the task's goal ({goal[0]:.2f}, {goal[1]:.2f})"]}
        else:
            via = (route_xy[[0, -1]] if waypoints is None else waypoints)[1:]
            self._via = via
            try:
                self.global_path = self.plan_global(start, via)
                self.global_report = {"source": "planned", **self.global_result.check.as_dict()}
            except PlanningError as e:
                self.global_path = None
                self.global_report = {"source": "none", "drivable": False, "problems": [str(e)],
                                      "peak_curvature_per_m": math.nan}
        if cfg.check_drivable:
            # (ours) the drivability check is a necessary condition only: a path that passes it
            # may still have a corner the lattice cannot follow, so a planned path turning close to
            # the steering limit gives way to the task's route where that is drivable
            planned = self.global_report
            k_ok = cfg.planned_curvature_fraction * self.vehicle.max_curvature_per_m
            # (a coverage task is judged on its aisles, not on a corridor: its own order may differ)
            keep_near = cfg.route_deviation_m is not None and info.get("task") != "coverage"
            stray = _max_distance_to(self.global_path, route_xy) if keep_near and planned["drivable"] else 0.0
            too_far = keep_near and stray > cfg.route_deviation_m
            if not (planned["drivable"] and planned["peak_curvature_per_m"] <= k_ok) or too_far:
                alt = Path.from_xy(route_xy)
                alt_report = self.drivability(alt)
                if cfg.fit_route_fillets and info.get("route_waypoints") is not None and self.grid.named_obstacles:
                    # (ours) the task's corners, each rounded with the radius that leaves the body most room
                    # a route judged on its corridor: tighter corners only, never wider than its own
                    cap = _fillet_radius(alt) if keep_near else None
                    fitted = fit_fillets(self.grid, info["route_waypoints"], self.vehicle, max_radius_m=cap).path
                    fitted_report = self.drivability(fitted)
                    if fitted_report["drivable"] or not alt_report["drivable"]:
                        alt, alt_report = fitted, fitted_report
                if alt_report["drivable"]:
                    why = ("the planned path is not drivable" if not planned["drivable"] else
                           f"the planned path turns at {planned['peak_curvature_per_m']:.2f} /m, above "
                           f"{cfg.planned_curvature_fraction:.0%} of the steering limit"
                           if planned["peak_curvature_per_m"] > k_ok else
                           f"the planned path strays {stray:.2f} m from the task's route, more than "
                           f"{cfg.route_deviation_m:.2f} m")
                    self.global_report = {"source": f"task route ({why})", "planned": planned, **alt_report}
                    self.global_path = alt
                    if self._via is None and info.get("route_waypoints") is not None:
                        # a coverage task on its own route: a recovery replan goes through the
                        # route's corners still ahead, so through every aisle still to cover
                        self._via = np.asarray(info["route_waypoints"], dtype=float)[1:]
                elif not planned["drivable"]:
                    self.global_report = {**planned, "task_route": alt_report}
        # (ours) the cart's body where it stands, whichever path it is to drive: a path's check sees the
        # body at the path's start only, and the task's route may start elsewhere (a trial: a cart standing
        # in a bed, its planned path refused for that, drove out through the bed on the task's route)
        n_c = self._global_config().drivability.footprint_circles
        overlaps = body_overlaps(self.grid, start.xy, start.heading_rad, self.vehicle, n_c)
        stuck_in = [f"the cart's body at its pose ({start.x_m:.2f}, {start.y_m:.2f}), heading "
                    f"{math.degrees(start.heading_rad):.0f} deg, comes {depth:.2f} m into {name}: it cannot drive "
                    "out of it" for name, depth in overlaps]
        if stuck_in:
            self.global_report = {**self.global_report, "drivable": False,
                                  "problems": [*stuck_in, *self.global_report["problems"]]}
        if (cfg.check_drivable or stuck_in) and not self.global_report["drivable"]:
            # never drive a path that failed its own check, nor a cart already in an obstacle: stand
            # still and say why (ours)
            self.failure = "not drivable: " + "; ".join(self.global_report["problems"])
        if self.global_path is None:
            self.global_path = Path.from_xy(np.array([start.xy, start.xy + 0.2 * np.array(
                [math.cos(start.heading_rad), math.sin(start.heading_rad)])]))
            self.failure = self.failure or "no global path: " + "; ".join(self.global_report["problems"])
        self.reference = self.global_path.resample(cfg.reference_spacing_m)
        self.goal = goal
        lat = cfg.lattice or LatticeConfig(geometry=self.vehicle)
        lat = replace(
            lat,
            geometry=self.vehicle,
            speed=replace(lat.speed, cruise_speed_mps=float(info.get("cruise_speed_mps", lat.speed.cruise_speed_mps))),
        )
        self.lattice = LatticePlanner(lat)
        self.tracker = make_tracker(cfg.tracker, self.vehicle, cfg.tracker_config)
        self.tight_tracker = None
        if cfg.tight_lookahead_m is not None and cfg.tracker == "pure_pursuit":
            L = cfg.tight_lookahead_m
            self.tight_tracker = make_tracker(cfg.tracker, self.vehicle, replace(
                cfg.tracker_config or PurePursuitConfig(), lookahead_gain_s=0.0, lookahead_offset_m=L,
                lookahead_min_m=L, lookahead_max_m=L))
        self.global_plan_ms = (time.perf_counter() - t0) * 1e3
        self.last_plan = None
        self.give_way: GiveWay | None = None
        self.give_ways: list[str] = []  # each manoeuvre, in words
        self._body = BodyClearance(self.grid, self.vehicle) if self.grid.named_obstacles else None
        # parked vehicles (StackConfig.parked_after_s): track -> (since, x, y) of each vehicle standing
        # still at one place, those planned past as map geometry, the grids drawn with them
        self._standing: dict[int, tuple[float, float, float]] = {}
        self._parked: dict[int, tuple[float, float, float]] = {}
        self._parked_now: list[PerceivedObject] = []
        self._parked_grids: dict[frozenset, OccupancyGrid] = {}
        self._park_tried: tuple[frozenset, float] | None = None
        self.parked: list[str] = []  # each vehicle taken as parked, in words

    def _global_config(self) -> GlobalPlannerConfig:
        """The global pipeline's config, its drivability check with the lattice's footprint circles."""
        gp = self.config.global_planner
        n_c = (self.config.lattice or LatticeConfig()).footprint_circles
        return replace(gp, drivability=replace(gp.drivability, footprint_circles=n_c))

    def plan_global(self, start: CartState, via: np.ndarray, grid: OccupancyGrid | None = None) -> Path:
        """Improved A* through the task's via points (the route's waypoints after its start) by
        :func:`planners.global_planner.plan` (one search per leg on one prepared grid, turning-point
        removal per leg and Bézier corners over the whole, section 2); the result, with its
        drivability check, is kept in ``global_result``. The first leg starts the config's
        ``lead_in_m`` ahead along the cart's heading (ours: grid A* knows no heading, and the cart
        cannot turn on the spot); where there is no room for it, the plan starts at the cart. ``grid``:
        the grid to plan on (None: the map's)."""
        cfg = self.config
        grid = self.grid if grid is None else grid
        gp = self._global_config()
        a_cfg = replace(gp.astar, method=cfg.global_method)
        inflation = self.vehicle.half_width_m if a_cfg.inflation_m is None else a_cfg.inflation_m
        space = prepare(grid, inflation)
        via = np.asarray(via, dtype=float).reshape(-1, 2)
        heading = start.heading_rad if gp.lead_in_m > 0 else None
        try:
            res = plan(grid, start.xy, via[-1], cfg.global_method, gp, self.vehicle, space,
                       start_heading_rad=heading, via=via[:-1])
        except LeadInError:
            res = plan(grid, start.xy, via[-1], cfg.global_method, gp, self.vehicle, space, via=via[:-1])
        self.global_result = res
        return res.path

    def drivability(self, path: Path, start_heading_rad: float | None = None) -> dict[str, Any]:
        """Can the cart drive ``path`` (:func:`planners.global_planner.drivability` with the lattice's
        footprint circles): the figures, the problems and the verdict. ``start_heading_rad``: the
        cart's heading at the start (radians; None: the path's)."""
        h0 = start_heading_rad
        if h0 is not None and not (is_real_number(h0) and math.isfinite(h0)):
            raise ValueError(f"PaperStack.drivability: start_heading_rad={start_heading_rad!r} must be a finite "
                             "angle in radians or None (the path's own heading)")
        return drivability(self.grid, path, self.vehicle, self._global_config().drivability,
                           start_heading_rad=start_heading_rad).as_dict()

    # ------------------------------------------------------------------ each control step
    def act(self, obs: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        if self.global_path is None:
            raise RuntimeError("PaperStack.act() before reset()")
        cfg, veh = self.config, self.vehicle
        state = cart_state(info)
        if self.failure is not None:  # nothing to drive (ours): brake to a standstill and hold
            self.last_timing = {"plan_ms": 0.0, "control_ms": 0.0, "speed_limit_mps": 0.0, "speed_reason": "stop"}
            return to_action(-veh.emergency_brake_mps2 if state.speed_mps > 1e-3 else -veh.service_brake_mps2,
                             state.steer_rad, veh)
        if self.arrived or self._has_arrived(state):  # the task is done (ours): brake to a standstill and hold
            self.arrived = True
            self._t = float(info.get("time_s", self._t + cfg.control_period_s))
            self.last_timing = {"plan_ms": 0.0, "control_ms": 0.0, "speed_limit_mps": 0.0, "speed_reason": "arrived"}
            return to_action(-veh.service_brake_mps2, state.steer_rad, veh)
        objects = [PerceivedObject.from_dict(d) for d in info.get("perception", ())]
        self._t = float(info.get("time_s", self._t + cfg.control_period_s))
        # the map with the parked vehicles drawn in, and the objects less those (StackConfig.parked_after_s)
        grid, seen = self._parked_view(objects)
        t0 = time.perf_counter()
        local = self.lattice.plan(state, self.reference, seen, grid)
        t1 = time.perf_counter()
        self.last_plan = local
        give_way = (self._give_way(state, objects, local.reference_s_m) if cfg.give_way and self._body is not None
                    else None)
        if give_way is None and abs(state.speed_mps) < 0.05 and cfg.parked_after_s is not None:
            parked = self._park(state, local, seen)
            if parked is not None:
                local, grid, seen = parked
                self.last_plan = local
        # stuck: blocked by the map at a standstill (a cart still rolling on its last trajectory
        # while the lattice finds no new one is not stuck: the next cycles usually free it; a cart
        # waiting aside for a vehicle to pass is not stuck either)
        if give_way is None and abs(state.speed_mps) < 0.05 and self._blocked_by_geometry(state, local, seen):
            if self._stuck_since is None:
                self._stuck_since = self._t
            elif self._t - self._stuck_since > cfg.stuck_replan_s:
                self._recover(state, local, grid)
                if self.failure is not None:
                    return self.act(obs, info)
                local = self.lattice.plan(state, self.reference, seen, grid)
                self.last_plan = local
        else:
            self._stuck_since = None
        if give_way is not None:
            path = give_way.path
            lim = self.lattice.speed_limiter.limit(state, path, [o for o in seen if o is not give_way.target])
            s_now = float(np.clip(_arc_position(path, state), 0.0, path.length_m))
            to_end = give_way.shift_end_s_m + 1.0 - s_now  # stop 1 m into the hold: aligned beside the lane
            v_lim = min(cfg.give_way_speed_mps, math.sqrt(2.0 * veh.service_brake_mps2 * max(to_end, 0.0)),
                        lim.limit_mps)
            decel = max(veh.service_brake_mps2, lim.decel_mps2)
            local = replace(local, trajectory=path, speed=SpeedLimit(
                v_lim, SpeedReason.GIVE_WAY, give_way.why, lim.gap_m, decel, lim.object_index), tight=False)
            self.last_plan = local
        elif local.trajectory is not None:
            path = local.trajectory
            v_lim, decel = local.speed.limit_mps, local.speed.decel_mps2
        else:  # end of the reference: creep onto the goal along the global path
            path = self.reference
            to_go = math.hypot(self.goal[0] - state.x_m, self.goal[1] - state.y_m)
            v_lim = min(cfg.creep_speed_mps, math.sqrt(2 * veh.service_brake_mps2 * max(to_go, 0.0)))
            decel = veh.service_brake_mps2
            if not local.feasible and local.infeasible_reason != "end of reference reached":
                v_lim = 0.0
        # (ours) the emergency brake from the first cycle an object is inside the stopping distance
        # along the way the cart is moving now (its heading and steering), even where the chosen
        # candidate swerves round it: the limit the chosen trajectory gets would brake with the
        # service brake only, and the emergency brake would come a cycle or two later
        emergency = self._emergency_limit(state, seen)
        if emergency is not None and emergency.limit_mps < v_lim:
            v_lim, decel = emergency.limit_mps, emergency.decel_mps2
            local_reason = emergency.reason.value
        else:
            local_reason = local.speed.reason.value
        tight = self.tight_tracker is not None and (local.tight or give_way is not None)
        steer = (self.tight_tracker if tight else self.tracker).steer(state, path)
        t2 = time.perf_counter()
        v = state.speed_mps
        accel = cfg.speed_gain_per_s * (v_lim - v)
        accel = min(max(accel, -decel), veh.max_accel_mps2)
        if v_lim <= 1e-6:
            accel = -decel  # hold at a standstill
        self.last_timing = {
            "plan_ms": (t1 - t0) * 1e3,
            "control_ms": (t2 - t1) * 1e3,
            "speed_limit_mps": v_lim,
            "speed_reason": local_reason,
        }
        return to_action(accel, steer, veh)

    def _has_arrived(self, state: CartState) -> bool:
        """Whether the cart has arrived (StackConfig.arrival_to_go_m, arrival_offset_m): the env's rule,
        on the task's route as ``info["route_xy"]`` gives it."""
        if self._arrival is None:
            return False
        to_go_m, offset_m = self._arrival
        gx, gy = self.goal
        if math.hypot(state.x_m - gx, state.y_m - gy) > offset_m:
            return False
        return self._route.to_go_m(state.x_m, state.y_m) <= to_go_m

    # ------------------------------------------------------------------ give way (ours)
    def _give_way(self, state: CartState, objects: list[PerceivedObject], s0: float) -> GiveWay | None:
        """The give-way manoeuvre in progress (StackConfig.give_way): started where an oncoming
        vehicle and the room beside the lane call for it (``s0``: the cart's projection on its
        reference), ended once the vehicle has passed the cart's rear or is no longer perceived."""
        if self.give_way is None and not objects:
            return None
        ref = self.reference
        h = float(np.interp(s0, ref.s_m, self.lattice.reference_heading(ref)))
        u = np.array([math.cos(h), math.sin(h)])
        nrm = np.array([-u[1], u[0]])
        if self.give_way is not None:
            gw = self.give_way
            tgt = _same_object(gw.target, objects)
            if tgt is not None:
                gw.target = tgt
                rel = np.array([tgt.x_m - state.x_m, tgt.y_m - state.y_m])
                if float(rel @ u) >= -(self.vehicle.rear_overhang_m + tgt.bounding_radius_m + 0.3):
                    return gw
            if _arc_position(gw.path, state) < gw.shift_end_s_m:
                return gw  # passed already: the shift is finished all the same, the cart aligned in its lane
            self.give_ways[-1] += f"; done at t = {self._t:.1f} s"
            self.give_way = None
            return None
        cfg, veh = self.config, self.vehicle
        for o in sorted(objects, key=lambda o: math.hypot(o.x_m - state.x_m, o.y_m - state.y_m)):
            v = np.array([o.vx_mps, o.vy_mps])
            speed = float(np.hypot(*v))
            if speed < 0.2 or float(v @ -u) < speed * math.cos(math.radians(cfg.give_way_heading_deg)):
                continue  # not coming at the cart along its lane
            rel = np.array([o.x_m - state.x_m, o.y_m - state.y_m])
            along, lat = float(rel @ u), float(rel @ nrm)
            o_half = 0.5 * o.width_m if o.radius_m is None else o.radius_m
            if not 0.0 < along < cfg.give_way_range_m or abs(lat) > veh.half_width_m + o_half + cfg.give_way_gap_m:
                continue
            best = self._give_way_shift(state, s0, o, along, lat, speed)
            if best is None:
                continue
            room, side, d, path, shift = best
            why = (f"give way: an oncoming {o.kind} {along:.1f} m ahead, {d:.2f} m to the "
                   f"{'left' if side > 0 else 'right'} ({room:.2f} m of room)")
            self.give_ways.append(f"t = {self._t:.1f} s: {why}")
            self.give_way = GiveWay(path, shift, o, why)
            return self.give_way
        return None


    def _give_way_shift(self, state: CartState, s0: float, o: PerceivedObject, along: float, lat: float,
                        speed: float) -> tuple | None:
        """The give-way shift for object ``o`` (``along`` ahead, ``lat`` beside the lane, at ``speed``):
        (room, side, offset, path, run) of the shortest run that is done before it arrives and clears
        the map, on the side with more room; None where none does."""
        cfg, veh, ref = self.config, self.vehicle, self.reference
        o_half = 0.5 * o.width_m if o.radius_m is None else o.radius_m
        o_len = 0.5 * o.length_m if o.radius_m is None else o.radius_m
        best = None
        heading_u = self.lattice.reference_heading(ref)
        lat_cfg = self.lattice.config  # the lattice's margin rule: the margin, less its tolerance
        for shift in cfg.give_way_shift_m:
            for delay in cfg.give_way_delays_m:
                # the shift done before it arrives: at the manoeuvre's speed, while it closes
                run = delay + shift
                if along - veh.front_from_rear_axle_m - o_len < run + speed * run / cfg.give_way_speed_mps + 0.5:
                    break
                for side in (1.0, -1.0):
                    d = veh.half_width_m + o_half + cfg.give_way_gap_m + max(0.0, side * lat)
                    path = _shift_path(ref, heading_u, s0, state, side * d, shift, 2.0, delay)
                    if path is None:
                        continue
                    k_ok = float(np.abs(path.curvature_per_m).max()) <= 0.9 * veh.max_curvature_per_m
                    room = float(self._body(path.x_m, path.y_m, path.heading_rad).min())
                    if k_ok and room >= lat_cfg.static_margin_m - lat_cfg.margin_tolerance_m and (
                            best is None or room > best[0]):
                        best = (room, side, d, path, run)
                if best is not None:
                    break
            if best is not None:
                break
        return best

    # ------------------------------------------------------------------ parked vehicles (ours)
    def _parked_view(self, objects: list[PerceivedObject]) -> tuple[OccupancyGrid, list[PerceivedObject]]:
        """Keep count of the vehicles standing still (StackConfig.parked_after_s) and end the parking
        of those that moved or left their place; the grid to plan on (the map, with the vehicles
        still parked drawn in) and the objects to plan round (the others)."""
        cfg = self.config
        standing_v = self.lattice.config.standing_speed_mps
        now: dict[int, tuple[float, float, float]] = {}
        for o in objects:
            if o.kind == "person" or o.track_id < 0 or math.hypot(o.vx_mps, o.vy_mps) >= standing_v:
                continue
            prev = self._standing.get(o.track_id)
            same = prev is not None and math.hypot(o.x_m - prev[1], o.y_m - prev[2]) <= cfg.parked_tolerance_m
            now[o.track_id] = prev if same else (self._t, o.x_m, o.y_m)
        self._standing = now
        self._parked = {k: v for k, v in self._parked.items() if now.get(k) == v}
        self._parked_now = [o for o in objects if o.track_id in self._parked]
        if not self._parked_now:
            return self.grid, objects
        return self._parked_grid(self._parked_now), [o for o in objects if o.track_id not in self._parked]

    def _parked_grid(self, vehicles: list[PerceivedObject]) -> OccupancyGrid:
        """The map with these vehicles' footprints drawn in as named obstacles (cached per set)."""
        key = frozenset((o.track_id, self._standing[o.track_id]) for o in vehicles)
        grid = self._parked_grids.get(key)
        if grid is None:
            named = list(self.grid.named_obstacles)
            named += [(f"parked {o.kind} (track {o.track_id})", footprint_polygon(o)) for o in vehicles]
            grid = OccupancyGrid.from_polygons([g for _, g in named], self.grid.bounds_m, self.grid.resolution_m,
                                               [n for n, _ in named])
            self._parked_grids[key] = grid
        return grid

    def _park(self, state: CartState, local: LocalPlan, seen: list[PerceivedObject]
              ) -> tuple[LocalPlan, OccupancyGrid, list[PerceivedObject]] | None:
        """At a standstill with no free candidate and a candidate colliding with an object: take the
        vehicles among those objects that have stood still long enough (StackConfig.parked_after_s) as
        parked where the lattice then finds a free candidate on the map with them drawn in. Returns
        that plan, the grid and the objects still planned round, or None (nothing changes)."""
        cfg = self.config
        if local.feasible or local.infeasible_reason == "end of reference reached":
            return None
        c = local.candidates
        if c is None or not (c.valid.any() and c.collides_objects[c.valid].any()):
            return None
        new = [o for o in seen if o.track_id in self._standing
               and self._t - self._standing[o.track_id][0] >= cfg.parked_after_s]
        if not new:
            return None
        key = frozenset(o.track_id for o in new)
        if self._park_tried is not None and self._park_tried[0] == key and self._t - self._park_tried[1] < 1.0:
            return None  # tried with these less than a second ago: the cart has not moved since
        self._park_tried = (key, self._t)
        grid = self._parked_grid(self._parked_now + new)
        rest = [o for o in seen if o.track_id not in key]
        trial = copy.copy(self.lattice)  # its warm start is kept only where the trial is taken
        plan_ = trial.plan(state, self.reference, rest, grid)
        how = "on its path"
        replan = None
        if not plan_.feasible and self._via is not None and self._replans < cfg.max_replans:
            # the path itself runs into the vehicle: a replan round it from the pose, on the map with it
            replan = self._replan_on(state, local, grid)
            if replan is not None:
                trial.reset()
                plan_ = trial.plan(state, replan[0], rest, grid)
                how = f"on a path replanned round it ({replan[1].length_m:.1f} m)"
        if not plan_.feasible:
            return None
        self.lattice = trial
        if replan is not None:
            ref, path, via_left, check = replan
            self._replans += 1
            self.replans.append(f"t = {self._t:.1f} s: blocked by a parked vehicle at ({state.x_m:.2f}, "
                                f"{state.y_m:.2f}); replanned round it from the pose ({path.length_m:.1f} m)")
            self._take_path(path, ref, via_left, check, reset_lattice=False)
        for o in new:
            self._parked[o.track_id] = self._standing[o.track_id]
            self.parked.append(f"t = {self._t:.1f} s: {o.kind} (track {o.track_id}) standing at ({o.x_m:.2f}, "
                               f"{o.y_m:.2f}) since t = {self._standing[o.track_id][0]:.1f} s, planned past as "
                               f"map geometry {how}")
        self._parked_now = self._parked_now + new
        return plan_, grid, rest

    def _replan_on(self, state: CartState, local: LocalPlan, grid: OccupancyGrid):
        """A global replan from the pose through the via points still ahead, on ``grid``, without
        taking it: (its reference, the path, the via points, its check), or None where it fails or
        is not drivable."""
        via_left = via_ahead(self.reference, np.asarray(self._via, dtype=float).reshape(-1, 2), local.reference_s_m)
        kept = self.global_result
        try:
            path = self.plan_global(state, via_left, grid)
            check = self.global_result.check
        except PlanningError:
            self.global_result = kept
            return None
        if not check.drivable:
            self.global_result = kept
            return None
        return path.resample(self.config.reference_spacing_m), path, via_left, check

    def _take_path(self, path: Path, ref: Path, via_left: np.ndarray, check, reset_lattice: bool = True) -> None:
        """Drive ``path`` (its reference ``ref``) from now on: a recovery replan's result."""
        self.global_path = path
        self._via = via_left  # the new reference passes these, in order
        self.global_report = {"source": f"replanned at t = {self._t:.1f} s", **check.as_dict()}
        self.reference = ref
        if reset_lattice:
            self.lattice.reset()
        self.tracker.reset()
        if self.tight_tracker is not None:
            self.tight_tracker.reset()
        self._stuck_since = None

    def _blocked_by_geometry(self, state: CartState, local: LocalPlan, objects: list[PerceivedObject]) -> bool:
        """No free candidate because of the map alone: every valid candidate collides with the map
        and none with an object (or none converged), and no object is near (ours)."""
        if local.feasible or local.infeasible_reason == "end of reference reached":
            return False
        c = local.candidates
        valid = c.valid
        if valid.any() and (c.collides_objects[valid].any() or not c.collides_static[valid].all()):
            return False
        near = self.config.stuck_object_clearance_m
        return not any(math.hypot(o.x_m - state.x_m, o.y_m - state.y_m) - o.bounding_radius_m < near
                       for o in objects)

    def _recover(self, state: CartState, local: LocalPlan, grid: OccupancyGrid | None = None) -> None:
        """Replan globally from the cart's pose through the via points still ahead (on ``grid``: the
        map with the parked vehicles drawn in; None: the map), or give up."""
        cfg = self.config
        since = self._stuck_since if self._stuck_since is not None else self._t
        why = (f"stuck: {local.infeasible_reason or 'no free candidate'} at ({state.x_m:.2f}, {state.y_m:.2f}) "
               f"since t = {since:.1f} s")
        if self._via is None:
            self.failure = (f"{why} (a coverage plan is not replanned: a replan from the pose to the goal would "
                            "skip the aisles still ahead)")
            return
        if self._replans >= cfg.max_replans:
            self.failure = f"{why} (after {self._replans} global replan(s))"
            return
        via = np.asarray(getattr(self, "_via", np.asarray([self.goal])), dtype=float).reshape(-1, 2)
        via_left = via_ahead(self.reference, via, local.reference_s_m)
        self._replans += 1
        try:
            path = self.plan_global(state, via_left, grid)
            check = self.global_result.check
        except PlanningError as e:
            self.failure = f"{why}; the replan from there failed: {e}"
            return
        if not check.drivable:
            self.failure = f"{why}; the replan from there is not drivable: " + "; ".join(check.problems)
            return
        self.replans.append(f"t = {self._t:.1f} s: {why}; replanned from the pose ({path.length_m:.1f} m)")
        self._take_path(path, path.resample(cfg.reference_spacing_m), via_left, check)

    def _emergency_limit(self, state: CartState, objects: list[PerceivedObject]) -> SpeedLimit | None:
        """The speed limit along the cart's present motion (an arc of its heading and steering, as
        long as the service-brake stop plus the stop margin and 1 m) where that needs the emergency
        brake, else None (ours)."""
        if not objects or state.speed_mps <= 1e-3 or not self.config.emergency_on_motion:
            return None
        veh, sc = self.vehicle, self.lattice.config.speed
        v = state.speed_mps
        length = v * sc.reaction_time_s + v * v / (2.0 * veh.service_brake_mps2) + sc.stop_margin_m + 1.0
        n = max(3, int(math.ceil(length / 0.1)) + 1)
        k = state.curvature_per_m(veh.wheelbase_m)
        x, y, h, kk, s = _motion_arc_kernel(state.x_m, state.y_m, state.heading_rad, k, length, n)
        gaps = corridor_gaps(x, y, h, s, objects, veh, sc)  # the arc as a Path only where an object is on it
        if not np.isfinite(gaps.gap_m).any():
            return None
        lim = self.lattice.speed_limiter.limit(state, Path(x, y, h, kk, s), objects, gaps=gaps)
        return lim if lim.reason == SpeedReason.EMERGENCY else None

    @staticmethod
    def _motion_arc_reference(x0: float, y0: float, h0: float, k: float, length: float, n: int):
        """:func:`_motion_arc_kernel` in numpy (the readable form): the arc of curvature ``k`` from
        the pose ``(x0, y0, h0)``, ``n`` samples over ``length``, as :class:`Path`'s arrays."""
        s = np.linspace(0.0, length, n)
        h = h0 + k * s
        if abs(k) > 1e-9:
            x = x0 + (np.sin(h) - math.sin(h0)) / k
            y = y0 - (np.cos(h) - math.cos(h0)) / k
        else:
            x = x0 + s * math.cos(h0)
            y = y0 + s * math.sin(h0)
        return x, y, (h + math.pi) % (2 * math.pi) - math.pi, np.full(len(s), k), s

    @property
    def reference_xy(self) -> np.ndarray | None:
        """The path this policy follows (world frame, (N, 2)): the harness measures the tracking
        error against it. None before :meth:`reset`."""
        return None if self.global_path is None else self.global_path.xy

    # ------------------------------------------------------------------ for the renderer
    def overlay(self) -> dict[str, np.ndarray]:
        """What it planned, as world-frame polylines: the global path and the chosen trajectory."""
        out: dict[str, np.ndarray] = {}
        if self.global_path is not None:
            out["global"] = self.global_path.xy
        if self.last_plan is not None and self.last_plan.trajectory is not None:
            out["local"] = self.last_plan.trajectory.xy
        return out


__all__ = ["PaperStack", "PlanningError", "StackConfig", "cart_state", "to_action", "vehicle_from_config"]


@njit(cache=True)
def _motion_arc_kernel(x0, y0, h0, k, length, n):  # pragma: no cover - compiled
    """The cart's present motion as an arc, as :meth:`PaperStack._motion_arc_reference`: x, y,
    heading (wrapped), curvature and arc length at ``np.linspace(0, length, n)``'s points."""
    x = np.empty(n)
    y = np.empty(n)
    hw = np.empty(n)
    kk = np.full(n, k)
    s = np.empty(n)
    step = length / (n - 1)
    sin0, cos0 = math.sin(h0), math.cos(h0)
    for i in range(n):
        if i == n - 1:
            si = length
        elif step == 0:
            si = i / (n - 1) * length + 0.0
        else:
            si = i * step + 0.0
        s[i] = si
        h = h0 + k * si
        if abs(k) > 1e-9:
            x[i] = x0 + (math.sin(h) - sin0) / k
            y[i] = y0 - (math.cos(h) - cos0) / k
        else:
            x[i] = x0 + si * cos0
            y[i] = y0 + si * sin0
        hw[i] = (h + math.pi) % (2 * math.pi) - math.pi
    return x, y, hw, kk, s
