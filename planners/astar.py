"""Grid A*: the paper's traditional baseline (Eq. 1) and its improved A* (Table 1, Eq. 2).

Both search the occupancy grid inflated by the cart's half-width (a cell is free when its
clearance is at least the half-width), so the path point stands for a disc as wide as the cart.

Traditional A* (paper section 2.1, Eq. 1): ``f = g + h``, 8-connected, octile step costs and
octile heuristic, no corner cutting (a diagonal step needs both orthogonal neighbours free).

Improved A* (paper section 2.2, optimisation (1)):

* Five search directions (Fig 1, Table 1). With the paper's numbering ``n1 n2 n3 / n4 . n5 /
  n6 n7 n8`` we put ``n2`` at +y (world north) and ``n5`` at +x, so alpha, the direction from
  the current node to the goal, is a bearing measured from +y towards +x. Each node expands the
  neighbour direction at the centre of alpha's sector plus those at +/-45 and +/-90 degrees; the
  three behind are dropped. ``sectors="nearest"`` (the default, SPEC.md's "natural reading"):
  the centre is the neighbour direction nearest alpha, eight 45-degree sectors.
  ``sectors="table1"``: the literal table, six 60-degree sectors with centres n2, n3, n8, n7, n6,
  n1 (no sector is centred on n5 or n4).
* Completeness fallback (ours): when pruning empties the open list (a route that must lead away
  from the goal: serpentines, dead-end aisles), the dropped neighbours of every node expanded so
  far are admitted and the search continues with five directions. That alone may wander (issue
  14: 80.7 m and 2,952 degrees of turning on a dead-end aisle against the shortest 52.3 m; 173.9
  against 150.4 m on a serpentine house), so once it has run, a check search runs from the start
  with all eight directions, without Eq. 2's weight and with the octile heuristic weighted by
  ``1 + fallback_suboptimality`` (1.05; weighted A* with a consistent heuristic: at most 5 %
  longer than the shortest). The five-direction path is kept while it is at most
  ``fallback_keep_ratio`` (1.04) times the check's length, so within 1.04 x 1.05 < 1.10 of the
  shortest; else the check's path is taken. (Kept where it is close because it tends to keep
  the way it set out: from a lead-in ahead of the cart, the shortest grid path may turn back on
  itself where the five-direction one drives on.) Every expansion after the dead end (re-
  expansions and the check's) counts in ``fallback_expansions``, apart from ``expanded_nodes``.
* Dynamic heuristic weight (Eq. 2), read as ``f(k) = g(k) + [1 + D(k) / (1 + beta d(k))] h(k)``:
  ``D(k)`` the Euclidean distance from k to the goal, ``d(k)`` the channel width at k, taken as
  twice the clearance at k, ``beta`` a weight (the paper gives no value; 1 per metre is ours).
  ``weight_mode="metres"``: D in metres, as printed. ``weight_mode="normalised"`` (ours): D
  divided by the start-goal distance D0, so the weight stays within [1, 2]. ``h`` is the octile
  distance. The weighted search does not reopen closed nodes (ordinary weighted A*).
* Centre-line clearance penalty on the step cost (ours, off by default and off for Table 2):
  each step costs ``length * (1 + w * max(0, 1 - c / c_ref))``, c the clearance at the new cell.

Ties on f are broken towards the smaller h (ours; it only changes which of equal-cost paths wins
and how many nodes are expanded).

Implementation (ours): the loop runs as a numba kernel (:func:`_kernel`, over preallocated
arrays of the padded grid, its open list a binary heap on three arrays in the order of the
``(f, h, index)`` tuples), about ten times faster than Python; a search space keeps the
kernel's arrays from one search to the next (:func:`_run_kernel`, each search resets the cells
it touched); :func:`_search_reference` is
the same loop in plain Python with ``heapq`` on the tuples, kept as the readable statement of the
algorithm, and the tests check that both give the same path, counts and cost.
"""

from __future__ import annotations

import heapq
import math
import time
from array import array
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numba import njit
from scipy import ndimage

from planners.grid import OccupancyGrid
from planners.types import PlanningError, VehicleGeometry
from planners.validation import check_fields

SQRT2 = math.sqrt(2.0)
_VEHICLE = VehicleGeometry()  # the default cart (a frozen value, not a tunable)

# Neighbour directions in the paper's numbering n1..n8 (index 0..7): (dx, dy) in cells.
# n1 n2 n3 / n4 . n5 / n6 n7 n8 with n2 = +y (north), n5 = +x (east).
_DIRS: tuple[tuple[int, int], ...] = (
    (-1, 1), (0, 1), (1, 1),
    (-1, 0), (1, 0),
    (-1, -1), (0, -1), (1, -1),
)
# Bearing of each direction (degrees from +y towards +x): n1=315, n2=0, n3=45, n4=270, n5=90,
# n6=225, n7=180, n8=135.
_BEARING_DEG = tuple(math.degrees(math.atan2(dx, dy)) % 360.0 for dx, dy in _DIRS)


def _five_around(centre_bearing_deg: float) -> tuple[int, ...]:
    """Directions within 90 degrees of a centre bearing (the centre, +/-45, +/-90)."""
    keep = []
    for k, b in enumerate(_BEARING_DEG):
        diff = abs((b - centre_bearing_deg + 180.0) % 360.0 - 180.0)
        if diff <= 90.0 + 1e-9:
            keep.append(k)
    return tuple(keep)


#: sectors="nearest": 8 sectors of 45 degrees centred on each neighbour direction.
_NEAREST_SECTORS: tuple[tuple[int, ...], ...] = tuple(_five_around(45.0 * i) for i in range(8))
#: sectors="table1": Table 1 as printed, six sectors of 60 degrees starting at [330, 30).
_TABLE1_SECTORS: tuple[tuple[int, ...], ...] = (
    (0, 1, 2, 3, 4),  # [330, 30): n1 n2 n3 n4 n5
    (0, 1, 2, 4, 7),  # [30, 90): n1 n2 n3 n5 n8
    (2, 4, 5, 6, 7),  # [90, 150): n3 n5 n6 n7 n8
    (3, 4, 5, 6, 7),  # [150, 210): n4 n5 n6 n7 n8
    (0, 3, 5, 6, 7),  # [210, 270): n1 n4 n6 n7 n8
    (0, 1, 2, 3, 5),  # [270, 330): n1 n2 n3 n4 n6
)


# ---------------------------------------------------------------------------- errors
class StartOccupiedError(PlanningError):
    """The start lies in an occupied (or inflated) cell."""


class GoalOccupiedError(PlanningError):
    """The goal lies in an occupied (or inflated) cell."""


class OffMapError(PlanningError):
    """The start or the goal lies outside the grid."""


class NoPathError(PlanningError):
    """The goal cannot be reached from the start on the inflated grid."""


class GoalEnclosedError(NoPathError):
    """The goal's free region is closed off from the start's: no opening of any width joins them."""


