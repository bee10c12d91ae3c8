"""Ids from files: a scenario file dropped into scenarios/data/ is an id, joins the RL mix and is
judged, with no other edit (in a temporary copy of the package); another folder registers the same
way through an explicit call."""

import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

from greenspray_env.registration import register_scenario_dir, scenario_id
from greenspray_env.vector import _core

ROOT = Path(__file__).parents[2]
DATA = ROOT / "scenarios" / "data"

CHECK = """
import gymnasium as gym
import pytest
import greenspray_env, scenarios
from baselines.wrappers import SCENARIO_IDS
from harness.runner import Job, run_episode, scenario_names
assert scenarios.__file__.startswith(sys.argv[1]), scenarios.__file__
from greenspray_env.vector import _core
spec = gym.spec("GreenSpray/MyOncomingCopy-v0")
made = gym.make("GreenSpray/MyOncomingCopy-v0")
made.reset(seed=0)
print("steps", spec.max_episode_steps, _core(made)[1], spec.kwargs)
print("listed", "my-oncoming_copy" in scenarios.available(), "my-oncoming_copy" in scenario_names(),
      "GreenSpray/MyOncomingCopy-v0" in SCENARIO_IDS)
rec, trace = run_episode(Job("blind", "my-oncoming_copy", 0))
print("judged", rec["criteria"], rec["passed"], rec["failure_types"][0], len(trace) <= 65)
"""


def test_a_file_dropped_into_the_package_data_is_registered_mixed_and_judged(tmp_path):
    pkg = tmp_path / "scenarios"
    shutil.copytree(ROOT / "scenarios", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    text = (DATA / "oncoming.toml").read_text()
    assert "episode_length_s = 18.0" in text
    mine = text.replace("episode_length_s = 18.0", "episode_length_s = 6.5")
    (pkg / "data" / "my-oncoming_copy.toml").write_text(mine)
    env = {"PYTHONPATH": f"{tmp_path}:{ROOT}", "PATH": "/usr/bin:/bin"}
    out = subprocess.run([sys.executable, "-c", "import sys\n" + CHECK, str(tmp_path)], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert "steps None 65 {'scenario': 'my-oncoming_copy', 'time_limit': True}" in lines
    assert "listed True True True" in lines
    assert "judged oncoming False contact while moving True" in lines  # the blind cart meets the AGV


def test_an_explicit_folder_registers_its_files(tmp_path):
    text = (DATA / "lateral-crossing.toml").read_text().replace("episode_length_s = 16.0", "episode_length_s = 2.0")
    (tmp_path / "extra_crossing.toml").write_text(text)
    assert register_scenario_dir(tmp_path) == ["GreenSpray/ExtraCrossing-v0"] == [scenario_id("extra_crossing")]
    env = gym.make("GreenSpray/ExtraCrossing-v0")
    env.reset(seed=0)
    assert _core(env)[1] == 20  # the file's 2.0 s
    assert env.unwrapped.episode.name == "lateral-crossing"


def test_a_folder_file_whose_id_is_taken_is_an_error_naming_both_files(tmp_path):
    """A trial: a folder's own oncoming.toml was reported registered as GreenSpray/Oncoming-v0, and
    gymnasium.make of that id loaded the bundled file."""
    text = (DATA / "oncoming.toml").read_text().replace("episode_length_s = 18.0", "episode_length_s = 12.0")
    (tmp_path / "oncoming.toml").write_text(text)
    (tmp_path / "my-oncoming-clash.toml").write_text(text)
    try:
        with pytest.raises(ValueError, match="registered nothing") as e:
            register_scenario_dir(tmp_path)
        msg = str(e.value)
        assert len(msg.splitlines()) == 1
        assert str(tmp_path / "oncoming.toml") in msg and str(DATA / "oncoming.toml") in msg
        assert "GreenSpray/MyOncomingClash-v0" not in gym.registry  # nothing of the folder
        assert gym.spec("GreenSpray/Oncoming-v0").kwargs["scenario"] == "oncoming"
        (tmp_path / "oncoming.toml").unlink()
        (tmp_path / "my_oncoming_clash.toml").write_text(text)  # two files of one id
        with pytest.raises(ValueError, match=r"my-oncoming-clash.toml and .*my_oncoming_clash.toml both make"):
            register_scenario_dir(tmp_path)
        (tmp_path / "my_oncoming_clash.toml").unlink()
        (tmp_path / "procedural-route.toml").write_text(text)  # another env's id
        with pytest.raises(ValueError, match="which is the 'route' template on generated layouts"):
            register_scenario_dir(tmp_path)
        (tmp_path / "procedural-route.toml").unlink()
        ids = register_scenario_dir(tmp_path)
        assert ids == ["GreenSpray/MyOncomingClash-v0"] == register_scenario_dir(tmp_path)  # again: a no-op
        env = gym.make(ids[0])
        env.reset(seed=0)
        assert env.unwrapped.episode_steps == 120
        env.close()
    finally:
        gym.registry.pop("GreenSpray/MyOncomingClash-v0", None)
