"""The paper's planning and control stack as pure numpy code.

Nothing here imports the environment: every algorithm takes plain arrays and the small typed
objects of :mod:`planners.types`, so it can be tested on a numpy grid with no physics running.
"""

from planners.types import CartState, Path, PerceivedObject, PlanningError, VehicleGeometry

__all__ = ["CartState", "Path", "PerceivedObject", "PlanningError", "VehicleGeometry"]
