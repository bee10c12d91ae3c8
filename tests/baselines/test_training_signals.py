"""Ctrl-C and SIGTERM end a training run as interrupted, wherever they land (a new user's trial): the first
signal only asks learning to stop at its next step, so it saves its checkpoint and exits 130 / 143; a
second stops at once; Ctrl-C in start-up is one line. Real short runs in subprocesses, on tiny budgets."""

import json
import os
import pickle
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import train
from baselines.training import Interrupted, _interrupt_signals, algo_class, latest_checkpoint, make_vec_env

ENV = "GreenSpray/LateralCrossing-v0"
ROOT = Path(__file__).resolve().parents[2]


def _cli(runs_dir, name, algo="ppo", n_envs=4, vec_env="native", *extra):
    tiny = ["--set", "n_steps=64", "--set", "batch_size=64", "--set", "n_epochs=1"] if algo == "ppo" else \
        ["--set", "learning_starts=200", "--set", "batch_size=32", "--set", "buffer_size=20000"]  # fmt: skip
    return [
        "--algo", algo, "--env", ENV, "--seed", "4", "--runs-dir", str(runs_dir), "--no-progress-bar",
        "--eval-every", "1000000", "--n-eval-episodes", "1", "--checkpoint-every", "1000000", "--verbose", "0",
        "--n-envs", str(n_envs), "--vec-env", vec_env, "--n-timesteps", "1000000", "--run-name", name,
        *tiny, *extra,
    ]  # fmt: skip


def _steps(run_dir):
    try:
        return json.loads((run_dir / "train_record.json").read_text())["sessions"][-1]["timesteps"]
    except (FileNotFoundError, json.JSONDecodeError, KeyError, IndexError):
        return 0


def _signalled_run(tmp_path, sig, delay_s, algo="ppo", n_envs=4, vec_env="native", group=False, after_steps=1000):
    """A run signalled ``delay_s`` after its journal says ``after_steps`` (to its process group, as a
    terminal's Ctrl-C is, where ``group``); its exit status, stdout, stderr and folder."""
    runs = tmp_path / "runs"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "train.py", *_cli(runs, "r", algo, n_envs, vec_env)]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=group)  # fmt: skip
    run_dir = runs / "r"
    try:
        t0 = time.monotonic()
        while _steps(run_dir) < after_steps and proc.poll() is None and time.monotonic() - t0 < 300:
            time.sleep(0.2)
        time.sleep(delay_s)
    finally:
        os.killpg(proc.pid, sig) if group else proc.send_signal(sig)
        out, err = proc.communicate(timeout=300)
    return proc.returncode, out.decode(), err.decode(), run_dir


def _assert_interrupted_with_a_usable_checkpoint(rc, out, err, run_dir, sig, algo="ppo", min_steps=1000):
    assert rc == 128 + sig, (out, err)
    assert "Traceback" not in err, err
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["status"] == rec["sessions"][-1]["status"] == "interrupted" and rec["signal"] == signal.Signals(sig).name
    ckpt, steps = latest_checkpoint(run_dir)
    assert steps == rec["timesteps"] >= min_steps and f"interrupted at {steps} steps: saved" in out
    model = algo_class(algo).load(ckpt, device="cpu")  # the checkpoint loads, with its companions
    assert model.num_timesteps == steps
    with open(ckpt.with_name(f"{algo}_vecnormalize_{steps}_steps.pkl"), "rb") as f:
        assert pickle.load(f).obs_rms.count > steps / 2
    if algo == "sac":
        with open(ckpt.with_name(f"sac_replay_buffer_{steps}_steps.pkl"), "rb") as f:
            assert pickle.load(f).size() > 0


# the native vector env's kernels (numba): a KeyboardInterrupt raised there came out as a SystemError in
# about 1 in 4 signals and the run ended "failed", exit 1, without its checkpoint
@pytest.mark.parametrize(("sig", "delay_s"), [(signal.SIGINT, 0.0), (signal.SIGTERM, 0.11), (signal.SIGINT, 0.37)])
def test_a_signal_in_the_middle_of_a_native_run_saves_it_as_interrupted(tmp_path, sig, delay_s):
    rc, out, err, run_dir = _signalled_run(tmp_path, sig, delay_s)
    _assert_interrupted_with_a_usable_checkpoint(rc, out, err, run_dir, sig)


def test_ctrl_c_to_the_process_group_of_a_subprocess_run_saves_it(tmp_path):
    # a terminal's Ctrl-C reaches the SubprocVecEnv workers too: they must not die before the learner stops
    rc, out, err, run_dir = _signalled_run(tmp_path, signal.SIGINT, 0.05, n_envs=2, vec_env="subproc", group=True)
    _assert_interrupted_with_a_usable_checkpoint(rc, out, err, run_dir, signal.SIGINT)


def test_a_sigterm_in_the_middle_of_a_sac_run_saves_it_with_its_replay_buffer(tmp_path):
    rc, out, err, run_dir = _signalled_run(tmp_path, signal.SIGTERM, 0.07, algo="sac", n_envs=2, after_steps=500)
    _assert_interrupted_with_a_usable_checkpoint(rc, out, err, run_dir, signal.SIGTERM, algo="sac", min_steps=500)


