"""The global planning pipeline of the paper's section 2 and the metrics of its Table 2.

``plan(grid, start, goal, method)`` runs A* (:mod:`planners.astar`: traditional Eq. 1, or
improved with Table 1's five directions and Eq. 2's dynamic weight), then turning-point removal
and Bézier corners (:mod:`planners.smoothing`, Eq. 3-7), and returns both the raw and the
smoothed :class:`~planners.types.Path` with the figures Table 2 reports.

Table 2's reading (ours, as SPEC.md puts it): the paper's "traditional A*" row is the raw grid
path; its "improved A*" row is the full pipeline (search, turning-point removal, smoothing).
Both raw and smoothed metrics are kept for both methods, so a fairer comparison (traditional
search plus the same smoothing) is also at hand. "Number of collisions" becomes "dangerous
points" (ours): samples, 0.1 m apart along the path, whose clearance is below half the cart's
width plus 0.1 m. Turning angle: the sum of absolute heading changes along the path's samples.

Multi-leg form (ours, what :class:`planners.stack.PaperStack` drives): ``via`` points between the
start and the goal are passed in order, one search per leg on one prepared grid; with
``keep_via_points`` the turning-point removal runs per leg, so the via points stay corners, and
the Bézier corners run over the whole. With ``via_tolerance_m`` each via point's corner is capped
so that its curve passes within the tolerance of the point (a corner the cap leaves too sharp for
the steering limit is reported as any such corner), and a via point the path to drive still
misses by more is named in ``problems``. A via point where the path doubles back (a cusp: the
cart cannot turn on the spot) is kept as the cusp and named in ``problems``, tolerance or not.

Drivability (ours, SPEC.md's "never silently"): :func:`drivability` checks a path as the cart
would drive it, and ``PlanResult.problems`` lists every reason it cannot: each corner whose
curvature exceeds the cart's steering limit (by more than ``curvature_tolerance``; a sharp
vertex kept by the smoother counts with infinite curvature), footprint circles that come into an
obstacle along it, and a body that does not fit at the start (the rear overhang behind it
included) or at the goal (the front beyond it along the final heading included). Obstacles are
named where the grid knows their names. ``collision_free`` (also ``drivable``) is "no problems".
Peak curvature in the metrics is the path's true peak: the larger of its sampled curvature and
its heading change per arc length between samples (infinite at a kept sharp vertex).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from planners.astar import AStarConfig, AStarResult, SearchSpace, as_point, astar, hypot_table, prepare
from planners.grid import OccupancyGrid
from planners.smoothing import (
    _COS_REVERSAL,
    SmoothingConfig,
    SmoothingResult,
    footprint_margin,
    path_footprint_margin,
    remove_redundant_turning_points,
    smooth,
    smooth_corners,
    spread_within,
    turning_point_indices,
)
from planners.types import Path, PlanningError, VehicleGeometry
from planners.validation import check_fields


class LeadInError(PlanningError):
    """No free lead-in ahead of the start along its heading."""

_VEHICLE = VehicleGeometry()  # the default cart (a frozen value, not a tunable)


@dataclass(frozen=True)
class MetricsConfig:
    """How Table 2's figures are measured (ours)."""

    #: a sample is "dangerous" below half the width plus this clearance (m).
    danger_margin_m: float = 0.1
    #: sample spacing for dangerous points (m).
    sample_spacing_m: float = 0.1
    #: footprint circles for the collision figure.
    footprint_circles: int = 7

    def __post_init__(self) -> None:
        check_fields(self, positive=("sample_spacing_m",), counts=("footprint_circles",))


@dataclass(frozen=True)
class DrivabilityConfig:
    """How :func:`drivability` checks a path (ours)."""

    #: footprint circles along the cart's axis (the stack uses the lattice's count, 3).
    footprint_circles: int = 7
    #: relative slack on the steering limit before a corner counts as too sharp.
    curvature_tolerance: float = 0.02
    #: the path is checked at this spacing (m).
    sample_spacing_m: float = 0.1
    #: with the cart's heading at the start: the most the path may leave the start away from it
    #: (degrees; the cart cannot turn on the spot).
    max_start_turn_deg: float = 20.0

    def __post_init__(self) -> None:
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        if self.footprint_circles < 1:
            raise ValueError(f"DrivabilityConfig.footprint_circles must be >= 1, got {self.footprint_circles}")
        if not self.curvature_tolerance >= 0:
            raise ValueError(f"DrivabilityConfig.curvature_tolerance must be >= 0, got {self.curvature_tolerance}")
        if not self.sample_spacing_m > 0:
            raise ValueError(f"DrivabilityConfig.sample_spacing_m must be > 0, got {self.sample_spacing_m}")


