"""A new user's trial, writing their own scenario files: a coverage task that sprays only some
aisles, a nominal speed beside its range, a route with sharp corners, a narrow headland, clutter
moved onto a bed. Each is judged or refused consistently, naming the field at fault."""

from pathlib import Path

import numpy as np
import pytest

import scenarios
from scenarios import ScenarioError, criteria
from scenarios.criteria import judge
from scenarios.record import Episode

DATA = Path(scenarios.loader.__file__).parent / "data"
OURS = Path(__file__).parent / "data"
THREE = OURS / "coverage-three-aisles.toml"  # the trial's file: aisles 0..3, its route sprays 0, 1, 2
OPERATOR = (DATA / "operator-following.toml").read_text()
ROUTE = (DATA / "route.toml").read_text()
BRAKING = (DATA / "forward-braking.toml").read_text()


def _refused(tmp_path, text, name="mine.toml"):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(ScenarioError) as e:
        scenarios.load(p)
    assert str(p) in str(e.value)
    return e.value.problems


def _driven(route, stop_at_y=None):
    """A record of a cart driving ``route`` (its samples, one a step), up to where it first reaches
    ``stop_at_y`` (the whole route without it)."""
    steps = []
    for k, (x, y) in enumerate(np.asarray(route.xy)):
        if stop_at_y is not None and abs(y - stop_at_y) < 1e-6 and x > 16.0:
            break
        steps.append({"time_s": 0.1 * (k + 1), "x_m": float(x), "y_m": float(y), "speed_mps": 1.1, "contact": None,
                      "long_gap_m": float("inf"), "is_success": False})
    return steps


# ---------------------------------------------------------------------- 1. coverage of some aisles
def test_coverage_judges_the_aisles_its_own_route_traverses():
    """The trial: a 3-bed house (aisles 0..3) whose task's route sprays aisles 0, 1 and 2 was accepted,
    then every policy failed "aisle 3 (y = 8.6 m) 0 % covered". The criterion now judges the aisles
    the route traverses (by its own measure) and the record says which."""
    sc = scenarios.load(THREE)
    assert len(sc.layout.aisles) == 4
    steps = _driven(sc.route)
    for v in (judge(sc, steps), judge("coverage", steps, sc.nominal()),  # the scenario's route, the episode's
              judge(sc, Episode(steps, layout=sc.layout))):  # the harness's call: judge(scenario, episode)
        assert v.passed, v.failures
        assert [v.figures[f"judged_aisle{i}"] for i in range(4)] == [1.0, 1.0, 1.0, 0.0]
        assert v.figures["aisle3_covered"] == 0.0
        assert any("not judged" in n and "aisle 3 (y = 8.6 m)" in n for n in v.notes), v.notes
    assert criteria.route_aisles(sc.layout.aisles, sc.route) == (0, 1, 2)


def test_coverage_still_fails_an_aisle_of_its_route_missed():
    sc = scenarios.load(THREE)
    v = judge(sc, _driven(sc.route, stop_at_y=6.0))  # stops halfway along aisle 2
    assert not v.passed
    assert [t for t, _ in v.failures] == ["aisle missed"], v.failures
    (reason,) = v.reasons
    assert "aisle 2 (y = 6.0 m)" in reason and "aisle 3" not in reason, reason


def test_bundled_coverage_judges_every_aisle_as_before():
    sc = scenarios.load("coverage")
    v = judge(sc, _driven(sc.route))
    assert v.passed and v.notes[-1] == "all 6 aisles traversed"
    assert all(v.figures[f"judged_aisle{i}"] == 1.0 for i in range(6))
    half = _driven(sc.route, stop_at_y=8.6)  # the old wording, every aisle being judged
    assert any(r.startswith("not every aisle traversed: aisle 3 (y = 8.6 m)") for r in judge(sc, half).reasons)
    # a criteria name and a bare record (no route to read): every aisle, as before
    assert judge("coverage", _driven(scenarios.load(THREE).route)).figures["judged_aisle3"] == 1.0
    assert criteria.route_aisles(sc.layout.aisles, sc.route) == tuple(range(6))


def test_a_coverage_route_that_traverses_no_aisle_is_refused(tmp_path):
    text = THREE.read_text().replace(
        "waypoints = [[2.0, 0.8], [30.3, 0.8], [30.3, 3.4], [1.7, 3.4], [1.7, 6.0], [29.0, 6.0]]",
        "waypoints = [[2.0, 0.8], [14.0, 0.8]]",  # half of aisle 0
    )
    problems = _refused(tmp_path, text)
    assert any(p.startswith("route.waypoints: the coverage task's route traverses no aisle") for p in problems)


