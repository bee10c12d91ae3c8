"""Gymnasium ids, registered on ``import greenspray_env``."""

from __future__ import annotations

import gymnasium as gym

#: Control steps (10 Hz) before truncation for the default task (100 s).
GREENHOUSE_MAX_STEPS = 1000


def register_envs() -> None:
    if "GreenSpray/Greenhouse-v0" not in gym.registry:
        gym.register(
            id="GreenSpray/Greenhouse-v0",
            entry_point="greenspray_env.env:GreenhouseEnv",
            max_episode_steps=GREENHOUSE_MAX_STEPS,
        )