class NarrowPassageError(NoPathError):
    """Every corridor from the start to the goal has a passage narrower than the grid search needs.

    ``xy_m`` is the narrowest point of the widest corridor (a cell centre); ``width_m`` the passage's
    width there, the distance between the nearest points of its two sides, from the obstacles'
    geometry (on a grid built from an array, from their cells); ``needed_m`` what the cart needs (its
    width, twice the inflation radius); ``grid_needed_m`` what the grid search needs (ours): a cell
    centre as far as the inflation radius from the obstacles' cells, which across a straight passage
    takes ``2 m - 1`` whole free cells, ``m = ceil(inflation / resolution + 1/2)`` (9 cells, 0.90 m,
    for the 0.85 m cart on 0.1 m cells). A partly covered cell is occupied, so a passage that wide
    passes where its sides lie on cell edges and one up to two cells wider (1.10 m) may not: a
    0.97 m door, wider than the cart, can have no free cell centre 0.425 m from both jambs' cells.
    The message gives both figures."""

    def __init__(self, message: str, xy_m: tuple[float, float], width_m: float, needed_m: float,
                 grid_needed_m: float | None = None) -> None:
        super().__init__(message)
        self.xy_m = xy_m
        self.width_m = width_m
        self.needed_m = needed_m
        self.grid_needed_m = grid_needed_m

    def __reduce__(self):  # picklable: a sweep's worker process hands it back
        return (type(self), (str(self), self.xy_m, self.width_m, self.needed_m, self.grid_needed_m))


def grid_passage_cells(resolution_m: float, inflation_m: float) -> int:
    """The whole free cells a straight passage must hold for the grid search to pass it: ``2 m - 1``,
    ``m`` the cells from the middle one's centre to the nearest occupied one's, where its clearance
    ``m resolution - resolution / 2`` first reaches the inflation radius (ours; see
    :class:`NarrowPassageError`)."""
    m = max(1, math.ceil(inflation_m / resolution_m + 0.5 - 1e-9))
    return 2 * m - 1


# ---------------------------------------------------------------------------- config / result
@dataclass(frozen=True)
class AStarConfig:
    """Settings of one A* search. Defaults: the improved A* as Table 2 is reproduced."""

    method: Literal["improved", "traditional"] = "improved"
    #: inflation radius of the grid (m); None: the vehicle's half-width.
    inflation_m: float | None = None
    #: improved only: "nearest" (8 sectors, default) or "table1" (Table 1's six sectors as printed).
    sectors: Literal["nearest", "table1"] = "nearest"
    #: improved only: when the five-direction search dead-ends, search again in eight directions (ours).
    completeness_fallback: bool = True
    #: the fallback's check search: heuristic weight 1 + this, so its path is at most this fraction
    #: longer than the shortest (weighted A* with a consistent heuristic, ours).
    fallback_suboptimality: float = 0.05
    #: the five-direction fallback path is kept while at most this many times the check search's
    #: length (1.04 x 1.05: within 10 % of the shortest), else the check search's path (ours).
    fallback_keep_ratio: float = 1.04
    #: improved only: Eq. 2's dynamic heuristic weight.
    dynamic_weight: bool = True
    #: "metres" (D as printed) or "normalised" (D / D0, ours).
    weight_mode: Literal["metres", "normalised"] = "metres"
    #: Eq. 2's beta (per metre of channel width; ours: the paper gives no value).
    beta_per_m: float = 1.0
    #: centre-line clearance penalty weight on the step cost (ours); 0 switches it off.
    clearance_penalty_weight: float = 0.0
    #: clearance (m) from which the penalty is zero (ours).
    clearance_penalty_ref_m: float = 0.8

    def __post_init__(self) -> None:
        for name in ("completeness_fallback", "dynamic_weight"):
            v = getattr(self, name)
            if not isinstance(v, bool | np.bool_):
                raise ValueError(f"AStarConfig.{name} must be True or False, got {v!r}")
            object.__setattr__(self, name, bool(v))
        check_fields(self, nonnegative=False)  # real, finite numbers; signs and ranges below
        if self.method not in ("improved", "traditional"):
            raise ValueError(f"AStarConfig.method must be 'improved' or 'traditional', got {self.method!r}")
        if self.sectors not in ("nearest", "table1"):
            raise ValueError(f"AStarConfig.sectors must be 'nearest' or 'table1', got {self.sectors!r}")
        if self.weight_mode not in ("metres", "normalised"):
            raise ValueError(f"AStarConfig.weight_mode must be 'metres' or 'normalised', got {self.weight_mode!r}")
        if self.beta_per_m < 0 or self.clearance_penalty_weight < 0:
            raise ValueError("AStarConfig.beta_per_m and clearance_penalty_weight must be >= 0")
        if self.clearance_penalty_ref_m <= 0:
            raise ValueError("AStarConfig.clearance_penalty_ref_m must be > 0")
        if not self.fallback_keep_ratio >= 1.0:
            raise ValueError(f"AStarConfig.fallback_keep_ratio must be >= 1, got {self.fallback_keep_ratio}")
        if not 0.0 <= self.fallback_suboptimality <= 1.0:
            raise ValueError(f"AStarConfig.fallback_suboptimality must be in [0, 1], got {self.fallback_suboptimality}")
        if self.inflation_m is not None and self.inflation_m < 0:
            raise ValueError(f"AStarConfig.inflation_m must be >= 0, got {self.inflation_m}")


@dataclass(frozen=True, eq=False)
class AStarResult:
    """A found path (world frame, metres) and what the search cost."""

    xy_m: np.ndarray  # (N, 2): the exact start, the cell centres between, the exact goal
    cells: np.ndarray  # (N, 2) int: (ix, iy) of each cell on the path
    expanded_nodes: int  # nodes popped and expanded (in the paper's sense)
    fallback_expansions: int  # expansions after the five-direction search dead-ended (ours)
    time_s: float  # wall time of the search, including the grid preparation
    cost: float  # g of the goal (m, plus the clearance penalty if any)
    method: str

    @property
    def length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.xy_m, axis=0).T)))


# ---------------------------------------------------------------------------- search space
@dataclass(frozen=True, eq=False)
class SearchSpace:
    """A grid prepared for the search loop: padded flat byte mask and clearance (ours).

    Build it once per grid and inflation with :func:`prepare` to take its cost out of repeated
    searches; :func:`astar` builds one itself when none is given.
    """

    grid: OccupancyGrid
    inflation_m: float
    free: bytes  # padded (ny + 2) x (nx + 2), row-major: 1 = free after inflation
    clearance: array  # same layout, metres (0 on the border)
    width: int  # nx + 2
    free_u8: np.ndarray  # ``free`` as a uint8 array (for the compiled kernel)
    clearance_f8: np.ndarray  # ``clearance`` as a float64 array (for the compiled kernel)
    #: the kernel's arrays, kept from one search to the next (ours: :func:`_run_kernel`)
    buffers: dict = field(default_factory=dict, repr=False, compare=False)

    def index(self, ix: int, iy: int) -> int:
        return (iy + 1) * self.width + (ix + 1)

    def __getstate__(self) -> dict:  # pickled without the kernel's arrays
        return {k: v for k, v in self.__dict__.items() if k != "buffers"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state, buffers={})


