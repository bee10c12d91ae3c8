"""NarrowPassageError on the trial's doors (issue f3): the width it reports, measured from the
obstacles, and what the grid search needs, which is not the cart's width; the doors that pass are
the same as before."""

from __future__ import annotations

import pytest
from shapely.geometry import box

from planners.astar import AStarConfig, NarrowPassageError, astar, grid_passage_cells
from planners.grid import OccupancyGrid
from planners.types import VehicleGeometry

V = VehicleGeometry()


def _door(gap, yc, named=True):
    walls = [box(5.0, 0, 5.2, yc - gap / 2), box(5.0, yc + gap / 2, 5.2, 6.0)]
    return OccupancyGrid.from_polygons(walls, (0, 0, 10, 6), 0.1, names=["wall A", "wall B"] if named else None)


@pytest.mark.parametrize("gap", [0.5, 0.6, 0.7, 0.85, 0.95, 0.97])
def test_narrow_passage_error_gives_the_passage_width_and_what_the_grid_search_needs(gap):
    """A 0.70 m door read "about 0.50 m" (twice the quantised clearance of a cell centre) and every
    door from 0.85 to 0.97 m "about 0.70 m ... the cart needs 0.85 m", so a door wider than the
    cart was refused for what looked like no reason. Now the width comes from the walls and the
    message says what the grid search needs: a cell centre 0.425 m from the walls' cells, 9 whole
    free cells, 0.90 m on cell edges and up to 1.10 m off them."""
    assert grid_passage_cells(0.1, V.half_width_m) == 9
    for yc in (3.0, 3.05):  # the door's middle on a cell edge, on a cell centre
        g = _door(gap, yc)
        try:
            astar(g, (2.0, 3.0), (8.0, 3.0))
        except NarrowPassageError as e:
            assert e.width_m == pytest.approx(gap, abs=1e-9)
            assert e.needed_m == pytest.approx(0.85) and e.grid_needed_m == pytest.approx(0.9)
            msg = str(e)
            assert f"narrows to about {gap:.2f} m at (5.05, " in msg
            assert "between wall " in msg and "hall" not in msg
            assert ("the cart is 0.85 m wide, and the grid search at 0.1 m needs 0.90 m where a straight "
                    "passage's sides lie on cell edges, up to 1.10 m where they fall mid-cell (9 whole free "
                    "cells across it") in msg
        else:  # passes only with 9 whole free cells (0.95 and 0.97 m centred on a cell)
            assert gap >= 0.9 and yc == 3.05


def test_which_doors_pass_is_unchanged():
    """The message changed, not the search: 0.90 m on cell edges and 1.00 m centred on one pass,
    0.97 m there does not (its 8 whole free cells leave no centre 0.425 m from both jambs)."""
    for gap, yc, passes in ((0.9, 3.05, True), (0.9, 3.0, False), (0.97, 3.0, False), (1.0, 3.0, True),
                            (1.09, 3.0, True), (1.09, 3.05, True), (0.85, 3.05, False)):
        for cfg in (AStarConfig(), AStarConfig(method="traditional")):
            try:
                astar(_door(gap, yc), (2.0, 3.0), (8.0, 3.0), cfg)
                ok = True
            except NarrowPassageError:
                ok = False
            assert ok == passes, (gap, yc, cfg.method)



def test_narrow_passage_on_an_array_grid_lies_between_its_obstacles(array_room):
    """A door in the middle of an array-built room lay "between the hall's north wall and the hall's
    south wall", 0.20 m narrower than its 7 free cells."""
    with pytest.raises(NarrowPassageError) as e:
        astar(array_room, (7.0, 3.5), (18.0, 5.0))
    assert "between an obstacle at (10.55, 3.50) and an obstacle at (10.55, 2.80)" in str(e.value)
    assert "hall" not in str(e.value).split("(no path on")[0]
    assert e.value.width_m == pytest.approx(0.7)
