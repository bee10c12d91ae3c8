"""Issue 16's training pieces: the mix balanced by steps, route starts, the vec-env default, models with env options."""

import json

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import VecMonitor

from baselines.sb3_policy import SB3Policy
from baselines.training import load_hyperparams, make_vec_env, save_with_stats, vec_env_kind
from baselines.wrappers import ScenarioMixEnv

ROUTE, LATERAL = "GreenSpray/Route-v0", "GreenSpray/LateralCrossing-v0"


def test_balance_by_steps_picks_the_scenario_furthest_below_its_share():
    mix = ScenarioMixEnv([LATERAL, ROUTE], weights={"route": 3.0}, balance="steps")
    assert np.allclose(mix.p, [0.25, 0.75])
    mix.reset(seed=0)
    mix.steps_run[:] = [100, 200]  # route has 67% of the steps, its share is 75%
    assert mix._draw() == 1
    mix.steps_run[:] = [100, 400]  # 80%: lateral-crossing is due
    assert mix._draw() == 0
    mix.steps_run[:] = 0
    _, info = mix.reset(seed=1)
    before = mix.steps_run.copy()
    mix.step(np.zeros(2, np.float32))
    assert (mix.steps_run - before).tolist() == [int(mix.current == 0), int(mix.current == 1)]


def test_balance_by_episodes_is_the_old_draw():
    a, b = ScenarioMixEnv([LATERAL, ROUTE]), ScenarioMixEnv([LATERAL, ROUTE], balance="episodes")
    assert [a.reset(seed=s)[1]["scenario_id"] for s in range(8)] == [
        b.reset(seed=s)[1]["scenario_id"] for s in range(8)
    ]


def test_random_start_applies_to_drawn_episodes_only():
    mix = ScenarioMixEnv([ROUTE], random_start={ROUTE: 1.0})
    starts = [mix.reset(seed=s)[1]["route"]["s_m"] for s in range(5)]
    assert max(starts) > 5.0 and len(set(starts)) == 5
    # an explicit scenario_index (the held-out evaluation) starts where the scenario does
    assert mix.reset(seed=0, options={"scenario_index": 0})[1]["route"]["s_m"] < 1.0


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"weights": {"greenhouse": 1.0}}, "weights: 'greenhouse' is not in the mix"),
        ({"random_start": {"route": 1.5}}, "random_start"),
        ({"balance": "time"}, "balance"),
    ],
)
def test_mix_options_are_checked(kw, match):
    with pytest.raises(ValueError, match=match):
        ScenarioMixEnv([LATERAL, ROUTE], **kw)


def test_vec_env_default_is_one_process_on_small_machines():
    assert vec_env_kind("auto", 8, cores=2) == "native"
    assert vec_env_kind("auto", 8, cores=16) == "subproc"
    assert vec_env_kind("auto", 1, cores=16) == "native"
    assert vec_env_kind("subproc", 8, cores=2) == "subproc"
    assert vec_env_kind("dummy", 8, cores=16) == "dummy"
    venv = make_vec_env(LATERAL, 2, "auto" if vec_env_kind("auto", 2) == "native" else "native")
    assert isinstance(venv, VecMonitor) and type(venv.venv).__name__ == "NativeVecEnv"  # (EnvIndexVecMonitor)
    venv.close()
    venv = make_vec_env(LATERAL, 2, "dummy")
    assert type(venv).__name__ == "DummyVecEnv"
    venv.close()


def test_new_recipes_use_the_issue_16_settings():
    for algo in ("ppo", "sac"):
        hp = load_hyperparams(algo, "mix")
        kw = hp["env_kwargs"]
        assert hp["n_envs"] >= 8 and kw["action_mode"] == "speed" and kw["reward_mode"] == "criteria"
        assert kw["info_level"] == "minimal" and kw["balance"] == "steps" and kw["observation"]["blocks"]
    assert load_hyperparams("ppo", "mix")["n_timesteps"] >= 2_000_000
    assert load_hyperparams("sac", "mix")["n_timesteps"] >= 500_000
    old = load_hyperparams("ppo", "mix", "baselines/hyperparams/legacy/ppo.yaml")
    assert old["n_envs"] == 2 and "action_mode" not in old["env_kwargs"]  # the shipped models' recipe


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_every_current_recipe_trains_with_fused_adam_and_the_same_eps_as_sb3s_default(algo):
    """Fused Adam is a faster kernel, not another optimiser: PPO keeps SB3's eps of 1e-5 (which SB3
    sets only when no optimizer_kwargs are given), SAC torch's 1e-8."""
    import yaml
    from stable_baselines3.common.vec_env import DummyVecEnv

    from baselines.training import HYPERPARAMS_DIR, _policy_kwargs, algo_class

    table = yaml.safe_load((HYPERPARAMS_DIR / f"{algo}.yaml").read_text())
    venv = DummyVecEnv([lambda: gym.make(ROUTE)])
    for key in table:
        hp = load_hyperparams(algo, key)
        pk = _policy_kwargs(hp["policy_kwargs"])
        kw = {"n_steps": 64, "batch_size": 64} if algo == "ppo" else {"buffer_size": 100}
        model = algo_class(algo)("MlpPolicy", venv, policy_kwargs=pk, device="cpu", seed=0, **kw)
        opts = [model.policy.optimizer] if algo == "ppo" else [model.actor.optimizer, model.critic.optimizer]
        for opt in opts:
            assert type(opt).__name__ == "Adam" and opt.defaults["fused"] is True, key
            assert opt.defaults["eps"] == (1e-5 if algo == "ppo" else 1e-8), key
    venv.close()


