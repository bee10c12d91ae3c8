"""A task given to the env's constructor (``layout``, ``route``, ``start_pose``, ``actors``) gets the
checks a scenario file gets from the loader, in the same words, naming the argument; a scenario
driven by a cart too slow for it is refused."""

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)
from greenspray_env import ActorSpec, GreenhouseEnv, LayoutError, build_layout, default_house
from greenspray_env.env import EpisodeSpec
from greenspray_env.route import route_from

DEFAULT_ROUTE_NOTE = "route: not given, so the default route (2, 0.8) -> (27.5, 0.8) of default_house() was used"


def _problems(**kw) -> list[str]:
    with pytest.raises(LayoutError) as e:
        GreenhouseEnv(**kw)
    return e.value.problems


@pytest.mark.parametrize("layout", [build_layout(bed_length_m=10), build_layout(beds_along="y")])
def test_the_default_route_on_another_layout_is_named_as_the_cause(layout):
    problems = _problems(layout=layout)
    assert problems[0].startswith(DEFAULT_ROUTE_NOTE) and "give route=" in problems[0]
    assert "route: the route's corridor (0.425 m either side) runs through a wall" in problems


@pytest.mark.parametrize("kw, expected", [
    ({"route": [(2.0, 0.8), (10.0, 0.8), (10.0, 3.0)]},
     "route: the route runs through bed 'bed0' (corridor 0.425 m either side)"),
    ({"route": [(2.0, 0.8), (2.0, 100.0)]}, "route: the route's corridor (0.425 m either side) runs through a wall"),
    ({"route": [(2.0, 0.8), (14.0, 0.8)], "start_pose": (2.0, 6.0, 0.0)},
     "start_pose: the start (1.70, 6.10) is 5.31 m from the route; the cart must start within 1 m of it"),
    ({"actors": [ActorSpec("person", ((10.0, 0.8), (10.0, 5.0)), 1.0, name="p")]},
     "actors[0].route[1]: the leg (10.0, 0.8) -> (10.0, 5.0) runs through bed 'bed0'"),
    ({"actors": [ActorSpec("agv", ((20.0, 0.8), (25.0, 0.8)), 50.0, name="a")]},
     "actors[0].speed_mps: 50 m/s is above 2 m/s, the fastest an AGV moves here (greenspray_env.limits)"),
    ({"actors": [ActorSpec("person", ((2.3, 0.8),), 0.0, name="p")]},
     "actors[0].route[0]: 'p' stands on the cart's start footprint at t = 0"),
])
def test_a_task_the_loader_would_refuse_is_refused_naming_the_argument(kw, expected):
    problems = _problems(**kw)
    assert any(p.startswith(expected) for p in problems), problems
    assert not any(p.startswith(DEFAULT_ROUTE_NOTE) for p in problems) or "route" not in kw


def test_good_tasks_still_build_and_a_person_may_walk_along_a_bed_edge():
    edge = ActorSpec("person", ((12.0, 0.3), (12.0, 1.3), (12.5, 1.3)), 0.8, name="crosser")  # 1.3 + 0.3 = 1.6
    for env in (GreenhouseEnv(), GreenhouseEnv(layout=default_house(), actors=[edge]),
                GreenhouseEnv(layout=build_layout(beds_along="y"), route=[(0.8, 2.0), (0.8, 27.5)])):
        env.reset(seed=0)


def test_a_cart_slower_than_the_scenario_is_refused():
    from scenarios.loader import ScenarioError

    with pytest.raises(ScenarioError, match=r"cart.start_speed_kmh: must be <= 2.88 \(the cart's top speed"):
        gym.make("GreenSpray/LateralCrossing-v0", cart={"max_speed_mps": 0.8})
    # any episode source: refused at reset, before the cart starts above its top speed
    spec = EpisodeSpec(default_house(), route_from([(2.0, 0.8), (20.0, 0.8)], 0.0), (2.0, 0.8, 0.0), 1.11)
    env = GreenhouseEnv(episodes=lambda rng, seed=None: spec, cart={"max_speed_mps": 0.8})
    with pytest.raises(LayoutError, match=r"start speed 1.110 m/s is above the cart's top speed"):
        env.reset(seed=0)
    ok = GreenhouseEnv(episodes=lambda rng, seed=None: spec)
    obs, _ = ok.reset(seed=0)
    assert ok.observation_space.contains(obs) and np.isclose(ok._cart.speed, 1.11)
