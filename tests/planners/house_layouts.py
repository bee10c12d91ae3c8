"""Greenhouse-like layouts as shapely polygons for the planner tests (planners never see the env)."""

from __future__ import annotations

from dataclasses import dataclass

from shapely.geometry import box


@dataclass(frozen=True)
class House:
    polygons: list
    bounds_m: tuple[float, float, float, float]
    aisles: list  # ((x0, y), (x1, y)) per aisle, by y

    def obstacle_polygons(self) -> list:
        return self.polygons


def house(n_beds: int = 5, bed_length_m: float = 24.0, bed_width_m: float = 1.0,
          aisle_width_m: float = 1.6, headland_m: float = 4.0, pillars: bool = True,
          clutter: tuple = (), pillar_offset_m: float = 1.0) -> House:
    """The default house's geometry (SPEC.md): beds along x, aisles between and beside them;
    0.3 m pillars on the bed centre lines ``pillar_offset_m`` beyond each bed end."""
    x0, x1 = headland_m, headland_m + bed_length_m
    polys, aisles = [], []
    for i in range(n_beds + 1):
        aisles.append(((x0, aisle_width_m * (i + 0.5) + bed_width_m * i),
                       (x1, aisle_width_m * (i + 0.5) + bed_width_m * i)))
    for i in range(n_beds):
        y0 = aisle_width_m * (i + 1) + bed_width_m * i
        polys.append(box(x0, y0, x1, y0 + bed_width_m))
        if pillars:
            yc = y0 + 0.5 * bed_width_m
            for px in (x0 - pillar_offset_m, x1 + pillar_offset_m):
                polys.append(box(px - 0.15, yc - 0.15, px + 0.15, yc + 0.15))
    polys.extend(box(*c) for c in clutter)
    width = n_beds * bed_width_m + (n_beds + 1) * aisle_width_m
    return House(polys, (0.0, 0.0, x1 + headland_m, width), aisles)


def default_house(pillar_offset_m: float = 3.5) -> House:
    """``greenspray_env.layout.default_house()`` rebuilt here: 5 beds x 4..28 m, 1.6 m aisles at
    y = 0.8 + 2.6 i, 4 m headlands, pillars on the bed centre lines 0.5 m from the end walls
    (the env's placement; ``pillar_offset_m=1.0`` gives the earlier one at x = 3 and x = 29)."""
    return house(pillar_offset_m=pillar_offset_m)


def serpentine_house(n_beds: int = 5, bed_length_m: float = 24.0, bed_width_m: float = 1.0,
                     aisle_width_m: float = 1.6, headland_m: float = 4.0) -> House:
    """Beds joined alternately to the west and the east wall: one lane winds through the house,
    so the way to a goal on the far side leads away from it in every other aisle."""
    base = house(n_beds, bed_length_m, bed_width_m, aisle_width_m, headland_m, pillars=False)
    x_end = base.bounds_m[2]
    polys = []
    for i, b in enumerate(base.polygons):
        bx0, by0, bx1, by1 = b.bounds
        polys.append(box(0.0, by0, bx1, by1) if i % 2 == 0 else box(bx0, by0, x_end, by1))
    return House(polys, base.bounds_m, base.aisles)


def dead_end_house(n_beds: int = 5, bed_length_m: float = 24.0, bed_width_m: float = 1.0,
                   aisle_width_m: float = 1.6, headland_m: float = 4.0, closed=(1, 2, 3)) -> House:
    """The default geometry with the aisles ``closed`` walled off at their east end: a route from
    the west headland into the east headland must not follow them, though they point at it."""
    base = house(n_beds, bed_length_m, bed_width_m, aisle_width_m, headland_m, pillars=False)
    polys = list(base.polygons)
    x1 = headland_m + bed_length_m
    for i in closed:
        (_, y), _ = base.aisles[i]
        polys.append(box(x1 - 0.3, y - 0.5 * aisle_width_m, x1, y + 0.5 * aisle_width_m))
    return House(polys, base.bounds_m, base.aisles)