def test_signals_landing_inside_the_native_kernels_only_ask_to_stop():
    # the trial's s10b: signals at random moments of warm native-env steps; every one must reach the flag,
    # none may come out of the step as an exception (SystemError from numba) or be lost (pymunk's cffi)
    venv = make_vec_env(ENV, 8, "native")
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(1)
    for _ in range(300):
        venv.step(rng.uniform(-1, 1, (8, 2)).astype(np.float32))
    caught: dict[str, str] = {}
    restore = _interrupt_signals(caught)
    try:
        for trial in range(40):
            caught.clear()
            threading.Timer(random.uniform(0.001, 0.02), os.kill, (os.getpid(), signal.SIGINT)).start()
            t_end = time.monotonic() + 5
            while "signal" not in caught and time.monotonic() < t_end:
                venv.step(rng.uniform(-1, 1, (8, 2)).astype(np.float32))
            assert caught == {"signal": "SIGINT"}, trial
        with pytest.raises(KeyboardInterrupt):  # a second signal: out at once
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
        assert caught["forced"] == "SIGINT"
    finally:
        restore()
        venv.close()


def test_a_second_signal_stops_at_once_without_saving(tmp_path, capsys):
    from stable_baselines3.common.callbacks import BaseCallback

    class Twice(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps == 256:
                os.kill(os.getpid(), signal.SIGTERM)
                os.kill(os.getpid(), signal.SIGTERM)
            return True

    args = train.parse_args(_cli(tmp_path, "twice", n_envs=1, vec_env="dummy"))
    with pytest.raises(Interrupted) as e:
        train.train(args, extra_callbacks=[Twice()])
    assert e.value.signal == "SIGTERM" and "without saving" in e.value.message
    rec = json.loads((tmp_path / "twice" / "train_record.json").read_text())
    assert rec["status"] == rec["sessions"][-1]["status"] == "interrupted" and rec["signal"] == "SIGTERM"
    assert latest_checkpoint(tmp_path / "twice") is None  # (the early checkpoint comes at 10k steps)


@pytest.mark.parametrize("raised", ["KeyboardInterrupt", "SystemError"])
def test_ctrl_c_in_start_up_is_one_line_and_journalled_interrupted(tmp_path, capsys, monkeypatch, raised):
    # it printed a long traceback, and the journal said "failed: KeyboardInterrupt"
    import baselines.training

    def interrupted(*a, **k):
        if raised == "SystemError":  # (how numba's dispatcher hands on a KeyboardInterrupt raised inside it)
            raise SystemError("CPUDispatcher(<function observe_batch>) returned a result with an exception set") \
                from KeyboardInterrupt()  # fmt: skip
        raise KeyboardInterrupt

    monkeypatch.setattr(baselines.training, "make_vec_env", interrupted)
    assert train.main(_cli(tmp_path, "early", n_envs=1, vec_env="dummy")) == 130
    err = [ln for ln in capsys.readouterr().err.splitlines() if not ln.startswith("note: --set overrides")]
    assert len(err) == 1 and err[0].startswith("train.py: interrupted (SIGINT) in start-up"), err
    rec = json.loads((tmp_path / "early" / "train_record.json").read_text())
    assert rec["status"] == "interrupted" and rec["sessions"][-1]["signal"] == "SIGINT"
    assert "error" not in rec["sessions"][-1]


def test_ctrl_c_while_train_py_imports_is_one_line(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "train.py", *_cli(tmp_path, "x")], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    time.sleep(0.4)  # (python is up; the imports take a second or more)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert len(err.decode().splitlines()) == 1 and b"interrupted (SIGINT) in start-up" in err, err


@pytest.mark.parametrize("when", ["imports", "envs"])
def test_a_sigterm_in_start_up_is_one_line_exit_143_and_journalled_interrupted(tmp_path, when):
    # SIGTERM's default action ended the process at once: no line, exit -15, and a journal left "running"
    # (the next session marked it "killed"); now as Ctrl-C there. "envs": once the run's journal is open,
    # while the SubprocVecEnv's workers start (seconds), before learning's own handlers
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "train.py", *_cli(tmp_path, "t", "ppo", 2, "subproc")], cwd=ROOT,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    record = tmp_path / "t" / "train_record.json"
    try:
        if when == "imports":
            time.sleep(0.4)  # (python is up; the imports take a second or more)
        else:
            t0 = time.monotonic()
            while not record.is_file() and proc.poll() is None and time.monotonic() - t0 < 120:
                time.sleep(0.01)
            assert json.loads(record.read_text())["status"] == "running"
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
    lines = [ln for ln in err.decode().splitlines() if not ln.startswith("note: --set overrides")]
    assert proc.returncode == 143, err
    assert len(lines) == 1 and lines[0].startswith("train.py: interrupted (SIGTERM) in start-up"), lines
    if when == "imports":
        assert not (tmp_path / "t").exists()
    else:
        rec = json.loads(record.read_text())
        assert rec["status"] == rec["sessions"][-1]["status"] == "interrupted" and rec["signal"] == "SIGTERM"
        assert "error" not in rec["sessions"][-1] and latest_checkpoint(tmp_path / "t") is None