@dataclass(frozen=True)
class GlobalPlannerConfig:
    """One config for the pipeline: the search, the smoothing, the metrics and the drivability check."""

    astar: AStarConfig = field(default_factory=AStarConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    drivability: DrivabilityConfig = field(default_factory=DrivabilityConfig)
    #: smooth the path (turning-point removal and Bézier corners) for either method.
    smooth: bool = True
    #: with a start heading: the search starts this far ahead of the start along it (m, ours);
    #: the one lead-in of the project (the stack plans with it).
    lead_in_m: float = 1.0
    #: with via points: turning-point removal per leg, so the via points stay corners (ours).
    keep_via_points: bool = True
    #: with via points (ours): the path to drive passes each within this distance (m), or its
    #: ``problems`` say by how much it misses; with ``keep_via_points`` each via point's corner is
    #: capped so that its curve passes within it (a corner that then turns too sharply for the
    #: steering limit is reported as such). 0.5 m: the default cart's tightest corner through a
    #: right-angle via point (its Bézier at the steering limit, as a circular arc of its 1.13 m
    #: turning radius) passes 0.47 m from the point, so a smaller default would call every
    #: right-angle via point undrivable; 0.5 m is also the corridor the judge keeps the rear axle
    #: in round a task's route. None: no bound (a via point is a corner the smoother may move or cut).
    via_tolerance_m: float | None = 0.5

    def __post_init__(self) -> None:
        check_fields(self, positive=("via_tolerance_m",))
        kinds = {"astar": AStarConfig, "smoothing": SmoothingConfig, "metrics": MetricsConfig,
                 "drivability": DrivabilityConfig, "smooth": bool, "keep_via_points": bool}
        for name, kind in kinds.items():  # (a trial: astar="improved" failed deep in plan() instead)
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"GlobalPlannerConfig.{name} must be a {kind.__name__}, got {getattr(self, name)!r}")
        if not (math.isfinite(self.lead_in_m) and self.lead_in_m >= 0):
            raise ValueError(f"GlobalPlannerConfig.lead_in_m must be a finite number >= 0, got {self.lead_in_m}")


@dataclass(frozen=True)
class Drivability:
    """What :func:`drivability` found: the verdict, its figures and every problem in words."""

    problems: tuple[str, ...]
    peak_curvature_per_m: float  # true peak (see the module doc)
    peak_curvature_xy: tuple[float, float]
    min_circle_clearance_m: float  # least clearance - radius of the footprint circles along the path
    min_clearance_xy: tuple[float, float]

    @property
    def drivable(self) -> bool:
        return not self.problems

    def as_dict(self) -> dict:
        return {"drivable": self.drivable, "problems": list(self.problems),
                "peak_curvature_per_m": self.peak_curvature_per_m, "peak_curvature_xy": self.peak_curvature_xy,
                "min_circle_clearance_m": self.min_circle_clearance_m, "min_clearance_xy": self.min_clearance_xy}


@dataclass(frozen=True)
class PathMetrics:
    """Table 2's figures for one path."""

    length_m: float
    turning_deg: float
    dangerous_points: int
    min_clearance_m: float  # reference point, at the metric samples
    min_footprint_margin_m: float  # footprint circles over the route (>= 0: clear)
    peak_curvature_per_m: float


@dataclass(frozen=True, eq=False)
class PlanResult:
    """Raw and smoothed paths with their metrics and the costs of computing them."""

    method: str
    raw: Path
    smoothed: Path | None
    search: AStarResult
    smoothing: SmoothingResult | None
    raw_metrics: PathMetrics
    smoothed_metrics: PathMetrics | None
    search_time_s: float
    total_time_s: float
    #: what is wrong with the path to drive, in words (:func:`drivability`); empty when the cart
    #: can drive it: every corner within the steering limit, the footprint clear along it, the
    #: body clear at the start and at the goal, and each via point passed (never silently)
    problems: tuple[str, ...] = ()
    #: the drivability figures of the path to drive
    check: Drivability | None = None

    @property
    def collision_free(self) -> bool:
        """The path to drive is drivable: no problem found (the name is kept from Table 2's
        "collisions"; it means every check of :func:`drivability` passed)."""
        return not self.problems

    @property
    def drivable(self) -> bool:
        return not self.problems

    @property
    def expanded_nodes(self) -> int:
        return self.search.expanded_nodes

    @property
    def fallback_expansions(self) -> int:
        return self.search.fallback_expansions

    @property
    def path(self) -> Path:
        """The path to drive: smoothed when smoothing ran, else raw."""
        return self.smoothed if self.smoothed is not None else self.raw

    def table2_row(self) -> dict[str, float]:
        """The paper's row: traditional = raw search path, improved = the full pipeline."""
        m = self.raw_metrics if self.method == "traditional" or self.smoothed_metrics is None \
            else self.smoothed_metrics
        t = self.search_time_s if self.method == "traditional" else self.total_time_s
        return {
            "length_m": m.length_m,
            "turning_deg": m.turning_deg,
            "dangerous_points": float(m.dangerous_points),
            "expanded_nodes": float(self.expanded_nodes),
            "time_s": t,
        }


