"""Per-episode metrics helpers."""

import math

import numpy as np
import pytest


def test_polyline_distance_is_the_distance_to_the_nearest_segment():
    from harness.metrics import PolylineDistance

    d = PolylineDistance(np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]]))
    assert d(2.0, 0.5) == pytest.approx(0.5)  # beside the first segment
    assert d(4.5, 1.0) == pytest.approx(0.5)  # beside the second
    assert d(5.0, -1.0) == pytest.approx(math.hypot(1.0, 1.0))  # off the corner
    assert d(-3.0, 4.0) == pytest.approx(5.0)  # before the start
    with pytest.raises(ValueError, match="at least two"):
        PolylineDistance(np.zeros((1, 2)))
