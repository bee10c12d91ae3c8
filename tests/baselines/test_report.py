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
    s0 = _write(tmp_path / "s0", [_rec("route", True, success=True), _rec("route", False),
                                  _rec("oncoming", True), _rec("oncoming", True)])
    s1 = _write(tmp_path / "s1", [_rec("route", False, contact=True), _rec("route", False),
                                  _rec("oncoming", False), _rec("oncoming", True)])
    blind = _write(tmp_path / "b", [_rec("route", True, success=True), _rec("oncoming", False, contact=True)])
    assert report.main(["--method", f"PPO={s0},{s1}", "--method", f"blind={blind}"]) == 0
    out = capsys.readouterr().out
    # route: 1 of 4 episodes over the two seeds (seed 0: 1, seed 1: 0), one contact, one goal
    assert "| route | 25% (1/4, 5-70%); seeds 1 / 0; 1 contact; goal 1/4 |" in out
    assert "| oncoming | 75% (3/4, 30-95%); seeds 2 / 1; 0 contact |" in out
    assert "**50%** (4/8, 22-78%); seeds 3 / 1" in out
    assert "goal in route and coverage 1/4 = 25% (>= 80%: not met)" in out
    assert "passes of the six actor scenarios 3/4 = 75% (>= 60%: met)" in out
    assert "contact rate below the blind baseline's in every scenario: not met (route)" in out


def test_a_folder_with_errors_or_no_records_is_refused(tmp_path, capsys):
    bad = _write(tmp_path / "bad", [{**_rec("route", False), "error": "boom"}])
    assert report.main(["--method", f"PPO={bad}"]) == 2
    assert "ended in an error" in capsys.readouterr().out
    assert report.main(["--method", f"PPO={tmp_path / 'none'}"]) == 2
    assert "no records" in capsys.readouterr().out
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
        err = capsys.readouterr().out
        assert "holds the records of 3 policies (blind, stack, stack:mpc)" in err and "names none of them" in err
    # a folder of one policy is read whatever the label
    one = _write(tmp_path / "one", [_rec("route", True, success=True)])
    assert report.main(["--method", f"PPO 2M={one}"]) == 0
