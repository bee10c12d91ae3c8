"""One reader of records.jsonl for evaluate.py and baselines.report: a damaged record (a field of
the wrong kind, no verdict) is named by its line in both, redone by the sweep and counted by neither.

A new user's trial: in a copy of a finished sweep one line was changed to ``"passed": "maybe",
"seed": "zero"``; evaluate.py kept it as an episode outside the selection, and baselines.report
counted it as a ninth episode and a pass. A stub line ``{"policy": ..., "scenario": ..., "seed": 0}``
was redone by evaluate.py without a word, and refused by the report."""

import json

import pytest

import evaluate
from baselines import report
from harness.runner import read_records, record_problems


def _full(**kw):
    """A completed record with every field the tables and the report read."""
    rec = {"policy": "ppo", "scenario": "oncoming", "seed": 0, "passed": True, "success": True, "collision": False,
           "failure_types": [], "reasons": [], "contact": None, "criteria": "oncoming", "safety": None,
           "min_gap_person_m": 1.5, "onset_gap_m": None}
    return {**rec, **kw}


def test_a_usable_record_and_an_error_record_have_no_problem():
    assert record_problems(_full()) == []
    assert record_problems({"policy": "ppo", "scenario": "oncoming", "seed": 3, "error": "boom"}) == []
    # older records without some fields are read (the report reads folders of older commits)
    assert record_problems({"policy": "ppo", "scenario": "route", "seed": 1, "passed": False}) == []


@pytest.mark.parametrize("change, words", [
    ({"passed": "maybe"}, 'passed is "maybe", not true or false'),
    ({"passed": 1}, "passed is 1, not true or false"),
    ({"seed": "zero"}, 'seed is "zero", not a whole number >= 0'),
    ({"seed": -1}, "seed is -1, not a whole number >= 0"),
    ({"seed": 1.0}, "seed is 1.0, not a whole number >= 0"),
    ({"seed": True}, "seed is true, not a whole number >= 0"),
    ({"policy": 7}, "policy is 7, not a name"),
    ({"scenario": ""}, 'scenario is "", not a name'),
    ({"failure_types": "stuck"}, 'failure_types is "stuck", not a list of strings'),
    ({"failure_types": [1]}, "failure_types is [1], not a list of strings"),
    ({"reasons": None}, "reasons is null, not a list of strings"),
    ({"collision": "no"}, 'collision is "no", not true or false'),
    ({"success": None}, "success is null, not true or false"),
    ({"contact": "bed0"}, 'contact is "bed0", not an object or null'),
    ({"template": 3}, "template is 3, not a string"),
    ({"layout_index": "4"}, 'layout_index is "4", not a whole number'),
    ({"min_gap_person_m": "1.5"}, 'min_gap_person_m is "1.5", not a number or null'),
    ({"onset_gap_m": True}, "onset_gap_m is true, not a number or null"),
    ({"safety": {"safety_distance_m": -1}},
     """safety is {"safety_distance_m": -1}, not null or a SafetyConfig's fields"""),
    ({"safety": {"stop_margin_m": "1"}}, """safety is {"stop_margin_m": "1"}, not null or a SafetyConfig's fields"""),
    ({"safety": [2.0]}, "safety is [2.0], not null or a SafetyConfig's fields"),
])
def test_each_field_the_readers_use_is_checked(change, words):
    assert record_problems(_full(**change)) == [words]


def test_what_the_reader_lets_through_the_sweep_tables_read():
    # a record without the fields an older commit did not write: read by both tools, so the sweep's
    # tables take it too (they once indexed success, collision and reasons: KeyError)
    from harness.report import aggregate

    old = {"policy": "ppo", "scenario": "route", "seed": 1, "passed": False}
    assert record_problems(old) == []
    (row,) = aggregate([old, _full(scenario="route", seed=2, collision=True)])
    assert (row["episodes"], row["passes"], row["contacts"], row["failed_seeds"]) == (2, 1, 1, [1])


def test_no_verdict_and_a_bad_error_are_problems():
    assert record_problems({"policy": "stack", "scenario": "oncoming", "seed": 0}) == ["no passed, nor an error"]
    assert record_problems({"policy": "stack", "scenario": "oncoming", "seed": 0, "error": ["x"]}) == [
        'error is ["x"], not a string']


def test_the_reader_sets_damaged_lines_apart_with_their_line_numbers(tmp_path):
    lines = [json.dumps(_full(seed=0)), "", json.dumps(_full(seed=1, passed="maybe", seed_note=1)),
             '{"policy": "ppo", "scen', json.dumps(_full(seed=2))]
    (tmp_path / "records.jsonl").write_text("\n".join(lines) + "\n")
    rows, cut, damaged = read_records(tmp_path)
    assert [r["seed"] for r in rows] == [0, 2]
    assert cut == [4]
    assert [(n, p) for n, _, p in damaged] == [(3, ['passed is "maybe", not true or false'])]
    # a line that is no record at all is still a refusal: a folder of something else
    (tmp_path / "records.jsonl").write_text(json.dumps({"step": 1}) + "\n")
    with pytest.raises(ValueError, match="line 1 is not a harness record"):
        read_records(tmp_path)


def _write(folder, rows):
    folder.mkdir()
    (folder / "records.jsonl").write_text("".join((r if isinstance(r, str) else json.dumps(r)) + "\n" for r in rows))
    return folder


