"""Sweep back-ends: where the episodes of a sweep run. The runner does not know which one runs it.

A back-end takes a function and a list of items (the sweep's episodes), runs the function on each
somewhere, and yields the results as they finish, in whatever order they finish; the runner writes
each one to ``records.jsonl`` as it arrives, so an interrupted sweep resumes the same way whichever
back-end ran it. An item whose run fails for a reason outside the function (its worker process died,
its node left the cluster, the function could not be unpickled there) comes back as
``on_failure(item, message)``, after a bounded number of retries: a result, never a lost item.

* :class:`LocalBackend` (the default): this machine's cores, in worker processes (one: in this process).
* :class:`RayBackend`: one Ray task per item, on a local Ray instance (``address=None``: started
  here, bound to 127.0.0.1, with ``workers`` CPUs) or on a running cluster (``address="host:port"``).

What travels to Ray workers (no shared disk is assumed): the project's packages (``runtime_env``
``py_modules``: the workers run the driver's code, whatever else is installed there) and the files
named in ``files`` (scenario files, model files and their normalisation statistics), sent as data
once per sweep and written to a cache folder on each worker's machine; the function maps a path to
its local copy with :func:`local_path`. Each machine of a cluster needs the project's dependencies
installed (``pip install -e '.[rl,cluster]'``).

A Ray instance this process starts dies with it, even when it is SIGKILLed: its direct children
are tied to it by the kernel (``PR_SET_PDEATHSIG``; Ray does this for :func:`init_ray`'s instance,
:func:`start_head` for ``ray start``), and a watchdog process (:func:`watch`) ends what they started
(Ray's workers and agents, which Ray's own checks leave running for up to a minute) within a few
seconds of the parent's death. A cluster at an ``address`` is not ours: nothing here stops it.
"""

from __future__ import annotations

import ipaddress
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Protocol, TypeVar

T = TypeVar("T")
R = TypeVar("R")

BACKENDS = ("local", "ray")
#: the project's packages: what a Ray worker imports (shipped with every sweep, see the module docstring)
PACKAGES = ("greenspray_env", "planners", "scenarios", "harness", "baselines")
#: Ray's retries of a task whose worker died, before the item comes back through ``on_failure``
DEFAULT_RETRIES = 2


class Backend(Protocol):
    """Runs ``fn`` on every item and yields the results as they finish."""

    name: str

    def run(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        on_failure: Callable[[T, str], R],
        files: Sequence[str | os.PathLike] = (),
    ) -> Iterator[R]: ...

    def close(self) -> None: ...


# ---------------------------------------------------------------------------------------- shipped files
#: a path as the driver named it -> its local copy, in a Ray worker after :func:`_materialise`
_LOCAL_FILES: dict[str, str] = {}


def local_path(path: str | os.PathLike) -> str:
    """The path to use for ``path`` (as the driver named it) here: its shipped copy on a Ray worker,
    else ``path`` itself."""
    return _LOCAL_FILES.get(str(path), str(path))


def read_files(paths: Sequence[str | os.PathLike]) -> dict[str, tuple[str, bytes]]:
    """{path as given: (its absolute path on the driver, its contents)}, read on the driver."""
    out: dict[str, tuple[str, bytes]] = {}
    for p in paths:
        if str(p) not in out:
            a = os.path.abspath(p)
            out[str(p)] = (a, Path(a).read_bytes())
    return out


def _materialise(files: dict[str, tuple[str, bytes]]) -> None:
    """Write the shipped files under a cache folder of this machine, at their driver paths below
    it (so a model keeps its side files where it looks for them), and remember where each went."""
    root = Path(tempfile.gettempdir()) / "greenspray-shipped"
    for given, (absolute, data) in files.items():
        if given in _LOCAL_FILES:
            continue
        dest = root / absolute.lstrip(os.sep)
        if not dest.is_file() or dest.read_bytes() != data:
            dest.parent.mkdir(parents=True, exist_ok=True)
            tmp = dest.with_name(f".{dest.name}.{os.getpid()}")
            tmp.write_bytes(data)
            os.replace(tmp, dest)  # atomic: the workers of one machine share the folder
        _LOCAL_FILES[given] = str(dest)


