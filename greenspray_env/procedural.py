"""Procedural greenhouses: ``generate_layout(seed, spec) -> Layout``, a pure function of (seed, spec).

A :class:`LayoutSpec` is a frozen set of ranges and probabilities (defaults give real-looking
houses, ours); :func:`generate_layout` draws one house from ``numpy.random.default_rng(seed)``:

1. the bed count, bed width and each aisle's own width (a few "wide" aisles from their own range),
   until the house's width falls in ``hall_width_m``; the hall's length and the headland at each
   end (the far one possibly none: dead-end aisles, beds touching the wall), the beds filling the
   rest; with ``partition_probability`` one bed is replaced by a partition wall that runs the hall's
   length, with a door in each headland;
2. pillar rows along the end walls of each headland (aligned with the beds or at a drawn spacing),
   a blocked headland stretch (pallets from the bed ends to the wall), clutter boxes (trays,
   trolleys, crates) against the end walls and beside aisle mouths, the depot in front of aisle 0;
3. the houses is turned 90 degrees (beds along y) with ``beds_along_y_probability``;
4. named places (:class:`~greenspray_env.layout.Place`): ``depot``, ``aisle<i>.entry`` /
   ``aisle<i>.exit`` (the ends of each aisle's centre line on the depot's side and the far side;
   kind ``"dead_end"`` for a closed end) and ``headland.<near|far>.<k>`` (straight stretches of each
   headland the cart can drive, with their clear width);
5. validation: the layout's own checks, then :func:`greenspray_env.reachability.check_reachability`
   (the cart's footprint fits at the depot; a collision-free route at the turning radius from the
   depot to every aisle's far end). A draw that fails is drawn again from the same generator, so
   the result stays a pure function of (seed, spec); after ``max_attempts`` failures, or when the
   spec's ranges cannot be met at all, :class:`LayoutSpecError` names the range at fault (for failed
   draws: the cause most of them failed on, with its first problem).

Drawn widths rarely sum into a narrow ``hall_width_m`` (a single value, ``(20.0, 20.0)``, never): where
``max_attempts`` draws found no house and some failed on the width, a second pass of ``max_attempts``
draws from ``default_rng([seed, 1])`` draws the house's width in the range and moves the aisles'
widths within their ranges until they sum to it. A house the first pass draws is never affected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from greenspray_env.cart import CartConfig
from greenspray_env.layout import Aisle, Box, Layout, LayoutError, Place
from greenspray_env.limits import LIMITS
from greenspray_env.reachability import check_reachability
from greenspray_env.validation import _plain

Range = tuple[float, float]
IntRange = tuple[int, int]
#: the cart's width plus this is the narrowest aisle a spec may ask for (the issue's floor)
MIN_AISLE_MARGIN_M = 0.15
#: the reachability search's budget per draw (a draw it cannot settle within it is redrawn)
MAX_EXPANSIONS = 30_000
MAX_ATTEMPTS = 1_000  # ours: layouts drawn before a spec is called infeasible (60 by default)
#: the gap the generator keeps between a pillar or clutter box and the boxes it must keep clear of; a
#: pillar row's spacing must exceed the largest pillar by at least this (pillars in a row are not
#: otherwise kept apart: closer, they overlap and every draw fails)
CLEAR_PAD_M = 0.05
#: at most this many pillars in a row (as many as aligned pillars can be: one per bed, LIMITS.max_beds)
MAX_PILLARS_PER_ROW = 700


class LayoutSpecError(ValueError):
    """A :class:`LayoutSpec` that cannot be met; ``fields`` names the spec fields at fault."""

    def __init__(self, problems: list[str], fields_: list[str]) -> None:
        self.problems = list(problems)
        self.fields = list(fields_)
        super().__init__("impossible LayoutSpec:\n  - " + "\n  - ".join(self.problems))

    def __reduce__(self):  # picklable: a worker process (a vector env's, a sweep's) hands it back
        return (type(self), (self.problems, self.fields))


@dataclass(frozen=True)
class LayoutSpec:
    """Ranges ``(low, high)`` (drawn uniformly) and probabilities of :func:`generate_layout` (all ours).

    "Along" is the beds' direction, "across" the other; lengths in metres. Every range is a pair,
    also for one value (``n_beds=(5, 5)``). ``n_beds`` counts the beds drawn: where a partition wall
    is drawn (``partition_probability``, houses of 3 beds or more) it takes the place of one interior
    bed, so that house has ``n - 1`` beds (``n_beds=(12, 14)`` gives 11 to 14).
    """

    hall_length_m: Range = (26.0, 60.0)  # along the beds, wall to wall
    hall_width_m: Range = (10.0, 30.0)  # across the beds
    n_beds: IntRange = (3, 10)
    bed_width_m: Range = (0.8, 1.6)
    min_bed_length_m: float = 18.0  # the aisle scenarios need about this much aisle
    aisle_width_m: Range = (1.0, 1.9)  # each interior aisle drawn on its own
    #: the two aisles along the side walls: a cart turning into one sweeps its outer corner toward
    #: the wall, so below about 1.45 m it cannot turn in at its 1.13 m radius
    side_aisle_width_m: Range = (1.5, 2.0)
    wide_aisles: IntRange = (1, 2)  # how many aisles are drawn from wide_aisle_width_m instead
    wide_aisle_width_m: Range = (2.4, 3.4)
    headland_width_m: Range = (3.4, 5.0)  # each end that has one
    dead_end_probability: float = 0.2  # no headland at the far end: dead-end aisles
    beds_along_y_probability: float = 0.5
    pillar_row_probability: float = 0.7  # per headland
    pillars_aligned_probability: float = 0.5  # on the beds' centre lines, else at a drawn spacing
    pillar_size_m: Range = (0.2, 0.4)
    pillar_spacing_m: Range = (2.5, 5.0)
    pillar_wall_offset_m: Range = (0.35, 0.6)  # pillar centre to the end wall
    partition_probability: float = 0.25
    partition_thickness_m: float = 0.15
    partition_door_m: Range = (2.6, 3.6)  # the door in each headland, from the bed ends toward the wall
    blocked_headland_probability: float = 0.25
    headland_clutter: IntRange = (0, 3)  # boxes against the end walls, per headland
    mouth_clutter_probability: float = 0.15  # per aisle mouth: a crate beside it
    clutter_size_m: Range = (0.4, 1.2)
    cart: CartConfig = field(default_factory=CartConfig)
    max_attempts: int = 60

    def __post_init__(self) -> None:
        for f in fields(self):  # numpy scalars (np.int64(4), np.float32(1.2)) as the Python numbers they equal
            v = getattr(self, f.name)
            if isinstance(v, tuple) and any(isinstance(x, np.integer | np.floating) for x in v):
                object.__setattr__(self, f.name, tuple(_plain(x) for x in v))
            elif isinstance(v, np.integer | np.floating):
                object.__setattr__(self, f.name, _plain(v))
        problems, bad = self._range_problems()
        if not problems:
            problems2, bad2 = self._feasibility_problems()
            problems += problems2
            bad += bad2
        if problems:
            raise LayoutSpecError(problems, bad)

    def _range_problems(self) -> tuple[list[str], list[str]]:
        problems, bad = [], []
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.endswith("_probability"):
                if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
                    problems.append(f"{f.name} = {v!r} must be a probability in [0, 1]")
                    bad.append(f.name)
            elif isinstance(f.default, tuple):  # a range field (whatever was given for it)
                ints = f.name in ("n_beds", "wide_aisles", "headland_clutter")
                ok = (
                    isinstance(v, tuple)
                    and len(v) == 2
                    and all(not isinstance(x, bool) and (isinstance(x, int) if ints else isinstance(x, int | float))
                            for x in v)
                    and all(math.isfinite(x) and x >= 0 for x in v)
                    and v[0] <= v[1]
                )
                if not ok:
                    kind = "whole numbers" if ints else "finite numbers"
                    hint = (f"; for exactly {v!r} give ({v!r}, {v!r}) ([{v!r}, {v!r}] in a scenario file)"
                            if isinstance(v, int | float) and not isinstance(v, bool) else "")
                    problems.append(
                        f"{f.name} = {v!r} must be a range (low, high) of {kind} >= 0 with low <= high{hint}")
                    bad.append(f.name)
        for name in ("bed_width_m", "pillar_size_m", "clutter_size_m"):  # boxes: a box of no size is none
            v = getattr(self, name)
            if name not in bad and v[0] < LIMITS.min_size_m:
                problems.append(f"{name} = {v!r} must be at least {LIMITS.min_size_m:g} m (a box of no size is none; "
                                "greenspray_env/limits.py)")
                bad.append(name)
        for name in ("min_bed_length_m", "partition_thickness_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                problems.append(f"{name} = {v!r} must be > 0")
                bad.append(name)
        if not (isinstance(self.max_attempts, int) and 1 <= self.max_attempts <= MAX_ATTEMPTS):
            problems.append(f"max_attempts = {self.max_attempts!r} must be a whole number in 1..{MAX_ATTEMPTS}")
            bad.append("max_attempts")
        # the bounds every layout keeps (greenspray_env/limits.py): a file cannot ask for a hall that
        # takes minutes and gigabytes to build
        for name, cap, what in (("hall_length_m", LIMITS.max_hall_side_m, "m (the hall's side)"),
                                ("hall_width_m", LIMITS.max_hall_side_m, "m (the hall's side)"),
                                ("n_beds", LIMITS.max_beds, "beds"),
                                ("headland_clutter", LIMITS.max_clutter, "boxes")):  # fmt: skip
            v = getattr(self, name)
            if name not in bad and v[1] > cap:
                problems.append(f"{name} = {v!r} goes above the limit of {cap:g} {what} (greenspray_env/limits.py)")
                bad.append(name)
        return problems, bad

    def _feasibility_problems(self) -> tuple[list[str], list[str]]:
        problems, bad = [], []
        floor = self.cart.width_m + MIN_AISLE_MARGIN_M
        for name in ("aisle_width_m", "wide_aisle_width_m", "side_aisle_width_m"):
            lo = getattr(self, name)[0]
            if lo < floor - 1e-9:
                problems.append(f"{name} = {getattr(self, name)} goes below the cart's width + 0.15 m = {floor:.2f} m")
                bad.append(name)
        if self.n_beds[0] < 1:
            problems.append(f"n_beds = {self.n_beds} must allow at least 1 bed")
            bad.append("n_beds")
        if self.wide_aisles[0] > self.n_beds[1] + 1:
            problems.append(
                f"wide_aisles = {self.wide_aisles} asks for more wide aisles than n_beds = {self.n_beds} has"
            )
            bad.append("wide_aisles")
        if not any(self._width_span(n)[0] <= self.hall_width_m[1] and self._width_span(n)[1] >= self.hall_width_m[0]
                   for n in range(self.n_beds[0], self.n_beds[1] + 1)):
            lo, hi = self._width_span(self.n_beds[0])[0], self._width_span(self.n_beds[1])[1]
            problems.append(
                f"hall_width_m = {self.hall_width_m} cannot hold n_beds = {self.n_beds} beds of bed_width_m = "
                f"{self.bed_width_m} with their aisles (aisle_width_m = {self.aisle_width_m}, wide_aisles = "
                f"{self.wide_aisles} of {self.wide_aisle_width_m}): those span {lo:.2f}..{hi:.2f} m"
            )
            bad += ["hall_width_m", "n_beds", "bed_width_m", "aisle_width_m"]
        if self.pillar_row_probability > 0 and self.pillars_aligned_probability < 1:  # the spacing is drawn
            least = self.pillar_size_m[1] + CLEAR_PAD_M
            most = int(self.hall_width_m[1] / self.pillar_spacing_m[0]) + 1 if self.pillar_spacing_m[0] > 0 else None
            if self.pillar_spacing_m[0] < least - 1e-9:
                problems.append(
                    f"pillar_spacing_m = {self.pillar_spacing_m} must be at least the largest pillar_size_m "
                    f"({self.pillar_size_m[1]:g} m) + {CLEAR_PAD_M:g} m = {least:g} m: closer pillars overlap")
                bad += ["pillar_spacing_m", "pillar_size_m"]
            elif most is None or most > MAX_PILLARS_PER_ROW:
                problems.append(
                    f"pillar_spacing_m = {self.pillar_spacing_m} puts up to {most} pillars in a row across "
                    f"hall_width_m up to {self.hall_width_m[1]:g} m; at most {MAX_PILLARS_PER_ROW} (a spacing of "
                    f"{self.hall_width_m[1] / (MAX_PILLARS_PER_ROW - 1):.2f} m or more)")
                bad.append("pillar_spacing_m")
        longest_bed = self.hall_length_m[1] - self.headland_width_m[0] * (1 if self.dead_end_probability > 0 else 2)
        if longest_bed < self.min_bed_length_m:
            problems.append(
                f"hall_length_m = {self.hall_length_m} leaves at most {longest_bed:.2f} m of bed between headlands of "
                f"headland_width_m = {self.headland_width_m}, less than min_bed_length_m = {self.min_bed_length_m}"
            )
            bad += ["hall_length_m", "headland_width_m", "min_bed_length_m"]
        return problems, bad

    def _width_span(self, n: int) -> tuple[float, float]:
        """The narrowest and widest house of n beds the ranges allow."""
        n_aisles = n + 1
        w_lo = min(self.wide_aisles[0], n_aisles)
        w_hi = min(self.wide_aisles[1], n_aisles)
        a_lo = min(self.aisle_width_m[0], self.side_aisle_width_m[0])
        a_hi = max(self.aisle_width_m[1], self.side_aisle_width_m[1])
        lo = n * self.bed_width_m[0] + w_lo * self.wide_aisle_width_m[0] + (n_aisles - w_lo) * a_lo
        hi = n * self.bed_width_m[1] + w_hi * self.wide_aisle_width_m[1] + (n_aisles - w_hi) * a_hi
        return lo, hi


def _u(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def _mm(v: float) -> float:
    """Round to the millimetre: generated houses are built to drawings, not to float noise."""
    return round(v, 3)


# ---------------------------------------------------------------------- drawing (beds along x)
@dataclass
class _Draft:
    """One draw of the house, in the along-x frame (x along the beds, near headland at x = 0)."""

    length: float
    width: float
    near: float  # headland widths (far may be 0: dead ends)
    far: float
    across: list  # ("aisle" | "bed" | "wall", width) from y = 0 up
    beds: list = field(default_factory=list)
    aisles: list = field(default_factory=list)
    pillars: list = field(default_factory=list)
    clutter: list = field(default_factory=list)
    walls: list = field(default_factory=list)
    depot: Box | None = None


def _draw_across(rng: np.random.Generator, spec: LayoutSpec, fit: bool = False) -> tuple[list, float] | None:
    """The beds, aisles and partition across the house, drawn until their widths sum into
    ``hall_width_m``. ``fit``: the house's width is drawn too and the aisles' widths are moved toward
    their ranges' ends until they sum to it (the second pass of :func:`generate_layout`, for a narrow
    or single-value ``hall_width_m`` that drawn widths almost never sum into)."""
    feasible = [n for n in range(spec.n_beds[0], spec.n_beds[1] + 1)
                if spec._width_span(n)[0] <= spec.hall_width_m[1] and spec._width_span(n)[1] >= spec.hall_width_m[0]]
    for _ in range(50):
        n = int(rng.choice(feasible))
        bed_w = _mm(_u(rng, spec.bed_width_m))
        n_wide = int(rng.integers(min(spec.wide_aisles[0], n + 1), min(spec.wide_aisles[1], n + 1) + 1))
        wide = set(rng.choice(n + 1, size=n_wide, replace=False).tolist()) if n_wide else set()
        ranges = [spec.wide_aisle_width_m if i in wide else spec.side_aisle_width_m if i in (0, n)
                  else spec.aisle_width_m for i in range(n + 1)]
        widths = [_mm(_u(rng, r)) for r in ranges]
        across: list = []
        for i in range(n + 1):
            across.append(["aisle", widths[i]])
            if i < n:
                across.append(["bed", bed_w])
        if n >= 3 and rng.random() < spec.partition_probability:
            k = 2 * int(rng.integers(1, n - 1)) + 1  # an interior bed becomes a partition wall
            across[k] = ["wall", spec.partition_thickness_m]
        if fit and not _fit_aisles(across, ranges, _mm(_u(rng, spec.hall_width_m))):
            continue
        total = _mm(sum(w for _, w in across))
        if spec.hall_width_m[0] <= total <= spec.hall_width_m[1]:
            return across, total
    return None


def _fit_aisles(across: list, ranges: list[Range], target: float) -> bool:
    """Move the aisles' widths (in ``across``, in place) each toward the same end of its own range,
    by the same fraction of the way, until the house is ``target`` wide (to the millimetre); False
    where the ranges cannot reach it."""
    fixed = sum(w for kind, w in across if kind != "aisle")
    drawn = [w for kind, w in across if kind == "aisle"]
    need = target - fixed
    ends = [r[1] if need > sum(drawn) else r[0] for r in ranges]
    room = sum(e - d for e, d in zip(ends, drawn, strict=True))
    if abs(room) < 1e-12:
        return abs(need - sum(drawn)) < 5e-4
    t = (need - sum(drawn)) / room
    if not 0.0 <= t <= 1.0:
        return False
    widths = [_mm(d + t * (e - d)) for d, e in zip(drawn, ends, strict=True)]
    rest = _mm(need - sum(widths))  # the millimetres rounding left over, on the first aisle with room for them
    for i, r in enumerate(ranges):
        if r[0] <= widths[i] + rest <= r[1]:
            widths[i] = _mm(widths[i] + rest)
            break
    else:
        return False
    if not all(r[0] <= w <= r[1] for w, r in zip(widths, ranges, strict=True)):
        return False
    it = iter(widths)
    for item in across:
        if item[0] == "aisle":
            item[1] = next(it)
    return True


def _draw_draft(rng: np.random.Generator, spec: LayoutSpec, fit: bool = False) -> _Draft | str:
    """One draw of the house, or the cause (a key of :data:`_CAUSES`) it failed on."""
    got = _draw_across(rng, spec, fit)
    if got is None:
        return "width"
    across, width = got
    near = _mm(_u(rng, spec.headland_width_m))
    far = 0.0 if rng.random() < spec.dead_end_probability else _mm(_u(rng, spec.headland_width_m))
    lo = max(spec.hall_length_m[0], spec.min_bed_length_m + near + far)
    if lo > spec.hall_length_m[1]:
        return "length"
    length = _mm(float(rng.uniform(lo, spec.hall_length_m[1])) if spec.hall_length_m[1] > lo else lo)
    d = _Draft(length, width, near, far, across)
    x0, x1 = near, length - far
    y = 0.0
    n_bed = 0
    for kind, w in across:
        yc = y + 0.5 * w  # edges on the millimetre, centres where they fall
        if kind == "aisle":
            d.aisles.append(Aisle(yc, x0, x1, w))
        elif kind == "bed":
            d.beds.append(Box(0.5 * (x0 + x1), yc, _mm(x1 - x0), w, name=f"bed{n_bed}"))
            n_bed += 1
        else:
            _partition(rng, spec, d, yc, w)
        y = _mm(y + w)
    return d


def _partition(rng: np.random.Generator, spec: LayoutSpec, d: _Draft, yc: float, w: float) -> None:
    """A wall the hall's length at ``yc``, with a door from the bed ends toward the wall in each headland."""
    x0, x1 = d.near, d.length - d.far
    segs = [(x0, x1)]
    door = _u(rng, spec.partition_door_m)
    if d.near - door > 0.3:
        segs.append((0.0, d.near - door))
    if d.far > 0 and d.far - door > 0.3:
        segs.append((x1 + door, d.length))
    elif d.far > 0:
        pass  # the whole far headland is the door
    for k, (a, b) in enumerate(segs):
        d.walls.append(Box(0.5 * (a + b), yc, b - a, w, name=f"partition{k}"))


