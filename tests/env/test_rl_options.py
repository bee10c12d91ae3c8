"""The env's options for RL (issue 16): action_mode, observation blocks, criteria reward, info_level, route_start."""

import math
import pickle

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)
from greenspray_env import ActorSpec, GreenhouseEnv
from greenspray_env.actions import speed_setpoint, speed_to_accel_action
from greenspray_env.cart import CartConfig
from greenspray_env.env import MINIMAL_INFO_KEYS
from greenspray_env.observation import (
    OBJECT_FEATURES,
    RECOMMENDED_BLOCKS,
    ObservationAdapter,
    ObservationConfig,
)
from greenspray_env.reward import CriteriaRewardConfig, gap_speed_limit

ALL = {"observation": {"blocks": RECOMMENDED_BLOCKS}, "action_mode": "speed", "reward_mode": "criteria"}
STILL = {"start_jitter": (0.0, 0.0, 0.0)}


def test_defaults_are_v0():
    env = gym.make("GreenSpray/Greenhouse-v0")
    assert env.observation_space.shape == (64 + 10,)
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert {"perception", "safety", "route", "cart"} <= set(info)
    assert "progress" in info["reward_terms"] and "overspeed" not in info["reward_terms"]


def test_observation_space_grows_by_the_blocks_and_holds_every_observation():
    cfg = ObservationConfig(blocks=RECOMMENDED_BLOCKS)
    assert cfg.size == 4 * 8 + OBJECT_FEATURES * 4 + 2 + 1
    env = gym.make("GreenSpray/LateralCrossing-v0", **ALL)
    assert env.observation_space.shape == (74 + cfg.size,)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(80):
        assert env.observation_space.contains(obs)
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if term or trunc:
            break


@pytest.mark.parametrize("scenario", ["GreenSpray/LateralCrossing-v0", "GreenSpray/LeaderAgv-v0"])
def test_adapter_rebuilds_the_observation_on_the_default_env_bit_for_bit(scenario):
    """What the harness does for a model trained with blocks and speed actions: same episode, same vector."""
    blocks = ObservationConfig(blocks=RECOMMENDED_BLOCKS)
    e1, e0 = gym.make(scenario, **ALL), gym.make(scenario)
    o1, _ = e1.reset(seed=4)
    o0, i0 = e0.reset(seed=4)
    ad = ObservationAdapter(blocks, "speed", i0["cart_config"])
    ad.reset(i0)
    assert np.array_equal(ad.observe(o0, i0), o1)
    rng = np.random.default_rng(1)
    for _ in range(120):
        a = np.array([rng.uniform(-0.2, 0.6), rng.uniform(-0.3, 0.3)], np.float32)
        o1, _, t1, _, _ = e1.step(a)
        o0, _, t0, _, i0 = e0.step(ad.to_env_action(a, i0))
        assert np.array_equal(ad.observe(o0, i0), o1)
        assert t1 == t0
        if t1:
            break


def test_lookahead_points_lie_ahead_on_a_straight_route():
    env = gym.make("GreenSpray/Greenhouse-v0", observation=["lookahead"], **STILL)
    obs, _ = env.reset(seed=0)
    la = obs[74:].reshape(8, 4)
    d = np.asarray(ObservationConfig().lookahead_m)
    assert np.allclose(la[:, 0], d / 8.0, atol=1e-4)  # straight ahead, d metres
    assert np.allclose(la[:, 1], 0.0, atol=1e-4)
    assert np.allclose(la[:, 2:], [0.0, 1.0], atol=1e-5)  # same heading


def test_objects_block_nearest_first_relative_velocity_and_padding():
    actors = (
        ActorSpec("agv", ((9.5, 0.8), (26.0, 0.8)), 0.5, name="far"),
        ActorSpec("person", ((8.0, 1.2), (8.0, 0.4)), 0.8, name="near"),
    )
    env = gym.make("GreenSpray/Greenhouse-v0", actors=actors, observation=["objects"], **STILL)
    obs, info = env.reset(seed=0)
    ob = obs[74:].reshape(4, OBJECT_FEATURES)
    x, y = info["cart"]["x_m"], info["cart"]["y_m"]
    assert ob[0, 0] == 1 and ob[0, 7] == 1  # the person, nearer
    assert ob[0, 1] == pytest.approx((8.0 - x) / 8.0, abs=1e-5) and ob[0, 2] == pytest.approx((1.2 - y) / 8.0, abs=1e-5)
    assert ob[1, 0] == 1 and ob[1, 8] == 1  # then the AGV
    assert ob[1, 1] == pytest.approx((9.5 - x) / 8.0, abs=1e-5)
    assert np.all(ob[2:] == 0)  # padding
    for _ in range(15):
        obs, *_ = env.step(np.array([1.0, 0.0], np.float32))
    ob = obs[74:].reshape(4, OBJECT_FEATURES)
    v = env.unwrapped._cart.speed
    # the AGV drives away at 0.5 m/s ahead of the cart: relative velocity along x is 0.5 - v
    agv = ob[ob[:, 8] == 1][0]
    assert agv[3] == pytest.approx((0.5 - v) / 3.0, abs=1e-3)


