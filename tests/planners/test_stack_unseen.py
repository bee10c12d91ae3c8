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
    # the route's corner rounded to the room (planners.fillets): in the open, its own 1.3 m radius
    assert _max_distance_to(stack.global_path, np.asarray(info["route_xy"])) < 0.02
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
    """coverage@test:1: the lattice found no free candidate by a partition's end in a headland turn;
    the stack waited there for 350 s until the time limit. It now replans through the route's
    corners still ahead, and when that is not drivable gives up with "stuck: ... since t = ..." .
    (The stack of today passes there, test_coverage_enters_narrow_aisles_from_a_turn; the stack
    without the fitted fillets, the reference fallback and the tight look-ahead still stops, and
    shows the recovery.)"""
    from planners.lattice import LatticeConfig
    from scenarios.procedural import load_placed

    old = StackConfig(fit_route_fillets=False, tight_lookahead_m=None, lattice=LatticeConfig(reference_fallback=False))
    env = make_env("coverage@test:1")
    obs, info = env.reset(seed=0)
    stack = PaperStack(old)
    stack.reset(obs, info)
    limit = load_placed("coverage@test:1").episode_length_s
    while stack.failure is None and info["time_s"] < limit:
        obs, _r, term, trunc, info = env.step(stack.act(obs, info))
        assert not info.get("contact"), info.get("contact")
        if term or trunc:
            break
    assert stack.failure is not None and stack.failure.startswith("stuck: ") and " since t = " in stack.failure
    assert info["time_s"] < 0.5 * limit, (info["time_s"], limit)
    assert stack.replans or "replan" in stack.failure


@pytest.mark.parametrize("name", ["coverage@test:29", "coverage@test:2"])
def test_coverage_enters_narrow_aisles_from_a_turn(name):
    """Coverage on test layouts 29 and 2 stopped for good at the mouth of a 1.16 m aisle (29) and a
    1.2 m one (2): the task's 1.3 m fillets end 0.7 m before the mouth, the nose reaches the far bed's
    corner still turning, 3 cm clear, and every lattice candidate collides. Now the stack rounds the
    route's corners to the room (planners.fillets), follows the route itself where no candidate
    clears but the body's rectangle from the cart's pose does, and aims pure pursuit 0.4 m ahead
    while it creeps there."""
    env = make_env(name)
    obs, info = env.reset(seed=0)
    stack = PaperStack()
    stack.reset(obs, info)
    assert stack.global_report["source"].startswith("task route"), stack.global_report["source"]
    assert np.max(np.abs(stack.global_path.curvature_per_m)) > 1 / 1.3 + 1e-3  # a corner tighter than the file's
    rec, _ = run_episode(Job("stack", name, 0))
    assert rec["passed"], rec["reasons"]
    assert not rec["collision"]


def test_where_every_short_spiral_leaves_the_reference_the_lattice_drives_the_reference_if_the_body_clears():
    """coverage@test:26 on the task's own 1.3 m fillets: at the mouth of a 1.19 m aisle the only
    valid candidates (1 m horizons in the turn) leave the reference by a few centimetres into the
    partition's margin, and the cart stopped for good; the reference itself, from the cart's pose,
    clears with the body's rectangle. With a person standing on it, it is not driven."""
    from dataclasses import replace

    from planners.lattice import LatticeConfig, LatticePlanner
    from planners.speed import SpeedReason
    from planners.stack import cart_state
    from planners.types import PerceivedObject

    env = make_env("coverage@test:26")
    obs, info = env.reset(seed=0)
    old = StackConfig(fit_route_fillets=False, tight_lookahead_m=None, lattice=LatticeConfig(reference_fallback=False))
    stack = PaperStack(old)
    stack.reset(obs, info)
    for _ in range(1500):
        obs, _r, _term, _trunc, info = env.step(stack.act(obs, info))
        if stack._stuck_since is not None:
            break
    assert stack._stuck_since is not None, "the old configuration no longer gets stuck here"
    state = cart_state(info)
    assert not stack.lattice.plan(state, stack.reference, (), stack.grid).feasible
    planner = LatticePlanner(replace(stack.lattice.config, reference_fallback=True))
    lp = planner.plan(state, stack.reference, (), stack.grid)
    assert lp.feasible and lp.chosen_index is None and lp.infeasible_reason is None
    assert lp.tight and lp.speed.limit_mps <= 0.3 + 1e-9
    assert lp.speed.reason in (SpeedReason.TIGHT, SpeedReason.TURNING)
    ref = stack.reference
    gap = [np.hypot(ref.x_m - x, ref.y_m - y).min() for x, y in lp.trajectory.xy]
    assert max(gap) < 0.06  # on the reference (resampled at 0.1 m)
    ahead = lp.trajectory.xy[10]
    person = PerceivedObject(x_m=float(ahead[0]), y_m=float(ahead[1]), vx_mps=0.0, vy_mps=0.0, kind="person",
                             radius_m=0.3)
    blocked = LatticePlanner(replace(stack.lattice.config, reference_fallback=True)).plan(
        state, stack.reference, (person,), stack.grid)
    assert not blocked.feasible


def test_a_worker_standing_where_her_crossing_ends_is_passed_with_half_a_metre():
    """lateral-crossing@test:5, seed 1: the worker ends her crossing standing 1.1 m beside the cart's
    line, 1.33 m ahead of its front bumper, the cart stopped for her crossing. No lattice candidate's
    footprint circles kept the 0.5 m a standing person is given, and the cart waited for good
    (cruise not resumed); the body's rectangle, which the circles overhang by 4.5 cm a side, keeps it
    (LatticeConfig.exact_object_check): the cart passes her and resumes cruise."""
    rec, trace = run_episode(Job("stack", "lateral-crossing@test:5", 1))
    assert rec["passed"], rec["reasons"]
    assert not rec["collision"]
    assert rec["min_gap_person_m"] >= 0.5 - 0.03
    after = [r for r in trace if r["time_s"] > 4.0]
    assert max(r["speed_mps"] for r in after) >= 0.9 * rec["cruise_speed_mps"]
