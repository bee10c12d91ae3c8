"""Speed limit of the local planner (paper Table 3, Eq. 14) and the longitudinal gap it uses.

Eq. 14: ``v_max = min(v_maxl, v_motor, v_length)`` with (Table 3, as SPEC.md reads it)

- ``v_maxl``, the task cap: the cruise speed (4 km/h, section 5), or 2 km/h (Table 4's v_max,
  section 3.2.1) while turning, avoiding, or with an object within Ds = 2.0 m (Table 4) along the
  path ("slow", or "follow" when that object moves ahead of the cart in the same direction). The
  trigger (ours) tests the gap one reaction time ahead, ``gap - (v_c + c) t_r <= Ds`` (``c`` the
  object's closing speed): the command acts over the next control period, so a test on the gap
  now would begin the deceleration up to one period (0.11 m at cruise) after the 2.0 m mark;
- ``v_motor``, the motor's dynamic window ``[v_c - v_b dt, v_c + v_a dt]``: the limit never asks
  for more than ``v_c + v_a dt``; when it asks for less than ``v_c - v_b dt`` (service braking
  cannot do it) the reason is "emergency" and the deceleration to use is the emergency brake's;
- ``v_length = sqrt(2 v_b dist)``: stop before the obstacle. ``dist`` is the longitudinal gap
  less the margin kept (1.2 m, section 6) and a small buffer (ours). With the object's predicted
  motion (ours, SPEC.md "oncoming"): an object closing at ``c`` m/s and a reaction time ``t_r``
  (one control period, ours) give the largest ``v`` with
  ``v t_r + v^2 / (2 v_b) + c (t_r + v / v_b) <= dist``, i.e.
  ``v = -(c + v_b t_r) + sqrt((c + v_b t_r)^2 + 2 v_b (dist - c t_r))``, which is
  ``sqrt(2 v_b dist)`` for a standing object with ``t_r = 0``. An object moving away is given no
  credit (c is clipped at 0): a leader that stops dead still leaves the margin.
  The yaw-rate half of Table 3 is kept as a cap ``v <= w_max / |k|`` over the curvature ahead (ours).

Followers keep the stop margin too (ours): the paper keeps >= 1.0 m to a leader (sections 5.3,
5.6) and >= 1.2 m at a stop (section 6); a leader may stop dead, so the 1.2 m margin holds both.

The longitudinal gap (SPEC.md "Distances"): along the cart's path, from its front bumper to the
nearest point of an object that is in, or is predicted (at constant velocity, ours) to enter, the
corridor the footprint sweeps (half the cart's width plus a margin either side of the path). A
crossing person's gap is the distance along the path to where their footprint first meets the
corridor: a circle moving deeper into the corridor sweeps it over ``[s - r, s + r]`` along the path
(``s`` its projection), so its gap is to ``s - r`` (the env's reading, a crossing person's near
edge); a circle that stands or moves out meets the corridor only where it overlaps it (ours).
Objects are covered by circles (a person: one; a box: a row of circles of half its width along its
length, ends exact, ours).

Frames: world frame; paths start at the cart's rear-axle centre (the reference point).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numba import njit

from planners.types import MIN_OBJECT_EXTENT_M, CartState, Path, PerceivedObject, VehicleGeometry
from planners.validation import check_fields


class SpeedReason(str, Enum):
    """Why the speed limit has the value it has (the binding term of Eq. 14)."""

    CRUISE = "cruise"
    TURNING = "turning"
    AVOIDING = "avoiding"
    SLOW = "slow"  # an object within Ds along the path
    FOLLOW = "follow"  # a leader within Ds along the path
    BRAKE = "brake"  # the braking-distance limit binds
    STOP = "stop"  # the braking-distance limit is zero: hold
    END = "end of reference"  # braking to stop at the end of the reference path
    TIGHT = "tight"  # the lattice's exact body check decides (a tight spot): creep
    GIVE_WAY = "give way"  # the stack pulls aside for an oncoming vehicle and waits (ours)
    EMERGENCY = "emergency"  # service braking is not enough, or nothing is feasible and contact is near


@dataclass(frozen=True)
class SpeedConfig:
    """Defaults from the paper's Table 3/4 and sections 5-6, or marked (ours)."""

    cruise_speed_mps: float = 4.0 / 3.6  # section 5: cruise at 4 km/h
    cautious_speed_mps: float = 2.0 / 3.6  # Table 4 v_max: turning, following, avoiding
    slow_down_distance_m: float = 2.0  # Table 4 Ds: deceleration trigger
    stop_margin_m: float = 1.2  # section 6: minimum gap kept at a stop
    following_margin_m: float = 1.2  # (ours) >= the paper's 1.0 m following gap; see module doc
    stop_buffer_m: float = 0.1  # (ours) aim this far beyond the margins
    reaction_time_s: float = 0.1  # (ours) one 10 Hz control period
    control_period_s: float = 0.1  # (ours) dt of the motor window
    turning_curvature_per_m: float = 0.2  # (ours) |k| ahead above this: "turning" (5 m radius)
    turn_lookahead_m: float = 2.0  # (ours) how far ahead the turning test looks
    avoid_offset_m: float = 0.1  # (ours) |lateral offset| of the chosen candidate above this: "avoiding"
    corridor_margin_m: float = 0.1  # (ours) corridor half-width = half the cart's width + this
    prediction_horizon_s: float = 3.0  # (ours) constant-velocity prediction of objects
    prediction_step_s: float = 0.1  # (ours)
    leader_speed_mps: float = 0.1  # (ours) along-path speed above which an object ahead leads
    max_yaw_rate_radps: float = 1.0  # (ours) Table 3's yaw-rate limit, as a cap v <= w / |k|

    def __post_init__(self) -> None:
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        for name in ("cruise_speed_mps", "cautious_speed_mps", "control_period_s",
                     "prediction_step_s", "max_yaw_rate_radps", "turning_curvature_per_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SpeedConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("slow_down_distance_m", "stop_margin_m", "following_margin_m", "stop_buffer_m",
                     "reaction_time_s", "turn_lookahead_m", "avoid_offset_m", "corridor_margin_m",
                     "prediction_horizon_s", "leader_speed_mps"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"SpeedConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.cautious_speed_mps > self.cruise_speed_mps:
            raise ValueError(f"invalid SpeedConfig: cautious_speed_mps={self.cautious_speed_mps!r} must not exceed "
                             f"cruise_speed_mps={self.cruise_speed_mps!r}")


_Term = tuple  # (limit m/s, SpeedReason, detail, gap m, object index or None)


@dataclass(frozen=True)
class SpeedLimit:
    """The speed limit of one cycle (m/s), why, and the gap it used."""

    limit_mps: float
    reason: SpeedReason
    detail: str  # e.g. "slow: object at 1.8 m"
    gap_m: float  # longitudinal gap to the nearest relevant object (inf if none)
    decel_mps2: float  # deceleration to use if slowing: service or emergency brake
    object_index: int | None = None  # the object that set the gap, index into the input list

    def __str__(self) -> str:
        return f"{self.limit_mps:.2f} m/s ({self.detail})"


@dataclass(frozen=True, eq=False)
class ObjectGaps:
    """Per perceived object, the corridor test along a path (arrays of shape (K,))."""

    gap_m: np.ndarray  # longitudinal gap from the front bumper; inf if it never meets the corridor
    entry_time_s: np.ndarray  # predicted time it first meets the corridor (0: already in); inf if never
    closing_speed_mps: np.ndarray  # its speed toward the cart along the path at the entry point
    along_speed_mps: np.ndarray  # its speed along the path direction (positive: same way as the cart)

    @functools.cached_property
    def nearest(self) -> int | None:  # cached: the limit asks for it several times a cycle
        if len(self.gap_m) == 0 or not np.isfinite(self.gap_m).any():
            return None
        return int(np.argmin(self.gap_m))

    @functools.cached_property
    def nearest_gap_m(self) -> float:
        i = self.nearest
        return math.inf if i is None else float(self.gap_m[i])


def object_circles(objects: Sequence[PerceivedObject]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cover each object with circles: centres (K, 2), velocities (K, 2), radii (K,), owner (K,).

    A person (``radius_m`` set) is one circle; a box of length l >= width w is a row of
    ``ceil(l / w) + 1`` circles of radius w/2 whose ends reach +/- l/2 (ours). A size below
    :data:`planners.types.MIN_OBJECT_EXTENT_M` counts as that (a point: one circle of half of it).

    The arrays are read-only: a control cycle asks for the circles of the same perception list
    several times (the lattice's collision check, the corridor gaps of its trajectory, the stack's
    emergency check), and the last call's answer is given again while the objects are the same
    :class:`PerceivedObject` instances (frozen, so their circles cannot have changed).
    """
    key = tuple(objects)
    last = _last_circles[0]
    if last is not None and _same_objects(last[0], key):
        return last[1]
    circles = _object_circles(key)
    for a in circles:
        a.flags.writeable = False
    if all(type(o) is PerceivedObject for o in key):
        _last_circles[0] = (key, circles)
    return circles


#: the last (objects, circles) of :func:`object_circles` (its memo of one call)
_last_circles: list[tuple[tuple, tuple] | None] = [None]


def _same_objects(a: tuple, b: tuple) -> bool:
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))


def _object_circles(objects: Sequence[PerceivedObject]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:func:`object_circles` computed (no memo)."""
    cx: list[float] = []
    cy: list[float] = []
    vx: list[float] = []
    vy: list[float] = []
    rr: list[float] = []
    owner: list[int] = []
    for i, o in enumerate(objects):
        vals = (o.x_m, o.y_m, o.vx_mps, o.vy_mps, o.heading_rad, o.length_m, o.width_m)
        if not all(math.isfinite(v) for v in vals):
            raise ValueError(f"perceived object {i} has non-finite fields: {o}")
        # (ours) a point or thin object: its extent below MIN_OBJECT_EXTENT_M taken as that much, so a
        # circle of radius 0 (which meets no corridor and no footprint) is never made
        if o.radius_m is not None:
            offs, r, ang = [0.0], max(float(o.radius_m), 0.5 * MIN_OBJECT_EXTENT_M), 0.0
        else:
            long_side = max(o.length_m, o.width_m, MIN_OBJECT_EXTENT_M)
            short_side = max(min(o.length_m, o.width_m), MIN_OBJECT_EXTENT_M)
            ang = o.heading_rad if o.length_m >= o.width_m else o.heading_rad + 0.5 * math.pi
            r = 0.5 * short_side
            n = 1 if long_side <= short_side + 1e-9 else int(math.ceil(long_side / short_side)) + 1
            half = 0.5 * long_side - r
            offs = _linspace(-half, half, n) if n > 1 else [0.0]
        ca, sa = math.cos(ang), math.sin(ang)
        for off in offs:
            cx.append(o.x_m + off * ca)
            cy.append(o.y_m + off * sa)
            vx.append(o.vx_mps)
            vy.append(o.vy_mps)
            rr.append(r)
            owner.append(i)
    if not cx:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.intp)
    return (
        np.array([cx, cy]).T.copy(),  # (K, 2), C order, as np.column_stack made it
        np.array([vx, vy]).T.copy(),
        np.array(rr, dtype=float),
        np.array(owner, dtype=np.intp),
    )


def _linspace(start: float, stop: float, num: int) -> list[float]:
    """``list(np.linspace(start, stop, num))`` (num >= 2) in floats, numpy's steps: ``i * step +
    start`` with ``step = (stop - start) / (num - 1)`` (``i / (num - 1) * delta + start`` where the
    step underflows to 0), and ``stop`` itself last."""
    delta = stop - start
    div = num - 1
    step = delta / div
    if step == 0:
        out = [float(i) / div * delta + start for i in range(num)]
    else:
        out = [float(i) * step + start for i in range(num)]
    out[-1] = stop
    return out


def longitudinal_gaps(
    path: Path,
    objects: Sequence[PerceivedObject],
    geometry: VehicleGeometry | None = None,
    config: SpeedConfig | None = None,
) -> ObjectGaps:
    """The corridor test of SPEC.md "Distances" for each object along ``path`` (compiled; the
    definition is :func:`longitudinal_gaps_reference`, and the tests check the two agree)."""
    return corridor_gaps(path.x_m, path.y_m, path.heading_rad, path.s_m, objects, geometry, config)


def corridor_gaps(
    x_m: np.ndarray,
    y_m: np.ndarray,
    heading_rad: np.ndarray,
    s_m: np.ndarray,
    objects: Sequence[PerceivedObject],
    geometry: VehicleGeometry | None = None,
    config: SpeedConfig | None = None,
) -> ObjectGaps:
    """:func:`longitudinal_gaps` along a path given by its arrays (finite, as a :class:`Path`'s),
    for a caller that needs no :class:`Path` unless an object is found."""
    geometry = geometry or VehicleGeometry()
    config = config or SpeedConfig()
    k = len(objects)
    if k == 0:
        return ObjectGaps(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    centres, vel, radii, owner = object_circles(objects)
    times = np.arange(0.0, config.prediction_horizon_s + 1e-9, config.prediction_step_s)
    gap, t_first, along_v = _corridor_kernel(
        np.ascontiguousarray(x_m), np.ascontiguousarray(y_m), np.ascontiguousarray(heading_rad),
        np.ascontiguousarray(s_m), centres, vel, radii, owner, k, times,
        geometry.half_width_m + config.corridor_margin_m, geometry.front_from_rear_axle_m,
        config.prediction_horizon_s,
    )
    return ObjectGaps(gap, t_first, np.maximum(-along_v, 0.0), along_v)


@njit(cache=True)
def _corridor_kernel(px, py, ph, s, centres, vel, radii, owner, k, times, half_w, front, horizon_s):  # pragma: no cover
    """Per object: gap, first time inside the corridor, and its velocity along the path there."""
    n = px.shape[0]
    gap = np.full(k, np.inf)
    t_first = np.full(k, np.inf)
    along_v = np.zeros(k)
    seen = np.zeros(k, dtype=np.bool_)
    for c in range(radii.shape[0]):
        cx, cy, vx, vy, r = centres[c, 0], centres[c, 1], vel[c, 0], vel[c, 1], radii[c]
        reach = s[n - 1] + r + half_w + math.hypot(vx, vy) * horizon_s
        if math.hypot(cx - px[0], cy - py[0]) > reach:
            continue  # cannot reach the path within the prediction
        gap_c = np.inf
        t_c = np.inf
        ie = -1
        for ti in range(times.shape[0]):
            qx = cx + vx * times[ti]
            qy = cy + vy * times[ti]
            best = np.inf
            i = 0
            for j in range(n):
                d = (qx - px[j]) ** 2 + (qy - py[j]) ** 2
                if d < best:
                    best = d
                    i = j
            if ie < 0:
                ie = i  # the nearest vertex at t = 0, should the circle never enter
            tx, ty = math.cos(ph[i]), math.sin(ph[i])
            ddx, ddy = qx - px[i], qy - py[i]
            along = ddx * tx + ddy * ty
            lat = -ddx * ty + ddy * tx
            if (i == 0 and along < 0.0) or (i == n - 1 and along > 0.0):
                continue  # before the start or past the end
            seg_fwd = s[i + 1] - s[i] if i < n - 1 else 0.0
            seg_back = s[i] - s[i - 1] if i > 0 else 0.0
            s_proj = s[i] + min(max(along, -seg_back), seg_fwd)
            excess = max(abs(lat) - half_w, 0.0)
            if not (excess < r and s_proj + r > front):
                continue
            crossing = lat * (-vx * ty + vy * tx) < 0.0
            entry = s_proj - (r if crossing else math.sqrt(max(r * r - excess * excess, 0.0)))
            gap_c = max(entry - front, 0.0)
            t_c = times[ti]
            ie = i
            break
        o = owner[c]
        if not seen[o] or gap_c < gap[o]:
            seen[o] = True
            gap[o] = gap_c
            t_first[o] = t_c
            along_v[o] = vx * math.cos(ph[ie]) + vy * math.sin(ph[ie])
    return gap, t_first, along_v


def longitudinal_gaps_reference(
    path: Path,
    objects: Sequence[PerceivedObject],
    geometry: VehicleGeometry | None = None,
    config: SpeedConfig | None = None,
) -> ObjectGaps:
    """The corridor test of SPEC.md "Distances" for each object along ``path``.

    ``path`` starts at the cart's rear-axle centre. An object counts when one of its circles,
    predicted at constant velocity over ``config.prediction_horizon_s``, comes within the corridor
    (half the cart's width plus ``corridor_margin_m`` either side of the path) ahead of the front
    bumper and before the path ends. Its gap is the arc length from the front bumper to the nearest
    point of its footprint inside the corridor, at the first predicted time it is there.
    """
    geometry = geometry or VehicleGeometry()
    config = config or SpeedConfig()
    k = len(objects)
    inf = np.full(k, np.inf)
    if k == 0:
        return ObjectGaps(inf, inf.copy(), np.zeros(0), np.zeros(0))
    centres, vel, radii, owner = object_circles(objects)
    px, py, s = path.x_m, path.y_m, path.s_m
    # objects that cannot reach the path within the prediction are left out (ours: cheaper)
    reach = s[-1] + radii + geometry.half_width_m + config.corridor_margin_m
    reach = reach + np.hypot(vel[:, 0], vel[:, 1]) * config.prediction_horizon_s
    near = np.hypot(centres[:, 0] - px[0], centres[:, 1] - py[0]) <= reach
    if not near.any():
        return ObjectGaps(inf, inf.copy(), np.zeros(k), np.zeros(k))
    centres, vel, radii, owner = centres[near], vel[near], radii[near], owner[near]
    tx = np.cos(path.heading_rad)
    ty = np.sin(path.heading_rad)
    seg = np.diff(s)
    times = np.arange(0.0, config.prediction_horizon_s + 1e-9, config.prediction_step_s)
    # predicted circle centres (C, T, 2)
    q = centres[:, None, :] + vel[:, None, :] * times[None, :, None]
    dx = q[..., 0:1] - px  # (C, T, N)
    dy = q[..., 1:2] - py
    i = np.argmin(dx * dx + dy * dy, axis=2)  # nearest vertex (C, T)
    ddx = np.take_along_axis(dx, i[..., None], 2)[..., 0]
    ddy = np.take_along_axis(dy, i[..., None], 2)[..., 0]
    ti_x, ti_y = tx[i], ty[i]
    along = ddx * ti_x + ddy * ti_y
    lat = -ddx * ti_y + ddy * ti_x
    # refine along the adjacent segment; points before the start or past the end are outside
    seg_fwd = np.r_[seg, 0.0][i]
    seg_back = np.r_[0.0, seg][i]
    before_start = (i == 0) & (along < 0.0)
    past_end = (i == len(s) - 1) & (along > 0.0)
    s_proj = s[i] + np.clip(along, -seg_back, seg_fwd)
    half_w = geometry.half_width_m + config.corridor_margin_m
    r = radii[:, None]
    excess = np.maximum(np.abs(lat) - half_w, 0.0)
    inside = (excess < r) & ~before_start & ~past_end
    # where the footprint meets the corridor: a circle moving deeper into it (crossing) sweeps the
    # corridor over [s - r, s + r], so its near edge s - r (the env's reading); a circle that stays
    # put or moves out meets it only where it overlaps the corridor (ours)
    v_lat = -vel[:, None, 0] * ti_y + vel[:, None, 1] * ti_x  # (C, T)
    crossing = lat * v_lat < 0.0
    entry_s = s_proj - np.where(crossing, r, np.sqrt(np.maximum(r * r - excess * excess, 0.0)))
    front = geometry.front_from_rear_axle_m
    # an object's circle entirely behind the bumper (beside or behind the cart) is not ahead
    inside &= s_proj + r > front
    gap_ct = np.where(inside, np.maximum(entry_s - front, 0.0), np.inf)
    first_t = np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1)  # (C,)
    cidx = np.arange(len(radii))
    gap_c = np.where(first_t >= 0, gap_ct[cidx, np.maximum(first_t, 0)], np.inf)
    t_c = np.where(first_t >= 0, times[np.maximum(first_t, 0)], np.inf)
    ie = i[cidx, np.maximum(first_t, 0)]
    along_c = vel[:, 0] * tx[ie] + vel[:, 1] * ty[ie]
    # per object: its circle with the smallest gap
    gap = np.full(k, np.inf)
    t_first = np.full(k, np.inf)
    along_v = np.zeros(k)
    order = np.lexsort((gap_c, owner))
    first_of_owner = np.r_[True, owner[order][1:] != owner[order][:-1]]
    best = order[first_of_owner]
    gap[owner[best]] = gap_c[best]
    t_first[owner[best]] = t_c[best]
    along_v[owner[best]] = along_c[best]
    return ObjectGaps(gap, t_first, np.maximum(-along_v, 0.0), along_v)


def _peak_curvature_within(s: np.ndarray, k: np.ndarray, lookahead_m: float) -> float:
    """``max |k|`` over the samples with ``s <= lookahead_m`` (compiled, :func:`_peak_within_kernel`;
    a maximum, exact in any order); as numpy, an error where there are none."""
    found, peak = _peak_within_kernel(s, k, lookahead_m)
    return peak if found else float(np.max(np.abs(k[s <= lookahead_m])))


@njit(cache=True)
def _peak_within_kernel(s, k, lookahead_m):  # pragma: no cover - compiled
    """Whether any sample has ``s <= lookahead_m``, and the largest ``|k|`` there (NaN wins, as in numpy)."""
    found = False
    peak = 0.0
    for i in range(s.shape[0]):
        if s[i] <= lookahead_m:
            a = abs(k[i])
            if not found or a > peak or math.isnan(a):
                peak = a
                found = True
                if math.isnan(a):
                    return True, a
    return found, peak


def braking_speed(dist_m: np.ndarray | float, closing_mps: np.ndarray | float, decel_mps2: float,
                  reaction_s: float) -> np.ndarray:
    """Largest v that stops within ``dist_m`` of an object closing at ``closing_mps`` (module doc).

    Two numbers give a float: the same steps in :mod:`math` (a cycle's stop and end-of-reference
    limits; sqrt is correctly rounded in both, the tests check the two forms agree bit for bit)."""
    if isinstance(dist_m, float) and isinstance(closing_mps, float):
        c_s = max(closing_mps, 0.0)
        h_s = c_s + decel_mps2 * reaction_s
        room = dist_m - c_s * reaction_s
        v_s = -h_s + math.sqrt(max(h_s * h_s + 2.0 * decel_mps2 * room, 0.0))
        return max(v_s, 0.0) if room > 0.0 else 0.0
    dist = np.asarray(dist_m, dtype=float)
    c = np.maximum(np.asarray(closing_mps, dtype=float), 0.0)
    b = decel_mps2
    h = c + b * reaction_s
    with np.errstate(invalid="ignore"):
        v = -h + np.sqrt(np.maximum(h * h + 2.0 * b * (dist - c * reaction_s), 0.0))
    return np.where(dist - c * reaction_s > 0.0, np.maximum(v, 0.0), 0.0)


class SpeedLimiter:
    """Eq. 14 for one cycle: ``SpeedLimiter(config, geometry).limit(state, path, objects, ...)``."""

    def __init__(self, config: SpeedConfig | None = None, geometry: VehicleGeometry | None = None):
        self.config = config or SpeedConfig()
        self.geometry = geometry or VehicleGeometry()

    def limit(
        self,
        state: CartState,
        path: Path | None,
        objects: Sequence[PerceivedObject] = (),
        *,
        gaps: ObjectGaps | None = None,
        contact_s_m: float = math.inf,
        blocked: bool = False,
        lateral_offset_m: float = 0.0,
        distance_to_end_m: float = math.inf,
        curvature_ahead_per_m: float = 0.0,
    ) -> SpeedLimit:
        """The limit for the cart following ``path`` (starting at its rear axle) this cycle.

        ``contact_s_m``: arc length along ``path`` at which the footprint first touches an
        obstacle, as the collision check found it (inf if never); ``blocked``: every lattice candidate collides;
        ``lateral_offset_m``: the chosen candidate's offset from the reference ("avoiding");
        ``distance_to_end_m``: how far the reference goes on (stop at its end);
        ``curvature_ahead_per_m``: peak |k| of the reference within the turning look-ahead.
        """
        cfg, geo = self.config, self.geometry
        v_c = float(state.speed_mps)
        if not math.isfinite(v_c):
            raise ValueError(f"cart speed must be finite, got {v_c}")
        v_c = max(v_c, 0.0)
        if gaps is None:
            if path is None:
                raise ValueError("SpeedLimiter.limit needs a path or precomputed gaps")
            gaps = longitudinal_gaps(path, objects, geo, cfg)
        b = geo.service_brake_mps2
        k_ahead = abs(curvature_ahead_per_m)
        if path is not None:
            k_ahead = max(k_ahead, _peak_curvature_within(path.s_m, path.curvature_per_m, cfg.turn_lookahead_m))
        terms = [self._task_cap(gaps, k_ahead, lateral_offset_m, v_c)]
        if k_ahead > 1e-9:  # the yaw-rate cap (ours)
            terms.append((cfg.max_yaw_rate_radps / k_ahead, SpeedReason.TURNING, "turning: yaw-rate cap",
                          gaps.nearest_gap_m, gaps.nearest))
        terms.extend(self._braking_terms(gaps, contact_s_m, distance_to_end_m))

        v, reason, detail, gap, obj = min(terms, key=lambda t: t[0])
        v = max(v, 0.0)
        decel = b
        # the motor window: never more than one period of acceleration
        v = min(v, v_c + geo.max_accel_mps2 * cfg.control_period_s)
        # a stopping limit that service braking cannot meet within one period: emergency braking,
        # whether or not a lower task cap binds (issue 14: a cautious cap below the stopping limit
        # used to hide it for a cycle, and the cart braked at the service rate first)
        stops = [t for t in terms if t[1] in (SpeedReason.BRAKE, SpeedReason.STOP, SpeedReason.END)]
        v_stop, _, stop_detail, stop_gap, stop_obj = min(stops, key=lambda t: t[0]) if stops else (math.inf,) * 5
        if v_stop < v_c - b * cfg.control_period_s - 1e-9:
            decel = geo.emergency_brake_mps2
            what = "every candidate collides; " if blocked else ""
            reason, detail = SpeedReason.EMERGENCY, f"emergency: {what}{stop_detail}"
            gap, obj = stop_gap, stop_obj
        elif blocked:
            detail = f"{detail}; every candidate collides"
        return SpeedLimit(float(v), reason, detail, float(gap), decel, obj)

    def _task_cap(self, gaps: ObjectGaps, k_ahead: float, lateral_offset_m: float, v_c: float) -> _Term:
        """v_maxl: cruise, or the cautious cap while turning, avoiding, slowing or following."""
        cfg = self.config
        v_task, reason, detail = cfg.cruise_speed_mps, SpeedReason.CRUISE, "cruise"
        if k_ahead > cfg.turning_curvature_per_m:
            v_task, reason, detail = cfg.cautious_speed_mps, SpeedReason.TURNING, "turning"
        elif abs(lateral_offset_m) > cfg.avoid_offset_m:
            v_task, reason = cfg.cautious_speed_mps, SpeedReason.AVOIDING
            detail = f"avoiding: offset {lateral_offset_m:+.2f} m"
        near_i, near_gap = gaps.nearest, gaps.nearest_gap_m
        # the trigger looks one reaction time ahead (ours): the command acts during the next
        # control period, in which the gap closes by the cart's speed plus the object's closing speed
        if near_i is not None:
            closing = v_c + float(gaps.closing_speed_mps[near_i])
            predicted = near_gap - closing * cfg.reaction_time_s
        if near_i is not None and predicted <= cfg.slow_down_distance_m:
            v_task = cfg.cautious_speed_mps
            if gaps.along_speed_mps[near_i] > cfg.leader_speed_mps and gaps.entry_time_s[near_i] == 0:
                reason, detail = SpeedReason.FOLLOW, f"follow: leader at {near_gap:.2f} m"
            else:
                reason, detail = SpeedReason.SLOW, f"slow: object at {near_gap:.2f} m"
        return (v_task, reason, detail, near_gap, near_i)

    def _braking_terms(self, gaps: ObjectGaps, contact_s_m: float, distance_to_end_m: float) -> list[_Term]:
        """v_length: stop before each object (with its predicted motion), static contact, path end."""
        cfg, b = self.config, self.geometry.service_brake_mps2
        terms: list[_Term] = []
        # the object that needs the lowest stopping speed (the first of equals): braking_speed's
        # float path per object, bit for bit its array path (a few objects: no arrays)
        j, v_j = -1, math.inf
        closing = gaps.closing_speed_mps.tolist()
        for i, (gap, along, entry) in enumerate(zip(gaps.gap_m.tolist(), gaps.along_speed_mps.tolist(),
                                                    gaps.entry_time_s.tolist(), strict=True)):
            if not math.isfinite(gap):
                continue
            leader = along > cfg.leader_speed_mps and entry == 0
            margin = (cfg.following_margin_m if leader else cfg.stop_margin_m) + cfg.stop_buffer_m
            v_i = braking_speed(gap - margin, closing[i], b, cfg.reaction_time_s)
            if j < 0 or v_i < v_j:
                j, v_j = i, v_i
        if j >= 0:
            g = float(gaps.gap_m[j])
            if v_j <= 0.0:
                terms.append((0.0, SpeedReason.STOP, f"stop: object at {g:.2f} m", g, j))
            else:
                what = "closing object" if closing[j] > 0 else "object"
                terms.append((v_j, SpeedReason.BRAKE, f"brake: {what} at {g:.2f} m", g, j))
        if math.isfinite(contact_s_m):
            g = max(contact_s_m, 0.0)
            v_s = float(braking_speed(g - cfg.stop_margin_m - cfg.stop_buffer_m, 0.0, b, cfg.reaction_time_s))
            reason_s = SpeedReason.STOP if v_s <= 0 else SpeedReason.BRAKE
            terms.append((v_s, reason_s, f"{reason_s.value}: contact ahead at {g:.2f} m", g, None))
        if math.isfinite(distance_to_end_m):
            v_e = float(braking_speed(distance_to_end_m, 0.0, b, cfg.reaction_time_s))
            terms.append((v_e, SpeedReason.END, f"end of reference in {distance_to_end_m:.2f} m",
                          gaps.nearest_gap_m, gaps.nearest))
        return terms
