"""train.py end to end on a few thousand steps: the run folder, --resume, Ctrl-C, reloading a model."""

import json
import os
import signal

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import train
from baselines.sb3_policy import SB3Policy, find_obs_norm
from baselines.training import TrainArgs, latest_checkpoint, load_hyperparams
from baselines.wrappers import make_env

ENV = "GreenSpray/LateralCrossing-v0"  # short episodes (16 s): cheap evaluations
TINY_PPO = ["--set", "n_steps=256", "--set", "batch_size=128", "--set", "n_epochs=2"]


def _cli(runs_dir, *extra):
    return [
        "--algo", "ppo", "--env", ENV, "--seed", "3", "--runs-dir", str(runs_dir), "--no-progress-bar",
        "--eval-every", "1024", "--n-eval-episodes", "2", "--checkpoint-every", "1024", "--verbose", "0",
        *TINY_PPO, *extra,
    ]  # fmt: skip


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    runs = tmp_path_factory.mktemp("runs")
    train.main(_cli(runs, "--n-timesteps", "2048", "--n-envs", "2", "--vec-env", "subproc"))
    (run_dir,) = list(runs.iterdir())
    return run_dir


def test_train_writes_the_run_folder(ppo_run):
    assert ppo_run.name.startswith("GreenSpray_LateralCrossing-v0__ppo__3__")
    for p in (
        "best_model.zip",
        "best_model.obs_norm.json",
        "final_model.zip",
        "final_model.obs_norm.json",
        "config.json",
        "train_record.json",
        "eval/evaluations.npz",
    ):
        assert (ppo_run / p).is_file(), p
    assert list((ppo_run / "tb").rglob("events.out.tfevents.*"))
    assert sorted(p.name for p in (ppo_run / "monitor" / "from_0").glob("*.monitor.csv")) == [
        "0.monitor.csv", "1.monitor.csv"
    ]  # fmt: skip
    assert latest_checkpoint(ppo_run)[1] == 2048
    assert (ppo_run / "checkpoints" / "ppo_vecnormalize_2048_steps.pkl").is_file()
    rec = json.loads((ppo_run / "train_record.json").read_text())
    assert rec["timesteps"] == 2048 and rec["n_envs"] == 2 and not rec["interrupted"]
    assert rec["eval"]["n_evaluations"] == 2 and 0.0 <= rec["eval"]["final"]["success_rate"] <= 1.0
    evals = np.load(ppo_run / "eval" / "evaluations.npz")
    assert list(evals["timesteps"]) == [1024, 2048] and evals["successes"].shape == (2, 2)
    cfg = json.loads((ppo_run / "config.json").read_text())
    assert cfg["hyperparams"]["n_steps"] == 256  # --set reached the algorithm


def test_resume_carries_the_step_counter_on(ppo_run):
    run_dir = train.train(
        TrainArgs(**{**vars(train.parse_args(_cli(ppo_run.parent, "--n-timesteps", "3072", "--n-envs", "2",
                                                  "--vec-env", "dummy"))),
                     "resume": str(ppo_run)})
    )  # fmt: skip
    assert run_dir == ppo_run
    assert latest_checkpoint(ppo_run)[1] == 3072
    rec = json.loads((ppo_run / "train_record.json").read_text())
    assert rec["timesteps"] == 3072 and rec["timesteps_this_session"] == 1024 and len(rec["sessions"]) == 2
    assert list(np.load(ppo_run / "eval" / "evaluations.npz")["timesteps"]) == [1024, 2048, 3072]
    assert PPO.load(ppo_run / "final_model.zip", device="cpu").num_timesteps == 3072
    assert (ppo_run / "monitor" / "from_2048").is_dir()