def test_the_report_never_counts_a_damaged_record(tmp_path, capsys):
    good = [_full(seed=k) for k in range(8)]
    out = _write(tmp_path / "out", [*good, _full(seed="zero", passed="maybe")])
    assert report.main(["--method", f"PPO={out}"]) == 2
    text, err = capsys.readouterr()
    assert text == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"baselines.report: error: {out}: line 9 of records.jsonl is not a harness record "
                               '(seed is "zero", not a whole number >= 0; passed is "maybe", not true or false)')
    assert f"evaluate.py --out {out} skips it too, and redoes an episode it leaves unrecorded" in lines[0]
    # a stub (no verdict) is refused the same way, naming the field
    stub = _write(tmp_path / "stub", [*good, {"policy": "ppo", "scenario": "oncoming", "seed": 9}])
    assert report.main(["--method", f"PPO={stub}"]) == 2
    assert "line 9 of records.jsonl is not a harness record (no passed, nor an error)" in capsys.readouterr().err
    # the same folder without the damaged line: 8 of 8
    clean = _write(tmp_path / "clean", good)
    assert report.main(["--method", f"PPO={clean}"]) == 0
    assert "| oncoming | 100% (8/8, 68-100%)" in capsys.readouterr().out


def test_the_report_says_the_cut_lines_it_skips(tmp_path, capsys):
    out = _write(tmp_path / "out", [_full(seed=0), '{"policy": "pp', _full(seed=1)])
    assert report.main(["--method", f"PPO={out}"]) == 0
    text, err = capsys.readouterr()
    assert "| oncoming | 100% (2/2," in text
    assert err.strip().splitlines() == [
        f"{out}: 1 cut line(s) of records.jsonl skipped (line 2): not counted; evaluate.py --out {out} runs their "
        "episodes again"]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    out = tmp_path_factory.mktemp("swept")
    argv = ["--policy", "blind", "--scenario", "oncoming", "--seeds", "0:2", "--quiet", "--no-figures",
            "--workers", "1"]
    assert evaluate.main([*argv, "--out", str(out)]) == 0
    return out, argv


def _resumed(tmp_path, swept, capsys, change):
    """The module's sweep copied with ``change(lines)`` applied, resumed: (folder, stderr lines, stdout)."""
    src, argv = swept
    lines = (src / "records.jsonl").read_text().splitlines()
    out = tmp_path / "copy"
    out.mkdir(parents=True)
    (out / "records.jsonl").write_text("\n".join(change(lines)) + "\n")
    capsys.readouterr()
    assert evaluate.main([*argv, "--out", str(out)]) == 0
    text, err = capsys.readouterr()
    return out, err.strip().splitlines(), text


def test_evaluate_names_a_damaged_line_and_redoes_its_episode(tmp_path, swept, capsys):
    def damage(lines):
        rec = json.loads(lines[1])
        return [lines[0], json.dumps({**rec, "passed": "maybe", "seed": "zero"})]

    out, err, text = _resumed(tmp_path, swept, capsys, damage)
    rec_path = out / "records.jsonl"
    assert (f'evaluate.py: {rec_path} line 2: seed is "zero", not a whole number >= 0; passed is "maybe", not true '
            "or false: not a usable record, skipped; it names no episode (an episode of this sweep without a usable "
            "record is run again)") in err, err
    resume = [x for x in err if "resuming" in x]
    assert resume == [f"evaluate.py: resuming {rec_path}: 1 of 2 episodes already recorded, 1 to run; 1 damaged "
                      "record line(s) skipped"], err
    assert "outside this selection" not in " ".join(err)  # (it once counted as an episode of another seed)
    assert "| oncoming | blind | 2 |" in (out / "summary.md").read_text()
    assert "2 episodes (0 errors): 1 run" in text
    # the report refuses the damaged line even now the sweep has redone its episode: it names it
    assert report.main(["--method", f"blind={out}"]) == 2
    assert f"{out}: line 2 of records.jsonl is not a harness record (seed is" in capsys.readouterr().err


def test_evaluate_names_a_stub_line_and_the_episode_it_redoes(tmp_path, swept, capsys):
    stub = json.dumps({"policy": "blind", "scenario": "oncoming", "seed": 0})
    out, err, _ = _resumed(tmp_path, swept, capsys, lambda lines: [stub, lines[1]])
    rec_path = out / "records.jsonl"
    assert (f"evaluate.py: {rec_path} line 1: no passed, nor an error: not a usable record, skipped; blind on "
            "oncoming seed 0 is run again") in err, err
    resume = [x for x in err if "resuming" in x]
    # (it was once counted as a record made with other code, the line not named)
    assert resume == [f"evaluate.py: resuming {rec_path}: 1 of 2 episodes already recorded, 1 to run; 1 damaged "
                      "record line(s) skipped"], err
    # with its episode recorded elsewhere in the file, the line says so
    out, err, _ = _resumed(tmp_path / "again", swept, capsys, lambda lines: [*lines, stub])
    assert (f"evaluate.py: {out / 'records.jsonl'} line 3: no passed, nor an error: not a usable record, skipped; "
            "blind on oncoming seed 0 has a usable record") in err, err


def test_many_damaged_lines_are_named_five_at_a_time(tmp_path, swept, capsys):
    stubs = [json.dumps({"policy": "blind", "scenario": "oncoming", "seed": k}) for k in range(10, 17)]
    out, err, text = _resumed(tmp_path, swept, capsys, lambda lines: [*lines, *stubs])
    rec_path = out / "records.jsonl"
    named = [x for x in err if x.startswith(f"evaluate.py: {rec_path} line ")]
    assert len(named) == 5 and named[0].endswith("skipped; blind on oncoming seed 10 is not in this sweep"), named
    assert f"evaluate.py: {rec_path}: 2 more damaged record line(s) skipped (lines 8, 9)" in err, err
    assert "2 episodes (0 errors): 0 run" in text
