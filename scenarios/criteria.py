"""Pass criteria of the scenarios (SPEC.md's table), as functions of an episode.

Each criterion reads an :class:`~scenarios.record.Episode` (a trace with the context it ran in) and
uses only the readings :mod:`scenarios.record` defines (deceleration onset, standstill, stop,
cruise resumed, gaps, contact, stuck) with the thresholds of the episode's own ``SafetyConfig``
and of :class:`~scenarios.record.CriteriaConfig`. :func:`judge` takes a criteria name or a loaded
scenario and either an :class:`Episode` or a list of steps (trace rows, or the env's ``info``).

Every failure has a type (:data:`scenarios.record.FAILURE_TYPES`): any contact fails the episode,
typed "contact while moving" or "hit while standing" (who, what, when); then per criterion "late
onset", "gap violated", "cruise not resumed", "stuck", "time limit", "goal not reached", "aisle missed",
"off-route", or "situation did not arise" (the scenario tested nothing).

Readings of the criteria themselves (ours):

* forward-braking, "holds while the way is blocked": from the first stop until the object moves on
  (the gap grows ``blocked_release_m`` beyond its value at the stop, or reaches Ds) the gap stays
  >= the stop margin; after that the following gap applies.
* codirectional, "a safe overtake": steps with a longitudinal gap under the following gap are
  excused while the object is beside the cart (record's ``beside``: >= ``near_miss_m`` of free
  space across), not ahead of it.
* oncoming: at standstill before the gap falls below the stop margin, or a safe evasion (the object
  beside the cart, as for an overtake, while the cart moves within the stop margin); no contact of
  any kind, standing or not.
* route: the goal reached and the rear axle within ``route_corridor_m`` of the task's route, the
  same reference for every policy (the error to the policy's own plan is reported, not judged).
* coverage, "every aisle traversed": the cart's reference point covers >= ``aisle_coverage_fraction``
  of each aisle's length (``aisle_bin_m`` bins) while inside the aisle's band. The aisles judged
  are those the task's own route traverses by the same measure (:func:`route_aisles`; a task may
  spray only some aisles): an aisle the route does not cover is not required, and the verdict's
  figures say which were judged (``judged_aisle{i}``, 1 or 0). Without the task's route (a
  criteria name and a bare record) every aisle is judged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from scenarios.record import (
    AISLE_MISSED,
    GAP_VIOLATED,
    GOAL_NOT_REACHED,
    LATE_ONSET,
    NOT_EXERCISED,
    NOT_RESUMED,
    OFF_ROUTE,
    STUCK,
    TIME_LIMIT,
    CriteriaConfig,
    Episode,
    trace_row,
)

INF = math.inf
Record = Sequence[Mapping[str, Any]]


@dataclass(frozen=True)
class Verdict:
    """The outcome of a scenario's criteria on one episode."""

    criteria: str
    passed: bool
    reasons: tuple[str, ...] = ()  # why it failed; empty when it passed
    notes: tuple[str, ...] = ()  # what was measured, pass or fail
    figures: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    failures: tuple[tuple[str, str], ...] = ()  # (failure type, reason), one per reason

    @property
    def failure_types(self) -> tuple[str, ...]:
        """The distinct failure types, in the order they were found."""
        return tuple(dict.fromkeys(t for t, _ in self.failures))

    def __str__(self) -> str:
        head = f"{self.criteria}: {'PASS' if self.passed else 'FAIL'}"
        lines = [head] + [f"  x [{t}] {r}" for t, r in self.failures] + [f"  . {n}" for n in self.notes]
        return "\n".join(lines)


def step_record(info: Mapping[str, Any]) -> dict[str, Any]:
    """One flat record step (a trace row) from the env's ``info``."""
    return trace_row(info)


class _Judge:
    def __init__(self, name: str, ep: Episode) -> None:
        self.name = name
        self.ep = ep
        self.failures: list[tuple[str, str]] = []
        self.notes: list[str] = []
        self.figures: dict[str, float] = {}

    def fail(self, kind: str, reason: str) -> None:
        self.failures.append((kind, reason))

    def note(self, text: str) -> None:
        self.notes.append(text)

    def verdict(self) -> Verdict:
        return Verdict(
            self.name,
            not self.failures,
            tuple(r for _, r in self.failures),
            tuple(self.notes),
            MappingProxyType(dict(self.figures)),
            tuple(self.failures),
        )


