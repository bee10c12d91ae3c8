"""The Ray backend: the same records as the local backend, resume after a killed driver, a head
started with ``ray start``, worker deaths as error records, training runs as Ray tasks.

Every Ray process here is on 127.0.0.1 with 2 CPUs, and is stopped at the end even on failure, and
with the test process if that is killed: one head (``ray start --head --block`` through
:func:`harness.backends.start_head`, module scope) serves the default tests; evaluate.py's own
local instance (no ``--address``), Ray Tune, and the SIGKILL of a process that started a local
instance or a head are tested in the slow run (each a Ray start of its own). Slow parts are kept
small (a few episodes).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from harness import backends

for _k, _v in backends.ray_env().items():  # before Ray is imported: loopback only, no usage statistics
    os.environ[_k] = _v
os.environ.pop("RAY_ADDRESS", None)
ray = pytest.importorskip("ray")

from harness.report import aggregate  # noqa: E402
from harness.runner import Job, _worker, load_records, run_sweep  # noqa: E402

pytestmark = pytest.mark.xdist_group("ray")  # one worker runs them all: one head at a time on 2 cores

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
MODEL = ROOT / "baselines" / "models" / "ppo_mix_seed0.zip"


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_ADDRESS")}
    env.update(backends.ray_env(), PYTHONPATH=str(ROOT))
    return env


def _free_port(preferred: int) -> int:
    for port in (preferred, 0):
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return s.getsockname()[1]
    raise RuntimeError("no free port")


def _outcome(rec: dict) -> dict:
    """A record less its timings (wall time, ms per step): what must not depend on the backend."""
    return {k: v for k, v in rec.items() if k != "wall_s" and "_ms_" not in k}


def _trace_outcome(path: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if not k.endswith("_ms")} for row in json.loads(path.read_text())]


#: the longest a test's head may live (the watchdog of :func:`backends.start_head` then ends it)
HEAD_MAX_S = 3600.0


@pytest.fixture(scope="module")
def head():
    """``ray start --head --port 6390 --num-cpus 2 --node-ip-address 127.0.0.1`` (another port if
    6390 is taken), blocking in its own session; stopped at the end of the module, and with this
    process if it is killed (:func:`backends.start_head`), after an hour at most. On a
    busy machine Ray's raylet can miss its hard-coded 30 s registration deadline: three tries, then
    the tests that need the head are skipped with that reason (any other start failure fails)."""
    port = _free_port(6390)
    tmp = tempfile.mkdtemp(prefix="gsray")  # short: Ray's unix sockets live under it
    proc = None
    try:
        for attempt in range(3):
            try:
                proc = backends.start_head(port, 2, tmp, max_s=HEAD_MAX_S)  # dies with this process
                break
            except RuntimeError as e:
                if attempt == 2:
                    if "timed out during startup" in str(e):  # the machine, not the code: say so, do not fail
                        pytest.skip(f"Ray's raylet missed its 30 s start deadline 3 times (machine overloaded): {e}")
                    raise
        yield f"127.0.0.1:{port}"
    finally:
        if proc is not None:
            backends.stop_head(proc)
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A scenario file and a model file outside the package (they must travel to the workers as data)."""
    d = tmp_path_factory.mktemp("inputs")
    shutil.copy(ROOT / "scenarios" / "data" / "lateral-crossing.toml", d / "my-crossing.toml")
    shutil.copy(MODEL, d / "m.zip")
    shutil.copy(MODEL.with_suffix(".obs_norm.json"), d / "m.obs_norm.json")
    if MODEL.with_suffix(".env.json").is_file():  # the env options it acts with (speed actions, blocks)
        shutil.copy(MODEL.with_suffix(".env.json"), d / "m.env.json")
    return {
        "policies": ["stack", "blind", f"ppo:{d / 'm.zip'}"],
        "scenarios": ["oncoming", str(d / "my-crossing.toml")],
    }


@pytest.fixture(scope="module")
def reference(tmp_path_factory, inputs):
    """The local backend (in this process) on the sweep the Ray runs repeat."""
    out = tmp_path_factory.mktemp("local")
    recs = run_sweep(inputs["policies"], inputs["scenarios"], "0:1", out, workers=1, progress=False)
    assert not [r for r in recs if "error" in r], [r.get("traceback") for r in recs]
    return out, recs


