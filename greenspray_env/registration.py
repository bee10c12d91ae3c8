"""Gymnasium ids, registered on ``import greenspray_env``.

The scenario ids use the lazy entry point ``scenarios.env_factory:make_env``, so importing
``greenspray_env`` does not import the ``scenarios`` package; their time limits (episode length
at 10 Hz) are kept in :data:`SCENARIO_IDS` and checked against the files by the scenario tests.
"""

from __future__ import annotations

import gymnasium as gym

#: Control steps (10 Hz) before truncation for the default task (100 s).
GREENHOUSE_MAX_STEPS = 1000

#: id -> (bundled scenario name, max_episode_steps = the file's episode_length_s x 10 Hz)
SCENARIO_IDS: dict[str, tuple[str, int]] = {
    "GreenSpray/LateralCrossing-v0": ("lateral-crossing", 160),
    "GreenSpray/ForwardBraking-v0": ("forward-braking", 200),
    "GreenSpray/Codirectional-v0": ("codirectional", 300),
    "GreenSpray/Oncoming-v0": ("oncoming", 180),
    "GreenSpray/OperatorFollowing-v0": ("operator-following", 160),
    "GreenSpray/LeaderAgv-v0": ("leader-agv", 400),
    "GreenSpray/Route-v0": ("route", 600),
    "GreenSpray/Coverage-v0": ("coverage", 3000),
}
SCENARIO_ENTRY_POINT = "scenarios.env_factory:make_env"


def register_envs() -> None:
    if "GreenSpray/Greenhouse-v0" not in gym.registry:
        gym.register(
            id="GreenSpray/Greenhouse-v0",
            entry_point="greenspray_env.env:GreenhouseEnv",
            max_episode_steps=GREENHOUSE_MAX_STEPS,
        )
    for env_id, (name, steps) in SCENARIO_IDS.items():
        if env_id not in gym.registry:
            gym.register(
                id=env_id, entry_point=SCENARIO_ENTRY_POINT, kwargs={"scenario": name}, max_episode_steps=steps
            )
    if "GreenSpray/Scenario-v0" not in gym.registry:
        # a user's own file: gymnasium.make("GreenSpray/Scenario-v0", scenario="path/to/my.toml");
        # the time limit comes from the file's episode_length_s
        gym.register(id="GreenSpray/Scenario-v0", entry_point=SCENARIO_ENTRY_POINT, kwargs={"time_limit": True})
