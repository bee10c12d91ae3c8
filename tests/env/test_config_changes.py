"""Config changes after construction (a new user's trial, trial 30): what the spaces are built on is
refused by name, a refused vector ``set_attr`` is kept by no sub-env, the constructor's checks run
again at reset, the cart's state is put inside a cart config's new limits at the change, and a
step after the time limit raises as after any other end."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import greenspray_env  # noqa: F401  (registers the ids)
from greenspray_env import CartConfig, SensorConfig, SimConfig
from greenspray_env.env import EpisodeTimeLimit, GreenhouseEnv
from greenspray_env.vector import GreenhouseVectorEnv

ID = "GreenSpray/Greenhouse-v0"


def _vec(env_id=ID, n=2):
    return GreenhouseVectorEnv(n, env_fn=lambda: gym.make(env_id))


def _one_line(excinfo) -> str:
    msg = str(excinfo.value)
    assert "\n" not in msg
    return msg


# ------------------------------------------------------------------ the beam count (the observation's size)
@pytest.mark.parametrize("n_beams", [32, 128])
def test_a_new_beam_count_is_refused_at_reset_naming_it_and_the_env_keeps_its_space(n_beams):
    env = gym.make(ID)
    env.reset(seed=0)
    u = env.unwrapped
    u.sensor_config = dataclasses.replace(u.sensor_config, n_beams=n_beams)
    with pytest.raises(ValueError, match=rf"sensor_config\.n_beams changed \(64 -> {n_beams}\).*make a new env") as e:
        env.reset(seed=0)
    _one_line(e)
    with pytest.raises(ValueError, match=r"sensor_config\.n_beams changed.*make a new env"):
        env.step(np.zeros(2, np.float32))  # mid-episode: the same answer (not "call reset()")
    u.sensor_config = SensorConfig()  # set back: the env runs on, in its space
    obs, _ = env.reset(seed=0)
    obs, *_ = env.step(np.zeros(2, np.float32))
    assert obs.shape == (74,) and env.observation_space.contains(obs)


def test_a_new_beam_count_is_refused_by_the_vector_env_before_and_after_reset():
    v = _vec()
    with pytest.raises(ValueError, match=r"sensor_config\.n_beams changed \(64 -> 32\).*make a new env"):
        v.set_attr("sensor_config", SensorConfig(n_beams=32))
    assert [c.n_beams for c in v.get_attr("sensor_config")] == [64, 64]
    obs, _ = v.reset(seed=0)
    with pytest.raises(ValueError, match=r"sensor_config\.n_beams changed \(64 -> 32\).*make a new env"):
        v.set_attr("sensor_config", SensorConfig(n_beams=32))
    obs, *_ = v.step(np.zeros((2, 2)))
    assert obs.shape == (2, 74) and v.observation_space.contains(obs)


# ------------------------------------------------------------------ a refused set_attr is kept by none
def test_a_refused_vector_set_attr_is_kept_by_no_sub_env_and_the_steps_run_on_unchanged():
    big = CartConfig(length_m=1.6, width_m=1.0)
    v, twin = _vec("GreenSpray/Oncoming-v0"), _vec("GreenSpray/Oncoming-v0")
    v.reset(seed=0)
    twin.reset(seed=0)
    before = v.get_attr("cart_config")
    a = np.array([[0.5, 0.1], [0.3, -0.1]])
    for _ in range(3):
        v.step(a), twin.step(a)
    with pytest.raises(ValueError, match=r"cart_config\.length_m changed mid-episode"):
        v.set_attr("cart_config", big)
    with pytest.raises(ValueError, match=r"cart_config\.length_m changed mid-episode"):
        v.set_attr("cart_config", [CartConfig(max_speed_mps=1.2), big])  # sub-env 0's value is fine, 1's not
    assert all(c is b for c, b in zip(v.get_attr("cart_config"), before, strict=True))
    for _ in range(20):
        o, r, te, tr, _ = v.step(a)
        ot, rt, tet, trt, _ = twin.step(a)
        assert np.array_equal(o, ot) and np.array_equal(r, rt) and np.array_equal(te, tet) and np.array_equal(tr, trt)


# ------------------------------------------------------------------ the constructor's checks at reset
def test_a_clock_that_could_tunnel_is_refused_at_reset_and_by_set_attr_as_by_the_constructor():
    tunnel = SimConfig(physics_hz=10.0, control_hz=10.0)
    with pytest.raises(ValueError, match="could move 0.150 m in one physics substep"):
        gym.make(ID, sim={"physics_hz": 10.0, "control_hz": 10.0})
    env = gym.make(ID)
    env.reset(seed=0)
    env.unwrapped.sim_config = tunnel
    with pytest.raises(ValueError, match=r"could move 0.150 m in one physics substep.*physics_hz") as e:
        env.reset(seed=0)
    _one_line(e)
    v = _vec()
    with pytest.raises(ValueError, match="could move 0.150 m in one physics substep"):
        v.set_attr("sim_config", tunnel)  # before reset: nothing else would stop it
    assert all(s == SimConfig() for s in v.get_attr("sim_config"))
    v.reset(seed=0)
    fast = CartConfig(max_speed_mps=6.0)  # the other half of the same check: 0.12 m per 50 Hz substep
    with pytest.raises(ValueError, match="could move 0.120 m"):
        v.set_attr("cart_config", fast)
    assert all(c == CartConfig() for c in v.get_attr("cart_config"))


# ------------------------------------------------------------------ the cart's state at a new cart config
def _lowered(change, steps, action):
    """Single env and vector sub-env 0 driven ``steps`` steps, then ``change(cart_config)`` set, then
    two steps: (single env's infos and obs after the change, vector's obs)."""
    env, v = gym.make(ID), _vec()
    env.reset(seed=0)
    v.reset(seed=[0, 1])
    a = np.array(action, np.float32)
    for _ in range(steps):
        _, _, te, tr, info = env.step(a)
        v.step(np.stack([a, a]))
        assert not (te or tr)
    new = change(env.unwrapped.cart_config)
    env.unwrapped.cart_config = new
    v.set_attr("cart_config", new)
    rows = []
    a2 = np.array([0.0, 1.0], np.float32)
    for _ in range(2):
        o, r, _, _, inf = env.step(a2)
        ov, rv, *_ = v.step(np.stack([a2, a2]))
        assert np.array_equal(o, ov[0]) and r == rv[0]  # the vector env does the same
        rows.append((o, inf))
    return info, rows, env.observation_space


def test_a_lower_steering_lock_puts_the_wheels_at_it_at_once_and_the_feature_stays_in_its_space():
    before, rows, space = _lowered(lambda c: dataclasses.replace(c, max_steer_deg=10.0), 20, [0.3, 1.0])
    assert before["cart"]["steer_rad"] > np.radians(30.0)
    for o, info in rows:
        assert space.contains(o) and o[65] == 1.0  # (2.9 before the fix)
        assert info["cart"]["steer_rad"] == np.radians(10.0)


def test_a_lower_top_speed_puts_the_speed_at_it_at_the_change_not_within_the_step():
    before, rows, space = _lowered(lambda c: dataclasses.replace(c, max_speed_mps=0.5), 32, [1.0, 0.0])
    assert before["cart"]["speed_mps"] == 1.5
    (o, info), _ = rows
    assert info["cart"]["speed_mps"] == 0.5 and info["cart"]["accel_mps2"] == 0.0
    # the whole step at the new top speed (0.05 m), not 1.5 -> 0.5 m/s within its first substep
    assert info["cart"]["odometer_m"] - before["cart"]["odometer_m"] == pytest.approx(0.05, abs=1e-12)
    assert space.contains(o)


# ------------------------------------------------------------------ a step after the time limit
def test_a_step_after_the_time_limit_raises_as_after_any_other_end():
    env = EpisodeTimeLimit(GreenhouseEnv(), max_episode_steps=3)
    env.reset(seed=0)
    for _ in range(3):
        *_, tr, _ = env.step(np.zeros(2, np.float32))
    assert tr
    with pytest.raises(RuntimeError, match=r"the episode has ended \(at step 3: the time limit.*call reset\(\)"):
        env.step(np.zeros(2, np.float32))
    env.reset(seed=1)
    env.step(np.zeros(2, np.float32))  # a new episode steps again


def test_a_scenario_id_raises_after_its_own_episode_length():
    env = gym.make("GreenSpray/Oncoming-v0")
    env.reset(seed=0)
    steps = env.unwrapped.episode_steps
    for t in range(steps):
        _, _, te, tr, _ = env.step(np.array([-1.0, 0.0], np.float32))
        assert not te and tr == (t == steps - 1)
    with pytest.raises(RuntimeError, match="the time limit"):
        env.step(np.array([-1.0, 0.0], np.float32))


# ------------------------------------------------------------------ the start arguments
@pytest.mark.parametrize(("kwargs", "name"), [
    ({"start_pose": (2.0, 0.8, float("nan"))}, "start_pose"),
    ({"start_pose": (2.0, 0.8)}, "start_pose"),
    ({"start_pose": 2.0}, "start_pose"),
    ({"start_jitter": (float("nan"), 0, 0)}, "start_jitter"),
    ({"start_jitter": (0.1, float("inf"), 0)}, "start_jitter"),
    ({"start_jitter": (0.1, "0", 0)}, "start_jitter"),
])
def test_a_bad_start_pose_or_jitter_is_refused_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=rf"^{name} must be three finite numbers") as e:
        gym.make(ID, **kwargs)
    _one_line(e)


# ------------------------------------------------------------------ render_fps
def test_render_fps_is_the_control_rate():
    assert gym.make(ID, sim={"physics_hz": 50.0, "control_hz": 25.0}).unwrapped.metadata["render_fps"] == 25
    assert gym.make(ID).unwrapped.metadata["render_fps"] == 10 == GreenhouseEnv.metadata["render_fps"]


# ------------------------------------------------------------------ the native vector env's scenario checks
def test_the_native_vector_env_checks_the_scenario_against_its_cart_as_the_single_env():
    from scenarios.loader import ScenarioError

    cart = {"width_m": 1.3, "length_m": 1.9, "wheelbase_m": 1.2}  # turning radius 1.71 m > the route's 1.3 m
    with pytest.raises(ScenarioError, match="tighter than the cart's turning radius"):
        gym.make("GreenSpray/Route-v0", cart=cart)
    with pytest.raises(ScenarioError, match="tighter than the cart's turning radius"):
        gym.make_vec("GreenSpray/Route-v0", num_envs=2, vectorization_mode="vector_entry_point", cart=cart)


def test_a_numpy_route_start_is_a_fraction_like_a_float():
    """A new user's trial: reset(options={"route_start": np.float32(0.5)}) was refused."""
    import gymnasium as gym
    import numpy as np


    env = gym.make("GreenSpray/Route-v0")
    a, _ = env.reset(seed=0, options={"route_start": 0.5})
    b, _ = env.reset(seed=0, options={"route_start": np.float32(0.5)})
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="route_start"):
        env.reset(seed=0, options={"route_start": np.bool_(True)})
    env.close()
