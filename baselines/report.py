"""Learned policies judged fairly: every training seed, pooled and per seed (issue 16).

    python -m baselines.report --method "PPO 2M=out_s0,out_s1,out_s2" --method "blind=out_blind"
    python -m baselines.report --budget "PPO=250k:out_s0_250k,out_s1_250k;2M:out_s0_2M,out_s1_2M"

Each ``--method`` is a label and the harness output folders (``evaluate.py --out``) of its training
seeds, one folder per seed (a baseline without training seeds: one folder). Where a folder holds the
records of several policies (``evaluate.py --policy stack,blind``), the label picks the policy's:
``--method stack=out --method blind=out`` (the policy as recorded, or its name where one has it);
a label naming none of them is an error. The table gives, per
scenario, the pass rate pooled over every seed's episodes with its Wilson 95% interval, each seed's
passes, contacts, and for ``route`` and ``coverage`` the goals reached; then the issue's three
checks (goals in route and coverage >= 80 %, passes of the six actor scenarios >= 60 %, a contact
rate no higher than the blind baseline's in any scenario and below it wherever the method has
contacts, when a method is labelled ``blind``), each saying which of its scenarios were not run.
``--budget`` prints the pooled pass rate of each method at each training budget.

One record counts per episode (policy, scenario, seed): the one a sweep reports
(:func:`harness.runner._latest`: the last completed). A sweep re-run after a change appends the
redone episodes and keeps the old lines, and two sweeps into one folder write an episode twice;
how many older records were set aside is said on stderr, and so is a scenario whose counted
records were made with different inputs (code, scenario file or model: some seeds redone, others
not). The records are not filtered by today's code: a report reads folders measured on older commits.
They are read as evaluate.py reads them (:func:`harness.runner.read_records`): a line cut by a kill
is skipped and said; a damaged record (a field the tables read of the wrong kind, or no verdict) is
refused, naming its line and fields: neither counts it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from harness.report import wilson
from harness.runner import _latest, read_records

GOAL_SCENARIOS = ("route", "coverage")
ACTOR_SCENARIOS = ("codirectional", "forward-braking", "lateral-crossing", "leader-agv", "oncoming",
                   "operator-following")
BUDGET_FORM = "LABEL=BUDGET:FOLDER[,FOLDER...][;BUDGET:FOLDER...]"


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _read(folder: str | Path) -> list[dict[str, Any]]:
    """The records of ``folder`` as :func:`harness.runner.read_records` reads them for evaluate.py:
    a cut line (a kill) is skipped and said, as the sweep skips it; a damaged record (a field the
    tables read of the wrong kind, no verdict: :func:`harness.runner.record_problems`) is counted
    by neither, and refused here naming its line and fields (a trial: ``"passed": "maybe"`` counted
    as a pass)."""
    recs, cut, damaged = read_records(folder)
    if damaged:
        n, _, problems = damaged[0]
        more = f" (and {len(damaged) - 1} more such line(s))" if len(damaged) > 1 else ""
        raise ValueError(
            f"{folder}: line {n} of records.jsonl is not a harness record ({'; '.join(problems)}){more}: fix or "
            f"delete the line (evaluate.py --out {folder} skips it too, and redoes an episode it leaves unrecorded)"
        )
    if cut:
        lines = ", ".join(map(str, cut[:5])) + (", ..." if len(cut) > 5 else "")
        _say(f"{folder}: {len(cut)} cut line(s) of records.jsonl skipped (line{'s' if len(cut) > 1 else ''} {lines}): "
             f"not counted; evaluate.py --out {folder} runs their episodes again")
    return recs


def _latest_only(recs: list[dict[str, Any]], where: str) -> list[dict[str, Any]]:
    """One record per episode (policy, scenario, seed), the one a sweep reports (:func:`_latest`),
    saying how many older records of the same episodes ``where`` (the folder) were set aside."""
    kept = _latest(recs, list(dict.fromkeys((r["policy"], r["scenario"], r["seed"]) for r in recs)))
    n = len(recs) - len(kept)
    if n:
        _say(f"{where}: {n} older record{'s' if n > 1 else ''} of the same episodes set aside "
             "(the last record of each episode counts)")
    return kept


def _say_mixed_inputs(recs: Sequence[Mapping[str, Any]], folder: str | Path) -> None:
    """One line per (policy, scenario) whose counted records carry several ``inputs`` (some seeds
    redone after a code, scenario file or model change, others not): said, not refused."""
    versions: dict[tuple[str, str], dict[Any, int]] = {}
    for r in recs:
        per = versions.setdefault((str(r["policy"]), str(r["scenario"])), {})
        per[r.get("inputs")] = per.get(r.get("inputs"), 0) + 1
    for (policy, scenario), per in versions.items():
        if len(per) > 1:
            seeds = " + ".join(str(n) for n in per.values())
            _say(f"{folder}: {scenario} ({policy}) counts records of {len(per)} input versions ({seeds} seeds): "
                 "some seeds were redone after a code, scenario file or model change and others not")


def _of_policy(recs: list[dict[str, Any]], label: str | None, folder: str | Path) -> list[dict[str, Any]]:
    """The records of the one policy ``label`` names where ``folder`` holds several (``evaluate.py
    --policy stack,blind``): the policy spelled as recorded (``stack:mpc``, ``ppo:m.zip``), or its
    name (``stack``, ``ppo``) where one policy has it; ``ValueError`` asking which otherwise."""
    policies = sorted({str(r["policy"]) for r in recs})
    if len(policies) <= 1:
        return recs
    chosen = [p for p in policies if p == label] or [p for p in policies if p.partition(":")[0] == label]
    if len(chosen) != 1:
        which = "matches several of them" if chosen else "names none of them"
        raise ValueError(
            f"{folder} holds the records of {len(policies)} policies ({', '.join(policies)}) and the method "
            f"label {label!r} {which}: label the method with the one it is (e.g. --method {policies[0]}={folder})"
        )
    return [r for r in recs if r["policy"] == chosen[0]]


def load_seeds(folders: Sequence[str | Path], label: str | None = None) -> list[list[dict[str, Any]]]:
    """The records of each training seed's harness folder, one per episode (:func:`_latest_only`;
    errors are refused: they are not verdicts); a folder with several policies' records gives those
    of the policy ``label`` names (:func:`_of_policy`)."""
    out = []
    for f in folders:
        recs = _read(f)
        if not recs:
            raise ValueError(f"{f}: no records (run evaluate.py --out {f} first)")
        several = len({str(r["policy"]) for r in recs}) > 1
        recs = _of_policy(recs, label, f)
        recs = _latest_only(recs, f"{f} ({recs[0]['policy']})" if several else str(f))
        _say_mixed_inputs(recs, f)
        bad = [r for r in recs if "error" in r]
        if bad:
            raise ValueError(f"{f}: {len(bad)} episode(s) ended in an error, e.g. {bad[0]['error']!r}")
        out.append(recs)
    return out


def _scenario(r: Mapping[str, Any]) -> str:
    return str(r.get("template") or r["scenario"])


def summarise(seeds: Sequence[Sequence[Mapping[str, Any]]]) -> dict[str, dict[str, Any]]:
    """Per scenario: episodes, passes, contacts and goals pooled, and passes per seed."""
    rows: dict[str, dict[str, Any]] = {}
    for i, recs in enumerate(seeds):
        for r in recs:
            row = rows.setdefault(_scenario(r), {"n": 0, "passed": 0, "contact": 0, "goal": 0,
                                                 "per_seed": [[0, 0] for _ in seeds]})
            row["n"] += 1
            row["passed"] += bool(r["passed"])
            row["contact"] += bool(r.get("contact"))
            row["goal"] += bool(r.get("success"))
            row["per_seed"][i][0] += bool(r["passed"])
            row["per_seed"][i][1] += 1
    return dict(sorted(rows.items()))


def _cell(row: Mapping[str, Any] | None, goals: bool) -> str:
    if row is None:
        return "-"
    lo, hi = wilson(row["passed"], row["n"])
    seeds = " / ".join(f"{k}" for k, _ in row["per_seed"])
    text = (f"{100 * row['passed'] / row['n']:.0f}% ({row['passed']}/{row['n']}, {100 * lo:.0f}-{100 * hi:.0f}%); "
            f"seeds {seeds}; {row['contact']} contact")
    if goals:
        text += f"; goal {row['goal']}/{row['n']}"
    return text


def checks(rows: Mapping[str, Mapping[str, Any]], blind: Mapping[str, Mapping[str, Any]] | None) -> list[str]:
    """The issue's three checks for one method, each with its figure and 'met' or 'not met'; a check
    of which some scenarios were not run says which, and that it judges the others only."""
    out = [_share(rows, GOAL_SCENARIOS, "goal", "goal in route and coverage", "goal in route and coverage present",
                  0.8),
           _share(rows, ACTOR_SCENARIOS, "passed", "passes of the six actor scenarios",
                  "passes of the actor scenarios present", 0.6)]
    if blind is not None:
        out.append(_contacts(rows, blind))
    return out


def _share(rows: Mapping[str, Mapping[str, Any]], scenarios: Sequence[str], key: str, whole: str, part: str,
           need: float) -> str:
    """``key`` pooled over ``scenarios`` against the share ``need``, worded as the whole check where
    every one of them was run, else as one over those present, naming the missing ones."""
    present = [s for s in scenarios if s in rows]
    if not present:  # (no such episode was run: nothing to judge, not 0%)
        return f"{whole} n/a (no episodes)"
    k, n = sum(rows[s][key] for s in present), sum(rows[s]["n"] for s in present)
    verdict = "met" if k >= need * n else "not met"
    what = whole
    if len(present) < len(scenarios):
        missing = ", ".join(s for s in scenarios if s not in rows)
        what, verdict = f"{part} ({len(present)} of {len(scenarios)}; missing: {missing})", f"{verdict} on these"
    return f"{what} {k}/{n} = {100 * k / n:.0f}% (>= {100 * need:.0f}%: {verdict})"


def _contacts(rows: Mapping[str, Mapping[str, Any]], blind: Mapping[str, Mapping[str, Any]]) -> str:
    """Against the blind baseline, per scenario both ran: a contact rate no higher than the baseline's, and
    below it wherever the method has contacts (both at 0: met, and said as such); the scenarios
    the blind baseline has no records of are named, not judged."""
    what = "contact rate no higher than the blind baseline's in any scenario, and below it wherever it has contacts"
    common = [s for s in rows if s in blind]
    if not common:
        return f"{what}: n/a (no blind records of its scenarios)"
    worse = [s for s in common if rows[s]["contact"] > 0
             and rows[s]["contact"] / rows[s]["n"] >= blind[s]["contact"] / blind[s]["n"]]
    unjudged = [s for s in rows if s not in blind]
    notes = [", ".join(worse)] if worse else []
    notes += [f"no blind records to compare: {', '.join(unjudged)}"] if unjudged else []
    return f"{what}: {'not met' if worse else 'met'}" + (f" ({'; '.join(notes)})" if notes else "")


def method_table(methods: Mapping[str, Sequence[Sequence[Mapping[str, Any]]]]) -> str:
    """The markdown table of every method (columns) per scenario (rows), then each method's checks."""
    summ = {m: summarise(s) for m, s in methods.items()}
    scen = sorted({s for rows in summ.values() for s in rows})
    lines = ["| scenario | " + " | ".join(methods) + " |", "|---|" + "---|" * len(methods)]
    for s in scen:
        lines.append(f"| {s} | " + " | ".join(_cell(summ[m].get(s), s in GOAL_SCENARIOS) for m in methods) + " |")
    tot = []
    for m in methods:
        rows = summ[m].values()
        k, n = sum(r["passed"] for r in rows), sum(r["n"] for r in rows)
        lo, hi = wilson(k, n)
        per = [sum(r["per_seed"][i][0] for r in rows) for i in range(len(methods[m]))]
        seeds = " / ".join(map(str, per))
        tot.append(f"**{100 * k / n:.0f}%** ({k}/{n}, {100 * lo:.0f}-{100 * hi:.0f}%); seeds {seeds}")
    lines.append("| **all** | " + " | ".join(tot) + " |")
    blind = summ.get("blind")
    notes = [f"- {m}: " + "; ".join(checks(summ[m], None if m == "blind" else blind)) for m in methods if m != "blind"]
    return "\n".join(lines) + "\n\n" + "\n".join(notes) + "\n"