_REF_CART = CartConfig()


def depot_setback_m(cfg: CartConfig) -> float:
    """How far the depot (the parked cart's rear axle) stands back from the bed ends: 2.0 m for the
    default cart (its front bumper 1.0 m short of them, room to turn out toward the other aisles),
    scaled by the cart's front overhang or turning radius where either is larger than the default's.
    A fixed 2.0 m put a longer cart's bumper at the bed ends (0.3 m short for a 1.9 m cart), boxed in
    at the depot whatever the headland's width."""
    return 2.0 * max(1.0, cfg.front_from_rear_axle_m / _REF_CART.front_from_rear_axle_m,
                     cfg.min_turn_radius_m / _REF_CART.min_turn_radius_m)


def _depot_x(cfg: CartConfig, near: float) -> float:
    """The depot's x (the parked cart's rear axle) in a near headland ``near`` deep."""
    back = depot_setback_m(cfg)
    wall = cfg.rear_overhang_m + 0.35
    if back > 2.0:  # a longer setback a shallow headland clamps: the 1.6 m depot box still inside the hall
        wall = max(wall, 0.81)
    return _mm(min(max(near - back, wall), near - cfg.front_from_rear_axle_m + 0.4))


def _overlaps(box: Box, others: list[Box], pad: float = CLEAR_PAD_M) -> bool:
    p = box.polygon().buffer(pad)
    return any(p.intersects(o.polygon()) for o in others)