def path_metrics(
    grid: OccupancyGrid,
    path: Path,
    vehicle: VehicleGeometry = _VEHICLE,
    config: MetricsConfig = MetricsConfig(),
) -> PathMetrics:
    """Length, turning angle, dangerous points, clearance and peak curvature of a path."""
    samples = path.resample(config.sample_spacing_m)
    clearance = grid.clearance_at(samples.xy)
    fp = path_footprint_margin(grid, path, vehicle, config.footprint_circles)
    return PathMetrics(
        length_m=path.length_m,
        turning_deg=path.total_turning_deg(),
        dangerous_points=int(np.sum(clearance < vehicle.half_width_m + config.danger_margin_m)),
        min_clearance_m=float(clearance.min()),
        min_footprint_margin_m=float(fp.min()),
        peak_curvature_per_m=true_peak_curvature(path)[0],
    )


def _discrete_curvature(path: Path) -> np.ndarray:
    """Per sample, the larger of its |curvature| and the heading change per arc length to its
    neighbours; infinite where the heading jumps between coincident samples."""
    k = np.abs(np.asarray(path.curvature_per_m, dtype=float))
    dh = np.abs((np.diff(path.heading_rad) + np.pi) % (2 * np.pi) - np.pi)
    ds = np.diff(path.s_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = np.where(ds > 1e-9, dh / np.maximum(ds, 1e-300), np.where(dh > 1e-6, np.inf, 0.0))
    out = k.copy()
    out[:-1] = np.maximum(out[:-1], rate)
    out[1:] = np.maximum(out[1:], rate)
    return out


def true_peak_curvature(path: Path) -> tuple[float, int]:
    """The path's true peak curvature (1/m) and the sample where it is: the larger of the sampled
    curvature and the heading change per arc length between samples, so a sharp vertex the
    curvature array does not show (a corner kept unsmoothed) counts."""
    k = _discrete_curvature(path)
    i = int(np.argmax(k))
    return float(k[i]), i


def _lead_in(grid: OccupancyGrid, p0: np.ndarray, heading: float, lead_m: float, a_cfg: AStarConfig,
             vehicle: VehicleGeometry) -> np.ndarray:
    """The point ``lead_m`` (or half of it) ahead of ``p0`` along ``heading`` with a free link."""
    inflation = vehicle.half_width_m if a_cfg.inflation_m is None else a_cfg.inflation_m
    u = np.array([np.cos(heading), np.sin(heading)])
    for d in (lead_m, 0.5 * lead_m):
        if d <= 0:
            continue
        link = p0 + np.linspace(0.0, d, max(2, int(np.ceil(d / (0.5 * grid.resolution_m))) + 1))[:, None] * u
        if bool(np.all(grid.is_free(link, inflation))):
            return p0 + d * u
    link = p0 + np.linspace(0.0, lead_m, max(2, int(np.ceil(lead_m / (0.5 * grid.resolution_m))) + 1))[:, None] * u
    bad = link[~grid.is_free(link, inflation)]
    why = f": {grid.describe(bad[0], inflation)}" if len(bad) else ""
    raise LeadInError(f"no free lead-in of {lead_m:.2f} m ahead of the start ({p0[0]:.2f}, {p0[1]:.2f}) "
                      f"along heading {math.degrees(heading):.1f} deg{why}")


def _coincide(a: np.ndarray, b: np.ndarray, resolution_m: float) -> bool:
    """Whether two finite points are one: closer than a thousandth of the grid's cell (ours).
    Not relative to the coordinates (``np.allclose``'s 1e-5 was 53 m at a UTM northing of
    5.3e6 m, where points metres apart "coincided"); a thousandth of a cell is far below anything
    the search or the smoother resolves, and far above the rounding of any coordinate."""
    return math.hypot(a[0] - b[0], a[1] - b[1]) < 1e-3 * resolution_m


def plan(
    grid: OccupancyGrid,
    start: np.ndarray | tuple[float, float],
    goal: np.ndarray | tuple[float, float],
    method: Literal["improved", "traditional"] = "improved",
    config: GlobalPlannerConfig = GlobalPlannerConfig(),
    vehicle: VehicleGeometry = _VEHICLE,
    space: SearchSpace | None = None,
    start_heading_rad: float | None = None,
    via: Sequence[Sequence[float]] | np.ndarray = (),
) -> PlanResult:
    """Plan a global path from ``start`` through ``via`` (in order) to ``goal`` (world frame, metres).

    ``method`` overrides ``config.astar.method``. ``space`` (from :func:`planners.astar.prepare`)
    reuses a prepared grid across calls. ``start_heading_rad`` (ours; grid A* knows no heading
    and the cart cannot turn on the spot): the search starts ``config.lead_in_m`` ahead along
    the heading (half that if the first is blocked) and the smoothed path leaves the start along
    it. ``via``: points the path passes in order, one search per leg; the path to drive passes
    each within ``config.via_tolerance_m`` or its ``problems`` say by how much it misses, and a
    via point where it doubles back is named there (see the module doc).
    Raises the :class:`~planners.types.PlanningError` subclasses of :mod:`planners.astar`
    when there is no path (they say why, in metres and names), and :class:`LeadInError` when there
    is no room ahead of the start along its heading. A path that is found but cannot be driven
    is returned with its ``problems``.
    """
    t0 = time.perf_counter()
    a_cfg = config.astar if config.astar.method == method else replace(config.astar, method=method)
    p0 = as_point(start, "start")
    targets = [as_point(v, f"via point {k}") for k, v in enumerate(via)] + [as_point(goal, "goal")]
    names = ["start"] + [f"via point {k}" for k in range(len(via))] + ["goal"]
    if start_heading_rad is not None and not math.isfinite(float(start_heading_rad)):
        raise PlanningError(f"start_heading_rad must be a finite angle in radians (or None), got {start_heading_rad!r}")
    if len(targets) == 1 and _coincide(p0, targets[-1], grid.resolution_m):
        raise PlanningError(f"start and goal coincide at {tuple(p0.tolist())}")
    inflation = vehicle.half_width_m if a_cfg.inflation_m is None else a_cfg.inflation_m
    if space is None or space.grid is not grid or space.inflation_m != inflation:
        space = prepare(grid, inflation)
    origin = p0
    if start_heading_rad is not None:
        origin = _lead_in(grid, p0, float(start_heading_rad), config.lead_in_m, a_cfg, vehicle)
    head = [p0] if origin is p0 else [p0, origin]
    legs: list[AStarResult] = []
    ends: list[int] = []  # per leg, the target it ends at (an index into targets)
    prev = origin
    prev_name = names[0]
    for k, tgt in enumerate(targets):
        leg_names = (prev_name, names[k + 1])
        prev_name = names[k + 1]
        if math.hypot(tgt[0] - prev[0], tgt[1] - prev[1]) < 1e-6:
            continue
        leg = None
        if not legs and origin is not p0:
            # the first leg leaves the lead-in forward (ours): the cart behind it and the discs of
            # its tightest turns either side are closed to the search, so a way back to where it
            # came from has to go round them, as the cart would; where that finds nothing, the
            # search runs without them
            try:
                leg = astar(grid, prev, tgt, a_cfg, vehicle,
                            _forward_space(space, p0, origin, float(start_heading_rad), vehicle), leg_names)
            except PlanningError:
                leg = None
        legs.append(leg if leg is not None else astar(grid, prev, tgt, a_cfg, vehicle, space, leg_names))
        ends.append(k)
        prev = tgt
    if not legs:
        raise PlanningError(f"start and goal coincide at {tuple(p0.tolist())}")
    raw_xy = np.vstack([np.asarray(head)] + [leg.xy_m[1:] for leg in legs])
    search = legs[0] if len(legs) == 1 else _join(legs)
    t_search = time.perf_counter() - t0
    raw = Path.from_xy(raw_xy)
    sm: SmoothingResult | None = None
    keep_heading = origin is not p0
    t1 = time.perf_counter()
    n_via = len(targets) - 1
    # the via points' anchors: turning-point removal per leg, so each via point is a vertex
    pts, via_rows = _via_anchors(grid, head, legs, ends, n_via, vehicle, config) if n_via else (None, {})
    reversed_at = _reversals(pts, via_rows, 1.5 * grid.resolution_m) if n_via else []
    if config.smooth:
        if len(legs) > 1 and config.keep_via_points:
            path_s, n_c, n_bad, peak = _smooth_via(grid, pts, via_rows, reversed_at, vehicle, config, keep_heading)
            sm = SmoothingResult(path_s, pts, len(turning_point_indices(raw_xy)), n_c, n_bad, peak,
                                 time.perf_counter() - t1)
        else:
            sm = smooth(grid, raw_xy, vehicle, config.smoothing, keep_start_heading=keep_heading)
    total = time.perf_counter() - t0
    path = raw if sm is None else sm.path
    check = drivability(grid, path, vehicle, config.drivability, start_heading_rad=start_heading_rad,
                        infeasible_corners=0 if sm is None else sm.infeasible_corners)
    via_problems = _via_problems(path, targets[:n_via], reversed_at, config.via_tolerance_m)
    if via_problems:
        check = replace(check, problems=check.problems + tuple(via_problems))
    return PlanResult(
        method=method,
        raw=raw,
        smoothed=None if sm is None else sm.path,
        search=search,
        smoothing=sm,
        raw_metrics=path_metrics(grid, raw, vehicle, config.metrics),
        smoothed_metrics=None if sm is None else path_metrics(grid, sm.path, vehicle, config.metrics),
        search_time_s=t_search,
        total_time_s=total,
        problems=check.problems,
        check=check,
    )


#: (ours) a via point's corner is capped to pass within this share of the tolerance (the sampled
#: path's chords, 0.05 m apart, lie a little farther out than the curve)
_VIA_CAP_SHARE = 0.98


def _via_anchors(grid: OccupancyGrid, head: list[np.ndarray], legs: list[AStarResult], ends: list[int], n_via: int,
                 vehicle: VehicleGeometry, config: GlobalPlannerConfig) -> tuple[np.ndarray, dict[int, int]]:
    """The anchors of a multi-leg path (turning-point removal per leg, repeated points dropped) and,
    per via point that ends a leg, its row in them."""
    anchors = [np.asarray(head)]
    rows = []  # the row of each leg's end in the stacked anchors
    n = len(head) - 1
    for leg in legs:
        a = remove_redundant_turning_points(grid, leg.xy_m, vehicle, config.smoothing)[1:]
        anchors.append(a)
        n += len(a)
        rows.append(n)
    anchors_xy = np.vstack(anchors)
    d = np.diff(anchors_xy, axis=0)
    keep = np.concatenate(([True], np.hypot(d[:, 0], d[:, 1]) > 1e-6))
    row = np.cumsum(keep) - 1  # each row's place once the repeated ones are gone
    return anchors_xy[keep], {k: int(row[r]) for k, r in zip(ends, rows, strict=True) if k < n_via}


def _smooth_via(grid: OccupancyGrid, pts: np.ndarray, via_rows: dict[int, int], reversed_at: list[int],
                vehicle: VehicleGeometry, config: GlobalPlannerConfig,
                keep_heading: bool) -> tuple[Path, int, int, float]:
    """:func:`~planners.smoothing.smooth_corners` on the anchors of a multi-leg path (ours): a via
    point where the path doubles back keeps its cusp (a cap of 0: never repaired away; reported
    by :func:`_via_problems`); with a tolerance, each other via point's corner is capped to pass
    within it of the point (:func:`~planners.smoothing.spread_within`), and the point is kept as
    a vertex where the path runs straight through it. Without either, the anchors as they are."""
    caps = np.full(len(pts), np.inf)
    pinned = np.zeros(len(pts), dtype=bool)
    for k, i in via_rows.items():
        if k in reversed_at:
            caps[i], pinned[i] = 0.0, True
        elif config.via_tolerance_m is not None and 0 < i < len(pts) - 1:
            a, b = pts[i] - pts[i - 1], pts[i + 1] - pts[i]
            turn = math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])
            caps[i] = spread_within(turn, _VIA_CAP_SHARE * config.via_tolerance_m, config.smoothing)
            pinned[i] = True
    if not pinned.any():
        return smooth_corners(grid, pts, vehicle, config.smoothing, keep_start_heading=keep_heading)
    return smooth_corners(grid, pts, vehicle, config.smoothing, max_spread_m=caps, keep_start_heading=keep_heading,
                          keep_vertices=pinned)


