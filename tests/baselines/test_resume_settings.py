"""``train.py --resume RUN_DIR`` continues a run with its own settings (a user's trial: a 32-env,
120k-step run resumed by its folder alone went on with the YAML's 8 envs and 2M steps, and
config.json was rewritten with them): the run's n_envs, vec env, target and hyperparameters come from
its folder, an explicit option overrides them with a note, one that cannot apply is refused before
anything is written, and a resumed session's envs are seeded anew, deterministically."""

import json
import os
import shutil
import signal

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback

import train
from baselines.training import (
    RESUME_SEED_LOW,
    TRAIN_SEED_BASE,
    TrainArgs,
    latest_checkpoint,
    load_hyperparams,
    resumed_args,
    session_seed,
)

ENV = "GreenSpray/LateralCrossing-v0"  # short episodes
N_ENVS = 3  # not the hyperparameter file's (2), nor any default
TARGET = 768  # 2 rollouts of 128 steps x 3 envs; the file's is 200000
STOP_AT = 384  # Ctrl-C after the first rollout
CLI = [
    "--algo", "ppo", "--env", ENV, "--seed", "5", "--n-timesteps", str(TARGET), "--n-envs", str(N_ENVS),
    "--vec-env", "dummy", "--eval-every", "100000", "--n-eval-episodes", "1", "--checkpoint-every", "100000",
    "--set", "n_steps=128", "--set", "batch_size=64", "--set", "n_epochs=1", "--no-progress-bar", "--verbose", "0",
]  # fmt: skip


class _Interrupt(BaseCallback):
    def __init__(self, at_steps: int):
        super().__init__()
        self.at_steps = at_steps

    def _on_step(self) -> bool:
        if self.num_timesteps == self.at_steps:
            os.kill(os.getpid(), signal.SIGINT)
        return True