def _place_extras(rng: np.random.Generator, spec: LayoutSpec, d: _Draft) -> None:
    """Depot, pillar rows, a blocked headland stretch, clutter (in that order of the draw)."""
    cfg = spec.cart
    a0 = d.aisles[0]
    x_dep = _depot_x(cfg, d.near)
    d.depot = Box(x_dep, a0.y_m, 1.6, _mm(min(1.2, a0.width_m)), name="depot")
    keep_clear = [d.depot, *d.beds, *d.walls]
    ends = [("near", 0.0, d.near, 1.0)] + ([("far", d.length, d.far, -1.0)] if d.far > 0 else [])
    for side, wall_x, _, sign in ends:
        if rng.random() < spec.pillar_row_probability:
            size = _mm(_u(rng, spec.pillar_size_m))
            px = _mm(wall_x + sign * _u(rng, spec.pillar_wall_offset_m))
            if rng.random() < spec.pillars_aligned_probability:
                ys = [b.y_m for b in d.beds]
            else:
                step = _u(rng, spec.pillar_spacing_m)
                ys = list(np.arange(_u(rng, (0.8, 0.8 + step)), d.width - 0.5, step))
            for k, py in enumerate(ys):
                p = Box(px, _mm(py), size, size, name=f"pillar_{side}{k}")
                inside = p.polygon().bounds[1] > 0.05 and p.polygon().bounds[3] < d.width - 0.05
                if inside and not _overlaps(p, keep_clear):
                    d.pillars.append(p)
    solid = lambda: [d.depot, *d.beds, *d.walls, *d.pillars, *d.clutter]  # noqa: E731
    if len(d.beds) >= 2 and rng.random() < spec.blocked_headland_probability:
        side, wall_x, hw, sign = ends[int(rng.integers(len(ends)))]
        bed = d.beds[int(rng.integers(1, len(d.beds)))]
        depth = _mm(hw - 0.02)
        b = Box(_mm(wall_x + sign * (0.01 + 0.5 * depth)), bed.y_m, depth, bed.width_m, name="blocked_headland")
        if not _overlaps(b, solid(), pad=0.0):
            d.clutter.append(b)
    kinds = ("tray_stack", "trolley", "crate")
    for side, wall_x, _, sign in ends:
        for k in range(int(rng.integers(spec.headland_clutter[0], spec.headland_clutter[1] + 1))):
            ln, wd = _mm(_u(rng, spec.clutter_size_m)), _mm(_u(rng, spec.clutter_size_m))
            cx = _mm(wall_x + sign * (0.05 + 0.5 * ln))
            cy = _mm(_u(rng, (0.5 * wd + 0.05, d.width - 0.5 * wd - 0.05)))
            b = Box(cx, cy, ln, wd, name=f"{kinds[int(rng.integers(3))]}_{side}{k}")
            if not _overlaps(b, solid()):
                d.clutter.append(b)
    for i, a in enumerate(d.aisles):
        for side, bed_x, sign in (("near", d.near, -1.0), ("far", d.length - d.far, 1.0)):
            if (side == "far" and d.far == 0) or rng.random() >= spec.mouth_clutter_probability:
                continue
            ln, wd = _mm(_u(rng, (0.4, 0.6))), _mm(_u(rng, (0.3, 0.5)))
            edge = 1.0 if rng.random() < 0.5 else -1.0  # beside the bed on one side of the mouth
            cy = _mm(a.y_m + edge * (0.5 * a.width_m + 0.5 * wd - 0.15))
            b = Box(_mm(bed_x + sign * (0.5 * ln + 0.02)), cy, ln, wd, name=f"crate_mouth{i}_{side}")
            if b.polygon().bounds[1] > 0.0 and b.polygon().bounds[3] < d.width and not _overlaps(b, solid(), 0.02):
                d.clutter.append(b)