# ---------------------------------------------------------------------------------------- local
def _call(fn: Callable[[T], R], item: T) -> R:
    return fn(item)


class LocalBackend:
    """This machine: ``workers`` processes (1: in this process, one item after the other)."""

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers

    def run(self, fn, items, on_failure, files=()):
        workers = max(1, min(self.workers or os.cpu_count() or 1, len(items) or 1))
        if workers == 1:
            for item in items:
                yield fn(item)
            return
        from harness.runner import _end_pool, _init_worker  # workers that die with this process

        pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(os.getpid(),))
        try:
            pending = {pool.submit(_call, fn, item): item for item in items}
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    item = pending.pop(fut)
                    try:
                        result = fut.result()
                    except Exception as e:  # the worker process died (the pool is then broken for all)
                        result = on_failure(item, f"{type(e).__name__}: {e}")
                    yield result
        except BaseException:  # an error, Ctrl-C, or the caller stopped reading: no worker outlives it
            _end_pool(pool)
            raise
        pool.shutdown()

    def close(self) -> None:
        pass


# ---------------------------------------------------------------------------------------- ray
def _is_loopback(address: str | None) -> bool:
    if address is None:
        return True
    host = address.rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def ray_env(address: str | None = None) -> dict[str, str]:
    """The environment Ray needs here: no usage statistics; token authentication (the head's
    ``~/.ray/auth_token``, which a driver must then have too: Ray enables it on ``ray start`` when a
    token exists, but a connecting driver does not look for one unless told); on loopback (no
    ``address``, or a 127.x/localhost one) every Ray process on 127.0.0.1 (Ray otherwise swaps
    127.0.0.1 for this machine's network address). Set before ``import ray`` (a variable the user
    set wins); also what ``ray start`` should get."""
    env = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_AUTH_MODE": "token"}
    if _is_loopback(address):
        env["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    return env


def _import_ray(address: str | None):
    for k, v in ray_env(address).items():
        os.environ.setdefault(k, v)
    try:
        import ray
        from ray._private import ray_constants
    except ImportError:
        raise ValueError("the ray backend needs Ray: pip install -e '.[cluster]'") from None
    if _is_loopback(address) and ray_constants.ENABLE_RAY_CLUSTER:  # Ray would use this machine's network address
        raise RuntimeError(
            "ray was imported before harness.backends set RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0: a loopback-only "
            "instance needs it set before the import (call harness.backends.init_ray first)"
        )
    return ray


def runtime_env() -> dict[str, Any]:
    """What every Ray task of this project runs in: the driver's own packages."""
    import importlib

    mods = [importlib.import_module(p) for p in PACKAGES]
    return {
        "py_modules": mods,
        "excludes": ["__pycache__", "*.pyc", "*.png", "*.nbi", "*.nbc"],
    }


#: seconds :func:`_unreachable` waits for a cluster's address to answer
CONNECT_TIMEOUT_S = 5.0


def _unreachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> str | None:
    """Why nothing answers at a cluster's ``host:port`` (``ray://host:port`` alike), or None where
    something listens there or the address names no port (``auto``: Ray looks it up). Ours: Ray's own
    connection attempts retry for minutes, printing only its C++ log lines (a trial waited 120 s)."""
    import socket

    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        return None
    host = host.strip("[]") or "127.0.0.1"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            return None
    except OSError as e:
        return f"nothing answers at {host}:{port} within {timeout_s:g} s ({e.strerror or e})"


def init_ray(address: str | None = None, workers: int | None = None):
    """Connect to the cluster at ``address``, or start a local instance with ``workers`` CPUs on 127.0.0.1."""
    import logging

    ray = _import_ray(address)
    if ray.is_initialized():
        return ray
    common = {
        "runtime_env": runtime_env(),
        "log_to_driver": False,
        "logging_level": logging.WARNING,
        "configure_logging": True,
    }
    if address:
        why = _unreachable(address)
        if why:
            raise ValueError(f"no Ray cluster at {address!r}: {why}; start one with `ray start --head`")
        try:
            ray.init(address=address, **common)
        except ConnectionError as e:
            raise ValueError(f"no Ray cluster at {address!r} ({e}); start one with `ray start --head`") from None
        return ray
    local = {"num_cpus": max(1, workers or os.cpu_count() or 1), "include_dashboard": False}
    for attempt in range(START_ATTEMPTS):
        before = _children()
        try:
            ray.init(address="local", _node_ip_address="127.0.0.1", **local, **common)
            _WATCHDOGS.append(watch(_children() - before))  # what Ray started here ends with this process
            return ray
        except Exception as e:
            # Ray gives its raylet 30 s to register (not configurable): on a machine busy with other
            # work it can miss that; stop what this attempt started (our own children) and try again
            if "timed out during startup" not in str(e) or attempt == START_ATTEMPTS - 1:
                raise
            _stop(_children() - before)
    raise AssertionError("unreachable")


#: tries to start a local Ray instance (see :func:`init_ray`)
START_ATTEMPTS = 3
#: the watchdogs of the local instances this process started (kept: a Popen dropped while running warns)
_WATCHDOGS: list[subprocess.Popen | None] = []


def _children() -> set[int]:
    """This process's child processes (Linux ``/proc``; empty elsewhere)."""
    pids: set[int] = set()
    for task in Path("/proc/self/task").glob("*"):
        try:
            pids |= {int(p) for p in (task / "children").read_text().split()}
        except OSError:
            pass
    return pids


def _stop(pids: set[int]) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in pids:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        time.sleep(2)
    for pid in pids:
        try:
            os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            pass


# ---------------------------------------------------------------------------------------- fate sharing
#: how often the watchdog looks at its parent and at the processes it guards, in seconds
WATCH_PERIOD_S = 0.5
#: between the watchdog's SIGTERM to what is left and its SIGKILL, in seconds
WATCH_GRACE_S = 3.0


def watch(roots: set[int], max_s: float | None = None) -> subprocess.Popen | None:
    """Start a watchdog that ends ``roots`` (processes this process started) and every process they
    start, once this process has died (however: a SIGKILL included), or after ``max_s`` seconds.

    The watchdog is a small process in its own session (a kill of this process's group does not
    reach it); every :data:`WATCH_PERIOD_S` it records the processes under ``roots`` (pid and start
    time: a pid the system reused is never signalled), and when its parent is gone it sends them
    SIGTERM, then SIGKILL to those alive :data:`WATCH_GRACE_S` later, and exits. It also exits once
    everything it guards has ended. None (and nothing started) when ``roots`` is empty or there is
    no ``/proc`` (not Linux)."""
    if not roots or not Path("/proc/self/stat").exists():
        return None
    code = "import sys; sys.path.insert(0, sys.argv[1]); import harness.backends as b; b._watchdog(sys.argv[2:])"
    args = [str(os.getpid()), str(max_s if max_s is not None else -1), *map(str, sorted(roots))]
    return subprocess.Popen(
        [sys.executable, "-c", code, str(Path(__file__).resolve().parents[1]), *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _start_time(pid: int) -> int | None:
    """A process's start time in clock ticks since boot (``/proc/PID/stat`` field 22), None if gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = stat.rsplit(")", 1)[1].split()  # the command name, in parentheses, may hold spaces
    return None if fields[0] == "Z" else int(fields[19])


def _tree(known: dict[int, int]) -> dict[int, int]:
    """``known`` ({pid: start time}) less the processes that ended, plus their children, recursively."""
    alive = {pid: t for pid, t in known.items() if _start_time(pid) == t}
    todo = list(alive)
    while todo:
        pid = todo.pop()
        for task in Path(f"/proc/{pid}/task").glob("*"):
            try:
                kids = [int(k) for k in (task / "children").read_text().split()]
            except OSError:
                continue
            for kid in kids:
                if kid not in alive and (t := _start_time(kid)) is not None:
                    alive[kid] = t
                    todo.append(kid)
    return alive


def _signal(known: dict[int, int], sig: int) -> None:
    for pid, t in known.items():
        if _start_time(pid) == t:
            try:
                os.kill(pid, sig)
            except (ProcessLookupError, PermissionError):
                pass


def _watchdog(argv: list[str]) -> None:
    """The watchdog's body (see :func:`watch`): ``argv`` is the parent's pid, ``max_s`` (< 0: none), the roots."""
    parent, max_s, roots = int(argv[0]), float(argv[1]), [int(a) for a in argv[2:]]
    deadline = time.monotonic() + max_s if max_s >= 0 else float("inf")
    stopped: list[int] = []
    signal.signal(signal.SIGUSR1, lambda sig, frame: stopped.append(sig))  # the parent's "stop them now"
    known = _tree({pid: t for pid in roots if (t := _start_time(pid)) is not None})
    while known and os.getppid() == parent and time.monotonic() < deadline and not stopped:
        time.sleep(WATCH_PERIOD_S)
        known = _tree(known)
    # the parent is gone (this process was handed to init or a subreaper), the time is up, or told to
    for sig in (signal.SIGTERM, signal.SIGKILL):
        known = _tree(known)
        _signal(known, sig)
        end = time.monotonic() + WATCH_GRACE_S
        while (known := _tree(known)) and time.monotonic() < end:
            time.sleep(0.1)


def _die_with_parent(parent: int, sig: int) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets ``sig`` when ``parent`` (the thread that started it) dies."""

    def preexec() -> None:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(1, sig, 0, 0, 0) != 0:  # PR_SET_PDEATHSIG
            raise OSError(ctypes.get_errno(), "prctl(PR_SET_PDEATHSIG) failed")
        if os.getppid() != parent:  # the parent died before the line above: nobody will signal
            os._exit(1)

    return preexec


def ensure_auth_token(ray_cli: str, env: dict[str, str], timeout_s: float = 60.0) -> None:
    """Make Ray's authentication token (``~/.ray/auth_token``) if there is none, as ``ray.init()``
    does for a new local instance: ``ray start`` with token authentication refuses to start without
    one, and a fresh machine has none. An existing token is kept."""
    subprocess.run([ray_cli, "get-auth-token", "--generate"], env=env, check=True, capture_output=True,
                   stdin=subprocess.DEVNULL, timeout=timeout_s)


def start_head(
    port: int,
    num_cpus: int,
    temp_dir: str | os.PathLike,
    max_s: float | None = None,
    start_timeout_s: float = 240.0,
) -> subprocess.Popen:
    """``ray start --head --block`` on 127.0.0.1 (``port``, ``num_cpus``, no dashboard, no usage
    statistics, its files under ``temp_dir``) that dies with this process: the ``ray start`` process
    gets SIGTERM from the kernel when this process dies (it then stops its Ray processes) and a
    :func:`watch` watchdog ends whatever is left; ``max_s`` bounds the head's life. Returns once the
    head is up (its log says it blocks), or raises RuntimeError with the log's end (its processes
    stopped). Stop it with :func:`stop_head`. For tests and benchmarks: a user's cluster is started
    by hand (README) and lives as long as they want."""
    cmd = [
        str(Path(sys.executable).with_name("ray")),
        "start",
        "--head",
        f"--port={port}",
        f"--num-cpus={num_cpus}",
        "--node-ip-address=127.0.0.1",
        "--include-dashboard=false",
        "--disable-usage-stats",
        f"--temp-dir={temp_dir}",
        "--block",
    ]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"} | ray_env()
    ensure_auth_token(cmd[0], env, start_timeout_s)
    log = Path(temp_dir) / "ray_start.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as f:
        proc = subprocess.Popen(
            cmd,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=f,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # Ctrl-C in the terminal is the parent's to handle
            preexec_fn=_die_with_parent(os.getpid(), signal.SIGTERM),
        )
    proc.watchdog = watch({proc.pid}, max_s)  # type: ignore[attr-defined]
    deadline = time.monotonic() + start_timeout_s
    while "block forever" not in log.read_text():
        if proc.poll() is not None or time.monotonic() > deadline:
            stop_head(proc)
            raise RuntimeError(f"ray start failed:\n{log.read_text()[-3000:]}")
        time.sleep(0.5)
    return proc


def stop_head(proc: subprocess.Popen, grace_s: float = 60.0) -> None:
    """Stop a head from :func:`start_head`: SIGTERM (``ray start --block`` then stops what it
    started), after ``grace_s`` SIGKILL to its process group, and the watchdog's sweep of the rest."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(10)
    dog = getattr(proc, "watchdog", None)
    if dog is not None:  # its parent lives on: tell it its time is up (it then ends what is left)
        dog.send_signal(signal.SIGUSR1)
        try:
            dog.wait(WATCH_GRACE_S * 2 + 10)
        except subprocess.TimeoutExpired:
            dog.kill()
            dog.wait(10)


class RayBackend:
    """One Ray task per item, ``retries`` retries of a task whose worker died, results streamed back.

    At most ``in_flight`` tasks are submitted at a time (default: twice the cluster's CPUs), so a
    sweep of thousands of episodes does not queue them all at once.
    """

    name = "ray"

    def __init__(
        self,
        address: str | None = None,
        workers: int | None = None,
        retries: int = DEFAULT_RETRIES,
        in_flight: int | None = None,
    ) -> None:
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.address = address
        self.workers = workers
        self.retries = retries
        self.in_flight = in_flight
        self._ray = None

    def start(self):
        if self._ray is None:
            self._ray = init_ray(self.address, self.workers)
        return self._ray

    def cpus(self) -> int:
        return max(1, int(self.start().cluster_resources().get("CPU", 1)))

    def run(self, fn, items, on_failure, files=()):
        ray = self.start()
        shipped = ray.put(read_files(files))
        task = ray.remote(_ray_task).options(num_cpus=1, max_retries=self.retries, retry_exceptions=False)
        window = self.in_flight or 2 * self.cpus()
        queue = list(items)
        pending: dict[Any, Any] = {}
        try:
            while queue or pending:
                while queue and len(pending) < window:
                    item = queue.pop(0)
                    pending[task.remote(fn, item, shipped)] = item
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    item = pending.pop(ref)
                    try:
                        result = ray.get(ref)
                    except Exception as e:  # retries spent: the worker kept dying, or the task could not run
                        yield on_failure(item, _failure_message(e, self.retries))
                    else:
                        yield result
        finally:
            for ref in pending:  # the driver stops (error, Ctrl-C): nothing keeps running for it
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._ray is not None:
            self._ray.shutdown()
            self._ray = None


def _failure_message(e: BaseException, retries: int) -> str:
    first = str(e).strip().splitlines()[0] if str(e).strip() else ""
    return f"{type(e).__name__} after {retries} retries: {first}"[:2000]


def _ray_task(fn, item, shipped):
    _materialise(shipped)
    return fn(item)


def make_backend(name: str = "local", workers: int | None = None, address: str | None = None) -> Backend:
    """A back-end by name: ``"local"`` (``workers`` processes) or ``"ray"`` (``address``: a running cluster)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; valid: {', '.join(BACKENDS)}")
    if name == "local":
        if address:
            raise ValueError("--address is for --backend ray (the local backend runs on this machine)")
        return LocalBackend(workers)
    return RayBackend(address=address, workers=workers)
