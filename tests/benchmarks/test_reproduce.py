"""benchmarks/reproduce.py: every claim row of the report has a verdict, a figure and its reasons.

One test runs the script with ``--quick`` into a temporary folder and reads the report it wrote;
another holds the committed ``docs/REPRODUCTION.md`` to the same structure (and to being a full
run, not a quick one). The verdict rules themselves are tested on numbers.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "reproduce.py"
SPEC = ROOT / "docs" / "SPEC.md"

#: every claim the issue names: Table 2's three rows, Fig 5's nodes and time, the section 2
#: summary, the abstract, Fig 10, each section 5 scenario, section 6 and Table 3's limits
EXPECTED = {
    "T2-length", "T2-turning", "T2-collisions", "F5-nodes", "F5-time", "S2-length", "S2-turning",
    "S2-collisions", "ABS-nodes", "ABS-efficiency", "F10-converge", "F10-offset", "F10-angle", "F10-rate",
    "F10-time", "S5-lateral-crossing-onset", "S5-lateral-crossing-slow", "S5-forward-braking-onset",
    "S5-forward-braking-stop", "S5-codirectional", "S5-oncoming-onset", "S5-oncoming-stop",
    "S5-operator-following", "S5-leader-agv", "S6-onset", "S6-margin", "S6-tracking", "T3-vmaxl",
    "T3-motor", "T3-length",
}
VERDICTS = ("reproduced", "reproduced under a stated reading", "not reproduced")
#: the rows with a figure measured on the procedural test split (section 5, section 6, Table 3)
PROCEDURAL = {k for k in EXPECTED if k.startswith(("S5-", "S6-", "T3-"))}


def _module():
    spec = importlib.util.spec_from_file_location("reproduce", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("reproduce", mod)  # dataclasses look their module up there
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.path.remove(str(SCRIPT.parent))
    return mod


def _claim_rows(text: str) -> list[list[str]]:
    """The cells of the claims table (split on unescaped pipes)."""
    body = text.split("## Claims", 1)[1].split("\n\n", 2)[1]
    rows = []
    for line in body.splitlines():
        if not line.startswith("| [") :
            continue
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        rows.append(cells)
    return rows


def check_report(report: Path) -> dict[str, str]:
    """Structure of a generated report; returns the verdict of each claim. Columns: #, source, claim,
    paper, ours on the paper's setting, ours over the breadth, ours on the procedural test split,
    verdict, figure."""
    text = report.read_text()
    rows = _claim_rows(text)
    assert rows, f"{report}: no claim rows"
    verdicts = {}
    spec_heads = [ln[3:].strip() for ln in SPEC.read_text().splitlines() if ln.startswith("## ")]
    mod = _module()
    anchors = {mod.slug(h) for h in spec_heads}
    for cells in rows:
        assert len(cells) == 9, f"a claim row with {len(cells)} cells: {cells}"
        key = re.match(r"\[([^\]]+)\]", cells[0]).group(1)
        verdict = cells[7].strip("*")
        assert verdict in VERDICTS, f"{key}: verdict {verdict!r}"
        fig = re.search(r"\]\(([^)]+\.png)\)", cells[8])
        assert fig, f"{key}: no figure link in {cells[8]!r}"
        png = report.parent / fig.group(1)
        assert png.is_file() and png.stat().st_size > 1000, f"{key}: figure {png} missing or empty"
        assert cells[3] and cells[4] and cells[5], f"{key}: a figure cell is empty"
        section = text.split(f"### {key}\n", 1)
        assert len(section) == 2, f"{key}: no 'why' section"
        why = section[1].split("\n### ", 1)[0]
        assert verdict in why, f"{key}: the 'why' section does not repeat the verdict"
        if key in PROCEDURAL:  # a measured figure on the split, and the split's own verdict in the 'why'
            assert re.search(r"\d", cells[6]) and "none" not in cells[6].split("(")[0], \
                f"{key}: no procedural figure in {cells[6]!r}"
            assert re.search(r"\(\d+ (layouts|episodes)", cells[6]), f"{key}: how many cases? {cells[6]!r}"
            split = re.search(r"On the procedural test split .*? gives: \*\*([^*]+)\*\*", why)
            assert split and split.group(1) in VERDICTS, f"{key}: no verdict for the procedural test split"
        else:
            assert cells[6] == "-", f"{key}: a procedural figure where the split has no counterpart: {cells[6]!r}"
        if verdict == VERDICTS[1]:
            assert "under the reading:" in why, f"{key}: a stated reading that is not stated"
        for anchor in re.findall(r"SPEC\.md#([\w-]+)", why):
            assert anchor in anchors, f"{key}: link to SPEC.md#{anchor}, no such heading"
        verdicts[key] = verdict
    assert set(verdicts) == EXPECTED, f"missing {EXPECTED - set(verdicts)}, unexpected {set(verdicts) - EXPECTED}"
    return verdicts


def test_verdict_rules():
    mod = _module()
    assert mod.ratio_holds(-62.4, -63.9)
    assert not mod.ratio_holds(-1.2, -4.1)  # a third of the paper's shortening is not it
    assert not mod.ratio_holds(+1.4, -6.3)  # wrong sign
    assert not mod.ratio_holds(-93.0, -25.8)  # far more than the paper's is a different figure
    assert mod.ratio_holds(-5.0, -6.3)
    assert not mod.ratio_holds(float("nan"), -6.3)
    assert mod.judge([("a", True), ("b", True)]) == (mod.REPRODUCED, "")
    assert mod.judge([("a", False), ("b", True)]) == (mod.READING, "b")
    assert mod.judge([("a", False), ("b", False)]) == (mod.NOT, "")
    with pytest.raises(ValueError, match="verdict"):
        mod.Claim("k", "s", "c", "p", "o", "b", "probably", "r", "f.png")


def test_quick_run_writes_every_claim_with_a_figure_and_a_verdict(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--workers", "1", "--out", str(tmp_path)],
                          cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    report = tmp_path / "REPRODUCTION.md"
    verdicts = check_report(report)
    text = report.read_text()
    assert "--quick" in text
    # the reasons carry measured figures, not only words
    assert re.search(r"### F5-time\n\n.*\n\n.*\d+(\.\d+)?%", text)
    assert len(set(verdicts.values())) >= 2  # the report is not one verdict stamped on every row


def test_committed_report_is_a_full_run_with_every_claim():
    report = ROOT / "docs" / "REPRODUCTION.md"
    verdicts = check_report(report)
    text = report.read_text()
    assert "**--quick**" not in text, "docs/REPRODUCTION.md was generated with --quick"
    n_layouts = len(_module().gp.LAYOUTS)
    assert f"routes on {n_layouts} layouts" in text, f"not a full run over the {n_layouts} benchmark layouts"
    assert "test layouts 0-9" in text, "the procedural column is not the full run's (test layouts 0-9)"
    assert len(verdicts) == len(EXPECTED)
