"""The greenhouse as data: hall, crop beds, aisles, headlands, pillars, static clutter, depot.

World frame: x along the crop beds, y across them, origin at the hall's lower-left corner.
A layout is plain, frozen data; :func:`build_layout` makes one from parameters and
:func:`default_house` is SPEC.md's default (5 beds 24 m x 1.0 m, 1.6 m aisles, 4 m headlands,
a pillar row in each headland; 32 m x 14.6 m). Every layout is validated on construction and a
bad one raises :class:`LayoutError` listing every problem found.

Pillar placement (ours): one pillar per bed in each headland, on the bed's centre line, 0.5 m
from the end wall, where it blocks no aisle and stays outside what a headland U-turn sweeps.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry import box as _box

#: Narrowest aisle we accept, as a margin beyond the cart's width (ours).
DEFAULT_MIN_AISLE_MARGIN_M = 0.3


class LayoutError(ValueError):
    """A layout that cannot be simulated; the message lists every problem found."""

    def __init__(self, problems: Sequence[str], where: str = "layout") -> None:
        self.problems = list(problems)
        super().__init__(f"invalid {where}:\n  - " + "\n  - ".join(self.problems))


@dataclass(frozen=True)
class Box:
    """An oriented rectangle: centre, extent along its heading (length) and across it (width)."""

    x_m: float
    y_m: float
    length_m: float
    width_m: float
    heading_rad: float = 0.0
    name: str = ""

    def polygon(self) -> Polygon:
        return Polygon(self.corners())

    def corners(self) -> list[tuple[float, float]]:
        """The four corners, counter-clockwise (computed directly: a shapely polygon per call cost
        most of a reset)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        hl, hw = 0.5 * self.length_m, 0.5 * self.width_m
        pts = [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]
        return [(self.x_m + c * px - s * py, self.y_m + s * px + c * py) for px, py in pts]


@dataclass(frozen=True)
class Aisle:
    """A drivable lane between (or beside) beds: its centre line runs along x at ``y_m``."""

    y_m: float
    x_start_m: float
    x_end_m: float
    width_m: float

    @property
    def centreline(self) -> tuple[tuple[float, float], tuple[float, float]]:
        return ((self.x_start_m, self.y_m), (self.x_end_m, self.y_m))


