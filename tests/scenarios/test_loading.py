"""Every bundled scenario loads, registers, passes both env checkers and is deterministic per seed."""

import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import greenspray_env  # noqa: F401  (registers the ids)
import scenarios
from greenspray_env.registration import SCENARIO_IDS, scenario_id
from greenspray_env.vector import _core  # the time limit the native vector env reads, as TimeLimit truncates

#: every file in scenarios/data/: the tests cover whatever is there
NAMES = scenarios.available()
ID_OF = {name: env_id for env_id, (name, _) in SCENARIO_IDS.items()}
PAPER_AND_OURS = ["codirectional", "coverage", "forward-braking", "lateral-crossing", "leader-agv", "oncoming",
                  "operator-following", "route"]


def test_available_lists_the_bundled_scenarios_and_each_is_an_id():
    assert set(PAPER_AND_OURS) <= set(NAMES) and NAMES == sorted(NAMES)
    assert ID_OF == {n: scenario_id(n) for n in NAMES}  # one id per file, from its name
    assert ID_OF["lateral-crossing"] == "GreenSpray/LateralCrossing-v0"
    assert ID_OF["leader-agv"] == "GreenSpray/LeaderAgv-v0"


@pytest.mark.parametrize("name", NAMES)
def test_bundled_scenario_loads_as_a_frozen_typed_object(name):
    sc = scenarios.load(name)
    assert isinstance(sc, scenarios.Scenario)
    assert (sc.name == name or name not in PAPER_AND_OURS) and sc.criteria in scenarios.CRITERIA
    assert sc.episode_length_s > 0 and (name not in PAPER_AND_OURS or sc.cart.cruise_speed_kmh == 4.0)
    with pytest.raises(AttributeError):
        sc.name = "other"  # type: ignore[misc]
    ep = sc.nominal()
    assert ep.name == sc.name and ep.start_jitter == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("name", NAMES)
def test_registered_with_the_files_episode_length(name):
    env_id = ID_OF[name]
    spec = gym.spec(env_id)
    assert spec.entry_point == "scenarios.env_factory:make_env"
    assert spec.kwargs == {"scenario": name, "time_limit": True}
    assert spec.max_episode_steps is None  # the limit is the episode's own (EpisodeTimeLimit)
    env = gym.make(env_id)
    env.reset(seed=0)
    assert _core(env)[1] == scenarios.load(name).max_episode_steps == env.unwrapped.episode_steps


@pytest.mark.parametrize("hz", [5.0, 25.0])
def test_the_episode_length_in_seconds_holds_at_any_control_rate(hz):
    """Route-v0 lasts 60 s: 300 steps at 5 Hz, 1500 at 25 Hz (a 10 Hz step count would be 120 s, 24 s)."""
    env = gym.make("GreenSpray/Route-v0", sim={"control_hz": hz, "physics_hz": 50.0})
    env.reset(seed=0)
    steps = int(60 * hz)
    assert _core(env)[1] == steps
    brake = np.array([-1.0, 0.0], dtype=np.float32)
    for _ in range(steps - 1):
        assert env.step(brake)[3] is False
    _, _, terminated, truncated, info = env.step(brake)
    assert truncated and not terminated and info["time_s"] == pytest.approx(60.0)


@pytest.mark.parametrize("name", NAMES)
def test_gymnasium_and_sb3_checkers(name):
    env = gym.make(ID_OF[name])
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(gym.make(ID_OF[name]).unwrapped, warn=True)


def test_import_greenspray_env_does_not_import_scenarios():
    code = "import sys, greenspray_env, gymnasium; assert 'scenarios' not in sys.modules; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=Path(__file__).parents[2])
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr


def test_user_file_through_scenario_v0_with_its_own_time_limit(tmp_path):
    text = (Path(scenarios.loader.__file__).parent / "data" / "oncoming.toml").read_text()
    mine = tmp_path / "my-oncoming.toml"
    mine.write_text(text.replace("episode_length_s = 18.0", "episode_length_s = 1.5"))
    env = gym.make("GreenSpray/Scenario-v0", scenario=str(mine))
    gym_check_env(env.unwrapped, skip_render_check=True)
    env.reset(seed=0)
    steps, trunc = 0, False
    while not trunc:
        _, _, term, trunc, _ = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        steps += 1
        assert not term
    assert steps == 15


def test_make_env_refuses_what_the_file_owns():
    with pytest.raises(TypeError, match="comes from the scenario file"):
        scenarios.make_env("oncoming", actors=())
    with pytest.raises(FileNotFoundError, match="bundled: codirectional"):
        scenarios.load("no-such-scenario")
    # a trial: a folder read "no such file", a number gave pathlib's TypeError
    with pytest.raises(IsADirectoryError, match="is a folder, not a scenario file"):
        scenarios.load("scenarios")
    with pytest.raises(TypeError, match="a scenario is a bundled name .* got int 3"):
        scenarios.load(3)


def _rollout(env, seed, n=40, options=None):
    obs, info = env.reset(seed=seed, options=options)
    out = [obs.copy()]
    for k in range(n):
        a = np.array([0.6 if k < 20 else -0.5, 0.05], dtype=np.float32)
        obs, r, term, trunc, info = env.step(a)
        out.append(np.r_[obs, r, info["safety"]["long_gap_m"], info["cost"]])
        if term or trunc:
            break
    return out, env.unwrapped.episode


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_episode_bit_for_bit_and_seeds_differ(name):
    a, ea = _rollout(gym.make(ID_OF[name]), seed=11)
    b, eb = _rollout(gym.make(ID_OF[name]), seed=11)
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert dict(ea.meta["draws"]) == dict(eb.meta["draws"]) and ea.start_pose == eb.start_pose
    _, ec = _rollout(gym.make(ID_OF[name]), seed=12, n=1)
    assert dict(ec.meta["draws"]) != dict(ea.meta["draws"])


def test_scenario_seed_picks_the_variant_whatever_the_env_seed():
    env = gym.make("GreenSpray/Oncoming-v0")
    _, e1 = _rollout(env, seed=1, n=1, options={"scenario_seed": 5})
    _, e2 = _rollout(env, seed=2, n=1, options={"scenario_seed": 5})
    _, e3 = _rollout(env, seed=1, n=1, options={"scenario_seed": 6})
    assert dict(e1.meta["draws"]) == dict(e2.meta["draws"]) != dict(e3.meta["draws"])
    sc = scenarios.load("oncoming")
    assert sc.sample(np.random.default_rng(0), 5).actors == e1.actors


@pytest.mark.parametrize("name", NAMES)
def test_draws_stay_inside_the_files_ranges(name):
    sc = scenarios.load(name)
    rng = np.random.default_rng(0)
    for _ in range(50):
        ep = sc.sample(rng)
        for a, t in zip(ep.actors, sc.actors, strict=True):
            lo, hi = t.speed_range_mps or (t.speed_mps, t.speed_mps)
            assert lo <= a.speed_mps <= hi
            for e, et in zip(a.events, t.events, strict=True):
                lo, hi = et.time_range_s or (et.time_s, et.time_s)
                assert lo <= e.time_s <= hi <= sc.episode_length_s


def test_a_copied_bundled_file_loads_by_path(tmp_path):
    src = Path(scenarios.loader.__file__).parent / "data" / "leader-agv.toml"
    shutil.copy(src, tmp_path / "copy.toml")
    sc = scenarios.load(tmp_path / "copy.toml")
    assert sc.name == "leader-agv" and sc.source.endswith("copy.toml")