def _evaluate(*args: str, timeout: float = 420) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PY, "evaluate.py", "--quiet", "--no-figures", *args],
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_a_fresh_machine_gets_a_ray_token_before_its_head_starts(tmp_path):
    # on a machine without ~/.ray/auth_token `ray start --head` failed with AuthenticationError
    # (ray.init() makes a token for a new local instance, `ray start` does not)
    env = {**os.environ, **backends.ray_env(), "HOME": str(tmp_path)}
    env.pop("RAY_AUTH_TOKEN", None)
    env.pop("RAY_AUTH_TOKEN_PATH", None)
    cli = str(Path(sys.executable).with_name("ray"))
    backends.ensure_auth_token(cli, env)
    token = (tmp_path / ".ray" / "auth_token").read_text()
    assert len(token) >= 32
    backends.ensure_auth_token(cli, env)  # an existing token is kept
    assert (tmp_path / ".ray" / "auth_token").read_text() == token


def test_shipped_files_run_from_their_copy_when_the_original_is_gone(tmp_path, inputs):
    """What a worker on another machine sees: the data, not the driver's path."""
    scen = tmp_path / "sub" / "mine.toml"
    scen.parent.mkdir()
    shutil.copy(ROOT / "scenarios" / "data" / "oncoming.toml", scen)
    model = tmp_path / "sub" / "m.zip"
    shutil.copy(MODEL, model)
    shutil.copy(MODEL.with_suffix(".obs_norm.json"), model.with_suffix(".obs_norm.json"))
    sides = [model.with_suffix(".obs_norm.json")]
    if MODEL.with_suffix(".env.json").is_file():  # the env options it was trained with (speed actions, blocks)
        shutil.copy(MODEL.with_suffix(".env.json"), model.with_suffix(".env.json"))
        sides.append(model.with_suffix(".env.json"))
    from baselines.sb3_policy import model_files

    assert model_files(model) == [str(model), *map(str, sides)]
    shipped = backends.read_files([str(scen), *model_files(model)])
    expected, _ = _worker(Job(f"ppo:{model}", str(scen), 0))
    shutil.rmtree(scen.parent)
    try:
        backends._materialise(shipped)
        assert backends.local_path(str(scen)) != str(scen) and Path(backends.local_path(str(scen))).is_file()
        got, _ = _worker(Job(f"ppo:{model}", str(scen), 0))
    finally:
        backends._LOCAL_FILES.clear()
    assert "error" not in got, got.get("traceback")
    assert (got["policy"], got["scenario"]) == (f"ppo:{model}", str(scen))  # named as the driver named it
    assert _outcome(got) == _outcome(expected)