@dataclass(frozen=True)
class Layout:
    """A validated greenhouse. Obstacles: beds (crops), pillars, clutter and the hall walls."""

    hall_length_m: float
    hall_width_m: float
    beds: tuple[Box, ...]
    aisles: tuple[Aisle, ...]
    pillars: tuple[Box, ...] = ()
    clutter: tuple[Box, ...] = ()
    depot: Box = field(default_factory=lambda: Box(2.0, 0.8, 1.6, 1.2, name="depot"))
    headland_width_m: float = 4.0
    min_aisle_width_m: float = 0.85 + DEFAULT_MIN_AISLE_MARGIN_M

    def __post_init__(self) -> None:
        problems = self.problems()
        if problems:
            raise LayoutError(problems)

    # ------------------------------------------------------------------ queries
    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        return (0.0, 0.0, self.hall_length_m, self.hall_width_m)

    def hall_polygon(self) -> Polygon:
        return _box(0.0, 0.0, self.hall_length_m, self.hall_width_m)

    def obstacles(self) -> list[tuple[str, Box]]:
        """Every static obstacle with its class: ``"bed"``, ``"pillar"`` or ``"clutter"``."""
        return (
            [("bed", b) for b in self.beds]
            + [("pillar", p) for p in self.pillars]
            + [("clutter", c) for c in self.clutter]
        )

    def obstacle_polygons(self) -> list[Polygon]:
        """Shapely polygons of beds, pillars and clutter (walls are the hall boundary)."""
        return [b.polygon() for _, b in self.obstacles()]

    def wall_segments(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        L, W = self.hall_length_m, self.hall_width_m
        return [((0, 0), (L, 0)), ((L, 0), (L, W)), ((L, W), (0, W)), ((0, W), (0, 0))]

    def aisle_centrelines(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """One ((x0, y), (x1, y)) pair per aisle, ordered by y."""
        return [a.centreline for a in self.aisles]

    def free_space(self) -> Polygon:
        """The drivable region: the hall minus every obstacle."""
        return self.hall_polygon().difference(shapely.unary_union(self.obstacle_polygons()))

    def point_problem(self, x_m: float, y_m: float, radius_m: float = 0.0) -> str | None:
        """Why a disc at (x, y) does not fit in free space, or None when it does."""
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            return f"position ({x_m}, {y_m}) is not finite"
        p = shapely.Point(x_m, y_m)
        disc = p.buffer(radius_m) if radius_m > 0 else p
        if not self.hall_polygon().contains(disc):
            return f"({x_m:.2f}, {y_m:.2f}) is outside the hall (0..{self.hall_length_m} x 0..{self.hall_width_m} m)"
        for kind, b in self.obstacles():
            if b.polygon().intersects(disc):
                return f"({x_m:.2f}, {y_m:.2f}) is inside {kind} '{b.name}'"
        return None

    def segment_problem(self, p0: Sequence[float], p1: Sequence[float], radius_m: float = 0.0) -> str | None:
        """Why a straight move from p0 to p1 (swept disc) hits an obstacle or a wall, or None."""
        line = LineString([tuple(p0), tuple(p1)])
        swept = line.buffer(radius_m) if radius_m > 0 else line
        if not self.hall_polygon().contains(swept):
            return f"segment {tuple(p0)} -> {tuple(p1)} leaves the hall"
        for kind, b in self.obstacles():
            if b.polygon().intersects(swept):
                return f"segment {tuple(p0)} -> {tuple(p1)} passes through {kind} '{b.name}'"
        return None

    # ------------------------------------------------------------------ validation
    def problems(self) -> list[str]:
        """Every reason this layout is invalid (empty when it is valid)."""
        out: list[str] = []
        if not (self.hall_length_m > 0 and self.hall_width_m > 0):
            return [f"hall size must be positive, got {self.hall_length_m} x {self.hall_width_m} m"]
        hall = self.hall_polygon()
        named = self.obstacles()
        for kind, b in named:
            if not (b.length_m > 0 and b.width_m > 0):
                out.append(f"{kind} '{b.name}' has a non-positive size {b.length_m} x {b.width_m} m")
                continue
            if not hall.contains(b.polygon()):
                out.append(f"{kind} '{b.name}' at ({b.x_m}, {b.y_m}) is not inside the hall")
        polys = [(k, b, b.polygon()) for k, b in named if b.length_m > 0 and b.width_m > 0]
        tree = shapely.STRtree([p for _, _, p in polys])
        for i, j in zip(*tree.query([p for _, _, p in polys], predicate="intersects"), strict=True):
            if i < j and polys[i][2].intersection(polys[j][2]).area > 1e-9:
                out.append(f"{polys[i][0]} '{polys[i][1].name}' overlaps {polys[j][0]} '{polys[j][1].name}'")
        depot = self.depot.polygon()
        if not hall.contains(depot):
            out.append(f"depot at ({self.depot.x_m}, {self.depot.y_m}) is not inside the hall")
        for k, b, p in polys:
            if p.intersection(depot).area > 1e-9:
                out.append(f"depot at ({self.depot.x_m}, {self.depot.y_m}) is inside {k} '{b.name}'")
        for a in self.aisles:
            if a.width_m < self.min_aisle_width_m:
                out.append(
                    f"aisle at y={a.y_m:.2f} m is {a.width_m:.2f} m wide, narrower than the "
                    f"{self.min_aisle_width_m:.2f} m a cart needs"
                )
        return out


# ---------------------------------------------------------------------- builders
def build_layout(
    n_beds: int = 5,
    bed_length_m: float = 24.0,
    bed_width_m: float = 1.0,
    aisle_width_m: float = 1.6,
    headland_width_m: float = 4.0,
    pillars: bool = True,
    pillar_size_m: float = 0.3,
    pillar_offset_m: float | None = None,
    clutter: Iterable[Box] = (),
    depot: Box | None = None,
    min_aisle_width_m: float = 0.85 + DEFAULT_MIN_AISLE_MARGIN_M,
) -> Layout:
    """A regular greenhouse: ``n_beds`` beds along x with an aisle between and beside them.

    Aisles are numbered 0..n_beds from y = 0 up; bed i lies between aisles i and i+1.
    ``pillar_offset_m``: distance from a bed's end to its headland pillar (default: the pillar
    stands 0.5 m from the end wall).
    """
    problems = []
    if n_beds < 1:
        problems.append(f"n_beds must be >= 1, got {n_beds}")
    for name, v in (
        ("bed_length_m", bed_length_m),
        ("bed_width_m", bed_width_m),
        ("aisle_width_m", aisle_width_m),
        ("headland_width_m", headland_width_m),
    ):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            problems.append(f"{name} must be a positive number, got {v!r}")
    if problems:
        raise LayoutError(problems, "layout parameters")
    hall_length = round(bed_length_m + 2 * headland_width_m, 9)
    hall_width = round(n_beds * bed_width_m + (n_beds + 1) * aisle_width_m, 9)
    x0, x1 = headland_width_m, headland_width_m + bed_length_m
    if pillar_offset_m is None:
        pillar_offset_m = headland_width_m - 0.5
    beds, aisles, pil = [], [], []
    for i in range(n_beds + 1):
        aisles.append(Aisle(round(aisle_width_m * (i + 0.5) + bed_width_m * i, 9), x0, x1, aisle_width_m))
    for i in range(n_beds):
        yc = round(aisle_width_m * (i + 1) + bed_width_m * (i + 0.5), 9)
        beds.append(Box(0.5 * (x0 + x1), yc, bed_length_m, bed_width_m, name=f"bed{i}"))
        if pillars:
            for side, px in (("w", x0 - pillar_offset_m), ("e", x1 + pillar_offset_m)):
                pil.append(Box(px, yc, pillar_size_m, pillar_size_m, name=f"pillar_{side}{i}"))
    if depot is None:
        depot = Box(0.5 * headland_width_m, aisles[0].y_m, 1.6, min(1.2, aisle_width_m), name="depot")
    return Layout(
        hall_length_m=hall_length,
        hall_width_m=hall_width,
        beds=tuple(beds),
        aisles=tuple(aisles),
        pillars=tuple(pil),
        clutter=tuple(clutter),
        depot=depot,
        headland_width_m=headland_width_m,
        min_aisle_width_m=min_aisle_width_m,
    )


def default_house() -> Layout:
    """SPEC.md's default greenhouse: 5 beds 24 m x 1.0 m, 1.6 m aisles, 4 m headlands, pillars."""
    return build_layout()
