"""Every config dataclass refuses a non-finite, non-real or wrongly signed number at construction,
naming the field (issue 15, item 2)."""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from greenspray_env import CartConfig, RewardConfig, SafetyConfig, SensorConfig, SimConfig
from greenspray_env.observation import ObservationConfig
from greenspray_env.reward import CriteriaRewardConfig
from planners import astar, control, coverage, global_planner, lattice, smoothing, speed, spiral, stack, tracking_sim
from planners.types import VehicleGeometry

CONFIGS = [
    CartConfig,
    SensorConfig,
    SafetyConfig,
    RewardConfig,
    SimConfig,
    CriteriaRewardConfig,
    ObservationConfig,
    astar.AStarConfig,
    control.PurePursuitConfig,
    control.StanleyConfig,
    control.LQRConfig,
    control.MPCConfig,
    coverage.CoverageConfig,
    global_planner.MetricsConfig,
    global_planner.GlobalPlannerConfig,
    lattice.LatticeConfig,
    smoothing.SmoothingConfig,
    speed.SpeedConfig,
    spiral.SpiralConfig,
    stack.StackConfig,
    tracking_sim.SimConfig,
    VehicleGeometry,
]


def _numeric_fields(cls):
    """(field name, default) of each plain number field (int or float, possibly None)."""
    out = []
    for f in dataclasses.fields(cls):
        kind = str(f.type)
        if re.search(r"\b(int|float)\b", kind) and "tuple" not in kind and "Literal" not in kind:
            out.append(f.name)
    return out


CASES = [(cls, name) for cls in CONFIGS for name in _numeric_fields(cls)]


def test_every_config_has_numbers_to_check():
    assert all(_numeric_fields(cls) for cls in CONFIGS)
    assert len(CASES) > 150


@pytest.mark.parametrize("bad", [math.nan, "1.0", True, 1 + 2j], ids=repr)
@pytest.mark.parametrize(("cls", "name"), CASES, ids=[f"{c.__module__}.{c.__name__}.{n}" for c, n in CASES])
def test_a_non_finite_or_non_real_field_is_refused_by_name(cls, name, bad):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        cls(**{name: bad})


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (SafetyConfig, {"safety_distance_m": -5.0}, "safety_distance_m"),
        (RewardConfig, {"progress_per_m": math.nan}, "progress_per_m"),
        (RewardConfig, {"contact": -10.0}, "contact"),
        (SensorConfig, {"n_beams": 0}, "n_beams"),
        (SensorConfig, {"n_beams": 2.0}, "n_beams"),
        (SensorConfig, {"fov_deg": 720.0}, "fov_deg"),
        (SimConfig, {"physics_hz": 1e9}, "physics_hz"),
        (SimConfig, {"curvature_lookahead_m": (1.0, math.nan, 5.0)}, "curvature_lookahead_m"),
        (CartConfig, {"max_speed_mps": -1.0}, "max_speed_mps"),
        (stack.StackConfig, {"planned_curvature_fraction": 1.5}, "planned_curvature_fraction"),
        (global_planner.MetricsConfig, {"footprint_circles": 0}, "footprint_circles"),
    ],
)
def test_a_wrong_sign_or_range_is_refused_by_name(cls, kwargs, field):
    with pytest.raises(ValueError, match=rf"{cls.__name__}.*\b{field}\b"):
        cls(**kwargs)


def test_the_env_and_planners_keep_the_same_checker():
    # planners never import the env, so each has its copy; the code below the docstrings is one
    root = Path(__file__).resolve().parent.parent

    def code(p):
        s = (root / p).read_text()
        return s[s.index("from __future__") :]

    assert code("greenspray_env/validation.py") == code("planners/validation.py")


def test_the_defaults_are_valid():
    for cls in CONFIGS:
        cls()


def _numpy_of(v):
    return np.int64(v) if isinstance(v, int) else np.float32(v)


@pytest.mark.parametrize(("cls", "name"), CASES, ids=[f"{c.__module__}.{c.__name__}.{n}" for c, n in CASES])
def test_a_numpy_scalar_is_a_number_and_is_kept_as_the_python_one(cls, name):
    """A trial: SensorConfig(n_beams=np.int64(32)) was refused as "must be a real number, got int64"."""
    default = getattr(cls(), name)
    if isinstance(default, bool) or not isinstance(default, int | float):
        pytest.skip("no number by default")
    given = _numpy_of(default)
    got = getattr(cls(**{name: given}), name)
    assert type(got) is type(given.item()) and got == given.item()
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        cls(**{name: np.bool_(True)})  # numpy's bool is refused as Python's is


def test_numpy_scalars_in_tuples_and_through_the_env():
    import gymnasium as gym

    import greenspray_env  # noqa: F401

    sim = SimConfig(curvature_lookahead_m=(np.float64(1.0), np.float32(3.0), 5.0))
    assert all(type(x) is float for x in sim.curvature_lookahead_m)
    env = gym.make("GreenSpray/Greenhouse-v0", sensors={"n_beams": np.int64(32)},
                   cart={"max_speed_mps": np.float32(1.4)})
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.unwrapped.sensor_config.n_beams == 32 and type(env.unwrapped.sensor_config.n_beams) is int
    env.close()
    assert type(CriteriaRewardConfig(time=np.float64(0.1)).time) is float
