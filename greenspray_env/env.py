"""The Gymnasium environment: a spray cart in a greenhouse, among people and AGVs."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from greenspray_env.actions import check_action_mode, speed_to_accel_action
from greenspray_env.actors import ActorSpec, make_actors, start_body_problem
from greenspray_env.cart import Cart, CartConfig, action_to_controls
from greenspray_env.geometry import rect_corners
from greenspray_env.layout import Layout, LayoutError, build_layout, default_house
from greenspray_env.observation import ObservationBlocks, observation_config
from greenspray_env.reward import REWARD_MODES, CriteriaReward, criteria_config
from greenspray_env.route import Route, route_from
from greenspray_env.safety import SafetyConfig, SafetyMonitor
from greenspray_env.sensors import Lidar, SensorConfig, perceive
from greenspray_env.validation import check_fields
from greenspray_env.world import World

#: ``info_level``: "full" (default) or "minimal", the step info for training (no copies of big dicts).
INFO_LEVELS = ("full", "minimal")
MINIMAL_INFO_KEYS = ("time_s", "is_success", "cost", "contact", "reward_terms")

#: The default task: from the depot along aisle 0 to its far (east) end.
DEFAULT_ROUTE = ((2.0, 0.8), (27.5, 0.8))
DEFAULT_CORNER_RADIUS_M = 1.3
#: config fields that cannot change mid-episode (the cart's pymunk body, the clock the episode's
#: length is counted in); a config set with other values there is refused at the next step (it takes
#: effect at a reset)
FIXED_MID_EPISODE = {
    "cart_config": ("length_m", "width_m", "rear_overhang_m", "mass_kg"),
    "sim_config": ("physics_hz", "control_hz"),
}
#: config fields fixed when the env is made: they set the observation space's shape, which Gymnasium
#: (and vector envs, SB3) take as fixed after ``make``; a config set with another value there is
#: refused, mid-episode and at reset (make a new env with it)
FIXED_AT_CONSTRUCTION = {"sensor_config": ("n_beams",)}
#: the configs an episode runs on, in the order of ``GreenhouseEnv._configs``
CONFIG_NAMES = ("cart_config", "sensor_config", "safety_config", "reward_config", "sim_config")
#: the constructor's argument of each config
_ARGUMENT_OF = {"cart_config": "cart", "sensor_config": "sensors", "safety_config": "safety",
                "reward_config": "reward", "sim_config": "sim"}


@dataclass(frozen=True)
class SimConfig:
    physics_hz: float = 50.0  # ours
    control_hz: float = 10.0  # ours
    terminate_on_contact: bool = True
    goal_tolerance_m: float = 0.3  # ours: distance to go along the route that counts as arrived
    goal_max_offset_m: float = 0.5  # ours: and no farther than this from the route's end
    curvature_lookahead_m: tuple[float, ...] = (1.0, 3.0, 5.0)  # ours: observation features
    cross_track_scale_m: float = 2.0  # ours: normalisation of the cross-track feature

    def __post_init__(self) -> None:
        check_fields(
            self,
            positive=("goal_tolerance_m", "goal_max_offset_m", "cross_track_scale_m"),
            # at most 1000 substeps per control step, at most 100 steps per simulated second (ours)
            ranges={"physics_hz": (1e-3, 1e4), "control_hz": (1e-3, 100.0)},
        )
        ratio = self.physics_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"SimConfig: physics_hz ({self.physics_hz}) must be a whole multiple of control_hz ({self.control_hz})"
            )

    @property
    def substeps(self) -> int:
        return int(round(self.physics_hz / self.control_hz))

    @property
    def dt_control_s(self) -> float:
        return 1.0 / self.control_hz

    @property
    def dt_physics_s(self) -> float:
        return 1.0 / self.physics_hz


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (all ours); each term is reported in ``info["reward_terms"]``."""

    progress_per_m: float = 1.0  # + per metre of route progress
    goal: float = 10.0  # + once, on arrival
    contact: float = 10.0  # - once, on contact
    safety_zone: float = 0.5  # - per second moving at full speed inside the 2 m zone (scaled by depth)
    violation: float = 1.0  # - per second with cost = 1
    lateral_per_m2: float = 0.5  # - per second per squared metre of cross-track error
    # - per second of (jerk / 1 m/s^3)^2. One step of braking is a jerk of 5-25 m/s^3; at 0.05 the
    # paper's stack driving leader-agv correctly scored -26.3 (-56.2 of it jerk) against -7.9 for
    # cruising into the AGV, so 0.005: the stack scores above creeping and crashing in every scenario
    harsh_accel: float = 0.005
    harsh_steer: float = 0.05  # - per second of (steer rate / max steer rate)^2
    time: float = 0.05  # - per second

    def __post_init__(self) -> None:
        check_fields(self)  # every weight finite and >= 0 (0 drops the term; the sign is in the term)


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything one episode is made of (what a scenario draws for each seed)."""

    layout: Layout
    route: Route
    start_pose: tuple[float, float, float]  # rear-axle x, y (m), heading (rad)
    start_speed_mps: float = 0.0
    actors: tuple[ActorSpec, ...] = ()
    cruise_speed_mps: float = 4.0 / 3.6
    name: str = "greenhouse"
    #: uniform start noise drawn at reset: (along the heading m, across it m, heading rad)
    start_jitter: tuple[float, float, float] = (0.0, 0.0, 0.0)
    meta: Mapping[str, Any] = field(default_factory=dict)


class EpisodeSource:
    """What the env asks for an episode each reset; a scenario implements ``sample``."""

    def sample(self, rng: np.random.Generator, scenario_seed: int | None = None) -> EpisodeSpec:  # pragma: no cover
        raise NotImplementedError


#: ``route_start``: the cart's rear axle starts more than this far from every actor's start (ours)
ROUTE_START_ACTOR_GAP_M = 2.5

#: The keys ``reset(options=...)`` takes (an :class:`EpisodeSource` may add its own in ``reset_options``).
RESET_OPTIONS = {
    "scenario_seed": "a whole number >= 0: draws the scenario's variant from its own generator",
    "route_start": "a fraction of the route in [0, 1), or 'random': the cart starts on the route there",
}


def _check_reset_options(options: Any, extra: Sequence[str] = ()) -> dict[str, Any]:
    """``options`` as a dict, or ``ValueError``/``TypeError`` naming the option at fault."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"reset options must be a dict (or None), got {type(options).__name__} {options!r:.60}")
    valid = set(RESET_OPTIONS) | set(extra)
    unknown = sorted(str(k) for k in options if k not in valid)
    if unknown:
        raise ValueError(f"unknown reset option(s) {unknown}; valid: {sorted(valid)}")
    seed = options.get("scenario_seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0):
        raise ValueError(f"reset option scenario_seed must be a whole number >= 0 (or None), got {seed!r:.60}")
    return dict(options)


def _action_values(action: Any) -> tuple[float, float]:
    """The two commands of an action of shape (2,) of real numbers, or ``ValueError`` saying what is wrong."""
    try:
        shape = np.shape(action)
    except ValueError:  # ragged nesting
        shape = None
    if shape != (2,):
        raise ValueError(f"action must have shape (2,) [u_accel, u_steer], got shape {shape}: {action!r:.80}")
    if isinstance(action, np.ndarray):
        if action.dtype.kind not in "iuf":
            raise ValueError(f"action must hold real numbers, got dtype {action.dtype}: {action!r:.80}")
        values = action.tolist()
    else:
        values = list(action)
        for v in values:
            if isinstance(v, bool | np.bool_) or not isinstance(v, int | float | np.integer | np.floating):
                raise ValueError(f"action must hold real numbers, got {type(v).__name__} {v!r:.40} in {action!r:.80}")
    u_a, u_s = float(values[0]), float(values[1])
    if not (math.isfinite(u_a) and math.isfinite(u_s)):
        raise ValueError(f"action contains NaN or inf: {action!r}")
    return u_a, u_s


def _three_numbers(value: Any, name: str, what: str) -> tuple[float, float, float]:
    """``value`` as three finite floats, or ``ValueError`` naming the argument ``name``."""
    try:
        items = list(value)
    except TypeError:
        items = None
    ok = items is not None and len(items) == 3 and all(
        isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool | np.bool_)
        and math.isfinite(v) for v in items)
    if not ok:
        raise ValueError(f"{name} must be three finite numbers {what}, got {value!r:.80}")
    return (float(items[0]), float(items[1]), float(items[2]))


