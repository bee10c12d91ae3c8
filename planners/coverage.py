"""The serpentine coverage route: every aisle sprayed in one pass (SPEC.md's "coverage", ours).

The paper (section 1) asks for "full coverage of the working area" but gives no route; this
module is ours. Given the aisles as centre-line segments, one pass visits them in order of
their position across the hall (bottom-up or top-down), alternating the driving direction, so
each headland transition is a U-turn to the neighbouring aisle. Of the four choices (which end
of the aisle stack, which direction first) the one whose first aisle entry is nearest the start
is taken.

Each aisle run is extended by ``lead_m`` at both ends into the headlands, so the whole body has
left the bed before the cart turns; the approach from the start and every transition are
planned with the global planner's improved A* and turning-point removal (paper section 2), and
the whole route is then smoothed with the same Bézier corners (Eq. 3-7) in one pass, the spread
at the run ends capped at ``lead_m`` so the runs themselves stay straight.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from planners.astar import AStarConfig, SearchSpace, as_point, astar, prepare
from planners.grid import OccupancyGrid
from planners.smoothing import SmoothingConfig, remove_redundant_turning_points, smooth_corners
from planners.types import Path, PlanningError, VehicleGeometry
from planners.validation import check_fields

_VEHICLE = VehicleGeometry()  # the default cart (a frozen value, not a tunable)

Segment = tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class CoverageConfig:
    """Settings of the coverage route (ours)."""

    astar: AStarConfig = field(default_factory=AStarConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    #: how far each aisle run is extended into the headlands at both ends (m).
    lead_m: float = 1.3

    def __post_init__(self) -> None:
        for name, kind in (("astar", AStarConfig), ("smoothing", SmoothingConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"CoverageConfig.{name} must be {'an' if name == 'astar' else 'a'} {kind.__name__}, "
                                 f"got {type(getattr(self, name)).__name__}")
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        if self.lead_m < 0:
            raise ValueError(f"CoverageConfig.lead_m must be >= 0, got {self.lead_m}")


@dataclass(frozen=True, eq=False)
class CoverageRoute:
    """The order of the aisles, their driving directions and the full route."""

    order: tuple[int, ...]  # aisle indices in the order sprayed
    forward: tuple[bool, ...]  # True: driven from the segment's first point to its second
    runs: tuple[tuple[np.ndarray, np.ndarray], ...]  # (entry, exit) of each extended run (m)
    path: Path
    infeasible_corners: int


def aisle_order(
    start: np.ndarray | tuple[float, float], aisles: Sequence[Segment]
) -> tuple[tuple[int, ...], tuple[bool, ...]]:
    """Serpentine order of the aisles for one pass from ``start`` (ours)."""
    if not aisles:
        raise PlanningError("coverage needs at least one aisle")
    seg = np.asarray(aisles, dtype=float)  # (n, 2, 2)
    mid = seg.mean(axis=1)
    across = np.argsort(mid[:, 1], kind="stable")  # ordered across the hall (by y)
    p = as_point(start, "coverage start")
    if not np.isfinite(seg).all():
        raise PlanningError(f"coverage aisles must be finite ((x0, y0), (x1, y1)) segments, got {aisles!r}")
    best: tuple[float, tuple[int, ...], tuple[bool, ...]] | None = None
    for order in (tuple(int(i) for i in across), tuple(int(i) for i in across[::-1])):
        for first_forward in (True, False):
            fwd = tuple((k % 2 == 0) == first_forward for k in range(len(order)))
            entry = seg[order[0], 0 if fwd[0] else 1]
            d = float(np.hypot(*(entry - p)))
            if best is None or d < best[0] - 1e-9:
                best = (d, order, fwd)
    assert best is not None
    return best[1], best[2]


def coverage_route(
    grid: OccupancyGrid,
    start: np.ndarray | tuple[float, float],
    aisles: Sequence[Segment],
    config: CoverageConfig = CoverageConfig(),
    vehicle: VehicleGeometry = _VEHICLE,
) -> CoverageRoute:
    """The full one-pass route from ``start`` through every aisle (world frame, metres).

    Raises :class:`~planners.types.PlanningError` if a run's extension or a transition cannot be
    planned.
    """
    order, fwd = aisle_order(start, aisles)
    a_cfg = replace(config.astar, method="improved")
    inflation = vehicle.half_width_m if a_cfg.inflation_m is None else a_cfg.inflation_m
    space = prepare(grid, inflation)
    runs: list[tuple[np.ndarray, np.ndarray]] = []
    for i, f in zip(order, fwd, strict=True):
        a, b = (np.asarray(p, dtype=float) for p in aisles[i])
        if not f:
            a, b = b, a
        u = b - a
        n = math.hypot(u[0], u[1])
        if n < 1e-9:
            raise PlanningError(f"aisle {i} has zero length")
        u = u / n
        runs.append((a - config.lead_m * u, b + config.lead_m * u))
    p0 = as_point(start, "coverage start")
    pts: list[np.ndarray] = [p0]
    caps: list[float] = [math.inf]
    n_bad = 0
    for k, (entry, exit_) in enumerate(runs):
        prev = p0 if k == 0 else runs[k - 1][1]
        if float(np.hypot(*(entry - prev))) > 1e-9:
            if k == 0:
                res = astar(grid, prev, entry, a_cfg, vehicle, space)
                leg = remove_redundant_turning_points(grid, res.xy_m, vehicle, config.smoothing)
                middle = list(leg[1:-1])
            else:
                middle = _transition(grid, runs[k - 1], runs[k], a_cfg, space, config, vehicle)
            pts.extend(middle)
            caps.extend([math.inf] * len(middle))
        pts.append(entry)
        caps.append(config.lead_m if len(pts) > 1 else math.inf)
        pts.append(exit_)
        caps.append(config.lead_m)
    path, _, n_bad, _ = smooth_corners(grid, np.array(pts), vehicle, config.smoothing,
                                       max_spread_m=np.array(caps))
    return CoverageRoute(order, fwd, tuple(runs), path, n_bad)


def _transition(
    grid: OccupancyGrid,
    run_a: tuple[np.ndarray, np.ndarray],
    run_b: tuple[np.ndarray, np.ndarray],
    a_cfg: AStarConfig,
    space: SearchSpace,
    config: CoverageConfig,
    vehicle: VehicleGeometry,
) -> list[np.ndarray]:
    """Anchors between the exit of one run and the entry of the next.

    First the improved A* leg with turning-point removal (paper section 2). If its corners
    cannot all be smoothed within the curvature limit, a rectangular U-turn template (ours) is
    tried: straight on from the exit by ``D``, across, and back to the entry, for a few ``D``;
    the first that smooths without an infeasible corner wins, else the A* leg is kept.
    """
    exit_, entry = run_a[1], run_b[0]
    res = astar(grid, exit_, entry, a_cfg, vehicle, space)
    leg = remove_redundant_turning_points(grid, res.xy_m, vehicle, config.smoothing)
    candidates = [list(leg[1:-1])]
    u_a = run_a[1] - run_a[0]
    u_a = u_a / np.hypot(*u_a)
    u_b = run_b[1] - run_b[0]
    u_b = u_b / np.hypot(*u_b)
    width = float(np.hypot(*(entry - exit_)))
    for scale in (1.0, 0.75, 1.25, 0.5, 1.5):
        reach = max(0.5 * width * scale, 1e-3)
        candidates.append([exit_ + reach * u_a, entry - reach * u_b])
    best = candidates[0]
    for middle in candidates:
        pts = np.array([run_a[0], exit_, *middle, entry, run_b[1]])
        caps = np.array([math.inf, config.lead_m] + [math.inf] * len(middle) + [config.lead_m, math.inf])
        try:
            _, _, bad, _ = smooth_corners(grid, pts, vehicle, config.smoothing, max_spread_m=caps)
        except PlanningError:
            continue
        if bad == 0:
            return middle
    return best