def _via_problems(path: Path, via: list[np.ndarray], reversed_at: list[int], tolerance_m: float | None) -> list[str]:
    """What is wrong at the via points, in words: each where the path doubles back, and, with a
    tolerance, each the path does not pass within it (:func:`_via_misses`)."""
    out = [f"the path reverses at via point {k} ({via[k][0]:.2f}, {via[k][1]:.2f}): the cart cannot turn on the spot"
           for k in reversed_at]
    if tolerance_m is not None and via:
        for k, miss in _via_misses(path.xy, via, tolerance_m):
            out.append(f"the path passes {miss:.2f} m from via point {k} ({via[k][0]:.2f}, {via[k][1]:.2f}), beyond "
                       f"the via tolerance {tolerance_m:.2f} m")
    return out


def _reversals(pts: np.ndarray, via_rows: dict[int, int], min_link_m: float) -> list[int]:
    """The via points where the anchors double back (ours): the path in and the path out of the
    vertex within 10 degrees of opposite (the smoother's reversal, ``_COS_REVERSAL``), each taken
    to the first anchor at least ``min_link_m`` away (a sub-cell jog between the exact point and
    its cell's centre says nothing of the way the path goes)."""
    out = []
    for k, i in sorted(via_rows.items()):
        if not 0 < i < len(pts) - 1:
            continue
        back, ahead = _away(pts, i, -1, min_link_m), _away(pts, i, 1, min_link_m)
        if -float(back @ ahead) < _COS_REVERSAL:
            out.append(k)
    return out


