"""A config set mid-episode takes effect from the next step, whole, in the single env and in the native
vector env alike (a trial found the single env applying a new ``cart_config`` only to the action's
scaling, the cart keeping its old limits, and a new ``sensor_config`` normalising the old lidar's
ranges by the new range, outside the observation space); what cannot change mid-episode is refused."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)
from greenspray_env import CartConfig, SafetyConfig, SensorConfig, SimConfig
from greenspray_env.env import CONFIG_NAMES
from greenspray_env.reward import CriteriaRewardConfig
from greenspray_env.vector import GreenhouseVectorEnv

ID = "GreenSpray/LeaderAgv-v0"
CHANGES = [
    ("cart_config", CartConfig(max_accel_mps2=0.05, max_speed_mps=1.2, max_steer_deg=20.0), {}),
    ("sensor_config", SensorConfig(max_range_m=4.0, perception_range_m=5.0), {}),
    ("safety_config", SafetyConfig(cost_gap_m=3.0), {}),
    ("reward_config", CriteriaRewardConfig(progress_per_m=7.0, overspeed_per_mps=9.0), {"reward_mode": "criteria"}),
]


def _run(name, value, kwargs, change_at=5, steps=60):
    """(single-env rows, vector rows, unchanged single-env rows): obs and reward per step of sub-env 0."""
    venv = GreenhouseVectorEnv(2, env_fn=lambda: gym.make(ID, **kwargs))
    env, plain = gym.make(ID, **kwargs), gym.make(ID, **kwargs)
    venv.reset(seed=[3, 4])
    env.reset(seed=3)
    plain.reset(seed=3)
    rows = {"single": [], "vector": [], "plain": []}
    a = np.array([0.6, 0.05], np.float32)
    for t in range(steps):
        if t == change_at:
            venv.set_attr(name, value)
            env.unwrapped.__setattr__(name, value)
        o, r, te, tr, _ = env.step(a)
        ov, rv, tev, trv, _ = venv.step(np.stack([a, a]))
        op, rp, tep, trp, _ = plain.step(a)
        rows["single"].append((o, r))
        rows["vector"].append((ov[0], rv[0]))
        rows["plain"].append((op, rp))
        assert (te, tr) == (tev[0], trv[0])
        if te or tr or tep or trp:
            break
    return rows


@pytest.mark.parametrize(("name", "value", "kwargs"), CHANGES, ids=[c[0] for c in CHANGES])
def test_a_config_set_mid_episode_acts_from_the_next_step_in_both_envs(name, value, kwargs):
    rows = _run(name, value, kwargs)
    for (o, r), (ov, rv) in zip(rows["single"], rows["vector"], strict=True):
        assert np.array_equal(o, ov) and r == rv
    pairs = zip(rows["single"], rows["plain"], strict=True)
    changed = [not (np.array_equal(o, op) and r == rp) for (o, r), (op, rp) in pairs]
    assert len(changed) > 20 and not any(changed[:5]) and any(changed[5:])  # it acted, not before it was made
    env = gym.make(ID, **kwargs)
    space = env.observation_space
    assert all(space.contains(o) for o, _ in rows["single"])  # (the sensor change left it with 1.46)


def test_the_cart_drives_on_its_new_limits():
    env = gym.make("GreenSpray/Greenhouse-v0")  # (no actors to run into)
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.array([1.0, 0.0], np.float32))
    env.unwrapped.cart_config = dataclasses.replace(env.unwrapped.cart_config, max_speed_mps=0.5)
    for _ in range(40):
        _, _, te, tr, info = env.step(np.array([1.0, 0.0], np.float32))
        assert not (te or tr)
    assert info["cart"]["speed_mps"] <= 0.5 + 1e-9


@pytest.mark.parametrize(("name", "field", "value"), [
    ("cart_config", "width_m", CartConfig(width_m=0.95)),
    ("sim_config", "control_hz", SimConfig(control_hz=25.0)),
])  # (a new beam count is a new observation space: refused at reset too, tests/env/test_config_changes.py)
def test_what_cannot_change_mid_episode_is_refused_by_name_and_applies_at_reset(name, field, value):
    env = gym.make(ID)
    env.reset(seed=0)
    env.step(np.array([0.5, 0.0], np.float32))
    setattr(env.unwrapped, name, value)
    with pytest.raises(ValueError, match=rf"{name}\.{field} changed mid-episode.*call reset\(\)"):
        env.step(np.array([0.5, 0.0], np.float32))
    venv = GreenhouseVectorEnv(2, env_fn=lambda: gym.make(ID))
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2), np.float32))
    with pytest.raises(ValueError, match=rf"{name}\.{field} changed mid-episode"):
        venv.set_attr(name, value)
    env.reset(seed=1)  # the next episode is built with it
    env.step(np.array([0.5, 0.0], np.float32))
    assert env.unwrapped._ep_configs[CONFIG_NAMES.index(name)] is value


# ------------------------------------------------------------------ what the observation took at construction
def _pair(env_id, n_steps, change, kwargs=None):
    """Sub-env 0 of a vector env and a single env changed by ``change(single env, vector env)`` after 5
    steps, and an unchanged single env: their observations per step."""
    kwargs = kwargs or {}
    venv = GreenhouseVectorEnv(2, env_fn=lambda: gym.make(env_id, **kwargs))
    env, plain = gym.make(env_id, **kwargs), gym.make(env_id, **kwargs)
    venv.reset(seed=[3, 4])
    env.reset(seed=3)
    plain.reset(seed=3)
    a = np.array([0.8, 0.0], np.float32)
    rows = []
    for t in range(n_steps):
        if t == 5:
            change(env, venv)
        o, _, te, tr, _ = env.step(a)
        ov, _, tev, trv, _ = venv.step(np.stack([a, a]))
        op, _, tep, trp, _ = plain.step(a)
        rows.append((o, ov[0], op))
        assert (te, tr) == (tev[0], trv[0])
        if te or tr or tep or trp:
            break
    return rows, env, venv


def test_new_curvature_lookahead_distances_act_from_the_next_step_in_both_envs():
    # they were read once, by the constructor: a new sim_config's curvature_lookahead_m was ignored (and
    # at reset too), while the README says a config set mid-episode acts from the next step, whole
    sim = SimConfig(curvature_lookahead_m=(2.0, 8.0, 14.0))

    def change(env, venv):
        env.unwrapped.sim_config = sim
        venv.set_attr("sim_config", sim)

    rows, env, venv = _pair("GreenSpray/Route-v0", 120, change)
    n = env.unwrapped.sensor_config.n_beams
    k = slice(n + 6, n + 9)  # the three curvature features
    assert all(np.array_equal(o, ov) for o, ov, _ in rows)
    changed = [not np.array_equal(o[k], op[k]) for o, _, op in rows]
    assert len(changed) > 20 and not any(changed[:5]) and any(changed[5:])
    u = env.unwrapped  # the features are the route's curvature at the new distances ahead
    r_min = u.cart_config.min_turn_radius_m
    want = [min(max(u._route.curvature_at_scalar(u._s + d) * r_min, -1.0), 1.0) for d in sim.curvature_lookahead_m]
    assert np.array_equal(rows[-1][0][k], np.float32(want))
    env.reset(seed=5)  # and the next episode keeps them
    venv.reset(seed=[5, 6])
    o, _, _, _, _ = env.step(np.array([0.8, 0.0], np.float32))
    ov, _, _, _, _ = venv.step(np.array([[0.8, 0.0], [0.8, 0.0]], np.float32))
    assert np.array_equal(o, ov[0]) and venv.step_counts["own_step"] == 0


def test_curvature_lookahead_distances_other_than_three_are_refused_by_name_changing_nothing():
    bad = SimConfig(curvature_lookahead_m=(1.0, 3.0))
    env = gym.make(ID)
    env.reset(seed=0)
    env.step(np.array([0.5, 0.0], np.float32))
    env.unwrapped.sim_config = bad
    with pytest.raises(ValueError, match=r"sim_config\.curvature_lookahead_m must hold exactly three distances"):
        env.step(np.array([0.5, 0.0], np.float32))
    with pytest.raises(ValueError, match=r"sim_config\.curvature_lookahead_m must hold exactly three distances"):
        env.reset(seed=1)
    venv = GreenhouseVectorEnv(2, env_fn=lambda: gym.make(ID))
    venv.reset(seed=0)
    before = venv.get_attr("sim_config")
    with pytest.raises(ValueError, match=r"sim_config\.curvature_lookahead_m must hold exactly three distances"):
        venv.set_attr("sim_config", bad)
    assert all(s is b for s, b in zip(venv.get_attr("sim_config"), before, strict=True))


def test_a_new_top_speed_rescales_the_cruise_block_from_the_next_step_in_both_envs():
    # the cruise block (cruise speed / top speed) kept the constructor's cart_config.max_speed_mps
    cart = CartConfig(max_speed_mps=1.2)

    def change(env, venv):
        env.unwrapped.cart_config = cart
        venv.set_attr("cart_config", cart)

    kwargs = {"observation": {"blocks": ["cruise"]}}
    rows, env, venv = _pair(ID, 30, change, kwargs)
    assert all(np.array_equal(o, ov) for o, ov, _ in rows)
    cruise = env.unwrapped.episode.cruise_speed_mps
    assert rows[4][0][-1] == np.float32(min(cruise / CartConfig().max_speed_mps, 1.0))
    assert all(o[-1] == np.float32(min(cruise / 1.2, 1.0)) != op[-1] for o, _, op in rows[5:])
    fresh = gym.make(ID, **kwargs)  # and at a reset, as in an env made with it
    fresh.unwrapped.cart_config = cart
    made = gym.make(ID, cart={"max_speed_mps": 1.2}, **kwargs)
    assert np.array_equal(fresh.reset(seed=2)[0], made.reset(seed=2)[0])
