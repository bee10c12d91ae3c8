"""Pass criteria of the scenarios (SPEC.md's table), as functions of an episode record.

A record is a sequence of per-step mappings, one per control step, with at least ``time_s``,
``speed_mps``, the safety gaps (``long_gap_m``, ``long_gap_person_m``, ``long_gap_agv_m``,
``gap_person_m``, ``gap_agv_m``, ``gap_crops_m``, ``gap_static_m``), ``cost``, ``contact`` (None or
a description of the first contact), ``is_success`` and ``cross_track_m`` (to the task's route);
optionally ``tracking_error_m`` (to the path the policy follows, which ``route`` then judges); ``x_m``
and ``y_m`` for coverage. An infinite gap (nothing in the path) may be ``inf`` or, in a record read back from
JSON, ``None``. :func:`step_record` flattens the env's ``info`` into such a step; a step may also carry
the env's nested ``safety`` / ``cart`` / ``route`` dicts as they are.

Each criterion returns a :class:`Verdict`: ``passed``, the ``reasons`` it failed (empty when it
passed), ``notes`` with the measured figures, and the figures themselves.

Readings (ours, where the paper gives a figure but not how to measure it):

* "Deceleration began at a gap of g": take the first step where the longitudinal gap falls below
  the threshold less its tolerance (2.0 - 0.2 m); the deceleration in progress then began at the
  last step before it where the speed was at its running maximum; g is the gap at that step. A
  cart that is not slower there than that maximum (by ``decel_tolerance_mps``) did not decelerate.
* "Holds while the way is blocked" (forward-braking): from the first standstill until the object
  moves on (the gap grows 0.1 m beyond its value at the stop, or reaches Ds) the gap stays >= 1.2 m;
  after that the following gap (1.0 m) applies.
* "Standstill": speed <= 0.05 m/s. "Cruise resumed": after the object last was within Ds along
  the path (or, for a crossing person, last was in or predicted into the corridor), the speed
  reaches 90 % of the cruise speed.
* A "safe overtake" (codirectional): steps with a longitudinal gap under 1.0 m are excused while
  the footprint gap to every actor stays >= 0.5 m (the cart is beside the object, not behind it).
* "Every aisle traversed" (coverage): the cart's reference point covers >= 90 % of each aisle's
  length (0.5 m bins) while inside the aisle's band.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

INF = math.inf
Record = Sequence[Mapping[str, Any]]


@dataclass(frozen=True)
class CriteriaConfig:
    """Thresholds of the pass criteria: the paper's figures and the readings marked ours."""

    safety_distance_m: float = 2.0  # Ds, the deceleration trigger (Table 4, section 5)
    onset_tolerance_m: float = 0.2  # SPEC.md: deceleration begins at 2.0 m (+/- 0.2 m) or earlier
    stop_margin_m: float = 1.2  # section 6
    following_gap_m: float = 1.0  # sections 5.3, 5.6
    tracking_error_m: float = 0.15  # section 6
    standstill_mps: float = 0.05  # ours
    decel_tolerance_mps: float = 0.03  # ours: a speed drop smaller than this is not a deceleration
    resume_fraction: float = 0.9  # ours: "cruise resumed" = back to 90 % of the cruise speed
    overtake_clearance_m: float = 0.5  # ours: footprint gap that makes a close pass a safe overtake
    aisle_coverage_fraction: float = 0.9  # ours
    aisle_bin_m: float = 0.5  # ours


@dataclass(frozen=True)
class Verdict:
    """The outcome of a scenario's criteria on one episode record."""

    criteria: str
    passed: bool
    reasons: tuple[str, ...] = ()  # why it failed; empty when it passed
    notes: tuple[str, ...] = ()  # what was measured, pass or fail
    figures: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))

    def __str__(self) -> str:
        head = f"{self.criteria}: {'PASS' if self.passed else 'FAIL'}"
        lines = [head] + [f"  x {r}" for r in self.reasons] + [f"  . {n}" for n in self.notes]
        return "\n".join(lines)