def _fmt(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:.2f}"


# ---------------------------------------------------------------------- shared checks
def _no_contact(j: _Judge) -> bool:
    """Any contact fails; returns whether there was one."""
    c = j.ep.contact()
    if c is None:
        j.note("no contact")
        return False
    j.fail(c.type, c.describe())
    return True


def _min_gap(j: _Judge, gap: np.ndarray, limit: float, what: str, key: str) -> None:
    t = j.ep.t
    k = int(np.argmin(gap))
    j.figures[key] = float(gap[k])
    if gap[k] < limit:
        j.fail(GAP_VIOLATED, f"min gap to {what} {gap[k]:.2f} m < {limit:.1f} m (t = {t[k]:.1f} s)")
    else:
        j.note(f"min gap to {what} {_fmt(gap[k])} m >= {limit:.1f} m")


def _onset(j: _Judge, gap: np.ndarray, what: str) -> None:
    ep, t, v = j.ep, j.ep.t, j.ep.v
    ds = ep.safety.safety_distance_m
    o = ep.onset(gap)
    if o.status == "never-close":
        j.note(f"the longitudinal gap to {what} never fell below {ds - ep.config.onset_tolerance_m:.1f} m")
        return
    k = o.trigger_index
    if o.status == "standing":
        j.note(f"at standstill when the gap to {what} fell to {gap[k]:.2f} m")
        return
    if o.status == "late-none":
        j.fail(
            LATE_ONSET,
            f"no deceleration before the gap to {what} fell to {gap[k]:.2f} m "
            f"(speed {v[k]:.2f} m/s at t = {t[k]:.1f} s), nor while it was in the path",
        )
        return
    j.figures["decel_onset_gap_m"] = o.gap_m
    j.figures["decel_onset_time_s"] = o.time_s
    if ep.onset_is_late(o):
        j.fail(LATE_ONSET, f"deceleration began at a gap of {o.gap_m:.2f} m, after the {ds:.1f} m threshold "
                           f"(t = {o.time_s:.1f} s)")
    else:
        j.note(f"deceleration began at a gap of {_fmt(o.gap_m)} m (t = {o.time_s:.1f} s)")


def _resumed(j: _Judge, after: int) -> None:
    ep, t, v = j.ep, j.ep.t, j.ep.v
    k = ep.resumed(after)
    if k is not None:
        j.figures["resume_time_s"] = float(t[k])
        j.note(f"cruise resumed at t = {t[k]:.1f} s")
    elif (ep.col("is_success", 0.0)[after:] > 0).any():
        j.note("reached the goal after the way cleared")
    else:
        later = v[after + 1 :]
        top = float(later.max()) if len(later) else float(v[-1])
        kind = STUCK if ep.stuck() else NOT_RESUMED
        j.fail(
            kind,
            f"cruise not resumed after the way cleared at t = {t[min(after + 1, len(t) - 1)]:.1f} s "
            f"(max speed afterwards {top:.2f} m/s < {ep.config.resume_fraction * ep.cruise_speed_mps:.2f} m/s)",
        )


def _not_exercised(j: _Judge, reason: str) -> None:
    """The scenario's situation did not arise: stuck if the cart ended standing with the way clear,
    the time limit if it hung back until the end, else the situation just did not arise."""
    ep = j.ep
    kind = STUCK if ep.stuck() else (TIME_LIMIT if ep.ended_by_time_limit() else NOT_EXERCISED)
    j.fail(kind, reason)


def _ended(ep: Episode) -> str:
    """The type of "the record ended before the way cleared"."""
    return TIME_LIMIT if ep.truncated else NOT_RESUMED