def _away(pts: np.ndarray, i: int, step: int, min_link_m: float) -> np.ndarray:
    """The unit vector from ``pts[i]`` to the first vertex ``step``-wise at least ``min_link_m``
    from it (the last one there is, where none is that far)."""
    j = i + step
    while 0 <= j + step < len(pts) and math.hypot(*(pts[j] - pts[i])) < min_link_m:
        j += step
    v = pts[j] - pts[i]
    return v / max(math.hypot(v[0], v[1]), 1e-300)


def _via_misses(xy: np.ndarray, via: list[np.ndarray], tolerance_m: float) -> list[tuple[int, float]]:
    """(via point, miss m) for each via point the polyline ``xy`` does not pass within
    ``tolerance_m`` of, in order: each is looked for from where the one before was passed (its
    first segment within the tolerance); a missed one leaves the search where it was."""
    a, b = xy[:-1], xy[1:]
    ab = b - a
    len2 = np.maximum(ab[:, 0] ** 2 + ab[:, 1] ** 2, 1e-300)
    out = []
    first = 0
    for k, v in enumerate(via):
        t = np.clip(((v[0] - a[first:, 0]) * ab[first:, 0] + (v[1] - a[first:, 1]) * ab[first:, 1])
                    / len2[first:], 0.0, 1.0)
        dist = np.hypot(a[first:, 0] + t * ab[first:, 0] - v[0], a[first:, 1] + t * ab[first:, 1] - v[1])
        within = np.flatnonzero(dist <= tolerance_m)
        if len(within):
            first += int(within[0])
        else:
            out.append((k, float(dist.min()) if len(dist) else math.inf))
    return out


