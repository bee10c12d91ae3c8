"""The stack on generated houses it was not tuned on (issue 14): what broke there, kept as tests."""

from __future__ import annotations

import numpy as np
import pytest

from harness.runner import Job, make_env, run_episode
from planners.stack import PaperStack, StackConfig, _max_distance_to


def test_a_planned_path_that_cuts_a_headland_corner_gives_way_to_the_task_route():
    """route@test:4: the shortest path cuts the open corner into the headland lane by 1.37 m, and
    the cart left the judge's 0.5 m corridor round the task's route; the stack now drives the route."""
    env = make_env("route@test:4")
    obs, info = env.reset(seed=0)
    free = PaperStack(StackConfig(route_deviation_m=None))
    free.reset(obs, info)
    assert free.global_report["source"] == "planned"
    assert _max_distance_to(free.global_path, np.asarray(info["route_xy"])) > 1.0
    stack = PaperStack()
    stack.reset(obs, info)
    assert stack.global_report["source"].startswith("task route (the planned path strays 1.")
    assert _max_distance_to(stack.global_path, np.asarray(info["route_xy"])) < 1e-9
    rec, _ = run_episode(Job("stack", "route@test:4", 0))
    assert rec["passed"], rec["reasons"]
    assert rec["xte_max_m"] < 0.5


@pytest.mark.parametrize("name", ["lateral-crossing@test:0", "oncoming@test:1", "operator-following@test:2"])
def test_a_headland_template_ends_where_the_cart_can_stand(name):
    """The headland templates ended their routes 0.1 m short of the stretch's end, the front bumper
    in the wall: the stack refused to drive ('not drivable: the cart's body at the goal ...')."""
    env = make_env(name)
    obs, info = env.reset(seed=0)
    stack = PaperStack()
    stack.reset(obs, info)
    assert stack.failure is None, stack.failure
    assert stack.global_report["drivable"]


def test_a_long_route_gets_the_time_it_needs():
    """route@test:9 is 72 m long: at 1.11 m/s the file's 60 s ended it at 78 % of the route."""
    from scenarios.procedural import placed

    sc, _ = placed("route", "test", 9)
    length = float(np.hypot(*np.diff(sc.route.xy, axis=0).T).sum())
    assert length > 60.0 * sc.cruise_speed_mps
    assert sc.episode_length_s >= 1.5 * length / sc.cruise_speed_mps
    rec, _ = run_episode(Job("stack", "route@test:9", 0))
    assert rec["passed"], rec["reasons"]
