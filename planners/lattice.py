"""State-lattice local planner: Algorithm 1 sampling, cubic-spiral candidates, Eq. 15-18 cost.

Paper section 3.2 as SPEC.md ("Local planning") reads it. Each control cycle
``LatticePlanner(config).plan(cart_state, reference_path, perceived_objects, grid)``:

1. Projects the cart onto the reference (the smoothed global path, resampled at ~0.1 m).
2. Samples end states (Algorithm 1): a centre state on the reference ``d_horizon`` ahead, with
   ``d_horizon = clip(v T_h, d_min, d_max)`` (ours; the paper says only "related to the current
   vehicle speed") and optionally more horizons, multiples of it (ours). Where the reference turns
   tighter than the turning curvature of :mod:`planners.speed` (a 5 m radius), the longest horizon
   spans at most ``max_horizon_turn_rad`` (10 deg) of the reference's turn and ends at most
   ``min_turn_horizon_m`` past the turn's end, never shorter than that (ours): a spiral to an end
   state far round a headland U-turn spreads the turn over its length and so cuts inside it, and
   in a 90-degree corner into an aisle it straightens early and enters the aisle at an angle, nose
   toward the far bed. Lateral offsets
   ``delta_j = -(L_width - V_width)/2 + (L_width - V_width) j / (n_l - 1)`` (SPEC.md reads the
   printed ``i/(n_vl - 1)`` as ``j``); end pose = centre shifted by delta along
   (-sin phi, cos phi); end heading = the reference's; end curvature ``k_c / (1 - k_c delta)``
   (line 9). ``L_width``, the lane width (ours): twice the largest clearance of the reference over
   the span the candidate covers (the channel width of SPEC.md's Eq. 2 reading), clipped to
   [V_width, max_lane_width_m]; or a fixed ``lane_width_m``. ``V_width`` (ours): the width the
   collision check gives the cart, 2 (circle radius + static margin) = 1.04 m by default, so the
   outermost offsets keep the circles clear of the lane's edges instead of being sure collisions;
   ``offset_vehicle_width_m = 0.85`` gives the literal reading.
3. Solves a cubic spiral to every end state at once (:mod:`planners.spiral`, Eq. 11-12), warm-
   started from the previous cycle; drops those that do not converge and those whose peak
   curvature breaks the bound: ``k_max`` (Table 4, 1/8 m^-1) on straight reference, ``|k_ref| + k_max``
   where the reference turns (peak |k_ref| over the span), never above the steering limit (SPEC.md);
   a candidate may keep the curvature the cart already has (ours).
4. Extends each candidate along the offset reference by ``extension_m`` (ours), so that the cart
   does not head into something just beyond the candidate's end.
5. Collision check (Fig 8): the footprint as ``footprint_circles`` circles along the axis, against the
   clearance map (one lookup per circle and sample; at <= 0.3 m between samples the clearance
   between two samples can dip below theirs by about (ds/2)^2 / (2 (r + margin)) < 3 cm, and the
   map itself reads up to 0.48 cell, 0.048 m at 0.1 m, above the true distance between cell centres
   (:mod:`planners.grid`): the 0.05 m static margin covers either, not both at their worst at once)
   and against perceived objects predicted at
   constant velocity over the candidate's time ``t = s / max(v, v_min)`` (ours), with a margin to
   people and vehicles (ours); a moving object is checked only up to the prediction horizon
   (3 s, ours), a standing one along the whole candidate. Contact (a circle overlapping) always
   counts; inside a margin, a candidate counts as colliding only where it goes deeper into it
   than the cart's deepest circle already is (plus ``margin_tolerance_m``, ours): a cart that
   finds itself inside a margin may drive out of it instead of being blocked for good. Against
   the map, whose clearance errs by a fraction of a cell either way and whose circles
   circumscribe the body, the same holds for a cart whose circles already overlap it (ours).
6. Cost (Eq. 15-18): ``J = 0.3 Cs + 0.3 Cr + 0.4 Ce``; ``Cs(i) = sum_k fd_k g(i - k)``,
   ``g(j) = exp(-j^2 / (2 sigma^2)) / (sqrt(2 pi) sigma)`` with sigma = 2.5 *candidates* (SPEC.md's
   reading of drho), summed over the candidates of the same horizon (ours); ``Cr = int k^2 ds``
   (optionally plus a weight times ``int (dk/ds)^2 ds``, ours); ``Ce = int e^2 ds`` with ``e`` the
   lateral offset from the reference. Readings (ours): all candidates are compared over the same
   stretch, the longest horizon: a shorter candidate's Cr and Ce include its continuation along its
   offset lane (``k_end^2`` and ``delta^2`` times the rest). Each term is normalised across the set
   (ours), by default (``cost_normalisation="scale"``) by its natural scale on this set: Cs by the
   largest possible Gaussian sum, Cr by ``k_max^2`` times the longest horizon, Ce by the widest
   offset squared times the longest horizon. Dividing each term by its largest value in the set
   (``"set_max"``) is offered too, but it blows tiny curvature differences up to the full [0, 1]
   range, so after passing an obstacle the cart kept its offset instead of returning to the
   reference. The collision-free candidate of least J is chosen.
7. Speed limit (Table 3, Eq. 14, :mod:`planners.speed`) along the chosen trajectory. When every
   candidate collides (ours) the one of least J among those whose first contact is within
   ``fallback_contact_slack_m`` of the farthest is returned as
   a fallback with ``feasible = False`` and the limit brings the cart to a stop, with the stop
   margin, before its first contact with the grid or with a standing object outside the corridor
   (an emergency stop when service braking cannot); objects in the corridor are left to the
   corridor gap of :mod:`planners.speed`, exact in geometry and braking with predicted motion.
   The reference's end is a stop point ``min_plan_length_m`` short of it (ours).
8. Tight spots (ours). Where no candidate's circles are clear, or the cart's own are inside the
   static margin, the body's rectangle on the grid's named geometry decides for every candidate
   (``exact_static_check``), and a candidate only it clears is driven at ``tight_speed_mps``. Where
   even so every candidate collides with static geometry alone and the cart is on the reference
   (``reference_fallback``), the reference itself from the cart's pose is checked the same way and
   driven at that creep if clear: in a sharp turn the horizons are 1 m, and their spirals leave the
   reference by the few centimetres that an aisle mouth of 1.2 m does not have. Either way the plan
   says ``tight``. Against standing objects the same (``exact_object_check``): where no
   candidate is free by the circles and some collide with an object, every candidate is checked
   against the standing objects' circles with the body's rectangle, the moving ones with the
   circles as before (the margins are footprint gaps; on the circles they are 4.5 cm wider beside
   the cart, and a cart stopped 1.3 m short of a person standing 1.1 m beside its line had no
   candidate within the 1/8 m^-1 bound that kept her 0.5 m by its circles, though one kept 0.49 m
   by its body, and waited for good; a moving object's conflict passes, and its predicted footprint
   keeps the circles' cushion). Where that frees a candidate it decides, and the speed limit is the
   one the candidate gets, the margin being kept by the body; where it frees none, the circles'
   answer (and their fallback) stands. Approaching a narrow place on the reference (free width
   under the body's plus ``narrow_slack_m`` each side, within ``narrow_lookahead_m``), the cart
   keeps to the reference's own lane while a candidate there is free: an offset chosen in the
   headland leaves it off line and at an angle in the mouth.

Frames: world frame; candidates start at the cart's rear-axle centre.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from planners.collision import _bilinear, candidate_collisions
from planners.fillets import BodyClearance
from planners.grid import OccupancyGrid
from planners.speed import (
    SpeedConfig,
    SpeedLimit,
    SpeedLimiter,
    SpeedReason,
    longitudinal_gaps,
    object_circles,
)
from planners.spiral import SpiralConfig, SpiralSet, SpiralSolver
from planners.types import CartState, Path, PerceivedObject, PlanningError, VehicleGeometry
from planners.validation import check_fields


@dataclass(frozen=True)
class LatticeConfig:
    """Parameters of the lattice planner. Paper values (Table 3/4, Eq. 15-16) or marked (ours)."""

    geometry: VehicleGeometry = field(default_factory=VehicleGeometry)
    spiral: SpiralConfig = field(default_factory=SpiralConfig)
    speed: SpeedConfig = field(default_factory=SpeedConfig)
    n_offsets: int = 7  # n_l, lateral samples per horizon (ours)
    horizon_time_s: float = 4.0  # T_h in d_horizon = clip(v T_h, d_min, d_max) (ours)
    min_horizon_m: float = 4.0  # d_min (ours)
    max_horizon_m: float = 10.0  # d_max (ours)
    horizon_factors: tuple[float, ...] = (1.0, 1.5, 2.0)  # several horizons (ours)
    max_horizon_turn_rad: float | None = math.radians(10.0)  # (ours) the reference turns at most this much
    # within the longest horizon; None: no bound (see the module docstring, step 2)
    min_turn_horizon_m: float = 1.0  # (ours) no horizon shorter than this, however sharp the turn
    max_lattice_curvature_per_m: float = 1.0 / 8.0  # Table 4 k_max
    lane_width_m: float | None = None  # fixed L_width; None: measured from the clearance map (ours)
    offset_vehicle_width_m: float | None = None  # V_width of Algorithm 1; None: the collision check's
    # width, 2 (circle radius + static margin) (ours); geometry.width_m is the literal reading
    default_lane_width_m: float = 1.6  # L_width without a grid: the default aisle (ours)
    max_lane_width_m: float = 4.0  # (ours) the default headland
    footprint_circles: int = 3  # circles along the cart's axis (Fig 8; the count is ours)
    static_margin_m: float = 0.05  # (ours) clearance kept to static obstacles beyond the circles
    object_margin_m: float = 0.25  # (ours) clearance kept to perceived objects beyond the circles
    person_margin_m: float | None = 0.5  # (ours) the clearance kept to a standing person (kind "person",
    # slower than standing_speed_mps): overtaken with 0.5 m where the aisle has the room, else waited
    # for; a walking person keeps object_margin_m (the criteria time the resume by the way clearing);
    # None: object_margin_m for everyone
    standing_speed_mps: float = 0.2  # (ours)
    margin_tolerance_m: float = 0.03  # (ours) a candidate may stay as deep in a margin as the cart is
    exact_static_check: bool = True  # (ours) where no candidate's footprint circles are clear, or the
    # cart's own circles are inside the static margin, every candidate is checked against static
    # geometry with the body's rectangle on the grid's named geometry instead (the circles overhang
    # the body's sides by their radius less its half-width, and the 0.1 m map rounds)
    exact_object_check: bool = True  # (ours) where no candidate is free by the circles and some collide
    # with perceived objects, every candidate is checked against the standing ones (<= 0.05 m/s) with
    # the body's rectangle instead, by the circles' margin rule, and that check decides where it frees
    # a candidate (a margin is a footprint gap; on the circles, which overhang the body's sides by
    # their radius less its half-width, it is that much wider beside the cart)
    tight_speed_mps: float = 0.3  # (ours) the speed limit on a candidate only the rectangle clears
    narrow_lookahead_m: float | None = 6.0  # (ours) where the reference passes a narrow place (free
    # width, twice its clearance, under the body's width plus narrow_slack_m each side) within this
    # far ahead, the cart keeps to the reference (offset 0) while a candidate there is free: an
    # offset chosen before an aisle mouth leaves the cart off line and at an angle in the mouth; None: off
    narrow_slack_m: float = 0.3  # (ours)
    reference_fallback: bool = True  # (ours) where every candidate collides with static geometry only
    # and the cart is on the reference, the reference itself from the cart's pose, checked with the
    # body's rectangle, is driven at tight_speed_mps if it is clear (the short spirals of a sharp turn
    # leave the reference by a few centimetres, which in a 1.2 m aisle mouth is the margin)
    reference_fallback_offset_m: float = 0.15  # (ours) the most the cart may be off the reference
    reference_fallback_heading_deg: float = 8.0  # (ours) and off its heading
    return_clear_m: float | None = 3.0  # (ours) off the reference by more than the avoid offset with a
    # candidate back onto it chosen, the cart keeps the avoiding cap only while a perceived object is
    # within this of it and not behind its rear bumper; past them, the return runs at the task's speed
    # (from 0.2 m off, the gentle return took 10 s at the cautious speed); None: the cap until back on
    extension_m: float = 2.0  # (ours) candidates continue this far along the offset reference
    extension_samples: int = 6  # (ours)
    min_prediction_speed_mps: float = 0.3  # (ours) v_min of the candidate's time
    fallback_contact_slack_m: float = 0.5  # (ours) blocked: least J among those with contact this
    # close to the farthest
    min_plan_length_m: float = 0.3  # (ours) less reference than this left: "end of reference";
    # the speed limit stops the cart there
    projection_window_m: tuple[float, float] = (1.0, 4.0)  # (ours) search behind/ahead of last s
    weight_safety: float = 0.3  # Eq. 15 k_s
    weight_smoothness: float = 0.3  # Eq. 15 k_r
    weight_offset: float = 0.4  # Eq. 15 k_e
    safety_sigma_candidates: float = 2.5  # Eq. 16 sigma_s, in candidate steps (SPEC.md)
    curvature_rate_weight: float = 0.0  # (ours) optional int (dk/ds)^2 in Cr
    cost_normalisation: str = "scale"  # (ours) "scale" or "set_max", see the module docstring

    def __post_init__(self) -> None:
        _check_parts(self, (("geometry", VehicleGeometry), ("spiral", SpiralConfig), ("speed", SpeedConfig)),
                     ("exact_static_check", "exact_object_check", "reference_fallback"))
        w = self.projection_window_m
        if not (isinstance(w, tuple) and len(w) == 2):
            raise ValueError(f"LatticeConfig.projection_window_m must be (behind, ahead) in metres, got {w!r}")
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        if not (w[0] >= 0 and w[1] >= 0):
            raise ValueError(f"LatticeConfig.projection_window_m must be (behind, ahead), both >= 0 m, got {w!r}")
        self._check_ranges()

    def _check_ranges(self) -> None:  # noqa: C901 - one check per field, flat on purpose
        if self.n_offsets < 1:
            raise ValueError(f"LatticeConfig.n_offsets must be >= 1, got {self.n_offsets}")
        if not self.horizon_factors or any(not f > 0 for f in self.horizon_factors):
            raise ValueError("LatticeConfig.horizon_factors must be positive numbers")
        if not 0 < self.min_horizon_m <= self.max_horizon_m:
            raise ValueError("LatticeConfig: need 0 < min_horizon_m <= max_horizon_m")
        for name in ("horizon_time_s", "max_lattice_curvature_per_m", "max_lane_width_m",
                     "default_lane_width_m", "safety_sigma_candidates", "min_plan_length_m", "tight_speed_mps",
                     "min_prediction_speed_mps"):  # the candidate's time is s / max(v, it): > 0 at a standstill
            if not getattr(self, name) > 0:
                raise ValueError(f"LatticeConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("static_margin_m", "object_margin_m", "standing_speed_mps", "extension_m",
                     "weight_safety", "weight_smoothness", "weight_offset",
                     "curvature_rate_weight", "narrow_slack_m", "reference_fallback_offset_m",
                     "reference_fallback_heading_deg", "margin_tolerance_m", "fallback_contact_slack_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"LatticeConfig.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("lane_width_m", "offset_vehicle_width_m"):
            if getattr(self, name) is not None and not getattr(self, name) > 0:
                raise ValueError(f"LatticeConfig.{name} must be > 0 m or None, got {getattr(self, name)}")
        if self.return_clear_m is not None and not self.return_clear_m >= 0:
            raise ValueError(f"LatticeConfig.return_clear_m must be >= 0 m or None, got {self.return_clear_m}")
        if self.cost_normalisation not in ("scale", "set_max"):
            raise ValueError(f"LatticeConfig.cost_normalisation must be 'scale' or 'set_max', "
                             f"got {self.cost_normalisation!r}")
        if self.max_horizon_turn_rad is not None and not self.max_horizon_turn_rad > 0:
            raise ValueError(f"LatticeConfig.max_horizon_turn_rad must be > 0 or None, got {self.max_horizon_turn_rad}")
        if not 0 < self.min_turn_horizon_m <= self.min_horizon_m:
            raise ValueError("LatticeConfig: need 0 < min_turn_horizon_m <= min_horizon_m")
        if self.narrow_lookahead_m is not None and not (math.isfinite(self.narrow_lookahead_m)
                                                        and self.narrow_lookahead_m > 0):
            raise ValueError(f"LatticeConfig.narrow_lookahead_m must be > 0 or None, got {self.narrow_lookahead_m}")
        if self.person_margin_m is not None and not (math.isfinite(self.person_margin_m) and self.person_margin_m >= 0):
            raise ValueError(f"LatticeConfig.person_margin_m must be >= 0 or None, got {self.person_margin_m}")
        if self.footprint_circles < 1 or self.extension_samples < 2:
            raise ValueError("LatticeConfig: footprint_circles >= 1 and extension_samples >= 2")


def _check_parts(cfg, parts: tuple[tuple[str, type], ...], flags: tuple[str, ...]) -> None:
    """A config's nested configs of their classes and its flags True or False (a numpy bool kept as
    the Python one), or ``ValueError`` naming the field (ours: "no" or None is no flag)."""
    cls = type(cfg).__name__
    for name, kind in parts:
        v = getattr(cfg, name)
        if not isinstance(v, kind):
            raise ValueError(f"{cls}.{name} must be a {kind.__name__}, got {type(v).__name__}")
    for name in flags:
        v = getattr(cfg, name)
        if not isinstance(v, bool | np.bool_):
            raise ValueError(f"{cls}.{name} must be True or False, got {v!r}")
        object.__setattr__(cfg, name, bool(v))


@dataclass(frozen=True, eq=False)
class Candidates:
    """Every candidate of one cycle, for plotting and inspection. Shapes (N,) or (N, P).

    Row ``i = h * n_offsets + j`` is horizon ``h``, offset ``j``. Sampled rows (spiral then its
    extension) are NaN for candidates that did not converge. Collision flags are computed for the
    valid candidates (converged, within the curvature bound) only; ``cost`` is inf where infeasible.
    """

    offsets_m: np.ndarray
    horizons_m: np.ndarray
    end_states: np.ndarray  # (N, 4): x, y, heading, curvature
    converged: np.ndarray
    within_bound: np.ndarray
    collides_static: np.ndarray
    collides_objects: np.ndarray
    first_contact_s_m: np.ndarray  # arc length of the first colliding sample (inf: none)
    first_static_contact_s_m: np.ndarray
    cost_safety: np.ndarray  # Cs, normalised
    cost_smoothness: np.ndarray  # Cr, normalised
    cost_offset: np.ndarray  # Ce, normalised
    cost: np.ndarray  # J
    x_m: np.ndarray
    y_m: np.ndarray
    heading_rad: np.ndarray
    curvature_per_m: np.ndarray
    s_m: np.ndarray
    spirals: SpiralSet | None

    @property
    def collides(self) -> np.ndarray:
        return self.collides_static | self.collides_objects

    @property
    def valid(self) -> np.ndarray:
        return self.converged & self.within_bound

    @property
    def feasible(self) -> np.ndarray:
        return self.valid & ~self.collides

    def __len__(self) -> int:
        return len(self.offsets_m)

    @classmethod
    def empty(cls) -> Candidates:
        z = np.zeros(0)
        zb = np.zeros(0, dtype=bool)
        z2 = np.zeros((0, 2))
        return cls(z, z, np.zeros((0, 4)), zb, zb, zb, zb, z, z, z, z, z, z, z2, z2, z2, z2, z2, None)


@dataclass(frozen=True, eq=False)
class LocalPlan:
    """The planner's answer for one cycle (world frame)."""

    #: the chosen candidate (spiral + extension); None at the end of the reference; where no candidate
    #: is valid, the reference ahead of the cart's projection on it (the fallback the tracker drives;
    #: the speed limit stops a cart more than half the widest lane off it or facing away from it)
    trajectory: Path | None
    chosen_index: int | None  # row in ``candidates``
    speed: SpeedLimit
    candidates: Candidates
    feasible: bool  # a collision-free candidate was found
    infeasible_reason: str | None
    lateral_offset_m: float  # the chosen candidate's end offset from the reference (0 if none)
    reference_s_m: float  # the cart's projection on the reference
    horizon_m: float  # d_horizon of this cycle
    #: (ours) a tight spot: the trajectory is free only by the body's rectangle (a candidate the
    #: circles flag, or the reference itself where no candidate clears); the cart creeps
    tight: bool = False

    @property
    def speed_limit_mps(self) -> float:
        return self.speed.limit_mps


