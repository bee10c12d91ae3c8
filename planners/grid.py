"""Occupancy grid and clearance map of a greenhouse (SPEC.md "The greenhouse").

The planners see the layout as a boolean grid (default 0.1 m cells) and a clearance map, the
Euclidean distance from each cell centre to the nearest obstacle, in metres. The hall boundary
counts as an obstacle. A cell is occupied when an obstacle comes into its square by more than
``OCCUPANCY_TOLERANCE_M`` (1 um, ours), so the grid is conservative up to that tolerance: a free
cell's square holds no obstacle deeper than it. The tolerance makes the grid independent of
rounding: an edge on a cell boundary (a bed edge at y = 2.1 m on a 0.1 m grid) occupies the cells
it bounds on its own side only, whether it was computed as 2.1000000000000001 or
2.0999999999999996, so the same geometry gives the same grid whichever way it was built.
(Ours: a polygon whose edges all run along x or y, as every obstacle of a layout does, is
rasterised by its outline grown by half a cell, mitred, which is exactly the squares it comes
into; any other geometry, a turned box, a disc, a line, is tested against each square it may
come into: grown by half a cell across a turned edge, it fell short of the squares that edge
comes into by up to 0.2 cell (22 cells missed along a 6 m box turned 30 degrees, on 0.1 m cells),
and one between cell centres occupied none (a 0.1 m disc at a 1.0 m cell's corner, the map
reading 5.5 m beside it).)

Obstacles may carry names (``from_layout`` takes them from a layout's ``obstacles()``, e.g.
"bed 'bed0'"); :meth:`OccupancyGrid.describe` says in metres and names where a point stands
relative to them (the planners' error messages use it). A grid built from an array knows only
its cells (ours): there, an obstacle is a group of occupied cells joined near the point asked
about, named by where it is, "an obstacle at (10.20, 3.00)" (its cells' nearest point); the hall's
walls are the map's border.

Clearance (ours): ``(EDT to the nearest occupied cell centre) - resolution / 2``, clipped at 0,
an estimate of the distance to the obstacles' edges. It errs either way, by at most:

* at a cell centre, 0.21 resolution high ((sqrt 2 - 1) / 2: an obstacle that only clips the near
  corner of an occupied cell is resolution / sqrt 2 nearer than that cell's centre, not half a
  cell) and 1.21 resolution low (one that clips its far corner);
* between the centres, where ``clearance_at`` interpolates bilinearly, ``CLEARANCE_OVERREAD`` =
  0.48 resolution high: the distance round an obstacle's corner is a cone, which dips below a
  bilinear patch; the worst is a sliver of obstacle in the corner of a cell beside three free
  ones, read there as (0 + 0.5 + 0.5 + 0.91) / 4 = 0.48 resolution (derived);
* at the map's border, 0.25 resolution high: the border is a wall, and ``clearance_at`` falls to
  0 across the ring of cells round the map as it does toward an obstacle's cells (as the lattice's
  compiled lookups always did; it held the border cells' value out to the border, 0.5 high).

Measured on random boxes, turned boxes, discs and triangles (30 maps of 20 x 12 m, 40,000 points
each): 0.023 m at 0.1 m (0.23 resolution), 0.072 m at 0.2 m (0.36), 0.20 m at 0.5 m (0.40),
0.40 m at 1.0 m (0.40) between the centres; at them at most 0.17 high and 1.20 low; 0.25 at the
border. At the 0.1 m the planners use, the bound is 0.048 m, which the lattice's 0.05 m static
margin covers. A coarser grid is refused (``MAX_RESOLUTION_M``, ours): at 1.0 m the map read up
to 0.45 m high, and a chicane's path passed as drivable with the body 3 to 9 cm into a wall. A grid
of more than ``MAX_CELLS`` cells is refused too, with the memory it would take (ours): at 0.1 mm a
greenhouse asked for 149 GiB and failed with a bare MemoryError.

Indexing: ``occupied[iy, ix]``, row ``iy`` along world y, column ``ix`` along world x; cell
``(ix, iy)`` covers ``[x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, ...)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import shapely
import shapely.ops
from scipy import ndimage
from shapely.geometry.base import BaseGeometry

from planners.validation import _is_real

#: how far (m) an obstacle must come into a cell's square to occupy it (ours; see the module doc)
OCCUPANCY_TOLERANCE_M = 1e-6
#: the most ``clearance_at`` reads above the true distance to the obstacles, as a fraction of the
#: resolution (derived in the module doc; 0.048 m at 0.1 m)
CLEARANCE_OVERREAD = 0.48
#: the coarsest resolution accepted (m, ours): the planners' margins (the lattice's 0.05 m static
#: margin) cover the clearance map's error, CLEARANCE_OVERREAD x resolution, up to it
MAX_RESOLUTION_M = 0.1
#: the most cells a grid may have (ours): 50 million, a 700 x 700 m map at 0.1 m (the env's largest
#: hall, 300 x 300 m, is 9 million)
MAX_CELLS = 50_000_000
#: bytes a cell takes to build the clearance map and its A* search space (ours, measured: the
#: distance transform's peak is 34, the search space's 26)
BYTES_PER_CELL = 60
#: the names of the hall's walls, the map's border, in the order they are listed
HALL_WALLS = ("the hall's south wall", "the hall's north wall", "the hall's west wall", "the hall's east wall")


class LayoutLike(Protocol):
    """What :meth:`OccupancyGrid.from_layout` needs of a layout (the env's ``Layout`` fits)."""

    @property
    def bounds_m(self) -> tuple[float, float, float, float]: ...

    def obstacle_polygons(self) -> list[BaseGeometry]: ...


def _resolution(v: Any, what: str) -> float:
    """``v`` as a resolution in metres (a plain float), or ``ValueError`` naming ``what``."""
    if not _is_real(v) or not math.isfinite(v) or not v > 0:
        raise ValueError(f"{what} must be a finite number of metres > 0, got {v!r}")
    v = float(v)
    if v > MAX_RESOLUTION_M * (1.0 + 1e-6):  # (a float32 0.1 is 0.1)
        raise ValueError(
            f"{what}={v:g} is coarser than {MAX_RESOLUTION_M:g} m: its clearance map can read up to "
            f"{CLEARANCE_OVERREAD:g} x resolution = {CLEARANCE_OVERREAD * v:.3f} m above the true distance to "
            f"the obstacles, more than the planners' 0.05 m margins cover; use resolution_m <= {MAX_RESOLUTION_M:g}")
    return v


def _size_problem(ny: int, nx: int, what: str, res: float, fix: str) -> str | None:
    """Why a grid of ``ny x nx`` cells is too large to build (cells and memory), or None."""
    n = ny * nx
    if n <= MAX_CELLS:
        return None
    gib = n * BYTES_PER_CELL / 2**30
    return (f"{what} is {nx} x {ny} = {n:.3g} cells at resolution_m={res:g}, about {gib:.3g} GiB to build and "
            f"plan on; the grid takes at most {MAX_CELLS:.3g} cells ({MAX_CELLS * BYTES_PER_CELL / 2**30:.2g} "
            f"GiB): {fix}")


def _rectilinear(g: BaseGeometry) -> bool:
    """A polygon (or several) whose every edge runs along x or y: its outline grown by half a cell,
    mitred, is exactly the squares it comes into."""
    if g.geom_type not in ("Polygon", "MultiPolygon"):
        return False
    for poly in getattr(g, "geoms", [g]):
        for ring in (poly.exterior, *poly.interiors):
            c = np.asarray(ring.coords)
            d = np.diff(c, axis=0)
            if not np.all((d[:, 0] == 0.0) | (d[:, 1] == 0.0)):
                return False
    return True


def _mark_squares(occupied: np.ndarray, g: BaseGeometry, xmin: float, ymin: float, res: float) -> None:
    """Occupy the cells whose square ``g`` comes into by more than the tolerance, each square tested
    (for geometry that is not rectilinear: turned boxes, discs, lines, points)."""
    ny, nx = occupied.shape
    bx0, by0, bx1, by1 = g.bounds
    ix0 = max(int(math.floor((bx0 - xmin) / res)) - 1, 0)
    iy0 = max(int(math.floor((by0 - ymin) / res)) - 1, 0)
    ix1 = min(int(math.floor((bx1 - xmin) / res)) + 2, nx)
    iy1 = min(int(math.floor((by1 - ymin) / res)) + 2, ny)
    if ix1 <= ix0 or iy1 <= iy0:
        return
    iy, ix = np.mgrid[iy0:iy1, ix0:ix1]
    cx = xmin + (ix + 0.5) * res
    cy = ymin + (iy + 0.5) * res
    shapely.prepare(g)
    h = 0.5 * res - OCCUPANCY_TOLERANCE_M  # the square, less the tolerance each side
    hit = shapely.contains_xy(g, cx, cy)
    # a square is within h * sqrt(2) of its centre: only those cells can be hit
    near = ~hit & shapely.dwithin(g, shapely.points(cx, cy), h * math.sqrt(2.0) * (1.0 + 1e-9))
    if near.any():
        sq = shapely.box(cx[near] - h, cy[near] - h, cx[near] + h, cy[near] + h)
        hit[near] = shapely.intersects(g, sq)
    occupied[iy0:iy1, ix0:ix1] |= hit


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A boolean occupancy grid with its clearance map (world frame, metres)."""

    occupied: np.ndarray  # bool (ny, nx)
    resolution_m: float
    origin_m: tuple[float, float]  # world position of the lower-left corner of cell (0, 0)
    #: the obstacles by name, for messages: ((name, shapely geometry), ...); may be empty
    named_obstacles: tuple[tuple[str, BaseGeometry], ...] = field(default=(), repr=False)
    clearance_m: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        occ = self.occupied
        if not isinstance(occ, np.ndarray) or occ.ndim != 2 or occ.dtype != bool:
            got = f"shape {occ.shape} of {occ.dtype}" if isinstance(occ, np.ndarray) else type(occ).__name__
            raise ValueError(f"OccupancyGrid.occupied must be a 2-D numpy bool array, got {got}")
        if occ.size == 0:
            raise ValueError(f"OccupancyGrid.occupied must have at least one cell, got shape {occ.shape}")
        res = _resolution(self.resolution_m, "OccupancyGrid.resolution_m")
        o = self.origin_m
        try:
            ok = len(o) == 2 and all(_is_real(v) and math.isfinite(v) for v in o)
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"OccupancyGrid.origin_m must be a pair (x, y) of finite numbers (m), got {o!r}")
        big = _size_problem(*occ.shape, "OccupancyGrid.occupied", res, "use a coarser grid or a smaller map")
        if big:
            raise ValueError(big)
        named = tuple(self.named_obstacles)
        for i, item in enumerate(named):
            if not (isinstance(item, tuple | list) and len(item) == 2 and isinstance(item[0], str)
                    and isinstance(item[1], BaseGeometry)):
                raise ValueError(f"OccupancyGrid.named_obstacles must be (name, shapely geometry) pairs, "
                                 f"got {item!r} at {i}")
        object.__setattr__(self, "resolution_m", res)
        object.__setattr__(self, "origin_m", (float(o[0]), float(o[1])))
        object.__setattr__(self, "named_obstacles", tuple((n, g) for n, g in named))
        # The map border is a wall: pad with occupied cells before the distance transform.
        padded = np.pad(~occ, 1, constant_values=False)
        edt = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
        clearance = np.maximum(edt * res - 0.5 * res, 0.0)
        clearance[occ] = 0.0
        clearance.setflags(write=False)
        occ.setflags(write=False)
        object.__setattr__(self, "clearance_m", clearance)

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_polygons(
        cls,
        polygons: Iterable[BaseGeometry],
        bounds_m: tuple[float, float, float, float],
        resolution_m: float = 0.1,
        names: Sequence[str] | None = None,
    ) -> OccupancyGrid:
        """Rasterise shapely geometries inside ``bounds_m = (xmin, ymin, xmax, ymax)``.

        ``names`` (one per geometry, optional) name them in messages; unnamed ones are
        "obstacle <i>"."""
        try:
            b = tuple(bounds_m)
            ok = len(b) == 4 and all(_is_real(v) and math.isfinite(v) for v in b) and b[2] > b[0] and b[3] > b[1]
        except TypeError:
            ok = False
        if not ok:
            raise ValueError(f"bounds_m must be (xmin, ymin, xmax, ymax), finite numbers with max > min, "
                             f"got {bounds_m!r}")
        xmin, ymin, xmax, ymax = (float(v) for v in b)
        resolution_m = _resolution(resolution_m, "resolution_m")
        nx = int(np.ceil((xmax - xmin) / resolution_m - 1e-9))
        ny = int(np.ceil((ymax - ymin) / resolution_m - 1e-9))
        finest = math.sqrt((xmax - xmin) * (ymax - ymin) / MAX_CELLS)
        fix = (f"use resolution_m >= {math.ceil(finest * 1e4) / 1e4:g}" if finest <= MAX_RESOLUTION_M
               else f"the map is too large even at {MAX_RESOLUTION_M:g} m: plan on part of it")
        big = _size_problem(ny, nx, f"from_polygons: bounds_m {bounds_m!r}", resolution_m, fix)
        if big:
            raise ValueError(big)
        polygons = list(polygons)
        for i, g in enumerate(polygons):
            if g is not None and not isinstance(g, BaseGeometry):
                raise ValueError(f"from_polygons: polygons[{i}] must be a shapely geometry (or None), "
                                 f"got {type(g).__name__}")
        occupied = np.zeros((ny, nx), dtype=bool)
        if names is not None and len(names) != len(polygons):
            raise ValueError(f"from_polygons got {len(names)} names for {len(polygons)} polygons")
        named = tuple(
            (str(names[i]) if names is not None else f"obstacle {i}", g)
            for i, g in enumerate(polygons) if g is not None and not g.is_empty
        )
        geoms = [g for _, g in named]
        square = [_rectilinear(g) for g in geoms]
        rect = [g for g, sq in zip(geoms, square, strict=True) if sq]
        if rect:
            # A cell is hit when the obstacle comes within half a cell (square buffer) of its centre,
            # by more than the tolerance (so a boundary on a cell edge decides nothing by rounding).
            union = shapely.unary_union(rect).buffer(0.5 * resolution_m - OCCUPANCY_TOLERANCE_M,
                                                     join_style="mitre")
            shapely.prepare(union)
            xs = xmin + (np.arange(nx) + 0.5) * resolution_m
            ys = ymin + (np.arange(ny) + 0.5) * resolution_m
            gx, gy = np.meshgrid(xs, ys)
            # Only test cells inside the obstacles' bounding boxes: most of a greenhouse is free.
            for g in getattr(union, "geoms", [union]):
                bx0, by0, bx1, by1 = g.bounds
                ix0, ix1 = np.searchsorted(xs, [bx0, bx1])
                iy0, iy1 = np.searchsorted(ys, [by0, by1])
                if ix1 <= ix0 or iy1 <= iy0:
                    continue
                sub = shapely.contains_xy(g, gx[iy0:iy1, ix0:ix1], gy[iy0:iy1, ix0:ix1])
                occupied[iy0:iy1, ix0:ix1] |= sub
        for g, sq in zip(geoms, square, strict=True):
            if not sq:
                _mark_squares(occupied, g, xmin, ymin, resolution_m)
        return cls(occupied=occupied, resolution_m=resolution_m, origin_m=(xmin, ymin), named_obstacles=named)

    @classmethod
    def from_layout(cls, layout: LayoutLike | Any, resolution_m: float = 0.1) -> OccupancyGrid:
        """Grid of a layout object that offers ``bounds_m`` and ``obstacle_polygons()``; where it
        also offers ``obstacles()`` (pairs of kind and an object with ``name``, as the env's
        ``Layout`` does), the obstacles are named "<kind> '<name>'" in messages."""
        polys = list(layout.obstacle_polygons())
        names = None
        if hasattr(layout, "obstacles"):
            try:
                named = list(layout.obstacles())
                cand = [f"{kind} '{getattr(o, 'name', '') or i}'" for i, (kind, o) in enumerate(named)]
                names = cand if len(cand) == len(polys) else None
            except (TypeError, ValueError):
                names = None
        return cls.from_polygons(polys, layout.bounds_m, resolution_m, names)

    # ----------------------------------------------------------------- geometry
    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape  # (ny, nx)

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        ny, nx = self.occupied.shape
        x0, y0 = self.origin_m
        return (x0, y0, x0 + nx * self.resolution_m, y0 + ny * self.resolution_m)

    def world_to_cell(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cell indices ``(ix, iy)`` containing world points ``xy`` (N, 2); may be out of range."""
        xy = np.asarray(xy, dtype=float)
        ix = np.floor((xy[..., 0] - self.origin_m[0]) / self.resolution_m).astype(np.intp)
        iy = np.floor((xy[..., 1] - self.origin_m[1]) / self.resolution_m).astype(np.intp)
        return ix, iy

    def cell_to_world(self, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        """World positions (N, 2) of cell centres."""
        x = self.origin_m[0] + (np.asarray(ix) + 0.5) * self.resolution_m
        y = self.origin_m[1] + (np.asarray(iy) + 0.5) * self.resolution_m
        return np.stack([x, y], axis=-1)

    def in_bounds(self, ix: np.ndarray, iy: np.ndarray) -> np.ndarray:
        ny, nx = self.occupied.shape
        return (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)

    def clearance_at(self, xy: np.ndarray) -> np.ndarray:
        """Clearance (m) at world points ``xy`` (..., 2), bilinear; 0 outside the map. Between the
        border cells' centres and the border it falls toward the ring of zeros round the map, the
        border being a wall (module doc)."""
        xy = np.asarray(xy, dtype=float)
        ny, nx = self.clearance_m.shape
        fx = (xy[..., 0] - self.origin_m[0]) / self.resolution_m - 0.5
        fy = (xy[..., 1] - self.origin_m[1]) / self.resolution_m - 0.5
        outside = (fx < -0.5) | (fx > nx - 0.5) | (fy < -0.5) | (fy > ny - 0.5) | ~np.isfinite(fx + fy)
        fx = np.clip(np.nan_to_num(fx), -0.5, nx - 0.5)
        fy = np.clip(np.nan_to_num(fy), -0.5, ny - 0.5)
        # cells -1 and n are the ring of zeros round the map; within it, as before, the last
        # interval of a row or column is taken from its left (x0 <= n - 2) while n > 1
        x0 = np.floor(fx).astype(np.intp)
        y0 = np.floor(fy).astype(np.intp)
        if nx > 1:
            x0 = np.where((x0 == nx - 1) & (fx == nx - 1), nx - 2, x0)
        if ny > 1:
            y0 = np.where((y0 == ny - 1) & (fy == ny - 1), ny - 2, y0)
        tx = fx - x0
        ty = fy - y0
        x1 = x0 + 1
        y1 = y0 + 1
        c = self.clearance_m

        def at(iy, ix):
            inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
            return np.where(inside, c[np.clip(iy, 0, ny - 1), np.clip(ix, 0, nx - 1)], 0.0)

        v = (
            at(y0, x0) * (1 - tx) * (1 - ty)
            + at(y0, x1) * tx * (1 - ty)
            + at(y1, x0) * (1 - tx) * ty
            + at(y1, x1) * tx * ty
        )
        return np.where(outside, 0.0, v)

    def inflated(self, radius_m: float) -> np.ndarray:
        """Cells whose centre is closer than ``radius_m`` to an obstacle (for planning a point robot
        that stands for a disc of that radius, e.g. the cart's half-width)."""
        return self.clearance_m < radius_m

    def is_free(self, xy: np.ndarray, radius_m: float = 0.0) -> np.ndarray:
        """Whether discs of ``radius_m`` at world points are clear of obstacles (and on the map)."""
        return self.clearance_at(xy) >= radius_m

    # ----------------------------------------------------------------- messages
    def nearest_obstacles(self, xy: Sequence[float], k: int = 2) -> list[tuple[str, float]]:
        """The ``k`` nearest named obstacles and hall walls to a point: (name, distance in m), nearest
        first; distance 0 for a point inside one. On a grid without names (built from an array),
        its obstacles are its cells, named by where they are (module doc)."""
        return [(n, d) for n, d, _ in self.nearest_obstacle_points(xy, k)]

    def nearest_obstacle_points(self, xy: Sequence[float], k: int = 2, away_from: Sequence[float] | None = None,
                                ) -> list[tuple[str, float, tuple[float, float]]]:
        """:meth:`nearest_obstacles` with each one's nearest point: (name, distance m, (x, y)).

        ``away_from`` (a direction): only what lies in the half-plane behind the point, where
        ``(q - xy) . away_from <= 0``, counts: the far side of a passage, given the direction to its
        near side (ours, for :class:`planners.astar.NarrowPassageError`'s width)."""
        p = np.array([float(xy[0]), float(xy[1])])
        x0, y0, x1, y1 = self.bounds_m
        half = u = None
        if away_from is not None:
            u = np.asarray(away_from, dtype=float).reshape(2)
            u = u / max(float(np.hypot(u[0], u[1])), 1e-300)
            n = np.array([-u[1], u[0]])
            big = 2.0 * (abs(x1 - x0) + abs(y1 - y0) + float(np.abs(p).sum())) + 1.0
            half = shapely.Polygon([p + big * n, p + big * n - big * u, p - big * n - big * u, p - big * n])
        out: list[tuple[str, float, Any]] = []
        if self.named_obstacles:
            pt = shapely.Point(p)
            for name, g in self.named_obstacles:
                if half is not None:
                    g = g.intersection(half)
                    if g.is_empty:
                        continue
                out.append((name, float(g.distance(pt)), g))
        elif self.occupied.any():
            out += self._cell_obstacles(p, k, u)
        walls = ((HALL_WALLS[0], (x0, y0), (x1, y0)), (HALL_WALLS[1], (x0, y1), (x1, y1)),
                 (HALL_WALLS[2], (x0, y0), (x0, y1)), (HALL_WALLS[3], (x1, y0), (x1, y1)))
        for (name, a, b), d in zip(walls, (abs(p[1] - y0), abs(y1 - p[1]), abs(p[0] - x0), abs(x1 - p[0])),
                                   strict=True):
            seg = shapely.LineString([a, b])
            if half is not None:
                seg = seg.intersection(half)
                if seg.is_empty:
                    continue
                d = float(seg.distance(shapely.Point(p)))
            out.append((name, float(d), seg))
        out.sort(key=lambda t: t[1])
        res = []
        for name, d, where in out[:k]:
            if isinstance(where, BaseGeometry):
                q = shapely.ops.nearest_points(where, shapely.Point(p))[0] if d > 0 else shapely.Point(p)
                where = (float(q.x), float(q.y))
            res.append((name, d, where))
        return res

    def _cell_obstacles(self, p: np.ndarray, k: int, away_from) -> list[tuple[str, float, tuple[float, float]]]:
        """The nearest groups of occupied cells to ``p`` on a grid without geometry: (name, distance,
        nearest point), named "an obstacle at (x, y)" by that point. A group is a set of occupied cells
        joined (8-connected) within ``2 d + 2`` cells of ``p``, ``d`` the nearest one's distance, so that
        the two jambs of a door are two obstacles though the wall joins them farther off (ours)."""
        ny, nx = self.occupied.shape
        res = self.resolution_m
        fx = (p[0] - self.origin_m[0]) / res
        fy = (p[1] - self.origin_m[1]) / res
        cx, cy = int(math.floor(fx)), int(math.floor(fy))

        def cells(r: int):
            ix0, ix1 = max(cx - r, 0), min(cx + r + 1, nx)
            iy0, iy1 = max(cy - r, 0), min(cy + r + 1, ny)
            if ix1 <= ix0 or iy1 <= iy0:
                return None
            win = self.occupied[iy0:iy1, ix0:ix1]
            jy, jx = np.nonzero(win)
            jx, jy = jx + ix0, jy + iy0
            if away_from is not None and len(jx):  # the half-plane behind p, by the cells' centres
                ux, uy = away_from
                keep = ((jx + 0.5 - fx) * ux + (jy + 0.5 - fy) * uy) <= 0
                jx, jy = jx[keep], jy[keep]
            # each cell's square's nearest point to p, and its distance
            qx = np.clip(fx, jx, jx + 1)
            qy = np.clip(fy, jy, jy + 1)
            d = np.hypot(qx - fx, qy - fy) * res
            return (ix0, iy0, ix1, iy1), jx, jy, qx, qy, d

        r = 8
        while True:  # a window of 2 r + 1 cells holds every cell within r cells of p
            got = cells(r)
            if got is not None and len(got[5]) and got[5].min() <= r * res:
                break
            if cx - r <= 0 and cy - r <= 0 and cx + r >= nx - 1 and cy + r >= ny - 1:  # the whole grid
                if got is None or not len(got[5]):
                    return []
                break
            r *= 2
        d1 = float(got[5].min())
        if k > 1:  # the groups within 2 d + 2 cells
            rl = int(math.ceil(2.0 * d1 / res)) + 2
            got = cells(max(rl, 1))
        (ix0, iy0, ix1, iy1), jx, jy, qx, qy, d = got
        near = d <= 2.0 * d1 + 2.0 * res + 1e-12 if k > 1 else d <= d1 + 1e-12
        jx, jy, qx, qy, d = jx[near], jy[near], qx[near], qy[near], d[near]
        mask = np.zeros((iy1 - iy0, ix1 - ix0), dtype=bool)
        mask[jy - iy0, jx - ix0] = True
        lab, n = ndimage.label(mask, structure=np.ones((3, 3), dtype=bool))
        group = lab[jy - iy0, jx - ix0]
        out = []
        for g_id in range(1, n + 1):
            i = np.flatnonzero(group == g_id)
            j = i[int(np.argmin(d[i]))]
            q = (self.origin_m[0] + float(qx[j]) * res, self.origin_m[1] + float(qy[j]) * res)
            out.append((f"an obstacle at ({q[0]:.2f}, {q[1]:.2f})", float(d[j]), q))
        out.sort(key=lambda t: t[1])
        return out[:k]

    def describe(self, xy: Sequence[float], radius_m: float = 0.0) -> str:
        """Where a point stands relative to the obstacles, in metres and names, e.g. "(10.00, 2.10)
        is inside bed 'bed0'" or "(2.20, 1.00) is 0.30 m from the hall's south wall" (the nearest)."""
        x, y = float(xy[0]), float(xy[1])
        where = f"({x:.2f}, {y:.2f})"
        if not (math.isfinite(x) and math.isfinite(y)):
            return f"{where} is not a finite point"
        x0, y0, x1, y1 = self.bounds_m
        if not (x0 <= x <= x1 and y0 <= y <= y1):
            return f"{where} is outside the map ({x0:.2f}..{x1:.2f} x {y0:.2f}..{y1:.2f} m)"
        name, dist = self.nearest_obstacles((x, y), 1)[0]
        if dist <= 0.0:
            return f"{where} is inside {name}"
        if radius_m > 0.0 and dist < radius_m:
            return f"{where} is {dist:.2f} m from {name}, closer than the {radius_m:.2f} m it needs"
        return f"{where} is {dist:.2f} m from {name}"
