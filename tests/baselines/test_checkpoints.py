"""A run stays resumable whatever a kill cut off (a new user's trial): checkpoint files are written whole
or not at all, --resume falls back past a checkpoint that does not load, and the evaluations and the
best model of the steps a kill threw away go with them. Tiny PPO and SAC runs."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import train
from baselines.training import latest_checkpoint, resumable_checkpoint, save_checkpoint

ENV = "GreenSpray/LateralCrossing-v0"


def _cli(runs_dir, *extra):
    return [
        "--algo", "ppo", "--env", ENV, "--seed", "2", "--runs-dir", str(runs_dir), "--no-progress-bar",
        "--eval-every", "128", "--n-eval-episodes", "1", "--checkpoint-every", "512", "--verbose", "0",
        "--n-envs", "1", "--vec-env", "dummy",
        "--set", "n_steps=128", "--set", "batch_size=64", "--set", "n_epochs=1", *extra,
    ]  # fmt: skip


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory):
    """Checkpoints at 102 (the early one), 512 and 1024; an evaluation every 128 steps."""
    runs = tmp_path_factory.mktemp("runs")
    assert train.main(_cli(runs, "--n-timesteps", "1024", "--run-name", "r")) == 0
    return runs / "r"


def _copy(run_dir, tmp_path):
    dst = tmp_path / "runs" / run_dir.name
    shutil.copytree(run_dir, dst)
    return dst


def _resume(run_dir, *extra):
    return train.main(["--resume", str(run_dir), "--no-progress-bar", "--verbose", "0", *extra])


class _CutOff(Exception):
    pass


class _Model:
    """What save_checkpoint asks of a model, with a model file a kill cuts off mid-write."""

    num_timesteps = 300

    def save(self, path):
        Path(path).write_bytes(b"PK\x03\x04 the first bytes of a zip")
        raise _CutOff

    def get_vec_normalize_env(self):
        class Stats:
            def save(self, path):
                Path(path).write_bytes(b"stats")

        return Stats()


def test_a_checkpoint_cut_off_mid_write_leaves_no_file_that_looks_whole(tmp_path):
    with pytest.raises(_CutOff):
        save_checkpoint(_Model(), tmp_path, "ppo")
    assert latest_checkpoint(tmp_path) is None  # (the cut-off zip was once ppo_300_steps.zip itself)
    assert sorted(p.name for p in (tmp_path / "checkpoints").iterdir()) == ["ppo_vecnormalize_300_steps.pkl"]


@pytest.mark.parametrize("damage", ["cut_zip", "cut_stats", "no_stats"])
def test_resume_falls_back_past_a_checkpoint_that_does_not_load(ppo_run, tmp_path, capsys, damage):
    run_dir = _copy(ppo_run, tmp_path)
    ck = run_dir / "checkpoints"
    broken = {"cut_zip": ck / "ppo_1024_steps.zip", "cut_stats": ck / "ppo_vecnormalize_1024_steps.pkl",
              "no_stats": ck / "ppo_vecnormalize_1024_steps.pkl"}[damage]  # fmt: skip
    if damage == "no_stats":
        broken.unlink()
    else:
        broken.write_bytes(broken.read_bytes()[: broken.stat().st_size // 2])
    assert _resume(run_dir, "--n-timesteps", "640") == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if broken.name in line]
    assert len(notes) == 1 and notes[0].endswith("resuming from ppo_512_steps.zip instead"), notes
    assert ("is missing and the run normalises" in notes[0]) == (damage == "no_stats")
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["sessions"][-1]["start_timesteps"] == 512 and rec["timesteps"] == 640


def test_resume_refuses_in_one_line_where_no_checkpoint_has_its_statistics(ppo_run, tmp_path, capsys):
    # it went on without VecNormalize: the policy, trained on normalised observations, then saw raw ones
    run_dir = _copy(ppo_run, tmp_path)
    for f in (run_dir / "checkpoints").glob("ppo_vecnormalize_*"):
        f.unlink()
    record = (run_dir / "train_record.json").read_text()
    assert _resume(run_dir, "--n-timesteps", "1152") == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "no checkpoint loads whole" in err[0] and "ppo_vecnormalize_1024_steps.pkl is missing" \
        in err[0]  # fmt: skip
    assert (run_dir / "train_record.json").read_text() == record


def test_a_sac_checkpoint_whose_replay_buffer_was_cut_off_is_passed_over(tmp_path):
    runs = tmp_path / "runs"
    cli = ["--algo", "sac", "--env", ENV, "--seed", "2", "--runs-dir", str(runs), "--no-progress-bar", "--verbose",
           "0", "--eval-every", "10000", "--n-eval-episodes", "1", "--checkpoint-every", "200", "--n-envs", "1",
           "--n-timesteps", "400", "--run-name", "s", "--set", "learning_starts=50",
           "--set", "batch_size=32"]  # fmt: skip
    assert train.main(cli) == 0
    ck = runs / "s" / "checkpoints"
    assert {p.name for p in ck.glob("sac_replay_buffer_*")} == {"sac_replay_buffer_400_steps.pkl"}
    # as the old save order left it, killed while it wrote the newest buffer: the one before still there
    shutil.copyfile(ck / "sac_replay_buffer_400_steps.pkl", ck / "sac_replay_buffer_200_steps.pkl")
    buf = ck / "sac_replay_buffer_400_steps.pkl"
    buf.write_bytes(buf.read_bytes()[:1000])
    found, notes = resumable_checkpoint(runs / "s", "sac", needs_stats=True)
    assert found == (ck / "sac_200_steps.zip", 200)
    assert notes == [f"checkpoints/{buf.name} does not load (UnpicklingError: pickle data was truncated): "
                     "resuming from sac_200_steps.zip instead"]  # fmt: skip


def _killed_after_512(ppo_run, tmp_path, best_at):
    """The run as a SIGKILL after its checkpoint at 512 leaves it (the checkpoint at 1024 never written),
    its evaluations' mean rewards made so that the best of them all is at 768 and the best before the
    checkpoint at ``best_at``."""
    run_dir = _copy(ppo_run, tmp_path)
    for f in (run_dir / "checkpoints").glob("*_1024_steps.*"):
        f.unlink()
    npz = run_dir / "eval" / "evaluations.npz"
    d = dict(np.load(npz))
    assert list(d["timesteps"]) == [128, 256, 384, 512, 640, 768, 896, 1024]
    d["results"] = np.full_like(d["results"], -1e6)
    d["results"][list(d["timesteps"]).index(best_at)] = 1e6
    d["results"][5] = 2e6
    np.savez(npz, **d)
    return run_dir


@pytest.mark.parametrize("best_at", [512, 384])
def test_a_resumed_run_keeps_no_evaluation_or_best_model_of_the_steps_a_kill_threw_away(
    ppo_run, tmp_path, capsys, best_at
):
    # eval/evaluations.npz, best_model.zip and the record's best once kept the killed session's steps past
    # its checkpoint (the monitor files were trimmed, these were not): /work/trial31/repro_kill_evals.sh
    run_dir = _killed_after_512(ppo_run, tmp_path, best_at)
    assert _resume(run_dir, "--n-timesteps", "640") == 0
    assert list(np.load(run_dir / "eval" / "evaluations.npz")["timesteps"]) == [128, 256, 384, 512, 640]
    (lost,) = (run_dir / "eval").glob("evaluations_lost_from_512_*.npz")
    assert list(np.load(lost)["timesteps"]) == [640, 768, 896, 1024]
    rec = json.loads((run_dir / "train_record.json").read_text())
    assert rec["eval"]["best"]["timesteps"] == best_at and rec["eval"]["best"]["mean_reward"] == 1e6
    note = [line for line in capsys.readouterr().err.splitlines() if "best_model.zip" in line]
    assert len(note) == 1 and "evaluated at 768 steps, past the checkpoint at 512" in note[0]
    if best_at == 512:  # its checkpoint is the model it evaluated: the best model again
        assert "replaced by checkpoints/ppo_512_steps.zip" in note[0] and "best_model" not in rec["eval"]
        assert (run_dir / "best_model.zip").read_bytes() == (run_dir / "checkpoints" / "ppo_512_steps.zip").read_bytes()
        import pickle

        with open(run_dir / "checkpoints" / "ppo_vecnormalize_512_steps.pkl", "rb") as f:
            mean = pickle.load(f).obs_rms.mean
        assert np.allclose(json.loads((run_dir / "best_model.obs_norm.json").read_text())["mean"], mean)
    else:  # no checkpoint at 384: no best model, and the record says so
        assert "removed (the best evaluation kept (384 steps) has no checkpoint" in note[0]
        assert not (run_dir / "best_model.zip").exists() and rec["eval"]["best_model"] is None


@pytest.mark.parametrize("cut", ["evaluations", "best_model"])
def test_an_evaluation_or_best_model_cut_off_mid_write_leaves_the_one_before_whole(tmp_path, monkeypatch, cut):
    # SB3's EvalCallback wrote eval/evaluations.npz and best_model.zip in place: a kill mid-write left a
    # broken file where the last good one was. The second evaluation's write is cut off here; every
    # evaluation is a new best (rising mean rewards)
    import stable_baselines3
    import stable_baselines3.common.callbacks as sb3_callbacks

    rewards = iter(range(100))
    monkeypatch.setattr(sb3_callbacks, "evaluate_policy", lambda *a, **k: ([float(next(rewards))], [10]))
    writes = {"evaluations": 0, "best_model": 0}

    def cut_off(path, suffix):
        path = Path(path)
        if path.suffix != suffix:  # (np.savez and SB3's save add it to a name without it)
            path = path.with_name(path.name + suffix)
        path.write_bytes(b"PK\x03\x04 the first bytes of a zip")
        raise _CutOff

    savez, save = np.savez, stable_baselines3.PPO.save

    def fake_savez(file, *a, **k):
        writes["evaluations"] += 1
        return cut_off(file, ".npz") if cut == "evaluations" and writes["evaluations"] == 2 else savez(file, *a, **k)

    def fake_save(self, path, *a, **k):
        if "best_model" in str(path):
            writes["best_model"] += 1
            if cut == "best_model" and writes["best_model"] == 2:
                return cut_off(path, ".zip")
        return save(self, path, *a, **k)

    monkeypatch.setattr(sb3_callbacks.np, "savez", fake_savez)
    monkeypatch.setattr(stable_baselines3.PPO, "save", fake_save)
    run_dir = tmp_path / "runs" / "c"
    first = {}

    def keep_the_first(name):
        if name not in first and (run_dir / name).is_file():
            first[name] = (run_dir / name).read_bytes()

    from stable_baselines3.common.callbacks import BaseCallback

    class Watch(BaseCallback):  # the files as the first evaluation left them
        def _on_step(self) -> bool:
            keep_the_first("eval/evaluations.npz")
            keep_the_first("best_model.zip")
            return True

    args = train.parse_args(_cli(tmp_path / "runs", "--n-timesteps", "1024", "--run-name", "c"))
    with pytest.raises(_CutOff):
        train.train(args, extra_callbacks=[Watch()])
    assert writes[cut] == 2
    with np.load(run_dir / "eval" / "evaluations.npz") as f:  # whole: the first evaluation, or both
        assert list(f["timesteps"]) == ([128] if cut == "evaluations" else [128, 256])
    if cut == "evaluations":
        assert (run_dir / "eval" / "evaluations.npz").read_bytes() == first["eval/evaluations.npz"]
    assert (run_dir / "best_model.zip").read_bytes() == first["best_model.zip"]  # the first evaluation's model
    assert stable_baselines3.PPO.load(run_dir / "best_model.zip", device="cpu").num_timesteps == 128
    assert not list(run_dir.glob("best_model.zip.tmp"))