# ---------------------------------------------------------------------- places
def _stretches(layout_x: Layout, d: _Draft, cfg: CartConfig) -> list[Place]:
    """Straight stretches along each headland the cart can drive (its half width + 0.15 m clear)."""
    from greenspray_env.reachability import box_table, clearance_grid

    boxes = box_table(layout_x)
    need = 0.5 * cfg.width_m + 0.15
    ys = np.arange(0.3, d.width - 0.3 + 1e-9, 0.1)
    out = []
    grid = clearance_grid(boxes, layout_x.hall_length_m, layout_x.hall_width_m, 0.1, 3.0)
    for side, bed_x, hw, sign in (("near", d.near, d.near, -1.0), ("far", d.length - d.far, d.far, 1.0)):
        if hw < 2.0:
            continue
        best = None
        for off in np.arange(1.0, hw - 0.5 + 1e-9, 0.1):
            x = bed_x + sign * off
            i = min(int(x / 0.1), grid.shape[0] - 1)
            cl = grid[i, np.minimum((ys / 0.1).astype(int), grid.shape[1] - 1)] - 0.08  # lookup slack
            free = cl >= need
            runs, start = [], None
            for k, f in enumerate(np.r_[free, False]):
                if f and start is None:
                    start = k
                elif not f and start is not None:
                    runs.append((start, k - 1))
                    start = None
            score = sum(ys[b] - ys[a] for a, b in runs if ys[b] - ys[a] >= 4.0) + 0.01 * min(off, hw - off)
            if best is None or score > best[0]:
                best = (score, x, runs, cl)
        if best is None:
            continue
        _, x, runs, cl = best
        for k, (a, b) in enumerate(r for r in runs if ys[r[1]] - ys[r[0]] >= 4.0):
            width = 2.0 * float(cl[a : b + 1].min())
            out.append(Place(f"headland.{side}.{k}", "stretch", ((_mm(x), _mm(ys[a])), (_mm(x), _mm(ys[b]))),
                             0.5 * math.pi, _mm(width)))
    return out


