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
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from planners.astar import AStarConfig, AStarResult, SearchSpace, astar
from planners.grid import OccupancyGrid
from planners.smoothing import SmoothingConfig, SmoothingResult, path_footprint_margin, smooth
from planners.types import Path, PlanningError, VehicleGeometry
from planners.validation import check_fields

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
class GlobalPlannerConfig:
    """One config for the pipeline: the search, the smoothing and the metrics."""

    astar: AStarConfig = field(default_factory=AStarConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    #: smooth the path (turning-point removal and Bézier corners) for either method.
    smooth: bool = True
    #: with a start heading: the search starts this far ahead of the start along it (m, ours).
    lead_in_m: float = 1.0

    def __post_init__(self) -> None:
        check_fields(self)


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
    #: what is wrong with the path to drive, in words; empty when its footprint stays clear on the
    #: map (smoothing's infeasible corners and a body that cannot fit at the start or the goal are
    #: reported here, never silently)
    problems: tuple[str, ...] = ()

    @property
    def collision_free(self) -> bool:
        """The footprint of the path to drive stays clear of everything on the clearance map."""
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
        peak_curvature_per_m=float(np.abs(path.curvature_per_m).max()),
    )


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
    raise PlanningError(f"no free lead-in of {lead_m:.2f} m ahead of the start {tuple(p0.round(3).tolist())} "
                        f"along heading {heading:.3f} rad")


def plan(
    grid: OccupancyGrid,
    start: np.ndarray | tuple[float, float],
    goal: np.ndarray | tuple[float, float],
    method: Literal["improved", "traditional"] = "improved",
    config: GlobalPlannerConfig = GlobalPlannerConfig(),
    vehicle: VehicleGeometry = _VEHICLE,
    space: SearchSpace | None = None,
    start_heading_rad: float | None = None,
) -> PlanResult:
    """Plan a global path from ``start`` to ``goal`` (world frame, metres).

    ``method`` overrides ``config.astar.method``. ``space`` (from :func:`planners.astar.prepare`)
    reuses a prepared grid across calls. ``start_heading_rad`` (ours; grid A* knows no heading
    and the cart cannot turn on the spot): the search starts ``config.lead_in_m`` ahead along
    the heading (half that if the first is blocked) and the smoothed path leaves the start along
    it. Raises the :class:`~planners.types.PlanningError` subclasses of :mod:`planners.astar`
    when there is no path, and :class:`~planners.types.PlanningError` when there is no room
    ahead of the start along its heading.
    """
    t0 = time.perf_counter()
    if np.allclose(np.asarray(start, dtype=float), np.asarray(goal, dtype=float), atol=1e-9):
        raise PlanningError(f"start and goal coincide at {tuple(np.asarray(start).tolist())}")
    a_cfg = config.astar if config.astar.method == method else replace(config.astar, method=method)
    p0 = np.asarray(start, dtype=float).reshape(2)
    origin = p0
    if start_heading_rad is not None:
        origin = _lead_in(grid, p0, float(start_heading_rad), config.lead_in_m, a_cfg, vehicle)
    search = astar(grid, origin, goal, a_cfg, vehicle, space)
    raw_xy = search.xy_m if origin is p0 else np.vstack([p0[None], search.xy_m])
    t_search = time.perf_counter() - t0
    raw = Path.from_xy(raw_xy)
    sm: SmoothingResult | None = None
    if config.smooth:
        sm = smooth(grid, raw_xy, vehicle, config.smoothing, keep_start_heading=origin is not p0)
    total = time.perf_counter() - t0
    path = raw if sm is None else sm.path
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
        problems=_footprint_problems(grid, path, vehicle, config, sm),
    )


def _footprint_problems(grid: OccupancyGrid, path: Path, vehicle: VehicleGeometry, config: GlobalPlannerConfig,
                        sm: SmoothingResult | None) -> tuple[str, ...]:
    """Where the footprint of ``path`` comes into obstacles on the map, attributed to a cause."""
    fp = path_footprint_margin(grid, path, vehicle, config.metrics.footprint_circles)
    bad = fp < -1e-6
    if not bad.any():
        return ()
    out = []
    if sm is not None and sm.infeasible_corners:
        out.append(f"{sm.infeasible_corners} corner(s) with no room for the turning radius and the footprint")
    body = vehicle.length_m
    for name, near in (("start", path.s_m <= body), ("goal", path.s_m >= path.s_m[-1] - body)):
        if (bad & near).any():
            i = int(np.argmin(np.where(near, fp, np.inf)))
            xy = path.xy[0] if name == "start" else path.xy[-1]
            out.append(f"the cart's footprint near the {name} ({xy[0]:.3f}, {xy[1]:.3f}) comes {-fp[i]:.3f} m into an "
                       f"obstacle on the clearance map (at s = {path.s_m[i]:.2f} m): move the {name} farther from it")
    if not out:
        i = int(np.argmin(fp))
        out.append(f"the footprint comes {-fp[i]:.3f} m into an obstacle at ({path.xy[i, 0]:.2f}, {path.xy[i, 1]:.2f})")
    return tuple(out)
