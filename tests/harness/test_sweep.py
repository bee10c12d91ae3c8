"""The evaluate library on a tiny sweep: records, tables, figures, resume, clear errors."""

import json
from pathlib import Path

import pytest

import evaluate
from harness.report import aggregate, mean_ci
from harness.runner import Job, load_records, parse_seeds, run_episode, run_sweep
from scenarios.record import TRACE_FIELDS

SCENARIOS = ["oncoming", "lateral-crossing"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    records = run_sweep(["stack", "blind"], SCENARIOS, "0:2", out, workers=2, progress=False)
    return out, records


def test_tiny_sweep_writes_records_tables_and_figures(sweep):
    out, records = sweep
    assert len(records) == 2 * 2 * 2
    assert not [r for r in records if "error" in r], [r.get("traceback") for r in records if "error" in r]
    lines = (out / "records.jsonl").read_text().splitlines()
    assert len(lines) == 8
    rec = json.loads(lines[0])
    for key in ("passed", "reasons", "success", "collision", "min_gap_person_m", "decel_gap_m", "xte_max_m",
                "act_ms_median", "safety_cost", "near_misses", "time_in_zone_s", "failure_types", "contact",
                "onset_gap_m", "stop_gap_m", "safety", "xte_plan_max_m"):
        assert key in rec
    evaluate.main(["--policy", "stack,blind", "--scenario", ",".join(SCENARIOS), "--seeds", "0:2",
                   "--out", str(out), "--quiet"])
    summary = (out / "summary.md").read_text()
    # the head-to-head row, the verdict table's two rows and the paper's timings beside them
    assert summary.count("| oncoming |") == 5
    assert "| oncoming | stack | 2 | 2/2 (34-100%) | - |" in summary  # passes with the Wilson interval
    assert "(paper >= 1.2)" in summary
    assert (out / "summary.csv").exists()
    figs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert "oncoming_gap_speed.png" in figs and "lateral-crossing_topdown.png" in figs
    assert any(n.endswith("_strip.png") for n in figs)


def test_blind_fails_the_obstacle_scenarios_the_stack_passes(sweep):
    _, records = sweep
    by = {(r["policy"], r["scenario"], r["seed"]): r for r in records}
    for scen in SCENARIOS:
        for seed in (0, 1):
            assert not by[("blind", scen, seed)]["passed"], f"blind passes {scen} seed {seed}: it tests nothing"
            stack = by[("stack", scen, seed)]
            assert stack["passed"], f"stack fails {scen} seed {seed}: {stack['reasons']}"


def test_killed_sweep_resumes_without_redoing_or_losing(tmp_path, sweep):
    out, records = sweep
    # a sweep killed after three episodes, with a half-written fourth line
    lines = (out / "records.jsonl").read_text().splitlines()
    (tmp_path / "records.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:20])
    done_before = {(r["policy"], r["scenario"], r["seed"]) for r in load_records(tmp_path)}
    assert len(done_before) == 3
    seen = []
    records2 = run_sweep(["stack", "blind"], SCENARIOS, "0:2", tmp_path, workers=1, progress=False,
                         trace="none", on_record=seen.append)
    assert len(seen) == 5  # only the missing episodes ran
    assert not {(r["policy"], r["scenario"], r["seed"]) for r in seen} & done_before
    assert {(r["policy"], r["scenario"], r["seed"]) for r in records2} == {
        (r["policy"], r["scenario"], r["seed"]) for r in records}


def test_a_kill_between_a_record_and_its_trace_keeps_the_trace(tmp_path, capsys):
    """A record is written before its trace's ``.tmp`` is renamed: a kill between the two left a
    recorded episode whose trace the resume deleted (issue 18's cluster-kill test, 9 traces of 10)."""
    run_sweep(["stack"], ["oncoming"], "0:2", tmp_path, workers=1, progress=False, trace="all")
    rec = load_records(tmp_path)
    final = tmp_path / rec[0]["trace"]
    final.rename(final.with_name(final.name + ".tmp"))  # as if killed before the rename
    (tmp_path / "traces" / "orphan.json.tmp").write_text("[]")  # a trace whose record never came
    seen = []
    run_sweep(["stack"], ["oncoming"], "0:2", tmp_path, workers=1, progress=False, trace="all",
              on_record=seen.append, notice=print)
    assert seen == []  # nothing redone
    assert final.exists() and json.loads(final.read_text())
    assert not list((tmp_path / "traces").glob("*.tmp"))
    out = capsys.readouterr().out
    assert "1 recorded trace(s) put in place" in out and "1 unrecorded trace(s) removed" in out


def test_same_seed_same_record():
    a, ta = run_episode(Job("stack", "oncoming", 3))
    b, tb = run_episode(Job("stack", "oncoming", 3))
    drop = {"wall_s", "act_ms_median", "act_ms_p95", "plan_ms_median", "plan_ms_p95", "control_ms_median",
            "control_ms_p95"}
    assert {k: v for k, v in a.items() if k not in drop} == {k: v for k, v in b.items() if k not in drop}
    assert [r["x_m"] for r in ta] == [r["x_m"] for r in tb]
    assert set(ta[0]) == set(TRACE_FIELDS)  # the trace format is the documented one


def test_unknown_scenario_and_policy_list_the_valid_names(tmp_path, capsys):
    with pytest.raises(ValueError, match="valid: .*oncoming"):
        run_sweep(["stack"], "oncomming", "0:1", tmp_path, progress=False)
    with pytest.raises(ValueError, match="valid: .*blind.*stack"):
        run_sweep(["stak"], "oncoming", "0:1", tmp_path, progress=False)
    assert evaluate.main(["--policy", "stak", "--out", str(tmp_path)]) == 2
    assert "valid" in capsys.readouterr().err


def test_seed_parsing_and_intervals():
    assert parse_seeds("0:3") == [0, 1, 2] and parse_seeds("4,7") == [4, 7] and parse_seeds(2) == [0, 1]
    with pytest.raises(ValueError):
        parse_seeds("5:5")
    m, h, n = mean_ci([1.0, 2.0, 3.0, None])
    assert m == 2.0 and n == 3 and h == pytest.approx(2.484, abs=1e-3)
    rows = aggregate([{"policy": "p", "scenario": "s", "seed": 0, "passed": True, "success": True,
                       "collision": False, "reasons": []}])
    assert rows[0]["pass_rate"] == 1.0


def test_bad_inputs_are_refused_before_any_episode_runs(tmp_path):
    """A tracker typo, a missing model file, a missing or broken scenario file and bad seeds are
    refused up front with a message naming them; nothing is written."""
    out = tmp_path / "out"
    cases = [
        (["stack:foo"], "oncoming", "0:1", "stack:foo.*unknown tracker 'foo'"),
        (["ppo:nope.zip"], "oncoming", "0:1", "no model file at 'nope.zip'"),
        (["stack"], str(tmp_path / "nope.toml"), "0:1", "scenario file\\(s\\) not found"),
        (["stack"], "oncoming", "abc", "expected a range 'a:b'"),
        (["stack"], "oncoming", "-1,2", "seeds must be >= 0"),
    ]
    for policies, scen, seeds, msg in cases:
        with pytest.raises(ValueError, match=msg):
            run_sweep(policies, scen, seeds, out, progress=False)
    broken = tmp_path / "broken.toml"
    broken.write_text('name = "broken"\n')
    with pytest.raises(ValueError, match="broken.toml"):
        run_sweep(["stack"], str(broken), "0:1", out, progress=False)
    assert not (out / "records.jsonl").exists()


def test_an_episode_that_errored_once_is_reported_by_its_later_run(tmp_path):
    """The stale error record of an episode that later ran stays in records.jsonl (append only) but
    is not returned, counted or tabled."""
    from harness.runner import _latest

    key = ("blind", "oncoming", 0)
    err = {"policy": "blind", "scenario": "oncoming", "seed": 0, "error": "RuntimeError: boom"}
    with open(tmp_path / "records.jsonl", "w") as f:
        f.write(json.dumps(err) + "\n")
    records = run_sweep(["blind"], "oncoming", "0:1", tmp_path, workers=1, progress=False)
    assert len(records) == 1 and "error" not in records[0]
    assert len(load_records(tmp_path)) == 2
    assert _latest([err], [key]) == [err]  # an episode that only ever failed is still reported


def test_a_smaller_resumed_selection_says_the_file_holds_more_than_its_tables(sweep):
    """Resumed into the module's sweep with one policy and one seed: nothing to run, and the notice
    says the other episodes stay in records.jsonl but not in this sweep's summary tables."""
    out, _ = sweep
    said = []
    records = run_sweep(["blind"], ["oncoming"], "0:1", out, workers=1, progress=False, notice=said.append)
    assert len(records) == 1
    assert len(load_records(out)) >= 8
    assert any("7 recorded episode(s) outside this selection" in s for s in said), said


def test_records_made_with_other_inputs_are_redone_not_reused(tmp_path, sweep):
    """Re-running into the same ``--out`` after a change: a record keeps a hash of what it ran on
    (code, scenario file, model files); records with other inputs, or from before records kept
    them, are redone with a notice, and the sweep reports the new ones (a new user's trial: an
    edited scenario file and a second ``make run`` after a change both showed old results)."""
    out, records = sweep
    lines = (out / "records.jsonl").read_text().splitlines()
    old = [json.loads(x) for x in lines[:4]]
    old[0]["inputs"] = "0" * 16  # made by other code
    del old[1]["inputs"]  # from before records kept their inputs
    (tmp_path / "records.jsonl").write_text("".join(json.dumps(r) + "\n" for r in old))
    said, seen = [], []
    again = run_sweep(["stack", "blind"], SCENARIOS, "0:2", tmp_path, workers=1, progress=False, trace="none",
                      on_record=seen.append, notice=said.append)
    key = lambda r: (r["policy"], r["scenario"], r["seed"])  # noqa: E731
    assert {key(r) for r in seen} == {key(r) for r in records} - {key(r) for r in old[2:4]}
    assert any("2 recorded with other code, scenario files or models" in s for s in said), said
    assert all(r["inputs"] == old[2]["inputs"] for r in again)

    # an edited scenario file: its episodes are redone, the others kept
    src = tmp_path / "mine.toml"
    src.write_text((Path(__file__).parents[2] / "scenarios" / "data" / "oncoming.toml").read_text())
    run_sweep(["blind"], [str(src)], "0:1", tmp_path, workers=1, progress=False, trace="none")
    seen.clear()
    run_sweep(["blind"], [str(src)], "0:1", tmp_path, workers=1, progress=False, trace="none", on_record=seen.append)
    assert seen == []  # the same file: resumed
    src.write_text(src.read_text() + "\n# edited\n")
    run_sweep(["blind"], [str(src)], "0:1", tmp_path, workers=1, progress=False, trace="none", on_record=seen.append)
    assert len(seen) == 1