def _places(layout_x: Layout, d: _Draft, cfg: CartConfig) -> tuple[Place, ...]:
    x, y, h = layout_x.depot_pose()
    out = [Place("depot", "point", ((x, y),), h, d.depot.width_m)]
    for i, a in enumerate(layout_x.aisles):
        out.append(Place(f"aisle{i}.entry", "point", (a.point(a.start_m),), 0.0, a.width_m))
        out.append(Place(f"aisle{i}.exit", "point" if d.far > 0 else "dead_end", (a.point(a.end_m),), 0.0, a.width_m))
    return tuple(out + _stretches(layout_x, d, cfg))


# ---------------------------------------------------------------------- the generator
#: why a draw failed -> (what to say, the spec fields at fault)
_CAUSES: dict[str, tuple[str, list[str]]] = {
    "width": ("no bed count and widths in the ranges summed into hall_width_m",
              ["hall_width_m", "n_beds", "bed_width_m", "aisle_width_m"]),
    "length": ("the headlands drawn left less than min_bed_length_m of bed in hall_length_m",
               ["hall_length_m", "headland_width_m", "min_bed_length_m"]),
    "pillar": ("pillars overlapped", ["pillar_spacing_m", "pillar_size_m"]),
    "layout": ("the house was not a valid layout", ["headland_width_m", "aisle_width_m"]),
    "reach": ("the cart could not drive the house (narrow headlands (headland_width_m), aisles (aisle_width_m) or "
              "clutter)", ["headland_width_m", "aisle_width_m"]),
}


