"""Occupancy grid and clearance map of a greenhouse (SPEC.md "The greenhouse").

The planners see the layout as a boolean grid (default 0.1 m cells) and a clearance map, the
Euclidean distance from each cell centre to the nearest obstacle, in metres. The hall boundary
counts as an obstacle. A cell is occupied when an obstacle polygon comes into its square by more
than ``OCCUPANCY_TOLERANCE_M`` (1 um, ours), so the grid is conservative up to that tolerance: a
free cell's square holds no obstacle deeper than it. The tolerance makes the grid independent of
rounding: an edge on a cell boundary (a bed edge at y = 2.1 m on a 0.1 m grid) occupies the cells
it bounds on its own side only, whether it was computed as 2.1000000000000001 or
2.0999999999999996, so the same geometry gives the same grid whichever way it was built.

Obstacles may carry names (``from_layout`` takes them from a layout's ``obstacles()``, e.g.
"bed 'bed0'"); :meth:`OccupancyGrid.describe` says in metres and names where a point stands
relative to them (the planners' error messages use it).

Clearance (ours): ``(EDT to the nearest occupied cell centre) - resolution / 2``, clipped at 0,
an estimate of the distance to the obstacle's edge that errs on the safe side by at most half a
cell. ``clearance_at`` interpolates it bilinearly at arbitrary world points.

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
from scipy import ndimage
from shapely.geometry.base import BaseGeometry

#: how far (m) an obstacle must come into a cell's square to occupy it (ours; see the module doc)
OCCUPANCY_TOLERANCE_M = 1e-6


class LayoutLike(Protocol):
    """What :meth:`OccupancyGrid.from_layout` needs of a layout (the env's ``Layout`` fits)."""

    @property
    def bounds_m(self) -> tuple[float, float, float, float]: ...

    def obstacle_polygons(self) -> list[BaseGeometry]: ...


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
        if self.occupied.ndim != 2 or self.occupied.dtype != bool:
            raise ValueError("OccupancyGrid.occupied must be a 2-D bool array")
        if not self.resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {self.resolution_m}")
        # The map border is a wall: pad with occupied cells before the distance transform.
        padded = np.pad(~self.occupied, 1, constant_values=False)
        edt = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
        clearance = np.maximum(edt * self.resolution_m - 0.5 * self.resolution_m, 0.0)
        clearance[self.occupied] = 0.0
        clearance.setflags(write=False)
        self.occupied.setflags(write=False)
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
        xmin, ymin, xmax, ymax = (float(b) for b in bounds_m)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"bounds_m must be (xmin, ymin, xmax, ymax) with max > min, got {bounds_m}")
        if not resolution_m > 0:
            raise ValueError(f"resolution_m must be > 0, got {resolution_m}")
        nx = int(np.ceil((xmax - xmin) / resolution_m - 1e-9))
        ny = int(np.ceil((ymax - ymin) / resolution_m - 1e-9))
        occupied = np.zeros((ny, nx), dtype=bool)
        polygons = list(polygons)
        if names is not None and len(names) != len(polygons):
            raise ValueError(f"from_polygons got {len(names)} names for {len(polygons)} polygons")
        named = tuple(
            (str(names[i]) if names is not None else f"obstacle {i}", g)
            for i, g in enumerate(polygons) if g is not None and not g.is_empty
        )
        geoms = [g for _, g in named]
        if geoms:
            # A cell is hit when the obstacle comes within half a cell (square buffer) of its centre,
            # by more than the tolerance (so a boundary on a cell edge decides nothing by rounding).
            union = shapely.unary_union(geoms).buffer(0.5 * resolution_m - OCCUPANCY_TOLERANCE_M,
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
        return cls(occupied=occupied, resolution_m=float(resolution_m), origin_m=(xmin, ymin),
                   named_obstacles=named)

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
        """Clearance (m) at world points ``xy`` (..., 2), bilinear; 0 outside the map."""
        xy = np.asarray(xy, dtype=float)
        ny, nx = self.clearance_m.shape
        fx = (xy[..., 0] - self.origin_m[0]) / self.resolution_m - 0.5
        fy = (xy[..., 1] - self.origin_m[1]) / self.resolution_m - 0.5
        outside = (fx < -0.5) | (fx > nx - 0.5) | (fy < -0.5) | (fy > ny - 0.5) | ~np.isfinite(fx + fy)
        fx = np.clip(np.nan_to_num(fx), 0.0, nx - 1.0)
        fy = np.clip(np.nan_to_num(fy), 0.0, ny - 1.0)
        x0 = np.minimum(fx.astype(np.intp), nx - 2) if nx > 1 else np.zeros_like(fx, dtype=np.intp)
        y0 = np.minimum(fy.astype(np.intp), ny - 2) if ny > 1 else np.zeros_like(fy, dtype=np.intp)
        tx = fx - x0
        ty = fy - y0
        c = self.clearance_m
        x1 = np.minimum(x0 + 1, nx - 1)
        y1 = np.minimum(y0 + 1, ny - 1)
        v = (
            c[y0, x0] * (1 - tx) * (1 - ty)
            + c[y0, x1] * tx * (1 - ty)
            + c[y1, x0] * (1 - tx) * ty
            + c[y1, x1] * tx * ty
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
        first; distance 0 for a point inside one."""
        p = shapely.Point(float(xy[0]), float(xy[1]))
        x0, y0, x1, y1 = self.bounds_m
        out = [(name, float(g.distance(p))) for name, g in self.named_obstacles]
        out += [("the hall's south wall", abs(p.y - y0)), ("the hall's north wall", abs(y1 - p.y)),
                ("the hall's west wall", abs(p.x - x0)), ("the hall's east wall", abs(x1 - p.x))]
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