def _config(cls, value, name: str):
    """A config object from an instance, a mapping of overrides, or None (defaults)."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        valid = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - valid)
        if unknown:
            raise ValueError(f"unknown {name} option(s) {unknown}; valid: {sorted(valid)}")
        return replace(cls(), **value)
    raise TypeError(f"{name} must be a {cls.__name__} or a mapping of its fields, got {type(value).__name__}")


def sum_terms(terms: dict[str, float]) -> float:
    """A step's reward: its terms added one after the other, in order (Python 3.11's ``sum`` of
    floats; from 3.12 ``sum`` compensates, which the native vector env's kernels, adding in order,
    would not match)."""
    total = 0.0
    for v in terms.values():
        total += v
    return total


def episode_steps(length_s: float, control_hz: float) -> int:
    """Control steps of an episode of ``length_s`` seconds at ``control_hz`` (rounded, at least one;
    at 10 Hz the scenario loader's ``max_episode_steps``)."""
    return max(1, int(round(length_s * control_hz)))


def _actor_problems(ep: EpisodeSpec, hits: Callable[[Any], list], cart_region: Any) -> list[str]:
    """:meth:`GreenhouseEnv._check_task` for the actors: start, legs (touching an edge is allowed),
    speeds (``greenspray_env.limits``), nothing on the cart's start region or on each other."""
    import shapely

    from greenspray_env.limits import LIMITS

    lay, problems = ep.layout, []
    regions = []
    for i, a in enumerate(ep.actors):
        w = f"actors[{i}]"
        vmax = LIMITS.max_speed_mps(a.kind)
        who = "an AGV" if a.kind == "agv" else "a person"
        speeds = [("speed_mps", a.speed_mps), ("initial_speed_mps", a.initial_speed_mps)]
        speeds += [(f"events[{j}].value", e.value) for j, e in enumerate(a.events) if e.action == "speed"]
        speeds += [(f"events[{j}].speed_mps", e.speed_mps) for j, e in enumerate(a.events) if e.speed_mps]
        problems += [f"{w}.{k}: {v:g} m/s is above {vmax:g} m/s, the fastest {who} moves here "
                     "(greenspray_env.limits)" for k, v in speeds if v > vmax + 1e-9]
        x0, y0 = a.route[0]
        p = start_body_problem(lay, hits, a, x0, y0)
        if p:
            problems.append(f"{w}.route[0]: the actor starts at an invalid place: {p}")
        r = a.radius_m if a.kind == "person" else 0.5 * a.width_m
        for j in range(1, len(a.route)):
            leg = shapely.LineString([a.route[j - 1], a.route[j]]).buffer(r - 1e-6)  # touching an edge is fine
            where = f"{w}.route[{j}]"
            if not lay.in_hall(leg):
                problems.append(f"{where}: the leg {a.route[j - 1]} -> {a.route[j]} runs through a wall "
                                f"(swept {r:.2f} m either side)")
            problems += [f"{where}: the leg {a.route[j - 1]} -> {a.route[j]} runs through {k} '{b.name}'"
                         for k, b in hits(leg)]
        if a.kind == "person":
            shape = shapely.Point(x0, y0).buffer(a.radius_m)
        else:
            h = math.atan2(a.route[1][1] - y0, a.route[1][0] - x0) if len(a.route) > 1 else 0.0
            shape = shapely.Polygon(rect_corners(x0, y0, h, 0.5 * a.length_m, 0.5 * a.length_m, 0.5 * a.width_m))
        if shape.intersects(cart_region):
            problems.append(f"{w}.route[0]: '{a.name}' stands on the cart's start footprint at t = 0 (somewhere in "
                            "the start jitter): a contact before the first step")
        problems += [f"{w}.route[0]: '{a.name}' overlaps actors[{k}] '{b.name}' at t = 0"
                     for k, b, other in regions if other.intersects(shape)]
        regions.append((i, a, shape))
    return problems


class GreenhouseEnv(gym.Env):
    """
    ## Description
    An Ackermann-steered spray cart (1.20 m x 0.85 m, wheelbase 0.79 m; Zhou et al., Vehicles 2025)
    drives the aisles and headlands of a greenhouse among crop beds, pillars, clutter, walking
    people and AGVs. The world is simulated with pymunk at 50 Hz under a 10 Hz control step. The
    task is to follow a route (a polyline) to its end without contact and keeping the safety
    distances of the paper (2.0 m slow-down, >= 1.2 m stop margin, >= 1.0 m following gap).

    ## Observation Space
    ``Box(float32)`` of ``n_beams + 10`` values, all bounded:

    | index | field | unit | range |
    | --- | --- | --- | --- |
    | 0 .. n_beams-1 | lidar range / max range, beam 0 pointing backwards, counter-clockwise | - | [0, 1] |
    | n_beams + 0 | speed / max speed | - | [0, 1] |
    | n_beams + 1 | front-wheel angle / max steer | - | [-1, 1] |
    | n_beams + 2 | realised acceleration / emergency brake | - | [-1, 1] |
    | n_beams + 3 | cross-track error / 2 m (positive: cart left of the route) | - | [-1, 1] |
    | n_beams + 4, 5 | sin, cos of heading error (cart heading minus route heading) | - | [-1, 1] |
    | n_beams + 6 .. 8 | route curvature 1, 3, 5 m ahead x min turning radius | - | [-1, 1] |
    | n_beams + 9 | distance to go / route length | - | [0, 1] |

    Optional blocks follow (``observation={"blocks": [...]}``, default none; the RL recipes use
    all of :data:`greenspray_env.observation.RECOMMENDED_BLOCKS`): ``lookahead`` (route points
    0.5-8 m ahead in the cart's frame, with headings), ``objects`` (the 4 nearest perceived
    objects in the cart's frame: position, relative velocity, size, kind; padded), ``prev_action``,
    ``cruise``. Layout and scales: :mod:`greenspray_env.observation`.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: ``[u_accel, u_steer]``. ``u_accel >= 0`` asks for
    ``u_accel * 0.5 m/s^2``, ``u_accel < 0`` for ``u_accel * 2.5 m/s^2`` of braking; ``u_steer``
    asks for a front-wheel angle of ``u_steer * 35 deg``, reached at <= 60 deg/s. Out-of-range
    values are clipped; NaN or inf raises ``ValueError``.
    (:func:`greenspray_env.cart.action_to_controls` and its inverse implement the mapping.)
    ``action_mode="speed"``: ``u_accel`` is instead a speed setpoint ``(u + 1) / 2 * max speed``,
    tracked within the acceleration and braking limits (:mod:`greenspray_env.actions`).

    ## Transition Dynamics
    Kinematic bicycle at the rear axle (paper Eq. 8, 10), exact over each 20 ms substep, with
    acceleration, braking, steering-angle and steering-rate limits from :class:`CartConfig`.
    Actors follow scripted routes and timed events. Contacts are detected by pymunk every substep.

    ## Reward
    Sum of the terms of :class:`RewardConfig`, each in ``info["reward_terms"]``: progress along
    the route, a goal bonus, a contact penalty, penalties for moving inside the 2 m zone, for
    violations (``cost``), for cross-track error and for harsh acceleration and steering, and a
    small time penalty. ``reward_mode="criteria"`` (``reward`` then sets
    :class:`greenspray_env.reward.CriteriaRewardConfig`): progress counted up to the cruise speed,
    a bounded tracking bonus, a penalty for speed above the gap-dependent limit (0 at a predicted
    longitudinal gap of 1.2 m, cruise at >= 2 m), contact -50, and an optional truncation after
    ``stall_truncate_s`` standing with the way clear (``info["stalled"]``).

    ## Starting State
    The episode's start pose (default: the depot, facing +x); scenarios randomise it and the
    actors' scripts from the env's generator. Reset option ``route_start`` (a fraction of the
    route in [0, 1), or ``"random"``): start on the route there instead, for training on
    ``route`` and ``coverage``.

    ## Episode End
    ``terminated``: contact with anything (``info["contact"]``), or arrival at the route's end
    (``info["is_success"]``). ``truncated``: the time limit. An episode that gives its own length
    (a scenario's or a generated layout's ``meta["episode_length_s"]``) lasts
    :attr:`episode_steps` control steps, that length at the env's control rate; the scenario ids
    truncate there through :class:`EpisodeTimeLimit` (a ``TimeLimit`` whose limit follows the
    episode, which the native vector env reads too). ``GreenSpray/Greenhouse-v0`` has a fixed
    ``max_episode_steps`` (1000 steps; 100 s at the default 10 Hz).

    ## Info
    ``time_s``, ``cart`` (pose, speed, steer, accel), ``perception`` (tracked objects in range:
    ``track_id, kind, x_m, y_m, vx_mps, vy_mps, heading_rad, length_m, width_m, radius_m``),
    ``route`` (``s_m``, ``length_m``, ``cross_track_m``, ``heading_error_rad``, ``progress``),
    ``safety`` (footprint gaps ``gap_person_m, gap_agv_m, gap_crops_m, gap_static_m`` and
    longitudinal gaps ``long_gap_m, long_gap_person_m, long_gap_agv_m``), ``cost``,
    ``contact`` (the episode's first contact, ``{"kind", "name", "time_s"}``; ``{}`` before any:
    always a dict, so Gymnasium's ``SyncVectorEnv``/``AsyncVectorEnv`` can batch it),
    ``reward_terms``, ``is_success`` (at reset too: False and ``{}``). At reset also the static map a real cart would
    be given: ``route_xy``, ``layout``, ``cart_config``, ``cruise_speed_mps``, ``task``, and ``arrival``
    (the task's arrival rule, ``{"to_go_m", "offset_m"}``: SimConfig's ``goal_tolerance_m`` and
    ``goal_max_offset_m``).
    ``info_level="minimal"`` (for training): the step info holds only ``time_s``, ``is_success``,
    ``cost``, ``contact`` and ``reward_terms`` (vectorised envs copy the info every step).

    ## Arguments
    ```python
    import gymnasium as gym
    import greenspray_env
    env = gym.make("GreenSpray/Greenhouse-v0", cart={"max_speed_mps": 1.2},
                   sensors={"n_beams": 32}, render_mode="rgb_array")
    ```
    ``layout`` (a :class:`Layout` or a mapping of :func:`build_layout` arguments), ``route``
    (waypoints), ``start_pose``, ``actors`` (:class:`ActorSpec` list), ``cart``, ``sensors``,
    ``safety``, ``reward``, ``sim`` (config objects or mappings of overrides), ``episodes`` (an
    :class:`EpisodeSource`, e.g. a scenario, drawn from at each reset), ``action_mode``
    (``"accel"`` | ``"speed"``), ``observation`` (blocks), ``reward_mode`` (``"shaped"`` |
    ``"criteria"``), ``info_level`` (``"full"`` | ``"minimal"``); the defaults are v0's.
    A task given this way gets the scenario loader's checks (route and goal in free space, the
    start within 1 m of the route, actors' starts, legs and speeds, nothing on the cart at t = 0):
    ``LayoutError`` naming the argument. The default route is the default house's; with another
    ``layout`` give ``route`` too. An episode whose start or cruise speed is above the cart's
    ``max_speed_mps`` is refused at reset.

    ## Version History
    * v0: first release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        render_mode: str | None = None,
        layout: Layout | Mapping[str, Any] | None = None,
        route: Sequence[Sequence[float]] | Route | None = None,
        start_pose: Sequence[float] | None = None,
        actors: Sequence[ActorSpec] = (),
        cart: CartConfig | Mapping[str, Any] | None = None,
        sensors: SensorConfig | Mapping[str, Any] | None = None,
        safety: SafetyConfig | Mapping[str, Any] | None = None,
        reward: RewardConfig | Mapping[str, Any] | None = None,
        sim: SimConfig | Mapping[str, Any] | None = None,
        episodes: EpisodeSource | Callable[..., EpisodeSpec] | None = None,
        corner_radius_m: float = DEFAULT_CORNER_RADIUS_M,
        start_jitter: Sequence[float] = (0.3, 0.1, math.radians(3.0)),
        action_mode: str = "accel",
        observation: Any = None,
        reward_mode: str = "shaped",
        info_level: str = "full",
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not one of {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.cart_config: CartConfig = _config(CartConfig, cart, "cart")
        self.sensor_config: SensorConfig = _config(SensorConfig, sensors, "sensors")
        self.safety_config: SafetyConfig = _config(SafetyConfig, safety, "safety")
        if reward_mode not in REWARD_MODES:
            raise ValueError(f"reward_mode must be one of {list(REWARD_MODES)}, got {reward_mode!r}")
        if info_level not in INFO_LEVELS:
            raise ValueError(f"info_level must be one of {list(INFO_LEVELS)}, got {info_level!r}")
        self.action_mode = check_action_mode(action_mode)
        self.reward_mode, self.info_level = reward_mode, info_level
        if isinstance(observation, Mapping) and isinstance(observation.get("blocks"), str):  # not one per letter
            raise TypeError(f"observation blocks must be a list of names, got the string {observation['blocks']!r}")
        self.obs_config = observation_config(observation)
        self.reward_config = (
            criteria_config(reward) if reward_mode == "criteria" else _config(RewardConfig, reward, "reward")
        )
        self.sim_config: SimConfig = _config(SimConfig, sim, "sim")
        self._check_tunnelling()
        self._set_render_fps()
        self._episodes = episodes
        if episodes is None:
            if isinstance(layout, Mapping):
                layout = build_layout(**layout)
            lay = layout if layout is not None else default_house()
            if not isinstance(lay, Layout):
                raise TypeError(
                    f"layout must be a Layout or a mapping of build_layout arguments, got {type(lay).__name__}"
                )
            rt = route_from(route if route is not None else DEFAULT_ROUTE, corner_radius_m)
            if start_pose is None:
                h = float(rt.heading_rad[0])
                start_pose = (float(rt.xy[0, 0]), float(rt.xy[0, 1]), h)
            self._fixed = EpisodeSpec(
                lay,
                rt,
                _three_numbers(start_pose, "start_pose", "(x m, y m, heading rad) of the rear axle"),
                0.0,
                tuple(actors),
                start_jitter=_three_numbers(start_jitter, "start_jitter", "(along m, across m, heading rad)"),
            )
            self._check_task(self._fixed, default_route=route is None)  # wherever the jitter puts the start
        else:
            self._fixed = None
        n = self.sensor_config.n_beams
        #: the values of FIXED_AT_CONSTRUCTION's fields the observation space is built on
        self._built = {(name, f): getattr(getattr(self, name), f) for name, fs in FIXED_AT_CONSTRUCTION.items()
                       for f in fs}
        self._blocks = ObservationBlocks(self.obs_config, self.cart_config.max_speed_mps)  # (observation.py)
        self._n_base = n + 10
        self._n_obs = self._n_base + self._blocks.size
        low = np.concatenate([np.zeros(n), [0.0, -1, -1, -1, -1, -1, -1, -1, -1, 0], self._blocks.low])
        low = low.astype(np.float32)
        high = np.concatenate([np.ones(self._n_base, dtype=np.float32), self._blocks.high])
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._k_lookahead = [float(d) for d in self.sim_config.curvature_lookahead_m]
        if len(self._k_lookahead) != 3:
            raise ValueError("SimConfig.curvature_lookahead_m must hold exactly three distances")
        self._renderer = None
        self.overlay: dict[str, np.ndarray] = {}
        self.episode: EpisodeSpec | None = None
        self.world: World | None = None

    # ------------------------------------------------------------------ checks
    def _set_render_fps(self) -> None:
        """``metadata["render_fps"]``: the control rate (a frame per step; the class's 10 at the default)."""
        hz = self.sim_config.control_hz
        self.metadata = dict(type(self).metadata, render_fps=int(hz) if float(hz).is_integer() else hz)
        if getattr(self, "_renderer", None) is not None:  # a rate set since the window opened
            self._renderer.fps = self.metadata["render_fps"]

    def _check_tunnelling(self) -> None:
        step = self.cart_config.max_speed_mps * self.sim_config.dt_physics_s
        if step > 0.1:  # the thinnest solid thing is a 0.3 m pillar; a person is 0.6 m across
            raise ValueError(
                f"the cart could move {step:.3f} m in one physics substep (cart_config.max_speed_mps "
                f"{self.cart_config.max_speed_mps:g} m/s at sim_config.physics_hz {self.sim_config.physics_hz:g}); "
                "raise physics_hz so it stays below 0.1 m, or contacts could be missed"
            )

    @staticmethod
    def _jittered(ep: EpisodeSpec, ua: float, uc: float, uh: float) -> tuple[float, float, float]:
        x, y, h = ep.start_pose
        ja, jc, jh = ep.start_jitter
        c, s = math.cos(h), math.sin(h)
        return (x + ua * ja * c - uc * jc * s, y + ua * ja * s + uc * jc * c, h + uh * jh)

    def _check_task(self, ep: EpisodeSpec, default_route: bool) -> None:
        """The checks the scenario loader makes on a file (scenarios/loader.py, the same wording),
        for a task given to the constructor (``layout``, ``route``, ``start_pose``, ``actors``):
        the route's corridor and the cart at its end in free space, the start (at every end of the
        start jitter) within ``Limits.max_start_offset_m`` of the route, each actor's start, legs
        and speeds (``greenspray_env.limits``), and nothing on the cart or on each other at t = 0.
        ``LayoutError`` naming the argument of every problem."""
        import shapely  # local: only needed for these checks

        from greenspray_env.limits import LIMITS

        cfg, lay, route = self.cart_config, ep.layout, ep.route
        obstacles = lay.obstacles()
        tree = shapely.STRtree([b.polygon() for _, b in obstacles])

        def hits(geom) -> list[tuple[str, Any]]:
            return [obstacles[i] for i in sorted(tree.query(geom, predicate="intersects").tolist())]

        def footprint(x: float, y: float, h: float):
            return shapely.Polygon(rect_corners(x, y, h, cfg.rear_overhang_m, cfg.front_from_rear_axle_m,
                                                0.5 * cfg.width_m))

        problems: list[str] = []
        half_w = 0.5 * cfg.width_m
        corridor = shapely.LineString(route.xy).buffer(half_w - 1e-6)
        if not lay.in_hall(corridor):
            problems.append(f"route: the route's corridor ({half_w:.3f} m either side) runs through a wall")
        problems += [f"route: the route runs through {k} '{b.name}' (corridor {half_w:.3f} m either side)"
                     for k, b in hits(corridor)]
        xy = route.xy
        d = xy[-1] - xy[-2]
        gx, gy, gh = float(xy[-1, 0]), float(xy[-1, 1]), math.atan2(float(d[1]), float(d[0]))
        goal = footprint(gx, gy, gh)
        ends = ([] if lay.in_hall(goal) else ["the hall's wall"]) + [f"{k} '{b.name}'" for k, b in hits(goal)]
        problems += [f"route: the route ends at ({gx:.2f}, {gy:.2f}), heading {math.degrees(gh):.0f} deg, where the "
                     f"cart's body (front bumper {cfg.front_from_rear_axle_m:.3f} m beyond the rear axle) runs into "
                     f"{m}: end the route farther from it" for m in ends]
        line = shapely.LineString(xy)
        starts = [self._jittered(ep, ua, uc, uh) for ua in (-1.0, 1.0) for uc in (-1.0, 1.0) for uh in (-1.0, 1.0)]
        worst = max(starts, key=lambda p: line.distance(shapely.Point(p[0], p[1])))
        off = line.distance(shapely.Point(worst[0], worst[1]))
        if off > LIMITS.max_start_offset_m:
            problems.append(
                f"start_pose: the start ({worst[0]:.2f}, {worst[1]:.2f}) is {off:.2f} m from the route; the cart must "
                f"start within {LIMITS.max_start_offset_m:g} m of it (rear axle, at every end of the start jitter; "
                "greenspray_env.limits)")
        cart_region = shapely.MultiPolygon([footprint(*p) for p in starts]).convex_hull.buffer(0.01)
        problems += _actor_problems(ep, hits, cart_region)
        seen: set[str] = set()  # the start pose where the jitter puts it (as reset() will check it)
        for pose in starts:
            try:
                self._check_episode(replace(ep, actors=()), pose)
            except LayoutError as e:
                for m in e.problems:  # once per obstacle, at the first jittered pose that meets it
                    key = m.split(" puts ", 1)[-1]
                    if key not in seen:
                        seen.add(key)
                        problems.append(f"start_pose: {m}")
        if default_route and any(p.startswith(("route:", "start_pose:")) for p in problems):
            (x0, y0), (x1, y1) = DEFAULT_ROUTE
            problems.insert(0, f"route: not given, so the default route ({x0:g}, {y0:g}) -> ({x1:g}, {y1:g}) of "
                               "default_house() was used, which does not fit this layout: give route= (and "
                               "start_pose=, default: the route's start) for it")
        if problems:
            raise LayoutError(problems, "episode")

    def _check_episode(self, ep: EpisodeSpec, pose: tuple[float, float, float] | None = None) -> None:
        cfg = self.cart_config
        x, y, h = pose if pose is not None else ep.start_pose
        corners = rect_corners(x, y, h, cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m)
        problems = []
        import shapely  # local: only needed for this one check

        footprint = shapely.Polygon(corners)
        if not ep.layout.in_hall(footprint):
            problems.append(f"start pose ({x:.2f}, {y:.2f}, {math.degrees(h):.0f} deg) puts the cart outside the hall")
        bounds = footprint.bounds
        for kind, b in ep.layout.obstacles():
            if b.may_touch(bounds) and b.polygon().intersects(footprint):
                problems.append(f"start pose ({x:.2f}, {y:.2f}) puts the cart inside {kind} '{b.name}'")
        for a in ep.actors:
            p = ep.layout.point_problem(*a.route[0], radius_m=0.0)
            if p:
                problems.append(f"actor '{a.name}' starts at an invalid place: {p}")
        for what, v in (("start speed", ep.start_speed_mps), ("cruise speed", ep.cruise_speed_mps)):
            if v > cfg.max_speed_mps + 1e-9:  # the scenario loader refuses this in a file, too
                problems.append(f"the episode's {what} {v:.3f} m/s is above the cart's top speed "
                                f"(CartConfig.max_speed_mps = {cfg.max_speed_mps:g} m/s): the cart cannot drive it; "
                                f"give cart={{'max_speed_mps': >= {v:.3f}}}")
        if problems:
            raise LayoutError(problems, "episode")

    def _route_start_pose(self, ep: EpisodeSpec, where: Any) -> tuple[float, float, float]:
        """Reset option ``route_start``: start on the route at a fraction of its length (a number in
        [0, 1)) or at a uniformly drawn one (``"random"``, in [0, 0.9)), facing along it, with the
        episode's start jitter; a drawn place whose footprint is not free is drawn again (up to 20
        times, then the episode's own start). For training: actors keep their scripts, so use it on
        tasks without timed encounters (``route``, ``coverage``)."""
        if where == "random":
            tries = 20
        elif (isinstance(where, int | float | np.integer | np.floating) and not isinstance(where, bool | np.bool_)
              and 0.0 <= where < 1.0):
            tries = 1
        else:
            raise ValueError(f"reset option route_start must be a fraction in [0, 1) or 'random', got {where!r}")
        why = ""
        for _ in range(tries):
            frac = float(self.np_random.uniform(0.0, 0.9)) if where == "random" else float(where)
            px, py, ph, _ = ep.route.sample(frac * ep.route.length_m)
            on_route = replace(ep, start_pose=(float(px), float(py), float(ph)))
            pose = self._jittered(on_route, *self.np_random.uniform(-1.0, 1.0, 3))
            try:
                self._check_episode(ep, pose)
            except LayoutError as e:
                why = f"the cart does not fit on the route there ({'; '.join(e.problems)})"
                continue
            near = [(math.hypot(a.route[0][0] - pose[0], a.route[0][1] - pose[1]), a) for a in ep.actors]
            near = [(d, a) for d, a in near if d <= ROUTE_START_ACTOR_GAP_M]
            if not near:
                return pose
            d, a = min(near, key=lambda t: t[0])
            why = (f"the start ({pose[0]:.2f}, {pose[1]:.2f}) is {d:.2f} m from where {a.kind} '{a.name}' starts "
                   f"({a.route[0][0]:.2f}, {a.route[0][1]:.2f}); route_start keeps {ROUTE_START_ACTOR_GAP_M:g} m from "
                   "every actor's start: pick another fraction")
        if tries == 1:
            raise ValueError(f"reset option route_start={where}: {why}")
        x, y, h = ep.start_pose
        return x, y, h

    # ------------------------------------------------------------------ read-only views for policies
    @property
    def episode_steps(self) -> int | None:
        """Control steps of this episode's own length (``meta["episode_length_s"]`` at the control
        rate, at least one), or None where the episode gives no length (or before a reset)."""
        ep = self.episode
        length = dict(ep.meta).get("episode_length_s") if ep is not None else None
        if length is None:
            return None
        return episode_steps(float(length), self.sim_config.control_hz)

    @property
    def layout(self) -> Layout:
        return (self.episode or self._fixed or self._require_reset()).layout

    @property
    def route(self) -> Route:
        return (self.episode or self._fixed or self._require_reset()).route

    def _require_reset(self):
        raise RuntimeError("call reset() first: this env draws its layout and route per episode")

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start an episode. ``options``: see :data:`RESET_OPTIONS` (anything else is refused, named)."""
        options = _check_reset_options(options, getattr(self._episodes, "reset_options", ()))
        self.check_configs(mid_episode=False)  # configs set since the constructor checked them
        self._set_render_fps()
        self._take_feature_configs(self.cart_config, self.sim_config)
        super().reset(seed=seed)
        if self._episodes is None:
            ep = self._fixed
        else:
            sample = getattr(self._episodes, "sample", self._episodes)
            extra = {}
            if options.get("layout_seed") is not None:  # the Procedural ids: fix the generated layout
                if not getattr(self._episodes, "accepts_layout_seed", False):
                    raise ValueError("reset option 'layout_seed' needs an env on generated layouts "
                                     "(GreenSpray/Procedural-v0 and the GreenSpray/Procedural<Template>-v0 ids)")
                extra["layout_seed"] = options["layout_seed"]
            ep = sample(self.np_random, options.get("scenario_seed"), **extra)
            self._check_episode(ep)
        self.episode = ep
        x, y, h = ep.start_pose
        if any(ep.start_jitter):
            x, y, h = self._jittered(ep, *self.np_random.uniform(-1.0, 1.0, 3))
        if options.get("route_start") is not None:
            x, y, h = self._route_start_pose(ep, options["route_start"])
        self._cart = Cart(self.cart_config, x, y, h, ep.start_speed_mps)
        self._actors = make_actors(ep.actors)
        self.world = World(ep.layout, self._cart, self._actors, previous=self.world)
        segs, kinds = self.world.static_segments()
        self._lidar = Lidar(self.sensor_config, segs)
        self._monitor = SafetyMonitor(
            self.safety_config, segs, kinds, [a.kind for a in self._actors], [a.track_id for a in self._actors]
        )
        self._ep_configs = self._configs()
        self._route = ep.route
        self._route_idx, self._s, _ = ep.route.project(x, y)
        self._prev_accel = 0.0
        self._prev_action = (0.0, 0.0)
        self._criteria = None
        if self.reward_mode == "criteria":
            self._criteria = CriteriaReward(
                self.reward_config, self.cart_config.max_steer_rate_radps, self.sim_config.dt_control_s
            )
        if self._blocks.size:
            self._blocks.reset(ep.route.xy, ep.cruise_speed_mps)
        self._steps = 0
        self._ended: str | None = None  # why the episode ended ("contact", "arrived", "stalled"): step() refuses
        self._contact = None
        self._last_scan = None
        self.overlay = {}
        obs, info = self._observe()
        info["is_success"] = False  # (the step's keys: code that reads them right after reset finds them)
        info["reward_terms"] = {}  # no reward at reset
        # the static map a real cart would be given (read-only data; policies plan on it)
        info["route_xy"] = ep.route.xy.copy()
        info["route_waypoints"] = ep.route.waypoints.copy()
        info["layout"] = ep.layout
        info["cart_config"] = self.cart_config
        info["cruise_speed_mps"] = ep.cruise_speed_mps
        # the task's arrival rule (what ends it as arrived: SimConfig's tolerances), so a policy can hold there
        info["arrival"] = {"to_go_m": self.sim_config.goal_tolerance_m, "offset_m": self.sim_config.goal_max_offset_m}
        info["episode_name"] = ep.name
        info["task"] = dict(ep.meta).get("task", "goal")
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError(
                f"the episode has ended (at step {self._steps}: {self._ended}); call reset() before step()"
            )
        if isinstance(action, np.ndarray) and action.shape == (2,) and action.dtype.kind == "f":  # the common case
            u_a, u_s = float(action[0]), float(action[1])
            if not (math.isfinite(u_a) and math.isfinite(u_s)):
                raise ValueError(f"action contains NaN or inf: {action!r}")
        else:
            u_a, u_s = _action_values(action)
        self.sync_configs()
        u_a, u_s = min(max(u_a, -1.0), 1.0), min(max(u_s, -1.0), 1.0)
        self._prev_action = (u_a, u_s)
        if self.action_mode == "speed":  # (actions.py) the setpoint as the accel action that tracks it
            u_a = speed_to_accel_action(u_a, self._cart.speed, self.cart_config, self.sim_config.dt_control_s)
        accel_cmd, steer_target = action_to_controls(u_a, u_s, self.cart_config)
        sim = self.sim_config
        dt = sim.dt_physics_s
        cart = self._cart
        steer_before = cart.steer
        n_contacts = len(self.world.contacts)
        self.world.step(accel_cmd, steer_target, dt, sim.substeps, sim.terminate_on_contact)
        self._steps += 1
        new_contacts = self.world.contacts[n_contacts:]
        if new_contacts and self._contact is None:
            c = new_contacts[0]
            self._contact = {"kind": c.kind, "name": c.name, "time_s": c.time_s}
        s_before = self._s
        obs, info = self._observe()
        dtc = sim.dt_control_s
        jerk = (cart.accel - self._prev_accel) / dtc
        self._prev_accel = cart.accel
        steer_rate = (cart.steer - steer_before) / dtc
        info["cart"]["steer_rate_radps"] = steer_rate
        info["cart"]["jerk_mps3"] = jerk
        success = self._arrived()
        contact = bool(new_contacts)
        if self._criteria is not None:  # (reward.py)
            return self._step_criteria(obs, info, s_before, jerk, steer_rate, success, contact)
        rc = self.reward_config
        safety = info["safety"]
        zone = 0.0
        ds = self.safety_config.safety_distance_m
        if safety["long_gap_m"] < ds:
            zone = (ds - safety["long_gap_m"]) / ds * cart.speed / self.cart_config.max_speed_mps
        terms = {
            "progress": rc.progress_per_m * (self._s - s_before),
            "goal": rc.goal if success else 0.0,
            "contact": -rc.contact if contact else 0.0,
            "safety_zone": -rc.safety_zone * zone * dtc,
            "violation": -rc.violation * info["cost"] * dtc,
            "lateral": -rc.lateral_per_m2 * info["route"]["cross_track_m"] ** 2 * dtc,
            "harsh_accel": -rc.harsh_accel * jerk * jerk * dtc,
            "harsh_steer": -rc.harsh_steer * (steer_rate / self.cart_config.max_steer_rate_radps) ** 2 * dtc,
            "time": -rc.time * dtc,
        }
        reward = sum_terms(terms)
        info["reward_terms"] = terms
        info["is_success"] = success
        terminated = success or (contact and sim.terminate_on_contact)
        self._ended = ("arrived" if success else "contact") if terminated else None
        if self.render_mode == "human":
            self.render()
        if self.info_level == "minimal":
            info = {k: info[k] for k in MINIMAL_INFO_KEYS}
        return obs, reward, terminated, False, info

    def _configs(self) -> tuple:
        """The configs of :data:`CONFIG_NAMES` (spelt out: :meth:`step` asks for them every step)."""
        return (self.cart_config, self.sensor_config, self.safety_config, self.reward_config, self.sim_config)

    def sync_configs(self) -> None:
        """Configs set mid-episode (``env.unwrapped.cart_config = ...``, a vector env's ``set_attr``) take effect
        from the next step, whole: the cart drives on the new limits, the lidar scans with the new sensor
        config, the safety figures and the rewards use theirs, the observation its curvature distances
        (``sim_config.curvature_lookahead_m``: exactly three, else refused) and the ``cruise`` block its top
        speed, as if the episode had begun with them; the episode's state (pose, speed, clocks) carries on. A
        change to a field of :data:`FIXED_MID_EPISODE` is refused (ValueError naming it): set it before
        :meth:`reset`; one of :data:`FIXED_AT_CONSTRUCTION` is refused at reset too (:meth:`check_configs`). The
        cart's state is put inside a new cart config's limits at the change, not driven there
        (``Cart.set_config``): a speed above the new top speed becomes it, a steering angle beyond the new lock
        becomes the lock; the next step's realised acceleration and steering rate count from there. :meth:`step`
        calls this; the native vector env calls it on every sub-env after ``set_attr`` and ``call``."""
        now = self._configs()
        ep = getattr(self, "_ep_configs", None)
        if ep is None or self.world is None or all(a is b for a, b in zip(now, ep, strict=True)):
            return
        self.check_configs()
        cart, sensors, safety, reward, sim = now
        if cart is not ep[0]:
            self._cart.set_config(cart)
        if cart is not ep[0] or sim is not ep[4]:
            self._take_feature_configs(cart, sim)
        if sensors is not ep[1]:
            self._lidar = self._lidar.with_config(sensors)
        if safety is not ep[2]:
            self._monitor = self._monitor.with_config(safety)
        if self._criteria is not None and (reward is not ep[3] or cart is not ep[0]):
            self._criteria.retarget(reward, cart.max_steer_rate_radps)
        self._ep_configs = now

    def _take_feature_configs(self, cart: CartConfig, sim: SimConfig) -> None:
        """What the observation reads of the configs outside :meth:`_observe`: the curvature features'
        distances (``sim.curvature_lookahead_m``) and the ``cruise`` block's scale (``cart.max_speed_mps``);
        the native vector env's kernels take them from here."""
        self._k_lookahead = [float(d) for d in sim.curvature_lookahead_m]
        self._blocks.max_speed_mps = cart.max_speed_mps

    def check_configs(self, mid_episode: bool = True) -> None:
        """Refuse the env's configs as they are set now where it cannot run on them (``ValueError``, one
        line naming the field), changing nothing: a field of :data:`FIXED_AT_CONSTRUCTION` other than
        the env was made with (the observation space's shape: make a new env), one of
        :data:`FIXED_MID_EPISODE` other than the episode's (with ``mid_episode``, after a reset), and a
        cart and clock that could tunnel (the constructor's check). :meth:`sync_configs` and
        :meth:`reset` (``mid_episode=False``) call it; the native vector env's ``set_attr`` calls it on
        every sub-env before it keeps a value."""
        for (name, f), built in self._built.items():
            value = getattr(getattr(self, name), f)
            if value != built:
                raise ValueError(
                    f"{name}.{f} changed ({built!r} -> {value!r}): it sets the observation space's shape, fixed "
                    f"when the env is made; make a new env with it (e.g. gym.make(id, "
                    f"{_ARGUMENT_OF[name]}={{{f!r}: {value!r}}}))"
                )
        la = self.sim_config.curvature_lookahead_m
        if len(la) != 3:  # (the constructor's check: three features of the observation)
            raise ValueError(f"sim_config.curvature_lookahead_m must hold exactly three distances, got {la!r}")
        ep = getattr(self, "_ep_configs", None) if mid_episode and self.world is not None else None
        if ep is not None:
            for name, old, new in zip(CONFIG_NAMES, ep, self._configs(), strict=True):
                for f in FIXED_MID_EPISODE.get(name, ()):
                    if getattr(old, f) != getattr(new, f):
                        raise ValueError(
                            f"{name}.{f} changed mid-episode ({getattr(old, f)!r} -> {getattr(new, f)!r}): it "
                            f"cannot change before the episode ends (fixed mid-episode: "
                            f"{', '.join(FIXED_MID_EPISODE[name])}); call reset() to start an episode with it"
                        )
        self._check_tunnelling()

    def _step_criteria(self, obs, info, s_before, jerk, steer_rate, success, contact):
        """The end of :meth:`step` under ``reward_mode="criteria"`` (greenspray_env/reward.py)."""
        cart, gap = self._cart, info["safety"]["long_gap_m"]
        terms = self._criteria.terms(
            self._s - s_before, cart.speed, self.episode.cruise_speed_mps, info["route"]["cross_track_m"], gap,
            info["cost"], jerk, steer_rate, success, contact,
        )  # fmt: skip
        info["reward_terms"] = terms
        info["is_success"] = success
        terminated = success or (contact and self.sim_config.terminate_on_contact)
        truncated = not terminated and self._criteria.stalled(cart.speed, gap)
        self._ended = ("arrived" if success else "contact") if terminated else ("stalled" if truncated else None)
        if truncated:
            info["stalled"] = True
        if self.render_mode == "human":
            self.render()
        if self.info_level == "minimal":
            info = {k: info[k] for k in MINIMAL_INFO_KEYS if k in info} | ({"stalled": True} if truncated else {})
        return obs, sum_terms(terms), terminated, truncated, info

    # ------------------------------------------------------------------ observation & info
    def _arrived(self) -> bool:
        sim = self.sim_config
        gx, gy = self._route.goal_xy
        return (
            self._route.length_m - self._s <= sim.goal_tolerance_m
            and math.hypot(self._cart.x - gx, self._cart.y - gy) <= sim.goal_max_offset_m
        )

    def _observe(self):
        cart, cfg, sim, route = self._cart, self.cart_config, self.sim_config, self._route
        x, y, h = cart.x, cart.y, cart.heading
        self._route_idx, self._s, lateral = route.project(x, y, hint=self._route_idx)
        i = self._route_idx
        herr = float((h - route.heading_rad[i] + math.pi) % (2 * math.pi) - math.pi)
        actors = self.world.actor_table
        ranges = self._lidar.scan(x, y, h, actors, self.np_random)
        self._last_scan = ranges
        r_min = cfg.min_turn_radius_m
        k_ahead = [min(max(route.curvature_at_scalar(self._s + d) * r_min, -1.0), 1.0) for d in self._k_lookahead]
        obs = np.empty(self._n_obs, dtype=np.float32)
        n = len(ranges)
        # every feature is bounded by construction except the clipped ones (clipping the whole
        # vector with numpy costs more than all the rest of its assembly)
        obs[:n] = ranges / self.sensor_config.max_range_m
        obs[n] = cart.speed / cfg.max_speed_mps
        obs[n + 1] = cart.steer / cfg.max_steer_rad
        obs[n + 2] = min(max(cart.accel / cfg.emergency_brake_mps2, -1.0), 1.0)
        obs[n + 3] = min(max(lateral / sim.cross_track_scale_m, -1.0), 1.0)
        obs[n + 4] = math.sin(herr)
        obs[n + 5] = math.cos(herr)
        obs[n + 6 : n + 9] = k_ahead
        obs[n + 9] = (route.length_m - self._s) / route.length_m
        corners = rect_corners(x, y, h, cfg.rear_overhang_m, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m)
        safety = self._monitor.figures(
            corners, cfg.front_from_rear_axle_m, 0.5 * cfg.width_m, actors, route, i, self._s
        )
        contact_now = self._contact is not None
        if contact_now:
            key = {"person": "gap_person_m", "agv": "gap_agv_m", "bed": "gap_crops_m"}.get(self._contact["kind"])
            if key:
                safety[key] = 0.0
            safety["gap_static_m" if self._contact["kind"] not in ("person", "agv") else key] = 0.0
        sc = self.safety_config
        near = min(safety["gap_person_m"], safety["gap_agv_m"])
        cost = 1.0 if contact_now or (near < sc.cost_gap_m and cart.speed > sc.standstill_mps) else 0.0
        mount = self._lidar.mount(x, y, h)
        info = {
            "time_s": self.world.time_s,
            "cart": {
                "x_m": x,
                "y_m": y,
                "heading_rad": (h + math.pi) % (2 * math.pi) - math.pi,
                "speed_mps": cart.speed,
                "steer_rad": cart.steer,
                "accel_mps2": cart.accel,
                "odometer_m": cart.odometer_m,
            },
            "perception": perceive(self.sensor_config, mount, self._actors),
            "route": {
                "s_m": self._s,
                "length_m": route.length_m,
                "cross_track_m": lateral,
                "heading_error_rad": herr,
                "progress": self._s / route.length_m,
                "index": i,
            },
            "safety": safety,
            "cost": cost,
            "contact": {} if self._contact is None else dict(self._contact),
        }
        if self._blocks.size:  # (observation.py) from the same info a policy is given
            self._blocks.fill(obs[self._n_base :], info["cart"], self._s, info["perception"], self._prev_action)
        return obs, info

    # ------------------------------------------------------------------ rendering
    def set_overlay(self, **paths: np.ndarray) -> None:
        """Extra polylines (name -> (N, 2) world points) for the renderer, e.g. a planner's plan."""
        self.overlay = {k: np.asarray(v, float) for k, v in paths.items() if v is not None}

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from greenspray_env.render import Renderer

            self._renderer = Renderer(self.render_mode, fps=self.metadata["render_fps"])
        return self._renderer.draw(self)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------ pickling
    def __getstate__(self):
        state = self.__dict__.copy()
        state["_renderer"] = None
        return state


class EpisodeTimeLimit(gym.wrappers.TimeLimit):
    """A ``TimeLimit`` whose limit is each episode's own length: at every reset it becomes the
    wrapped env's :attr:`GreenhouseEnv.episode_steps` (the episode's ``episode_length_s`` at the
    env's control rate), capped by ``max_episode_steps`` when that is given. The native vector env
    reads the limit after each reset, as it reads a ``TimeLimit``'s, so both truncate at the same step.
    An episode that gives no length runs to the cap (without one: until it terminates)."""

    def __init__(self, env: gym.Env, max_episode_steps: int | None = None) -> None:
        if max_episode_steps is not None and (isinstance(max_episode_steps, bool) or not isinstance(
                max_episode_steps, int | np.integer) or max_episode_steps <= 0):
            raise ValueError(f"max_episode_steps must be a whole number > 0 (or None), got {max_episode_steps!r}")
        self._cap = None if max_episode_steps is None else int(max_episode_steps)
        super().__init__(env, self._cap if self._cap is not None else sys.maxsize)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        out = super().reset(seed=seed, options=options)
        own = getattr(self.env.unwrapped, "episode_steps", None)
        limits = [v for v in (own, self._cap) if v is not None]
        self._max_episode_steps = min(limits) if limits else sys.maxsize
        return out

    def step(self, action):
        """The wrapped env's step, truncated at the limit; a step after the truncation raises
        ``RuntimeError`` until :meth:`reset`, as the env's own step does after its episode ended."""
        if self._elapsed_steps is not None and self._elapsed_steps >= self._max_episode_steps:
            raise RuntimeError(f"the episode has ended (at step {self._elapsed_steps}: the time limit, "
                               f"{self._max_episode_steps} steps); call reset() before step()")
        return super().step(action)

    @property
    def spec(self):
        """The wrapped env's spec as it is (the limit is per episode, not one number)."""
        return gym.Wrapper.spec.fget(self)