def _draw(rng: np.random.Generator, spec: LayoutSpec, fit: bool = False) -> tuple[Layout | None, str, str]:
    """(layout, "", "") or (None, cause, why): cause a key of :data:`_CAUSES`, why the first problem."""
    turn = bool(rng.random() < spec.beds_along_y_probability)
    d = _draw_draft(rng, spec, fit)
    if isinstance(d, str):
        return None, d, _CAUSES[d][0]
    _place_extras(rng, spec, d)
    try:
        lay = Layout(
            hall_length_m=d.length, hall_width_m=d.width, beds=tuple(d.beds), aisles=tuple(d.aisles),
            pillars=tuple(d.pillars), clutter=tuple(d.clutter), depot=d.depot, headland_width_m=d.near,
            min_aisle_width_m=spec.cart.width_m + MIN_AISLE_MARGIN_M, walls=tuple(d.walls),
        )
        lay = replace(lay, places=_places(lay, d, spec.cart))
        lay = lay.transposed() if turn else lay
    except LayoutError as e:
        more = f" (and {len(e.problems) - 1} more)" if len(e.problems) > 1 else ""
        return None, "pillar" if "pillar" in e.problems[0] else "layout", e.problems[0] + more
    reach = check_reachability(lay, spec.cart, max_expansions=MAX_EXPANSIONS)  # the house as returned
    if not reach.ok:
        problems = reach.problems()
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        return None, "reach", (problems[0] if problems else "unreachable") + more
    return lay, "", ""


