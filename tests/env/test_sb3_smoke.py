"""A 5,000-step PPO run on GreenSpray/Greenhouse-v0: a smoke test of the API, not of learning."""

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import greenspray_env  # noqa: F401


def test_ppo_5000_steps_runs_and_acts():
    venv = make_vec_env("GreenSpray/Greenhouse-v0", n_envs=2, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=128, n_epochs=2, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=5000)
    assert model.num_timesteps >= 5000
    env = gym.make("GreenSpray/Greenhouse-v0")
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
