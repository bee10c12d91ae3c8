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
checks (goals in route and coverage >= 80 %, passes of the six actor scenarios >= 60 %, fewer
contacts than the blind baseline in every scenario, when a method is labelled ``blind``).
``--budget`` prints the pooled pass rate of each method at each training budget.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from harness.report import wilson
from harness.runner import load_records

GOAL_SCENARIOS = ("route", "coverage")
ACTOR_SCENARIOS = ("codirectional", "forward-braking", "lateral-crossing", "leader-agv", "oncoming",
                   "operator-following")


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
    """The records of each training seed's harness folder (errors are refused: they are not verdicts);
    a folder with several policies' records gives those of the policy ``label`` names (:func:`_of_policy`)."""
    out = []
    for f in folders:
        recs = load_records(f)
        if not recs:
            raise ValueError(f"{f}: no records (run evaluate.py --out {f} first)")
        recs = _of_policy(recs, label, f)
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
    """The issue's three checks for one method, each with its figure and 'met' or 'not met'."""
    def share(what: str, k: int, n: int, need: float) -> str:
        if not n:  # (no such episode was run: nothing to judge, not 0%)
            return f"{what} n/a (no episodes)"
        return f"{what} {k}/{n} = {100 * k / n:.0f}% (>= {100 * need:.0f}%: {'met' if k >= need * n else 'not met'})"

    out = []
    n = sum(rows[s]["n"] for s in GOAL_SCENARIOS if s in rows)
    g = sum(rows[s]["goal"] for s in GOAL_SCENARIOS if s in rows)
    out.append(share("goal in route and coverage", g, n, 0.8))
    n = sum(rows[s]["n"] for s in ACTOR_SCENARIOS if s in rows)
    p = sum(rows[s]["passed"] for s in ACTOR_SCENARIOS if s in rows)
    out.append(share("passes of the six actor scenarios", p, n, 0.6))
    if blind is not None:
        worse = [s for s in rows if s in blind
                 and rows[s]["contact"] / rows[s]["n"] >= blind[s]["contact"] / blind[s]["n"]
                 and rows[s]["contact"] > 0]
        out.append("contact rate below the blind baseline's in every scenario: "
                   + ("met" if not worse else f"not met ({', '.join(worse)})"))
    return out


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
            cells.append(f"{100 * k / n:.0f}% ({k}/{n}; seeds {seeds}); goals {goals}/{ng}")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _parse_method(spec: str) -> tuple[str, list[str]]:
    label, sep, folders = spec.partition("=")
    if not sep or not label.strip() or not folders.strip():
        raise ValueError(f"--method takes LABEL=FOLDER[,FOLDER...], got {spec!r}")
    return label.strip(), [f.strip() for f in folders.split(",") if f.strip()]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--method", action="append", default=[], help="LABEL=FOLDER[,FOLDER...]: one folder per seed")
    ap.add_argument("--budget", action="append", default=[],
                    help="LABEL=BUDGET:FOLDER,FOLDER;BUDGET:FOLDER,...: the method's seeds at each budget")
    args = ap.parse_args(argv)
    try:
        if args.method:
            methods = {}
            for spec in args.method:
                label, folders = _parse_method(spec)
                methods[label] = load_seeds(folders, label)
            print(method_table(methods))
        for spec in args.budget:
            label, _, rest = spec.partition("=")
            per = {}
            for part in rest.split(";"):
                b, _, folders = part.partition(":")
                per[b.strip()] = load_seeds([f for f in folders.split(",") if f.strip()], label.strip())
            print(budget_table({label.strip(): per}))
    except (ValueError, FileNotFoundError, KeyError) as e:
        print(f"baselines.report: error: {e}")
        return 2
    if not (args.method or args.budget):
        ap.error("give --method or --budget")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
