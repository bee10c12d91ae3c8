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
"""

from __future__ import annotations

import ipaddress
import os
import tempfile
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
    import signal
    import time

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