def budget_table(budgets: Mapping[str, Mapping[str, Sequence[Sequence[Mapping[str, Any]]]]]) -> str:
    """Pooled passes (and per seed) of each method at each budget: does it still improve?"""
    labels = list(dict.fromkeys(b for per in budgets.values() for b in per))
    lines = ["| method | " + " | ".join(labels) + " |", "|---|" + "---|" * len(labels)]
    for m, per in budgets.items():
        cells = []
        for b in labels:
            if b not in per:
                cells.append("-")
                continue
            rows = summarise(per[b]).values()
            k, n = sum(r["passed"] for r in rows), sum(r["n"] for r in rows)
            goals = sum(r["goal"] for s, r in summarise(per[b]).items() if s in GOAL_SCENARIOS)
            ng = sum(r["n"] for s, r in summarise(per[b]).items() if s in GOAL_SCENARIOS)
            seeds = " / ".join(str(sum(r["per_seed"][i][0] for r in rows)) for i in range(len(per[b])))
            cells.append(f"{100 * k / n:.0f}% ({k}/{n}; seeds {seeds}); "
                         + (f"goals {goals}/{ng}" if ng else "goals n/a (no route or coverage episodes)"))
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _folders(text: str) -> list[str]:
    return [f.strip() for f in text.split(",") if f.strip()]