class _ResetObs(BaseCallback):
    """The raw observations of the envs' first reset in this session (what their seeds decide)."""

    def __init__(self, into: list):
        super().__init__()
        self.into = into

    def _on_training_start(self) -> None:
        self.into.append(self.model.get_vec_normalize_env().get_original_obs().copy())

    def _on_step(self) -> bool:
        return True


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A run Ctrl-C'd at STOP_AT of TARGET steps, with its first reset's observations."""
    run_dir = tmp_path_factory.mktemp("runs") / "intr"
    args = train.parse_args([*CLI, "--runs-dir", str(run_dir.parent), "--run-name", run_dir.name])
    obs: list = []
    train.train(args, extra_callbacks=[_Interrupt(STOP_AT), _ResetObs(obs)])
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["status"] == "interrupted" and rec["timesteps"] == STOP_AT
    return run_dir, obs[0]


def _copy(run, tmp_path, name="run"):
    return shutil.copytree(run, tmp_path / name)


def _snapshot(d):
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def test_a_run_resumed_by_its_folder_alone_keeps_its_settings(interrupted, tmp_path, capsys):
    run_dir = _copy(interrupted[0], tmp_path)
    config = (run_dir / "config.json").read_bytes()
    capsys.readouterr()
    assert train.main(["--resume", str(run_dir), "--no-progress-bar"]) == 0  # (no other option)
    out = capsys.readouterr().out
    assert f"with its settings: ppo on {ENV}, seed 5, {N_ENVS} envs (dummy), target {TARGET} steps" in out
    rec = json.loads((run_dir / "train_record.json").read_text())
    first, resumed = rec["sessions"]
    assert resumed["status"] == "finished" and resumed["start_timesteps"] == STOP_AT
    assert resumed["n_envs"] == N_ENVS and resumed["target_timesteps"] == TARGET and "overrides" not in resumed
    assert resumed["args"]["vec_env"] == "dummy" and resumed["args"]["extra"]["n_steps"] == 128
    assert rec["timesteps"] == TARGET and rec["target_timesteps"] == TARGET and rec["n_envs"] == N_ENVS
    assert first["target_timesteps"] == TARGET and first["args"]["n_envs"] == N_ENVS
    assert (run_dir / "config.json").read_bytes() == config  # the run's own, not the resumed session's
    assert sorted(p.name for p in (run_dir / "monitor" / f"from_{STOP_AT}").glob("*.monitor.csv")) == [
        f"{i}.monitor.csv" for i in range(N_ENVS)
    ]
    assert latest_checkpoint(run_dir)[1] == TARGET
    # (and the hyperparameter file's would have been others: the test tells them apart)
    hp = load_hyperparams("ppo", ENV)
    assert hp["n_envs"] != N_ENVS and hp["n_timesteps"] != TARGET


def test_an_explicit_option_on_resume_overrides_the_runs_and_says_so(interrupted, tmp_path, capsys):
    run_dir = _copy(interrupted[0], tmp_path)
    config = (run_dir / "config.json").read_bytes()
    capsys.readouterr()
    cli = ["--resume", str(run_dir), "--no-progress-bar", "--verbose", "0", "--n-timesteps", "1152"]
    assert train.main(cli) == 0
    err = capsys.readouterr().err.splitlines()
    assert err == [f"note: --n-timesteps 1152 overrides the run's {TARGET}"], err
    rec = json.loads((run_dir / "train_record.json").read_text())
    resumed = rec["sessions"][-1]
    assert resumed["target_timesteps"] == 1152 and rec["timesteps"] == 1152 and resumed["n_envs"] == N_ENVS
    assert resumed["overrides"] == {"n_timesteps": {"run": TARGET, "session": 1152}}
    assert (run_dir / "config.json").read_bytes() == config
    # resumed again by its folder: as its last session ran (to 1152, not config.json's 768); an option
    # given with the run's own value is no override, and no note
    assert train.main([*cli[:-2], "--n-envs", str(N_ENVS), "--set", "n_steps=128"]) == 0
    err = capsys.readouterr().err
    assert "note:" not in err and "the run is at 1152 steps, at or past its target of 1152" in err


@pytest.mark.parametrize(
    ("option", "says"),
    [
        (["--algo", "sac"], "--algo sac: {run} was trained with algo ppo and a resumed run keeps it (its "
                            "checkpoint is a PPO model); leave --algo out, or start a new run"),
        (["--env", "mix"], f"--env mix: {{run}} was trained with env {ENV} and a resumed run keeps it"),
        (["--seed", "9"], "--seed 9: {run} was trained with seed 5 and a resumed run keeps it"),
        (["--n-eval-episodes", "4"], "--n-eval-episodes 4: {run} was trained with n_eval_episodes 1"),
        (["--set", "learning_rate=0.001"], "--set: a resumed run keeps the hyperparameters its checkpoint's "
                                           "model was built with (learning_rate 0.0003 -> 0.001)"),
    ],
)  # fmt: skip
def test_an_option_that_cannot_apply_on_resume_is_refused_before_anything_is_written(
    interrupted, tmp_path, capsys, option, says
):
    run_dir = _copy(interrupted[0], tmp_path)
    before = _snapshot(run_dir)
    capsys.readouterr()
    assert train.main(["--resume", str(run_dir), "--no-progress-bar", *option]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("train.py: error: " + says.format(run=run_dir)), err
    assert _snapshot(run_dir) == before  # nothing written


def _monitor_rows(run_dir, start):
    rows = []
    for f in sorted((run_dir / "monitor" / f"from_{start}").glob("*.monitor.csv")):
        rows += [line.split(",")[:2] for line in f.read_text().splitlines()[2:] if line.strip()]  # (r, l)
    return rows


def test_a_resumed_session_is_seeded_anew_and_deterministically(interrupted, tmp_path):
    run, first_obs = interrupted
    a, b = _copy(run, tmp_path, "a"), _copy(run, tmp_path, "b")
    obs = {}
    for d in (a, b):
        got: list = []
        train.train(train.parse_args(["--resume", str(d), "--no-progress-bar", "--verbose", "0"]),
                    extra_callbacks=[_ResetObs(got)])  # fmt: skip
        obs[d.name] = got[0]
    # not session 1's episodes again: its envs started elsewhere
    assert obs["a"].shape == first_obs.shape and not np.allclose(obs["a"], first_obs)
    # the same interrupted run resumed twice: the same session
    np.testing.assert_array_equal(obs["a"], obs["b"])
    assert _monitor_rows(a, STOP_AT) == _monitor_rows(b, STOP_AT) and _monitor_rows(a, STOP_AT)
    ra, rb = (json.loads((d / "train_record.json").read_text()) for d in (a, b))
    assert ra["sessions"][0]["env_seed"] == TRAIN_SEED_BASE + 1000 * 5
    assert ra["sessions"][1]["env_seed"] == rb["sessions"][1]["env_seed"] == session_seed(5, STOP_AT)
    assert ra["sessions"][1]["env_seed"] >= RESUME_SEED_LOW and session_seed(5, STOP_AT) != session_seed(5, 768)
    from stable_baselines3 import PPO

    pa, pb = (PPO.load(d / "final_model.zip", device="cpu").policy.state_dict() for d in (a, b))
    for k in pa:
        np.testing.assert_array_equal(pa[k].numpy(), pb[k].numpy())


def test_an_off_policy_run_keeps_its_n_envs_and_a_library_call_gives_what_differs_from_the_defaults(tmp_path):
    # a SAC run's replay buffer holds its envs' transitions: another --n-envs cannot apply
    run = tmp_path / "sac_run"
    run.mkdir()
    hp = load_hyperparams("sac", ENV)
    args = {"algo": "sac", "env": ENV, "seed": 1, "n_timesteps": 600, "n_envs": 1, "extra": {}, "hyperparams": None}
    (run / "config.json").write_text(json.dumps({"args": args, "hyperparams": hp, "n_timesteps": 600, "n_envs": 1}))
    with pytest.raises(ValueError, match=r"^--n-envs 4: .* is a SAC run of 1 envs and its replay buffer"):
        resumed_args(train.parse_args(["--resume", str(run), "--n-envs", "4"]), run)
    # TrainArgs(resume=...) alone (no command line): the run's settings; a field set apart from its default
    # (n_timesteps) is given
    got, got_hp, overrides = resumed_args(TrainArgs(resume=str(run), n_timesteps=900), run)
    assert (got.algo, got.env, got.seed, got.n_envs, got.n_timesteps) == ("sac", ENV, 1, 1, 900)
    assert got_hp == json.loads(json.dumps(hp)) and overrides == {"n_timesteps": (600, 900)}
