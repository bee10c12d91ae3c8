"""Layout construction: an empty hall is a layout; a box or aisle with a non-finite number is
refused by name (not by a shapely/GEOS error from deep inside)."""

import math

import gymnasium as gym
import pytest

import greenspray_env  # noqa: F401
from greenspray_env import Box, build_layout
from greenspray_env.env import GreenhouseEnv
from greenspray_env.layout import Aisle, Layout, LayoutError
from greenspray_env.procedural import LayoutSpec, LayoutSpecError


def test_an_empty_hall_is_a_layout_the_env_drives():
    """A trial: Layout(beds=(), aisles=()) raised shapely's TypeError (an empty STRtree query)."""
    lay = Layout(hall_length_m=20.0, hall_width_m=10.0, beds=(), aisles=(), depot=Box(2.0, 2.0, 1.6, 1.2, name="depot"))
    assert lay.problems() == [] and lay.obstacles() == []
    env = GreenhouseEnv(layout=lay, route=[(2.0, 2.0), (15.0, 2.0)], start_pose=(2.0, 2.0, 0.0))
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step([0.5, 0.0])
    assert env.observation_space.contains(obs)


@pytest.mark.parametrize("field", ["bed_width_m", "pillar_size_m", "clutter_size_m"])
def test_a_spec_of_boxes_of_no_size_is_refused_by_name(field):
    with pytest.raises(LayoutSpecError, match=field) as e:
        LayoutSpec(**{field: (0.0, 0.0)})
    assert e.value.fields == [field]


@pytest.mark.parametrize(("where", "field"), [("x_m", "x_m"), ("width_m", "width_m"), ("heading_rad", "heading_rad")])
def test_a_box_with_nan_is_refused_naming_the_field(where, field):
    kw = dict(x_m=16.0, y_m=2.1, length_m=2.0, width_m=0.5, heading_rad=0.0, name="c")
    kw[where] = math.nan
    with pytest.raises(LayoutError, match=rf"clutter 'c' has a non-finite {field} = nan") as e:
        build_layout(clutter=[Box(**kw)])
    assert len(e.value.problems) == 1
    with pytest.raises(LayoutError, match=r"depot 'depot' has a non-finite y_m = inf"):
        build_layout(depot=Box(2.0, math.inf, 1.6, 1.2, name="depot"))
    house = build_layout()
    with pytest.raises(LayoutError, match=r"non-finite width_m = nan"):
        Layout(house.hall_length_m, house.hall_width_m, house.beds,
               (*house.aisles[:-1], Aisle(1.0, 4.0, 28.0, math.nan)))


@pytest.mark.parametrize("radius", [-1.0, math.nan, math.inf])
def test_a_bad_corner_radius_is_refused_by_name(radius):
    """A trial: corner_radius_m=-1 or NaN was used as 0 (no fillets), silently."""
    with pytest.raises(ValueError, match="corner_radius_m") as e:
        gym.make("GreenSpray/Greenhouse-v0", route=[(2.2, 1.0), (2.2, 6.0), (20.0, 6.0)], corner_radius_m=radius)
    assert len(str(e.value).splitlines()) == 1