def test_prev_action_and_cruise_blocks():
    env = gym.make("GreenSpray/Greenhouse-v0", observation=["prev_action", "cruise"])
    obs, info = env.reset(seed=0)
    assert np.array_equal(obs[74:76], [0, 0])
    assert obs[76] == pytest.approx(info["cruise_speed_mps"] / 1.5)
    obs, *_ = env.step(np.array([3.0, -0.25], np.float32))
    assert np.array_equal(obs[74:76], [1.0, -0.25])  # as applied: clipped


def test_speed_mode_tracks_the_setpoint_within_the_limits():
    cfg = CartConfig()
    assert speed_setpoint(-1.0, cfg) == 0.0 and speed_setpoint(1.0, cfg) == cfg.max_speed_mps
    env = gym.make("GreenSpray/Greenhouse-v0", action_mode="speed")
    env.reset(seed=0)
    speeds = []
    for _ in range(40):  # setpoint 0.75 m/s
        _, _, _, _, info = env.step(np.array([0.0, 0.0], np.float32))
        speeds.append(info["cart"]["speed_mps"])
        assert info["cart"]["accel_mps2"] <= cfg.max_accel_mps2 + 1e-9
    assert speeds[0] == pytest.approx(0.05, abs=1e-6)  # 0.5 m/s^2 for 0.1 s: the acceleration limit
    assert speeds[-1] == pytest.approx(0.75, abs=1e-6)
    for _ in range(5):
        _, _, _, _, info = env.step(np.array([-1.0, 0.0], np.float32))
        assert info["cart"]["accel_mps2"] >= -cfg.emergency_brake_mps2 - 1e-9
    assert info["cart"]["speed_mps"] == 0.0
    # a setpoint within one step's reach is asked for exactly
    assert speed_to_accel_action(0.0, 0.70, cfg, 0.1) == pytest.approx(0.5 / cfg.max_accel_mps2)


def test_gap_speed_limit_is_the_papers_rule():
    rc = CriteriaRewardConfig()
    assert gap_speed_limit(1.2, 1.1, rc) == 0.0 and gap_speed_limit(0.5, 1.1, rc) == 0.0
    assert gap_speed_limit(1.6, 1.1, rc) == pytest.approx(0.55)
    assert gap_speed_limit(2.0, 1.1, rc) == 1.1 and gap_speed_limit(math.inf, 1.1, rc) == 1.1


def test_criteria_reward_caps_progress_at_cruise_and_penalises_overspeed():
    env = gym.make("GreenSpray/Greenhouse-v0", reward_mode="criteria", action_mode="speed", **STILL)
    _, info = env.reset(seed=0)
    cruise = info["cruise_speed_mps"]
    for _ in range(60):  # full speed, 1.5 m/s, on an empty aisle
        _, r, _, _, info = env.step(np.array([1.0, 0.0], np.float32))
    t = info["reward_terms"]
    assert t["progress"] == pytest.approx(cruise * 0.1)  # 1.5 m/s counts as the cruise speed
    assert t["overspeed"] == pytest.approx(-3.0 * (1.5 - cruise) * 0.1)
    assert 0 < t["tracking"] <= 0.3 * cruise * 0.1
    assert r == pytest.approx(sum(t.values()))


def test_criteria_reward_contact_weight_and_overrides():
    env = gym.make("GreenSpray/Greenhouse-v0", reward_mode="criteria", reward={"contact": 80.0})
    assert env.unwrapped.reward_config.contact == 80.0
    with pytest.raises(ValueError, match="unknown criteria reward option"):
        gym.make("GreenSpray/Greenhouse-v0", reward_mode="criteria", reward={"lateral_per_m2": 1.0})
    with pytest.raises(ValueError, match="contact"):
        CriteriaRewardConfig(contact=-1.0)


def test_stall_truncation_only_with_the_way_clear():
    kw = {"reward_mode": "criteria", "reward": {"stall_truncate_s": 3.0}}
    env = gym.make("GreenSpray/Greenhouse-v0", **kw)
    env.reset(seed=0)
    steps = 0
    for _ in range(30):
        _, _, term, trunc, info = env.step(np.array([-1.0, 0.0], np.float32))
        steps += 1
        assert not term
        if trunc:
            break
    assert trunc and steps == 30 and info["stalled"]
    # standing behind a stopped AGV 1.5 m ahead is not a stall
    agv = (ActorSpec("agv", ((4.9, 0.8), (4.95, 0.8)), 0.01, name="parked"),)
    env = gym.make("GreenSpray/Greenhouse-v0", actors=agv, **kw, **STILL)
    env.reset(seed=0)
    for _ in range(60):
        _, _, _, trunc, info = env.step(np.array([-1.0, 0.0], np.float32))
        assert not trunc
    # off by default
    env = gym.make("GreenSpray/Greenhouse-v0", reward_mode="criteria")
    env.reset(seed=0)
    assert not any(env.step(np.array([-1.0, 0.0], np.float32))[3] for _ in range(100))


