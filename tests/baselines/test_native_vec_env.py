"""The SB3 adapter of the native vector env gives what DummyVecEnv gives, step for step."""

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from baselines.native_vec_env import NativeVecEnv
from baselines.training import load_hyperparams, make_vec_env
from baselines.wrappers import MIX_NAME, make_env

RECIPE = load_hyperparams("ppo", MIX_NAME)["env_kwargs"]  # the mix recipe's env options


@pytest.mark.parametrize(
    ("env_id", "kwargs"), [("GreenSpray/LateralCrossing-v0", None), (MIX_NAME, None), (MIX_NAME, RECIPE)]
)
def test_native_vec_env_steps_like_dummy_vec_env(env_id, kwargs):
    n, steps = 3, 260
    dummy = make_vec_env(env_id, n, "dummy", env_kwargs=kwargs)
    native = make_vec_env(env_id, n, "native", env_kwargs=kwargs)
    assert isinstance(native, VecMonitor) and isinstance(native.venv, NativeVecEnv)
    for v in (dummy, native):
        v.seed(123)
    a, b = dummy.reset(), native.reset()
    assert np.array_equal(a, b)
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(steps):
        act = rng.uniform(-0.2, 1.0, (n, 2)).astype(np.float32)
        oa, ra, da, ia = dummy.step(act)
        ob, rb, db, ib = native.step(act)
        assert np.array_equal(oa, ob) and np.array_equal(ra, rb) and np.array_equal(da, db)
        for x, y in zip(ia, ib, strict=True):
            assert x["TimeLimit.truncated"] == y["TimeLimit.truncated"]
            if "terminal_observation" in x:
                ends += 1
                assert np.array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["episode"]["r"] == y["episode"]["r"] and x["episode"]["l"] == y["episode"]["l"]
                for k in ("is_success", "scenario_id", "stalled"):
                    assert x.get(k) == y.get(k)
    assert ends > 0  # episodes ended and the next ones matched too
    dummy.close()
    native.close()


def test_ppo_learns_on_the_native_vec_env(tmp_path):
    venv = make_vec_env("GreenSpray/LateralCrossing-v0", 4, "native", monitor_dir=tmp_path)
    venv.seed(0)
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=128, n_epochs=1, device="cpu", seed=0)
    model.learn(512)
    assert model.num_timesteps == 512
    assert (tmp_path / "native.monitor.csv").is_file()
    assert venv.get_attr("spec")[0].id == "GreenSpray/LateralCrossing-v0"
    assert venv.env_method("get_wrapper_attr", "spec", indices=[1])[0].id == "GreenSpray/LateralCrossing-v0"
    venv.close()


def test_native_vec_env_is_refused_with_different_reset_options():
    venv = NativeVecEnv(lambda: make_env("GreenSpray/LateralCrossing-v0"), 2)
    venv.set_options([{"scenario_seed": 1}, {"scenario_seed": 2}])
    with pytest.raises(ValueError, match="same options"):
        venv.reset()


def test_an_env_it_cannot_step_is_refused_at_construction():
    # NativeVecEnv(lambda: gym.make("CartPole-v1"), 2) was accepted and failed at its first step
    # ("actions must have shape (2, 2)")
    import gymnasium as gym

    with pytest.raises(ValueError, match=r"env_fn made CartPole-v1 with action space Discrete\(2\): use .*DummyVecEnv"):
        NativeVecEnv(lambda: gym.make("CartPole-v1"), 2)
