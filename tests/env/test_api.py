"""The Gymnasium face: checkers on every id, determinism, pickling, bad actions."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import greenspray_env  # noqa: F401  (registers the ids)
from greenspray_env import ActorEvent, ActorSpec

# Scenario-v0 and Procedural-v0 need an argument (scenario=, template=); every id they stand for is here
IDS = sorted(
    i for i in gym.registry
    if i.startswith("GreenSpray/") and i not in ("GreenSpray/Scenario-v0", "GreenSpray/Procedural-v0")
)
ACTORS = (
    ActorSpec("person", ((12.0, 0.4), (12.0, 1.2)), 0.8, start_time_s=1.0, name="walker"),
    ActorSpec(
        "agv", ((16.0, 0.8), (26.0, 0.8)), 0.5, events=(ActorEvent(3.0, "stop"), ActorEvent(5.0, "go")), name="agv"
    ),
)


def rollout(env, seed, n=60, action_seed=123):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [obs.copy()]
    for _ in range(n):
        obs, r, term, trunc, info = env.step(rng.uniform(-0.3, 1.0, 2).astype(np.float32))
        out.append(np.r_[obs, r, term, trunc, info["safety"]["long_gap_m"], info["cost"]])
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker(env_id):
    env = gym.make(env_id)
    gym_check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_checker(env_id):
    sb3_check_env(gym.make(env_id).unwrapped, warn=True)


def test_greenhouse_id_has_a_time_limit():
    assert gym.spec("GreenSpray/Greenhouse-v0").max_episode_steps > 0


def test_same_seed_same_episode_bit_for_bit():
    a = rollout(gym.make("GreenSpray/Greenhouse-v0", actors=ACTORS), seed=7)
    b = rollout(gym.make("GreenSpray/Greenhouse-v0", actors=ACTORS), seed=7)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)


def test_different_seeds_differ():
    a = rollout(gym.make("GreenSpray/Greenhouse-v0"), seed=1, n=5)
    b = rollout(gym.make("GreenSpray/Greenhouse-v0"), seed=2, n=5)
    assert not np.array_equal(a[0], b[0])


def test_pickle_round_trip_continues_identically():
    env = gym.make("GreenSpray/Greenhouse-v0", actors=ACTORS).unwrapped
    env.reset(seed=3)
    for _ in range(20):
        env.step(np.array([0.8, 0.1], dtype=np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        o1, r1, *_rest1, i1 = env.step(np.array([0.5, -0.1], dtype=np.float32))
        o2, r2, *_rest2, i2 = clone.step(np.array([0.5, -0.1], dtype=np.float32))
        assert np.array_equal(o1, o2) and r1 == r2
        assert i1["safety"] == i2["safety"]


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
def test_non_finite_action_raises(bad):
    env = gym.make("GreenSpray/Greenhouse-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array(bad, dtype=np.float32))


def test_wrong_action_shape_raises():
    env = gym.make("GreenSpray/Greenhouse-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))


def test_out_of_range_action_is_clipped():
    e1, e2 = gym.make("GreenSpray/Greenhouse-v0"), gym.make("GreenSpray/Greenhouse-v0")
    e1.reset(seed=0)
    e2.reset(seed=0)
    for _ in range(10):
        o1, *_ = e1.step(np.array([5.0, -7.0]))
        o2, *_ = e2.step(np.array([1.0, -1.0]))
    assert np.array_equal(o1, o2)


def test_step_before_reset_raises():
    env = greenspray_env.GreenhouseEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(2))


def test_config_overrides_through_make():
    env = gym.make("GreenSpray/Greenhouse-v0", cart={"max_speed_mps": 1.2}, sensors={"n_beams": 16})
    obs, _ = env.reset(seed=0)
    assert obs.shape == (26,)
    assert env.unwrapped.cart_config.max_speed_mps == 1.2
    with pytest.raises(ValueError, match="unknown cart option"):
        gym.make("GreenSpray/Greenhouse-v0", cart={"max_sped": 1.0})


def test_info_carries_perception_route_safety_and_reward_terms():
    env = gym.make("GreenSpray/Greenhouse-v0", actors=ACTORS)
    _, info = env.reset(seed=0)
    assert info["route_xy"].shape[1] == 2
    _, reward, *_, info = env.step(np.array([1.0, 0.0]))
    assert {p["kind"] for p in info["perception"]} <= {"person", "agv"}
    assert all(
        {"x_m", "y_m", "vx_mps", "vy_mps", "length_m", "width_m", "track_id"} <= set(p) for p in info["perception"]
    )
    assert reward == pytest.approx(sum(info["reward_terms"].values()))
    for key in ("gap_person_m", "gap_agv_m", "gap_crops_m", "long_gap_m"):
        assert key in info["safety"]
    assert info["cost"] in (0.0, 1.0)


def test_unwrapped_exposes_read_only_map():
    env = gym.make("GreenSpray/Greenhouse-v0")
    env.reset(seed=0)
    u = env.unwrapped
    assert u.layout.bounds_m == (0.0, 0.0, 32.0, 14.6)
    with pytest.raises(ValueError):
        u.route.xy[0, 0] = 1.0
    with pytest.raises(AttributeError):
        u.cart_config.wheelbase_m = 1.0


def test_rgb_array_render_needs_no_display():
    env = gym.make("GreenSpray/Greenhouse-v0", render_mode="rgb_array", actors=ACTORS)
    env.reset(seed=0)
    env.step(np.array([1.0, 0.0]))
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    # beds are drawn green somewhere, the cart orange somewhere
    assert (np.all(img == (76, 145, 65), axis=2)).sum() > 1000
    assert (np.all(img == (220, 120, 20), axis=2)).sum() > 100
