"""Bounds and physics checks (greenspray_env.limits): every probe of issue 15 is refused quickly with
a ScenarioError naming the field, whatever its numbers; nothing impossible loads."""

import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

import scenarios
from greenspray_env import build_layout
from greenspray_env.layout import LayoutError
from greenspray_env.limits import LIMITS, Limits
from scenarios import ScenarioError

DATA = Path(scenarios.loader.__file__).parent / "data"
GOOD = (DATA / "operator-following.toml").read_text()
BRAKING = (DATA / "forward-braking.toml").read_text()

AGV_ON_THE_CART = """
[[actors]]
name = "parked"
kind = "agv"
route = [[2.2, 2.2], [2.2, 4.0]]
speed_mps = 0.0
"""
TWO_AGVS = """
[[actors]]
name = "agv_a"
kind = "agv"
route = [[12.0, 3.4], [20.0, 3.4]]
speed_mps = 0.5

[[actors]]
name = "agv_b"
kind = "agv"
route = [[12.5, 3.4], [20.0, 3.4]]
speed_mps = 0.5
"""


def _refused(tmp_path, text, field, limits=None):
    """The file is refused with a ScenarioError naming ``field`` (a problem starts with it), in < 1 s of CPU."""
    p = tmp_path / "probe.toml"
    p.write_text(text)
    t0 = time.process_time()
    with pytest.raises(ScenarioError) as e:
        scenarios.load(p, limits=limits)
    cpu = time.process_time() - t0
    assert str(p) in str(e.value)
    assert any(q.startswith(field) for q in e.value.problems), (field, e.value.problems)
    assert cpu < 1.0, f"refusing took {cpu:.2f} s of CPU"
    return e.value


@pytest.mark.parametrize("value", ["1e6", "1e9", "1e300", "1801.0"])
def test_an_endless_episode_is_refused(tmp_path, value):
    err = _refused(tmp_path, GOOD.replace("episode_length_s = 16.0", f"episode_length_s = {value}"), "episode_length_s")
    assert "1800" in str(err)


def test_a_huge_integer_is_refused_not_overflowed(tmp_path):
    _refused(tmp_path, GOOD.replace("episode_length_s = 16.0", "episode_length_s = " + "9" * 400), "episode_length_s")


def test_a_hundred_thousand_beds(tmp_path):
    text = GOOD.replace("[cart]\n", "[layout]\nn_beds = 100000\n\n[cart]\n", 1)
    _refused(tmp_path, text, "layout.n_beds")


def test_a_hall_too_long(tmp_path):
    text = GOOD.replace("[cart]\n", "[layout]\nbed_length_m = 1e6\n\n[cart]\n", 1)
    _refused(tmp_path, text, "layout.bed_length_m")
    text = GOOD.replace("[cart]\n", "[layout]\nbed_length_m = 290.0\nheadland_width_m = 10.0\n\n[cart]\n", 1)
    err = _refused(tmp_path, text, "layout")
    assert "at most 300 m a side" in str(err)


@pytest.mark.parametrize("value", ["6e6", "6000000", "1e300"])
def test_a_route_waypoint_far_away(tmp_path, value):
    text = GOOD.replace("waypoints = [[2.2, 1.0], [2.2, 12.5]]", f"waypoints = [[2.2, 1.0], [2.2, {value}]]")
    err = _refused(tmp_path, text, "route.waypoints")
    assert "outside the hall" in str(err)


def test_an_actor_waypoint_far_away(tmp_path):
    text = GOOD.replace("route = [[2.2, 5.405], [2.2, 13.5]]", "route = [[2.2, 5.405], [2.2, 6e6]]")
    _refused(tmp_path, text, "actors[0].route[1]")