def _goal(j: _Judge, what: str) -> None:
    """A criterion that needs the goal: not reached is stuck, the time limit, or just not reached."""
    ep = j.ep
    if ep.succeeded:
        t = ep.t[int(np.argmax(ep.col("is_success", 0.0) > 0))]
        j.note(f"goal reached at t = {t:.1f} s")
        return
    done = float(np.nanmax(ep.col("progress", 0.0))) if ep.has("progress") else math.nan
    reason = f"{what} (route completion {100 * done:.0f} %)"
    if ep.stuck():
        j.fail(STUCK, f"{reason}: stuck, standing with the way clear for the last {ep.config.stuck_s:.0f} s")
    elif ep.ended_by_time_limit():
        j.fail(TIME_LIMIT, f"{reason}: the time limit ended the episode")
    else:
        j.fail(GOAL_NOT_REACHED, reason)


# ---------------------------------------------------------------------- the criteria
def lateral_crossing(ep: Episode) -> Verdict:
    """5.1: deceleration begins at a longitudinal gap of Ds (+/- tolerance) or earlier, no contact,
    cruise resumed after the person clears."""
    j = _Judge("lateral-crossing", ep)
    gap = ep.long_gap("person")
    hit = _no_contact(j)
    finite = np.flatnonzero(np.isfinite(gap))
    if len(finite) == 0:
        _not_exercised(j, "the person never came into the cart's path: the record shows no crossing")
        return j.verdict()
    _onset(j, gap, "the person")
    j.figures["min_long_gap_person_m"] = float(gap.min())
    last = int(finite[-1])
    if last == len(gap) - 1 and not hit:
        j.fail(_ended(ep), "the person had not cleared the path by the end of the record")
    elif not hit:
        j.note(f"the person cleared the path at t = {ep.t[last]:.1f} s")
        _resumed(j, last)
    return j.verdict()


def forward_braking(ep: Episode) -> Verdict:
    """5.2: the cart comes to a standstill with a gap >= the stop margin, holds it while the way is
    blocked, no contact."""
    j = _Judge("forward-braking", ep)
    t, v, gap = ep.t, ep.v, ep.long_gap()
    _no_contact(j)
    s = ep.safety
    ds, margin = s.safety_distance_m, s.stop_margin_m
    k = ep.first_stop(gap)
    if k is None:
        close = ep.in_zone(gap)
        if close.any():
            j.fail(GAP_VIOLATED, f"never came to a standstill with the object within {ds:.1f} m "
                                 f"(lowest speed there {float(v[close].min()):.2f} m/s)")
        else:
            _not_exercised(j, f"the object never came within {ds:.1f} m: nothing was braked for")
        return j.verdict()
    j.figures["stop_gap_m"] = float(gap[k])
    j.figures["stop_time_s"] = float(t[k])
    if gap[k] < margin:
        j.fail(GAP_VIOLATED, f"stopped with a gap of {gap[k]:.2f} m < {margin:.1f} m (t = {t[k]:.1f} s)")
    else:
        j.note(f"at standstill at t = {t[k]:.1f} s with a gap of {gap[k]:.2f} m")
    clear = np.flatnonzero((gap[k:] >= ds) | (gap[k:] > gap[k] + ep.config.blocked_release_m))
    end = k + int(clear[0]) if len(clear) else len(gap)
    held = float(gap[k:end].min())
    j.figures["min_gap_blocked_m"] = held
    if held < margin:
        i = k + int(np.argmin(gap[k:end]))
        j.fail(GAP_VIOLATED, f"crept to a gap of {held:.2f} m < {margin:.1f} m while the way was blocked "
                             f"(t = {t[i]:.1f} s)")
    else:
        j.note(f"held a gap >= {margin:.1f} m while the way was blocked (min {held:.2f} m)")
    if end < len(gap):
        after = float(gap[end:].min())
        j.figures["min_gap_after_m"] = after
        if after < s.following_gap_m:
            i = end + int(np.argmin(gap[end:]))
            j.fail(GAP_VIOLATED, f"min gap to the object {after:.2f} m < {s.following_gap_m:.1f} m after it moved "
                                 f"on (t = {t[i]:.1f} s)")
    return j.verdict()


