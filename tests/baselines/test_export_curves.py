"""``python -m baselines.export --curves`` on the run folders train.py leaves: named with --run-name
(the label from the run's own record), or stopped before their first evaluation (a line, no traceback)."""

import json

import numpy as np

from baselines import export


def _run(root, name, *, algo="ppo", seed=5, evaluated=True, config=True):
    """A run folder as train.py writes it: config.json, a monitor file, and (if ``evaluated``) eval/."""
    d = root / name
    mon = d / "monitor" / "from_0"
    mon.mkdir(parents=True)
    rows = [f"{-1.0 + 0.1 * i},100,{i}.0,{i % 2 == 0}" for i in range(12)]
    (mon / "0.monitor.csv").write_text("\n".join(['#{"t_start": 0}', "r,l,t,is_success", *rows]) + "\n")
    if config:
        (d / "config.json").write_text(json.dumps({"args": {"algo": algo, "seed": seed, "run_name": name}}))
    if evaluated:
        (d / "eval").mkdir()
        res = np.array([[-1.0, -0.5], [0.0, 0.5]])
        np.savez(d / "eval" / "evaluations.npz", timesteps=np.array([600, 1200]), results=res,
                 ep_lengths=np.full((2, 2), 100), successes=np.array([[0.0, 1.0], [1.0, 1.0]]))  # fmt: skip
    return d


def test_curves_of_runs_named_with_run_name(tmp_path, capsys):
    # runs named by train.py --run-name raised IndexError: the label was read off {env}__{algo}__{seed}__{time}
    a = _run(tmp_path, "mix_kill", algo="ppo", seed=2)
    b = _run(tmp_path, "my-sac", algo="sac", seed=0)
    c = _run(tmp_path, "bare", config=False)  # (nothing recorded yet: its folder's name)
    out = tmp_path / "curves.png"
    assert export.main(["--curves", str(a), str(b), str(c), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000 and capsys.readouterr().err == ""
    assert [export.run_label(p) for p in (a, b, c)] == ["ppo seed 2", "sac seed 0", "bare"]
    assert export.run_label(tmp_path / "mix__td3__7__1797217393") == "td3 seed 7"  # the default name, unrecorded
    (c / "train_record.json").write_text(json.dumps({"algo": "td3", "seed": 1}))
    assert export.run_label(c) == "td3 seed 1"


def test_same_labels_get_the_folder_names(tmp_path):
    a, b = _run(tmp_path, "trial_0"), _run(tmp_path, "trial_1")  # two runs of ppo seed 5
    c, d = _run(tmp_path / "x", "same", seed=1), _run(tmp_path / "y", "same", seed=1)
    e = _run(tmp_path, "sac", algo="sac")
    assert export.curve_labels([a, b, c, d, e]) == [
        "ppo seed 5 (trial_0)", "ppo seed 5 (trial_1)", f"ppo seed 1 ({c})", f"ppo seed 1 ({d})", "sac seed 5"
    ]  # fmt: skip
    assert export.plot_curves([a, b, c, d, e], tmp_path / "c.png").is_file()


def test_curves_with_a_run_stopped_before_its_first_evaluation(tmp_path, capsys):
    # it raised FileNotFoundError: .../eval/evaluations.npz
    good = _run(tmp_path, "good")
    early = _run(tmp_path, "early", evaluated=False)
    out = tmp_path / "curves.png"
    assert export.main(["--curves", str(good), str(early), "--out", str(out), "--labels", "good,early"]) == 0
    assert out.is_file()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"run {early} has no evaluation yet" in err[0], err
    assert "held-out curves are left out, its training episodes are drawn" in err[0]
    # only runs without an evaluation: nothing to draw, one line and exit 1
    out.unlink()
    assert export.main(["--curves", str(early), "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("baselines.export: error: run ") and "no evaluation yet" in err[0]
    assert not out.exists()
    # a folder that is not there: one line too
    assert export.main(["--curves", str(good), str(tmp_path / "typo"), "--out", str(out)]) == 1
    assert "typo: no such folder" in capsys.readouterr().err


def test_export_of_a_run_with_no_evaluation_is_one_line(tmp_path, capsys):
    early = _run(tmp_path, "early", evaluated=False)
    (early / "best_model.zip").write_bytes(b"PK")
    (early / "train_record.json").write_text(json.dumps({"algo": "ppo", "seed": 5}))
    assert export.main([str(early), "--name", "x", "--dest", str(tmp_path / "models")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no evaluation yet" in err[0], err
    assert not (tmp_path / "models" / "x.zip").exists()  # refused before anything was copied


def _success_label(monkeypatch, runs, tmp_path):
    import matplotlib.pyplot as plt

    figs = []
    close = plt.close
    monkeypatch.setattr(plt, "close", lambda fig=None: (figs.append(fig), close(fig)))
    export.plot_curves(runs, tmp_path / "c.png")
    return figs[-1].axes[1].get_ylabel()


def test_the_success_panel_says_how_many_episodes_each_evaluation_had(tmp_path, monkeypatch):
    # it said "16 held-out episodes" whatever the runs' --n-eval-episodes (here 2, in _run's evaluations)
    a, b = _run(tmp_path, "a"), _run(tmp_path, "b")
    assert _success_label(monkeypatch, [a, b], tmp_path) == "success rate (2 held-out episodes)"
    res = np.zeros((1, 5))
    np.savez(b / "eval" / "evaluations.npz", timesteps=np.array([600]), results=res,
             ep_lengths=np.full((1, 5), 100), successes=np.ones((1, 5)))  # fmt: skip
    assert export.eval_episode_count(b) == 5
    assert _success_label(monkeypatch, [a, b], tmp_path) == "success rate (2 or 5 held-out episodes)"
