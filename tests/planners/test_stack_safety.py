"""The stack in the loop on situations the bundled scenarios do not stage (issue 14, item 5):
a person stepping out 1.5 m ahead (the emergency brake from the first cycle) and a person
standing in a 1.6 m aisle (waited for, never squeezed past). Scenario files are written here."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from harness.runner import Job, run_episode


def _headland_step_out(path) -> None:
    """The cart cruises north along the west headland (x = 2.2); at t = 1.4 s a worker at the mouth
    of aisle 2 (y = 6.0), outside the corridor and 0.575 m from the body's line (beyond the 0.5 m
    the lattice keeps to people, so the cart cruises past them), steps west into the cart's path and
    stops in it: the longitudinal gap is 1.43 m the first cycle the person is in the corridor."""
    path.write_text('''name = "step-out"
title = "person steps out 1.5 m ahead"
paper_section = "ours"
description = "a worker steps into the cart's path 1.5 m ahead of its front bumper"
criteria = "route"
episode_length_s = 12.0

[cart]
start_x_m = 2.2
start_y_m = 1.605
start_heading_deg = 90.0
start_speed_kmh = 4.0
cruise_speed_kmh = 4.0

[route]
waypoints = [[2.2, 1.0], [2.2, 12.5]]
corner_radius_m = 0.0

[[actors]]
name = "worker"
kind = "person"
radius_m = 0.3
accel_mps2 = 3.0
route = [[3.5, 6.0], [2.7, 6.0]]
speed_mps = 1.5
start_time_s = 1.4
''')


def _aisle_person(path, aisle_width_m: float, leave_at_s: float) -> float:
    """A worker stands on the centre line of aisle 1 (3 beds, aisles ``aisle_width_m`` wide) 6 m
    ahead of the cart, then walks on east out of the aisle at ``leave_at_s``."""
    y = 1.5 * aisle_width_m + 1.0
    path.write_text(f'''name = "aisle-person"
title = "person standing in an aisle"
paper_section = "ours"
description = "a worker stands in aisle 1, then walks out of it"
criteria = "route"
episode_length_s = 40.0

[layout]
n_beds = 3
aisle_width_m = {aisle_width_m}

[cart]
start_x_m = 6.0
start_y_m = {y}
start_heading_deg = 0.0
start_speed_kmh = 4.0
cruise_speed_kmh = 4.0

[route]
waypoints = [[5.0, {y}], [26.0, {y}]]
corner_radius_m = 0.0

[[actors]]
name = "worker"
kind = "person"
radius_m = 0.3
route = [[12.0, {y}], [31.0, {y}]]
speed_mps = 1.0
start_time_s = {leave_at_s}
''')
    return y


def test_person_stepping_out_ahead_is_braked_for_at_the_emergency_rate_from_the_first_cycle(tmp_path):
    f = tmp_path / "step-out.toml"
    _headland_step_out(f)
    rec, trace = run_episode(Job("stack", str(f), 0))
    assert not rec["collision"]
    # the first cycle the env sees the person in the corridor inside the service-brake stopping
    # distance (reaction + v^2 / 2b + the 1.2 m stop margin) ...
    first = next(i for i, r in enumerate(trace) if r["long_gap_person_m"] is not None and r["long_gap_person_m"]
                 <= r["speed_mps"] * 0.1 + r["speed_mps"] ** 2 / 2.0 + 1.2)
    assert trace[first]["long_gap_person_m"] <= 1.55
    # ... the next command is the emergency brake, held until the cart is nearly stopped (the last
    # period eases onto the limit)
    slow = next(i for i in range(first + 1, len(trace)) if trace[i]["speed_mps"] < 0.3)
    assert slow > first + 1
    for r in trace[first + 1:slow]:
        assert r["accel_mps2"] <= -2.5 + 1e-6, r
        assert r["speed_reason"] == "emergency"
    assert all(r["long_gap_person_m"] is None or r["long_gap_person_m"] > 0.9 for r in trace)


def test_standing_person_in_a_1_6_m_aisle_is_waited_for_not_squeezed_past(tmp_path):
    f = tmp_path / "aisle.toml"
    _aisle_person(f, 1.6, leave_at_s=8.0)
    rec, trace = run_episode(Job("stack", str(f), 0))
    assert rec["success"] and not rec["collision"]
    # stands behind the person until they leave, keeping the 1.2 m stop margin; never beside them
    before = [r for r in trace if r["time_s"] < 8.0]
    assert max(r["x_m"] for r in before) < 12.0 - 0.3 - 0.995 - 1.0
    assert sum(r["speed_mps"] < 0.05 for r in before) * 0.1 >= 2.0
    assert min(r["long_gap_person_m"] for r in trace if r["long_gap_person_m"] is not None) >= 1.2
    assert all(r["gap_person_m"] is None or r["gap_person_m"] > 0.9 for r in trace)
    assert not math.isnan(rec["time_to_goal_s"])


def _aisle_person_aside(path, aisle_width_m: float, off_m: float) -> float:
    """A worker stands ``off_m`` off the centre line of aisle 1 (3 beds), 6 m ahead of the cart,
    for the whole episode."""
    y = 1.5 * aisle_width_m + 1.0
    _aisle_person(path, aisle_width_m, leave_at_s=39.0)
    path.write_text(path.read_text().replace(f"route = [[12.0, {y}], [31.0, {y}]]",
                                             f"route = [[12.0, {y + off_m}], [12.5, {y + off_m}]]"))
    return y


def test_standing_person_beside_the_line_of_a_2_6_m_aisle_is_overtaken_with_half_a_metre(tmp_path):
    """Where the free width allows the cart plus 0.5 m beside the person, the stack passes them
    instead of waiting, keeping >= 0.5 m of footprint gap (LatticeConfig.person_margin_m, ours: with
    the 0.25 m kept to every object it passed at 0.31 m)."""
    f = tmp_path / "aside.toml"
    _aisle_person_aside(f, 2.6, 0.9)
    rec, trace = run_episode(Job("stack", str(f), 0))
    assert rec["success"] and not rec["collision"], rec["reasons"]
    assert rec["time_to_goal_s"] < 30.0  # it did not wait for the person (who never leaves)
    beside = [r for r in trace if 10.5 < r["x_m"] < 13.5]
    assert beside and min(r["gap_person_m"] for r in beside if r["gap_person_m"] is not None) >= 0.5


def test_an_oncoming_agv_that_does_not_turn_away_in_a_4_m_headland_is_evaded_with_half_a_metre():
    """An AGV drives south along the cart's line in the 4 m west headland and never turns into an
    aisle. The lattice cannot get the cart 1.3 m aside in time (its 1/8 m^-1 bound reaches that only
    over 8.8 m, where the AGV is met), so the stack gives way (StackConfig.give_way, ours): a quintic
    shift checked with the body's rectangle (0.10 m of slack between the AGV and the bed ends), a stop
    1 m into the offset lane, a wait until the AGV has passed, then back to the route; >= 0.5 m of
    footprint gap throughout."""
    f = Path(__file__).parent / "data" / "head_on.toml"
    rec, trace = run_episode(Job("stack", str(f), 0))
    assert not rec["collision"], rec["reasons"]
    assert rec["success"], rec["reasons"]
    assert rec["min_gap_agv_m"] >= 0.5, rec["min_gap_agv_m"]
    assert "give way" in {row["speed_reason"] for row in trace}
    # the judge's 0.5 m corridor round the task's route: stepping 1.3 m aside leaves it, by design
    assert rec["failure_types"] == ["off-route"], rec["failure_types"]


def test_the_paper_s_oncoming_scenario_brakes_and_does_not_give_way():
    """Section 5.4's oncoming AGV starts 3.5 m from the cart's front and turns away into an aisle: too
    close for a shift done before it arrives, so the stack brakes as the paper's does (Fig 15)."""
    from harness.runner import make_env
    from planners.stack import PaperStack

    env = make_env("oncoming")
    obs, info = env.reset(seed=0)
    stack = PaperStack()
    stack.reset(obs, info)
    done = False
    while not done:
        obs, _r, term, trunc, info = env.step(stack.act(obs, info))
        done = term or trunc or info["time_s"] > 6.0
    assert stack.give_ways == []
    assert not info.get("contact")


def test_give_way_settings_are_checked():
    from planners.stack import StackConfig

    for bad in ({"give_way_shift_m": (0.0,)}, {"give_way_delays_m": (-0.5,)}, {"give_way_heading_deg": 120.0},
                {"give_way_gap_m": -0.1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            StackConfig(**bad)