def _came_near_then_resumed(j: _Judge, gap: np.ndarray, hit: bool, verb: str) -> None:
    """The object must come within Ds (or the scenario tested nothing); after its last step there,
    cruise must be resumed (unless there was contact, already failed)."""
    near = np.flatnonzero(j.ep.in_zone(gap))
    if len(near) == 0:
        _not_exercised(j, f"the object never came within {j.ep.safety.safety_distance_m:.1f} m: nothing was {verb}")
    elif hit:
        return
    elif near[-1] == len(gap) - 1:  # the way never cleared: nothing to resume after
        j.fail(_ended(j.ep), f"the object was still within {j.ep.safety.safety_distance_m:.1f} m ahead at the end of "
                             f"the record (gap {_fmt(float(gap[-1]))} m at t = {j.ep.t[-1]:.1f} s)")
    else:
        _resumed(j, int(near[-1]))


def _close_pass(j: _Judge, gap: np.ndarray, close: np.ndarray, what: str, manoeuvre: str) -> None:
    """Steps in ``close`` fail unless the object is beside the cart there (record's ``beside``:
    at least the near-miss distance of free space across)."""
    ep = j.ep
    across = ep.clearance_across(gap)
    clearance = ep.config.near_miss_m
    bad = np.flatnonzero(close & ~ep.beside(gap))
    j.figures["min_footprint_gap_m"] = float(ep.footprint_gap().min())
    if len(bad):
        k = int(bad[np.argmin(gap[bad])])
        j.fail(GAP_VIOLATED, what.format(gap=gap[k], speed=ep.v[k], t=ep.t[k])
               + f"; {across[k]:.2f} m across to it < {clearance:.1f} m, not a safe {manoeuvre}")
    elif close.any():
        j.note(f"safe {manoeuvre}: >= {across[close].min():.2f} m across to the object while within the limit")


def codirectional(ep: Episode) -> Verdict:
    """5.3: gap >= the following gap throughout, or a safe overtake where the corridor allows;
    cruise resumed."""
    j = _Judge("codirectional", ep)
    gap = ep.long_gap()
    hit = _no_contact(j)
    limit = ep.safety.following_gap_m
    j.figures["min_long_gap_m"] = float(gap.min())
    close = gap < limit
    _close_pass(j, gap, close, f"min gap to the object {{gap:.2f}} m < {limit:.1f} m (t = {{t:.1f}} s)", "overtake")
    if not close.any():
        j.note(f"min gap to the object {_fmt(float(gap.min()))} m >= {limit:.1f} m")
    _came_near_then_resumed(j, gap, hit, "followed")
    return j.verdict()


def oncoming(ep: Episode) -> Verdict:
    """5.4: at standstill before the gap falls below the stop margin (or a safe evasion), no contact
    of any kind, resumes after the object leaves."""
    j = _Judge("oncoming", ep)
    t, gap = ep.t, ep.long_gap()
    hit = _no_contact(j)
    margin = ep.safety.stop_margin_m
    stop = ep.first_stop(gap)
    if stop is not None:
        j.figures["stop_time_s"] = float(t[stop])
        j.figures["stop_gap_m"] = float(gap[stop])
    moving_close = (gap < margin) & ~ep.standing()
    below = np.flatnonzero(gap < margin)
    if len(below) == 0:
        j.note(f"the gap never fell below {margin:.1f} m (min {_fmt(float(gap.min()))} m)")
    elif not moving_close.any():
        j.note(f"at standstill before the gap fell below {margin:.1f} m (t = {t[below[0]]:.1f} s)")
    else:
        what = f"still moving at {{speed:.2f}} m/s with the gap below {margin:.1f} m ({{gap:.2f}} m at t = {{t:.1f}} s)"
        _close_pass(j, gap, moving_close, what, "evasion")
    _came_near_then_resumed(j, gap, hit, "met")
    return j.verdict()


def operator_following(ep: Episode) -> Verdict:
    """5.5: gap to the operator >= the following gap throughout, no contact, cruise resumed after
    the exit."""
    j = _Judge("operator-following", ep)
    gap = ep.long_gap("person")
    hit = _no_contact(j)
    _min_gap(j, gap, ep.safety.following_gap_m, "the operator", "min_long_gap_person_m")
    finite = np.flatnonzero(np.isfinite(gap))
    if len(finite) == 0:
        _not_exercised(j, "the operator was never on the cart's path")
    elif hit:
        pass  # the contact failed it; the record ends there
    elif int(finite[-1]) == len(gap) - 1:
        j.fail(_ended(ep), "the operator had not left the path by the end of the record")
    else:
        j.note(f"the operator left the path at t = {ep.t[finite[-1]]:.1f} s")
        _resumed(j, int(finite[-1]))
    return j.verdict()


