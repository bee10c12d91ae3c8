"""greenspray_env: a Gymnasium greenhouse with an Ackermann spray cart, people and AGVs.

Importing the package registers the environment ids (``GreenSpray/Greenhouse-v0`` and the
scenario ids). The public API: :class:`GreenhouseEnv` and its config objects, the layout
(:func:`default_house`, :func:`build_layout`), actors (:class:`ActorSpec`, :class:`ActorEvent`),
the route and the action mapping (:func:`action_to_controls`, :func:`controls_to_action`).
"""

from greenspray_env.actors import ActorEvent, ActorSpec
from greenspray_env.cart import CartConfig, action_to_controls, controls_to_action
from greenspray_env.env import EpisodeSource, EpisodeSpec, GreenhouseEnv, RewardConfig, SimConfig
from greenspray_env.layout import Aisle, Box, Layout, LayoutError, build_layout, default_house
from greenspray_env.registration import register_envs
from greenspray_env.route import Route
from greenspray_env.safety import SafetyConfig
from greenspray_env.sensors import SensorConfig

register_envs()

__all__ = [
    "ActorEvent",
    "ActorSpec",
    "Aisle",
    "Box",
    "CartConfig",
    "EpisodeSource",
    "EpisodeSpec",
    "GreenhouseEnv",
    "Layout",
    "LayoutError",
    "RewardConfig",
    "Route",
    "SafetyConfig",
    "SensorConfig",
    "SimConfig",
    "action_to_controls",
    "build_layout",
    "controls_to_action",
    "default_house",
]