def generate_layout(seed: int, spec: LayoutSpec | None = None) -> Layout:
    """A validated greenhouse drawn from ``default_rng(seed)`` (see the module docstring).

    Same (seed, spec), same layout, bit for bit. Raises :class:`LayoutSpecError` when the spec's
    ranges cannot be met, or no valid house came out of ``spec.max_attempts`` draws.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    spec = spec if spec is not None else LayoutSpec()
    if not isinstance(spec, LayoutSpec):
        raise TypeError(f"spec must be a LayoutSpec, got {type(spec).__name__}")
    failed: dict[str, list[str]] = {}  # cause -> why each draw failed on it
    passes = [(np.random.default_rng(int(seed)), False)]
    for rng, fit in passes:
        for _ in range(spec.max_attempts):
            lay, cause, why = _draw(rng, spec, fit)
            if lay is not None:
                return lay
            failed.setdefault(cause, []).append(why)
        if not fit and "width" in failed:
            # drawn widths rarely sum into a narrow hall_width_m ((20, 20) never): a second pass from its
            # own generator fits the aisles to a drawn width. Only where the first pass found nothing, so
            # every house the first pass draws stays as it was
            passes.append((np.random.default_rng([int(seed), 1]), True))
    draws = sum(len(v) for v in failed.values())
    cause, whys = max(failed.items(), key=lambda kv: len(kv[1]))
    hint = _headland_hint(spec) if cause == "reach" else ""
    raise LayoutSpecError(
        [f"no valid layout in {draws} draws from seed {seed}: {len(whys)} failed because {_CAUSES[cause][0]}; "
         f"the last of them: {whys[-1]}{hint}"],
        [*_CAUSES[cause][1], "max_attempts"],
    )


def headland_for_cart_m(cfg: CartConfig) -> float:
    """About the shallowest headland in which ``cfg`` turns, forward only, from the depot into the
    aisles beside it: three turning radii (measured: a 1.71 m radius finds houses in most seeds from
    5.0 m, none below 4.5 m), and never below the default range's 3.4 m."""
    return max(3.4, math.ceil(30.0 * cfg.min_turn_radius_m) / 10.0)