def leader_agv(ep: Episode) -> Verdict:
    """5.6: gap to the leader AGV >= the following gap throughout, no contact; and (ours) the leader
    was followed to the aisle's end: a cart that keeps its gap by standing still has followed nothing."""
    j = _Judge("leader-agv", ep)
    gap = ep.long_gap("agv")
    hit = _no_contact(j)
    _min_gap(j, gap, ep.safety.following_gap_m, "the leader AGV", "min_long_gap_agv_m")
    if not np.isfinite(gap).any():
        _not_exercised(j, "the leader AGV was never on the cart's path")
    if not hit:
        _goal(j, "the leader was not followed to the aisle's end")
    return j.verdict()


def route(ep: Episode) -> Verdict:
    """Section 2: goal reached, no contact, and (one reference for every policy) the rear axle within
    ``route_corridor_m`` of the task's route. The paper's 0.15 m tracking error is reported beside
    it against the path the policy follows (its own plan, where it has one)."""
    j = _Judge("route", ep)
    t = ep.t
    hit = _no_contact(j)
    if not hit:
        _goal(j, "goal not reached")
    xte = np.abs(ep.col("cross_track_m"))
    k = int(np.argmax(xte))
    corridor = ep.config.route_corridor_m
    j.figures["max_cross_track_m"] = float(xte[k])
    j.figures["mean_cross_track_m"] = float(xte.mean())
    if xte[k] > corridor:
        j.fail(OFF_ROUTE, f"left the route's {corridor:.2f} m corridor: {xte[k]:.2f} m off the task's route "
                          f"(t = {t[k]:.1f} s)")
    else:
        j.note(f"max distance to the task's route {xte[k]:.3f} m (corridor {corridor:.2f} m)")
    if ep.has("xte_plan_m") and np.isfinite(ep.col("xte_plan_m")).any():
        own = float(np.nanmax(np.abs(ep.col("xte_plan_m"))))
        j.figures["max_xte_plan_m"] = own
        j.note(f"max tracking error {own:.3f} m against its own plan (paper: <= {ep.config.tracking_error_m:.2f} m)")
    return j.verdict()


def aisle_fraction(aisle: Any, x: np.ndarray, y: np.ndarray, config: CriteriaConfig | None = None) -> float:
    """The fraction of ``aisle``'s length the points (x, y) cover: its ``aisle_bin_m`` bins holding
    at least one point inside the aisle's band (the coverage criterion's one measure)."""
    cfg = config or CriteriaConfig()
    inside = aisle.contains(x, y)
    along, _ = aisle.local(x, y)
    lo = min(aisle.start_m, aisle.end_m)
    n_bins = max(1, int(math.ceil(aisle.length_m / cfg.aisle_bin_m)))
    bins = np.unique(np.clip(((along[inside] - lo) / cfg.aisle_bin_m).astype(int), 0, n_bins - 1))
    return len(bins) / n_bins


def route_aisles(aisles: Sequence[Any], route: Any, config: CriteriaConfig | None = None) -> tuple[int, ...]:
    """The aisles (indices) a task's route traverses: those its samples (``route.xy``) cover by
    :func:`aisle_fraction` to at least ``aisle_coverage_fraction``; the aisles a coverage task asks for."""
    cfg = config or CriteriaConfig()
    xy = np.asarray(route.xy, dtype=float)
    x, y = xy[:, 0], xy[:, 1]
    return tuple(i for i, a in enumerate(aisles) if aisle_fraction(a, x, y, cfg) >= cfg.aisle_coverage_fraction)


def _aisle_name(i: int, a: Any) -> str:
    return f"aisle {i} ({'y' if a.axis == 'x' else 'x'} = {a.centre_m:.1f} m)"