def test_ray_sweep_gives_the_local_records_tables_and_traces(tmp_path, reference, inputs, head):
    """evaluate.py --backend ray --address HEAD: the records, tables and traces of the local backend."""
    ref_out, ref = reference
    out = tmp_path / "ray"
    policies, scens = ",".join(inputs["policies"]), ",".join(inputs["scenarios"])
    p = _evaluate(
        "--backend",
        "ray",
        "--address",
        head,
        "--policy",
        policies,
        "--scenario",
        scens,
        "--seeds",
        "0:1",
        "--out",
        str(out),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    got = load_records(out)
    key = lambda r: (r["policy"], r["scenario"], r["seed"])  # noqa: E731
    assert sorted(map(key, got)) == sorted(map(key, ref))
    by = {key(r): _outcome(r) for r in got}
    for r in ref:
        assert by[key(r)] == _outcome(r), key(r)
    drop = lambda rows: [{k: v for k, v in row.items() if "_ms_" not in k} for row in rows]  # noqa: E731
    assert drop(aggregate(got)) == drop(aggregate(ref))
    ref_traces = sorted(p.name for p in (ref_out / "traces").glob("*.json"))
    assert sorted(p.name for p in (out / "traces").glob("*.json")) == ref_traces and ref_traces
    for name in ref_traces:
        assert _trace_outcome(out / "traces" / name) == _trace_outcome(ref_out / "traces" / name), name


@pytest.mark.slow  # a second Ray start: on a busy machine Ray's raylet can miss its 30 s deadline
def test_without_address_a_local_instance_runs_the_sweep(tmp_path, reference):
    """evaluate.py --backend ray with no --address: its own local Ray instance (2 CPUs, 127.0.0.1)."""
    out = tmp_path / "local-ray"
    p = _evaluate("--backend", "ray", "--workers", "2", "--policy", "blind", "--scenario", "oncoming", "--seeds", "0:1",
                  "--out", str(out))  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    (got,) = load_records(out)
    ref = next(r for r in reference[1] if r["policy"] == "blind" and r["scenario"] == "oncoming")
    assert _outcome(got) == _outcome(ref)


def test_killed_driver_on_a_cluster_resumes_exactly(tmp_path, head, reference):
    """A head from ``ray start``; the driver is SIGKILLed mid-sweep, re-run, nothing lost or twice."""
    out = tmp_path / "kill"
    args = [
        "--backend",
        "ray",
        "--address",
        head,
        "--policy",
        "blind",
        "--scenario",
        "oncoming",
        "--seeds",
        "0:10",
        "--trace",
        "all",
        "--out",
        str(out),
    ]
    driver = subprocess.Popen(
        [PY, "evaluate.py", "--quiet", "--no-figures", *args],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 300
        rec = out / "records.jsonl"
        while not (rec.exists() and rec.read_text().count("\n") >= 1):
            assert driver.poll() is None, driver.stderr.read()[-3000:]
            assert time.monotonic() < deadline, "no record within 300 s"
            time.sleep(0.05)
    finally:
        try:
            os.killpg(driver.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        driver.wait(30)
    first = load_records(out)
    assert 1 <= len(first) < 10, "the sweep finished before the kill: nothing was tested"
    p = _evaluate(*args)
    assert p.returncode == 0, p.stderr[-3000:]
    recs = load_records(out)
    keys = [(r["policy"], r["scenario"], r["seed"]) for r in recs]
    assert sorted(keys) == [("blind", "oncoming", s) for s in range(10)]  # every episode once
    assert not [r for r in recs if "error" in r]
    assert len(list((out / "traces").glob("*.json"))) == 10
    blind0 = next(r for r in reference[1] if r["policy"] == "blind" and r["scenario"] == "oncoming")
    assert _outcome(next(r for r in recs if r["seed"] == 0)) == _outcome(blind0)


def test_a_task_whose_worker_keeps_dying_becomes_an_error_record(tmp_path, head):
    attempts = tmp_path / "attempts"

    def flaky(x):  # defined here: Ray ships it by value
        if x == 2:
            with open(attempts, "a") as f:
                f.write("x\n")
            os._exit(3)
        return x * 10

    b = backends.RayBackend(address=head, retries=1)
    try:
        got = list(b.run(flaky, [1, 2, 3], lambda item, msg: ("failed", item, msg)))
    finally:
        b.close()
    assert sorted(g for g in got if isinstance(g, int)) == [10, 30]
    failed = [g for g in got if isinstance(g, tuple)]
    assert len(failed) == 1 and failed[0][1] == 2 and "after 1 retries" in failed[0][2]
    assert attempts.read_text().count("x") == 2  # the first run and one retry, no more


def test_train_two_seeds_as_ray_tasks_writes_two_run_folders(tmp_path, head):
    p = subprocess.run(
        [
            PY,
            "train.py",
            "--backend",
            "ray",
            "--address",
            head,
            "--seeds",
            "0:2",
            "--n-timesteps",
            "4000",
            "--n-envs",  # one env per run, in the task's process: the two runs share the 2 CPUs
            "1",
            "--vec-env",
            "dummy",
            "--runs-dir",
            str(tmp_path),
            "--no-progress-bar",
            "--verbose",
            "0",
        ],
        cwd=ROOT,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=540,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    runs = sorted(d for d in tmp_path.iterdir() if d.is_dir())
    assert len(runs) == 2, [d.name for d in runs]
    for seed, d in zip((0, 1), runs, strict=True):
        assert d.name.startswith(f"mix__ppo__{seed}__")
        rec = json.loads((d / "train_record.json").read_text())
        assert rec["seed"] == seed and rec["timesteps"] >= 4000
        assert (d / "final_model.zip").is_file() and list((d / "monitor").rglob("*.csv"))


@pytest.mark.slow  # Ray Tune's own start-up: minutes on a busy 2-core machine
def test_tune_writes_the_best_trial_as_a_yaml_train_py_reads(tmp_path, head):
    from baselines.ray_training import load_search_space
    from baselines.training import load_hyperparams

    space = tmp_path / "space.yaml"
    space.write_text(
        "default:\n  learning_rate: {loguniform: [1.0e-4, 1.0e-3]}\n  n_steps: {choice: [128, 256]}\n"
        "  gamma: {uniform: [0.95, 0.99]}\nmix:\n  learning_rate: {loguniform: [1.0e-4, 1.0e-3]}\n"
        "  n_steps: {choice: [128, 256]}\n  gamma: {uniform: [0.95, 0.99]}\n"
    )
    load_search_space("ppo", "mix", space)
    p = subprocess.run(
        [PY, "train.py", "--backend", "ray", "--address", head, "--tune", "2", "--search-space", str(space),
         "--n-timesteps", "512", "--eval-every", "256", "--n-eval-episodes", "1", "--n-envs", "1",
         "--vec-env", "dummy", "--set", "batch_size=64", "--runs-dir", str(tmp_path / "runs"), "--verbose", "0"],
        cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=540,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    (tune_dir,) = (tmp_path / "runs").glob("tune__mix__ppo__*")
    best = load_hyperparams("ppo", "mix", tune_dir / "best_hyperparams.yaml")
    assert 1e-4 <= best["learning_rate"] <= 1e-3 and best["n_steps"] in (128, 256) and 0.95 <= best["gamma"] <= 0.99
    assert best["n_envs"] == 1 and best["batch_size"] == 64  # what the search ran with
    rows = (tune_dir / "trials.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[0].startswith("trial,mean_reward,timesteps")
    assert len(list((tune_dir / "trials").glob("trial_*/final_model.zip"))) >= 1  # a trial ASHA kept ran to its end


@pytest.mark.parametrize(
    "entry, match",
    [
        ("lr: {lognormal: [1, 2]}", "unknown distribution 'lognormal'"),
        ("lr: {loguniform: [0.0, 1.0]}", "0 < low < high"),
        ("lr: {uniform: [1.0]}", "uniform takes 2 arguments"),
        ("lr: {choice: []}", "choice takes a non-empty list"),
        ("lr: 0.1", "expected one of"),
    ],
)
def test_a_bad_search_space_is_refused_by_name(tmp_path, entry, match):
    from baselines.ray_training import load_search_space

    f = tmp_path / "s.yaml"
    f.write_text(f"default:\n  {entry}\n")
    with pytest.raises(ValueError, match=match):
        load_search_space("ppo", "mix", f)


# ---------------------------------------------------------------------------------------- dies with its parent
_CHILD = """
import json, os, sys, time
sys.path.insert(0, {root!r})
from harness import backends
{start}
tree = backends._tree({{p: backends._start_time(p) for p in backends._children()}})
print(json.dumps({{"tree": tree, "session": session}}), flush=True)
parent = {parent}
while os.getppid() == parent:  # until killed; on its own if the test process dies first
    time.sleep(0.5)
"""

_LOCAL = """ray = backends.init_ray(workers=2)
ray.get([ray.remote(lambda: os.getpid()).remote() for _ in range(2)])  # Ray's worker processes exist
session = ray._private.worker._global_node.get_session_dir_path()"""

_HEAD = """head = backends.start_head({port}, 2, {tmp!r})
session = {tmp!r}"""

_FAKE = """import subprocess
p = subprocess.Popen(["sh", "-c", "sleep 300 & sleep 300 & wait"], stdout=subprocess.DEVNULL)  # sh, 2 sleeps
time.sleep(1)
backends._WATCHDOGS.append(backends.watch({p.pid}))
time.sleep(1)  # the watchdog has recorded the tree
session = None"""


def _cmdlines_with(text: str) -> list[str]:
    out = []
    for d in Path("/proc").glob("[0-9]*"):
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmd:
            out.append(f"{d.name}: {cmd[:200]}")
    return out


def _kill_and_wait(start: str, within_s: float) -> tuple[dict[int, int], float]:
    """Run a child that starts processes (``start``) and prints them; SIGKILL it once they are up;
    wait until every process it had started (pid and start time) has ended and no process names
    its Ray session folder; returns them and how long they took to end after the kill."""
    child = subprocess.Popen(
        [PY, "-c", _CHILD.format(root=str(ROOT), start=start, parent=os.getpid())],
        cwd=ROOT,
        env=_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    timer = threading.Timer(300, child.kill)  # a start that hangs fails the test, it does not hang it
    timer.start()
    try:
        line = child.stdout.readline()  # the child has started what it starts, or has failed
        assert line, child.stderr.read()[-3000:]
        info = json.loads(line)
    finally:
        timer.cancel()
        child.kill()  # SIGKILL: no atexit, no finally, no Ray shutdown hook in the child
        child.wait(30)
        killed = time.monotonic()
    tree = {int(pid): t for pid, t in info["tree"].items()}
    assert tree, "the child started nothing: nothing was tested"
    while True:
        left = {pid: t for pid, t in tree.items() if backends._start_time(pid) == t}
        named = _cmdlines_with(info["session"]) if info["session"] else []
        if not left and not named:
            return tree, time.monotonic() - killed
        if time.monotonic() - killed > within_s:
            backends._signal(left, signal.SIGKILL)  # leave nothing behind, then fail
            pytest.fail(f"{len(left)} of {len(tree)} processes alive {within_s:.0f} s after the kill: {left}; {named}")
        time.sleep(0.5)


def test_the_watchdog_ends_what_a_killed_process_started():
    """No Ray: a process starts a small tree of processes under a watchdog and is SIGKILLed."""
    tree, took = _kill_and_wait(_FAKE, within_s=30)
    assert len(tree) >= 4  # sh, two sleeps, the watchdog
    assert took < 10


@pytest.mark.slow  # a Ray start of its own
def test_a_killed_driver_takes_its_local_ray_instance_with_it():
    """What ``evaluate.py --backend ray`` (no --address) starts: ``ray.init`` in the driver, its GCS,
    raylet, agents and workers; the driver is SIGKILLed; every one of them ends within 30 s (the
    watchdog's work: Ray's own checks leave its agents running for 50 to 80 s on this machine)."""
    tree, _ = _kill_and_wait(_LOCAL, within_s=30)
    assert len(tree) >= 8, tree  # gcs_server, raylet, monitors, two agents, two workers, the watchdog


@pytest.mark.slow  # a Ray start of its own
def test_a_killed_parent_takes_its_ray_start_head_with_it():
    """What the tests' head fixture starts: ``ray start --head --block``; its parent is SIGKILLed."""
    tmp = tempfile.mkdtemp(prefix="gsk")  # short: Ray's unix sockets live under it
    try:
        tree, _ = _kill_and_wait(_HEAD.format(port=_free_port(6391), tmp=tmp), within_s=30)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    assert len(tree) >= 6, tree  # ray start, gcs_server, raylet, agents, the watchdog


def test_an_address_where_nothing_listens_is_refused_within_seconds(tmp_path):
    """A trial: ``--backend ray --address 127.0.0.1:1`` hung past 120 s, printing only Ray's C++ log
    lines. Now the address is tried first (a TCP connect, 5 s at most) and refused in one line."""
    import evaluate

    with socket.socket() as s:  # a port nothing listens on: bound, then closed
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert "nothing answers at 127.0.0.1:" in backends._unreachable(f"127.0.0.1:{port}")
    assert "nothing answers" in backends._unreachable(f"ray://127.0.0.1:{port}")
    assert backends._unreachable("auto") is None
    with socket.socket() as srv:  # something listening: not refused here (Ray says what it is)
        srv.bind(("127.0.0.1", 0))
        srv.listen()
        assert backends._unreachable(f"127.0.0.1:{srv.getsockname()[1]}") is None
    t0 = time.monotonic()
    with pytest.raises(ValueError, match=r"no Ray cluster at '127\.0\.0\.1:\d+': nothing answers"):
        backends.init_ray(f"127.0.0.1:{port}")
    assert evaluate.main(["--backend", "ray", "--address", f"127.0.0.1:{port}", "--policy", "blind", "--scenario",
                          "oncoming", "--seeds", "0:1", "--out", str(tmp_path / "o"), "--quiet"]) == 2  # fmt: skip
    assert time.monotonic() - t0 < 30