@pytest.mark.parametrize("cut_after", ["[route]\n", "[cart]\n", "[[actors]]\n", "[[actors.events]]\n"])
def test_a_truncated_file(tmp_path, cut_after):
    text = GOOD[: GOOD.index(cut_after) + len(cut_after)]
    field = {"[route]\n": "route.waypoints", "[cart]\n": "cart.start_x_m"}.get(cut_after, "actors[0]")
    _refused(tmp_path, text, field)


def test_a_truncated_file_is_refused_under_python_dash_O(tmp_path):
    # the loader's checks are not asserts: python -O, which drops asserts, refuses it the same way
    p = tmp_path / "cut.toml"
    p.write_text(GOOD[: GOOD.index("[route]\n") + len("[route]\n")])
    code = (
        "import sys, scenarios\n"
        f"try:\n    scenarios.load({str(p)!r})\nexcept scenarios.ScenarioError as e:\n"
        "    print(e.problems); sys.exit(3)\n"
    )
    root = Path(__file__).resolve().parents[2]
    r = subprocess.run([sys.executable, "-O", "-c", code], capture_output=True, text=True, cwd=root, timeout=120)
    assert r.returncode == 3, (r.stdout, r.stderr)
    assert "route.waypoints: missing field" in r.stdout


def test_an_actor_on_top_of_the_cart_at_t0(tmp_path):
    err = _refused(tmp_path, GOOD + AGV_ON_THE_CART, "actors[1].route[0]")
    assert "stands on the cart's start footprint at t = 0" in str(err)


def test_a_person_on_the_cart_only_at_the_end_of_its_offset_range(tmp_path):
    # nominal start 0.75 m clear of the front bumper (y = 2.595 + 0.3 radius); the offset reaches it
    text = GOOD.replace("route = [[2.2, 5.405], [2.2, 13.5]]", "route = [[2.2, 3.65], [2.2, 13.5]]")
    text = text.replace("offset_y_range_m = [-0.1, 0.1]", "offset_y_range_m = [-1.0, 0.1]")
    _refused(tmp_path, text, "actors[0].route[0]")
    assert scenarios.load(_write(tmp_path, text.replace("[-1.0, 0.1]", "[-0.1, 0.1]"))).actors


def _write(tmp_path, text, name="ok.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_two_agvs_overlapping_at_t0(tmp_path):
    err = _refused(tmp_path, GOOD + TWO_AGVS, "actors[2].route[0]")
    assert "overlaps actors[1] 'agv_a' at t = 0" in str(err)
    apart = (GOOD + TWO_AGVS).replace("[[12.5, 3.4], [20.0, 3.4]]", "[[14.0, 3.4], [20.0, 3.4]]")
    assert len(scenarios.load(_write(tmp_path, apart)).actors) == 3


def test_cruise_faster_than_the_cart(tmp_path):
    err = _refused(tmp_path, GOOD.replace("cruise_speed_kmh = 4.0", "cruise_speed_kmh = 40.0"), "cart.cruise_speed_kmh")
    assert "max_speed_mps = 1.5 m/s" in str(err)


def test_start_speed_faster_than_the_cart(tmp_path):
    _refused(tmp_path, GOOD.replace("start_speed_kmh = 4.0", "start_speed_kmh = 90.0"), "cart.start_speed_kmh")


def test_the_cart_limit_follows_its_config(tmp_path):
    from greenspray_env import CartConfig

    p = _write(tmp_path, GOOD.replace("cruise_speed_kmh = 4.0", "cruise_speed_kmh = 5.0"))
    assert scenarios.load(p).cruise_speed_mps == pytest.approx(5.0 / 3.6)
    with pytest.raises(ScenarioError, match="cart.cruise_speed_kmh"):
        scenarios.load(p, cart_config=CartConfig(max_speed_mps=1.2))


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("speed_mps = 0.6\nspeed_range_mps = [0.55, 0.65]", "speed_mps = 1e29", "actors[0].speed_mps"),
        ("speed_range_mps = [0.55, 0.65]", "speed_range_mps = [0.55, 3.5]", "actors[0].speed_range_mps"),
        ("speed_mps = 0.8\n", "speed_mps = 40.0\n", "actors[0].events[0].speed_mps"),
        ("value = -1.2 ", "value = -500.0 ", "actors[0].events[0].value"),
        ("radius_m = 0.3", "radius_m = 5.0", "actors[0].radius_m"),
        ("time_s = 4.5 ", "time_s = 1e300 ", "actors[0].events[0].time_s"),
    ],
)
def test_an_impossible_person(tmp_path, old, new, field):
    assert old in GOOD
    _refused(tmp_path, GOOD.replace(old, new), field)