def test_fused_adam_training_is_deterministic_and_close_to_the_unfused_update():
    """Two PPO runs of the mix's policy settings with one seed end with the same parameters bit for bit;
    without fused=True the parameters differ only by rounding."""
    import torch
    from stable_baselines3 import PPO

    from baselines.training import _policy_kwargs

    def trained(fused: bool) -> list[torch.Tensor]:
        pk = _policy_kwargs(load_hyperparams("ppo", "mix")["policy_kwargs"])
        pk["optimizer_kwargs"] = {"eps": 1e-5, "fused": fused}
        model = PPO("MlpPolicy", ROUTE, n_steps=64, batch_size=32, n_epochs=2, policy_kwargs=pk, device="cpu", seed=3)
        model.learn(128)
        return [p.detach().clone() for p in model.policy.parameters()]

    a, b, plain = trained(True), trained(True), trained(False)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert max(float((x - y).abs().max()) for x, y in zip(a, plain, strict=True)) < 1e-4


def test_a_model_with_env_options_acts_on_the_default_env_as_in_training(tmp_path):
    """The harness drives every policy on the default env: the saved options make SB3Policy rebuild
    the observation and turn the speed setpoint into the default env's action."""
    from stable_baselines3 import PPO

    opts = {"observation": {"blocks": ["lookahead", "objects", "prev_action", "cruise"]}, "action_mode": "speed"}
    train_env = gym.make(LATERAL, **opts, reward_mode="criteria")
    model = PPO("MlpPolicy", train_env, seed=0, device="cpu", n_steps=64)
    save_with_stats(model, tmp_path / "m.zip", {**opts, "reward_mode": "criteria", "balance": "steps"})
    side = json.loads((tmp_path / "m.env.json").read_text())  # what the policy needs, and the rest of the recipe
    assert side == {**opts, "trained_with": {"norm_obs": False, "env_kwargs": {"reward_mode": "criteria",
                                                                             "balance": "steps"}}}
    policy = SB3Policy.load("ppo", tmp_path / "m.zip")
    env = gym.make(LATERAL)
    obs, info = env.reset(seed=2)
    o_tr, _ = train_env.reset(seed=2)
    policy.reset(obs, reset_info := info)
    for _ in range(30):
        a = policy.act(obs, info)
        ref, _ = model.predict(o_tr, deterministic=True)
        o_tr, *_ = train_env.step(np.clip(ref, -1, 1))
        obs, _, term, _, info = env.step(a)
        assert np.array_equal(policy.adapter.observe(obs, info), o_tr)
        if term:
            break
    # a model whose options do not fit the env it is given says so
    (tmp_path / "m.env.json").write_text(json.dumps({"observation": {"blocks": ["cruise"]}}))
    with pytest.raises(ValueError, match="observes 145 values"):
        SB3Policy.load("ppo", tmp_path / "m.zip").reset(obs, reset_info)


def test_export_ships_the_env_options_with_the_model(tmp_path):
    from baselines.export import export_run

    run = tmp_path / "run"
    (run / "eval").mkdir(parents=True)
    (run / "best_model.zip").write_bytes(b"zip")
    (run / "best_model.env.json").write_text(json.dumps({"action_mode": "speed"}))
    (run / "train_record.json").write_text(json.dumps({"command": "python train.py"}))
    (run / "config.json").write_text(json.dumps({"hyperparams": {"n_envs": 8}}))
    np.savez(run / "eval" / "evaluations.npz", timesteps=[100], results=[[1.0, 2.0]], ep_lengths=[[5, 5]])
    out = export_run(run, "ppo_x", dest=tmp_path / "models")
    assert json.loads(out.with_suffix(".env.json").read_text()) == {"action_mode": "speed"}


def test_the_mix_can_draw_the_templates_on_the_procedural_train_split():
    # issue 16: train on generated layouts (the train split) instead of the eight bundled houses
    from baselines.wrappers import ScenarioMixEnv

    env = ScenarioMixEnv(procedural="train", balance="steps", random_start={"route": 0.5, "coverage": 0.5},
                         action_mode="speed", info_level="minimal")
    assert len(env.env_ids) == 8 and all(i.startswith("GreenSpray/Procedural") for i in env.env_ids)
    layouts = set()
    for ep in range(4):
        obs, info = env.reset(seed=ep)
        assert env.observation_space.contains(obs)
        inner = env.active.unwrapped
        meta = inner.episode.meta
        assert meta["split"] == "train" and 0 <= meta["layout_index"] < 1_000_000
        layouts.add(meta["layout_seed"])
        for _ in range(3):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert len(layouts) > 1  # a layout drawn per episode
    with pytest.raises(ValueError, match="not both"):
        ScenarioMixEnv(env_ids=["GreenSpray/Route-v0"], procedural="train")
    with pytest.raises(ValueError, match="'train' or 'test'"):
        ScenarioMixEnv(procedural="dev")
