"""evaluate.py's messages say what is true (a new user's trial): a folder given as a scenario is
called a folder, an interrupt before anything was recorded says nothing was, and one scenario
spelled three ways is named in one notice with all its spellings."""

from pathlib import Path

import evaluate
from harness.runner import _same_files_once

ROOT = Path(__file__).parents[2]


def _one_error(capsys, argv):
    assert evaluate.main(argv + ["--quiet", "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("evaluate.py: error: "), err
    return err[0]


def test_a_folder_given_as_a_scenario_is_called_a_folder(tmp_path, capsys):
    # it said "scenario file(s) not found" of a folder that is there; scenarios.load says what it is
    folder = tmp_path / "some" / "folder"
    folder.mkdir(parents=True)
    base = ["--policy", "blind", "--seeds", "0:1", "--out", str(tmp_path / "o")]
    msg = _one_error(capsys, ["--scenario", str(folder), *base])
    assert msg == f"evaluate.py: error: {folder} is a folder, not a scenario file: give a .toml file's path"
    msg = _one_error(capsys, ["--scenario", f"oncoming,{folder},{tmp_path}/", *base])
    assert msg == (f"evaluate.py: error: {folder}, {tmp_path}/ are folders, not scenario files: give a .toml "
                   "file's path")
    # a file that is not there is still "not found"
    assert "scenario file(s) not found" in _one_error(capsys, ["--scenario", str(folder / "x.toml"), *base])
    assert not (tmp_path / "o").exists()


def test_an_interrupt_before_any_episode_says_nothing_was_recorded(tmp_path, capsys, monkeypatch):
    # a SIGINT during set-up said "the episodes recorded in D/records.jsonl are kept" of a folder never made
    import harness.backends

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(harness.backends, "make_backend", interrupted)
    out = tmp_path / "D"
    argv = ["--policy", "blind", "--scenario", "oncoming", "--seeds", "0:1", "--out", str(out), "--quiet"]
    assert evaluate.main(argv) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"evaluate.py: interrupted before any episode was recorded: nothing recorded in {out}; run the "
                   "same command again to start"], err
    assert not out.exists()
    # a folder made, holding no record yet: the same
    out.mkdir()
    (out / "records.jsonl").write_text("")
    assert evaluate.main(argv) == 130
    assert "nothing recorded in" in capsys.readouterr().err


def test_one_scenario_spelled_three_ways_is_named_in_one_notice(monkeypatch):
    # "scenarios/data/route.toml,route,./scenarios/data/route.toml": the notice named one duplicate at a time
    monkeypatch.chdir(ROOT)
    said = []
    names = ["scenarios/data/route.toml", "route", "./scenarios/data/route.toml", "oncoming"]
    assert _same_files_once(names, said.append) == ["scenarios/data/route.toml", "oncoming"]
    assert said == ["scenarios: 'route' and './scenarios/data/route.toml' are the scenario "
                    "'scenarios/data/route.toml' names; it runs once, as 'scenarios/data/route.toml'"]
    said.clear()
    assert _same_files_once(["route", "scenarios/data/route.toml"], said.append) == ["route"]
    assert said == ["scenarios: 'scenarios/data/route.toml' is the scenario 'route' names; it runs once, as 'route'"]
