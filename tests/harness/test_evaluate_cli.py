"""evaluate.py as a user runs it: model paths and scenario files get figures, duplicates are dropped
with a notice, bad --workers and --out are refused in one line."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import evaluate

ROOT = Path(__file__).parents[2]


def test_a_model_path_and_a_scenario_file_get_their_figures(tmp_path):
    """Issue 13: the figure code used to rebuild names from file names and crash on both."""
    copy = tmp_path / "copy.toml"
    shutil.copy(ROOT / "scenarios" / "data" / "lateral-crossing.toml", copy)
    out = tmp_path / "out"
    cmd = [sys.executable, "evaluate.py", "--policy", "ppo:baselines/models/ppo_mix_seed1.zip", "--scenario",
           f"lateral-crossing,{copy}", "--seeds", "0:2", "--out", str(out), "--quiet", "--workers", "2"]
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    records = [json.loads(x) for x in (out / "records.jsonl").read_text().splitlines()]
    assert {r["scenario"] for r in records} == {"lateral-crossing", str(copy)}
    assert {r["scenario_name"] for r in records} == {"lateral-crossing"}
    figs = {p.name for p in (out / "figures").glob("*.png")}
    slug = "".join(c if c.isalnum() or c in "-_." else "_" for c in str(copy)).strip("_.")
    assert {"lateral-crossing_gap_speed.png", "lateral-crossing_topdown.png", f"{slug}_gap_speed.png",
            f"{slug}_topdown.png"} <= figs, figs
    assert any(n.endswith("_strip.png") for n in figs)
    summary = (out / "summary.md").read_text()
    assert f"| {copy} | ppo:baselines/models/ppo_mix_seed1.zip | 2 |" in summary


def test_duplicates_are_dropped_with_a_notice(tmp_path, capsys):
    out = tmp_path / "out"
    rc = evaluate.main(["--policy", "blind,blind", "--scenario", "oncoming,oncoming", "--seeds", "1,1",
                        "--out", str(out), "--quiet", "--no-figures", "--workers", "1"])
    assert rc == 0
    err = capsys.readouterr().err.splitlines()
    assert any(x.startswith("evaluate.py: policies: dropped 1 duplicate(s) (blind)") for x in err), err
    assert any(x.startswith("evaluate.py: scenarios: dropped 1 duplicate(s) (oncoming)") for x in err), err
    assert any(x.startswith("evaluate.py: seeds: dropped 1 duplicate(s) (1)") for x in err), err
    assert len((out / "records.jsonl").read_text().splitlines()) == 1
    assert "| oncoming | blind | 1 |" in (out / "summary.md").read_text()


def test_negative_workers_and_an_unwritable_out_are_refused_in_one_line(tmp_path, capsys):
    assert evaluate.main(["--workers", "-1", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["evaluate.py: error: --workers must be >= 0 (0: one per core), got -1"]
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert evaluate.main(["--policy", "blind", "--scenario", "oncoming", "--seeds", "0:1",
                          "--out", str(blocker / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert err[0].startswith(f"evaluate.py: error: cannot write to the output folder '{blocker / 'out'}'")
    assert not (tmp_path / "o").exists()


def test_the_unknown_policy_error_lists_only_what_loads():
    # it listed td3 beside ppo and sac while td3:shipped is refused (no shipped TD3 model)
    import pytest

    from baselines import sb3_policy
    from harness.policy import make_policy

    with pytest.raises(ValueError) as e:
        make_policy("dqn")
    msg = str(e.value)
    has_td3 = (ROOT / "baselines" / "models" / "td3_mix_seed0.zip").is_file() or "td3" in sb3_policy._shipped_index()
    assert ("td3:MODEL.zip|shipped" in msg) == has_td3 and ("td3:MODEL.zip" in msg)
    assert "ppo:MODEL.zip|shipped" in msg and "stack[:TRACKER]" in msg and "blind" in msg


def test_help_shows_the_defaults(capsys):
    # --help once showed no default at all
    import pytest

    import train

    helps = {}
    for name, parse in (("evaluate", evaluate.parse_args), ("train", train.parse_args)):
        with pytest.raises(SystemExit):
            parse(["--help"])
        helps[name] = " ".join(capsys.readouterr().out.split())
    assert "(default: 0:3)" in helps["evaluate"] and "(default: results)" in helps["evaluate"]
    assert "(default: 20000)" in helps["train"] and "(default: ppo)" in helps["train"]
    assert all("(default: None)" not in h and "(default: )" not in h for h in helps.values())
    assert "(default: the hyperparameter file)" in helps["train"]  # (its own words, not repeated as None)


def test_trace_none_says_there_are_no_figures_instead_of_an_empty_folder(tmp_path, capsys):
    """A new user's trial: ``--trace none`` without ``--no-figures`` left an empty figures/, silently."""
    out = tmp_path / "out"
    assert evaluate.main(["--policy", "blind", "--scenario", "oncoming", "--seeds", "0:1", "--trace", "none",
                          "--out", str(out), "--quiet"]) == 0  # fmt: skip
    assert "no figures: no episode" in capsys.readouterr().err
    assert not (out / "figures").exists() and (out / "summary.md").exists()
    # resumed with --trace first: the recorded episodes are not run again, and the hint says so
    assert evaluate.main(["--policy", "blind", "--scenario", "oncoming", "--seeds", "0:1", "--trace", "first",
                          "--out", str(out), "--quiet"]) == 0  # fmt: skip
    err = capsys.readouterr().err
    assert "no figures" in err and "new --out folder" in err and "--trace first draws them" not in err, err


