"""The sweep's process pool: workers end with their parent, however it dies; an interrupted sweep
leaves no trace without its record and resumes, saying what it found (issue 15, item 4)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from harness.runner import load_records, run_sweep

ROOT = Path(__file__).parents[2]


def _children(pid: int) -> list[int]:
    """Live (not zombie) processes whose parent is ``pid``, from /proc."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


SWEEP = """
import sys
from harness.runner import run_sweep
run_sweep(["stack"], "route", "0:4", sys.argv[1], workers=2, trace="all", progress=False)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_workers_die_with_a_killed_parent_and_the_sweep_resumes(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    parent = subprocess.Popen([sys.executable, "-c", SWEEP, str(out)], cwd=ROOT, env=env)
    rec = out / "records.jsonl"
    workers: list[int] = []
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and parent.poll() is None:
            workers = _children(parent.pid) or workers
            if rec.exists() and rec.read_text().strip() and len(workers) == 2:
                break
            time.sleep(0.05)
        assert parent.poll() is None, "the sweep ended before it could be killed"
        assert len(workers) == 2, workers
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        t0 = time.monotonic()
        while any(_alive(w) for w in workers) and time.monotonic() - t0 < 5.0:
            time.sleep(0.05)
        left = [w for w in workers if _alive(w)]
        assert not left, f"workers {left} outlived their killed parent by 5 s"
    finally:
        if parent.poll() is None:
            parent.kill()
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    # a trace exists only for a recorded episode; nothing half-written is left behind as final. A kill
    # between a record's write and its trace's rename leaves that trace as .tmp, which the resume puts
    # in place (checked below: every record's trace is there afterwards)
    done = load_records(out)
    assert 1 <= len(done) < 4
    traces = {p.name for p in (out / "traces").glob("*.json")}
    pending = {p.name[: -len(".tmp")] for p in (out / "traces").glob("*.json.tmp")}
    recorded = {Path(r["trace"]).name for r in done}
    assert traces <= recorded <= traces | pending
    # the resumed sweep says what it found and runs only the rest
    said, seen = [], []
    records = run_sweep(["stack"], "route", "0:4", out, workers=1, trace="all", progress=False,
                        notice=said.append, on_record=seen.append)
    assert len(records) == 4 and len(seen) == 4 - len(done)
    assert said and said[0].startswith(f"resuming {out / 'records.jsonl'}: {len(done)} of 4 episodes already recorded")
    assert not list((out / "traces").glob("*.tmp"))
    assert {Path(r["trace"]).name for r in records} == {p.name for p in (out / "traces").glob("*.json")}
    assert all(json.loads((out / r["trace"]).read_text()) for r in records)


def test_sigterm_ends_a_sweep_cleanly(tmp_path):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    parent = subprocess.Popen(
        [sys.executable, "evaluate.py", "--policy", "stack", "--scenario", "route", "--seeds", "0:4", "--workers", "2",
         "--out", str(out), "--quiet", "--no-figures"],
        cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True,
    )
    deadline = time.monotonic() + 300
    workers: list[int] = []
    while time.monotonic() < deadline and parent.poll() is None and len(workers) < 2:
        workers = _children(parent.pid)
        time.sleep(0.05)
    time.sleep(0.5)
    parent.send_signal(signal.SIGTERM)
    try:
        _, err = parent.communicate(timeout=30)
    finally:
        if parent.poll() is None:
            parent.kill()
    assert parent.returncode == 143, err  # 128 + SIGTERM, as train.py exits (130: Ctrl-C)
    assert "interrupted by SIGTERM" in err and "run the same command again to resume" in err
    assert "Traceback" not in err, err
    assert not [w for w in workers if _alive(w)]