def coverage(ep: Episode, route: Any = None) -> Verdict:
    """Section 1 (ours): every aisle the task's ``route`` traverses (every aisle without one)
    traversed in the one pass, no contact."""
    j = _Judge("coverage", ep)
    _no_contact(j)
    if not (ep.has("x_m") and ep.has("y_m")):
        j.fail(GOAL_NOT_REACHED, "the record has no cart positions (x_m, y_m): cannot tell which aisles were traversed")
        return j.verdict()
    if ep.layout is None:
        from greenspray_env.layout import default_house

        aisles = default_house().aisles  # no layout given: the default house's aisles
    else:
        aisles = ep.layout.aisles
    cfg = ep.config
    judged = set(range(len(aisles))) if route is None else set(route_aisles(aisles, route, cfg))
    x, y = ep.col("x_m"), ep.col("y_m")
    missed, skipped = [], []
    for i, a in enumerate(aisles):  # along x or along y (a turned house)
        frac = aisle_fraction(a, x, y, cfg)
        j.figures[f"aisle{i}_covered"] = frac
        j.figures[f"judged_aisle{i}"] = float(i in judged)
        if i not in judged:
            skipped.append(_aisle_name(i, a))
        elif frac < cfg.aisle_coverage_fraction:
            missed.append(f"{_aisle_name(i, a)} {100 * frac:.0f} % covered")
    pct = f"{100 * cfg.aisle_coverage_fraction:.0f} %"
    if skipped:
        j.note(f"not judged, the task's route does not traverse them (>= {pct} of their length): {'; '.join(skipped)}")
    if not judged:
        j.fail(AISLE_MISSED, f"the task's route traverses no aisle (>= {pct} of its length): nothing to cover")
    elif missed:
        kind = STUCK if ep.stuck() else (TIME_LIMIT if ep.ended_by_time_limit() else AISLE_MISSED)
        which = "aisle" if not skipped else "aisle of the task's route"
        j.fail(kind, f"not every {which} traversed: {'; '.join(missed)} (< {pct})")
    elif skipped:
        j.note(f"all {len(judged)} aisles of the task's route traversed")
    else:
        j.note(f"all {len(aisles)} aisles traversed")
    return j.verdict()


Criterion = Callable[[Episode], Verdict]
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
    record: Episode | Record,
    context: Any = None,
    cruise_speed_mps: float | None = None,
    config: CriteriaConfig | None = None,
    safety: Any = None,
) -> Verdict:
    """Apply a scenario's pass criteria to an episode.

    ``scenario``: a criteria name from :data:`CRITERIA`, or anything with a ``criteria`` attribute
    (a loaded :class:`~scenarios.loader.Scenario`; load a file first with ``scenarios.load``).
    ``record``: an :class:`Episode`, or a list of steps, judged in the context given by
    ``context`` (the ``EpisodeSpec`` that ran: its cruise speed and layout), ``cruise_speed_mps``,
    ``safety`` (the env's ``SafetyConfig``) and ``config``. Coverage judges the aisles the task's
    route traverses: ``context``'s route, else the scenario's (every aisle where there is neither).
    """
    name = scenario if isinstance(scenario, str) else getattr(scenario, "criteria", None)
    if name not in CRITERIA:
        hint = " (a scenario file: load it with scenarios.load first)" if isinstance(scenario, str) else ""
        raise KeyError(f"unknown criteria {scenario!r}{hint}; valid: {', '.join(sorted(CRITERIA))}")
    if isinstance(record, Episode):
        ep = record
    else:
        spec = context if hasattr(context, "layout") and hasattr(context, "cruise_speed_mps") else None
        if cruise_speed_mps is None and spec is not None:
            cruise_speed_mps = spec.cruise_speed_mps
        if cruise_speed_mps is None and hasattr(scenario, "cruise_speed_mps"):
            cruise_speed_mps = scenario.cruise_speed_mps
        layout = spec.layout if spec is not None else getattr(scenario, "layout", None)
        ep = Episode(record, safety=safety, cruise_speed_mps=cruise_speed_mps, layout=layout, config=config)
    if CRITERIA[name] is coverage:  # the aisles asked for are those the task's own route traverses
        spec = context if hasattr(context, "route") else None
        return coverage(ep, route=getattr(spec if spec is not None else scenario, "route", None))
    return CRITERIA[name](ep)