def _refused(capsys, argv: list[str]) -> str:
    assert evaluate.main(argv + ["--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("evaluate.py: error: "), err
    return err[0]


def test_sweep_inputs_a_trial_broke_are_refused_in_one_line(tmp_path, capsys, monkeypatch):
    """A new user's trial: ``--out ""`` wrote records into the working folder and then crashed
    ('/summary.md'); ``--seeds 0:100000000`` built a job list past 12 GB; ``--policy ""`` and
    ``--scenario ""`` printed empty tables; ``blind:mpc`` and ``stack:`` ran as policies of their own;
    a records.jsonl of other JSON, or a folder of that name, gave KeyError / IsADirectoryError."""
    monkeypatch.chdir(tmp_path)
    base = ["--scenario", "oncoming", "--seeds", "0:1"]
    out = ["--out", str(tmp_path / "o")]
    assert "empty name" in _refused(capsys, ["--policy", "blind", *base, "--out", ""])
    assert list(tmp_path.iterdir()) == []  # nothing written where it ran
    assert "100,000,000 seeds" in _refused(capsys, ["--policy", "blind", "--scenario", "oncoming", "--seeds",
                                                    "0:100000000", *out])
    assert "episodes; a sweep runs at most" in _refused(capsys, ["--policy", "blind,stack", "--scenario", "all",
                                                                 "--seeds", "0:90000", *out])
    for spec in ("", ","):
        assert "no policy given" in _refused(capsys, ["--policy", spec, *base, *out])
    assert "no scenario given" in _refused(capsys, ["--policy", "blind", "--scenario", "", "--seeds", "0:1", *out])
    assert "blind takes no argument" in _refused(capsys, ["--policy", "blind:mpc", *base, *out])
    assert "nothing after the ':'" in _refused(capsys, ["--policy", "stack:", *base, *out])
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "records.jsonl").write_text('{"a": 1}\n')
    msg = _refused(capsys, ["--policy", "blind", *base, "--out", str(foreign)])
    assert "line 1 is not a harness record" in msg
    (tmp_path / "d" / "records.jsonl").mkdir(parents=True)
    assert "it is a folder" in _refused(capsys, ["--policy", "blind", *base, "--out", str(tmp_path / "d")])


def test_an_interrupt_outside_the_episodes_ends_in_one_line(tmp_path, capsys, monkeypatch):
    """A trial: Ctrl-C while the tables or figures were written (or layouts placed) printed a
    30-line traceback; SIGTERM's exit status was Ctrl-C's (130, not 143)."""
    import harness.report
    import harness.runner

    out = tmp_path / "o"
    argv = ["--policy", "blind", "--scenario", "oncoming", "--seeds", "0:1", "--out", str(out), "--quiet"]

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(harness.report, "write_tables", interrupted)
    assert evaluate.main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"evaluate.py: interrupted; the episodes recorded in {out}/records.jsonl are kept: run the same "
                   "command again to resume"], err
    assert len((out / "records.jsonl").read_text().splitlines()) == 1  # the episode ran and is kept

    def terminated(*a, **k):
        raise harness.runner.SweepInterrupted("SIGTERM", 0, 1, out)

    monkeypatch.setattr(harness.runner, "run_sweep", terminated)
    assert evaluate.main(argv) == 143
    assert "interrupted by SIGTERM" in capsys.readouterr().err


def test_one_scenario_under_two_spellings_runs_once(tmp_path, capsys):
    """A trial: a file named twice (``a.toml`` and ``x/../a.toml``), or a bundled scenario's own file
    beside its name, ran and was reported as two scenarios. They run once, under the first spelling."""
    mine = tmp_path / "mine.toml"
    shutil.copy(ROOT / "scenarios" / "data" / "oncoming.toml", mine)
    twice = str(tmp_path / "x" / ".." / "mine.toml")
    (tmp_path / "x").mkdir()
    out = tmp_path / "out"
    bundled_file = ROOT / "scenarios" / "data" / "oncoming.toml"
    argv = ["--policy", "blind", "--scenario", f"oncoming,{bundled_file},{mine},{twice}",
            "--seeds", "0:1", "--out", str(out), "--quiet", "--no-figures"]
    assert evaluate.main(argv) == 0
    err = capsys.readouterr().err
    assert "is the scenario 'oncoming' names; it runs once" in err and f"is the scenario '{mine}' names" in err, err
    records = [json.loads(x) for x in (out / "records.jsonl").read_text().splitlines()]
    assert sorted(r["scenario"] for r in records) == sorted(["oncoming", str(mine)])  # a copy elsewhere is its own
