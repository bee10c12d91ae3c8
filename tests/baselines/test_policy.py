"""The RL policy wrapper in the harness: the scenario mix, and episodes through run_episode and a tiny sweep."""

import json
from pathlib import Path

import numpy as np
import pytest

from baselines.wrappers import SCENARIO_IDS, EpisodeList, ScenarioMixEnv, registered_scenario_ids
from harness.runner import Job, run_episode, run_sweep

MODELS = Path(__file__).resolve().parents[2] / "baselines" / "models"
needs_scenarios = pytest.mark.skipif(
    len(registered_scenario_ids()) < len(SCENARIO_IDS), reason="the scenario ids are not all registered yet"
)


@needs_scenarios
def test_mix_draws_scenarios_from_its_seed():
    env = ScenarioMixEnv()
    drawn = [env.reset(seed=s)[1]["scenario_id"] for s in range(40)]
    assert set(drawn) == set(SCENARIO_IDS)
    again = ScenarioMixEnv()
    for s in (3, 17):
        o1, i1 = env.reset(seed=s)
        o2, i2 = again.reset(seed=s)
        assert i1["scenario_id"] == i2["scenario_id"]
        np.testing.assert_array_equal(o1, o2)
    _, info = env.reset(seed=0, options={"scenario_index": 3})
    assert info["scenario_id"] == SCENARIO_IDS[3]


@needs_scenarios
def test_episode_list_replays_the_same_episodes_after_rewind():
    env = EpisodeList(ScenarioMixEnv(), [(900_000, {"scenario_index": 0}), (900_001, {"scenario_index": 1})])
    first = [env.reset(seed=123)[0] for _ in range(3)]
    env.rewind()
    np.testing.assert_array_equal(env.reset()[0], first[0])
    np.testing.assert_array_equal(first[2], first[0])  # it cycles


def _shipped() -> list[tuple[str, Path]]:
    return [(p.name.split("_")[0], p) for p in sorted(MODELS.glob("*.zip"))]


@needs_scenarios
@pytest.mark.parametrize("algo,path", _shipped() or [pytest.param(None, None, marks=pytest.mark.skip("no model"))])
def test_shipped_model_runs_an_episode_through_the_harness(algo, path):
    record, trace = run_episode(Job(f"{algo}:{path}", "lateral-crossing", 0))
    assert "error" not in record and len(trace) > 0
    assert record["policy"] == f"{algo}:{path}" and isinstance(record["passed"], bool)


@needs_scenarios
def test_rl_policy_passes_the_tiny_sweep(tmp_path):
    models = _shipped()
    if not models:
        pytest.skip("no shipped model under baselines/models yet")
    spec = f"{models[0][0]}:{models[0][1]}"
    records = run_sweep([spec], ["oncoming", "lateral-crossing"], "0:2", tmp_path, workers=1, progress=False)
    assert len(records) == 4
    assert not [r for r in records if "error" in r], [r.get("traceback") for r in records if "error" in r]
    assert {r["scenario"] for r in records} == {"oncoming", "lateral-crossing"}


def test_shipped_index_names_existing_small_models_with_their_notes():
    import json

    from baselines.sb3_policy import shipped_model, shipped_models

    index = json.loads((MODELS / "shipped.json").read_text())
    for algo in ("ppo", "sac"):
        models = shipped_models(algo)
        assert len(models) >= 2, f"{algo}: at least two training seeds shipped"
        assert shipped_model(algo) == models[0] == MODELS / index[algo]["best"]
        for m in models:
            assert m.is_file() and m.stat().st_size < 2_000_000, m  # under 2 MB (128x128 nets with their Adam states)
            note = json.loads(m.with_suffix(".json").read_text())
            assert note["command"].startswith("python train.py") and note["timesteps"] > 0 and note["wall_s_total"] > 0
            assert m.with_suffix(".obs_norm.json").is_file()


def test_a_model_copied_without_its_env_options_says_so(tmp_path):
    # the shipped models act with speed actions and observation blocks (NAME.env.json); copied
    # without that file the policy once failed deep in numpy ("operands could not be broadcast")
    import shutil

    from baselines.sb3_policy import SB3Policy
    from harness.runner import make_env

    src = MODELS / "ppo_mix_seed0.zip"
    shutil.copy(src, tmp_path / "m.zip")
    shutil.copy(src.with_suffix(".obs_norm.json"), tmp_path / "m.obs_norm.json")
    policy = SB3Policy.load("ppo", tmp_path / "m.zip")
    env = make_env("oncoming")
    obs, info = env.reset(seed=0)
    with pytest.raises(ValueError, match="needs its env options beside it"):
        policy.reset(obs, info)
    # the harness says so before the sweep (only where no env options lie beside it: with its run's
    # config.json there the hint once sent users to copy a file they had)
    from harness.policy import make_policy

    with pytest.raises(ValueError, match=r"observes 145 values, the evaluation env gives 74 \(no m\.env\.json beside"):
        make_policy(f"ppo:{tmp_path / 'm.zip'}")


