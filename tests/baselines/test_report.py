"""baselines.report: every training seed counted, pooled with its Wilson interval and per seed."""

import json

import pytest

from baselines import report


def _write(folder, rows):
    folder.mkdir()
    (folder / "records.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return folder


def _rec(scenario, passed, contact=False, success=False, seed=0):
    return {"policy": "ppo", "scenario": scenario, "seed": seed, "passed": passed,
            "contact": {"name": "bed0"} if contact else None, "success": success}


def test_the_table_pools_every_seed_and_shows_each(tmp_path, capsys):
    s0 = _write(tmp_path / "s0", [_rec("route", True, success=True), _rec("route", False, seed=1),
                                  _rec("oncoming", True), _rec("oncoming", True, seed=1)])
    s1 = _write(tmp_path / "s1", [_rec("route", False, contact=True), _rec("route", False, seed=1),
                                  _rec("oncoming", False), _rec("oncoming", True, seed=1)])
    blind = _write(tmp_path / "b", [_rec("route", True, success=True), _rec("oncoming", False, contact=True)])
    assert report.main(["--method", f"PPO={s0},{s1}", "--method", f"blind={blind}"]) == 0
    out = capsys.readouterr().out
    # route: 1 of 4 episodes over the two seeds (seed 0: 1, seed 1: 0), one contact, one goal
    assert "| route | 25% (1/4, 5-70%); seeds 1 / 0; 1 contact; goal 1/4 |" in out
    assert "| oncoming | 75% (3/4, 30-95%); seeds 2 / 1; 0 contact |" in out
    assert "**50%** (4/8, 22-78%); seeds 3 / 1" in out
    # (only route and oncoming were run: each check says it covers those alone)
    assert "goal in route and coverage present (1 of 2; missing: coverage) 1/4 = 25% (>= 80%: not met on these)" in out
    assert ("passes of the actor scenarios present (1 of 6; missing: codirectional, forward-braking, "
            "lateral-crossing, leader-agv, operator-following) 3/4 = 75% (>= 60%: met on these)") in out
    assert "contact rate no higher than the blind baseline's in any scenario" in out and "not met (route)" in out


def test_a_folder_with_errors_or_no_records_is_refused(tmp_path, capsys):
    bad = _write(tmp_path / "bad", [{**_rec("route", False), "error": "boom"}])
    assert report.main(["--method", f"PPO={bad}"]) == 2
    assert "ended in an error" in capsys.readouterr().err
    assert report.main(["--method", f"PPO={tmp_path / 'none'}"]) == 2
    assert "no records" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        report.main([])


def test_the_budget_table_gives_each_budget(tmp_path, capsys):
    a = _write(tmp_path / "a", [_rec("route", False), _rec("oncoming", True)])
    b = _write(tmp_path / "b", [_rec("route", True, success=True), _rec("oncoming", True)])
    assert report.main(["--budget", f"PPO=250k:{a};2M:{b}"]) == 0
    out = capsys.readouterr().out
    assert "| PPO | 50% (1/2; seeds 1); goals 0/1 | 100% (2/2; seeds 2); goals 1/1 |" in out


def test_a_folder_of_several_policies_gives_each_method_its_own_records(tmp_path, capsys):
    # evaluate.py --policy stack,blind --out out: both rows once pooled all 8 records (50 %, 4/8)
    out = _write(tmp_path / "out", [{**_rec("route", True, success=True, seed=s), "policy": "stack"} for s in (0, 1)]
                 + [{**_rec("route", False, seed=s), "policy": "blind"} for s in (0, 1)]
                 + [{**_rec("route", True, success=True, seed=s), "policy": "stack:mpc"} for s in (0, 1)])
    assert report.main(["--method", f"stack={out}", "--method", f"blind={out}", "--method", f"stack:mpc={out}"]) == 0
    text = capsys.readouterr().out
    stack, blind = "100% (2/2, 34-100%); seeds 2; 0 contact; goal 2/2", "0% (0/2, 0-66%); seeds 0; 0 contact; goal 0/2"
    assert f"| route | {stack} | {blind} | {stack} |" in text
    # no actor scenario was run: n/a, not "0/0 = 0%"
    assert "passes of the six actor scenarios n/a (no episodes)" in text and "0/0" not in text
    # a label that names none of the folder's policies, or several (stack and stack:mpc by name), asks which
    for label in ("PPO", "stack:lqr"):
        assert report.main(["--method", f"{label}={out}"]) == 2
        err = capsys.readouterr().err
        assert "holds the records of 3 policies (blind, stack, stack:mpc)" in err and "names none of them" in err
    # a folder of one policy is read whatever the label
    one = _write(tmp_path / "one", [_rec("route", True, success=True)])
    assert report.main(["--method", f"PPO 2M={one}"]) == 0


def _lines(out, prefix):
    return [line for line in out.splitlines() if line.startswith(prefix)]


def test_older_records_of_the_same_episode_are_set_aside(tmp_path, capsys):
    # a sweep re-run after a scenario change appends the redone episodes and keeps the old lines;
    # a second sweep into the same folder writes the same episodes again: both once read 4/4
    old = [{**_rec("route", False, seed=s), "inputs": "old"} for s in (0, 1)]
    new = [{**_rec("route", True, success=True, seed=s), "inputs": "new"} for s in (0, 1)]
    again = [_rec("oncoming", True, seed=0)] * 3 + [{**_rec("oncoming", False, seed=1), "error": "boom"},
                                                    _rec("oncoming", False, seed=1)]
    out = _write(tmp_path / "out", old + new + again)
    assert report.main(["--method", f"PPO={out}"]) == 0
    text, err = capsys.readouterr()
    # the last completed record of each episode counts (harness.runner._latest's), an error redone included
    assert "| route | 100% (2/2, 34-100%); seeds 2; 0 contact; goal 2/2 |" in text
    assert "| oncoming | 50% (1/2, 9-91%); seeds 1; 0 contact |" in text
    assert _lines(err, str(out)) == [
        f"{out}: 5 older records of the same episodes set aside (the last record of each episode counts)"]
    # a folder of one record per episode says nothing
    one = _write(tmp_path / "one", new)
    assert report.main(["--method", f"PPO={one}"]) == 0
    assert capsys.readouterr().err == ""


def test_a_scenario_of_mixed_input_versions_is_said(tmp_path, capsys):
    # seed 1 redone with an edited scenario file, seed 0 not: reported, not refused
    out = _write(tmp_path / "out", [{**_rec("route", False, seed=0), "inputs": "a"},
                                    {**_rec("route", True, seed=1), "inputs": "a"},
                                    {**_rec("route", True, seed=1), "inputs": "b"},
                                    {**_rec("oncoming", True, seed=0), "inputs": "a"}])
    assert report.main(["--method", f"PPO={out}"]) == 0
    text, err = capsys.readouterr()
    assert "| route | 50% (1/2, 9-91%)" in text
    mixed = [line for line in err.splitlines() if "input versions" in line]
    assert len(mixed) == 1 and "route" in mixed[0] and "2 input versions" in mixed[0] and "oncoming" not in mixed[0]


@pytest.mark.parametrize("spec", ["garbage", "stack=/tmp/x", "=250k:a", "PPO=", "PPO=250k:", "PPO=250k: , ",
                                  "PPO=:a", "PPO=250k:a;;2M:b", "PPO=250k:a;250k:b"])
def test_a_malformed_budget_is_refused_with_its_form(tmp_path, capsys, spec):
    # "garbage" and "stack=/tmp/x" once ended in a ZeroDivisionError
    assert report.main(["--budget", spec]) == 2
    text, err = capsys.readouterr()
    assert text == ""
    assert len(err.splitlines()) == 1 and err.startswith("baselines.report: error: --budget ")
    assert "LABEL=BUDGET:FOLDER[,FOLDER...][;BUDGET:FOLDER...]" in err and repr(spec) in err


def test_a_method_with_no_folders_is_refused(capsys):
    assert report.main(["--method", "PPO=,"]) == 2
    assert "--method takes LABEL=FOLDER[,FOLDER...], got 'PPO=,'" in capsys.readouterr().err


def test_a_line_that_is_not_a_harness_record_names_its_folder_and_line(tmp_path, capsys):
    # it once said only "baselines.report: error: 'policy'"
    out = _write(tmp_path / "out", [_rec("route", True), {"step": 3, "x_m": 1.0}])
    assert report.main(["--method", f"PPO={out}"]) == 2
    text, err = capsys.readouterr()
    assert text == ""
    # (the harness's reader names it: the same words as evaluate.py's)
    assert err.startswith(f"baselines.report: error: {out / 'records.jsonl'} line 2 is not a harness record")
    assert "(no policy, scenario, seed)" in err and "an evaluate.py --out folder?" in err
    # a cut line (a kill) is skipped, and blank lines count: the line number is the file's
    (out / "records.jsonl").write_text(json.dumps(_rec("route", True)) + "\n\n{\"poli\n" + "[1, 2]\n")
    assert report.main(["--method", f"PPO={out}"]) == 2
    assert "records.jsonl line 4 is not a harness record" in capsys.readouterr().err
    # a record with policy, scenario and seed but no verdict (nor an error): the report's own check
    (out / "records.jsonl").write_text(json.dumps(_rec("route", True)) + "\n"
                                       + json.dumps({"policy": "ppo", "scenario": "route", "seed": 5}) + "\n")
    assert report.main(["--method", f"PPO={out}"]) == 2
    err = capsys.readouterr().err
    assert f"{out}: line 2 of records.jsonl is not a harness record" in err and "no passed" in err, err


def test_the_checks_say_which_scenarios_they_cover(tmp_path, capsys):
    present = ("lateral-crossing", "oncoming", "route")
    ppo = _write(tmp_path / "ppo", [_rec(s, True, success=True, seed=k) for s in present for k in range(4)])
    blind = _write(tmp_path / "b", [{**_rec(s, False, seed=k), "policy": "blind"}
                                    for s in ("lateral-crossing", "oncoming") for k in range(4)])
    assert report.main(["--method", f"PPO={ppo}", "--method", f"blind={blind}"]) == 0
    out = capsys.readouterr().out
    assert ("passes of the actor scenarios present (2 of 6; missing: codirectional, forward-braking, leader-agv, "
            "operator-following) 8/8 = 100% (>= 60%: met on these)") in out
    assert "goal in route and coverage present (1 of 2; missing: coverage) 4/4 = 100% (>= 80%: met on these)" in out
    # neither has a contact: what is met is "no more", not "below"; route has no blind records to compare
    assert "below the blind baseline's in every scenario" not in out
    assert ("contact rate no higher than the blind baseline's in any scenario, and below it wherever it has "
            "contacts: met (no blind records to compare: route)") in out
    # every scenario run: the checks are worded as complete
    every = report.GOAL_SCENARIOS + report.ACTOR_SCENARIOS
    full = _write(tmp_path / "full", [_rec(s, True, success=True) for s in every])
    assert report.main(["--method", f"PPO={full}"]) == 0
    out = capsys.readouterr().out
    assert "goal in route and coverage 2/2 = 100% (>= 80%: met)" in out
    assert "passes of the six actor scenarios 6/6 = 100% (>= 60%: met)" in out


def test_a_label_given_twice_is_refused_and_a_budget_without_goal_scenarios_says_so(tmp_path, capsys):
    """Left by the fix of the report: a second --method with the same label silently replaced the
    first; the budget table printed 'goals 0/0' where no route or coverage episode was run."""
    a = _write(tmp_path / "a", [_rec("oncoming", True, seed=0)])
    b = _write(tmp_path / "b", [_rec("oncoming", False, seed=0)])
    assert report.main(["--method", f"PPO={a}", "--method", f"PPO={b}"]) == 2
    assert "--method label 'PPO' is given twice" in capsys.readouterr().err
    assert report.main(["--budget", f"PPO=1M:{a}"]) == 0
    assert "goals n/a (no route or coverage episodes)" in capsys.readouterr().out
