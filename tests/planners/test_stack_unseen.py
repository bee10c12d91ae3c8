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


def test_a_coverage_route_whose_overhang_swings_into_a_crate_is_refused_by_the_loader():
    """Coverage on test layout 3: the route's corridor (half the cart's width round its line) is
    clear, but the front overhang swings into the crate at an aisle mouth at a headland corner."""
    from greenspray_env.procedural import generate_layout
    from scenarios.loader import ScenarioError, parse
    from scenarios.procedural import split_seed
    from scenarios.templates import bundled_data, candidates

    lay = generate_layout(split_seed("test", 3))
    d = candidates(bundled_data("coverage"), lay)[0]
    with pytest.raises(ScenarioError) as e:
        parse(d, source="coverage on test layout 3", layout=lay)
    assert any("the cart's body following the route meets clutter 'crate_mouth9_near'" in p and
               "through" not in p for p in e.value.problems), e.value.problems


def test_the_drivability_check_confirms_a_circle_contact_on_the_body_itself():
    """coverage@test:11's own route: the footprint circles on the 0.1 m clearance map read the body
    0.02 m "into" bed 8 where its rectangle is clear (the loader checks the rectangle); where the
    grid has its named geometry the rectangle decides, so the stack drives the route."""
    import dataclasses

    from planners.global_planner import drivability
    from planners.grid import OccupancyGrid
    from planners.types import Path
    from scenarios.procedural import load_placed

    sc = load_placed("coverage@test:11")
    grid = OccupancyGrid.from_layout(sc.layout, 0.1)
    path = Path.from_xy(sc.route.xy)
    cfg = PaperStack()._global_config().drivability  # the lattice's footprint circles
    circles_only = drivability(dataclasses.replace(grid, named_obstacles=()), path, config=cfg)
    assert not circles_only.drivable and any("comes 0.0" in p for p in circles_only.problems), circles_only.problems
    exact = drivability(grid, path, config=cfg)
    assert exact.drivable, exact.problems


def test_a_coverage_task_blocked_at_a_turn_ends_with_a_typed_reason_not_at_the_time_limit():
    """coverage@test:1: the lattice finds no free candidate by a partition's end in a headland turn;
    the stack waited there for 350 s until the time limit. It now replans through the route's
    corners still ahead, and when that is not drivable gives up with "stuck: ... since t = ..." ."""
    from scenarios.procedural import load_placed

    rec, _ = run_episode(Job("stack", "coverage@test:1", 0))
    assert not rec["passed"]
    assert rec["policy_failure"].startswith("stuck: ") and " since t = " in rec["policy_failure"]
    limit = load_placed("coverage@test:1").episode_length_s
    assert "stuck" in rec["failure_types"] and rec["duration_s"] < 0.5 * limit, (rec["duration_s"], limit)
