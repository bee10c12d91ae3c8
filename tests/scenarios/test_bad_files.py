"""Broken scenario files are refused at load time, naming the file, the field and the problem,
all problems in one message."""

from pathlib import Path

import pytest

import scenarios
from scenarios import ScenarioError

GOOD = (Path(scenarios.loader.__file__).parent / "data" / "operator-following.toml").read_text()


def _write(tmp_path, text, name="broken.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _refused(tmp_path, text):
    p = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as e:
        scenarios.load(p)
    assert str(p) in str(e.value)
    return e.value


def test_the_template_itself_loads(tmp_path):
    assert scenarios.load(_write(tmp_path, GOOD)).name == "operator-following"


def test_missing_field(tmp_path):
    err = _refused(tmp_path, GOOD.replace("speed_mps = 0.6\n", ""))
    assert any(p.startswith("actors[0].speed_mps: missing field") for p in err.problems), err.problems


def test_missing_table(tmp_path):
    text = GOOD.replace("[route]\n", "[unused]\n")
    err = _refused(tmp_path, text)
    assert any(p.startswith("route: missing table") for p in err.problems)
    assert any(p.startswith("unused: unknown key") for p in err.problems)


def test_wrong_type(tmp_path):
    err = _refused(tmp_path, GOOD.replace("episode_length_s = 16.0", 'episode_length_s = "sixteen"'))
    assert any(p.startswith("episode_length_s: must be a number, got str") for p in err.problems)


def test_unknown_key(tmp_path):
    err = _refused(tmp_path, GOOD.replace("radius_m = 0.3\n", "radius_m = 0.3\nraduis = 0.4\n"))
    assert any(p.startswith("actors[0].raduis: unknown key") for p in err.problems), err.problems


def test_negative_speed(tmp_path):
    err = _refused(
        tmp_path,
        GOOD.replace("speed_mps = 0.6\nspeed_range_mps = [0.55, 0.65]", "speed_mps = -0.6"),
    )
    assert any(p.startswith("actors[0].speed_mps: negative speeds are not allowed") for p in err.problems)


def test_negative_speed_in_a_range(tmp_path):
    err = _refused(tmp_path, GOOD.replace("speed_range_mps = [0.55, 0.65]", "speed_range_mps = [-0.1, 0.65]"))
    assert any(p.startswith("actors[0].speed_range_mps: negative speeds") for p in err.problems), err.problems


def test_range_must_contain_the_nominal_value(tmp_path):
    err = _refused(tmp_path, GOOD.replace("speed_range_mps = [0.55, 0.65]", "speed_range_mps = [0.7, 0.8]"))
    assert any("does not contain the nominal value 0.6" in p for p in err.problems)


def test_actor_starting_inside_a_bed(tmp_path):
    text = GOOD.replace("route = [[2.2, 5.405], [2.2, 13.5]]", "route = [[6.0, 4.7], [6.0, 13.5]]")
    err = _refused(tmp_path, text)
    assert any(p.startswith("actors[0].route[0]: the actor starts") and "bed 'bed1'" in p for p in err.problems)


def test_actor_starting_inside_a_bed_at_the_end_of_its_offset_range(tmp_path):
    # nominal start in aisle 2 (y = 6.0); an offset of up to 0.6 m puts the disc in bed 1 or 2
    text = GOOD.replace("route = [[2.2, 5.405], [2.2, 13.5]]", "route = [[6.0, 6.0], [2.2, 6.0]]")
    text = text.replace("offset_y_range_m = [-0.1, 0.1]", "offset_y_range_m = [-0.6, 0.6]")
    err = _refused(tmp_path, text)
    assert any(p.startswith("actors[0].route[0]") and ("inside bed" in p or "its body overlaps bed" in p)
               for p in err.problems), err.problems


def test_actor_route_through_a_bed(tmp_path):
    text = GOOD.replace("route = [[2.2, 5.405], [2.2, 13.5]]", "route = [[2.2, 5.405], [8.0, 8.6], [2.2, 13.5]]")
    err = _refused(tmp_path, text)
    assert any(p.startswith("actors[0].route[1]") and "runs through bed" in p for p in err.problems), err.problems


def test_actor_route_through_a_wall(tmp_path):
    text = GOOD.replace("route = [[2.2, 5.405], [2.2, 13.5]]", "route = [[2.2, 5.405], [2.2, 16.0]]")
    err = _refused(tmp_path, text)
    assert any(p.startswith("actors[0].route[1]") and "through a wall" in p for p in err.problems), err.problems


def test_cart_route_through_a_bed(tmp_path):
    text = GOOD.replace("waypoints = [[2.2, 1.0], [2.2, 12.5]]", "waypoints = [[2.2, 1.0], [2.2, 6.0], [20.0, 7.3]]")
    err = _refused(tmp_path, text)
    assert any(p.startswith("route.waypoints: the route runs through bed") for p in err.problems), err.problems


def test_cart_route_through_a_wall(tmp_path):
    text = GOOD.replace("waypoints = [[2.2, 1.0], [2.2, 12.5]]", "waypoints = [[2.2, 1.0], [2.2, 15.0]]")
    err = _refused(tmp_path, text)
    assert any(p.startswith("route.waypoints") and "through a wall" in p for p in err.problems), err.problems


def test_cart_route_ending_where_the_body_does_not_fit(tmp_path):
    # the corridor (half the cart's width round the line) stays in the 14.6 m hall, but the cart
    # standing at the end puts its front bumper 0.995 m beyond the rear axle, into the north wall
    text = GOOD.replace("waypoints = [[2.2, 1.0], [2.2, 12.5]]", "waypoints = [[2.2, 1.0], [2.2, 14.0]]")
    err = _refused(tmp_path, text)
    assert any(p.startswith("route.waypoints: the route ends at (2.20, 14.00), heading 90 deg") and
               "the hall's wall" in p for p in err.problems), err.problems
    # 0.1 m short of the wall it loads
    scenarios.load(_write(tmp_path, GOOD.replace("[2.2, 12.5]]", "[2.2, 13.5]]"), "ok.toml"))


def test_cart_starting_inside_a_bed(tmp_path):
    text = GOOD.replace("start_x_m = 2.2\n", "start_x_m = 6.0\n").replace("start_y_m = 1.6 ", "start_y_m = 2.1 ")
    err = _refused(tmp_path, text)
    assert any(p.startswith("cart.start_x_m/start_y_m") and "bed 'bed0'" in p for p in err.problems), err.problems


def test_event_time_past_the_episode_end(tmp_path):
    err = _refused(tmp_path, GOOD.replace("time_range_s = [4.2, 4.8]", "time_range_s = [4.2, 17.0]"))
    expected = "actors[0].events[0].time_s: the event at 17 s is past the episode end"
    assert any(p.startswith(expected) for p in err.problems), err.problems


def test_step_out_into_a_bed_is_caught_by_simulating_the_script(tmp_path):
    # a 3 m step to the right from the headland path runs into the bed ends at x = 4
    err = _refused(tmp_path, GOOD.replace("value = -1.2 ", "value = -3.0 "))
    assert any(p.startswith("actors[0].events: its scripted motion reaches an invalid place") for p in err.problems)


def test_unknown_event_action_and_kind(tmp_path):
    text = GOOD.replace('action = "step_out"', 'action = "dance"').replace('kind = "person"', 'kind = "cow"')
    err = _refused(tmp_path, text)
    assert any(p.startswith("actors[0].events[0].action: unknown action 'dance'") for p in err.problems)
    assert any(p.startswith("actors[0].kind: must be one of person, agv") for p in err.problems)


def test_corner_radius_tighter_than_the_cart_can_turn(tmp_path):
    err = _refused(tmp_path, GOOD.replace("corner_radius_m = 0.0", "corner_radius_m = 0.5"))
    assert any(p.startswith("route.corner_radius_m: 0.5 m is tighter") for p in err.problems)


def test_every_problem_in_one_message(tmp_path):
    text = (
        GOOD.replace("speed_mps = 0.6\nspeed_range_mps = [0.55, 0.65]", "speed_mps = -0.6")
        .replace("radius_m = 0.3\n", "radius_m = 0.3\nraduis = 0.4\n")
        .replace("episode_length_s = 16.0", 'episode_length_s = "sixteen"')
        .replace('criteria = "operator-following"', 'criteria = "vibes"')
        .replace("waypoints = [[2.2, 1.0], [2.2, 12.5]]", "waypoints = [[2.2, 1.0], [2.2, 15.0]]")
    )
    err = _refused(tmp_path, text)
    fields = [p.split(":")[0] for p in err.problems]
    for f in ("actors[0].speed_mps", "actors[0].raduis", "episode_length_s", "criteria", "route.waypoints"):
        assert f in fields, (f, err.problems)
    msg = str(err)
    assert msg.startswith(f"invalid scenario file {tmp_path / 'broken.toml'}:")
    assert msg.count("\n  - ") == len(err.problems) >= 5


def test_not_toml_at_all(tmp_path):
    err = _refused(tmp_path, "name = \n[[[")
    assert err.problems[0].startswith("not valid TOML")


def test_layout_override_errors_are_reported_under_layout(tmp_path):
    text = GOOD.replace("[cart]\n", "[layout]\naisle_width_m = 0.9\nn_beds = 0\n\n[cart]\n", 1)
    err = _refused(tmp_path, text)
    assert any(p.startswith("layout.n_beds: must be a whole number") for p in err.problems), err.problems
    text = GOOD.replace("[cart]\n", "[layout]\naisle_width_m = 0.9\n\n[cart]\n", 1)
    err = _refused(tmp_path, text)
    assert any(p.startswith("layout: aisle at y=") for p in err.problems), err.problems


@pytest.mark.parametrize("length", ["0.01", "0.04"])
def test_an_episode_shorter_than_one_control_step_is_refused(tmp_path, length):
    """It loaded, then every episode failed inside gymnasium's TimeLimit (max_episode_steps 0)."""
    err = _refused(tmp_path, GOOD.replace("episode_length_s = 16.0", f"episode_length_s = {length}"))
    assert any(p.startswith("episode_length_s: must last at least one control step (0.1 s") for p in err.problems)
    assert not any("max_episode_steps" in p for p in err.problems)


def test_a_byte_order_mark_is_read_past(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + GOOD.encode("utf-8"))
    assert scenarios.load(p).name == "operator-following"


LATERAL = (Path(scenarios.loader.__file__).parent / "data" / "lateral-crossing.toml").read_text()
GENERATED = LATERAL.replace("# [layout] absent: the default house", "[layout]\ngenerator = { seed = 7 }\n# the house")


@pytest.mark.parametrize(("old", "new", "says"), [
    ("speed_mps = 1.0", 'speed_mps = "fast"', "actors[0].speed_mps: must be a number, got str 'fast'"),
    ('name = "lateral-crossing"', 'name = "lateral-crossing"\nbogus_key = 1', "bogus_key: unknown key"),
])
def test_a_generated_layouts_file_names_its_own_fault_not_the_placement(tmp_path, old, new, says):
    """With ``[layout] generator``, a wrong type or an unknown key anywhere in the file was reported
    as "template ... found no valid placement on this layout" (a trial's finding)."""
    assert GENERATED != LATERAL and old in GENERATED
    assert scenarios.load(_write(tmp_path, GENERATED, "ok.toml")).name == "lateral-crossing"
    e = _refused(tmp_path, GENERATED.replace(old, new, 1))
    assert e.problems == [says] or (len(e.problems) == 1 and e.problems[0].startswith(says))
    assert "placement" not in str(e)


ROUTE = (Path(scenarios.loader.__file__).parent / "data" / "route.toml").read_text()
COVERAGE = (Path(scenarios.loader.__file__).parent / "data" / "coverage.toml").read_text()


def test_a_goal_task_without_the_time_to_drive_its_route_is_refused(tmp_path):
    """A trial: a 35 m route given 20 s, and a 2,706 m coverage on a 300 m generated house capped at
    the 1,800 s limit, were accepted: every policy failed on the file's account. A route or coverage
    task must leave the time to drive its route at its own cruise speed."""
    assert "episode_length_s = 60.0" in ROUTE
    assert scenarios.load(_write(tmp_path, ROUTE.replace("episode_length_s = 60.0", "episode_length_s = 33.0"),
                                 "ok.toml")).name == "route"  # 35.3 m at 4 km/h: 31.8 s
    e = _refused(tmp_path, ROUTE.replace("episode_length_s = 60.0", "episode_length_s = 20.0"))
    assert e.problems == ["episode_length_s: 20 s is too short to reach the goal: the route is 35.3 m, 32 s at the "
                          "cruise speed of 4 km/h (no policy driving the task as asked can pass)"], e.problems
    # an actor scenario is judged on its situation, not on reaching the route's end: no such check
    assert scenarios.load(_write(tmp_path, GOOD.replace("episode_length_s = ", "episode_length_s = 5.0 #"),
                                 "short.toml")).name == "operator-following"
    # on a generated house the template's placements are refused for it, and the refusal says so
    assert COVERAGE.count("\n[cart]\n") == 1
    gen = COVERAGE.replace("\n[cart]\n", "\n[layout]\ngenerator = { seed = 11, hall_length_m = [300.0, 300.0], "
                           "n_beds = [8, 8], hall_width_m = [20.0, 24.0], dead_end_probability = 0.0 }\n\n[cart]\n", 1)
    e = _refused(tmp_path, gen)
    assert "refused on episode_length_s: 1800 s is too short to reach the goal" in str(e), str(e)
    assert "(the template needs headlands at both ends)" in str(e)


def test_an_agv_parked_clear_of_a_bed_is_accepted_and_one_in_it_is_refused_by_its_body(tmp_path):
    """A trial: an AGV parked nose to a bed end, its body 0.2 m clear, was refused as "inside bed
    'bed3'": the start check used the disc of its half-diagonal. The check is its box along its first
    leg (what the simulation places), in the loader and in the env alike."""
    from harness.runner import Job, run_episode

    agv = ('\n[[actors]]\nname = "parked_agv"\nkind = "agv"\nlength_m = 1.0\nwidth_m = 0.7\n'
           "route = [[{x}, 9.9], [{x2}, {y2}]]\nspeed_mps = 0.0\n")
    ok = _write(tmp_path, ROUTE + agv.format(x=3.45, x2=3.45, y2=9.91), "ok.toml")  # heading north: x 3.10..3.80
    assert scenarios.load(ok).actors[0].name == "parked_agv"
    rec, _ = run_episode(Job("blind", str(ok), 0))  # the env takes it too
    assert "error" not in rec, rec
    e = _refused(tmp_path, ROUTE + agv.format(x=3.7, x2=3.71, y2=9.9))  # heading east: x 3.20..4.20, bed3 at 4.0
    assert any("its body (1 x 0.7 m, heading 0 deg) overlaps bed 'bed3'" in p for p in e.problems), e.problems


def test_corners_whose_fillets_shrink_below_the_turning_radius_are_refused(tmp_path):
    """A trial: the bundled route turned east into aisle 2 right after its swerve (1.2 m of leg) was
    accepted, its fillet cut to a 0.60 m arc (the cart's turning radius is 1.13 m): the blind cart hit
    bed2, the stack left the corridor, every policy failed. ``corner_radius_m = 0.6`` itself is refused;
    now so is a corner whose legs leave that fillet only 0.6 m."""
    old = "  [2.9, 7.2],\n  [2.2, 8.2],\n  [2.2, 11.2],   # turn east into aisle 4\n  [27.5, 11.2],  # its far end\n"
    assert old in ROUTE
    e = _refused(tmp_path, ROUTE.replace(old, "  [2.9, 6.0],\n  [27.5, 6.0],\n"))
    assert e.problems == ["route.waypoints: the corner at (2.9, 6) gets a 0.60 m arc, tighter than the cart's turning "
                          "radius (1.13 m): its legs (1.20 m, 24.60 m) leave room for only half of each to the 1.3 m "
                          "fillet (move the waypoints apart)"], e.problems


def test_a_body_overlap_on_a_straight_stretch_does_not_blame_a_corner(tmp_path):
    """A trial: every body-overlap refusal said "(its overhangs swing out at a corner)", also where
    the route runs straight (a crate in the middle of aisle 4)."""
    crate = '\n[[layout.clutter]]\nname = "crate"\nx_m = {x}\ny_m = {y}\nlength_m = 0.6\nwidth_m = 0.4\n'
    assert ROUTE.count("\n[cart]\n") == 1
    straight = ROUTE.replace("\n[cart]\n", crate.format(x=16.0, y=11.8) + "\n[cart]\n", 1)
    e = _refused(tmp_path, straight)
    body = [p for p in e.problems if "the cart's body following the route meets clutter 'crate'" in p]
    assert body and "on a straight stretch" in body[0] and "corner" not in body[0], e.problems