def body_overlaps(grid: OccupancyGrid, xy, heading_rad: float, vehicle: VehicleGeometry = _VEHICLE,
                  n_circles: int = 7) -> list[tuple[str, float]]:
    """What the cart's body (its rectangle, rear axle at ``xy``) overlaps: (name, depth m) per
    obstacle or hall wall, the depth being the overlap's smaller extent along and across the
    heading. Exact on the grid's named geometry; a grid without it (built from an array) is checked
    with the footprint circles on the clearance map instead, named "an obstacle on the map"."""
    import shapely
    from shapely.geometry import box as _box

    x, y = float(xy[0]), float(xy[1])
    c, s_ = math.cos(heading_rad), math.sin(heading_rad)
    if not grid.named_obstacles and grid.occupied.any():
        m = footprint_margin(grid, np.array([[x, y]]), np.array([heading_rad]), vehicle, n_circles)[0]
        return [("an obstacle on the map", float(-m))] if m < -1e-6 else []
    rb, fr, hw = vehicle.rear_overhang_m, vehicle.front_from_rear_axle_m, vehicle.half_width_m
    corners = [(-rb, -hw), (fr, -hw), (fr, hw), (-rb, hw)]
    body = shapely.Polygon([(x + c * a - s_ * b, y + s_ * a + c * b) for a, b in corners])
    out = []

    def depth(part) -> float:
        pts = np.asarray(shapely.get_coordinates(part))
        if len(pts) == 0:
            return 0.0
        along = pts[:, 0] * c + pts[:, 1] * s_
        across = -pts[:, 0] * s_ + pts[:, 1] * c
        return float(min(np.ptp(along), np.ptp(across)))

    for name, g in grid.named_obstacles:
        if g.intersects(body):
            d = depth(g.intersection(body))
            if d > 1e-6:
                out.append((name, d))
    x0, y0, x1, y1 = grid.bounds_m
    outside = body.difference(_box(x0, y0, x1, y1))
    if not outside.is_empty:
        for part in getattr(outside, "geoms", [outside]):
            d = depth(part)
            if d > 1e-6:
                cx, cy = part.centroid.x, part.centroid.y
                wall = min((("the hall's south wall", cy - y0), ("the hall's north wall", y1 - cy),
                            ("the hall's west wall", cx - x0), ("the hall's east wall", x1 - cx)),
                           key=lambda t: t[1])[0]
                out.append((wall, d))
    return out