def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


_NO_CIRCLES = (np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.intp), np.zeros(0))
_NO_MOVING = np.zeros(0, dtype=bool)


class LatticePlanner:
    """The local planner of section 3; holds only warm starts and the last projection."""

    def __init__(self, config: LatticeConfig | None = None) -> None:
        self.config = config or LatticeConfig()
        self.solver = SpiralSolver(self.config.spiral)
        self.speed_limiter = SpeedLimiter(self.config.speed, self.config.geometry)
        cfg = self.config
        offsets_foot, self._foot_r = cfg.geometry.footprint_circles(cfg.footprint_circles)
        self._foot_off = offsets_foot
        self._foot_off_max = float(np.max(offsets_foot))
        self._offset_width = (cfg.offset_vehicle_width_m if cfg.offset_vehicle_width_m is not None
                              else 2.0 * (self._foot_r + cfg.static_margin_m))
        j = np.arange(cfg.n_offsets)
        sig = cfg.safety_sigma_candidates
        self._gauss = np.exp(-((j[:, None] - j[None, :]) ** 2) / (2 * sig * sig)) / (math.sqrt(2 * math.pi) * sig)
        self._gauss_top = float(self._gauss.sum(axis=1).max())  # Cs's scale: the largest Gaussian sum
        self._unit_offsets = (
            np.zeros(1) if cfg.n_offsets == 1 else -0.5 + j / (cfg.n_offsets - 1)
        )  # times (L_width - V_width)
        self._ext_u = np.linspace(0.0, 1.0, cfg.extension_samples)[1:]
        self._span_u = np.linspace(0.0, 1.0, 12)[None, :]
        self._factors = np.asarray(cfg.horizon_factors, dtype=float)
        self._factor_max = self._factors.max()  # a numpy float, as the horizons were
        self._turn_u = np.arange(41.0)  # the turn's 41 samples (see _turn_horizon)
        self._ahead_s = np.linspace(0.0, cfg.speed.turn_lookahead_m, 9)  # the curvature ahead's
        self.reset()

    def reset(self) -> None:
        """Forget warm starts and the last projection (a new episode or a new reference)."""
        self._guess: np.ndarray | None = None
        self._last_s: float | None = None
        self._ref: Path | None = None
        self._ref_heading: np.ndarray | None = None
        self._grid: OccupancyGrid | None = None
        self._exact: BodyClearance | None = None
        self._narrow_of: tuple | None = None
        self._narrow = np.zeros(0, dtype=bool)
        self._avoided = False  # off the reference after choosing to avoid a perceived object (return_clear_m)

    # ------------------------------------------------------------------ reference helpers
    def reference_heading(self, ref: Path) -> np.ndarray:
        """``ref``'s heading unwrapped: the cycle's cached copy where ``ref`` is the last reference planned on."""
        return self._ref_heading if ref is self._ref and self._ref_heading is not None else np.unwrap(ref.heading_rad)

    def _use_reference(self, ref: Path) -> np.ndarray:
        if ref is not self._ref:
            self._ref = ref
            self._ref_heading = np.unwrap(ref.heading_rad)
            self._ref_s = ref.s_m
            self._ref_table = np.ascontiguousarray(
                np.column_stack([ref.x_m, ref.y_m, self._ref_heading, ref.curvature_per_m]))
            self._last_s = None
            self._guess = None
        assert self._ref_heading is not None
        return self._ref_heading

    def _project(self, ref: Path, heading_u: np.ndarray, state: CartState) -> tuple[float, float]:
        """Arc length of the cart's projection on the reference and its signed lateral offset."""
        cfg = self.config
        s = ref.s_m
        lo, hi = 0, len(s)
        if self._last_s is not None:
            lo, hi = _projection_window(s, self._last_s - cfg.projection_window_m[0],
                                        self._last_s + cfg.projection_window_m[1] + state.speed_mps)
        for attempt in range(2):
            # the nearest sample, preferring the stretch heading the cart's way (a U-turn brings the
            # reference back nearby); compiled, :meth:`_nearest_sample_reference` is the numpy form
            i, d2 = _nearest_sample(ref.x_m, ref.y_m, ref.heading_rad, state.x_m, state.y_m, state.heading_rad, lo, hi)
            if d2 < 1.0 or attempt == 1:
                break
            lo, hi = 0, len(s)
        h = ref.heading_rad[i]
        ex, ey = state.x_m - ref.x_m[i], state.y_m - ref.y_m[i]
        along = ex * math.cos(h) + ey * math.sin(h)
        lat = -ex * math.sin(h) + ey * math.cos(h)
        s_proj = float(min(max(s[i] + along, 0.0), s[-1]))  # np.clip's steps
        return s_proj, float(lat)

    @staticmethod
    def _nearest_sample_reference(ref: Path, x: float, y: float, heading: float, lo: int, hi: int) -> tuple[int, float]:
        """:func:`_nearest_sample` in numpy (the readable form): the sample in ``lo:hi`` of least
        squared distance plus 4 m^2 where the reference heads more than 90 degrees off the cart's,
        and that score."""
        dx = x - ref.x_m[lo:hi]
        dy = y - ref.y_m[lo:hi]
        dh = np.abs(_wrap(heading - ref.heading_rad[lo:hi]))
        score = dx * dx + dy * dy + np.where(dh > 0.5 * np.pi, 4.0, 0.0)
        i = lo + int(np.argmin(score))
        return i, float(score[i - lo])

    def _interp(self, sq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Reference x, y, unwrapped heading and curvature at arc lengths ``sq`` (linear, clamped)."""
        sq = np.asarray(sq, dtype=float)
        v = _interp_table(self._ref_s, self._ref_table, sq.ravel())
        shape = sq.shape
        return v[:, 0].reshape(shape), v[:, 1].reshape(shape), v[:, 2].reshape(shape), v[:, 3].reshape(shape)

    def _interp_reference(self, sq: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`_interp` in numpy (the readable form)."""
        s = self._ref_s
        idx = np.clip(np.searchsorted(s, sq, side="right"), 1, len(s) - 1)
        s_lo = s[idx - 1]
        ds = s[idx] - s_lo
        t = np.clip((sq - s_lo) / np.where(ds > 0, ds, 1.0), 0.0, 1.0)[..., None]
        lo = self._ref_table[idx - 1]
        v = lo + (self._ref_table[idx] - lo) * t
        return v[..., 0], v[..., 1], v[..., 2], v[..., 3]

    @staticmethod
    def _end_states_reference(cx, cy, ch, ck, offsets):
        """:func:`_end_state_kernel` in numpy (the readable form): end states (N, 4) of Algorithm 1,
        lines 6-9, from the centre states (H,) and the offsets (H, L), and where the offset stays
        well inside the reference's centre of curvature (H, L)."""
        sin_c, cos_c = np.sin(ch)[:, None], np.cos(ch)[:, None]
        ex = cx[:, None] - offsets * sin_c
        ey = cy[:, None] + offsets * cos_c
        eh = np.broadcast_to(ch[:, None], offsets.shape)
        denom = 1.0 - ck[:, None] * offsets
        curv_ok = denom > 0.2
        ek = ck[:, None] / np.where(curv_ok, denom, 1.0)
        return np.column_stack([ex.ravel(), ey.ravel(), _wrap(eh.ravel()), ek.ravel()]), curv_ok

    @staticmethod
    def _candidates_reference(spirals: SpiralSet, conv, sx, sy, sh, sk, offsets, se, s_c):
        """:func:`_candidate_kernel` in numpy (the readable form): the candidates' X, Y, heading,
        curvature and arc length (N, M + E), each spiral's samples followed by its extension along
        the offset reference (samples ``sx .. sk`` (H, E) at arc lengths ``se``, the centres at
        ``s_c``); NaN rows where the spiral did not converge."""
        n_h, n_l = offsets.shape
        off3 = offsets[:, :, None]
        ext_x = (sx[:, None, :] - off3 * np.sin(sh)[:, None, :]).reshape(n_h * n_l, -1)
        ext_y = (sy[:, None, :] + off3 * np.cos(sh)[:, None, :]).reshape(n_h * n_l, -1)
        ext_h = np.broadcast_to(sh[:, None, :], (n_h, n_l, sh.shape[1])).reshape(n_h * n_l, -1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ext_k = (sk[:, None, :] / (1.0 - sk[:, None, :] * off3)).reshape(n_h * n_l, -1)
        ext_len = np.maximum(se - s_c[:, None], 0.0)
        ext_s_off = np.broadcast_to(ext_len[:, None, :], (n_h, n_l, ext_len.shape[1])).reshape(n_h * n_l, -1)
        X = np.concatenate([spirals.x_m, ext_x], axis=1)
        Y = np.concatenate([spirals.y_m, ext_y], axis=1)
        Hd = np.concatenate([spirals.heading_rad, _wrap(ext_h)], axis=1)
        K = np.concatenate([spirals.curvature_per_m, np.where(np.isfinite(ext_k), ext_k, 0.0)], axis=1)
        S = np.concatenate([spirals.s_m, spirals.s_f_m[:, None] + ext_s_off], axis=1)
        bad = ~conv
        X[bad] = Y[bad] = Hd[bad] = K[bad] = S[bad] = np.nan
        return X, Y, Hd, K, S

    def _turn_horizon(self, s0: float, d_max: float) -> float:
        """The longest d <= d_max over which the reference's heading stays within
        ``max_horizon_turn_rad`` of its heading at ``s0``, where the reference turns tighter than
        the speed limiter's turning curvature, and no more than ``min_turn_horizon_m`` beyond the end
        of such a turn (ours; d_max otherwise or when unbounded). Compiled (:func:`_turn_kernel`);
        :meth:`_turn_horizon_reference` is the numpy form."""
        lim = self.config.max_horizon_turn_rad
        if lim is None:
            return d_max
        return _turn_kernel(self._ref_s, self._ref_table, s0, d_max, lim, self.config.speed.turning_curvature_per_m,
                            self.config.min_turn_horizon_m)

    def _turn_horizon_reference(self, s0: float, d_max: float) -> float:
        """:meth:`_turn_horizon` in numpy (the readable form)."""
        lim = self.config.max_horizon_turn_rad
        if lim is None:
            return d_max
        sq = self._turn_u * (d_max / 40.0)  # np.linspace(0, d_max, 41), its steps exactly
        sq[-1] = d_max
        sq = s0 + sq
        _x, _y, h, k = self._interp(sq)
        tight = np.flatnonzero(np.abs(k) > self.config.speed.turning_curvature_per_m)
        if not len(tight):
            return d_max  # a gentle curve (radius >= 5 m): the spirals follow it closely
        # leaving a turn: no further than min_turn_horizon_m past its end, so that the last few
        # degrees of it are not spread over a long spiral (the cart would straighten early)
        d_exit = float(sq[tight[-1]] - s0) + self.config.min_turn_horizon_m
        over = np.flatnonzero(np.abs(h - h[0]) > lim)
        if not len(over):
            return min(d_max, d_exit)
        i = int(over[0])  # interpolate the crossing between samples i - 1 and i
        h0, h1 = abs(h[i - 1] - h[0]), abs(h[i] - h[0])
        u = (lim - h0) / (h1 - h0) if h1 > h0 else 0.0
        return min(float(sq[i - 1] + u * (sq[i] - sq[i - 1]) - s0), d_exit)

    def _horizon_samples_reference(self, s0, d_h, cap, remaining):
        """:func:`_horizon_kernel` in numpy (the readable form): the horizons ``min(d_h * factor, cap,
        remaining)``, the centres' arc lengths, the extensions' and the reference's x, y, heading and
        curvature (each (H, 1 + 12 + E)) at the centres, the spans and the extensions."""
        cfg = self.config
        horizons = np.minimum(np.minimum(d_h * self._factors, cap), remaining)
        s_c = s0 + horizons
        s_span = s0 + self._span_u * horizons[:, None]
        se = s_c[:, None] + cfg.extension_m * self._ext_u[None, :]
        return horizons, s_c, se, self._interp_reference(np.concatenate([s_c[:, None], s_span, se], axis=1))

    def _offsets_reference(self, grid, rx, ry, lane=None):
        """:func:`_lane_kernel` and :func:`_offsets_kernel` in numpy (the readable form): the lane
        width of each horizon, twice the largest clearance over its span (``rx, ry``) unless given,
        clipped to [V_width, max_lane_width_m], and the offsets (H, L) across it."""
        if lane is None:
            lane = 2.0 * self._clearance_reference(grid, rx, ry).max(axis=1)
        v_width = self._offset_width
        lane = np.clip(lane, v_width, self.config.max_lane_width_m)
        return (lane - v_width)[:, None] * self._unit_offsets[None, :]

    # ------------------------------------------------------------------ the cycle
    def plan(
        self,
        cart_state: CartState,
        reference_path: Path,
        perceived_objects: Sequence[PerceivedObject | dict] = (),
        grid: OccupancyGrid | None = None,
    ) -> LocalPlan:
        """One planning cycle: the chosen trajectory, all candidates and the speed limit."""
        cfg = self.config
        geo = cfg.geometry
        state, ref, objects = self._check_inputs(cart_state, reference_path, perceived_objects)
        heading_u = self._use_reference(ref)
        s0, lat0 = self._project(ref, heading_u, state)
        self._last_s = s0
        remaining = float(ref.s_m[-1] - s0)
        v = max(state.speed_mps, 0.0)
        d_h = float(min(max(v * cfg.horizon_time_s, cfg.min_horizon_m), cfg.max_horizon_m))  # finite
        if remaining < cfg.min_plan_length_m:
            speed = SpeedLimit(0.0, SpeedReason.END, f"end of reference in {remaining:.2f} m", math.inf,
                               geo.service_brake_mps2)
            return LocalPlan(None, None, speed, Candidates.empty(), False, "end of reference reached",
                             0.0, s0, d_h)

        factors, f_max = self._factors, self._factor_max
        d_turn = self._turn_horizon(s0, float(d_h * f_max))
        if d_turn < d_h * f_max:  # the reference turns: shrink every horizon alike (ours)
            d_h = max(d_turn / f_max, cfg.min_turn_horizon_m)
        # the horizons, and one lookup for the centres (H, 1), the spans (H, 12) and the extensions
        # (H, E) (compiled; :meth:`_horizon_samples_reference` is the numpy form)
        horizons, s_c, se, (qx, qy, qh, qk) = _horizon_kernel(
            self._ref_s, self._ref_table, s0, d_h, factors, max(d_turn, cfg.min_turn_horizon_m), remaining,
            self._span_u[0], cfg.extension_m, self._ext_u)
        n_h, n_l = len(horizons), cfg.n_offsets
        n_sp = self._span_u.shape[1]
        cx, cy, ch, ck = qx[:, 0], qy[:, 0], qh[:, 0], qk[:, 0]
        rx, ry, rk = qx[:, 1:1 + n_sp], qy[:, 1:1 + n_sp], qk[:, 1:1 + n_sp]
        sx, sy, sh, sk = (a[:, 1 + n_sp:] for a in (qx, qy, qh, qk))

        # lane width per horizon (ours): twice the largest clearance of the reference over the span
        if cfg.lane_width_m is not None:
            lane = np.full(n_h, cfg.lane_width_m)
        elif grid is not None:
            self._use_grid(grid)
            lane = _lane_kernel(self._padded, self._pad_shape[1], self._pad_shape[0], grid.resolution_m,
                                float(grid.origin_m[0]), float(grid.origin_m[1]), rx, ry)
        else:
            lane = np.full(n_h, cfg.default_lane_width_m)
        # (H, L); :meth:`_offsets_reference` is the numpy form
        offsets = _offsets_kernel(lane, self._offset_width, cfg.max_lane_width_m, self._unit_offsets)

        # end states (Algorithm 1, lines 6-9)
        goals, curv_ok = _end_state_kernel(cx, cy, ch, ck, offsets)

        k_steer = geo.max_curvature_per_m
        k_start = float(min(max(state.curvature_per_m(geo.wheelbase_m), -k_steer), k_steer))  # finite
        guess = self._guess if self._guess is not None and len(self._guess) == len(goals) else None
        spirals = self.solver.solve((state.x_m, state.y_m, state.heading_rad, k_start), goals, guess)
        self._guess = spirals.guess

        conv = spirals.converged
        within, valid, straight = _bound_kernel(rk, qh, cfg.max_lattice_curvature_per_m, k_steer, k_start, curv_ok,
                                                spirals.max_abs_curvature_per_m, conv)

        # candidates: spiral samples then the extension along the offset reference
        X, Y, Hd, K, S = _candidate_kernel(spirals.x_m, spirals.y_m, spirals.heading_rad, spirals.curvature_per_m,
                                           spirals.s_m, spirals.s_f_m, conv, sx, sy, sh, sk, offsets, se, s_c)

        # collision check (Fig 8), on the valid candidates only: the others are not candidates
        col_static, first_static, col_obj, first_obj, first_standing = self._check_valid(
            X, Y, Hd, S, valid, v, objects, grid, state)
        # tight spots (ours): where no candidate's circles are clear, or the cart's own circles are
        # already inside the static margin, the body's rectangle on the named geometry decides, for
        # every candidate; a cart on a candidate only the rectangle clears creeps (cfg.tight_speed_mps)
        circles_static = None
        if cfg.exact_static_check and grid is not None and grid.named_obstacles and valid.any():
            ch0, sh0 = math.cos(state.heading_rad), math.sin(state.heading_rad)
            self._use_grid(grid)
            ny2, nx2 = self._pad_shape
            start_clear = _start_clearance_kernel(self._padded, nx2, ny2, grid.resolution_m, float(grid.origin_m[0]),
                                                  float(grid.origin_m[1]), state.x_m, state.y_m, ch0, sh0,
                                                  self._foot_off)
            if start_clear < self._foot_r + cfg.static_margin_m or not (valid & ~col_static & ~col_obj).any():
                circles_static = col_static.copy()
                idx = np.flatnonzero(valid)
                col_static[idx], first_static[idx] = self._exact_static(grid, X[idx], Y[idx], Hd[idx], S[idx])
        # the same against standing objects (ours), where it frees a candidate
        col_obj, first_obj, first_standing = self._objects_on_the_body(
            X, Y, Hd, S, valid, v, objects, state, col_static, (col_obj, first_obj, first_standing))
        collides = col_static | col_obj
        feasible = valid & ~collides
        first_contact = np.minimum(first_static, first_obj)

        # cost (Eq. 15-18)
        h_of = np.repeat(horizons, n_l)
        cs, cr, ce, j_cost, cost = self._costs(spirals, collides, valid, feasible, offsets.ravel(), goals[:, 3], s0,
                                               horizons, h_of, n_h, n_l, straight)

        cost = self._keep_lane(cost, feasible, offsets.ravel(), grid, s0, remaining)

        infeasible_reason = None
        on_reference = None  # the reference from the cart's pose, where it is driven instead (ours)
        if feasible.any():
            chosen = int(np.argmin(cost))
        elif valid.any():
            # every candidate collides: the one whose contact is farthest, ties by cost
            far = np.where(valid, first_contact, -np.inf)
            best = np.flatnonzero(far >= far.max() - cfg.fallback_contact_slack_m)
            chosen = int(best[np.argmin(j_cost[best])])
            infeasible_reason = f"every candidate collides (first contact {first_contact[chosen]:.2f} m ahead)"
            if circles_static is not None and not col_obj[valid].any():  # blocked by static geometry alone
                on_reference = self._reference_if_clear(ref, heading_u, state, s0, lat0,
                                                        float(horizons.max()), objects, grid)
                if on_reference is not None:
                    chosen, infeasible_reason = None, None
        else:
            chosen = None
            infeasible_reason = "no candidate converged within the curvature bound"

        candidates = Candidates(
            offsets_m=offsets.ravel(), horizons_m=h_of, end_states=goals,
            converged=conv, within_bound=within, collides_static=col_static, collides_objects=col_obj,
            first_contact_s_m=first_contact, first_static_contact_s_m=first_static,
            cost_safety=cs, cost_smoothness=cr, cost_offset=ce, cost=cost,
            x_m=X, y_m=Y, heading_rad=Hd, curvature_per_m=K, s_m=S, spirals=spirals,
        )

        if on_reference is not None:
            traj, offset, contact_s = on_reference, 0.0, math.inf
            gaps = longitudinal_gaps(traj, objects, geo, cfg.speed)
        elif chosen is not None:
            traj = Path(X[chosen].copy(), Y[chosen].copy(), Hd[chosen].copy(), K[chosen].copy(), S[chosen].copy())
            offset = float(offsets.ravel()[chosen])
            gaps = longitudinal_gaps(traj, objects, geo, cfg.speed)
            contact_s = self._contact_ahead(first_static[chosen], first_standing, gaps, chosen)
        else:
            traj = self._reference_tail(ref, heading_u, s0, float(horizons.max()))
            offset = 0.0
            contact_s = math.inf
            gaps = longitudinal_gaps(traj, objects, geo, cfg.speed)
        k_ahead = float(np.max(np.abs(np.interp(
            s0 + self._ahead_s, ref.s_m, ref.curvature_per_m))))
        speed = self.speed_limiter.limit(
            state, traj, objects, gaps=gaps, contact_s_m=contact_s, blocked=not feasible.any() and on_reference is None,
            lateral_offset_m=self._avoid_offset(state, objects, offset, lat0),
            distance_to_end_m=remaining - cfg.min_plan_length_m, curvature_ahead_per_m=k_ahead,
        )
        speed = self._stop_if_lost(speed, chosen is None and on_reference is None, state, ref, heading_u, s0, lat0)
        tight = circles_static is not None and chosen is not None and bool(feasible[chosen] and circles_static[chosen])
        if (tight or on_reference is not None) and speed.limit_mps > cfg.tight_speed_mps:
            what = "the body's rectangle decides" if tight else "no candidate clears, following the reference"
            speed = SpeedLimit(cfg.tight_speed_mps, SpeedReason.TIGHT, f"tight: {what}, "
                               f"creeping at {cfg.tight_speed_mps:.2f} m/s", speed.gap_m, geo.service_brake_mps2,
                               speed.object_index)
        return LocalPlan(traj, chosen, speed, candidates, bool(feasible.any()) or on_reference is not None,
                         infeasible_reason, offset, s0, d_h, tight or on_reference is not None)

    # ------------------------------------------------------------------ pieces
    def _stop_if_lost(self, speed: SpeedLimit, no_candidate: bool, state: CartState, ref: Path,
                      heading_u: np.ndarray, s0: float, lat0: float) -> SpeedLimit:
        """Where there is no candidate at all (ours), the reference ahead of the cart's projection is
        driven as the fallback, but not by a cart outside any lane the lattice plans in (more than half
        ``max_lane_width_m`` off the reference) or facing away from it (more than 90 degrees): it stops."""
        if not no_candidate:
            return speed
        h_err = abs(float(_wrap(state.heading_rad - np.interp(s0, ref.s_m, heading_u))))
        if abs(lat0) <= 0.5 * self.config.max_lane_width_m and h_err <= 0.5 * math.pi:
            return speed
        return SpeedLimit(0.0, SpeedReason.STOP, f"stop: no candidate, and the cart is {lat0:+.2f} m and "
                          f"{math.degrees(h_err):.0f} deg off the reference", speed.gap_m,
                          self.config.geometry.service_brake_mps2, speed.object_index)

    def _check_valid(self, X, Y, Hd, S, valid, v, objects, grid, state):
        """:meth:`_collisions` of the candidates in rows ``valid``, spread over all rows (clear, contact
        at inf, where not checked)."""
        return self._collisions(X, Y, Hd, S, valid, v, objects, grid, (state.x_m, state.y_m))

    @staticmethod
    def _contact_ahead(first_static_m: float, first_standing: tuple[np.ndarray, np.ndarray], gaps,
                       chosen: int) -> float:
        """Where the chosen footprint meets the grid, or a standing object that the corridor test does
        not see (beside the corridor, inside the margin); the corridor gap, which has the exact
        geometry and brakes with predicted motion, handles every object in the corridor."""
        first_k, owner_k = first_standing
        contact_obj = math.inf
        if len(owner_k):
            unseen = ~np.isfinite(gaps.gap_m[owner_k])
            contact_obj = float(first_k[chosen, unseen].min()) if unseen.any() else math.inf
        return float(min(first_static_m, contact_obj))

    def _keep_lane(self, cost: np.ndarray, feasible: np.ndarray, offsets: np.ndarray, grid: OccupancyGrid | None,
                   s0: float, remaining: float) -> np.ndarray:
        """The costs with every offset candidate ruled out where the reference passes a place
        narrower than the body's width plus ``narrow_slack_m`` each side within
        ``narrow_lookahead_m`` ahead and a candidate on the reference's own lane is free (ours)."""
        cfg = self.config
        if cfg.narrow_lookahead_m is None or grid is None or not _centre_and_offset_free(offsets, feasible):
            return cost
        if self._narrow_of is None or self._narrow_of[0] is not self._ref or self._narrow_of[1] is not grid:
            # per reference sample: is the reference narrow there (cached per reference and grid)
            self._narrow_of = (self._ref, grid)
            width = 2.0 * self._clearance(grid, self._ref_table[:, 0], self._ref_table[:, 1])
            self._narrow = width < cfg.geometry.width_m + 2.0 * cfg.narrow_slack_m
        if _narrow_ahead(self._ref_s, self._narrow, s0, s0 + min(float(cfg.narrow_lookahead_m), remaining)):
            return np.where(offsets == 0.0, cost, np.inf)
        return cost

    def _avoid_offset(self, state: CartState, objects: list[PerceivedObject], offset: float, lat0: float) -> float:
        """The offset the speed limit's avoiding cap reads: the chosen candidate's, or the cart's own
        where larger; the latter, once the cart is off the line because it avoided a perceived object,
        only while an object is near and not yet behind (``return_clear_m``). Off the line for any
        other reason (a turn's tracking error) the cart's own offset keeps the cap."""
        cfg = self.config
        avoid = cfg.speed.avoid_offset_m
        if abs(lat0) <= 0.5 * avoid and abs(offset) <= avoid:  # back on the line (the cart may still be
            self._avoided = False  # drifting out past the avoid offset when the return is first chosen)
        if abs(offset) > avoid and objects:
            self._avoided = True
        if abs(offset) >= abs(lat0):
            return offset
        if cfg.return_clear_m is None or abs(offset) > avoid or not self._avoided:
            return lat0
        c, s_ = math.cos(state.heading_rad), math.sin(state.heading_rad)
        rear = cfg.geometry.rear_overhang_m
        for o in objects:
            dx, dy = o.x_m - state.x_m, o.y_m - state.y_m
            r = o.bounding_radius_m
            if dx * c + dy * s_ >= -(rear + r) and math.hypot(dx, dy) - r <= cfg.return_clear_m:
                return lat0
        return offset

    def _reference_if_clear(self, ref: Path, heading_u: np.ndarray, state: CartState, s0: float, lat0: float,
                            length: float, objects, grid: OccupancyGrid) -> Path | None:
        """The reference ahead of the cart (``length`` plus the extension) where the cart is on it
        and the body's rectangle, from the cart's own pose on, clears static geometry by the lattice's
        margin rule and the footprint circles clear every object (ours); None otherwise."""
        cfg = self.config
        h_ref = float(np.interp(s0, ref.s_m, heading_u))
        if (not cfg.reference_fallback or abs(lat0) > cfg.reference_fallback_offset_m
                or abs(_wrap(state.heading_rad - h_ref)) > math.radians(cfg.reference_fallback_heading_deg)):
            return None
        tail = self._reference_tail(ref, heading_u, s0, length + cfg.extension_m)
        X = np.concatenate([[state.x_m], tail.x_m])[None, :]
        Y = np.concatenate([[state.y_m], tail.y_m])[None, :]
        H = np.concatenate([[state.heading_rad], tail.heading_rad])[None, :]
        S = np.concatenate([[0.0], tail.s_m])[None, :]
        hit, _first = self._exact_static(grid, X, Y, H, S)
        if hit[0]:
            return None
        if objects:
            _cst, _fst, cob, _fob, _k = self._collisions(X, Y, H, S, np.ones(1, dtype=bool), max(state.speed_mps, 0.0),
                                                        objects, grid, (state.x_m, state.y_m))
            if cob[0]:
                return None
        return tail

    def _use_grid(self, grid: OccupancyGrid) -> None:
        """The clearance map padded with a ring of zeros, flattened (cached per grid)."""
        if self._grid is not grid:
            self._grid = grid
            self._padded = np.pad(grid.clearance_m, 1, constant_values=0.0).ravel()
            self._pad_shape = (grid.shape[0] + 2, grid.shape[1] + 2)

    def _near_circles(self, objects, s_max: float, start_xy) -> tuple[np.ndarray, ...]:
        """The objects' circles (centres, velocities, radii, owners, margins) that can come within
        reach of a candidate of arc length up to ``s_max`` over the prediction (ours: fewer to check)."""
        cfg = self.config
        centres, vel, radii, owner = object_circles(objects)
        person = cfg.object_margin_m if cfg.person_margin_m is None else cfg.person_margin_m
        standing = [o.kind == "person" and math.hypot(o.vx_mps, o.vy_mps) < cfg.standing_speed_mps for o in objects]
        margin = np.array([person if standing[i] else cfg.object_margin_m for i in owner.tolist()])
        reach = s_max + self._foot_off_max + self._foot_r
        # within reach: reach + margin + radius + speed * horizon, compiled (the numpy form is
        # :meth:`_near_reference`)
        near = _near_kernel(centres, vel, radii, margin, reach, cfg.speed.prediction_horizon_s,
                            float(start_xy[0]), float(start_xy[1]))
        if near.all():
            return centres, vel, radii, owner, margin
        return centres[near], vel[near], radii[near], owner[near], margin[near]

    @staticmethod
    def _near_reference(centres, vel, radii, margin, reach, horizon_s, x, y):
        """:func:`_near_kernel` in numpy (the readable form): the object circles that can come within
        ``reach`` (plus their margin and radius and what they move over ``horizon_s``) of (x, y)."""
        reach += margin + radii + np.hypot(vel[:, 0], vel[:, 1]) * horizon_s
        return np.hypot(centres[:, 0] - x, centres[:, 1] - y) < reach

    def _clearance(self, grid: OccupancyGrid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear clearance like :meth:`OccupancyGrid.clearance_at` (0 off the map) at points
        ``x``, ``y`` of one shape, compiled (:func:`planners.collision._bilinear` at each point, on the
        map padded once per grid with a ring of zeros); :meth:`_clearance_reference` is the numpy form."""
        self._use_grid(grid)
        ny2, nx2 = self._pad_shape
        x = np.asarray(x, dtype=float)
        flat = _clearance_kernel(self._padded, nx2, ny2, grid.resolution_m, float(grid.origin_m[0]),
                                 float(grid.origin_m[1]), x.ravel(), np.asarray(y, dtype=float).ravel())
        return flat.reshape(x.shape)

    def _clearance_reference(self, grid: OccupancyGrid, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """:meth:`_clearance` in numpy (the readable form)."""
        self._use_grid(grid)
        ny2, nx2 = self._pad_shape
        res = grid.resolution_m
        fx = np.clip((x - grid.origin_m[0]) / res + 0.5, 0.0, nx2 - 1.000001)
        fy = np.clip((y - grid.origin_m[1]) / res + 0.5, 0.0, ny2 - 1.000001)
        ix = fx.astype(np.intp)
        iy = fy.astype(np.intp)
        tx = fx - ix
        ty = fy - iy
        i00 = iy * nx2 + ix
        c = self._padded
        top = c[i00] * (1.0 - tx) + c[i00 + 1] * tx
        bot = c[i00 + nx2] * (1.0 - tx) + c[i00 + nx2 + 1] * tx
        return top * (1.0 - ty) + bot * ty

    def _check_inputs(self, state, ref, objects):
        if not isinstance(state, CartState):
            raise TypeError(f"cart_state must be a CartState, got {type(state).__name__}")
        vals = (state.x_m, state.y_m, state.heading_rad, state.speed_mps, state.steer_rad)
        if not all(math.isfinite(float(v)) for v in vals):
            raise ValueError(f"cart_state has non-finite fields: {state}")
        if ref is None:
            raise ValueError("reference_path is empty (None)")
        if not isinstance(ref, Path):
            raise TypeError(f"reference_path must be a Path, got {type(ref).__name__}")
        if ref.length_m <= 0:
            raise ValueError("reference_path has zero length")
        objs = []
        for o in objects or ():
            objs.append(PerceivedObject.from_dict(o) if isinstance(o, dict) else o)
        for i, o in enumerate(objs):
            if not isinstance(o, PerceivedObject):
                raise TypeError(f"perceived object {i} must be a PerceivedObject or dict, got {type(o).__name__}")
        return state, ref, objs

    def _collisions(self, X, Y, Hd, S, conv, v, objects, grid, start_xy):
        """Static and object collisions of the candidates in rows ``conv`` of X, Y, Hd, S (the others:
        clear, contact at inf), compiled (:func:`planners.collision.candidate_collisions`);
        :meth:`_collisions_reference` is the array form, kept as the readable definition and checked
        equal in the tests."""
        cfg = self.config
        off, r = self._foot_off, self._foot_r
        if grid is not None:
            self._use_grid(grid)
            ny2, nx2 = self._pad_shape
            clear, res, ox, oy = self._padded, grid.resolution_m, grid.origin_m[0], grid.origin_m[1]
        else:
            clear, nx2, ny2, res, ox, oy = np.zeros(4), 2, 2, 1.0, 0.0, 0.0
        if objects:  # the reach of the checked rows (arc lengths are >= 0: as the reference's max)
            s_max = _rows_max(S, conv)
            centres, vel, radii, owner, margin = self._near_circles(objects, s_max, start_xy)
            moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.05
        else:
            centres, vel, radii, owner, margin = _NO_CIRCLES
            moving = _NO_MOVING
        col_static, first_static, col_obj, first_obj, first_k = candidate_collisions(
            X, Y, Hd, S, conv, off, r, clear, nx2, ny2, res, ox, oy, grid is not None, cfg.static_margin_m,
            cfg.margin_tolerance_m, np.ascontiguousarray(centres), np.ascontiguousarray(vel), radii, moving,
            np.ascontiguousarray(margin, dtype=float), max(v, cfg.min_prediction_speed_mps),
            cfg.speed.prediction_horizon_s,
        )
        if not len(moving):
            return col_static, first_static, col_obj, first_obj, (first_k, owner)
        return col_static, first_static, col_obj, first_obj, (first_k[:, ~moving], owner[~moving])

    def _exact_static(self, grid: OccupancyGrid, X, Y, Hd, S) -> tuple[np.ndarray, np.ndarray]:
        """Static collisions (rows, first contact s) of candidates on the grid's named geometry and
        hall walls, with the body's rectangle at every sample; the margin rule of the circles: contact
        always counts, the static margin only deeper than where the cart already is (ours)."""
        cfg = self.config
        if self._exact is None or self._exact.grid is not grid:
            self._exact = BodyClearance(grid, cfg.geometry)
        clear = self._exact(X, Y, Hd)  # (N, P)
        depth = cfg.static_margin_m - clear
        start_depth = depth[:, :1]
        allowed = np.maximum(start_depth, 0.0) + cfg.margin_tolerance_m
        contact = (clear <= 0.0) & (start_depth < cfg.static_margin_m)
        hit = contact | (depth > allowed)
        return hit.any(axis=1), np.where(hit, S, np.inf).min(axis=1)

    def _objects_on_the_body(self, X, Y, Hd, S, valid, v, objects, state: CartState, col_static, circles):
        """The object half of the collision check (``circles``: ``(col_obj, first_obj, first_standing)``
        by the footprint circles): where no valid candidate is free and some collide with an object,
        the standing objects (as the collision check reads them, <= 0.05 m/s) checked with the body's
        rectangle (:meth:`_exact_objects`) and the moving ones with the circles as before, for every
        valid candidate, if that frees one; else ``circles`` (the fallback of a blocked cycle stays
        the circles'). Only a standing object keeps a cart waiting for good; a moving one's predicted
        footprint keeps the circles' cushion."""
        col_obj = circles[0]
        if (not self.config.exact_object_check or not objects or not col_obj[valid].any()
                or (valid & ~col_static & ~col_obj).any()):
            return circles
        standing = [i for i, o in enumerate(objects) if not math.hypot(o.vx_mps, o.vy_mps) > 0.05]
        if not standing:
            return circles
        col, first, (first_k, owner) = self._exact_objects(X, Y, Hd, S, valid, v, [objects[i] for i in standing],
                                                           state)
        moving = [o for i, o in enumerate(objects) if i not in standing]
        if moving:
            _cs, _fs, col_m, first_m, _k = self._collisions(X, Y, Hd, S, valid, v, moving, None,
                                                            (state.x_m, state.y_m))
            col, first = col | col_m, np.minimum(first, first_m)
        if not (valid & ~col_static & ~col).any():
            return circles
        return col, first, (first_k, np.asarray(standing, dtype=np.intp)[owner])

    def _exact_objects(self, X, Y, Hd, S, rows, v, objects, state: CartState):
        """:meth:`_collisions`' object half for the candidates in ``rows`` with the body's rectangle at
        every sample instead of the footprint circles: ``(col_obj, first_obj, first_standing)`` in its
        form. The same objects' circles, predictions and rules: contact always counts, a margin (now
        the footprint gap it stands for) only deeper than where the cart already is, plus the
        tolerance; a moving object's prediction ends at the horizon (ours)."""
        cfg, geo = self.config, self.config.geometry
        n = X.shape[0]
        centres, vel, radii, owner, margin = self._near_circles(objects, _rows_max(S, rows),
                                                                (state.x_m, state.y_m))
        moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.05
        col_obj = np.zeros(n, dtype=bool)
        first_obj = np.full(n, np.inf)
        first_k = np.full((n, len(radii)), np.inf)
        idx = np.flatnonzero(rows)
        if len(radii) and len(idx):
            x, y, h, s = X[idx], Y[idx], Hd[idx], S[idx]  # (M, P)
            t_raw = s / max(v, cfg.min_prediction_speed_mps)
            t = np.minimum(t_raw, cfg.speed.prediction_horizon_s)[:, :, None]
            dx = centres[:, 0] + vel[:, 0] * t - x[:, :, None]  # (M, P, K), the circles in the body's frame
            dy = centres[:, 1] + vel[:, 1] * t - y[:, :, None]
            c, s_ = np.cos(h)[:, :, None], np.sin(h)[:, :, None]
            along = dx * c + dy * s_
            lat = -dx * s_ + dy * c
            out_x = np.maximum(np.maximum(-geo.rear_overhang_m - along, along - geo.front_from_rear_axle_m), 0.0)
            out_y = np.maximum(np.abs(lat) - geo.half_width_m, 0.0)
            gap = np.hypot(out_x, out_y) - radii  # footprint gap to each circle (< 0: overlapping)
            depth = margin - gap
            allowed = np.maximum(depth[:, :1], 0.0) + cfg.margin_tolerance_m
            known = ~moving | (t_raw < cfg.speed.prediction_horizon_s)[:, :, None]
            hit_k = ((gap < 0.0) | (depth > allowed)) & known  # (M, P, K)
            hit = hit_k.any(axis=2)
            col_obj[idx] = hit.any(axis=1)
            first_obj[idx] = np.where(hit, s, np.inf).min(axis=1)
            first_k[idx] = np.where(hit_k, s[:, :, None], np.inf).min(axis=1)
        return col_obj, first_obj, (first_k[:, ~moving], owner[~moving])

    def _collisions_reference(self, X, Y, Hd, S, conv, v, objects, grid, start_xy):
        cfg = self.config
        n, p = X.shape
        off = self._foot_off
        r = self._foot_r
        if conv.all():
            safe_x, safe_y, safe_h, s_zero = X, Y, Hd, S
        else:
            safe_x = np.where(conv[:, None], X, 0.0)
            safe_y = np.where(conv[:, None], Y, 0.0)
            safe_h = np.where(conv[:, None], Hd, 0.0)
            s_zero = np.where(conv[:, None], S, 0.0)
        cos_h = np.cos(safe_h)
        sin_h = np.sin(safe_h)
        fx = safe_x[:, :, None] + off * cos_h[:, :, None]  # (N, P, C)
        fy = safe_y[:, :, None] + off * sin_h[:, :, None]
        s_safe = np.where(conv[:, None], S, np.inf)
        inf = np.full(n, np.inf)
        if grid is not None:
            clear = self._clearance_reference(grid, fx, fy)
            # into the margin: only deeper than where the cart already is (ours); contact always
            depth = (r + cfg.static_margin_m) - clear  # (N, P, C)
            start_depth = depth[:, :1, :].max(axis=2, keepdims=True)
            allowed = np.maximum(start_depth, 0.0) + cfg.margin_tolerance_m
            # a cart whose circles already overlap the (conservative) map may drive out of it,
            # never deeper (ours); otherwise contact always counts
            contact = (clear < r) & (start_depth <= cfg.static_margin_m)
            hit = (contact | (depth > allowed)).any(axis=2) & conv[:, None]
            col_static = hit.any(axis=1)
            first_static = np.where(hit, s_safe, np.inf).min(axis=1)
        else:
            col_static = np.zeros(n, dtype=bool)
            first_static = inf.copy()
        if objects:
            centres, vel, radii, owner, margin = self._near_circles(objects, float(np.max(s_zero)), start_xy)
        if objects and len(radii):
            v_pred = max(v, cfg.min_prediction_speed_mps)
            t_raw = s_zero / v_pred  # (N, P)
            t = np.minimum(t_raw, cfg.speed.prediction_horizon_s)
            qx = centres[:, 0] + vel[:, 0] * t[:, :, None]  # (N, P, K)
            qy = centres[:, 1] + vel[:, 1] * t[:, :, None]
            dx = fx[:, :, :, None] - qx[:, :, None, :]  # (N, P, C, K)
            dy = fy[:, :, :, None] - qy[:, :, None, :]
            dist = np.sqrt(dx * dx + dy * dy)  # (N, P, C, K)
            depth = (r + radii + margin) - dist
            allowed = np.maximum(depth[:, :1].max(axis=2, keepdims=True), 0.0) + cfg.margin_tolerance_m
            close = (dist < r + radii) | (depth > allowed)
            # a moving object's prediction ends at the horizon: later samples are not checked against it
            moving = np.hypot(vel[:, 0], vel[:, 1]) > 0.05
            known = ~moving | (t_raw < cfg.speed.prediction_horizon_s)[:, :, None]  # (N, P, K)
            hit_k = close.any(axis=2) & known & conv[:, None, None]  # (N, P, K)
            hit = hit_k.any(axis=2)
            col_obj = hit.any(axis=1)
            first_obj = np.where(hit, s_safe, np.inf).min(axis=1)
            # first contact with each standing object's circles, (N, K'), and their owners
            first_standing = np.where(hit_k[:, :, ~moving], s_safe[:, :, None], np.inf).min(axis=1)
            standing_owner = owner[~moving]
        else:
            col_obj = np.zeros(n, dtype=bool)
            first_obj = inf.copy()
            first_standing = np.zeros((n, 0))
            standing_owner = np.zeros(0, dtype=np.intp)
        return col_static, first_static, col_obj, first_obj, (first_standing, standing_owner)

    def _costs(self, spirals, collides, valid, feasible, offsets, end_k, s0, horizons, h_of, n_h, n_l, straight_ref):
        """Cs, Cr, Ce of Eq. 16-18, each normalised (see the module docstring), J of Eq. 15 and J where
        feasible (inf elsewhere); the sums and products are numpy's, the rest one pass
        (:func:`_cost_kernel`, :meth:`_cost_terms_reference` its numpy form)."""
        cfg = self.config
        # Cs: Gaussian-smoothed collision flags over the candidates of each horizon
        fd = collides.reshape(n_h, n_l).astype(float)
        cs = (fd @ self._gauss.T).ravel()
        # Cr: int k^2 ds, exact from the polynomial (+ optional int (dk/ds)^2 ds on the samples)
        cr = spirals.curvature_integral  # (read where valid only)
        if cfg.curvature_rate_weight > 0:
            cr = np.where(valid, cr, 0.0)
            s = np.where(valid[:, None], spirals.s_m, 0.0)
            ds = np.diff(s, axis=1)
            k = np.where(valid[:, None], spirals.curvature_per_m, 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                dk = np.where(ds > 0, np.diff(k, axis=1) / ds, 0.0)
            cr = cr + cfg.curvature_rate_weight * (dk * dk * ds).sum(axis=1)
        # Ce: int e^2 ds, e the lateral offset from the reference (one Newton step of projection)
        ce = _offset_integrand(spirals.x_m, spirals.y_m, spirals.s_m, spirals.s_f_m, valid, h_of, s0, straight_ref,
                               self._ref_s, self._ref_table).sum(axis=1)
        h_max = max(horizons.tolist())
        set_max = cfg.cost_normalisation == "set_max"
        if set_max:
            tops = (0.0, 0.0, 0.0)  # the kernel takes each term's largest value
        else:  # "scale": each term over its natural scale on this set's stretch and lane
            half_range = max(max(map(abs, offsets.tolist())), 0.1)
            tops = (self._gauss_top, cfg.max_lattice_curvature_per_m**2 * h_max, half_range**2 * h_max)
        return _cost_kernel(cs, cr, ce, valid, feasible, end_k, offsets, h_of, h_max, set_max, *tops,
                            cfg.weight_safety, cfg.weight_smoothness, cfg.weight_offset)

    @staticmethod
    def _cost_terms_reference(cs, cr, ce, valid, feasible, end_k, offsets, h_of, h_max, set_max, top_s, top_r, top_e,
                              w_s, w_r, w_e):
        """:func:`_cost_kernel` in numpy (the readable form): Cr and Ce over the same stretch for all
        (ours: shorter candidates continue along their offset lane, ``k_end^2`` and ``delta^2``
        times the rest), the three terms zero where not valid and each over its top (``"set_max"``:
        its largest value), J and J where feasible."""
        rest = h_max - h_of
        cr = cr + end_k * end_k * rest
        ce = ce + offsets * offsets * rest
        terms = [np.where(valid, t, 0.0) for t in (cs, cr, ce)]
        tops = [t.max() for t in terms] if set_max else [top_s, top_r, top_e]
        cs, cr, ce = (t / top if top > 0 else t for t, top in zip(terms, tops, strict=True))
        j = w_s * cs + w_r * cr + w_e * ce
        return cs, cr, ce, j, np.where(feasible, j, np.inf)

    @staticmethod
    def _bound_reference(rk, qh, k_lat, k_steer, k_start, curv_ok, peak, conv):
        """:func:`_bound_kernel` in numpy (the readable form): within the curvature bound (the
        lattice's ``k_lat`` beyond the peak |k_ref| over each horizon's span ``rk``, never above the
        steering limit, or the cart's own ``k_start``), valid (also converged), and whether the
        reference is straight (``rk`` and every heading ``qh`` the first's, within 1e-4)."""
        n_l = curv_ok.shape[1]
        bound_h = np.minimum(np.abs(rk).max(axis=1) + k_lat, k_steer)
        bound = np.maximum(np.repeat(bound_h, n_l), abs(k_start)) + 1e-6
        with np.errstate(invalid="ignore"):
            within = curv_ok.ravel() & (peak <= bound)
        straight = bool(np.abs(rk).max() < 1e-4 and np.abs(qh - qh[0, 0]).max() < 1e-4)
        return within, conv & within, straight

    def _offset_integrand_reference(self, spirals: SpiralSet, valid, h_of, s0, straight_ref):
        """:func:`_offset_integrand` in numpy (the readable form): the trapezoid terms of Ce's
        ``int e^2 ds`` (N, M' - 1), ``e`` the lateral offset from the reference by one Newton step
        of projection from where the candidate's fraction of its length puts it on the horizon; on
        every other sample (e^2 is smooth, the trapezoid does not need them all)."""
        s = np.where(valid[:, None], spirals.s_m, 0.0)
        sub = slice(None, None, 2) if spirals.s_m.shape[1] % 2 else slice(None)
        x = np.where(valid[:, None], spirals.x_m[:, sub], 0.0)
        y = np.where(valid[:, None], spirals.y_m[:, sub], 0.0)
        s_sub = s[:, sub]
        u = s_sub / np.where(valid, spirals.s_f_m, 1.0)[:, None]
        sq = s0 + u * h_of[:, None]
        if straight_ref:  # exact for a straight reference: offsets in its frame at the cart
            rx, ry, rh, _rk = self._interp(np.array([s0]))
            e = -(x - rx[0]) * math.sin(rh[0]) + (y - ry[0]) * math.cos(rh[0])
        else:
            rx, ry, rh, _rk = self._interp(sq)
            along = (x - rx) * np.cos(rh) + (y - ry) * np.sin(rh)
            rx, ry, rh, _rk = self._interp(sq + along)
            e = -(x - rx) * np.sin(rh) + (y - ry) * np.cos(rh)
        return 0.5 * (e[:, 1:] ** 2 + e[:, :-1] ** 2) * np.diff(s_sub, axis=1)

    @staticmethod
    def _reference_tail(ref: Path, heading_u: np.ndarray, s0: float, length: float) -> Path:
        n = max(2, int(math.ceil(length / 0.1)) + 1)
        sq = np.linspace(s0, min(s0 + length, ref.s_m[-1]), n)
        if sq[-1] - sq[0] < 1e-6:
            raise PlanningError("reference has no length left ahead of the cart")
        return Path(
            np.interp(sq, ref.s_m, ref.x_m), np.interp(sq, ref.s_m, ref.y_m),
            _wrap(np.interp(sq, ref.s_m, heading_u)), np.interp(sq, ref.s_m, ref.curvature_per_m),
            sq - sq[0],
        )


@njit(cache=True)
def _interp_at(s_ref, q):  # pragma: no cover - compiled
    """The reference interval ``k`` (samples k - 1, k) and the fraction ``t`` along it of arc length
    ``q``, clamped to the ends: ``table[k - 1] + (table[k] - table[k - 1]) * t`` interpolates."""
    n = s_ref.shape[0]
    k = np.searchsorted(s_ref, q, side="right")
    k = min(max(k, 1), n - 1)
    s_lo = s_ref[k - 1]
    ds = s_ref[k] - s_lo
    t = (q - s_lo) / (ds if ds > 0 else 1.0)
    return k, min(max(t, 0.0), 1.0)


@njit(cache=True)
def _interp_table(s_ref, table, sq):  # pragma: no cover - compiled
    """Rows of ``table`` (one per reference sample at arc lengths ``s_ref``) linearly interpolated at
    ``sq``, clamped to the ends: as ``LatticePlanner._interp_reference``."""
    out = np.empty((sq.shape[0], table.shape[1]))
    for i in range(sq.shape[0]):
        k, t = _interp_at(s_ref, sq[i])
        for c in range(table.shape[1]):
            out[i, c] = table[k - 1, c] + (table[k, c] - table[k - 1, c]) * t
    return out


@njit(cache=True)
def _offset_integrand(x, y, s, s_f, valid, h_of, s0, straight, s_ref, table):  # pragma: no cover - compiled
    """Ce's trapezoid terms, as :meth:`LatticePlanner._offset_integrand_reference`; on a straight
    reference the offsets are taken in its frame at the cart (the reference's pose at ``s0``)."""
    n, m = x.shape
    fx = fy = f_sin = f_cos = 0.0
    if straight:
        k, t = _interp_at(s_ref, s0)
        fx = table[k - 1, 0] + (table[k, 0] - table[k - 1, 0]) * t
        fy = table[k - 1, 1] + (table[k, 1] - table[k - 1, 1]) * t
        rh = table[k - 1, 2] + (table[k, 2] - table[k - 1, 2]) * t
        f_sin, f_cos = math.sin(rh), math.cos(rh)
    step = 2 if m % 2 else 1
    ms = (m + step - 1) // step
    out = np.empty((n, ms - 1))
    e_prev = s_prev = 0.0
    for i in range(n):
        ok = valid[i]
        sf = s_f[i] if ok else 1.0
        for a in range(ms):
            xi = x[i, a * step] if ok else 0.0
            yi = y[i, a * step] if ok else 0.0
            si = s[i, a * step] if ok else 0.0
            if straight:
                e = -(xi - fx) * f_sin + (yi - fy) * f_cos
            else:
                sq = s0 + si / sf * h_of[i]
                k, t = _interp_at(s_ref, sq)
                rx = table[k - 1, 0] + (table[k, 0] - table[k - 1, 0]) * t
                ry = table[k - 1, 1] + (table[k, 1] - table[k - 1, 1]) * t
                rh = table[k - 1, 2] + (table[k, 2] - table[k - 1, 2]) * t
                along = (xi - rx) * math.cos(rh) + (yi - ry) * math.sin(rh)
                k, t = _interp_at(s_ref, sq + along)
                rx = table[k - 1, 0] + (table[k, 0] - table[k - 1, 0]) * t
                ry = table[k - 1, 1] + (table[k, 1] - table[k - 1, 1]) * t
                rh = table[k - 1, 2] + (table[k, 2] - table[k - 1, 2]) * t
                e = -(xi - rx) * math.sin(rh) + (yi - ry) * math.cos(rh)
            if a > 0:
                out[i, a - 1] = 0.5 * (e * e + e_prev * e_prev) * (si - s_prev)
            e_prev, s_prev = e, si
    return out


@njit(cache=True)
def _wrap1(a):  # pragma: no cover - compiled
    """:func:`_wrap` of one number (the same floating-point steps as numpy's)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def _end_state_kernel(cx, cy, ch, ck, offsets):  # pragma: no cover - compiled
    """End states (N, 4) and the curvature test (H, L), as :meth:`LatticePlanner._end_states_reference`."""
    n_h, n_l = offsets.shape
    goals = np.empty((n_h * n_l, 4))
    ok = np.empty((n_h, n_l), dtype=np.bool_)
    for h in range(n_h):
        sin_c, cos_c, head = math.sin(ch[h]), math.cos(ch[h]), _wrap1(ch[h])
        for j in range(n_l):
            o = offsets[h, j]
            i = h * n_l + j
            goals[i, 0] = cx[h] - o * sin_c
            goals[i, 1] = cy[h] + o * cos_c
            goals[i, 2] = head
            denom = 1.0 - ck[h] * o
            ok[h, j] = denom > 0.2
            goals[i, 3] = ck[h] / (denom if denom > 0.2 else 1.0)
    return goals, ok


@njit(cache=True, error_model="numpy")
def _candidate_kernel(sp_x, sp_y, sp_h, sp_k, sp_s, s_f, conv, sx, sy, sh, sk, offsets, se, s_c):  # pragma: no cover
    """The candidates' arrays, as :meth:`LatticePlanner._candidates_reference`, in one pass."""
    n, m = sp_x.shape
    n_h, n_l = offsets.shape
    ne = sx.shape[1]
    X = np.empty((n, m + ne))
    Y = np.empty((n, m + ne))
    Hd = np.empty((n, m + ne))
    K = np.empty((n, m + ne))
    S = np.empty((n, m + ne))
    for h in range(n_h):
        for j in range(n_l):
            i = h * n_l + j
            if not conv[i]:
                X[i, :] = Y[i, :] = Hd[i, :] = K[i, :] = S[i, :] = np.nan
                continue
            X[i, :m] = sp_x[i]
            Y[i, :m] = sp_y[i]
            Hd[i, :m] = sp_h[i]
            K[i, :m] = sp_k[i]
            S[i, :m] = sp_s[i]
            o = offsets[h, j]
            for e in range(ne):
                c = m + e
                X[i, c] = sx[h, e] - o * math.sin(sh[h, e])
                Y[i, c] = sy[h, e] + o * math.cos(sh[h, e])
                Hd[i, c] = _wrap1(sh[h, e])
                k = sk[h, e] / (1.0 - sk[h, e] * o)
                K[i, c] = k if math.isfinite(k) else 0.0
                S[i, c] = s_f[i] + max(se[h, e] - s_c[h], 0.0)
    return X, Y, Hd, K, S


@njit(cache=True)
def _clearance_kernel(clear, nx2, ny2, res, ox, oy, x, y):  # pragma: no cover - compiled
    """Bilinear clearance at each point (x, y), as :meth:`LatticePlanner._clearance_reference`."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = _bilinear(clear, nx2, ny2, res, ox, oy, x[i], y[i])
    return out


@njit(cache=True)
def _nearest_sample(rx, ry, rh, x, y, heading, lo, hi):  # pragma: no cover - compiled
    """As :meth:`LatticePlanner._nearest_sample_reference` (the first of equal scores)."""
    best_i = lo
    best = np.inf
    for i in range(lo, hi):
        dx = x - rx[i]
        dy = y - ry[i]
        score = dx * dx + dy * dy + (4.0 if abs(_wrap1(heading - rh[i])) > 0.5 * np.pi else 0.0)
        if score < best or i == lo:
            best_i, best = i, score
    return best_i, best


@njit(cache=True)
def _bound_kernel(rk, qh, k_lat, k_steer, k_start, curv_ok, peak, conv):  # pragma: no cover - compiled
    """Within the curvature bound, valid, and a straight reference: as :meth:`LatticePlanner._bound_reference`."""
    n_h, n_sp = rk.shape
    n_l = curv_ok.shape[1]
    within = np.empty(n_h * n_l, dtype=np.bool_)
    valid = np.empty(n_h * n_l, dtype=np.bool_)
    k_top = 0.0
    for h in range(n_h):
        top = abs(rk[h, 0])
        for j in range(1, n_sp):
            top = max(top, abs(rk[h, j]))
        k_top = max(k_top, top)
        b = top + k_lat
        b = b if b < k_steer else k_steer
        b = (b if b > abs(k_start) else abs(k_start)) + 1e-6
        for j in range(n_l):
            i = h * n_l + j
            within[i] = curv_ok[h, j] and peak[i] <= b
            valid[i] = conv[i] and within[i]
    h_top = 0.0
    for h in range(qh.shape[0]):
        for j in range(qh.shape[1]):
            h_top = max(h_top, abs(qh[h, j] - qh[0, 0]))
    return within, valid, k_top < 1e-4 and h_top < 1e-4


@njit(cache=True)
def _cost_kernel(cs, cr, ce, valid, feasible, end_k, offsets, h_of, h_max, set_max, top_s, top_r, top_e,
                 w_s, w_r, w_e):  # pragma: no cover - compiled
    """Cs, Cr, Ce normalised, J and J where feasible: as :meth:`LatticePlanner._cost_terms_reference`."""
    n = cs.shape[0]
    t_s = np.empty(n)
    t_r = np.empty(n)
    t_e = np.empty(n)
    for i in range(n):
        rest = h_max - h_of[i]
        ok = valid[i]
        t_s[i] = cs[i] if ok else 0.0
        t_r[i] = cr[i] + end_k[i] * end_k[i] * rest if ok else 0.0
        t_e[i] = ce[i] + offsets[i] * offsets[i] * rest if ok else 0.0
    if set_max:
        top_s, top_r, top_e = _nan_max(t_s), _nan_max(t_r), _nan_max(t_e)
    j = np.empty(n)
    cost = np.empty(n)
    for i in range(n):
        if top_s > 0:
            t_s[i] = t_s[i] / top_s
        if top_r > 0:
            t_r[i] = t_r[i] / top_r
        if top_e > 0:
            t_e[i] = t_e[i] / top_e
        j[i] = w_s * t_s[i] + w_r * t_r[i] + w_e * t_e[i]
        cost[i] = j[i] if feasible[i] else np.inf
    return t_s, t_r, t_e, j, cost


@njit(cache=True)
def _nan_max(a):  # pragma: no cover - compiled
    """``a.max()`` as numpy: NaN where any is NaN (a maximum is exact in any order)."""
    top = a[0]
    for i in range(a.shape[0]):
        if math.isnan(a[i]):
            return a[i]
        top = max(top, a[i])
    return top


@njit(cache=True)
def _turn_kernel(s_ref, table, s0, d_max, lim, k_turn, min_turn):  # pragma: no cover - compiled
    """:meth:`LatticePlanner._turn_horizon_reference` on the reference table (x, y, unwrapped heading,
    curvature at ``s_ref``): the turn's 41 samples over ``d_max`` ahead of ``s0``."""
    sq = np.empty(41)
    h = np.empty(41)
    last_tight = -1
    for i in range(41):
        sq[i] = s0 + (d_max if i == 40 else i * (d_max / 40.0))
        k, t = _interp_at(s_ref, sq[i])
        h[i] = table[k - 1, 2] + (table[k, 2] - table[k - 1, 2]) * t
        kk = table[k - 1, 3] + (table[k, 3] - table[k - 1, 3]) * t
        if abs(kk) > k_turn:
            last_tight = i
    if last_tight < 0:
        return d_max
    d_exit = (sq[last_tight] - s0) + min_turn
    for i in range(41):
        if abs(h[i] - h[0]) > lim:
            h0, h1 = abs(h[i - 1] - h[0]), abs(h[i] - h[0])
            u = (lim - h0) / (h1 - h0) if h1 > h0 else 0.0
            d = sq[i - 1] + u * (sq[i] - sq[i - 1]) - s0
            return d_exit if d_exit < d else d
    return d_exit if d_exit < d_max else d_max


@njit(cache=True)
def _horizon_kernel(s_ref, table, s0, d_h, factors, cap, remaining, span_u, ext_m, ext_u):  # pragma: no cover
    """As :meth:`LatticePlanner._horizon_samples_reference`: horizons (H,), centres' arc lengths (H,),
    extensions' (H, E), and the reference's x, y, heading, curvature (4, H, 1 + 12 + E) there."""
    n_h, n_sp, n_e = factors.shape[0], span_u.shape[0], ext_u.shape[0]
    m = 1 + n_sp + n_e
    horizons = np.empty(n_h)
    s_c = np.empty(n_h)
    se = np.empty((n_h, n_e))
    q = np.empty((4, n_h, m))
    for h in range(n_h):
        d = d_h * factors[h]
        d = d if d < cap else cap
        d = d if d < remaining else remaining
        horizons[h] = d
        s_c[h] = s0 + d
        for j in range(m):
            if j == 0:
                sq = s_c[h]
            elif j <= n_sp:
                sq = s0 + span_u[j - 1] * d
            else:
                sq = s_c[h] + ext_m * ext_u[j - 1 - n_sp]
                se[h, j - 1 - n_sp] = sq
            k, t = _interp_at(s_ref, sq)
            for c in range(4):
                q[c, h, j] = table[k - 1, c] + (table[k, c] - table[k - 1, c]) * t
    return horizons, s_c, se, q


@njit(cache=True)
def _lane_kernel(clear, nx2, ny2, res, ox, oy, rx, ry):  # pragma: no cover - compiled
    """Twice the largest clearance over each horizon's span, as :meth:`LatticePlanner._offsets_reference`."""
    n_h, n_sp = rx.shape
    lane = np.empty(n_h)
    for h in range(n_h):
        top = _bilinear(clear, nx2, ny2, res, ox, oy, rx[h, 0], ry[h, 0])
        for j in range(1, n_sp):
            top = max(top, _bilinear(clear, nx2, ny2, res, ox, oy, rx[h, j], ry[h, j]))
        lane[h] = 2.0 * top
    return lane


@njit(cache=True)
def _offsets_kernel(lane, v_width, max_lane, unit):  # pragma: no cover - compiled
    """The offsets (H, L) across each lane clipped to [v_width, max_lane] (np.clip's steps), as
    :meth:`LatticePlanner._offsets_reference`."""
    out = np.empty((lane.shape[0], unit.shape[0]))
    for h in range(lane.shape[0]):
        w = lane[h]
        w = v_width if v_width > w else w
        w = max_lane if max_lane < w else w
        for j in range(unit.shape[0]):
            out[h, j] = (w - v_width) * unit[j]
    return out


@njit(cache=True)
def _start_clearance_kernel(clear, nx2, ny2, res, ox, oy, x, y, c, s, foot_off):  # pragma: no cover - compiled
    """The least clearance of the footprint circles' centres at the pose (x, y, heading's cos c and sin s),
    as ``LatticePlanner._clearance(grid, x + foot_off * c, y + foot_off * s).min()``."""
    top = np.inf
    for q in range(foot_off.shape[0]):
        top = min(top, _bilinear(clear, nx2, ny2, res, ox, oy, x + foot_off[q] * c, y + foot_off[q] * s))
    return top


@njit(cache=True)
def _near_kernel(centres, vel, radii, margin, reach, horizon_s, x, y):  # pragma: no cover - compiled
    """As :meth:`LatticePlanner._near_reference`."""
    n = radii.shape[0]
    near = np.empty(n, dtype=np.bool_)
    for i in range(n):
        r = reach + (margin[i] + radii[i] + math.hypot(vel[i, 0], vel[i, 1]) * horizon_s)
        near[i] = math.hypot(centres[i, 0] - x, centres[i, 1] - y) < r
    return near


@njit(cache=True)
def _centre_and_offset_free(offsets, feasible):  # pragma: no cover - compiled
    """Whether a feasible candidate is on the reference's lane (offset 0) and one is off it."""
    centre = other = False
    for i in range(offsets.shape[0]):
        if feasible[i]:
            if offsets[i] == 0.0:
                centre = True
            else:
                other = True
    return centre and other


@njit(cache=True)
def _narrow_ahead(s_ref, narrow, s0, s1):  # pragma: no cover - compiled
    """Whether a reference sample from the one before ``s0`` to the one after ``s1`` is narrow."""
    i0 = np.searchsorted(s_ref, s0)
    i1 = np.searchsorted(s_ref, s1)
    for i in range(max(i0 - 1, 0), min(i1 + 1, narrow.shape[0])):
        if narrow[i]:
            return True
    return False


@njit(cache=True)
def _projection_window(s, s_lo, s_hi):  # pragma: no cover - compiled
    """The samples ``lo:hi`` of ``s`` from ``searchsorted(s, s_lo)`` to one past ``searchsorted(s,
    s_hi)``, at least two, within the reference."""
    n = s.shape[0]
    lo = max(int(np.searchsorted(s, s_lo)), 0)
    hi = int(np.searchsorted(s, s_hi)) + 1
    return lo, min(max(hi, lo + 2), n)


@njit(cache=True)
def _rows_max(a, rows):  # pragma: no cover - compiled
    """``float(np.max(a, where=rows[:, None], initial=0.0))``: the largest value in rows ``rows``,
    at least 0 (NaN where one is NaN, as numpy)."""
    top = 0.0
    for i in range(a.shape[0]):
        if rows[i]:
            for j in range(a.shape[1]):
                v = a[i, j]
                if math.isnan(v):
                    return v
                top = max(top, v)
    return top
