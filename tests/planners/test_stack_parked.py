"""Parked vehicles (StackConfig.parked_after_s): a vehicle that stands still at one place while the
cart stands blocked by it is planned past as map geometry; a standing person never is."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from harness.runner import Job, make_env, run_episode
from planners.stack import PaperStack, StackConfig
from planners.types import PerceivedObject

PARKED = str(Path(__file__).parent / "data" / "route_parked_agv.toml")


def _drive(scenario: str, config: StackConfig, seed: int = 0) -> tuple[PaperStack, dict]:
    """The stack with ``config`` on ``scenario`` to the episode's end (its time limit, as the harness's)."""
    from scenarios import load

    env = make_env(scenario)
    obs, info = env.reset(seed=seed)
    stack = PaperStack(config)
    stack.reset(obs, info)
    for _ in range(load(scenario).max_steps):
        obs, _, term, trunc, info = env.step(stack.act(obs, info))
        if term or trunc or stack.failure is not None:
            break
    return stack, info


def test_an_agv_parked_beside_the_way_is_passed_after_the_wait():
    """A new user's trial: the stack stopped 1.3 m short of an AGV parked beside the way north and
    stood to the time limit; the blind cart passed. After parked_after_s it replans round the AGV on
    the map with it drawn in and passes it, without contact."""
    rec, _ = run_episode(Job("stack", PARKED, 0))
    assert rec["passed"], rec["reasons"]
    assert not rec["collision"]
    assert rec["min_gap_agv_m"] > 0.05
    stack, info = _drive(PARKED, StackConfig())
    assert len(stack.parked) == 1 and "agv (track 0) standing at (3.35, 9.90)" in stack.parked[0], stack.parked
    assert "since t = 0.0 s" in stack.parked[0]
    assert stack.replans and "blocked by a parked vehicle" in stack.replans[0], stack.replans


def test_without_parking_the_cart_waits_beside_the_parked_agv():
    stack, info = _drive(PARKED, StackConfig(parked_after_s=None))
    assert stack.parked == [] and stack.replans == []
    assert info["cart"]["y_m"] < 9.0  # stood short of the AGV to the end


def test_a_standing_person_is_never_planned_past_as_map_geometry(tmp_path):
    text = Path(PARKED).read_text().replace('kind = "agv"', 'kind = "person"')
    text = text.replace("length_m = 1.0\nwidth_m = 0.7\n", "")
    f = tmp_path / "route_standing_person.toml"
    f.write_text(text)
    stack, _ = _drive(str(f), StackConfig())
    assert stack.parked == []


def _stack_at_rest():
    from tests.planners.test_stack_recovery import _info

    stack = PaperStack()
    stack.reset(None, _info(2.0, 0.8, 0.0, [(2.0, 0.8), (8.0, 3.4)]))
    return stack


def test_a_parked_vehicle_is_an_object_again_once_it_moves():
    stack = _stack_at_rest()
    agv = PerceivedObject(x_m=6.0, y_m=2.4, length_m=1.0, width_m=0.7, kind="agv", track_id=3)
    stack._t = 0.0
    grid, seen = stack._parked_view([agv])
    assert grid is stack.grid and seen == [agv] and stack._standing[3] == (0.0, 6.0, 2.4)
    stack._parked[3] = stack._standing[3]  # as if taken as parked
    stack._t = 6.0
    grid, seen = stack._parked_view([agv])
    assert seen == [] and grid is not stack.grid
    assert any(name == "parked agv (track 3)" for name, _ in grid.named_obstacles)
    assert grid.clearance_at([[6.0, 2.4]])[0] == 0.0
    # still at its place (within parked_tolerance_m): the same grid, cached
    again, _ = stack._parked_view([replace(agv, x_m=6.03)])
    assert again is grid
    # moving again, or 0.2 m from its place: an object, planned round as before
    for moved in (replace(agv, vx_mps=0.5), replace(agv, x_m=6.2)):
        stack._parked[3] = stack._standing[3] = (0.0, 6.0, 2.4)
        grid, seen = stack._parked_view([moved])
        assert grid is stack.grid and seen == [moved] and 3 not in stack._parked


def test_a_person_standing_still_is_never_counted_as_parked():
    stack = _stack_at_rest()
    person = PerceivedObject(x_m=6.0, y_m=2.4, kind="person", track_id=1, radius_m=0.3)
    stack._t = 0.0
    stack._parked_view([person])
    assert stack._standing == {}


@pytest.mark.parametrize("bad", [{"parked_after_s": -1.0}, {"parked_after_s": float("nan")},
                                 {"parked_tolerance_m": 0.0}])
def test_parking_settings_are_checked(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        StackConfig(**bad)