def test_an_agv_faster_than_agvs_go(tmp_path):
    _refused(tmp_path, BRAKING.replace("speed_mps = 0.5\n", "speed_mps = 2.5\n"), "actors[0].speed_mps")
    _refused(tmp_path, BRAKING.replace("length_m = 1.0\n", "length_m = 60.0\n"), "actors[0].length_m")


def test_a_cart_far_from_its_route(tmp_path):
    text = GOOD.replace("start_x_m = 2.2\n", "start_x_m = 30.2\n").replace("start_y_m = 1.6 ", "start_y_m = 1.0 ")
    err = _refused(tmp_path, text, "cart.start_x_m/start_y_m")
    d = float(re.search(r"is ([0-9.]+) m from the route", str(err)).group(1))
    assert 28.0 <= d <= 28.2  # the farthest corner of the start ranges


def test_too_many_actors_or_events(tmp_path):
    many = GOOD + "".join(
        f'\n[[actors]]\nname = "p{i}"\nkind = "person"\nroute = [[20.0, 13.8]]\nspeed_mps = 0.0\n' for i in range(2_000)
    )
    _refused(tmp_path, many, "actors")
    events = "".join(f'\n[[actors.events]]\ntime_s = {14.0 + i / 1000}\naction = "stop"\n' for i in range(500))
    _refused(tmp_path, GOOD + events, "actors[0].events")


def test_a_huge_file_is_refused_before_it_is_parsed(tmp_path):
    text = GOOD + "# padding\n" * 30_000
    assert len(text.encode()) > LIMITS.max_file_bytes
    err = _refused(tmp_path, text, "file")
    assert "bytes" in str(err)


def test_the_script_check_has_a_budget_and_says_so(tmp_path):
    err = _refused(tmp_path, BRAKING, "actors[0].events", limits=Limits(max_script_check_steps=500))
    assert "500 simulated steps" in str(err)


def test_an_actor_standing_for_good_costs_no_budget(tmp_path):
    # a person who stands still all episode is simulated for one step per draw, not 16 s
    text = GOOD + '\n[[actors]]\nname = "still"\nkind = "person"\nroute = [[20.0, 13.8]]\nspeed_mps = 0.0\n'
    base = scenarios.load(_write(tmp_path, GOOD))
    sc = scenarios.load(_write(tmp_path, text, "still.toml"), limits=Limits(max_script_check_steps=2_000))
    assert len(sc.actors) == len(base.actors) + 1


def test_the_bundled_files_sit_well_inside_the_limits():
    for name in scenarios.available():
        sc = scenarios.load(name)
        assert sc.episode_length_s <= LIMITS.max_episode_s / 5
        assert sc.cruise_speed_mps <= 1.5


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_beds": 100_000},
        {"n_beds": 2.5},
        {"bed_length_m": 1e9},
        {"aisle_width_m": float("nan")},
        {"headland_width_m": 1e300},
        {"pillar_size_m": -1.0},
        {"bed_length_m": 280.0, "headland_width_m": 20.0},
    ],
)
def test_build_layout_refuses_out_of_bounds_parameters(kwargs):
    t0 = time.process_time()
    with pytest.raises(LayoutError) as e:
        build_layout(**kwargs)
    assert time.process_time() - t0 < 1.0
    assert any(k in str(e.value) for k in (*kwargs, "at most 300 m a side"))
