import numpy as np
import pytest

from planners.grid import OccupancyGrid


@pytest.fixture
def array_room() -> OccupancyGrid:
    """A 25 x 8 m room from an array (no obstacle names): a wall at x = 10.5..10.8 m with a 0.7 m door
    at y = 2.8..3.5."""
    occ = np.zeros((80, 250), dtype=bool)
    occ[0:28, 105:108] = True
    occ[35:80, 105:108] = True
    return OccupancyGrid(occ, 0.1, (0.0, 0.0))
