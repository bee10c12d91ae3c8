"""The RL policy wrapper in the harness: the scenario mix, and episodes through run_episode and a tiny sweep."""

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