def test_minimal_info():
    env = gym.make("GreenSpray/Oncoming-v0", info_level="minimal", reward_mode="criteria")
    _, info = env.reset(seed=0)
    assert "route_xy" in info  # the reset info stays whole
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert set(info) == set(MINIMAL_INFO_KEYS)
    full = gym.make("GreenSpray/Oncoming-v0", reward_mode="criteria")
    full.reset(seed=0)
    _, _, _, _, fi = full.step(np.zeros(2, np.float32))
    assert fi["reward_terms"] == info["reward_terms"]


def test_route_start_fraction_and_random():
    env = gym.make("GreenSpray/Route-v0")
    _, info = env.reset(seed=0, options={"route_start": 0.5})
    assert info["route"]["s_m"] == pytest.approx(0.5 * info["route"]["length_m"], abs=0.5)
    starts = [env.reset(seed=s, options={"route_start": "random"})[1]["route"]["s_m"] for s in range(6)]
    assert len({round(s, 3) for s in starts}) == 6
    again = [env.reset(seed=s, options={"route_start": "random"})[1]["route"]["s_m"] for s in range(6)]
    assert starts == again
    for bad in (1.0, -0.1, "middle", True):
        with pytest.raises(ValueError, match="route_start"):
            env.reset(seed=0, options={"route_start": bad})


@pytest.mark.parametrize("observation", [{"blocks": "cruise"}, "cruise"])
def test_observation_blocks_as_one_string_are_refused_not_read_letter_by_letter(observation):
    with pytest.raises(TypeError, match="observation blocks must be a list of names, got the string 'cruise'"):
        GreenhouseEnv(observation=observation)
    from greenspray_env.observation import ObservationConfig

    with pytest.raises(TypeError, match="observation blocks must be a list of names, got the string 'cruise'"):
        ObservationConfig(blocks="cruise")


def test_route_start_says_why_it_cannot_start_there():
    """Oncoming at 0.5 of the route: the cart would fit, but stands 0.71 m from the AGV's start."""
    env = gym.make("GreenSpray/Oncoming-v0")
    with pytest.raises(ValueError, match=r"route_start=0.5: the start \(.*\) is 0.71 m from where agv 'agv' starts "
                                         r"\(.*\); route_start keeps 2.5 m from every actor's start") as e:
        env.reset(seed=1, options={"route_start": 0.5})
    assert "does not fit" not in str(e.value)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"action_mode": "velocity"}, "action_mode"),
        ({"reward_mode": "sparse"}, "reward_mode"),
        ({"info_level": "none"}, "info_level"),
        ({"observation": ["lidar2"]}, "unknown observation block"),
        ({"observation": {"blocks": ["objects"], "n_objects": 0}}, "n_objects"),
        ({"observation": {"blocks": ["lookahead"], "lookahead_m": (2.0, 1.0)}}, "lookahead_m"),
        ({"observation": {"kinds": ["objects"]}}, "unknown observation option"),
    ],
)
def test_bad_options_are_named(kw, match):
    with pytest.raises(ValueError, match=match):
        gym.make("GreenSpray/Greenhouse-v0", **kw)


def test_options_are_deterministic_and_pickle():
    def run(env):
        obs, _ = env.reset(seed=3)
        rng = np.random.default_rng(5)
        out = [obs]
        for _ in range(40):
            obs, r, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
            out.append(np.r_[obs, r])
        return np.concatenate(out)

    person = (ActorSpec("person", ((6.0, 0.4), (6.0, 1.25)), 0.8, name="walker"),)
    env = gym.make("GreenSpray/Greenhouse-v0", actors=person, **ALL, info_level="minimal")
    a = run(env)
    b = run(pickle.loads(pickle.dumps(env)))
    assert np.array_equal(a, b)


def test_the_env_gives_its_arrival_rule_at_reset():
    """The task's arrival rule (SimConfig's tolerances) is in the reset info, so a policy such as the
    stack can hold where the episode would end (planners/stack.py reads it)."""
    import gymnasium as gym

    from greenspray_env.env import SimConfig

    env = gym.make("GreenSpray/Route-v0", sim=SimConfig(goal_tolerance_m=0.1, goal_max_offset_m=0.4))
    _, info = env.reset(seed=0)
    assert info["arrival"] == {"to_go_m": 0.1, "offset_m": 0.4}
    env.close()