def _parse_method(spec: str) -> tuple[str, list[str]]:
    label, sep, folders = spec.partition("=")
    if not sep or not label.strip() or not _folders(folders):
        raise ValueError(f"--method takes LABEL=FOLDER[,FOLDER...], got {spec!r}")
    return label.strip(), _folders(folders)


def _parse_budget(spec: str) -> tuple[str, dict[str, list[str]]]:
    """``LABEL=BUDGET:FOLDER[,FOLDER...][;BUDGET:FOLDER...]``: the method's label and its folders at
    each budget; ``ValueError`` giving the form and what was given where a part is missing or empty
    or a budget comes twice."""
    def refuse(why: str) -> ValueError:
        return ValueError(f"--budget takes {BUDGET_FORM} ({why}), got {spec!r}")

    label, sep, rest = spec.partition("=")
    if not sep:
        raise refuse("no '='")
    if not label.strip():
        raise refuse("no method label before '='")
    per: dict[str, list[str]] = {}
    for part in rest.split(";"):
        budget, sep, folders = part.partition(":")
        if not sep or not budget.strip():
            raise refuse(f"{part.strip()!r} is not BUDGET:FOLDER" if part.strip() else "an empty budget")
        if not _folders(folders):
            raise refuse(f"budget {budget.strip()!r} has no folder")
        if budget.strip() in per:
            raise refuse(f"budget {budget.strip()!r} comes twice")
        per[budget.strip()] = _folders(folders)
    return label.strip(), per


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", action="append", default=[], help="LABEL=FOLDER[,FOLDER...]: one folder per seed")
    ap.add_argument("--budget", action="append", default=[],
                    help="LABEL=BUDGET:FOLDER,FOLDER;BUDGET:FOLDER,...: the method's seeds at each budget")
    args = ap.parse_args(argv)
    try:
        specs = [_parse_method(spec) for spec in args.method]  # every spec checked before any folder is read
        budgets = [_parse_budget(spec) for spec in args.budget]
        for what, labels in (("--method", [lb for lb, _ in specs]), ("--budget", [lb for lb, _ in budgets])):
            twice = sorted({lb for lb in labels if labels.count(lb) > 1})
            if twice:
                raise ValueError(f"{what} label {twice[0]!r} is given twice: give each method one {what} "
                                 "(its folders separated by commas)")
        if specs:
            print(method_table({label: load_seeds(folders, label) for label, folders in specs}))
        for label, per in budgets:
            print(budget_table({label: {b: load_seeds(f, label) for b, f in per.items()}}))
    except (ValueError, OSError, KeyError) as e:
        print(f"baselines.report: error: {e}", file=sys.stderr)
        return 2
    if not (args.method or args.budget):
        ap.error("give --method or --budget")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