def _forward_space(space: SearchSpace, p0: np.ndarray, origin: np.ndarray, heading: float,
                   vehicle: VehicleGeometry) -> SearchSpace:
    """``space`` with the cells closed that a cart at ``p0`` facing ``heading`` cannot reach going
    forward without a U-turn: its body behind the rear axle, and the two discs of 90 % of its
    turning radius either side of its heading line at ``p0``, 1.5 cells off it so the lane ahead
    stays open on the grid (ours). The search then starts at the lead-in point ``origin``."""
    grid = space.grid
    ny, nx = grid.shape
    u = np.array([math.cos(heading), math.sin(heading)])
    n = np.array([-u[1], u[0]])
    r_turn = 0.9 * vehicle.min_turn_radius_m
    reach = r_turn * 2.0 + vehicle.length_m + 1.0
    ix0, iy0 = grid.world_to_cell(origin - reach)
    ix1, iy1 = grid.world_to_cell(origin + reach)
    ix0, iy0 = max(int(ix0), 0), max(int(iy0), 0)
    ix1, iy1 = min(int(ix1) + 1, nx), min(int(iy1) + 1, ny)
    if ix1 <= ix0 or iy1 <= iy0:
        return space
    iy, ix = np.mgrid[iy0:iy1, ix0:ix1]
    c = grid.cell_to_world(ix, iy)
    closed = np.zeros(c.shape[:2], dtype=bool)
    lane = 1.5 * grid.resolution_m  # the discs stand this far off the heading line: a lane ahead stays open
    for side in (1.0, -1.0):
        ctr = p0 + side * (r_turn + lane) * n
        closed |= np.hypot(c[..., 0] - ctr[0], c[..., 1] - ctr[1]) < r_turn
    a = p0 - vehicle.rear_overhang_m * u
    b = p0 - (vehicle.half_width_m + 0.1) * u  # its end disc stops 0.1 m behind the rear axle
    ab = b - a
    t = np.clip(((c[..., 0] - a[0]) * ab[0] + (c[..., 1] - a[1]) * ab[1]) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    closed |= np.hypot(c[..., 0] - a[0] - t * ab[0], c[..., 1] - a[1] - t * ab[1]) < vehicle.half_width_m
    oi, oj = grid.world_to_cell(origin)
    closed[int(oj) - iy0 if iy0 <= oj < iy1 else 0, int(oi) - ix0 if ix0 <= oi < ix1 else 0] &= not (
        iy0 <= oj < iy1 and ix0 <= oi < ix1)
    free = space.free_u8.reshape(ny + 2, nx + 2).copy()
    free[iy0 + 1:iy1 + 1, ix0 + 1:ix1 + 1][closed] = 0
    free_u8 = np.ascontiguousarray(free.reshape(-1))
    free_u8.setflags(write=False)
    return SearchSpace(grid, space.inflation_m, free_u8.tobytes(), space.clearance, space.width, free_u8,
                       space.clearance_f8, {"hypot": hypot_table(space)})


def _join(legs: list[AStarResult]) -> AStarResult:
    """One :class:`AStarResult` for the legs of a multi-leg search (counts and costs summed)."""
    return AStarResult(
        xy_m=np.vstack([legs[0].xy_m] + [leg.xy_m[1:] for leg in legs[1:]]),
        cells=np.vstack([legs[0].cells] + [leg.cells[1:] for leg in legs[1:]]),
        expanded_nodes=sum(leg.expanded_nodes for leg in legs),
        fallback_expansions=sum(leg.fallback_expansions for leg in legs),
        time_s=sum(leg.time_s for leg in legs),
        cost=sum(leg.cost for leg in legs),
        method=legs[0].method,
    )


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of each run of True in ``mask``."""
    d = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1, strict=True))


def drivability(
    grid: OccupancyGrid,
    path: Path,
    vehicle: VehicleGeometry = _VEHICLE,
    config: DrivabilityConfig = DrivabilityConfig(),
    start_heading_rad: float | None = None,
    infeasible_corners: int = 0,
    max_listed: int = 8,
) -> Drivability:
    """Can the cart drive ``path``: every reason it cannot, in metres and names (module doc).

    ``start_heading_rad``: the cart's heading at the start, for the body there (default: the
    path's). ``infeasible_corners``: the smoother's count, named in the message. At most
    ``max_listed`` corners and contact stretches are listed one by one, then counted.
    """
    p = path.resample(config.sample_spacing_m)
    # a kept sharp vertex: resampling spreads its heading jump over one spacing; the rate shows it
    k = _discrete_curvature(p)
    k_lim = vehicle.max_curvature_per_m * (1.0 + config.curvature_tolerance)
    off, r = vehicle.footprint_circles(config.footprint_circles)
    fx = p.x_m[:, None] + off * np.cos(p.heading_rad)[:, None]
    fy = p.y_m[:, None] + off * np.sin(p.heading_rad)[:, None]
    clear = grid.clearance_at(np.stack([fx, fy], axis=-1)) - r  # (N, C)
    # along the path, the body over the path only (the ends are checked whole below)
    pos = p.s_m[:, None] + off[None, :]
    along = np.where((pos < -1e-9) | (pos > p.s_m[-1] + 1e-9), np.inf, clear).min(axis=1)
    problems: list[str] = []
    sharp = _runs(k > k_lim)
    for j, (i0, i1) in enumerate(sharp):
        if j == max_listed:
            problems.append(f"... and {len(sharp) - max_listed} more corner(s) above the steering limit")
            break
        i = i0 + int(np.argmax(k[i0:i1 + 1]))
        peak = "a sharp vertex" if not math.isfinite(k[i]) else f"{k[i]:.2f} /m"
        problems.append(f"the corner at ({p.x_m[i]:.2f}, {p.y_m[i]:.2f}) turns at {peak}, above the cart's "
                        f"steering limit {vehicle.max_curvature_per_m:.2f} /m (turning radius "
                        f"{vehicle.min_turn_radius_m:.2f} m)")
    if infeasible_corners and sharp:
        problems.append(f"the smoother found no room for the turning radius and the footprint at "
                        f"{infeasible_corners} corner(s)")
    touching = along < -1e-6
    if grid.named_obstacles and touching.any():
        # (ours) the circles on the clearance map are a conservative screen (each circle bulges
        # past the body's sides, the map is bilinear on 0.1 m cells: a body clear by 1 cm reads
        # a few cm "into" a bed); where the grid has its named geometry, the body's rectangle
        # at each flagged sample decides, as at the start and the goal
        for i in np.flatnonzero(touching):
            if not body_overlaps(grid, p.xy[i], float(p.heading_rad[i]), vehicle, config.footprint_circles):
                touching[i] = False
                along[i] = max(0.0, along[i])
    hits = _runs(touching)
    for j, (i0, i1) in enumerate(hits):
        if j == max_listed:
            problems.append(f"... and {len(hits) - max_listed} more stretch(es) where the footprint meets an obstacle")
            break
        i = i0 + int(np.argmin(along[i0:i1 + 1]))
        q = int(np.argmin(clear[i]))
        near = grid.nearest_obstacles((fx[i, q], fy[i, q]), 1)[0][0]
        problems.append(f"the cart's footprint at ({p.x_m[i]:.2f}, {p.y_m[i]:.2f}) comes {-along[i]:.2f} m into "
                        f"{near} (s = {p.s_m[i]:.2f} m)")
    # the whole body at the start (with its rear overhang) and at the goal (with its front beyond it)
    h0 = float(p.heading_rad[0]) if start_heading_rad is None else float(start_heading_rad)
    turn0 = abs((float(p.heading_rad[0]) - h0 + math.pi) % (2 * math.pi) - math.pi)
    if math.degrees(turn0) > config.max_start_turn_deg:
        problems.append(f"the path leaves the start ({p.x_m[0]:.2f}, {p.y_m[0]:.2f}) at {math.degrees(turn0):.0f} deg "
                        f"to the cart's heading: the cart cannot turn on the spot")
    for name, xy, h in (("start", p.xy[0], h0), ("goal", p.xy[-1], float(p.heading_rad[-1]))):
        for near, depth in body_overlaps(grid, xy, h, vehicle, config.footprint_circles):
            problems.append(f"the cart's body at the {name} ({xy[0]:.2f}, {xy[1]:.2f}), heading "
                            f"{math.degrees(h):.0f} deg, comes {depth:.2f} m into {near}: move the {name} "
                            f"farther from it")
    i_k, i_c = int(np.argmax(k)), int(np.argmin(along))
    return Drivability(
        problems=tuple(problems),
        peak_curvature_per_m=float(k[i_k]), peak_curvature_xy=(float(p.x_m[i_k]), float(p.y_m[i_k])),
        min_circle_clearance_m=float(clear.min(axis=1)[i_c]) if np.isinf(along[i_c]) else float(along[i_c]),
        min_clearance_xy=(float(p.x_m[i_c]), float(p.y_m[i_c])),
    )
