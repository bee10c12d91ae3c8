"""train.py survives kills and bad input (issue 15, item 5), on tiny budgets: an early first checkpoint,
a folder with no checkpoint restarted in place, a killed session recorded with the steps it lost,
monitor files that never overlap, and every bad --set value refused in one line before a folder is made."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import train
from baselines.export import training_episodes
from baselines.sessions import input_problems, trim_monitors
from baselines.training import (
    EVAL_SEED_BASE,
    RESUME_SEED_LOW,
    algo_class,
    latest_checkpoint,
    load_hyperparams,
    seed_problem,
    session_seed,
)

ENV = "GreenSpray/LateralCrossing-v0"  # episodes of at most 160 steps: several in a tiny run
ROOT = Path(__file__).resolve().parents[2]


def _cli(runs_dir, *extra):
    return [
        "--algo", "ppo", "--env", ENV, "--seed", "4", "--runs-dir", str(runs_dir), "--no-progress-bar",
        "--eval-every", "100000", "--n-eval-episodes", "1", "--checkpoint-every", "100000", "--verbose", "0",
        "--n-envs", "1", "--vec-env", "dummy",
        "--set", "n_steps=128", "--set", "batch_size=64", "--set", "n_epochs=1", *extra,
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("setting", "says"),
    [
        ("n_steps=abc", "n_steps: must be a whole number, got str 'abc'"),
        ("batch_size=0", "batch_size: must be >= 1, got 0"),
        ("gamma=2", "gamma: must be <= 1, got 2"),
        ("learning_rate=NaN", "learning_rate: must be finite"),
        ("n_epochs=2.5", "n_epochs: must be a whole number, got 2.5"),
        ("nonsense=1", "nonsense: unknown hyperparameter for PPO"),
        ('env_kwargs={"reward": {"contact": "x"}}', "env_kwargs: invalid RewardConfig: contact='x'"),
        ('env_kwargs={"rewards": {}}', "env_kwargs: "),
        ("env_kwargs=3", "env_kwargs: must be a table of env options"),
    ],
)
def test_a_bad_set_value_is_one_line_before_any_folder(tmp_path, capsys, setting, says):
    runs = tmp_path / "runs"
    assert train.main([*_cli(runs), "--n-timesteps", "256", "--set", setting]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("train.py: error: " + says), err
    assert not runs.exists()  # nothing was written


def test_every_bad_value_gets_its_own_line(tmp_path, capsys):
    runs = tmp_path / "runs"
    args = ["--n-timesteps", "0", "--set", "gamma=-1", "--set", "batch_size=x", "--set", "typo=1"]
    assert train.main([*_cli(runs), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 4 and all(line.startswith("train.py: error: ") for line in err), err
    for word in ("gamma", "batch_size", "typo", "n_timesteps"):
        assert any(word in line for line in err), (word, err)
    assert not runs.exists()


@pytest.mark.parametrize(
    ("env", "says"),
    [
        ("GreenSpray/Nope-v0", "--env GreenSpray/Nope-v0 is not a registered env; valid: mix, GreenSpray/"),
        ("CartPole-v1", "--env CartPole-v1 is not a GreenSpray env; valid: mix, GreenSpray/"),  # (was gSDE's error)
        ("GreenSpray/Procedural-v0", "--env GreenSpray/Procedural-v0: GreenSpray/Procedural-v0 needs template="),
    ],
)
def test_a_bad_env_id_is_one_line_before_any_folder(tmp_path, capsys, env, says):
    runs = tmp_path / "runs"  # (each once left runs/<env>__ppo__4__<t>/ journalled "running" forever)
    cli = [a if a != ENV else env for a in _cli(runs, "--n-timesteps", "256")]
    assert train.main(cli) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("train.py: error: " + says), err
    assert not runs.exists()


def test_a_session_that_fails_after_its_folder_is_made_is_journalled_failed(tmp_path, monkeypatch):
    import baselines.training as training

    def fail(*a, **kw):  # (a bad policy option no longer gets this far: refused before the folder)
        raise TypeError("bogus: a failure after the run folder is made")

    monkeypatch.setattr(training, "save_policy_env", fail)
    runs = tmp_path / "runs"
    with pytest.raises(TypeError, match="bogus"):
        train.main(_cli(runs, "--n-timesteps", "256", "--run-name", "bad"))
    rec = json.loads((runs / "bad" / "train_record.json").read_text())
    assert rec["status"] == "failed" and [s["status"] for s in rec["sessions"]] == ["failed"]
    assert rec["sessions"][0]["error"].startswith("TypeError: ") and "bogus" in rec["sessions"][0]["error"]


@pytest.mark.parametrize(
    ("seeds", "says"),
    [
        (["--seed", "-100"], "--seed -100: must be >= 0"),  # (the folder was made, then numpy refused the seed)
        # from seed 800 the training envs' first episodes were the held-out evaluation episodes themselves
        (["--seed", "800"], "--seed 800: its training envs would start at seeds 900000..900000, which reach the "
                            "held-out evaluation seeds (900000..); with 1 envs --seed must be 0..799"),
        (["--seeds", "799:801"], "--seed 800: its training envs"),  # refused before seed 799's run starts
    ],
)
def test_a_seed_that_cannot_start_a_run_is_refused_before_any_folder(tmp_path, capsys, seeds, says):
    cli = _cli(tmp_path / "runs", "--n-timesteps", "128")
    i = cli.index("--seed")
    assert train.main([*cli[:i], *cli[i + 2 :], *seeds]) == 2
    assert not (tmp_path / "runs").exists()
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and says in err[0]


def test_every_allowed_seed_keeps_the_training_seeds_apart_from_the_evaluation_seeds():
    for n_envs in (1, 2, 8, 999, 1000, 1024):
        allowed = [s for s in range(-5, 2000) if seed_problem(s, n_envs) is None]
        assert allowed == list(range(0, (EVAL_SEED_BASE - 100_000 - n_envs) // 1000 + 1))
        for s in allowed:  # the first session's env seeds (+ rank) end below the first evaluation seed
            assert session_seed(s, 0) + n_envs - 1 < EVAL_SEED_BASE
        assert seed_problem(allowed[-1] + 1, n_envs) is not None
    # a resumed session's seeds lie above every evaluation seed (16 episodes by default; 100k leaves room)
    assert all(session_seed(s, 1000) >= RESUME_SEED_LOW > EVAL_SEED_BASE + 100_000 for s in (0, 5, 799))


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_the_shipped_hyperparameter_files_pass_the_checks(algo):
    import yaml

    table = yaml.safe_load((ROOT / "baselines" / "hyperparams" / f"{algo}.yaml").read_text())
    for key in table:
        assert input_problems(algo_class(algo), load_hyperparams(algo, key), {}) == [], key


def test_the_first_checkpoint_comes_at_a_tenth_of_the_run(tmp_path):
    runs = tmp_path / "runs"
    assert train.main([*_cli(runs), "--n-timesteps", "1024"]) == 0  # (PPO: rollouts of 128 steps)
    (run_dir,) = list(runs.iterdir())
    names = {p.name for p in (run_dir / "checkpoints").glob("ppo_*_steps.zip")}
    assert names == {"ppo_102_steps.zip", "ppo_1024_steps.zip"}  # 10% of the run (10k caps longer ones), the end
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert [s["status"] for s in rec["sessions"]] == ["finished"] and rec["steps_lost_to_kills"] == 0


def _wait_for(pred, timeout_s=600.0):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        v = pred()
        if v:
            return v
        time.sleep(0.5)
    raise AssertionError("timed out")


def _session_steps(run_dir):
    try:
        return json.loads((run_dir / "train_record.json").read_text())["sessions"][-1]["timesteps"]
    except (FileNotFoundError, json.JSONDecodeError, KeyError, IndexError):
        return 0


def test_a_sigkill_after_a_checkpoint_is_recorded_with_the_steps_lost(tmp_path):
    runs = tmp_path / "runs"
    cli = _cli(runs, "--n-timesteps", "20000", "--run-name", "killed")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "train.py", *cli], cwd=ROOT, env=env, stderr=subprocess.PIPE)
    run_dir = runs / "killed"
    try:
        _wait_for(lambda: _session_steps(run_dir) >= 2500 or proc.poll() is not None)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert latest_checkpoint(run_dir)[1] == 2000  # the early one: 10% of 20000
    reached = _session_steps(run_dir)
    assert train.main([*_cli(runs, "--n-timesteps", "2128", "--resume", str(run_dir))]) == 0
    rec = json.loads((run_dir / "train_record.json").read_text())
    killed, resumed = rec["sessions"]
    assert killed["status"] == "killed" and killed["reached_timesteps"] == reached >= 2500
    assert killed["steps_lost"] == reached - 2000 == rec["steps_lost_to_kills"]
    assert resumed["status"] == "finished" and resumed["start_timesteps"] == 2000 and rec["timesteps"] == 2128
    # the killed session's episodes past the checkpoint left its monitor files: no two sessions overlap
    assert list((run_dir / "monitor" / "from_0").glob("*.monitor.csv.lost"))
    steps = training_episodes(run_dir)["steps"]
    assert (steps[1:] > steps[:-1]).all() and steps[-1] <= 2128
    first = steps[steps <= 2000]
    assert len(first) and len(steps) > len(first)


@pytest.mark.parametrize(("sig", "rc"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_an_interrupted_run_saves_and_exits_non_zero(tmp_path, sig, rc):
    # a SIGTERM'd run once exited 0, so a scheduler took it for finished
    runs = tmp_path / "runs"
    cli = _cli(runs, "--n-timesteps", "20000", "--run-name", "stopped")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "train.py", *cli], cwd=ROOT, env=env, stdout=subprocess.PIPE)
    run_dir = runs / "stopped"
    try:
        _wait_for(lambda: _session_steps(run_dir) >= 500 or proc.poll() is not None)
    finally:
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=300)
    assert proc.returncode == rc, out
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["status"] == "interrupted" and rec["signal"] == signal.Signals(sig).name
    assert latest_checkpoint(run_dir)[1] == rec["timesteps"] >= 500 and b"continue with --resume" in out


def test_a_folder_killed_before_its_first_checkpoint_restarts_in_place(tmp_path, capsys):
    runs = tmp_path / "runs"
    run_dir = runs / "early"
    (run_dir / "monitor" / "from_0").mkdir(parents=True)
    old_episode = '#{"t_start": 0}\nr,l,t,is_success\n1.0,90,1.0,False\n'
    (run_dir / "monitor" / "from_0" / "0.monitor.csv").write_text(old_episode)
    (run_dir / "train_record.json").write_text(json.dumps({"sessions": [{"status": "running", "timesteps": 500}]}))
    assert train.main([*_cli(runs, "--n-timesteps", "256", "--run-name", "early")]) == 0  # same name, no --resume
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert [s["status"] for s in rec["sessions"]] == ["killed", "finished"]
    assert rec["sessions"][0]["steps_lost"] == 500 and rec["timesteps"] == 256
    assert list((run_dir / "monitor").glob("lost_from_0_*/0.monitor.csv"))  # the old episodes kept aside
    # with a checkpoint now, the same name without --resume is refused (it would lose work) ...
    assert train.main([*_cli(runs, "--n-timesteps", "256", "--run-name", "early")]) == 2
    assert "pass --resume" in capsys.readouterr().err
    # ... and a --resume of a run folder with no checkpoint starts it in place too
    other = runs / "other"
    other.mkdir()
    (other / "train_record.json").write_text(json.dumps({"sessions": [{"status": "running", "timesteps": 90}]}))
    assert train.main([*_cli(runs, "--n-timesteps", "128", "--resume", str(other))]) == 0
    assert latest_checkpoint(other)[1] == 128


@pytest.mark.parametrize("what", ["evaluate_out", "runs_root", "empty"])
def test_a_resume_of_a_folder_that_is_not_a_run_is_refused(tmp_path, capsys, what):
    # an evaluate.py output folder (or a runs root) once got a new run of the YAML's 2M steps inside it
    folder = tmp_path / what
    folder.mkdir()
    if what == "evaluate_out":
        (folder / "records.jsonl").write_text("{}\n")
    elif what == "runs_root":
        (folder / "a_run").mkdir()
        (folder / "a_run" / "train_record.json").write_text(json.dumps({"sessions": []}))
    before = sorted(folder.rglob("*"))
    assert train.main(["--resume", str(folder), "--no-progress-bar", "--verbose", "0"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"train.py: error: not a run folder: {folder} has no config.json")
    assert ("pass one" in err[0]) == (what == "runs_root") and sorted(folder.rglob("*")) == before


# ---------------------------------------------------------------------------------------- trim_monitors
def _monitor(path, header, cols, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    body = [",".join(str(v) for v in row) for row in rows]
    path.write_text("\n".join([f"#{json.dumps(header)}", ",".join(cols), *body]) + "\n")


def _rows(path):
    import csv

    return list(csv.DictReader(path.read_text().splitlines()[1:])) if path.is_file() else []


def _journal(run_dir, *sessions):
    (run_dir / "train_record.json").write_text(json.dumps({"sessions": list(sessions)}))


def test_trim_keeps_each_per_env_monitor_files_episodes_up_to_the_checkpoint(tmp_path):
    # 2 envs stepped together: env 0's episodes end at run steps 2*100, 2*200, 2*300, env 1's at 2*150, 2*300
    run = tmp_path / "run"
    cols = ["r", "l", "t", "is_success"]
    mon = run / "monitor" / "from_0"
    _monitor(mon / "0.monitor.csv", {"t_start": 0, "env_id": ENV}, cols, [[1, 100, 1, False]] * 3)
    _monitor(mon / "1.monitor.csv", {"t_start": 0, "env_id": ENV}, cols, [[2, 150, 1, False]] * 2)
    _journal(run, {"status": "running", "start_timesteps": 0, "timesteps": 700, "n_envs": 2})
    # resumed from the checkpoint at 400 with 4 envs: the old session's steps are counted with its own 2
    assert trim_monitors(run, 400, n_envs=4) == 2
    assert len(_rows(mon / "0.monitor.csv")) == 2  # ended at 200 and at 400 (at the checkpoint: kept)
    assert len(_rows(mon / "1.monitor.csv")) == 1  # 300; 600 is past it
    assert len(_rows(mon / "0.monitor.csv.lost")) == 1 and len(_rows(mon / "1.monitor.csv.lost")) == 1
    assert trim_monitors(run, 400, n_envs=4) == 0  # nothing more to move


def test_trim_keeps_the_vecmonitor_files_episodes_that_ended_before_the_checkpoint(tmp_path):
    # the native vector env's one VecMonitor file, episodes of 4 envs interleaved; the checkpoint at a
    # step some episode ended at. The truth: the rows the file had at that step.
    from baselines.training import make_vec_env

    n, start = 4, 1000
    mon = tmp_path / "run" / "monitor" / f"from_{start}"
    venv = make_vec_env(ENV, n, "native", monitor_dir=mon)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    k, at_ckpt = 0, None
    while k < 400:
        _, _, dones, _ = venv.step(rng.uniform(-0.2, 1.0, (n, 2)).astype(np.float32))
        k += 1
        if at_ckpt is None and k >= 150 and dones.any():
            ckpt_steps, at_ckpt = start + n * k, len(_rows(mon / "native.monitor.csv"))
    venv.close()
    total = len(_rows(mon / "native.monitor.csv"))
    assert 0 < at_ckpt < total
    _journal(tmp_path / "run", {"status": "killed", "start_timesteps": start, "timesteps": start + n * k, "n_envs": n})
    assert trim_monitors(tmp_path / "run", ckpt_steps, n) == total - at_ckpt
    assert len(_rows(mon / "native.monitor.csv")) == at_ckpt  # every episode up to the checkpoint's step, no more
    assert len(_rows(mon / "native.monitor.csv.lost")) == total - at_ckpt
    assert {r.get("env") for r in _rows(mon / "native.monitor.csv")} == {str(i) for i in range(n)}  # interleaved


def test_trim_of_a_vecmonitor_file_without_env_column_keeps_every_episode_before_the_checkpoint(tmp_path):
    # a native.monitor.csv written before the file named its n_envs and each row's env: 2 envs (the
    # journal says), env A's episodes ending at vector steps 100 and 150, env B's at 120 and 220
    run = tmp_path / "run"
    mon = run / "monitor" / "from_0"
    rows = [[1, 100, 0.1, False], [1, 120, 0.2, False], [1, 50, 0.3, False], [1, 100, 0.4, False]]
    _monitor(mon / "native.monitor.csv", {"t_start": 0, "env_id": "None"}, ["r", "l", "t", "is_success"], rows)
    _journal(run, {"status": "running", "start_timesteps": 0, "timesteps": 500, "n_envs": 2})
    assert trim_monitors(run, 2 * 150, n_envs=2) == 1  # (the checkpoint at vector step 150)
    assert [r["l"] for r in _rows(mon / "native.monitor.csv")] == ["100", "120", "50"]
    assert [r["l"] for r in _rows(mon / "native.monitor.csv.lost")] == ["100"]


def test_a_resumed_native_run_keeps_every_episode_before_its_checkpoint(tmp_path):
    # the native vector env's run killed after its checkpoint at 512 (the later checkpoint gone) and resumed
    from stable_baselines3.common.callbacks import BaseCallback

    runs = tmp_path / "runs"
    cli = _cli(runs, "--n-timesteps", "1024", "--run-name", "native", "--checkpoint-every", "512")
    cli[cli.index("--n-envs") + 1], cli[cli.index("--vec-env") + 1] = "2", "native"
    run_dir = runs / "native"
    seen = {}

    class AtCheckpoint(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == 512:
                seen["rows"] = len(_rows(run_dir / "monitor" / "from_0" / "native.monitor.csv"))
            return True

    train.train(train.parse_args(cli), extra_callbacks=[AtCheckpoint()])
    total = len(_rows(run_dir / "monitor" / "from_0" / "native.monitor.csv"))
    assert 0 < seen["rows"] < total
    for f in (run_dir / "checkpoints").glob("*_1024_steps.*"):
        f.unlink()
    assert latest_checkpoint(run_dir)[1] == 512
    resumed = [*cli[: cli.index("--run-name")], *cli[cli.index("--run-name") + 2 :], "--resume", str(run_dir)]
    assert train.main(resumed) == 0
    assert len(_rows(run_dir / "monitor" / "from_0" / "native.monitor.csv")) == seen["rows"]
    assert len(_rows(run_dir / "monitor" / "from_0" / "native.monitor.csv.lost")) == total - seen["rows"]
    assert (run_dir / "monitor" / "from_512" / "native.monitor.csv").is_file()
