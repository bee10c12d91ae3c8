"""The episode record: the one place that says what a trace holds and what it measures.

Everything that judges or tabulates an episode reads this module: the pass criteria
(:mod:`scenarios.criteria`), the harness's figures (:mod:`harness.metrics`), the tables and the
figures (:mod:`harness.report`). The env does not import it (it only emits ``info``).

* **Trace** (:data:`TRACE_FIELDS`, :func:`trace_row`): one flat row per control step, built from
  the env's ``info``. An infinite gap (nothing in the path) is ``inf`` in memory and ``null`` in JSON.
* **Episode** (:class:`Episode`): a trace with the context it ran in (the episode's own
  ``SafetyConfig``, its cruise speed, layout, route length, control period, whether it was
  truncated) and the one definition of each reading below.
* **Record** (:func:`make_record`): one JSON object per episode; it carries the thresholds it was
  judged with (``safety``), so a record read back is judged the same way.

Thresholds: the paper's (safety distance Ds, stop margin, following gap) and the standstill speed
come from the episode's :class:`~greenspray_env.safety.SafetyConfig`; the readings marked ours
from :class:`CriteriaConfig`. No other module writes one of these numbers.

Readings (ours, where the paper gives a figure but not how to measure it):

* **Standstill**: speed <= ``SafetyConfig.standstill_mps``.
* **Deceleration onset** ("deceleration began at a gap of g", :meth:`Episode.onset`): take the first
  step where the longitudinal gap falls below Ds less ``onset_tolerance_m``; the deceleration in
  progress then began at the last step before it where the speed was at its running maximum; g
  is the gap at that step. A cart that is not slower there than that maximum (by
  ``decel_tolerance_mps``) has not decelerated yet: the first later step that is, while the object
  is still in the path, dates the onset instead.
* **Stop** (:meth:`Episode.first_stop`): the first step at standstill with the object within Ds.
* **Cruise resumed** (:meth:`Episode.resumed`): after a given step, the speed reaches
  ``resume_fraction`` of the cruise speed (or the goal is reached).
* **Gaps**: longitudinal (``long_gap_*``, along the route from the front bumper, SPEC.md
  "Distances") and footprint (``gap_person_m`` / ``gap_agv_m``: free space between footprints;
  :meth:`Episode.footprint_gap` is the nearer of the two).
* **Beside, not behind** (:meth:`Episode.beside`, a safe overtake or evasion): the free space across
  the path, sqrt(footprint^2 - longitudinal^2), is >= ``near_miss_m``. A cart that closes in on an
  object straight ahead has a footprint gap equal to its longitudinal gap and nothing across:
  tailgating is not an overtake.
* **Contact** (:meth:`Episode.contact`): the first contact, who and when, and whether the cart was
  moving ("contact while moving") or standing ("hit while standing"). Any contact fails.
* **Stuck** (:meth:`Episode.stuck`): the episode ended with the cart at standstill for the last
  ``stuck_s`` with the way clear (no object within Ds along its path).
* **Tracking** (one reference for every policy): the cross-track error to the task's route
  (``cross_track_m``), judged against ``route_corridor_m``; the error to the policy's own plan
  (``xte_plan_m``, where the policy has one) is recorded beside it, not judged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from greenspray_env.safety import SafetyConfig

INF = math.inf

# ---------------------------------------------------------------------- failure types
CONTACT_MOVING = "contact while moving"
HIT_STANDING = "hit while standing"
STUCK = "stuck"
TIME_LIMIT = "time limit"
LATE_ONSET = "late onset"
GAP_VIOLATED = "gap violated"
NOT_RESUMED = "cruise not resumed"
GOAL_NOT_REACHED = "goal not reached"
AISLE_MISSED = "aisle missed"  # coverage: an aisle not traversed though the episode ended otherwise (e.g. at the goal)
OFF_ROUTE = "off-route"
NOT_EXERCISED = "situation did not arise"
POLICY_GAVE_UP = "policy gave up"  # the policy ended the episode itself (e.g. the stack: "not drivable: ...")
#: every failure type a record may carry, in the order the summaries list them
FAILURE_TYPES = (
    CONTACT_MOVING,
    HIT_STANDING,
    STUCK,
    TIME_LIMIT,
    LATE_ONSET,
    GAP_VIOLATED,
    NOT_RESUMED,
    GOAL_NOT_REACHED,
    AISLE_MISSED,
    OFF_ROUTE,
    NOT_EXERCISED,
    POLICY_GAVE_UP,
)


@dataclass(frozen=True)
class CriteriaConfig:
    """The thresholds of the readings that are ours (the paper's come from ``SafetyConfig``)."""

    onset_tolerance_m: float = 0.2  # SPEC.md: deceleration begins at Ds (+/- 0.2 m) or earlier
    tracking_error_m: float = 0.15  # section 6: the paper's tracking figure, reported beside the verdict
    route_corridor_m: float = 0.5  # ours: the rear axle stays this close to the task's route (every policy)
    decel_tolerance_mps: float = 0.03  # ours: a speed drop smaller than this is not a deceleration
    resume_fraction: float = 0.9  # ours: "cruise resumed" = back to this fraction of the cruise speed
    near_miss_m: float = 0.5  # a footprint gap below this is a near miss (SPEC.md); at or above it a
    #                          close pass is a safe overtake or evasion
    stuck_s: float = 3.0  # ours: standing this long at the end, with the way clear, is stuck
    blocked_release_m: float = 0.1  # ours: the way is no longer blocked once the gap grows this much
    aisle_coverage_fraction: float = 0.9  # ours
    aisle_bin_m: float = 0.5  # ours


# ---------------------------------------------------------------------- the trace
#: keys of one trace row, in order
TRACE_FIELDS = (
    "time_s",
    "x_m",
    "y_m",
    "heading_rad",
    "speed_mps",
    "steer_rad",
    "accel_mps2",
    "jerk_mps3",
    "steer_rate_radps",
    "odometer_m",
    "cross_track_m",  # to the task's route (signed, m)
    "xte_plan_m",  # to the policy's own plan (None where it has none)
    "s_m",
    "progress",
    "gap_person_m",
    "gap_agv_m",
    "gap_crops_m",
    "gap_static_m",
    "long_gap_m",
    "long_gap_person_m",
    "long_gap_agv_m",
    "cost",
    "contact",
    "is_success",
    "reward",
    "act_ms",
    "plan_ms",
    "control_ms",
    "speed_limit_mps",
    "speed_reason",
)
_CART = ("x_m", "y_m", "heading_rad", "speed_mps", "steer_rad", "accel_mps2", "jerk_mps3", "steer_rate_radps",
         "odometer_m")
_ROUTE = ("cross_track_m", "s_m", "progress")
#: fields that are None where the policy does not report them (NaN in a column)
_OPTIONAL = ("xte_plan_m", "reward", "act_ms", "plan_ms", "control_ms", "speed_limit_mps")
_SAFETY = ("gap_person_m", "gap_agv_m", "gap_crops_m", "gap_static_m", "long_gap_m", "long_gap_person_m",
           "long_gap_agv_m")


def trace_row(
    info: Mapping[str, Any],
    reward: float | None = None,
    xte_plan_m: float | None = None,
    act_ms: float | None = None,
    timing: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """One trace row (:data:`TRACE_FIELDS`) from the env's ``info`` after a step, plus what the
    harness measured around it (reward, error to the policy's plan, time per step, the policy's
    own timings)."""
    c, r, s = info.get("cart", {}), info.get("route", {}), info.get("safety", {})
    timing = timing or {}
    row: dict[str, Any] = {"time_s": info.get("time_s")}
    row.update({k: c.get(k) for k in _CART})
    row["cross_track_m"] = r.get("cross_track_m")
    row["xte_plan_m"] = xte_plan_m
    row.update({k: r.get(k) for k in _ROUTE[1:]})
    row.update({k: s.get(k, INF) for k in _SAFETY})
    row["cost"] = info.get("cost")
    row["contact"] = info.get("contact") or None  # (the env gives {} before any contact)
    row["is_success"] = bool(info.get("is_success", False))
    row["reward"] = reward
    row["act_ms"] = act_ms
    for k in ("plan_ms", "control_ms", "speed_limit_mps", "speed_reason"):
        row[k] = timing.get(k)
    return row


def _flat(step: Mapping[str, Any]) -> Mapping[str, Any]:
    """A trace row as it is, or the env's nested ``info`` flattened into one."""
    if "cart" in step or "safety" in step or "route" in step:
        return trace_row(step)
    return step


# ---------------------------------------------------------------------- contact
@dataclass(frozen=True)
class Contact:
    """The first contact of an episode: who (kind, name), when, and what the cart was doing."""

    kind: str
    name: str
    time_s: float
    step: int
    cart_speed_mps: float
    standing: bool

    @property
    def type(self) -> str:
        return HIT_STANDING if self.standing else CONTACT_MOVING

    def describe(self) -> str:
        doing = "standing (hit while standing)" if self.standing else f"moving at {self.cart_speed_mps:.2f} m/s"
        return f"contact with {self.kind} '{self.name}' at t = {self.time_s:.1f} s, the cart {doing}"

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "type": self.type}


@dataclass(frozen=True)
class Onset:
    """Where a deceleration began (:meth:`Episode.onset`); ``index`` None when it did not."""

    index: int | None
    gap_m: float | None
    time_s: float | None
    status: str  # "onset", "late-none" (no deceleration while in the path), "standing", "never-close"
    trigger_index: int | None = None  # the first step below Ds - tolerance


# ---------------------------------------------------------------------- the episode
class Episode:
    """A trace with its context and the one definition of each reading (see the module docstring).

    ``steps``: trace rows (or the env's nested ``info`` dicts). ``safety``: the episode's own
    ``SafetyConfig`` (a mapping of its fields, as in a record read back, is accepted; default: the
    defaults). ``cruise_speed_mps``: the episode's cruise speed (default 4 km/h, the paper's).
    ``layout``: the episode's layout (its aisles for coverage). ``truncated``: the episode hit its
    time limit.
    """

    def __init__(
        self,
        steps: Sequence[Mapping[str, Any]],
        safety: SafetyConfig | Mapping[str, Any] | None = None,
        cruise_speed_mps: float | None = None,
        layout: Any = None,
        route_length_m: float | None = None,
        dt_s: float = 0.1,
        truncated: bool = False,
        config: CriteriaConfig | None = None,
    ) -> None:
        if len(steps) == 0:
            raise ValueError("an episode record needs at least one step")
        self.steps = [_flat(s) for s in steps]
        self.safety = safety_config(safety)
        self.cruise_speed_mps = 4.0 / 3.6 if cruise_speed_mps is None else float(cruise_speed_mps)
        self.layout = layout
        self.route_length_m = route_length_m
        self.dt_s = float(dt_s)
        self.truncated = bool(truncated)
        self.config = config or CriteriaConfig()
        self._cols: dict[tuple[str, float | None], np.ndarray] = {}

    # -------------------------------------------------------------- columns
    def __len__(self) -> int:
        return len(self.steps)

    def col(self, key: str, default: float | None = None) -> np.ndarray:
        """A column as floats; a gap recorded as None (JSON's infinity) is ``inf``; a missing value
        is ``default`` or a clear error."""
        if (key, default) in self._cols:
            return self._cols[(key, default)]
        is_gap = "gap" in key
        vals = []
        for i, s in enumerate(self.steps):
            v = s.get(key, default)
            if v is None and key in s:
                v = INF if is_gap else (math.nan if key in _OPTIONAL else None)
            if v is None:
                raise ValueError(f"record step {i} has no {key!r}")
            vals.append(float(v))
        a = np.asarray(vals, dtype=float)
        self._cols[(key, default)] = a
        return a

    def has(self, key: str) -> bool:
        return all(key in s for s in self.steps)

    @property
    def t(self) -> np.ndarray:
        return self.col("time_s")

    @property
    def v(self) -> np.ndarray:
        return self.col("speed_mps")

    @property
    def succeeded(self) -> bool:
        return bool((self.col("is_success", 0.0) > 0).any())

    def standing(self) -> np.ndarray:
        """Steps at standstill."""
        return self.v <= self.safety.standstill_mps

    def long_gap(self, kind: str | None = None) -> np.ndarray:
        """Longitudinal gap to the nearest object (``kind`` None), person or AGV."""
        return self.col({None: "long_gap_m", "person": "long_gap_person_m", "agv": "long_gap_agv_m"}[kind])

    def footprint_gap(self) -> np.ndarray:
        """Footprint gap to the nearest actor (person or AGV)."""
        return np.fmin(self.col("gap_person_m", INF), self.col("gap_agv_m", INF))

    def clearance_across(self, gap: np.ndarray) -> np.ndarray:
        """Free space across the path to the nearest actor, from its footprint gap and its
        longitudinal gap: sqrt(footprint^2 - longitudinal^2). About 0 for an object straight ahead
        (its footprint gap is its longitudinal gap), its lateral gap for one beside the cart."""
        fp = self.footprint_gap()
        g = np.where(np.isfinite(gap), gap, 0.0)
        return np.sqrt(np.maximum(fp * fp - g * g, 0.0))

    def beside(self, gap: np.ndarray) -> np.ndarray:
        """Steps where the object is beside the cart, not ahead of it: at least the near-miss
        distance of free space across (a safe overtake or evasion)."""
        return self.clearance_across(gap) >= self.config.near_miss_m

    def in_zone(self, gap: np.ndarray) -> np.ndarray:
        """Steps with the object within Ds along the path."""
        return gap < self.safety.safety_distance_m

    # -------------------------------------------------------------- readings
    def contact(self) -> Contact | None:
        for i, s in enumerate(self.steps):
            c = s.get("contact")
            if c:
                # standing only if it stood through the step the contact happened in
                v = self.col("speed_mps", math.nan)  # NaN where the record has no speed: not standing
                speed = float(max(v[i - 1], v[i]) if i > 0 else v[i])
                if isinstance(c, Mapping):
                    kind, name = str(c.get("kind", "?")), str(c.get("name", "?"))
                    when = float(c.get("time_s", self.t[i]))
                else:
                    kind, name, when = "?", str(c), float(self.t[i])
                return Contact(kind, name, when, i, speed, speed <= self.safety.standstill_mps)
        return None

    def onset(self, gap: np.ndarray) -> Onset:
        """Where the deceleration for the object at ``gap`` began (module docstring)."""
        cfg, ds = self.config, self.safety.safety_distance_m
        v, t = self.v, self.t
        below = np.flatnonzero(gap < ds - cfg.onset_tolerance_m)
        if len(below) == 0:
            return Onset(None, None, None, "never-close")
        k = int(below[0])
        if v[k] <= self.safety.standstill_mps:
            return Onset(None, None, None, "standing", k)
        peak = float(np.max(v[: k + 1]))
        onset = int(np.flatnonzero(v[: k + 1] >= peak - 1e-12)[-1])
        if v[k] > peak - cfg.decel_tolerance_mps:
            running = np.maximum.accumulate(v)
            end = int(np.flatnonzero(np.isfinite(gap))[-1]) + 1  # while the object is (predicted) in the path
            later = np.flatnonzero(v[k:end] < running[k:end] - cfg.decel_tolerance_mps)
            if len(later) == 0:
                return Onset(None, None, None, "late-none", k)
            first = k + int(later[0])
            onset = int(np.flatnonzero(v[: first + 1] >= running[first] - 1e-12)[-1])
        return Onset(onset, float(gap[onset]), float(t[onset]), "onset", k)

    def onset_is_late(self, o: Onset) -> bool:
        return o.gap_m is not None and o.gap_m < self.safety.safety_distance_m - self.config.onset_tolerance_m

    def first_stop(self, gap: np.ndarray) -> int | None:
        """The first step at standstill with the object within Ds."""
        k = np.flatnonzero(self.standing() & self.in_zone(gap))
        return int(k[0]) if len(k) else None

    def resumed(self, after: int) -> int | None:
        """The first step after ``after`` back at cruise (``resume_fraction`` of the cruise speed)."""
        later = self.v[after + 1 :] >= self.config.resume_fraction * self.cruise_speed_mps
        return after + 1 + int(np.argmax(later)) if later.any() else None

    def stuck(self) -> bool:
        """The episode ended with the cart standing for the last ``stuck_s`` with the way clear."""
        n = max(1, int(round(self.config.stuck_s / self.dt_s)))
        if len(self) < n:
            return False
        tail = slice(len(self) - n, len(self))
        standing = self.col("speed_mps", math.nan) <= self.safety.standstill_mps
        clear = ~self.in_zone(self.col("long_gap_m", INF))
        return bool(standing[tail].all() and clear[tail].all())

    def ended_by_time_limit(self) -> bool:
        return self.truncated and not self.succeeded and self.contact() is None


def safety_config(safety: SafetyConfig | Mapping[str, Any] | None) -> SafetyConfig:
    """A ``SafetyConfig`` from itself, a mapping of its fields (a record's ``safety``) or None."""
    if safety is None:
        return SafetyConfig()
    if isinstance(safety, SafetyConfig):
        return safety
    names = {f.name for f in fields(SafetyConfig)}
    return SafetyConfig(**{k: v for k, v in safety.items() if k in names})


def episode_from_env(steps: Sequence[Mapping[str, Any]], env: Any, truncated: bool = False) -> Episode:
    """An :class:`Episode` of ``steps`` in the context of the env's current episode (the one that
    ran: its own safety thresholds, cruise speed, layout, route, control period)."""
    u = env.unwrapped
    ep = u.episode
    return Episode(
        steps,
        safety=u.safety_config,
        cruise_speed_mps=ep.cruise_speed_mps,
        layout=ep.layout,
        route_length_m=ep.route.length_m,
        dt_s=u.sim_config.dt_control_s,
        truncated=truncated,
    )


# ---------------------------------------------------------------------- the paper's figures
#: what the paper reports for each of its scenarios (docs/SPEC.md's table), printed beside the
#: measured figures; a gap given as a SafetyConfig field name is that field's value
PAPER_FIGURES: Mapping[str, Mapping[str, Any]] = {
    "lateral-crossing": {"onset_gap_m": "safety_distance_m", "onset_time_s": 1.0},
    "forward-braking": {"zone_time_s": 2.0, "stop_gap_m": "stop_margin_m"},
    "codirectional": {"min_follow_gap_m": "following_gap_m"},
    "oncoming": {"onset_gap_m": "safety_distance_m", "stop_time_s": 2.0, "stop_gap_m": "stop_margin_m"},
    "operator-following": {"onset_time_s": 1.0, "min_follow_gap_m": "following_gap_m"},
    "leader-agv": {"min_follow_gap_m": "following_gap_m"},
    "route": {"xte_plan_max_m": "tracking_error_m"},
}
#: the measured figures of the paper's timings (record keys) and how a table titles them
TIMING_FIGURES = (
    ("onset_gap_m", "onset gap (m)"),
    ("onset_time_s", "onset time (s)"),
    ("zone_time_s", "Ds reached (s)"),
    ("stop_gap_m", "stop gap (m)"),
    ("stop_time_s", "stop time (s)"),
    ("min_follow_gap_m", "min follow gap (m)"),
    ("xte_plan_max_m", "max xte to own path (m)"),
)


def paper_figures(criteria: str, safety: SafetyConfig | None = None) -> dict[str, float]:
    """The paper's value of each timing figure of a scenario (empty where the paper gives none)."""
    s, c = safety or SafetyConfig(), CriteriaConfig()
    out = {}
    for k, v in PAPER_FIGURES.get(criteria, {}).items():
        out[k] = float(getattr(s, v, None) or getattr(c, v)) if isinstance(v, str) else float(v)
    return out


def timings(ep: Episode, criteria: str) -> dict[str, float | None]:
    """The figures the paper gives timings for, measured on this episode: deceleration onset (time
    and gap, to the object the scenario is about), when the object first came within Ds, the
    first stop (time and gap), the least following gap (where the cart followed: longitudinal gap
    while the object was within Ds)."""
    gap = ep.long_gap({"lateral-crossing": "person", "operator-following": "person", "leader-agv": "agv"}.get(criteria))
    o = ep.onset(gap)
    zone = np.flatnonzero(ep.in_zone(gap))
    stop = ep.first_stop(gap)
    finite = gap[np.isfinite(gap)]
    xte_plan = np.abs(ep.col("xte_plan_m")) if ep.has("xte_plan_m") else np.array([math.nan])
    return {
        "onset_gap_m": o.gap_m,
        "onset_time_s": o.time_s,
        "zone_time_s": float(ep.t[zone[0]]) if len(zone) else None,
        "stop_gap_m": float(gap[stop]) if stop is not None else None,
        "stop_time_s": float(ep.t[stop]) if stop is not None else None,
        "min_follow_gap_m": float(finite.min()) if finite.size else None,
        "xte_plan_max_m": float(np.nanmax(xte_plan)) if np.isfinite(xte_plan).any() else None,
    }


# ---------------------------------------------------------------------- the record
def make_record(
    keys: Mapping[str, Any],
    ep: Episode,
    verdict: Any,
    figures: Mapping[str, Any],
    terminated: bool,
    truncated: bool,
) -> dict[str, Any]:
    """The per-episode record: ``keys`` (policy, scenario, seed...), the outcome, the verdict with
    its failure types, the contact (who, what, when), the paper's timings, the figures, and the
    thresholds it was judged with."""
    contact = ep.contact()
    rec: dict[str, Any] = dict(keys)
    rec.update(
        {
            "terminated": bool(terminated),
            "truncated": bool(truncated),
            "passed": bool(verdict.passed),
            "failure_types": list(verdict.failure_types),
            "reasons": list(verdict.reasons),
            "criteria": verdict.criteria,
            "contact": None if contact is None else contact.as_dict(),
        }
    )
    rec.update(figures)
    rec.update(timings(ep, verdict.criteria))
    rec["verdict_figures"] = dict(verdict.figures)
    rec["safety"] = asdict(ep.safety)
    rec["cruise_speed_mps"] = ep.cruise_speed_mps
    return rec