def prepare(grid: OccupancyGrid, inflation_m: float) -> SearchSpace:
    """Pad the inflated grid with a blocked border so the loop needs no bounds checks."""
    free = np.pad(~grid.inflated(inflation_m), 1, constant_values=False)
    clear = np.pad(grid.clearance_m, 1, constant_values=0.0)
    free_u8 = np.ascontiguousarray(free, dtype=np.uint8).reshape(-1)
    clear_f8 = np.ascontiguousarray(clear, dtype=np.float64).reshape(-1)
    c = array("d")
    c.frombytes(clear_f8.tobytes())
    free_u8.setflags(write=False)
    clear_f8.setflags(write=False)
    return SearchSpace(grid, float(inflation_m), free_u8.tobytes(), c, free.shape[1], free_u8, clear_f8)


def as_point(xy, what: str) -> np.ndarray:
    """``xy`` as a finite (2,) array of metres, or :class:`OffMapError` naming ``what`` (a start,
    goal or via point given as three numbers, a string or with a NaN is refused here, in words)."""
    try:
        p = np.asarray(xy, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        p = None
    if p is None or p.shape != (2,) or not np.all(np.isfinite(p)):
        raise OffMapError(f"{what} must be a finite (x, y) point in metres, got {xy!r}")
    return p


def _cell_of(grid: OccupancyGrid, xy: np.ndarray | tuple[float, float], what: str) -> tuple[int, int]:
    p = as_point(xy, what)
    ix, iy = grid.world_to_cell(p)
    if not bool(grid.in_bounds(ix, iy)):
        b = ", ".join(f"{v:.2f}" for v in grid.bounds_m)
        raise OffMapError(f"{what} ({p[0]:.3f}, {p[1]:.3f}) m lies outside the grid ({b}) m")
    return int(ix), int(iy)


# ---------------------------------------------------------------------------- search
def astar(
    grid: OccupancyGrid,
    start: np.ndarray | tuple[float, float],
    goal: np.ndarray | tuple[float, float],
    config: AStarConfig = AStarConfig(),
    vehicle: VehicleGeometry = _VEHICLE,
    space: SearchSpace | None = None,
    names: tuple[str, str] = ("start", "goal"),
) -> AStarResult:
    """Plan from ``start`` to ``goal`` (world frame, metres) on the inflated grid (``names``: what
    the errors call them, e.g. a via point of a multi-leg plan).

    Raises :class:`OffMapError`, :class:`StartOccupiedError`, :class:`GoalOccupiedError` or
    :class:`NoPathError` (all :class:`~planners.types.PlanningError`) instead of returning a
    path that is not one.
    """
    t0 = time.perf_counter()
    inflation = vehicle.half_width_m if config.inflation_m is None else config.inflation_m
    if space is None or space.grid is not grid or space.inflation_m != inflation:
        space = prepare(grid, inflation)
    sx, sy = _cell_of(grid, start, names[0])
    gx, gy = _cell_of(grid, goal, names[1])
    s_idx, g_idx = space.index(sx, sy), space.index(gx, gy)
    if not space.free[s_idx]:
        raise StartOccupiedError(_blocked_message(grid, names[0], start, (sx, sy), inflation))
    if not space.free[g_idx]:
        raise GoalOccupiedError(_blocked_message(grid, names[1], goal, (gx, gy), inflation))
    try:
        path_idx, expanded, fallback, cost = _search_indices(space, s_idx, g_idx, config)
    except NoPathError as e:
        raise diagnose_no_path(space, start, goal, str(e)) from None
    W = space.width
    cells = np.stack([path_idx % W - 1, path_idx // W - 1], axis=1).astype(np.intp)
    if len(cells) == 1:  # start and goal in one cell
        cells = np.vstack([cells, cells])
    xy = grid.cell_to_world(cells[:, 0], cells[:, 1])
    xy[0] = np.asarray(start, dtype=float).reshape(2)
    xy[-1] = np.asarray(goal, dtype=float).reshape(2)
    return AStarResult(
        xy_m=xy,
        cells=cells,
        expanded_nodes=expanded,
        fallback_expansions=fallback,
        time_s=time.perf_counter() - t0,
        cost=cost,
        method=config.method,
    )


def _blocked_message(grid: OccupancyGrid, what: str, xy, cell: tuple[int, int], inflation: float) -> str:
    """Why a start or goal cell is not free, in metres and names."""
    p = np.asarray(xy, dtype=float).reshape(2)
    near, dist = grid.nearest_obstacles(p, 1)[0]
    where = f"{what} ({p[0]:.2f}, {p[1]:.2f})"
    if dist <= 0.0:
        return f"{where} is inside {near}"
    clear = float(grid.clearance_m[cell[1], cell[0]])
    return (f"{where} is too close to {near} ({dist:.2f} m; {clear:.2f} m of clearance on the "
            f"{grid.resolution_m:.2f} m grid) for the {inflation:.2f} m the cart needs (half its width)")


def diagnose_no_path(space: SearchSpace, start, goal, detail: str = "") -> NoPathError:
    """The reason there is no path from ``start`` to ``goal`` on ``space`` (both free on it), as the
    error to raise: :class:`GoalEnclosedError` when no opening of any width joins the goal's free
    region to the start's; :class:`NarrowPassageError` naming the narrowest passage of the widest
    corridor (where, how wide, between which obstacles) when one joins them but is narrower than
    the cart; else a plain :class:`NoPathError`.

    The widest corridor (ours): the largest clearance ``r`` at which the start and the goal are
    still connected in ``{clearance >= r}`` (bisection, 4-connected); its narrowest point is the
    least-clearance cell of a shortest path at that level. Its width is measured there from the
    obstacles, not from the clearance map (whose cells would quantise it twice, up to two cells
    low): the distance from the nearest obstacle point to the nearest one on the far side of the
    cell centre (:meth:`~planners.grid.OccupancyGrid.nearest_obstacle_points`), which also names
    the two sides.
    """
    grid = space.grid
    sx, sy = _cell_of(grid, start, "start")
    gx, gy = _cell_of(grid, goal, "goal")
    p0 = np.asarray(start, dtype=float).reshape(2)
    p1 = np.asarray(goal, dtype=float).reshape(2)
    need = 2.0 * space.inflation_m
    tail = f" ({detail})" if detail else ""
    free = ~grid.occupied
    lab, _ = ndimage.label(free, structure=np.ones((3, 3), dtype=bool))
    if lab[sy, sx] == 0 or lab[gy, gx] == 0 or lab[sy, sx] != lab[gy, gx]:
        near = ", ".join(n for n, _ in grid.nearest_obstacles(p1, 3))
        return GoalEnclosedError(
            f"no path: the goal ({p1[0]:.2f}, {p1[1]:.2f}) lies in a region enclosed by obstacles "
            f"(near {near}); no opening of any width joins it to the start ({p0[0]:.2f}, {p0[1]:.2f}){tail}"
        )
    clear = grid.clearance_m
    cross = ndimage.generate_binary_structure(2, 1)

    def joined(r: float) -> bool:
        lab, _ = ndimage.label(clear >= r, structure=cross)
        return lab[sy, sx] != 0 and lab[sy, sx] == lab[gy, gx]

    lo, hi = 0.0, float(min(clear[sy, sx], clear[gy, gx]))
    if joined(hi):
        return NoPathError(f"no path from ({p0[0]:.2f}, {p0[1]:.2f}) to ({p1[0]:.2f}, {p1[1]:.2f}){tail}")
    if joined(1e-12):
        lo = 1e-12
        for _ in range(40):  # lo joins them, hi does not
            mid = 0.5 * (lo + hi)
            if joined(mid):
                lo = mid
            else:
                hi = mid
            if hi - lo < 1e-4:
                break
    else:
        hi = 1e-12
    level = np.pad(clear >= lo, 1, constant_values=False) if lo > 0 else np.pad(free, 1, constant_values=False)
    W = level.shape[1]
    mask = np.ascontiguousarray(level, dtype=np.uint8).reshape(-1)
    path, _, _, _, found = _kernel(
        mask, space.clearance_f8, W, (sy + 1) * W + sx + 1, (gy + 1) * W + gx + 1, grid.resolution_m,
        _MOVE_DX, _MOVE_DY, np.arange(8, dtype=np.int64)[None, :], np.zeros((1, 0), dtype=np.int64),
        360.0, 0.0, False, False, False, 1.0, 0.0, 0.0, 1.0, 1.0,
    )
    if not found or len(path) == 0:
        return NoPathError(f"no path from ({p0[0]:.2f}, {p0[1]:.2f}) to ({p1[0]:.2f}, {p1[1]:.2f}){tail}")
    cells = np.array([(i % W - 1, i // W - 1) for i in path])
    c = clear[cells[:, 1], cells[:, 0]]
    # the passage that matters lies where the path leaves the start's side at the level that
    # parts them (hi) for good and before it reaches the goal's side: narrow places it could
    # have gone round (a gap beside a pillar) are passed over
    lab_hi, _ = ndimage.label(clear >= hi, structure=cross)
    on = lab_hi[cells[:, 1], cells[:, 0]]
    side_a, side_b = lab_hi[sy, sx], lab_hi[gy, gx]
    in_a = np.flatnonzero(on == side_a) if side_a else np.zeros(0, dtype=int)
    ia = int(in_a.max()) if len(in_a) else 0
    in_b = np.flatnonzero((on == side_b) & (np.arange(len(on)) > ia)) if side_b else np.zeros(0, dtype=int)
    ib = int(in_b.min()) if len(in_b) else len(on) - 1
    k = ia + int(np.argmin(c[ia:ib + 1]))
    xy = grid.cell_to_world(cells[k, 0], cells[k, 1])
    width, sides = _passage(grid, xy, 2.0 * float(c[k]))
    n_cells = grid_passage_cells(grid.resolution_m, space.inflation_m)
    res = grid.resolution_m
    return NarrowPassageError(
        f"no path: the widest corridor from ({p0[0]:.2f}, {p0[1]:.2f}) to ({p1[0]:.2f}, {p1[1]:.2f}) "
        f"narrows to about {width:.2f} m at ({xy[0]:.2f}, {xy[1]:.2f}), between {sides}; the cart is "
        f"{need:.2f} m wide, and the grid search at {res:g} m needs {n_cells * res:.2f} m where a straight "
        f"passage's sides lie on cell edges, up to {(n_cells + 2) * res:.2f} m where they fall mid-cell "
        f"({n_cells} whole free cells across it, for a cell centre {space.inflation_m:.3f} m from the "
        f"obstacles' cells; a finer resolution_m needs less){tail}",
        (float(xy[0]), float(xy[1])), width, need, n_cells * res,
    )


def _passage(grid: OccupancyGrid, xy: np.ndarray, fallback_m: float) -> tuple[float, str]:
    """The width of a passage at a free cell centre ``xy`` and its two sides' names: the distance
    from the nearest obstacle point to the nearest one beyond ``xy`` from it (ours); where nothing
    lies beyond (an open side), ``fallback_m`` and the two nearest."""
    near = grid.nearest_obstacle_points(xy, 1)
    if near and near[0][1] > 0.0:
        name, _, q = near[0]
        far = grid.nearest_obstacle_points(xy, 1, away_from=(q[0] - xy[0], q[1] - xy[1]))
        if far:
            name2, _, q2 = far[0]
            return float(math.hypot(q2[0] - q[0], q2[1] - q[1])), f"{name} and {name2}"
    return fallback_m, " and ".join(n for n, _ in grid.nearest_obstacles(xy, 2))


def _polyline_length(path, W: int, res: float) -> float:
    """Length (m) of a path of padded flat indices."""
    p = np.asarray(path)
    if len(p) < 2:
        return 0.0
    return float(res * np.hypot(np.diff(p % W), np.diff(p // W)).sum())


def _search(
    space: SearchSpace, s_idx: int, g_idx: int, config: AStarConfig
) -> tuple[list[int], int, int, float]:
    """The search, compiled: :func:`_kernel` with the settings unpacked into arrays; then, where the
    five-direction search dead-ends, the completeness fallback (a second, eight-direction search).

    Same algorithm, same heap order ``(f, h, index)`` and so the same tie-breaking, the same
    path, counts and cost as :func:`_search_reference` (numba, ours: about 10x faster).
    """
    path, expanded, fallback, cost = _search_indices(space, s_idx, g_idx, config)
    return path.tolist(), expanded, fallback, cost


def _search_indices(
    space: SearchSpace, s_idx: int, g_idx: int, config: AStarConfig
) -> tuple[np.ndarray, int, int, float]:
    """:func:`_search` with the path as an array of padded flat indices."""
    W = space.width
    res = space.grid.resolution_m
    improved = config.method == "improved"
    all8, none = _SECTOR_ARRAYS["all"]
    if improved:
        kept, dropped = _SECTOR_ARRAYS[config.sectors]
        sec_width = 360.0 / len(kept)
        sec_shift = 0.5 * sec_width if config.sectors == "nearest" else 30.0
    else:
        kept, dropped, sec_width, sec_shift = all8, none, 360.0, 0.0
    gx, gy = g_idx % W, g_idx // W
    d0 = res * math.hypot(s_idx % W - gx, s_idx // W - gy)
    d_scale = res / d0 if (config.weight_mode == "normalised" and d0 > 0) else res
    pen = (config.clearance_penalty_weight, config.clearance_penalty_ref_m)
    fb_on = improved and config.completeness_fallback
    path, expanded, fallback, cost, found = _run_kernel(
        space, s_idx, g_idx, res, kept, dropped, sec_width, sec_shift, improved, fb_on,
        improved and config.dynamic_weight, d_scale, 2.0 * config.beta_per_m, pen[0], pen[1], 1.0,
    )
    if found and fallback > 0:
        # the fallback ran: check its path against a near-shortest one (ours, see the module doc)
        alt, alt_n, _, alt_cost, _ = _run_kernel(
            space, s_idx, g_idx, res, all8, none, 360.0, 0.0, False, False, False, d_scale, 0.0, pen[0], pen[1],
            1.0 + config.fallback_suboptimality,
        )
        fallback += alt_n
        if _polyline_length(alt, W, res) * config.fallback_keep_ratio < _polyline_length(path, W, res):
            path, cost = alt, alt_cost
    if not found:
        raise NoPathError(
            f"no path on the grid inflated by {space.inflation_m:.3f} m "
            f"({expanded} nodes expanded, {fallback} by the fallback)"
        )
    return path, int(expanded), int(fallback), float(cost)


def _run_kernel(space: SearchSpace, s_idx: int, g_idx: int, res: float, kept: np.ndarray, dropped: np.ndarray,
                sec_width: float, sec_shift: float, improved: bool, fallback_on: bool, dyn: bool, d_scale: float,
                beta2: float, pen_w: float, pen_ref: float, h_weight: float) -> tuple:
    """:func:`_kernel` on the space's own arrays (:func:`_kernel_into`; ours: made on its first
    search, reset by each search to what they were, so a search gives what :func:`_kernel` gives
    with fresh ones). Returns (path indices, expanded, fallback, cost, found)."""
    b = space.buffers
    if "state" not in b:
        n = len(space.free_u8)
        b.update(state=np.array(space.free_u8, dtype=np.uint8), g=np.full(n, np.inf),
                 parent=np.full(n, -1, dtype=np.int32), order=np.empty(n, dtype=np.int32),
                 touched=np.empty(n, dtype=np.int32),
                 heap=(np.empty(4096), np.empty(4096), np.empty(4096, dtype=np.int64)))
    hypot_table(space)
    hf, hh, hi = b["heap"]
    try:
        path, expanded, fallback, cost, found, hf, hh, hi = _kernel_into(
            space.free_u8, space.clearance_f8, space.width, s_idx, g_idx, res, _MOVE_DX, _MOVE_DY, kept, dropped,
            sec_width, sec_shift, improved, fallback_on, dyn, d_scale, beta2, pen_w, pen_ref, h_weight,
            b["state"], b["g"], b["parent"], b["order"], b["touched"], b["hypot"], hf, hh, hi)
    except BaseException:  # pragma: no cover - the kernel raises nothing it can leave half done
        b.clear()  # the next search makes them afresh
        raise
    b["heap"] = (hf, hh, hi)
    return path, expanded, fallback, cost, found


def hypot_table(space: SearchSpace) -> np.ndarray:
    """The space's table of ``math.hypot(dx, dy)`` by cell offset (``dy * width + dx``; NaN until a
    search needs it), made on first use. It depends on the grid's shape alone: a space made from
    another (:func:`planners.global_planner._forward_space`) shares it (ours)."""
    table = space.buffers.get("hypot")
    if table is None:
        table = space.buffers["hypot"] = np.full(len(space.free_u8), np.nan)
    return table


def _sector_arrays(sectors: tuple[tuple[int, ...], ...]) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's arrays of a sector table: the directions kept and those dropped, per sector."""
    kept = np.array(sectors, dtype=np.int64)
    dropped = np.array([[k for k in range(8) if k not in sec] for sec in sectors], dtype=np.int64)
    kept.setflags(write=False)
    dropped.setflags(write=False)
    return kept, dropped


#: per sector table, (kept, dropped) for the kernel; "all": the eight directions, nothing dropped
_SECTOR_ARRAYS = {"nearest": _sector_arrays(_NEAREST_SECTORS), "table1": _sector_arrays(_TABLE1_SECTORS),
                  "all": _sector_arrays(((0, 1, 2, 3, 4, 5, 6, 7),))}
_MOVE_DX = np.array([d[0] for d in _DIRS], dtype=np.int64)
_MOVE_DY = np.array([d[1] for d in _DIRS], dtype=np.int64)


@njit(cache=True, inline="always")
def _heap_push(hf, hh, hi, n, f, h, i):  # pragma: no cover - compiled
    """Push ``(f, h, i)`` onto the binary heap in ``hf, hh, hi[:n]``; returns the new size.

    The heap orders entries as Python orders the tuples ``(f, h, i)``: by f, then h, then i.
    The pops follow from that total order alone, so they are those of ``heapq`` on the tuples."""
    pos = n
    while pos > 0:
        par = (pos - 1) >> 1
        pf = hf[par]
        if f < pf or (f == pf and (h < hh[par] or (h == hh[par] and i < hi[par]))):
            hf[pos] = pf
            hh[pos] = hh[par]
            hi[pos] = hi[par]
            pos = par
        else:
            break
    hf[pos] = f
    hh[pos] = h
    hi[pos] = i
    return n + 1


@njit(cache=True, inline="always")
def _heap_pop(hf, hh, hi, n):  # pragma: no cover - compiled
    """Remove the least entry (at the root) of the heap ``hf, hh, hi[:n]``; returns the new size.

    The smaller child is picked without a branch on f where the children's f differ (ours: the
    pick is the one unpredictable branch of the loop); the order is the same total order."""
    n -= 1
    f, h, i = hf[n], hh[n], hi[n]
    pos = 0
    while True:
        c = 2 * pos + 1
        if c >= n:
            break
        r = c + 1
        if r < n:
            fc = hf[c]
            fr = hf[r]
            right = fr < fc
            if fr == fc:
                right = hh[r] < hh[c] or (hh[r] == hh[c] and hi[r] < hi[c])
            c += right
        cf = hf[c]
        if cf < f or (cf == f and (hh[c] < h or (hh[c] == h and hi[c] < i))):
            hf[pos] = cf
            hh[pos] = hh[c]
            hi[pos] = hi[c]
            pos = c
        else:
            break
    hf[pos] = f
    hh[pos] = h
    hi[pos] = i
    return n


@njit(cache=True)
def _heap_grow(hf, hh, hi, n):  # pragma: no cover - compiled
    """The heap's arrays at twice the size, the first ``n`` entries copied."""
    return _heap_grow_to(hf, hh, hi, n, 2 * hf.shape[0])


@njit(cache=True)
def _heap_grow_to(hf, hh, hi, n, size):  # pragma: no cover - compiled
    """The heap's arrays at ``size`` entries, the first ``n`` copied."""
    f = np.empty(size)
    h = np.empty(size)
    i = np.empty(size, dtype=np.int64)
    f[:n] = hf[:n]
    h[:n] = hh[:n]
    i[:n] = hi[:n]
    return f, h, i


#: offsets (cells) within which :func:`_sector` decides by whole numbers (the tests check every one)
_SECTOR_EXACT = 2048


@njit(cache=True, inline="always")
def _sector_nearest(dx, dy):  # pragma: no cover - compiled
    """``sectors="nearest"``'s sector of the bearing ``atan2(dx, dy)`` (both non-zero) by whole
    numbers (ours): near the y axis where ``|dx| < tan(22.5) |dy|``, i.e. ``(|dx| + |dy|)^2 < 2 dy^2``,
    near the x axis likewise, else on a diagonal (no whole offset lies on a boundary: tan 22.5 is
    irrational; the float formula decides as these do for every offset within ``_SECTOR_EXACT``,
    which the tests check one by one)."""
    ax = abs(dx)
    ay = abs(dy)
    t = (ax + ay) * (ax + ay)
    if t < 2 * ay * ay:
        return 0 if dy > 0 else 4
    if t < 2 * ax * ax:
        return 2 if dx > 0 else 6
    if dx > 0:
        return 1 if dy > 0 else 3
    return 7 if dy > 0 else 5


@njit(cache=True, inline="always")
def _sector_table1(dx, dy):  # pragma: no cover - compiled
    """``sectors="table1"``'s sector (60 degrees from 330) of the bearing ``atan2(dx, dy)`` (both
    non-zero) by whole numbers (ours): the bearing is within 30 degrees of the y axis where
    ``3 dx^2 < dy^2`` (never equal: sqrt 3 is irrational); see :func:`_sector_nearest`."""
    near_y = 3 * dx * dx < dy * dy
    if dx > 0:
        if dy > 0:
            return 0 if near_y else 1
        return 3 if near_y else 2
    if dy < 0:
        return 3 if near_y else 4
    return 0 if near_y else 5


@njit(cache=True, inline="always")
def _sector(cx, cy, gx, gy, sec_width, sec_shift, n_sec):  # pragma: no cover - compiled
    """The sector of the bearing from cell ``(cx, cy)`` to the goal ``(gx, gy)``:
    ``int(((degrees(atan2(gx - cx, gy - cy)) % 360 + sec_shift) % 360) // sec_width) % n_sec``.

    For the tables' widths (45 and 60 degrees) and shifts below 360, without the float modulo and
    floor division (ours, for speed; the same value, bit for bit): the bearing is within
    [-180, 180], so ``% 360`` adds 360 where it is negative (fmod is exact and returns it as it is)
    and, after the shift, subtracts 360 where it reaches 360 (exact there: Sterbenz); and ``//``
    is the floor of the exact quotient (fmod is exact, ``v - fmod(v, w)`` is ``k w``, a small
    whole number, exactly), which ``int(v / w)`` corrected by the exact products ``k w`` gives."""
    dx = gx - cx
    dy = gy - cy
    if dx != 0 and dy != 0 and -_SECTOR_EXACT <= dx <= _SECTOR_EXACT and -_SECTOR_EXACT <= dy <= _SECTOR_EXACT:
        if sec_width == 45.0 and sec_shift == 22.5 and n_sec == 8:
            return _sector_nearest(dx, dy)
        if sec_width == 60.0 and sec_shift == 30.0 and n_sec == 6:
            return _sector_table1(dx, dy)
    a = math.degrees(math.atan2(dx, dy))
    if not (sec_width == 45.0 or sec_width == 60.0) or not 0.0 <= sec_shift < 360.0:
        return int(((a % 360.0 + sec_shift) % 360.0) // sec_width) % n_sec
    if a < 0.0:
        a += 360.0
    v = a + sec_shift
    if v >= 360.0:
        v -= 360.0
    k = int(v / sec_width)
    if k * sec_width > v:
        k -= 1
    elif (k + 1) * sec_width <= v:
        k += 1
    return k % n_sec


@njit(cache=True)
def _kernel(free, clear, W, s_idx, g_idx, res, mdx, mdy, kept, dropped, sec_width, sec_shift,
            improved, fallback_on, dyn, d_scale, beta2, pen_w, pen_ref, h_weight):  # pragma: no cover - compiled
    """:func:`_search_reference` in numba; the open list is a binary heap on three arrays
    (:func:`_heap_push`, :func:`_heap_pop`) in ``heapq``'s order. Allocates its arrays
    (:func:`_kernel_into` with fresh ones; :func:`_search_indices` passes a search space's).

    Returns (path indices, expanded, fallback, cost, found).
    """
    n = free.shape[0]
    hf = np.empty(4096)
    path, expanded, fallback, cost, found, _, _, _ = _kernel_into(
        free, clear, W, s_idx, g_idx, res, mdx, mdy, kept, dropped, sec_width, sec_shift, improved, fallback_on,
        dyn, d_scale, beta2, pen_w, pen_ref, h_weight, free.copy(), np.full(n, np.inf), np.full(n, -1, dtype=np.int64),
        np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(0), hf, np.empty(4096),
        np.empty(4096, dtype=np.int64))
    return path, expanded, fallback, cost, found


@njit(cache=True)
def _kernel_into(free, clear, W, s_idx, g_idx, res, mdx, mdy, kept, dropped, sec_width, sec_shift, improved,
                 fallback_on, dyn, d_scale, beta2, pen_w, pen_ref, h_weight, state, g, parent, order, touched,
                 hyp, hf, hh, hi):  # pragma: no cover - compiled
    """:func:`_kernel` on given arrays (ours: a search space keeps them from one search to the next):
    ``state`` a copy of ``free`` (2 marks a closed cell), ``g`` all infinite, ``parent`` all -1,
    ``order`` and ``touched`` scratch of the grid's size, ``hyp`` the Euclidean distances by offset
    (``math.hypot(dx, dy)`` at ``dy * W + dx``, NaN where not yet computed: filled as the search
    goes and kept; of size 0, none), the heap ``hf, hh, hi`` of any size.
    They are left as they came (the cells the search touched reset), the heap apart: it is
    returned, grown where the search needed more. Returns (path, expanded, fallback, cost,
    found, hf, hh, hi)."""
    st = np.zeros(7, dtype=np.int64)  # the loop's state: heap size, counts, pruned range, found, touched
    g[s_idx] = 0.0
    touched[0] = s_idx
    st[6] = 1
    st[0] = _heap_push(hf, hh, hi, 0, 0.0, 0.0, s_idx)
    while True:
        need = _loop(state, clear, W, g_idx, res, mdx, mdy, kept, dropped, sec_width, sec_shift, improved,
                     fallback_on, dyn, d_scale, beta2, pen_w, pen_ref, h_weight, g, parent, order, touched, hyp,
                     hf, hh, hi, st)
        if need == 0:
            break
        hf, hh, hi = _heap_grow_to(hf, hh, hi, st[0], max(2 * hf.shape[0], need))
    found = st[5] == 1
    n = 0
    if found:
        k = g_idx
        while k != -1:
            n += 1
            k = parent[k]
    path = np.empty(n, dtype=np.int64)
    k = g_idx
    for j in range(n - 1, -1, -1):
        path[j] = k
        k = parent[k]
    cost = g[g_idx]
    for j in range(st[6]):  # leave the arrays as they came
        k = touched[j]
        g[k] = np.inf
        parent[k] = -1
        state[k] = free[k]
    return path, st[1], st[2], cost, found, hf, hh, hi


@njit(cache=True)
def _loop(state, clear, W, g_idx, res, mdx, mdy, kept, dropped, sec_width, sec_shift, improved, fallback_on,  # noqa: C901 - one flat loop, on purpose (its doc)
          dyn, d_scale, beta2, pen_w, pen_ref, h_weight, g, parent, order, touched, hyp, hf, hh, hi,
          st):  # pragma: no cover - compiled
    """The search loop of :func:`_kernel_into`, from and back to the state in ``st``. Returns 0 when
    the search is over, else the heap size it needs to go on (the caller grows the heap and calls
    again). One flat loop over arrays it never rebinds (ours: numba counts references to arrays
    rebound or handed to inlined functions in a loop, and that was a third of its time)."""
    n_heap, expanded, fallback, p_lo, p_hi, found, n_touched = st[0], st[1], st[2], st[3], st[4], st[5], st[6]
    cap = hf.shape[0]
    use_tab = hyp.shape[0] > 0
    gx = g_idx % W
    gy = g_idx // W
    n_sec = kept.shape[0]
    k_oct = SQRT2 - 2.0
    step = np.empty(8)
    offs = np.empty(8, dtype=np.int64)
    ox = np.zeros(8, dtype=np.int64)
    oy = np.zeros(8, dtype=np.int64)
    for k in range(8):
        offs[k] = mdx[k] + mdy[k] * W
        diag = mdx[k] != 0 and mdy[k] != 0
        step[k] = res * (SQRT2 if diag else 1.0)
        if diag:
            ox[k] = mdx[k]
            oy[k] = mdy[k] * W
    need = 0
    cur = 0
    while True:
        if n_heap == 0:
            if not (fallback_on and p_hi > p_lo):
                break
            # completeness fallback (ours): admit the dropped neighbours of pruned nodes
            if 8 * (p_hi - p_lo) + 8 > cap:
                need = 8 * (p_hi - p_lo) + 8
                break
            lo, hi_ = p_lo, p_hi
            p_lo = p_hi
            batch = True
        else:
            if n_heap + 8 > cap:  # a relaxation pushes at most 8
                need = n_heap + 8
                break
            cur = hi[0]
            n_heap = _heap_pop(hf, hh, hi, n_heap)
            if state[cur] == 2:
                continue
            state[cur] = 2
            expanded += 1
            if cur == g_idx:
                found = 1
                break
            lo, hi_ = 0, 1
            batch = False
        for j in range(lo, hi_):  # one node, or the fallback's batch
            if batch:
                cur = order[j]
                fallback += 1
            cx = cur % W
            cy = cur // W
            row = 0
            if improved:
                row = _sector(cx, cy, gx, gy, sec_width, sec_shift, n_sec)
                if not batch:
                    order[p_hi] = cur
                    p_hi += 1
            gc = g[cur]
            n_q = dropped.shape[1] if batch else kept.shape[1]
            for q in range(n_q):
                k = dropped[row, q] if batch else kept[row, q]
                nb = cur + offs[k]
                if state[nb] != 1:  # blocked or closed
                    continue
                if ox[k] != 0 and (state[cur + ox[k]] == 0 or state[cur + oy[k]] == 0):
                    continue
                c = step[k]
                if pen_w != 0.0:
                    c *= 1.0 + pen_w * max(0.0, 1.0 - clear[nb] / pen_ref)
                ng = gc + c
                g_nb = g[nb]
                if ng < g_nb:
                    if g_nb == np.inf:
                        touched[n_touched] = nb
                        n_touched += 1
                    g[nb] = ng
                    parent[nb] = cur
                    dx = abs(cx + mdx[k] - gx)
                    dy = abs(cy + mdy[k] - gy)
                    h = res * (dx + dy + k_oct * (dx if dx < dy else dy))
                    if dyn:
                        if use_tab:  # hypot(dx, dy) looked up (filled on first use)
                            t = dy * W + dx
                            dist = hyp[t]
                            if dist != dist:
                                dist = math.hypot(dx, dy)
                                hyp[t] = dist
                        else:
                            dist = math.hypot(dx, dy)
                        f = ng + (1.0 + d_scale * dist / (1.0 + beta2 * clear[nb])) * h
                    elif h_weight != 1.0:
                        f = ng + h_weight * h
                    else:
                        f = ng + h
                    n_heap = _heap_push(hf, hh, hi, n_heap, f, h, nb)
    st[0], st[1], st[2], st[3], st[4], st[5], st[6] = n_heap, expanded, fallback, p_lo, p_hi, found, n_touched
    return need


def _search_reference(
    space: SearchSpace, s_idx: int, g_idx: int, config: AStarConfig
) -> tuple[list[int], int, int, float]:
    """The search in plain Python over flat padded indices: the readable reference of
    :func:`_search` and :func:`_kernel` (the tests check that both return the same path, counts
    and cost). Returns (path, expanded, fallback, cost)."""
    path, expanded, fallback, cost = _admit_search_reference(space, s_idx, g_idx, config)
    if fallback > 0:
        # the fallback ran: check its path against a near-shortest one (module doc)
        _, alt, alt_n, alt_cost = _one_search_reference(
            space, s_idx, g_idx, config, None, False, 1.0 + config.fallback_suboptimality)
        fallback += alt_n
        W, res = space.width, space.grid.resolution_m
        if _polyline_length(alt, W, res) * config.fallback_keep_ratio < _polyline_length(path, W, res):
            path, cost = alt, alt_cost
    return path, expanded, fallback, cost


def _one_search_reference(  # noqa: C901 - one loop, kept in one piece to read as the algorithm
    space: SearchSpace, s_idx: int, g_idx: int, config: AStarConfig,
    sectors: tuple[tuple[int, ...], ...] | None, dyn: bool, h_weight: float,
) -> tuple[bool, list[int], int, float]:
    """One A*: five directions by sector (``sectors``) or all eight (None); Eq. 2's weight when
    ``dyn``, else ``h_weight`` times the octile heuristic. Returns (found, path, expanded, cost)."""
    W = space.width
    n_cells = len(space.free)
    res = space.grid.resolution_m
    free = space.free
    clear = space.clearance
    # per direction: (offset, step length, orthogonal offsets for the corner-cutting test or 0)
    moves = [
        (dx + dy * W, res * (SQRT2 if dx and dy else 1.0), dx if dy else 0, dy * W if dx else 0)
        for dx, dy in _DIRS
    ]
    if sectors is not None:
        sec_width = 360.0 / len(sectors)
        sec_shift = 0.5 * sec_width if sectors is _NEAREST_SECTORS else 30.0
        kept = [tuple(moves[k] for k in sec) for sec in sectors]
    else:
        kept, sec_width, sec_shift = [tuple(moves)], 360.0, 0.0
    n_sec = len(kept)
    beta2 = 2.0 * config.beta_per_m
    pen_w = config.clearance_penalty_weight
    pen_ref = config.clearance_penalty_ref_m
    gx, gy = g_idx % W, g_idx // W
    d0 = res * math.hypot(s_idx % W - gx, s_idx // W - gy)
    d_scale = res / d0 if (config.weight_mode == "normalised" and d0 > 0) else res
    k_oct = SQRT2 - 2.0
    atan2, hypot, degrees, inf = math.atan2, math.hypot, math.degrees, math.inf
    push, pop = heapq.heappush, heapq.heappop

    g = [inf] * n_cells
    parent = [-1] * n_cells
    closed = bytearray(n_cells)
    g[s_idx] = 0.0
    heap: list[tuple[float, float, int]] = [(0.0, 0.0, s_idx)]
    expanded = 0
    found = False
    while heap:
        _, _, cur = pop(heap)
        if closed[cur]:
            continue
        closed[cur] = 1
        expanded += 1
        if cur == g_idx:
            found = True
            break
        if n_sec > 1:
            a = degrees(atan2(gx - cur % W, gy - cur // W)) % 360.0
            dirs = kept[int(((a + sec_shift) % 360.0) // sec_width) % n_sec]
        else:
            dirs = kept[0]
        gc = g[cur]
        for off, c, ox, oy in dirs:
            nb = cur + off
            if not free[nb] or closed[nb]:
                continue
            if ox and not (free[cur + ox] and free[cur + oy]):
                continue
            if pen_w:
                c *= 1.0 + pen_w * max(0.0, 1.0 - clear[nb] / pen_ref)
            ng = gc + c
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                dx = abs(nb % W - gx)
                dy = abs(nb // W - gy)
                h = res * (dx + dy + k_oct * (dx if dx < dy else dy))
                if dyn:
                    push(heap, (ng + (1.0 + d_scale * hypot(dx, dy) / (1.0 + beta2 * clear[nb])) * h, h, nb))
                elif h_weight != 1.0:
                    push(heap, (ng + h_weight * h, h, nb))
                else:
                    push(heap, (ng + h, h, nb))
    if not found:
        return False, [], expanded, inf
    path = [g_idx]
    while parent[path[-1]] != -1:
        path.append(parent[path[-1]])
    path.reverse()
    return True, path, expanded, g[g_idx]


def _admit_search_reference(  # noqa: C901 - one loop, kept in one piece to read as the algorithm
    space: SearchSpace, s_idx: int, g_idx: int, config: AStarConfig
) -> tuple[list[int], int, int, float]:
    """The search in plain Python over flat padded indices: the readable reference of
    :func:`_kernel` (the tests check that both return the same path, counts and cost).
    Returns (path, expanded, fallback, cost)."""
    W = space.width
    n_cells = len(space.free)
    res = space.grid.resolution_m
    free = space.free
    clear = space.clearance
    # per direction: (offset, step length, orthogonal offsets for the corner-cutting test or 0)
    moves = [
        (dx + dy * W, res * (SQRT2 if dx and dy else 1.0), dx if dy else 0, dy * W if dx else 0)
        for dx, dy in _DIRS
    ]
    improved = config.method == "improved"
    if improved:
        sectors = _NEAREST_SECTORS if config.sectors == "nearest" else _TABLE1_SECTORS
        sec_width = 360.0 / len(sectors)
        sec_shift = 0.5 * sec_width if config.sectors == "nearest" else 30.0
        kept = [tuple(moves[k] for k in s) for s in sectors]
        dropped = [tuple(moves[k] for k in range(8) if k not in s) for s in sectors]
    else:
        kept, dropped, sec_width, sec_shift = [tuple(moves)], [()], 360.0, 0.0
    n_sec = len(kept)
    all_moves = tuple(moves)
    dyn = improved and config.dynamic_weight
    beta2 = 2.0 * config.beta_per_m
    pen_w = config.clearance_penalty_weight
    pen_ref = config.clearance_penalty_ref_m
    gx, gy = g_idx % W, g_idx // W
    d0 = res * math.hypot(s_idx % W - gx, s_idx // W - gy)
    d_scale = res / d0 if (config.weight_mode == "normalised" and d0 > 0) else res
    k_oct = SQRT2 - 2.0
    atan2, hypot, degrees, inf = math.atan2, math.hypot, math.degrees, math.inf
    push, pop = heapq.heappush, heapq.heappop

    g = [inf] * n_cells
    parent = [-1] * n_cells
    closed = bytearray(n_cells)
    pruned: list[int] = []  # expanded with some directions dropped, not yet re-expanded
    g[s_idx] = 0.0
    heap: list[tuple[float, float, int]] = [(0.0, 0.0, s_idx)]
    expanded = 0
    fallback = 0
    found = False

    def relax(cur: int, gc: float, dirs: tuple[tuple[int, float, int, int], ...]) -> None:
        for off, c, ox, oy in dirs:
            nb = cur + off
            if not free[nb] or closed[nb]:
                continue
            if ox and not (free[cur + ox] and free[cur + oy]):
                continue
            if pen_w:
                c *= 1.0 + pen_w * max(0.0, 1.0 - clear[nb] / pen_ref)
            ng = gc + c
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                dx = abs(nb % W - gx)
                dy = abs(nb // W - gy)
                h = res * (dx + dy + k_oct * (dx if dx < dy else dy))
                if dyn:
                    push(heap, (ng + (1.0 + d_scale * hypot(dx, dy) / (1.0 + beta2 * clear[nb])) * h, h, nb))
                else:
                    push(heap, (ng + h, h, nb))

    while True:
        if not heap:
            if not (improved and config.completeness_fallback and pruned):
                break
            # completeness fallback (ours): admit the dropped neighbours of pruned nodes
            batch, pruned = pruned, []
            for cur in batch:
                fallback += 1
                a = degrees(atan2(gx - cur % W, gy - cur // W)) % 360.0
                relax(cur, g[cur], dropped[int(((a + sec_shift) % 360.0) // sec_width) % n_sec])
            continue
        _, _, cur = pop(heap)
        if closed[cur]:
            continue
        closed[cur] = 1
        expanded += 1
        if cur == g_idx:
            found = True
            break
        if improved:
            a = degrees(atan2(gx - cur % W, gy - cur // W)) % 360.0
            dirs = kept[int(((a + sec_shift) % 360.0) // sec_width) % n_sec]
            pruned.append(cur)
        else:
            dirs = all_moves
        gc = g[cur]
        for off, c, ox, oy in dirs:  # relax(), inlined for speed
            nb = cur + off
            if not free[nb] or closed[nb]:
                continue
            if ox and not (free[cur + ox] and free[cur + oy]):
                continue
            if pen_w:
                c *= 1.0 + pen_w * max(0.0, 1.0 - clear[nb] / pen_ref)
            ng = gc + c
            if ng < g[nb]:
                g[nb] = ng
                parent[nb] = cur
                dx = abs(nb % W - gx)
                dy = abs(nb // W - gy)
                h = res * (dx + dy + k_oct * (dx if dx < dy else dy))
                if dyn:
                    push(heap, (ng + (1.0 + d_scale * hypot(dx, dy) / (1.0 + beta2 * clear[nb])) * h, h, nb))
                else:
                    push(heap, (ng + h, h, nb))
    if not found:
        raise NoPathError(
            f"no path on the grid inflated by {space.inflation_m:.3f} m "
            f"({expanded} nodes expanded, {fallback} fallback re-expansions)"
        )
    path = [g_idx]
    while parent[path[-1]] != -1:
        path.append(parent[path[-1]])
    path.reverse()
    return path, expanded, fallback, g[g_idx]
