"""The greenhouse as data: hall, crop beds, aisles, headlands, pillars, walls, clutter, depot.

World frame: origin at the hall's lower-left corner, the hall spans ``0..hall_length_m`` in x and
``0..hall_width_m`` in y. The beds run along x (SPEC.md's default house) or along y (a house turned
90 degrees): each :class:`Aisle` says which (``axis``). A layout is plain, frozen data;
:func:`build_layout` makes a regular one from parameters (``beds_along="y"`` for a turned one),
:func:`default_house` is SPEC.md's default (5 beds 24 m x 1.0 m, 1.6 m aisles, 4 m headlands,
a pillar row in each headland; 32 m x 14.6 m) and :func:`greenspray_env.procedural.generate_layout`
draws random ones. Every layout is validated on construction and a bad one raises
:class:`LayoutError` listing every problem found. Validation tolerates float noise of up to
:data:`TOLERANCE_M` (a bed flush with the wall at 14.600000000000001 m in a 14.6 m hall is inside).

Pillar placement (ours): one pillar per bed in each headland, on the bed's centre line, 0.5 m
from the end wall, where it blocks no aisle and stays outside what a headland U-turn sweeps.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import LineString, Polygon
from shapely.geometry import box as _box

from greenspray_env.limits import LIMITS
from greenspray_env.validation import _plain

#: Narrowest aisle we accept, as a margin beyond the cart's width (ours).
DEFAULT_MIN_AISLE_MARGIN_M = 0.3
#: Float noise a containment or overlap test forgives (1 um: far below anything physical).
TOLERANCE_M = 1e-6
AXES = ("x", "y")


class LayoutError(ValueError):
    """A layout that cannot be simulated; the message lists every problem found."""

    def __init__(self, problems: Sequence[str], where: str = "layout") -> None:
        self.problems = list(problems)
        self.where = where
        super().__init__(f"invalid {where}:\n  - " + "\n  - ".join(self.problems))

    def __reduce__(self):  # picklable: a worker process (a vector env's, a sweep's) hands it back
        return (type(self), (self.problems, self.where))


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
        return self._polygon

    @cached_property
    def _polygon(self) -> Polygon:  # made once: a box is frozen, a shapely geometry immutable
        return Polygon(self.corners())

    def corners(self) -> list[tuple[float, float]]:
        """The four corners, counter-clockwise (computed directly: a shapely polygon per call cost
        most of a reset)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        hl, hw = 0.5 * self.length_m, 0.5 * self.width_m
        pts = [(-hl, -hw), (hl, -hw), (hl, hw), (-hl, hw)]
        return [(self.x_m + c * px - s * py, self.y_m + s * px + c * py) for px, py in pts]

    @cached_property
    def bbox(self) -> tuple[float, float, float, float]:
        """(minx, miny, maxx, maxy) of :meth:`corners` (computed once: a box is frozen)."""
        xs, ys = zip(*self.corners(), strict=True)
        return (min(xs), min(ys), max(xs), max(ys))

    def may_touch(self, bounds: Sequence[float]) -> bool:
        """Whether the box's bounding box meets ``bounds`` (minx, miny, maxx, maxy), edges included:
        where it does not, the box and any geometry within ``bounds`` do not intersect (a test
        without shapely, before the exact one)."""
        x0, y0, x1, y1 = self.bbox
        return x0 <= bounds[2] and bounds[0] <= x1 and y0 <= bounds[3] and bounds[1] <= y1