@pytest.mark.parametrize(
    ("spec", "says"),
    [
        ("ppo:baselines/models/sac_mix_seed0.zip", "holds a SAC model (SACPolicy), not PPO: use --policy sac:"),
        ("sac:baselines/models/ppo_mix_seed0.zip", "holds a PPO model (ActorCriticPolicy), not SAC: use --policy ppo:"),
        ("td3:baselines/models/sac_mix_seed0.zip", "holds a SAC model (SACPolicy), not TD3: use --policy sac:"),
        ("ppo:README.md", "README.md is not a saved stable-baselines3 model"),
    ],
)
def test_a_model_under_another_algorithms_prefix_is_one_line_before_the_sweep(
    tmp_path, capsys, monkeypatch, spec, says
):
    # SB3 loaded these anyway and failed in torch: "'ActorCriticPolicy' object has no attribute 'actor'",
    # "SACPolicy() got multiple values for keyword argument 'use_sde'"
    import evaluate

    monkeypatch.chdir(MODELS.parents[1])
    out = tmp_path / "out"
    assert evaluate.main(["--policy", spec, "--scenario", "oncoming", "--seeds", "0:1", "--out", str(out),
                          "--no-figures", "--quiet"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("evaluate.py: error: ") and says in err[0], err
    assert not out.exists()  # refused before any episode


def test_saved_algo_reads_the_zip_without_loading_it():
    from baselines.sb3_policy import saved_algo

    assert saved_algo(MODELS / "ppo_mix_seed0.zip") == ("ppo", "ActorCriticPolicy")
    assert saved_algo(MODELS / "sac_mix_seed0.zip") == ("sac", "SACPolicy")


def _saved_model(d: Path, env_kwargs: dict, normalize: bool) -> Path:
    """A PPO model saved as train.py saves one (no learning: its recipe is what is checked)."""
    import gymnasium as gym
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from baselines.training import save_with_stats

    venv = DummyVecEnv([lambda: gym.make("GreenSpray/LateralCrossing-v0", **env_kwargs)])
    if normalize:
        venv = VecNormalize(venv)
    d.mkdir(parents=True, exist_ok=True)
    save_with_stats(PPO("MlpPolicy", venv, n_steps=64, device="cpu"), d / "m.zip", env_kwargs)
    return d / "m.zip"


def _evaluate_err(capsys, tmp_path, spec: str) -> list[str]:
    import evaluate

    out = tmp_path / "out"
    assert evaluate.main(["--policy", spec, "--scenario", "route", "--seeds", "0:1", "--out", str(out),
                          "--no-figures", "--quiet"]) == 2  # fmt: skip
    assert not out.exists()  # refused before any episode
    return capsys.readouterr().err.strip().splitlines()


def test_a_normalised_model_copied_without_its_statistics_is_refused_naming_the_file(tmp_path, capsys):
    # it once ran un-normalised, "0 errors" and no warning: find_obs_norm found nothing and said nothing
    import shutil

    from baselines.sb3_policy import SB3Policy

    src = _saved_model(tmp_path / "run", {}, normalize=True)
    assert SB3Policy.load("ppo", src).obs_norm is not None
    copied = tmp_path / "copied"
    copied.mkdir()
    shutil.copy(src, copied / "m.zip")
    shutil.copy(src.with_suffix(".env.json"), copied / "m.env.json")
    with pytest.raises(FileNotFoundError, match=r"trained on normalised observations .*m\.obs_norm\.json"):
        SB3Policy.load("ppo", copied / "m.zip")
    err = _evaluate_err(capsys, tmp_path, f"ppo:{copied / 'm.zip'}")
    assert len(err) == 1 and "m.obs_norm.json are not beside it" in err[0], err
    # a model trained without normalisation needs no statistics: nothing to say
    plain = _saved_model(tmp_path / "plain", {}, normalize=False)
    assert not plain.with_suffix(".obs_norm.json").exists()
    assert SB3Policy.load("ppo", plain).obs_norm is None


def test_a_run_folders_config_says_whether_the_model_normalised(tmp_path):
    # a model saved before X.env.json carried the recipe: its run's config.json says it
    from baselines.sb3_policy import SB3Policy, find_recipe

    src = _saved_model(tmp_path / "run", {}, normalize=True)
    src.with_suffix(".env.json").unlink()
    src.with_suffix(".obs_norm.json").unlink()
    (src.parent / "config.json").write_text(json.dumps({"hyperparams": {"normalize": {"norm_obs": True},
                                                                        "env_kwargs": {"cart": {}}}}))
    assert find_recipe(src) == ({"norm_obs": True, "env_kwargs": {"cart": {}}}, src.parent / "config.json")
    with pytest.raises(FileNotFoundError, match="config.json says so"):
        SB3Policy.load("ppo", src)
    (src.parent / "config.json").write_text(json.dumps({"hyperparams": {"normalize": False}}))
    assert SB3Policy.load("ppo", src).obs_norm is None


@pytest.mark.parametrize(
    ("env_kwargs", "says"),
    [
        # (a cart at 0.8 m/s: below the scenario's cruise speed, refused by the env itself)
        ({"cart": {"max_speed_mps": 1.3}}, ['cart={"max_speed_mps": 1.3}']),
        ({"sensors": {"n_beams": 32}, "reward": {"time": 0.01}},
         ['sensors={"n_beams": 32}', "the model observes 42 values, the evaluation env gives 74"]),
    ],
)
def test_env_options_the_harness_cannot_apply_are_one_line_before_the_sweep(tmp_path, capsys, env_kwargs, says):
    # the cart was once ignored without a word, and other sensors made every episode an error
    # record saying to copy config.json beside the model, which was there
    from harness.policy import make_policy

    model = _saved_model(tmp_path / "run", env_kwargs, normalize=False)
    with pytest.raises(ValueError, match="the evaluation env does not apply") as e:
        make_policy(f"ppo:{model}")
    assert all(s in str(e.value) for s in says) and "reward" not in str(e.value), e.value
    err = _evaluate_err(capsys, tmp_path, f"ppo:{model}")
    assert len(err) == 1 and all(s in err[0] for s in says), err
    # options it can apply (the reward shapes only training; observation blocks are rebuilt) pass
    ok = _saved_model(tmp_path / "ok", {"reward": {"time": 0.01}, "observation": {"blocks": ["cruise"]},
                                        "cart": {}, "sensors": {"n_beams": 64}}, False)  # (the defaults)
    assert make_policy(f"ppo:{ok}").harness_problems() == []


@pytest.mark.parametrize("side", ["env.json", "card"])
def test_a_shipped_model_copied_without_its_statistics_is_refused(tmp_path, side):
    """A new user's trial: a shipped model copied with its env.json (or only its card NAME.json) but
    not its obs_norm.json ran un-normalised, silently (oncoming: contact, completion 0.33 against
    0.98); the shipped env.json files had no ``trained_with``. Now every shipped model says it was
    trained on normalised observations, in its env.json and through its card."""
    import shutil

    from baselines.sb3_policy import SB3Policy, find_recipe, model_files

    for f in sorted(MODELS.glob("*_mix_seed*.env.json")):
        recipe = json.loads(f.read_text()).get("trained_with")
        card = json.loads(f.with_name(f.name.replace(".env.json", ".json")).read_text())["hyperparams"]
        assert recipe is not None and recipe["norm_obs"] is True and card["normalize"]["norm_obs"] is True, f
    src = MODELS / "ppo_mix_seed1.zip"
    shutil.copy(src, tmp_path / "mine.zip")
    if side == "env.json":
        shutil.copy(MODELS / "ppo_mix_seed1.env.json", tmp_path / "mine.env.json")
    else:
        shutil.copy(MODELS / "ppo_mix_seed1.json", tmp_path / "mine.json")
    found = find_recipe(tmp_path / "mine.zip")
    assert found is not None and found[0]["norm_obs"] and found[1].name == ("mine.env.json" if side == "env.json"
                                                                            else "mine.json")
    with pytest.raises(FileNotFoundError, match=r"trained on normalised observations .*mine\.obs_norm\.json"):
        SB3Policy.load("ppo", tmp_path / "mine.zip")
    # with the statistics it loads, and the files that travel with it to a worker include the recipe's
    shutil.copy(MODELS / "ppo_mix_seed1.obs_norm.json", tmp_path / "mine.obs_norm.json")
    assert SB3Policy.load("ppo", tmp_path / "mine.zip").obs_norm is not None
    assert str(found[1]) in model_files(tmp_path / "mine.zip")
