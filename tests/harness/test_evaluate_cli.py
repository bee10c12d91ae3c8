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