@dataclass(frozen=True)
class Aisle:
    """A drivable lane between (or beside) beds.

    Its centre line runs along ``axis`` ("x": beds along x, the default house; "y": a house turned
    90 degrees) at the across coordinate ``centre_m`` (y for an x aisle, x for a y aisle), from the
    along coordinate ``start_m`` to ``end_m`` (the bed ends). ``Aisle(y, x0, x1, w)`` is the
    along-x aisle it always was; ``y_m``, ``x_start_m`` and ``x_end_m`` name its fields for it.
    """

    centre_m: float
    start_m: float
    end_m: float
    width_m: float
    axis: str = "x"

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise LayoutError([f"aisle axis must be 'x' or 'y', got {self.axis!r}"], "aisle")

    @property
    def centreline(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((x0, y0), (x1, y1)) from ``start_m`` to ``end_m``."""
        return (self.point(self.start_m), self.point(self.end_m))

    @property
    def length_m(self) -> float:
        return abs(self.end_m - self.start_m)

    def point(self, along_m: float, across_m: float = 0.0) -> tuple[float, float]:
        """World (x, y) at an along coordinate, ``across_m`` off the centre line (+: +y or +x)."""
        if self.axis == "x":
            return (along_m, self.centre_m + across_m)
        return (self.centre_m + across_m, along_m)

    def local(self, x, y):
        """(along, across) coordinates of world points: the inverse of :meth:`point`."""
        if self.axis == "x":
            return x, y - self.centre_m
        return y, x - self.centre_m

    def contains(self, x, y):
        """Whether world points lie in the aisle (between its ends, within half its width)."""
        along, across = self.local(np.asarray(x, float), np.asarray(y, float))
        lo, hi = min(self.start_m, self.end_m), max(self.start_m, self.end_m)
        return (np.abs(across) < 0.5 * self.width_m) & (along >= lo) & (along <= hi)

    def _x_only(self, what: str) -> float:
        if self.axis != "x":
            raise AttributeError(
                f"Aisle.{what} names a field of an aisle along x; this one runs along y "
                "(use centre_m, start_m, end_m or centreline)"
            )
        return {"y_m": self.centre_m, "x_start_m": self.start_m, "x_end_m": self.end_m}[what]

    @property
    def y_m(self) -> float:
        return self._x_only("y_m")

    @property
    def x_start_m(self) -> float:
        return self._x_only("x_start_m")

    @property
    def x_end_m(self) -> float:
        return self._x_only("x_end_m")


@dataclass(frozen=True)
class Place:
    """A named place scenario templates can use: a point (``kind="point"``, one point) or a
    straight stretch (``kind="stretch"``, two points) the cart can drive, with ``width_m`` of
    clear width around it. Heading: of the stretch (first to second point), or of the way into
    the aisle for an aisle mouth."""

    name: str
    kind: str
    points: tuple[tuple[float, float], ...]
    heading_rad: float = 0.0
    width_m: float = 0.0


@dataclass(frozen=True)
class Layout:
    """A validated greenhouse. Obstacles: beds (crops), pillars, clutter, partition walls (``walls``,
    boxes of obstacle class ``"wall"``) and the hall walls. ``hall_length_m`` is the hall's extent
    along x, ``hall_width_m`` along y (whichever way the beds run). ``places``: named points and
    stretches (:class:`Place`; the generator names aisle mouths and headland stretches)."""

    hall_length_m: float
    hall_width_m: float
    beds: tuple[Box, ...]
    aisles: tuple[Aisle, ...]
    pillars: tuple[Box, ...] = ()
    clutter: tuple[Box, ...] = ()
    depot: Box = field(default_factory=lambda: Box(2.0, 0.8, 1.6, 1.2, name="depot"))
    headland_width_m: float = 4.0
    min_aisle_width_m: float = 0.85 + DEFAULT_MIN_AISLE_MARGIN_M
    walls: tuple[Box, ...] = ()
    places: tuple[Place, ...] = ()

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

    def in_hall(self, geom) -> bool:
        """Whether a shapely geometry lies inside the hall, forgiving :data:`TOLERANCE_M` of noise.

        Decided from the geometry's bounds where they settle it (a geometry within the open box is
        contained; one reaching beyond the closed box is not), else by shapely's ``contains`` (a
        geometry touching the box's edge, an empty one): the same answer, without a polygon per call."""
        e = TOLERANCE_M
        lo_x, lo_y, hi_x, hi_y = -e, -e, self.hall_length_m + e, self.hall_width_m + e
        x0, y0, x1, y1 = geom.bounds
        if lo_x < x0 and lo_y < y0 and x1 < hi_x and y1 < hi_y:
            return True
        if x0 < lo_x or y0 < lo_y or x1 > hi_x or y1 > hi_y:
            return False
        return _box(lo_x, lo_y, hi_x, hi_y).contains(geom)

    def depot_pose(self) -> tuple[float, float, float]:
        """Where a cart parks at the depot: its rear axle at the depot's centre, facing along the
        depot's long side (+x for the default house's 1.6 m x 1.2 m depot)."""
        d = self.depot
        h = d.heading_rad if d.length_m >= d.width_m else d.heading_rad + 0.5 * math.pi
        return (d.x_m, d.y_m, h)

    @property
    def beds_along(self) -> str:
        """``"x"`` or ``"y"``: the way the beds (and aisles) run."""
        return self.aisles[0].axis if self.aisles else "x"

    def place(self, name: str) -> Place:
        """The named :class:`Place`; a ``KeyError`` lists the names there are."""
        for p in self.places:
            if p.name == name:
                return p
        raise KeyError(f"no place {name!r} in this layout; places: {', '.join(p.name for p in self.places) or 'none'}")

    def obstacles(self) -> list[tuple[str, Box]]:
        """Every static obstacle with its class: ``"bed"``, ``"pillar"``, ``"clutter"`` or ``"wall"``
        (partition walls; the hall's own walls are :meth:`wall_segments`)."""
        return (
            [("bed", b) for b in self.beds]
            + [("pillar", p) for p in self.pillars]
            + [("clutter", c) for c in self.clutter]
            + [("wall", w) for w in self.walls]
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
        if not self.in_hall(disc):
            return f"({x_m:.2f}, {y_m:.2f}) is outside the hall (0..{self.hall_length_m} x 0..{self.hall_width_m} m)"
        bounds = disc.bounds
        for kind, b in self.obstacles():
            if b.may_touch(bounds) and b.polygon().intersects(disc):
                return f"({x_m:.2f}, {y_m:.2f}) is inside {kind} '{b.name}'"
        return None

    def segment_problem(self, p0: Sequence[float], p1: Sequence[float], radius_m: float = 0.0) -> str | None:
        """Why a straight move from p0 to p1 (swept disc) hits an obstacle or a wall, or None."""
        line = LineString([tuple(p0), tuple(p1)])
        swept = line.buffer(radius_m) if radius_m > 0 else line
        if not self.in_hall(swept):
            return f"segment {tuple(p0)} -> {tuple(p1)} leaves the hall"
        bounds = swept.bounds
        for kind, b in self.obstacles():
            if b.may_touch(bounds) and b.polygon().intersects(swept):
                return f"segment {tuple(p0)} -> {tuple(p1)} passes through {kind} '{b.name}'"
        return None

    # ------------------------------------------------------------------ validation
    def problems(self) -> list[str]:
        """Every reason this layout is invalid (empty when it is valid)."""
        out: list[str] = []
        if not (self.hall_length_m > 0 and self.hall_width_m > 0
                and math.isfinite(self.hall_length_m) and math.isfinite(self.hall_width_m)):
            return [f"hall size must be positive and finite, got {self.hall_length_m} x {self.hall_width_m} m"]
        named = self._finite_obstacles(out)
        if any(p.startswith("depot ") for p in out):
            return out
        for kind, b in named:
            if not (b.length_m > 0 and b.width_m > 0):
                out.append(f"{kind} '{b.name}' has a non-positive size {b.length_m} x {b.width_m} m")
                continue
            if not self.in_hall(b.polygon()):
                out.append(f"{kind} '{b.name}' at ({b.x_m}, {b.y_m}) is not inside the hall")
        polys = [(k, b, b.polygon()) for k, b in named if b.length_m > 0 and b.width_m > 0]
        tree = shapely.STRtree([p for _, _, p in polys])
        hits = tree.query([p for _, _, p in polys], predicate="intersects") if polys else ((), ())  # a hall, no boxes
        for i, j in zip(*hits, strict=True):
            if i < j and polys[i][2].intersection(polys[j][2]).area > TOLERANCE_M * 1e-3:
                out.append(f"{polys[i][0]} '{polys[i][1].name}' overlaps {polys[j][0]} '{polys[j][1].name}'")
        depot = self.depot.polygon()
        if not self.in_hall(depot):
            out.append(f"depot at ({self.depot.x_m}, {self.depot.y_m}) is not inside the hall")
        for k, b, p in polys:
            if p.intersection(depot).area > TOLERANCE_M * 1e-3:
                out.append(f"depot at ({self.depot.x_m}, {self.depot.y_m}) is inside {k} '{b.name}'")
        across = "y" if self.beds_along == "x" else "x"
        for a in self._finite_aisles(out):
            if a.axis != self.beds_along:
                out.append(f"aisles run along both x and y (aisle at {across}={a.centre_m:.2f} m runs along {a.axis})")
            elif a.width_m < self.min_aisle_width_m - TOLERANCE_M:
                out.append(
                    f"aisle at {across}={a.centre_m:.2f} m is {a.width_m:.2f} m wide, narrower than the "
                    f"{self.min_aisle_width_m:.2f} m a cart needs"
                )
        names = [p.name for p in self.places]
        for n in sorted({n for n in names if names.count(n) > 1}):
            out.append(f"place name {n!r} is used more than once")
        return out

    def _finite_obstacles(self, out: list[str]) -> list[tuple[str, Box]]:
        """The obstacles whose numbers are all finite (NaN corners make no polygon: shapely's GEOS
        error); a problem in ``out`` for each other one, and for a depot with a non-finite number."""
        named = []
        for kind, b in [*self.obstacles(), ("depot", self.depot)]:
            bad = _non_finite(b, ("x_m", "y_m", "length_m", "width_m", "heading_rad"))
            if bad:
                out.append(f"{kind} '{b.name}' has a non-finite {bad}")
            elif kind != "depot":
                named.append((kind, b))
        return named

    def _finite_aisles(self, out: list[str]) -> list[Aisle]:
        good = []
        for a in self.aisles:
            bad = _non_finite(a, ("centre_m", "start_m", "end_m", "width_m"))
            if bad:
                out.append(f"aisle at {a.centre_m} has a non-finite {bad}")
            else:
                good.append(a)
        return good

    def transposed(self) -> Layout:
        """The same house with x and y swapped (beds along x become beds along y): a house turned
        90 degrees and mirrored, so aisle i keeps its number and its distance from the origin."""
        return Layout(
            hall_length_m=self.hall_width_m,
            hall_width_m=self.hall_length_m,
            beds=tuple(_transpose_box(b) for b in self.beds),
            aisles=tuple(replace(a, axis="y" if a.axis == "x" else "x") for a in self.aisles),
            pillars=tuple(_transpose_box(b) for b in self.pillars),
            clutter=tuple(_transpose_box(b) for b in self.clutter),
            depot=_transpose_box(self.depot),
            headland_width_m=self.headland_width_m,
            min_aisle_width_m=self.min_aisle_width_m,
            walls=tuple(_transpose_box(b) for b in self.walls),
            places=tuple(
                replace(p, points=tuple((y, x) for x, y in p.points), heading_rad=_transpose_heading(p.heading_rad))
                for p in self.places
            ),
        )


def _non_finite(obj, names: Sequence[str]) -> str:
    """``"x_m = nan"`` for the first of ``names`` that is not a finite number, else ``""``."""
    for n in names:
        v = getattr(obj, n)
        try:
            if math.isfinite(v):
                continue
        except TypeError:
            pass
        return f"{n} = {v!r}"
    return ""


def _transpose_heading(h: float) -> float:
    return (0.5 * math.pi - h + math.pi) % (2 * math.pi) - math.pi


def _transpose_box(b: Box) -> Box:
    """A box mirrored across the line y = x (axis-aligned boxes stay exactly axis-aligned)."""
    if b.heading_rad == 0.0:
        return Box(b.y_m, b.x_m, b.width_m, b.length_m, 0.0, b.name)
    return Box(b.y_m, b.x_m, b.length_m, b.width_m, _transpose_heading(b.heading_rad), b.name)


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
    beds_along: str = "x",
) -> Layout:
    """A regular greenhouse: ``n_beds`` beds along x with an aisle between and beside them.

    Aisles are numbered 0..n_beds from y = 0 up; bed i lies between aisles i and i+1.
    ``pillar_offset_m``: distance from a bed's end to its headland pillar (default: the pillar
    stands 0.5 m from the end wall). ``beds_along="y"``: the same house with x and y swapped
    (:meth:`Layout.transposed`; ``clutter`` and ``depot`` are then given in the turned house's frame).
    """
    if beds_along not in AXES:
        raise LayoutError([f"beds_along must be 'x' or 'y', got {beds_along!r}"], "layout parameters")
    # numpy scalars (np.int64(5), np.float32(1.2)) as the Python numbers they equal
    n_beds, bed_length_m, bed_width_m, aisle_width_m, headland_width_m, pillar_size_m, pillar_offset_m, \
        min_aisle_width_m = map(_plain, (n_beds, bed_length_m, bed_width_m, aisle_width_m, headland_width_m,
                                         pillar_size_m, pillar_offset_m, min_aisle_width_m))
    if beds_along == "y":
        turned = tuple(clutter)  # given in the turned house's frame
        plain = build_layout(
            n_beds, bed_length_m, bed_width_m, aisle_width_m, headland_width_m, pillars, pillar_size_m,
            pillar_offset_m, (), None if depot is None else _transpose_box(depot), min_aisle_width_m,
        ).transposed()
        return replace(plain, clutter=turned) if turned else plain
    problems = _parameter_problems(
        n_beds, bed_length_m, bed_width_m, aisle_width_m, headland_width_m, pillar_size_m, pillar_offset_m
    )
    clutter = tuple(clutter)
    if len(clutter) > LIMITS.max_clutter:
        problems.append(f"clutter has {len(clutter)} boxes, at most {LIMITS.max_clutter} (greenspray_env.limits)")
    if problems:
        raise LayoutError(problems, "layout parameters")
    hall_length = round(bed_length_m + 2 * headland_width_m, 9)
    hall_width = round(n_beds * bed_width_m + (n_beds + 1) * aisle_width_m, 9)
    if max(hall_length, hall_width) > LIMITS.max_hall_side_m:
        raise LayoutError(
            [
                f"the hall would be {hall_length:g} m x {hall_width:g} m (bed_length_m + 2 headland_width_m by "
                f"n_beds bed_width_m + (n_beds + 1) aisle_width_m); at most {LIMITS.max_hall_side_m:g} m a side "
                "(greenspray_env.limits)"
            ],
            "layout parameters",
        )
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


