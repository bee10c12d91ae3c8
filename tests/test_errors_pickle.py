"""Every error type of the project survives pickling with its message and fields: a sweep's worker
process or a SubprocVecEnv worker hands it back to the caller (a ScenarioError raised in a worker
once broke the whole process pool: "missing 1 required positional argument: 'problems'")."""

from __future__ import annotations

import pickle
from concurrent.futures import ProcessPoolExecutor

import pytest

from greenspray_env.layout import LayoutError
from greenspray_env.procedural import LayoutSpecError
from planners.astar import GoalEnclosedError, NarrowPassageError, NoPathError, StartOccupiedError
from planners.smoothing import SmoothingError
from scenarios.loader import ScenarioError
from scenarios.templates import TemplateError

ERRORS = [
    ScenarioError("my.toml", ["cart.start_x_m: inside bed 'bed0'", "route: fewer than 2 points"]),
    LayoutError(["bed 'bed1' overlaps bed 'bed2'"], "layout 'x'"),
    LayoutSpecError(["aisles do not fit"], ["n_beds", "hall_width_m"]),
    NarrowPassageError("too narrow at (3.00, 4.00)", (3.0, 4.0), 0.7, 0.85),
    GoalEnclosedError("the goal's region is enclosed"),
    NoPathError("no path"),
    StartOccupiedError("start (10.00, 2.10) is inside bed 'bed0'"),
    SmoothingError("smoothing needs at least two distinct points"),
    TemplateError("coverage needs at least 4 aisles"),
]


@pytest.mark.parametrize("err", ERRORS, ids=lambda e: type(e).__name__)
def test_an_error_round_trips_through_pickle(err):
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is type(err) and str(back) == str(err)
    assert vars(back) == vars(err)


def _raise_scenario_error(_):
    raise ScenarioError("broken.toml", ["episode_length_s: must be > 0"])


def test_a_scenario_error_in_a_worker_process_reaches_the_caller_as_itself():
    with ProcessPoolExecutor(1) as ex, pytest.raises(ScenarioError, match="episode_length_s: must be > 0"):
        list(ex.map(_raise_scenario_error, [0]))