def _headland_hint(spec: LayoutSpec) -> str:
    """For a cart other than the default whose headland range is shallow for its turning radius:
    what to widen it to."""
    need = headland_for_cart_m(spec.cart)
    if spec.cart == CartConfig() or spec.headland_width_m[0] >= need:
        return ""
    hi = max(spec.headland_width_m[1], need + 1.5)
    return (f"; this cart (turning radius {spec.cart.min_turn_radius_m:.2f} m) needs headlands of about {need:g} m "
            f"or more: widen headland_width_m to ({need:g}, {hi:g})")


def spec_from_mapping(values: dict, cart: CartConfig | None = None) -> LayoutSpec:
    """A :class:`LayoutSpec` from plain data (a scenario file's ``[layout] generator`` table):
    lists become ranges; unknown keys raise :class:`LayoutSpecError` naming them."""
    valid = {f.name for f in fields(LayoutSpec)} - {"cart"}
    unknown = sorted(set(values) - valid)
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items() if k in valid}
    if cart is not None:
        kw["cart"] = cart
    if not unknown:
        return LayoutSpec(**kw)
    problems = [f"unknown LayoutSpec field(s) {unknown}; valid: {', '.join(sorted(valid))}"]
    try:  # and what is wrong with the known fields, all in one answer
        LayoutSpec(**kw)
    except LayoutSpecError as e:
        problems += e.problems
        unknown += e.fields
    raise LayoutSpecError(problems, unknown)