def _parameter_problems(n_beds, bed_length_m, bed_width_m, aisle_width_m, headland_width_m, pillar_size_m,
                        pillar_offset_m) -> list[str]:
    """:func:`build_layout`'s arguments against :data:`greenspray_env.limits.LIMITS`."""
    problems = []
    if isinstance(n_beds, bool) or not isinstance(n_beds, int) or not 1 <= n_beds <= LIMITS.max_beds:
        problems.append(f"n_beds must be a whole number in 1..{LIMITS.max_beds}, got {n_beds!r}")
    lo, hi = LIMITS.min_size_m, LIMITS.max_hall_side_m
    sizes = [
        ("bed_length_m", bed_length_m),
        ("bed_width_m", bed_width_m),
        ("aisle_width_m", aisle_width_m),
        ("headland_width_m", headland_width_m),
        ("pillar_size_m", pillar_size_m),
    ]
    for name, v in sizes + ([("pillar_offset_m", pillar_offset_m)] if pillar_offset_m is not None else []):
        low = 0.0 if name == "pillar_offset_m" else lo
        if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) and low <= v <= hi):
            problems.append(f"{name} must be a number of metres in {low:g}..{hi:g}, got {v!r}")
    return problems


def default_house() -> Layout:
    """SPEC.md's default greenhouse: 5 beds 24 m x 1.0 m, 1.6 m aisles, 4 m headlands, pillars."""
    return build_layout()