# ---------------------------------------------------------------------- 2. nominal speed and its range
def test_a_nominal_speed_outside_its_range_names_the_actor_and_both_fields(tmp_path):
    problems = _refused(tmp_path, OPERATOR.replace("speed_mps = 0.6\n", "speed_mps = 0.9\n", 1))
    assert ("actors[0].speed_range_mps: [0.55, 0.65] does not contain the nominal value 0.9 of actors[0].speed_mps "
            "('operator')") in problems, problems


def test_with_a_range_the_nominal_speed_changes_no_drawn_episode(tmp_path):
    """What README says: drawn episodes take the speed from the range; the nominal is nominal()'s."""
    p = tmp_path / "mine.toml"
    p.write_text(OPERATOR.replace("speed_mps = 0.6\n", "speed_mps = 0.65\n", 1))
    mine, bundled = scenarios.load(p), scenarios.load("operator-following")
    for seed in range(5):
        a, b = mine.sample(None, scenario_seed=seed), bundled.sample(None, scenario_seed=seed)
        assert a.actors[0].speed_mps == b.actors[0].speed_mps
    assert mine.nominal().actors[0].speed_mps == 0.65 and bundled.nominal().actors[0].speed_mps == 0.6


# ---------------------------------------------------------------------- 3. sharp corners
@pytest.mark.parametrize("corner", ["corner_radius_m = 0.0", "corner_radius_m = 0", ""])
def test_a_route_with_real_corners_and_radius_zero_is_refused_like_a_small_radius(tmp_path, corner):
    problems = _refused(tmp_path, ROUTE.replace("corner_radius_m = 1.3", corner))
    (p,) = [p for p in problems if p.startswith("route.corner_radius_m:")]
    assert "turns 90 deg at (2.2, 11.2)" in p and "more than the 5 deg" in p and "1.13 m turning radius" in p, p
    # the rule for a small radius, which 0 now follows
    assert any(p.startswith("route.corner_radius_m: 0.5 m is tighter than the cart's turning radius")
               for p in _refused(tmp_path, ROUTE.replace("corner_radius_m = 1.3", "corner_radius_m = 0.5")))


def test_radius_zero_still_takes_a_straight_route_or_a_slight_nudge(tmp_path):
    for name in ("lateral-crossing", "forward-braking", "codirectional", "oncoming", "operator-following",
                 "leader-agv"):
        assert scenarios.load(name).route.corner_radius_m == 0.0
    p = tmp_path / "nudged.toml"  # a 3 degree nudge at (2.2, 6.0): 6.5 m on, 0.34 m aside
    p.write_text(OPERATOR.replace("waypoints = [[2.2, 1.0], [2.2, 12.5]]",
                                  "waypoints = [[2.2, 1.0], [2.2, 6.0], [2.54, 12.5]]"))
    assert scenarios.load(p).route.corner_radius_m == 0.0


# ---------------------------------------------------------------------- 4. the depot's headland
def test_a_headland_too_narrow_for_the_depot_names_headland_width_and_its_least_value(tmp_path):
    """The trial: headland_width_m = 1.5 was told "layout: depot at (0.75, 0.8) is not inside the
    hall", a key the file cannot set."""
    text = BRAKING.replace("[cart]", "[layout]\nheadland_width_m = 1.5\n\n[cart]", 1)
    text = text.replace("27.5, 3.4]", "20.0, 3.4]")  # the route and the trolley end at x = 20
    problems = _refused(tmp_path, text)
    assert problems == ["layout.headland_width_m: 1.5 m is too narrow for the depot, which sits in the headland "
                        "(centred 0.75 m from the end wall, 1.6 m long along the beds: it would reach into the wall "
                        "and the beds); at least 1.6 m"], problems
    p = tmp_path / "wide.toml"
    p.write_text(text.replace("headland_width_m = 1.5", "headland_width_m = 1.6"))
    assert scenarios.load(p).layout.headland_width_m == 1.6


# ---------------------------------------------------------------------- 5. clutter named by its entry
def test_clutter_moved_onto_a_bed_is_named_by_its_entry(tmp_path):
    text = ROUTE.replace("x_m = 1.2\ny_m = 13.6", "x_m = 10.0\ny_m = 12.5")  # tray_stack_north, on bed 4
    assert _refused(tmp_path, text) == ["layout.clutter[2]: bed 'bed4' overlaps clutter 'tray_stack_north'"]
    on_depot = ROUTE.replace("x_m = 0.6\ny_m = 3.0", "x_m = 2.0\ny_m = 1.5")  # tray_stack_south, on the depot
    (p,) = [p for p in _refused(tmp_path, on_depot) if "depot" in p]
    assert p.startswith("layout.clutter[1]: depot at (2.0, 0.8) is inside clutter 'tray_stack_south'"), p