def test_saved_model_reloads_and_acts_identically(ppo_run):
    env = make_env(ENV)
    obs, info = env.reset(seed=11)
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, 0.1], dtype=np.float32))
    ckpt, steps = latest_checkpoint(ppo_run)
    a = SB3Policy.load("ppo", ckpt).act(obs, info)
    b = SB3Policy.load("ppo", ckpt).act(obs, info)
    assert a.dtype == np.float32 and a.shape == (2,) and np.all(np.abs(a) <= 1.0)
    np.testing.assert_array_equal(a, b)
    # the same action as SB3's own VecNormalize path, i.e. the statistics came along with the model
    vn = VecNormalize.load(str(ppo_run / "checkpoints" / f"ppo_vecnormalize_{steps}_steps.pkl"),
                           DummyVecEnv([lambda: make_env(ENV)]))  # fmt: skip
    ref, _ = PPO.load(ckpt, device="cpu").predict(vn.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(a, ref, atol=1e-6)
    # the JSON statistics beside the final model equal the pickled ones of the last checkpoint
    norm = find_obs_norm(ppo_run / "final_model.zip")
    np.testing.assert_allclose(norm.mean, vn.obs_rms.mean)
    assert not np.array_equal(norm(obs), obs)


class _Interrupt(BaseCallback):
    """Signals this process at a given step, as Ctrl-C (SIGINT) or a scheduler's SIGTERM would."""

    def __init__(self, at_steps: int, sig: int):
        super().__init__()
        self.at_steps, self.sig = at_steps, sig

    def _on_step(self) -> bool:
        if self.num_timesteps == self.at_steps:
            os.kill(os.getpid(), self.sig)
        return True


def test_interrupt_saves_and_sac_resumes_with_its_replay_buffer(tmp_path):
    args = TrainArgs(algo="sac", env=ENV, seed=1, n_timesteps=600, n_envs=1, runs_dir=str(tmp_path),
                     eval_every=10_000, n_eval_episodes=1, checkpoint_every=10_000, progress_bar=False, verbose=0,
                     extra={"learning_starts": 100, "batch_size": 64})  # fmt: skip
    run_dir = train.train(args, extra_callbacks=[_Interrupt(300, signal.SIGTERM)])
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["interrupted"] and rec["timesteps"] == 300
    assert (run_dir / "final_model.zip").is_file()
    assert (run_dir / "checkpoints" / "sac_replay_buffer_300_steps.pkl").is_file()
    assert (run_dir / "checkpoints" / "sac_vecnormalize_300_steps.pkl").is_file()
    train.train(TrainArgs(**{**vars(args), "resume": "latest"}))
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["timesteps"] >= 600 and not rec["interrupted"]  # SAC collects train_freq (16) steps at a time
    assert rec["timesteps_this_session"] == rec["timesteps"] - 300


def test_the_final_evaluation_is_of_the_final_model(tmp_path):
    # the evaluation at 512 steps was once recorded as eval.final of a model trained on to 768
    cli = [a if a != "1024" else "512" for a in _cli(tmp_path)]  # evaluate every 512 steps
    assert train.main([*cli, "--n-timesteps", "768", "--n-envs", "1", "--vec-env", "dummy", "--run-name", "r"]) == 0
    rec = json.loads((tmp_path / "r" / "train_record.json").read_text())
    assert rec["timesteps"] == 768 and rec["eval"]["final"]["timesteps"] == 768 and rec["eval"]["n_evaluations"] == 2
    assert list(np.load(tmp_path / "r" / "eval" / "evaluations.npz")["timesteps"]) == [512, 768]
    # a run interrupted before its final evaluation names its last one so, with its step
    args = TrainArgs(**{**vars(train.parse_args([*cli, "--n-envs", "1", "--vec-env", "dummy"])),
                        "n_timesteps": 2048, "run_name": "i"})  # fmt: skip
    train.train(args, extra_callbacks=[_Interrupt(768, signal.SIGTERM)])
    rec = json.loads((tmp_path / "i" / "train_record.json").read_text())
    assert rec["interrupted"] and rec["timesteps"] == 768 and "final" not in rec["eval"]
    assert rec["eval"]["last"]["timesteps"] == 512


def test_hyperparams_are_keyed_by_env_id_with_a_default():
    for algo in ("ppo", "sac"):
        mix = load_hyperparams(algo, "mix")
        assert mix["n_timesteps"] > 0 and mix["n_envs"] >= 1 and "policy_kwargs" in mix and "normalize" in mix
        assert load_hyperparams(algo, "GreenSpray/Oncoming-v0") == load_hyperparams(algo, "default")


def test_help_documents_every_option(capsys):
    with pytest.raises(SystemExit):
        train.parse_args(["--help"])
    out = capsys.readouterr().out
    for opt in ("--algo", "--env", "--seed", "--n-timesteps", "--n-envs", "--resume", "--eval-every",
                "--checkpoint-every", "--vec-env", "--progress-bar", "--set"):  # fmt: skip
        assert opt in out


def test_help_says_what_vec_env_auto_picks(capsys):
    # the help once said "auto: subproc when n_envs > 1"; auto picks native without a core per env and one more
    from baselines.training import vec_env_kind

    with pytest.raises(SystemExit):
        train.parse_args(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "auto: subproc where the machine has a core per env and one more for the learner (1 < n_envs < cores), " \
           "else native;" in out  # fmt: skip
    assert [vec_env_kind("auto", n, cores=4) for n in (1, 2, 3, 4)] == ["native", "subproc", "subproc", "native"]


def test_only_algorithms_with_a_hyperparameter_file_are_offered(capsys):
    # --algo once offered td3, which has no baselines/hyperparams/td3.yaml (and no shipped model)
    from baselines.training import ALGOS, HYPERPARAMS_DIR, TRAINABLE_ALGOS
    from harness.policy import make_policy

    assert TRAINABLE_ALGOS == tuple(a for a in ALGOS if (HYPERPARAMS_DIR / f"{a}.yaml").is_file())
    assert {"ppo", "sac"} <= set(TRAINABLE_ALGOS)
    with pytest.raises(SystemExit):
        train.parse_args(["--help"])
    assert f"--algo {{{','.join(TRAINABLE_ALGOS)}}}" in capsys.readouterr().out
    if "td3" not in TRAINABLE_ALGOS:
        with pytest.raises(SystemExit) as e:
            train.parse_args(["--algo", "td3"])
        assert e.value.code == 2 and "invalid choice: 'td3'" in capsys.readouterr().err
        with pytest.raises(ValueError, match=r"^no shipped td3 model, and train.py trains ppo, sac only; pass a saved "
                                             r"TD3 model: td3:path/to/model.zip$"):  # fmt: skip
            make_policy("td3:shipped")


def test_trained_model_runs_an_episode_through_the_harness(ppo_run):
    from harness.runner import Job, run_episode

    spec = f"ppo:{ppo_run / 'best_model.zip'}"
    record, trace = run_episode(Job(spec, "lateral-crossing", 0))
    assert record["policy"] == spec and len(trace) == record.get("steps", len(trace)) and len(trace) > 0
    assert isinstance(record["passed"], bool) and isinstance(record["collision"], bool)


def test_env_kwargs_reach_every_env_of_the_mix():
    from baselines.training import make_vec_env

    venv = make_vec_env("mix", 1, "dummy", env_kwargs={"reward": {"harsh_accel": 0.002, "goal": 25.0}})
    mix = venv.envs[0].unwrapped
    assert len(mix.envs) >= 1
    for e in mix.envs:
        assert e.unwrapped.reward_config.harsh_accel == 0.002 and e.unwrapped.reward_config.goal == 25.0
    plain = make_vec_env(ENV, 1, "dummy").envs[0].unwrapped
    assert plain.reward_config.harsh_accel == 0.005  # the env's own default is untouched
    venv.reset()
    _, _, _, infos = venv.step(np.array([[1.0, 0.0]], dtype=np.float32))
    assert "harsh_accel" in infos[0]["reward_terms"]


def test_unknown_env_kwargs_fail_before_training(tmp_path):
    bad = {"env_kwargs": {"reward": {"no_such_term": 1.0}}}
    args = TrainArgs(algo="ppo", env=ENV, seed=0, n_timesteps=256, n_envs=1, runs_dir=str(tmp_path),
                     progress_bar=False, verbose=0, extra=bad)  # fmt: skip
    with pytest.raises(ValueError, match="no_such_term"):
        train.train(args)


def test_shipped_recipes_env_kwargs_are_valid():
    for algo in ("ppo", "sac"):
        kw = load_hyperparams(algo, "mix").get("env_kwargs") or {}
        mix_only = ("weights", "balance", "random_start")  # (the mix's own options, baselines/wrappers.py)
        make_env("mix", **kw).close()
        env = make_env(ENV, **{k: v for k, v in kw.items() if k not in mix_only})  # raises on an unknown key
        for term, weight in (kw.get("reward") or {}).items():
            assert getattr(env.unwrapped.reward_config, term) == weight
        env.close()


def test_mix_monitor_names_each_episodes_scenario(tmp_path):
    import csv

    from baselines.training import make_vec_env
    from baselines.wrappers import SCENARIO_IDS

    only_first = [1.0] + [0.0] * (len(SCENARIO_IDS) - 1)  # the mix's weights, through env_kwargs
    venv = make_vec_env("mix", 1, "dummy", monitor_dir=tmp_path, env_kwargs={"weights": only_first})
    venv.seed(5)
    venv.reset()
    done = False
    while not done:
        _, _, dones, _ = venv.step(np.array([[0.0, 0.0]], dtype=np.float32))
        done = bool(dones[0])
    venv.close()
    lines = (tmp_path / "0.monitor.csv").read_text().splitlines()
    rows = list(csv.DictReader(lines[1:]))  # line 0 is Monitor's JSON header
    assert len(rows) == 1 and rows[0]["scenario_id"] == SCENARIO_IDS[0]
    assert rows[0]["is_success"] in ("True", "False")


def test_training_episodes_and_curves_from_a_run(ppo_run, tmp_path):
    from baselines.export import plot_curves, training_episodes

    tr = training_episodes(ppo_run)
    n_rows = sum(len(p.read_text().splitlines()) - 2 for p in (ppo_run / "monitor").rglob("*.monitor.csv"))
    assert len(tr["steps"]) == n_rows > 0
    assert np.all(np.diff(tr["steps"]) > 0)  # episodes in the order they ended, sessions carried on
    assert tr["steps"][-1] <= json.loads((ppo_run / "train_record.json").read_text())["timesteps"]
    assert set(np.unique(tr["success"])) <= {0.0, 1.0}
    png = plot_curves([ppo_run], tmp_path / "curves.png", labels=["ppo seed 3"])
    assert png.stat().st_size > 10_000


def test_harness_results_go_into_the_model_note(tmp_path):
    from baselines.export import add_harness_eval

    (tmp_path / "ppo_mix_seed7.json").write_text(json.dumps({"command": "python train.py"}))
    rows = [
        {"policy": f"ppo:{tmp_path}/ppo_mix_seed7.zip", "scenario": "route", "seed": s, "passed": s == 0,
         "success": s < 2, "collision": s == 2, "route_completion": c}
        for s, c in ((0, 1.0), (1, 0.5), (2, 0.0))
    ] + [{"policy": "stack", "scenario": "route", "seed": 0, "passed": True, "success": True, "collision": False,
          "route_completion": 1.0}]  # fmt: skip
    records = tmp_path / "records.jsonl"
    records.write_text("\n".join(json.dumps(r) for r in rows))
    (note,) = add_harness_eval(records, tmp_path)
    got = json.loads(note.read_text())
    assert got["command"] == "python train.py"
    route = got["harness_eval"]["per_scenario"]["route"]
    assert route == {"seeds": [0, 1, 2], "passed": 1, "goal_reached": 2, "contact": 1, "route_completion_mean": 0.5}


def test_harness_results_of_the_shipped_models_go_into_their_notes(tmp_path, monkeypatch, capsys):
    # after `make run` every record is "ppo:shipped"; --harness once took "shipped" for a path,
    # skipped them all without a word and exited 0 having changed nothing
    from baselines import export, sb3_policy

    monkeypatch.setattr(sb3_policy, "MODELS_DIR", tmp_path)
    (tmp_path / "shipped.json").write_text(json.dumps({"ppo": {"best": "ppo_mix_seed1.zip", "models": []}}))
    (tmp_path / "ppo_mix_seed1.zip").write_bytes(b"zip")
    (tmp_path / "ppo_mix_seed1.json").write_text(json.dumps({"command": "python train.py"}))
    rec = {"scenario": "route", "seed": 0, "passed": True, "success": True, "collision": False, "route_completion": 1.0}
    records = tmp_path / "records.jsonl"
    policies = ("ppo:shipped", "stack", "sac:shipped")
    records.write_text("".join(json.dumps({**rec, "policy": p}) + "\n" for p in policies))
    assert export.main(["--harness", str(records), "--dest", str(tmp_path)]) == 0
    out, err = capsys.readouterr()
    assert out.strip() == str(tmp_path / "ppo_mix_seed1.json")
    got = json.loads((tmp_path / "ppo_mix_seed1.json").read_text())["harness_eval"]["per_scenario"]["route"]
    assert got["seeds"] == [0] and got["passed"] == 1
    assert "skipped the records of stack: not a saved model" in err
    assert "skipped the records of sac:shipped: no shipped sac" in err
    # records of no model in --dest: said, and a failure (exit 1), not a silent success
    records.write_text(json.dumps({**rec, "policy": "stack"}) + "\n")
    assert export.main(["--harness", str(records), "--dest", str(tmp_path)]) == 1
    assert "nothing was changed" in capsys.readouterr().err


def test_harness_export_refuses_a_damaged_record(tmp_path, capsys):
    # export read records.jsonl itself: a hand-edited "passed": "maybe" counted as a pass and a line
    # cut by a kill was a JSONDecodeError traceback; it now reads through the harness's reader
    from baselines import export

    (tmp_path / "ppo_mix_seed7.json").write_text(json.dumps({"command": "python train.py"}))
    rec = {"policy": f"ppo:{tmp_path}/ppo_mix_seed7.zip", "scenario": "route", "seed": 0, "passed": True,
           "success": True, "collision": False, "route_completion": 1.0}
    records = tmp_path / "records.jsonl"
    for bad in (json.dumps({**rec, "seed": 1, "passed": "maybe"}), '{"policy": "ppo:x", "scen'):
        records.write_text(json.dumps(rec) + "\n" + bad + "\n")
        assert export.main(["--harness", str(records), "--dest", str(tmp_path)]) == 1
        err = capsys.readouterr().err
        assert "line 2 is not a usable record" in err and "Traceback" not in err
        assert "harness_eval" not in json.loads((tmp_path / "ppo_mix_seed7.json").read_text())
    assert export.main(["--harness", str(tmp_path / "none.jsonl"), "--dest", str(tmp_path)]) == 1
    assert "no records file" in capsys.readouterr().err


def test_a_finished_run_resumes_and_bad_input_is_one_line(tmp_path, capsys):
    """A run shorter than --checkpoint-every still ends with a checkpoint, so --resume with more steps
    continues it; a resume of a folder with nothing to resume from is a one-line error (exit 2)."""
    runs = tmp_path / "runs"
    cli = [a if a != "1024" else "100000" for a in _cli(runs)]  # no periodic checkpoint, no periodic eval
    assert train.main([*cli, "--n-timesteps", "512", "--n-envs", "1", "--vec-env", "dummy"]) == 0
    (run_dir,) = list(runs.iterdir())
    assert latest_checkpoint(run_dir)[1] == 512
    assert (
        train.main([*cli, "--n-timesteps", "1024", "--n-envs", "1", "--vec-env", "dummy", "--resume", str(run_dir)])
        == 0
    )
    assert latest_checkpoint(run_dir)[1] == 1024
    capsys.readouterr()
    # a resume of a run already at its target said "resuming ... (1024 steps)" and did nothing, silently
    assert train.main([*cli, "--n-timesteps", "1000", "--n-envs", "1", "--vec-env", "dummy", "--resume",
                       str(run_dir)]) == 0  # fmt: skip
    warn = "warning: the run is at 1024 steps, at or past its target of 1000: nothing to train"
    assert warn in capsys.readouterr().err
    assert json.loads((run_dir / "train_record.json").read_text())["warnings"][0].startswith(warn[9:])
    assert train.main([*cli, "--resume", str(tmp_path / "nothing")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("train.py: error: no checkpoint in") and "Traceback" not in err


def test_train_on_the_native_vec_env_evaluates_and_resumes(tmp_path):
    # the held-out evaluation syncs VecNormalize's statistics down both wrapper chains; the native
    # env's VecMonitor once made them differ and the first evaluation failed with an AssertionError
    train.main(_cli(tmp_path, "--n-timesteps", "1024", "--n-envs", "2", "--vec-env", "native"))
    (run_dir,) = list(tmp_path.iterdir())
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["status"] == "finished" and rec["timesteps"] == 1024
    assert (run_dir / "eval" / "evaluations.npz").is_file()
    train.main(_cli(tmp_path, "--n-timesteps", "2048", "--n-envs", "2", "--vec-env", "native", "--resume"))
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["status"] == "finished" and rec["timesteps"] == 2048
    assert len(np.load(run_dir / "eval" / "evaluations.npz")["timesteps"]) == 2


def test_train_on_the_native_vec_env_evaluates_the_mix(tmp_path):
    # the held-out evaluation wraps the mix in its episode list; the native env once looked for the
    # mix's scenario only on the outer wrapper and VecMonitor failed with KeyError 'scenario_id'
    args = ["--algo", "ppo", "--env", "mix", "--seed", "0", "--runs-dir", str(tmp_path), "--no-progress-bar",
            "--eval-every", "512", "--n-eval-episodes", "1", "--checkpoint-every", "512", "--verbose", "0",
            "--n-timesteps", "512", "--n-envs", "2", "--vec-env", "native", *TINY_PPO]
    train.main(args)
    (run_dir,) = list(tmp_path.iterdir())
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["status"] == "finished" and rec["timesteps"] == 512
    assert (run_dir / "eval" / "evaluations.npz").is_file()


def test_a_checkpoint_ships_and_acts_as_it_did_in_its_run(ppo_run, tmp_path):
    # a budget sweep evaluates checkpoints: the model shipped must be the one evaluated, statistics and all
    from baselines.export import export_run

    ckpt, steps = latest_checkpoint(ppo_run)
    out = export_run(ppo_run, "ppo_ckpt", dest=tmp_path, which=str(steps))
    assert out.read_bytes() == ckpt.read_bytes()
    assert out.with_suffix(".obs_norm.json").is_file()
    rec = json.loads(out.with_suffix(".json").read_text())
    assert rec["shipped"].startswith(f"checkpoints/ppo_{steps}_steps.zip")
    env = make_env(ENV)
    obs, info = env.reset(seed=4)
    np.testing.assert_array_equal(SB3Policy.load("ppo", out).act(obs, info), SB3Policy.load("ppo", ckpt).act(obs, info))
    with pytest.raises(FileNotFoundError):
        export_run(ppo_run, "none", dest=tmp_path, which="123")


def test_an_off_policy_run_keeps_only_its_newest_replay_buffer_and_resumes(tmp_path):
    # each checkpoint's replay buffer is the whole preallocated buffer whatever its fill (590 MB for
    # every checkpoint of SAC's 500k-transition mix recipe): a 500k run checkpointed every 50k once kept
    # 6 GB; only the newest is needed to resume
    args = TrainArgs(algo="sac", env=ENV, seed=2, n_timesteps=400, n_envs=1, runs_dir=str(tmp_path),
                     eval_every=10_000, n_eval_episodes=1, checkpoint_every=100, progress_bar=False, verbose=0,
                     extra={"learning_starts": 50, "batch_size": 32, "train_freq": 1, "gradient_steps": 1})  # fmt: skip
    run_dir = train.train(args)
    ck = run_dir / "checkpoints"
    assert sorted(p.name for p in ck.glob("*_replay_buffer_*")) == ["sac_replay_buffer_400_steps.pkl"]
    assert len(list(ck.glob("sac_*00_steps.zip"))) == 4  # every checkpoint's model stays (budget sweeps)
    train.train(TrainArgs(**{**vars(args), "n_timesteps": 600, "resume": "latest"}))
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["timesteps"] == 600 and rec["timesteps_this_session"] == 200
    assert sorted(p.name for p in ck.glob("*_replay_buffer_*")) == ["sac_replay_buffer_600_steps.pkl"]


def _model(algo: str, **kw):
    from stable_baselines3 import SAC

    venv = DummyVecEnv([lambda: make_env(ENV)] * 2)
    cls = {"ppo": PPO, "sac": SAC}[algo]
    return cls("MlpPolicy", venv, device="cpu", policy_kwargs={"net_arch": [8]}, **kw)


def test_a_session_says_what_its_arguments_do_not(tmp_path):
    from baselines.training import session_notices

    # PPO runs whole rollouts: 3000 asked of 256 steps x 2 envs runs 3072 (once without a word)
    notes, warns = session_notices("ppo", _model("ppo", n_steps=256, batch_size=64), 3000, {}, resuming=False)
    assert notes == ["--n-timesteps 3000 runs 3072 steps: PPO collects whole rollouts of 512 env steps "
                     "(n_steps 256 x 2 envs), so the target is rounded up"] and warns == []  # fmt: skip
    assert session_notices("ppo", _model("ppo", n_steps=256, batch_size=64), 3072, {}, False) == ([], [])
    # SAC below learning_starts was recorded "finished" without one gradient step
    notes, warns = session_notices("sac", _model("sac", learning_starts=5000), 600, {}, resuming=False)
    assert notes == [] and len(warns) == 1 and "learning_starts=5000" in warns[0] and "no gradient step" in warns[0]
    assert session_notices("sac", _model("sac", learning_starts=100), 600, {}, False) == ([], [])
    # the test split is for evaluation
    _, warns = session_notices("ppo", _model("ppo", n_steps=256, batch_size=64), 512, {"procedural": "test"}, False)
    assert warns and "training on the test split" in warns[0]
    _, warns = session_notices("ppo", _model("ppo", n_steps=256, batch_size=64), 512, {"split": "train"}, False)
    assert warns == []


def test_set_seed_is_refused_pointing_to_seed(tmp_path, capsys):
    # --set seed=5 went to SB3 while the run folder, train_record.json and the envs used --seed 0
    runs = tmp_path / "runs"
    assert train.main([*_cli(runs), "--set", "seed=5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["train.py: error: --set seed=5: the run's seed is --seed (it names the run folder and seeds "
                   "python, numpy, torch, the envs and SB3 together): pass --seed instead"]  # fmt: skip
    assert not runs.exists()