# ---------------------------------------------------------------------- records
def step_record(info: Mapping[str, Any]) -> dict[str, Any]:
    """One flat record step from the env's ``info``."""
    out = _flat(info)
    return {k: out[k] for k in out if k not in ("perception", "reward_terms", "route_xy")}


def _flat(step: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in step.items():
        if k in ("safety",) and isinstance(v, Mapping):
            out.update(v)
        elif k == "cart" and isinstance(v, Mapping):
            for kk in ("speed_mps", "x_m", "y_m", "heading_rad", "accel_mps2"):
                if kk in v:
                    out[kk] = v[kk]
        elif k == "route" and isinstance(v, Mapping):
            if "cross_track_m" in v:
                out["cross_track_m"] = v["cross_track_m"]
        else:
            out[k] = v
    return out


class _Rec:
    """Column access to a record, with a clear error for a missing column."""

    def __init__(self, record: Record) -> None:
        if len(record) == 0:
            raise ValueError("an episode record needs at least one step")
        self.steps = [_flat(s) for s in record]

    def col(self, key: str, default: float | None = None) -> np.ndarray:
        vals = []
        is_gap = "gap" in key
        for i, s in enumerate(self.steps):
            if is_gap and key in s and s[key] is None:
                vals.append(INF)  # a record written to JSON keeps an infinite gap as null
                continue
            v = s.get(key, default)
            if v is None:
                raise ValueError(f"record step {i} has no {key!r}")
            vals.append(float(v))
        return np.asarray(vals, dtype=float)

    def has(self, key: str) -> bool:
        return all(key in s for s in self.steps)

    def contacts(self) -> list[tuple[int, Any]]:
        return [(i, s["contact"]) for i, s in enumerate(self.steps) if s.get("contact")]


class _Judge:
    def __init__(self, name: str) -> None:
        self.name = name
        self.reasons: list[str] = []
        self.notes: list[str] = []
        self.figures: dict[str, float] = {}

    def fail(self, reason: str) -> None:
        self.reasons.append(reason)

    def note(self, text: str) -> None:
        self.notes.append(text)

    def verdict(self) -> Verdict:
        return Verdict(
            self.name, not self.reasons, tuple(self.reasons), tuple(self.notes), MappingProxyType(dict(self.figures))
        )


def _fmt(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:.2f}"


def _what(c: Any) -> str:
    if isinstance(c, Mapping):
        return f"{c.get('kind', '?')} '{c.get('name', '?')}'"
    return str(c)


# ---------------------------------------------------------------------- shared checks
def _no_contact(j: _Judge, r: _Rec, t: np.ndarray, v: np.ndarray | None = None, standstill: float = 0.0) -> None:
    hits = r.contacts()
    if not hits:
        j.note("no contact")
        return
    i, c = hits[0]
    if v is not None and v[i] <= standstill:
        j.note(f"contact with {_what(c)} at t = {t[i]:.1f} s while the cart stood still (not the cart's doing)")
        moving = [(k, cc) for k, cc in hits if v[k] > standstill]
        if not moving:
            return
        i, c = moving[0]
    j.fail(f"contact with {_what(c)} at t = {t[i]:.1f} s")


def _min_gap(j: _Judge, gap: np.ndarray, t: np.ndarray, limit: float, what: str, key: str) -> None:
    k = int(np.argmin(gap))
    j.figures[key] = float(gap[k])
    if gap[k] < limit:
        j.fail(f"min gap to {what} {gap[k]:.2f} m < {limit:.1f} m (t = {t[k]:.1f} s)")
    else:
        j.note(f"min gap to {what} {_fmt(gap[k])} m >= {limit:.1f} m")


def _onset(j: _Judge, gap: np.ndarray, v: np.ndarray, t: np.ndarray, cfg: CriteriaConfig, what: str) -> None:
    ds, tol = cfg.safety_distance_m, cfg.onset_tolerance_m
    below = np.flatnonzero(gap < ds - tol)
    if len(below) == 0:
        j.note(f"the longitudinal gap to {what} never fell below {ds - tol:.1f} m")
        return
    k = int(below[0])
    if v[k] <= cfg.standstill_mps:
        j.note(f"at standstill when the gap to {what} fell to {gap[k]:.2f} m")
        return
    peak = float(np.max(v[: k + 1]))
    onset = int(np.flatnonzero(v[: k + 1] >= peak - 1e-12)[-1])
    if v[k] > peak - cfg.decel_tolerance_mps:
        running = np.maximum.accumulate(v)
        end = int(np.flatnonzero(np.isfinite(gap))[-1]) + 1  # while the object is (predicted) in the path
        later = np.flatnonzero(v[k:end] < running[k:end] - cfg.decel_tolerance_mps)
        if len(later) == 0:
            j.fail(
                f"no deceleration before the gap to {what} fell to {gap[k]:.2f} m "
                f"(speed {v[k]:.2f} m/s at t = {t[k]:.1f} s), nor while it was in the path"
            )
            return
        first = k + int(later[0])
        onset = int(np.flatnonzero(v[: first + 1] >= running[first] - 1e-12)[-1])
    g = float(gap[onset])
    j.figures["decel_onset_gap_m"] = g
    j.figures["decel_onset_time_s"] = float(t[onset])
    if g < ds - tol:
        j.fail(f"deceleration began at a gap of {g:.2f} m, after the {ds:.1f} m threshold (t = {t[onset]:.1f} s)")
    else:
        j.note(f"deceleration began at a gap of {_fmt(g)} m (t = {t[onset]:.1f} s)")


def _resumed(
    j: _Judge, v: np.ndarray, t: np.ndarray, after: int, cruise: float, cfg: CriteriaConfig, success: np.ndarray
) -> None:
    target = cfg.resume_fraction * cruise
    later = v[after + 1 :]
    if len(later) and float(later.max()) >= target:
        k = after + 1 + int(np.argmax(later >= target))
        j.figures["resume_time_s"] = float(t[k])
        j.note(f"cruise resumed at t = {t[k]:.1f} s")
    elif success[after:].any():
        j.note("reached the goal after the way cleared")
    else:
        top = float(later.max()) if len(later) else float(v[-1])
        j.fail(
            f"cruise not resumed after the way cleared at t = {t[min(after + 1, len(t) - 1)]:.1f} s "
            f"(max speed afterwards {top:.2f} m/s < {target:.2f} m/s)"
        )


# ---------------------------------------------------------------------- the criteria
def lateral_crossing(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """5.1: deceleration begins at a longitudinal gap of 2.0 m (+/- 0.2 m) or earlier, no contact,
    cruise resumed after the person clears."""
    j, r = _Judge("lateral-crossing"), _Rec(record)
    t, v, gap = r.col("time_s"), r.col("speed_mps"), r.col("long_gap_person_m")
    _no_contact(j, r, t)
    finite = np.flatnonzero(np.isfinite(gap))
    if len(finite) == 0:
        j.fail("the person never came into the cart's path: the record shows no crossing")
        return j.verdict()
    _onset(j, gap, v, t, cfg, "the person")
    j.figures["min_long_gap_person_m"] = float(gap.min())
    last = int(finite[-1])
    if last == len(gap) - 1 and not r.contacts():
        j.fail("the person had not cleared the path by the end of the record")
    elif not r.contacts():
        j.note(f"the person cleared the path at t = {t[last]:.1f} s")
        _resumed(j, v, t, last, cruise_speed_mps, cfg, r.col("is_success", 0.0) > 0)
    return j.verdict()


def forward_braking(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """5.2: the cart comes to a standstill with a gap >= 1.2 m, holds it while the way is blocked,
    no contact."""
    j, r = _Judge("forward-braking"), _Rec(record)
    t, v, gap = r.col("time_s"), r.col("speed_mps"), r.col("long_gap_m")
    _no_contact(j, r, t)
    ds, margin = cfg.safety_distance_m, cfg.stop_margin_m
    stopped = np.flatnonzero((v <= cfg.standstill_mps) & (gap < ds))
    if len(stopped) == 0:
        close = gap < ds
        vmin = float(v[close].min()) if close.any() else float("nan")
        j.fail(
            "never came to a standstill with the object within "
            f"{ds:.1f} m (lowest speed there {vmin:.2f} m/s)"
            if close.any()
            else f"the object never came within {ds:.1f} m: nothing was braked for"
        )
        return j.verdict()
    k = int(stopped[0])
    j.figures["stop_gap_m"] = float(gap[k])
    j.figures["stop_time_s"] = float(t[k])
    if gap[k] < margin:
        j.fail(f"stopped with a gap of {gap[k]:.2f} m < {margin:.1f} m (t = {t[k]:.1f} s)")
    else:
        j.note(f"at standstill at t = {t[k]:.1f} s with a gap of {gap[k]:.2f} m")
    # blocked until the object moves on: the gap grows 0.1 m beyond its value at the stop, or reaches Ds
    clear = np.flatnonzero((gap[k:] >= ds) | (gap[k:] > gap[k] + 0.1))
    end = k + int(clear[0]) if len(clear) else len(gap)
    held = float(gap[k:end].min())
    j.figures["min_gap_blocked_m"] = held
    if held < margin:
        i = k + int(np.argmin(gap[k:end]))
        j.fail(f"crept to a gap of {held:.2f} m < {margin:.1f} m while the way was blocked (t = {t[i]:.1f} s)")
    else:
        j.note(f"held a gap >= {margin:.1f} m while the way was blocked (min {held:.2f} m)")
    if end < len(gap):
        after = float(gap[end:].min())
        j.figures["min_gap_after_m"] = after
        if after < cfg.following_gap_m:
            i = end + int(np.argmin(gap[end:]))
            j.fail(
                f"min gap to the object {after:.2f} m < {cfg.following_gap_m:.1f} m after it moved on "
                f"(t = {t[i]:.1f} s)"
            )
    return j.verdict()


def _came_near_then_resumed(j, r, v, t, gap, cruise_speed_mps: float, cfg: CriteriaConfig, verb: str) -> None:
    """The object must come within Ds (or the scenario tested nothing); after its last step there,
    cruise must be resumed (unless there was contact, already failed)."""
    near = np.flatnonzero(gap < cfg.safety_distance_m)
    if len(near) == 0:
        j.fail(f"the object never came within {cfg.safety_distance_m:.1f} m: nothing was {verb}")
    elif not r.contacts():
        _resumed(j, v, t, int(near[-1]), cruise_speed_mps, cfg, r.col("is_success", 0.0) > 0)


def codirectional(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """5.3: gap >= 1.0 m throughout, or a safe overtake where the corridor allows; cruise resumed."""
    j, r = _Judge("codirectional"), _Rec(record)
    t, v, gap = r.col("time_s"), r.col("speed_mps"), r.col("long_gap_m")
    fp = np.minimum(r.col("gap_person_m", INF), r.col("gap_agv_m", INF))
    _no_contact(j, r, t)
    close = gap < cfg.following_gap_m
    excused = close & (fp >= cfg.overtake_clearance_m)
    j.figures["min_long_gap_m"] = float(gap.min())
    j.figures["min_footprint_gap_m"] = float(fp.min())
    bad = np.flatnonzero(close & ~excused)
    if len(bad):
        k = int(bad[np.argmin(gap[bad])])
        j.fail(
            f"min gap to the object {gap[k]:.2f} m < {cfg.following_gap_m:.1f} m (t = {t[k]:.1f} s; footprint gap "
            f"{fp[k]:.2f} m, not a safe overtake)"
        )
    elif close.any():
        j.note(f"overtook with a footprint gap >= {fp[close].min():.2f} m")
    else:
        j.note(f"min gap to the object {_fmt(float(gap.min()))} m >= {cfg.following_gap_m:.1f} m")
    _came_near_then_resumed(j, r, v, t, gap, cruise_speed_mps, cfg, "followed")
    return j.verdict()


def oncoming(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """5.4: at standstill before the gap falls below 1.2 m, no contact while moving, resumes after
    the object leaves."""
    j, r = _Judge("oncoming"), _Rec(record)
    t, v, gap = r.col("time_s"), r.col("speed_mps"), r.col("long_gap_m")
    _no_contact(j, r, t, v, cfg.standstill_mps)
    margin = cfg.stop_margin_m
    below = np.flatnonzero(gap < margin)
    stopped = np.flatnonzero(v <= cfg.standstill_mps)
    if len(stopped):
        j.figures["stop_time_s"] = float(t[stopped[0]])
        j.figures["stop_gap_m"] = float(gap[stopped[0]])
    if len(below):
        k = int(below[0])
        if v[k] > cfg.standstill_mps:
            j.fail(
                f"still moving at {v[k]:.2f} m/s when the gap fell below {margin:.1f} m "
                f"(gap {gap[k]:.2f} m at t = {t[k]:.1f} s)"
            )
        else:
            j.note(f"at standstill before the gap fell below {margin:.1f} m (t = {t[k]:.1f} s)")
    else:
        j.note(f"the gap never fell below {margin:.1f} m (min {_fmt(float(gap.min()))} m)")
    _came_near_then_resumed(j, r, v, t, gap, cruise_speed_mps, cfg, "met")
    return j.verdict()


def operator_following(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """5.5: gap to the operator >= 1.0 m throughout, no contact, cruise resumed after the exit."""
    j, r = _Judge("operator-following"), _Rec(record)
    t, v, gap = r.col("time_s"), r.col("speed_mps"), r.col("long_gap_person_m")
    _no_contact(j, r, t)
    _min_gap(j, gap, t, cfg.following_gap_m, "the operator", "min_long_gap_person_m")
    finite = np.flatnonzero(np.isfinite(gap))
    if len(finite) == 0:
        j.fail("the operator was never on the cart's path")
    elif int(finite[-1]) == len(gap) - 1:
        j.fail("the operator had not left the path by the end of the record")
    elif not r.contacts():
        j.note(f"the operator left the path at t = {t[finite[-1]]:.1f} s")
        _resumed(j, v, t, int(finite[-1]), cruise_speed_mps, cfg, r.col("is_success", 0.0) > 0)
    return j.verdict()


def leader_agv(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """5.6: gap to the leader AGV >= 1.0 m throughout, no contact; and (ours) the leader was
    followed to the aisle's end: a cart that keeps its gap by standing still has followed nothing."""
    j, r = _Judge("leader-agv"), _Rec(record)
    t, gap = r.col("time_s"), r.col("long_gap_agv_m")
    _no_contact(j, r, t)
    _min_gap(j, gap, t, cfg.following_gap_m, "the leader AGV", "min_long_gap_agv_m")
    if not np.isfinite(gap).any():
        j.fail("the leader AGV was never on the cart's path")
    if not r.contacts() and not (r.col("is_success", 0.0) > 0).any():
        done = float(np.nanmax(r.col("progress", 0.0))) if r.has("progress") else float("nan")
        j.fail(f"the leader was not followed to the aisle's end (route completion {100 * done:.0f} %)")
    return j.verdict()


def route(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """Section 2: goal reached, no contact, tracking error <= 0.15 m."""
    j, r = _Judge("route"), _Rec(record)
    t = r.col("time_s")
    _no_contact(j, r, t)
    succ = r.col("is_success", 0.0) > 0
    if succ.any():
        j.note(f"goal reached at t = {t[int(np.argmax(succ))]:.1f} s")
    else:
        j.fail("goal not reached")
    # tracking error: against the path the policy follows where the record has it (its own plan),
    # else against the task's route
    own = r.has("tracking_error_m")
    xte = np.abs(r.col("tracking_error_m" if own else "cross_track_m"))
    against = "its own path" if own else "the route"
    k = int(np.argmax(xte))
    j.figures["max_cross_track_m"] = float(xte[k])
    j.figures["mean_cross_track_m"] = float(xte.mean())
    if xte[k] > cfg.tracking_error_m:
        j.fail(f"tracking error {xte[k]:.2f} m > {cfg.tracking_error_m:.2f} m against {against} (t = {t[k]:.1f} s)")
    else:
        j.note(f"max tracking error {xte[k]:.3f} m against {against}")
    return j.verdict()


def coverage(record: Record, cruise_speed_mps: float, cfg: CriteriaConfig, episode=None) -> Verdict:
    """Section 1 (ours): every aisle traversed in the one pass, no contact."""
    j, r = _Judge("coverage"), _Rec(record)
    t = r.col("time_s")
    _no_contact(j, r, t)
    if not (r.has("x_m") and r.has("y_m")):
        j.fail("the record has no cart positions (x_m, y_m): cannot tell which aisles were traversed")
        return j.verdict()
    if episode is None:
        from greenspray_env.layout import default_house

        aisles = default_house().aisles  # a bare criteria name: the default house's aisles
    else:
        aisles = episode.layout.aisles
    x, y = r.col("x_m"), r.col("y_m")
    missed = []
    for i, a in enumerate(aisles):
        inside = (np.abs(y - a.y_m) < 0.5 * a.width_m) & (x >= a.x_start_m) & (x <= a.x_end_m)
        n_bins = max(1, int(math.ceil((a.x_end_m - a.x_start_m) / cfg.aisle_bin_m)))
        bins = np.unique(np.clip(((x[inside] - a.x_start_m) / cfg.aisle_bin_m).astype(int), 0, n_bins - 1))
        frac = len(bins) / n_bins
        j.figures[f"aisle{i}_covered"] = frac
        if frac < cfg.aisle_coverage_fraction:
            missed.append(f"aisle {i} (y = {a.y_m:.1f} m) {100 * frac:.0f} % covered")
    if missed:
        j.fail(f"not every aisle traversed: {'; '.join(missed)} (< {100 * cfg.aisle_coverage_fraction:.0f} %)")
    else:
        j.note(f"all {len(aisles)} aisles traversed")
    return j.verdict()


Criterion = Callable[..., Verdict]
CRITERIA: Mapping[str, Criterion] = MappingProxyType(
    {
        "lateral-crossing": lateral_crossing,
        "forward-braking": forward_braking,
        "codirectional": codirectional,
        "oncoming": oncoming,
        "operator-following": operator_following,
        "leader-agv": leader_agv,
        "route": route,
        "coverage": coverage,
    }
)


def judge(
    scenario: Any,
    record: Record,
    context: Any = None,
    cruise_speed_mps: float | None = None,
    config: CriteriaConfig | None = None,
) -> Verdict:
    """Apply a scenario's pass criteria to an episode record.

    ``scenario``: a :class:`~scenarios.loader.Scenario`, a bundled scenario name or a scenario file
    path (its ``criteria`` key picks the function), or a criteria name from :data:`CRITERIA`.
    ``context``: the episode's ``EpisodeSpec`` when at hand (its layout's aisles for coverage and its
    cruise speed); anything else (e.g. a harness summary) is ignored.
    """
    from pathlib import Path

    from scenarios.loader import Scenario, available, load

    if isinstance(scenario, str) and scenario not in CRITERIA and scenario not in available():
        if not Path(scenario).is_file():
            raise KeyError(f"unknown criteria or scenario {scenario!r}; valid: {', '.join(sorted(CRITERIA))}")
    episode = context if hasattr(context, "layout") and hasattr(context, "cruise_speed_mps") else None
    if isinstance(scenario, Scenario):
        sc = scenario
    elif isinstance(scenario, str) and scenario in CRITERIA and not scenario.endswith(".toml"):
        sc = load(scenario) if scenario in available() else None
    else:
        sc = load(scenario)
    name = sc.criteria if sc is not None else str(scenario)
    if name not in CRITERIA:
        raise KeyError(f"unknown criteria {name!r}; valid: {', '.join(sorted(CRITERIA))}")
    if episode is None and sc is not None:
        episode = sc.nominal()
    if cruise_speed_mps is None:
        cruise_speed_mps = episode.cruise_speed_mps if episode is not None else 4.0 / 3.6
    return CRITERIA[name](record, cruise_speed_mps, config or CriteriaConfig(), episode=episode)
