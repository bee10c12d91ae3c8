"""Run policies through scenarios: one episode, or a resumable sweep across worker processes.

Records go to ``<out>/records.jsonl`` as each episode finishes (one JSON object per line);
traces, where kept, to ``<out>/traces/<policy>__<scenario>__<seed>.json``. A sweep re-run with
the same ``out`` skips the (policy, scenario, seed) triples already recorded, so an interrupted
sweep loses nothing and resumes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.backends import Backend, LocalBackend
from harness.metrics import PolylineDistance, summarise
from harness.policy import make_policy, parse_policy


@dataclass(frozen=True)
class Job:
    policy: str
    scenario: str
    seed: int
    keep_trace: bool = False

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.policy, self.scenario, self.seed)

    @property
    def slug(self) -> str:
        """A file name for the episode's trace: readable, and unique per (policy, scenario, seed)."""
        import hashlib

        safe = lambda s: "".join(c if c.isalnum() or c in "-_." else "_" for c in s)[-40:]  # noqa: E731
        h = hashlib.sha1(repr(self.key).encode()).hexdigest()[:8]
        return f"{safe(self.policy)}__{safe(self.scenario)}__{self.seed}__{h}"


def scenario_names() -> list[str]:
    import scenarios

    return list(scenarios.available())


def resolve_scenarios(spec: str | Sequence[str]) -> list[str]:
    """``"all"``, a comma-separated list, or a list; bundled names or paths to scenario files."""
    from scenarios import load

    names = scenario_names()
    items = names if spec == "all" else ([s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec))
    placed = [s for s in items if "@" in s and not s.endswith(".toml")]  # "oncoming@test:12" (evaluate --layouts)
    if placed:
        from scenarios.procedural import parse_placed_name

        for s in placed:
            parse_placed_name(s)  # a malformed name is refused now
        items = [s for s in items if s not in placed]
        return [*resolve_scenarios(items), *placed] if items else placed
    folders = [s for s in items if s not in names and os.path.isdir(s)]
    if folders:  # (the words of scenarios.load's refusal; "not found" once said it of a folder that is there)
        what = "is a folder, not a scenario file" if len(folders) == 1 else "are folders, not scenario files"
        raise ValueError(f"{', '.join(folders)} {what}: give a .toml file's path")
    missing = [s for s in items if s not in names and (s.endswith(".toml") or os.sep in s) and not os.path.isfile(s)]
    if missing:
        raise ValueError(f"scenario file(s) not found: {', '.join(missing)}")
    bad = [s for s in items if s not in names and not os.path.isfile(s)]
    if bad:
        raise ValueError(f"unknown scenario(s) {bad}; valid: {', '.join(names)}, or a path to a scenario file")
    for s in items:
        if s not in names:
            load(s)  # a broken file is refused now, with every problem listed, not once per episode
    return items


#: the most seeds one sweep takes (ours: a typo such as 0:100000000 once built its job list for
#: minutes, past 12 GB, before anything ran); and the most episodes
MAX_SEEDS = 100_000
MAX_EPISODES = 1_000_000


def _at_most(seeds, spec: Any):
    """``seeds`` (a range or a list), or ``ValueError`` where there are more than :data:`MAX_SEEDS`."""
    if len(seeds) > MAX_SEEDS:
        raise ValueError(f"seeds {spec!r} select {len(seeds):,} seeds; a sweep takes at most {MAX_SEEDS:,} "
                         "(split it into several --out folders)")
    return seeds


def parse_seeds(spec: str | int | Sequence[int]) -> list[int]:
    """``"0:20"`` (range), ``"1,5,9"``, an int n (0..n-1) or a list; at most :data:`MAX_SEEDS`
    (a range is measured before its list is made)."""
    if isinstance(spec, int):
        return list(_at_most(range(spec), spec))
    if not isinstance(spec, str):
        return _at_most([int(s) for s in spec], spec)
    try:
        if ":" in spec:
            a, b = spec.split(":")
            given: range | list[int] = range(int(a), int(b))
        else:
            given = [int(s) for s in spec.split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"seeds {spec!r}: expected a range 'a:b' (b excluded) or a list '1,2,3'") from None
    seeds = list(_at_most(given, spec))
    if not seeds:
        raise ValueError(f"seeds {spec!r} select no seed")
    if min(seeds) < 0:
        raise ValueError(f"seeds {spec!r}: seeds must be >= 0")
    return seeds


def make_env(scenario: str, **kwargs: Any):
    """The env of a bundled scenario name or a scenario file."""
    import scenarios.env_factory

    return scenarios.env_factory.make_env(scenario=scenario, **kwargs)


def _clean(v: Any) -> Any:
    if isinstance(v, float | np.floating):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer | np.bool_):
        return v.item()
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


def run_episode(job: Job, max_steps: int | None = None) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run one episode; returns its record and its per-step trace.

    The scenario is loaded once; the verdict judges the episode that ran (its own draws, its env's
    ``SafetyConfig``, cruise speed and layout), through :mod:`scenarios.record`."""
    from gymnasium.wrappers import TimeLimit

    from scenarios import criteria, load
    from scenarios.env_factory import make_env as scenario_env
    from scenarios.record import POLICY_GAVE_UP, STUCK, episode_from_env, make_record, trace_row

    scen = load(job.scenario)
    env = TimeLimit(scenario_env(scen), max_episode_steps=max_steps or scen.max_steps)
    policy = make_policy(job.policy)
    t_wall = time.perf_counter()
    obs, info = env.reset(seed=job.seed)
    policy.reset(obs, info)
    # the policy's own plan where it has one (PaperStack.reference_xy): its error to it is recorded
    # beside the error to the task's route, which every policy is judged against
    own = getattr(policy, "reference_xy", None)
    to_plan = None if own is None else PolylineDistance(own)
    trace: list[dict[str, Any]] = []
    terminated = truncated = False
    while not (terminated or truncated):
        t0 = time.perf_counter()
        action = policy.act(obs, info)
        act_ms = (time.perf_counter() - t0) * 1e3
        obs, reward, terminated, truncated, info = env.step(action)
        c = info["cart"]
        xte_plan = None if to_plan is None else to_plan(c["x_m"], c["y_m"])
        trace.append(trace_row(info, reward, xte_plan, act_ms, getattr(policy, "last_timing", None)))
        # a policy that has given up (PaperStack.failure: "stuck: ...", "not drivable: ...") ends
        # the episode once the cart stands; the record keeps its reason
        if getattr(policy, "failure", None) and abs(c["speed_mps"]) < 1e-3 and not (terminated or truncated):
            break
    ep = episode_from_env(trace, env, truncated=bool(truncated and not terminated))
    verdict = criteria.judge(scen, ep)
    keys = {"policy": job.policy, "scenario": job.scenario, "scenario_name": scen.name, "seed": job.seed}
    record = make_record(keys, ep, verdict, summarise(ep), bool(terminated), bool(truncated))
    if "@" in job.scenario:  # a template on a generated layout: name the layout it ran on
        from scenarios.procedural import SPLITS, parse_placed_name

        template, split, index = parse_placed_name(scen.name)
        record.update(template=template, split=split, layout_index=index, layout_seed=SPLITS[split] + index)
    failure = getattr(policy, "failure", None)
    record["policy_failure"] = failure
    if failure:
        record["passed"] = False
        record["reasons"] = list(record.get("reasons", [])) + [f"policy gave up: {failure}"]
        kind = STUCK if failure.startswith("stuck") else POLICY_GAVE_UP
        if kind not in record["failure_types"]:
            record["failure_types"] = [*record["failure_types"], kind]
    record["wall_s"] = time.perf_counter() - t_wall
    env.close()
    return _clean(record), [_clean(row) for row in trace]


class SweepInterrupted(RuntimeError):
    """A sweep ended by SIGINT or SIGTERM: the workers are gone, every finished episode is recorded."""

    def __init__(self, signame: str, recorded: int, total: int, out: Path) -> None:
        self.signame, self.recorded, self.total, self.out = signame, recorded, total, out
        super().__init__(
            f"interrupted by {signame}: {recorded} of {total} episodes recorded in {out / 'records.jsonl'}; "
            "run the same command again to resume"
        )


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the sweep's process dies, however it dies (SIGKILL included): the
    kernel's parent-death signal where there is one (Linux), and a watch thread everywhere."""
    import ctypes
    import signal
    import sys
    import threading

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG: killed when the parent exits
        except (OSError, AttributeError):  # pragma: no cover
            pass
    ppid = os.getppid()

    def gone() -> bool:
        if os.getppid() != ppid:  # re-parented: the process that started this one has exited
            return True
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:  # pragma: no cover  (alive, another user's: not ours to judge)
            return False
        return False

    if gone():  # it died before this worker got here
        os._exit(1)

    def watch() -> None:
        while not gone():
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _init_worker(parent_pid: int) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent ends the workers
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _die_with_parent(parent_pid)


def _worker(job: Job) -> tuple[dict[str, Any], list[dict[str, Any]] | None]:
    """One episode in a worker: its record, and its trace where the job keeps one. Files are
    written by the sweep's process only, so a trace exists only for a recorded episode. Files a
    back-end shipped (a scenario file, a model: :mod:`harness.backends`) are read from their local
    copies; the record names the episode as the sweep does."""
    from harness.backends import local_path

    name, arg = parse_policy(job.policy)
    policy = job.policy
    if arg and name in ("ppo", "sac", "td3"):
        shipped = [local_path(a) for a in (arg, arg + ".zip") if local_path(a) != a]
        policy = f"{name}:{shipped[0]}" if shipped else job.policy
    try:
        record, trace = run_episode(Job(policy, local_path(job.scenario), job.seed, job.keep_trace))
    except Exception as e:  # one broken episode must not lose the sweep: it is recorded as an error
        return {
            "policy": job.policy,
            "scenario": job.scenario,
            "seed": job.seed,
            "error": f"{type(e).__name__}: {e}",
            "traceback": traceback.format_exc(limit=8),
        }, None
    record.update(policy=job.policy, scenario=job.scenario)
    return record, (trace if job.keep_trace else None)


def _failed(job: Job, message: str) -> tuple[dict[str, Any], None]:
    """A job whose run kept failing outside the episode (its worker died): an error record."""
    rec = {"policy": job.policy, "scenario": job.scenario, "seed": job.seed, "error": f"worker failure: {message}"}
    return rec, None


def _shipped_files(policies: Sequence[str], names: Sequence[str]) -> list[str]:
    """The files a worker on another machine needs: scenario files and model files (with their
    side files). The bundled scenarios and shipped models travel with the code."""
    files = [s for s in names if s not in scenario_names() and os.path.isfile(s)]  # (not TEMPLATE@SPLIT:K names)
    for p in policies:
        name, arg = parse_policy(p)
        if arg and arg != "shipped" and name in ("ppo", "sac", "td3"):
            from baselines.sb3_policy import model_files

            files += model_files(arg)
    return files


#: what every line of records.jsonl has (a line without them is not a harness record)
RECORD_KEYS = ("policy", "scenario", "seed")


def _whole(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_safety(v: dict[str, Any]) -> bool:
    """Whether a record's ``safety`` gives a ``SafetyConfig`` (the thresholds its tables and figures use)."""
    from scenarios.record import safety_config

    try:
        safety_config(v)
    except (TypeError, ValueError):
        return False
    return True


#: what each kind of field holds: the test of a value, and its words in a problem
_KINDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "name": (lambda v: isinstance(v, str) and bool(v.strip()), "a name"),
    "seed": (lambda v: _whole(v) and v >= 0, "a whole number >= 0"),
    "whole": (_whole, "a whole number"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "text": (lambda v: isinstance(v, str), "a string"),
    "texts": (lambda v: isinstance(v, list) and all(isinstance(x, str) for x in v), "a list of strings"),
    "object": (lambda v: v is None or isinstance(v, dict), "an object or null"),
    "safety": (lambda v: v is None or (isinstance(v, dict) and _is_safety(v)), "null or a SafetyConfig's fields"),
    "number": (lambda v: v is None or (isinstance(v, int | float) and not isinstance(v, bool)), "a number or null"),
}
#: the kinds of a record's RECORD_KEYS
_KEY_FIELDS = (("policy", "name"), ("scenario", "name"), ("seed", "seed"))
#: the fields of a completed record its readers use (the tables, figures and baselines.report), by
#: kind, where a record has them; ``passed`` it must have; the figures the tables average are
#: numbers or null (:func:`_figure_fields`)
_RECORD_FIELDS = (("passed", "bool"), ("success", "bool"), ("collision", "bool"), ("failure_types", "texts"),
                  ("reasons", "texts"), ("contact", "object"), ("safety", "safety"), ("criteria", "text"),
                  ("template", "text"), ("split", "text"), ("layout_index", "whole"), ("trace", "text"),
                  ("inputs", "text"))


@functools.cache
def _figure_fields() -> tuple[tuple[str, str], ...]:
    from harness.report import EXTRA_COLUMNS, TABLE_COLUMNS
    from scenarios.record import TIMING_FIGURES

    keys = (*(k for k, *_ in TABLE_COLUMNS), *EXTRA_COLUMNS, *(k for k, _ in TIMING_FIGURES))
    return tuple((k, "number") for k in dict.fromkeys(keys))


def _shown(v: Any) -> str:
    text = json.dumps(v)
    return text if len(text) <= 40 else text[:37] + "..."


def record_problems(row: dict[str, Any]) -> list[str]:
    """What is wrong with a harness record (a JSON object with :data:`RECORD_KEYS`), one phrase per
    field: a key of the wrong kind, no verdict (``passed``, or ``error`` in its place), or a field the
    tables and reports read holding the wrong kind of value; empty for a usable record. The one check
    of :func:`read_records`, so evaluate.py and baselines.report judge a line alike (a trial: a
    hand-edited ``"passed": "maybe"`` counted as a pass in the report)."""
    fields = list(_KEY_FIELDS)
    if "error" in row:  # an error record has no verdict
        fields.append(("error", "text"))
    else:
        fields += [*_RECORD_FIELDS, *_figure_fields()]
    out = ["no passed, nor an error"] if "error" not in row and "passed" not in row else []
    for k, kind in fields:
        test, words = _KINDS[kind]
        if k in row and not test(row[k]):
            out.append(f"{k} is {_shown(row[k])}, not {words}")
    return out


#: a damaged record: its line in records.jsonl (from 1), the record, what is wrong (record_problems)
Damaged = tuple[int, dict[str, Any], list[str]]


def read_records(out: str | os.PathLike) -> tuple[list[dict[str, Any]], list[int], list[Damaged]]:
    """The usable records of ``out/records.jsonl``, the lines cut by a kill (not JSON: their episodes
    are redone) and the damaged records (:func:`record_problems`: not usable, counted by no one);
    ``ValueError`` for a file that cannot be read, or for a line that is not a JSON object with
    :data:`RECORD_KEYS` (a folder of something else). evaluate.py, baselines.report and
    baselines.export read records through it; ``out`` may also name a records file itself."""
    p = Path(out) if Path(out).is_file() else Path(out) / "records.jsonl"
    if not p.exists():
        return [], [], []
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as e:
        why = "it is a folder" if p.is_dir() else (getattr(e, "strerror", None) or str(e))
        raise ValueError(f"cannot read the records {str(p)!r}: {why}") from None
    rows: list[dict[str, Any]] = []
    cut: list[int] = []
    damaged: list[Damaged] = []
    for n, line in enumerate(text.splitlines(), 1):
        if line.strip():
            try:
                row = json.loads(line)
            except json.JSONDecodeError:  # a line cut by a kill: that episode is simply redone
                cut.append(n)
                continue
            if not (isinstance(row, dict) and all(k in row for k in RECORD_KEYS)):
                missing = [k for k in RECORD_KEYS if not isinstance(row, dict) or k not in row]
                raise ValueError(f"{p} line {n} is not a harness record (no {', '.join(missing)}): {line[:80]!r}; "
                                 f"is {str(out)!r} an evaluate.py --out folder?")
            problems = record_problems(row)
            if problems:
                damaged.append((n, row, problems))
            else:
                rows.append(row)
    return rows, cut, damaged


def load_records(out: str | os.PathLike) -> list[dict[str, Any]]:
    """The usable records of ``out/records.jsonl`` (:func:`read_records`)."""
    return read_records(out)[0]


def _dedupe(items: Sequence[Any], what: str, notice: Callable[[str], None]) -> list[Any]:
    seen = list(dict.fromkeys(items))
    if len(seen) < len(items):
        dup = sorted({str(x) for x in items if items.count(x) > 1})
        notice(f"{what}: dropped {len(items) - len(seen)} duplicate(s) ({', '.join(dup)}); each runs once")
    return seen


def _same_files_once(names: Sequence[str], notice: Callable[[str], None]) -> list[str]:
    """``names`` without a second spelling of one scenario: a file named twice (``a.toml`` and
    ``./x/../a.toml``), or a bundled scenario's own file beside its name, runs once, under its first
    spelling, said through ``notice``, one line per scenario naming every other spelling (ours: a
    trial's sweep ran and reported them as two scenarios; a later one named only one of two)."""
    from scenarios.loader import _data_dir

    data = Path(str(_data_dir())).resolve()
    bundled = set(scenario_names())
    seen: dict[str, list[str]] = {}
    for n in names:
        key = n
        if n not in bundled and "@" not in n and os.path.isfile(n):
            real = Path(n).resolve()
            key = real.stem if real.parent == data and real.stem in bundled else str(real)
        seen.setdefault(key, []).append(n)
    for first, *others in seen.values():
        if others:
            listed = ", ".join(repr(n) for n in others[:-1]) + (" and " if len(others) > 1 else "") + repr(others[-1])
            notice(f"scenarios: {listed} {'is' if len(others) == 1 else 'are'} the scenario {first!r} names; "
                   f"it runs once, as {first!r}")
    return [first for first, *_ in seen.values()]


def _check_out(out_dir: Path) -> None:
    """Refuse an output folder that cannot be written, before any episode runs."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".write-test-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise ValueError(f"cannot write to the output folder {str(out_dir)!r}: {e.strerror or e}") from None


def _stderr(msg: str) -> None:
    import sys

    print(msg, file=sys.stderr, flush=True)


def run_sweep(
    policies: Sequence[str],
    scenarios: str | Sequence[str],
    seeds: str | int | Sequence[int],
    out: str | os.PathLike,
    workers: int | None = None,
    trace: str = "first",
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
    notice: Callable[[str], None] | None = _stderr,
    backend: Backend | None = None,
) -> list[dict[str, Any]]:
    """Run every (policy, scenario, seed) not yet in ``out/records.jsonl``; return all records.

    ``trace``: ``"none"``, ``"first"`` (the first seed of each policy x scenario: enough for the
    figures) or ``"all"``. ``workers``: processes (0 or None: one per core). Duplicates in the
    lists are dropped, and what a resumed sweep found is said, through ``notice`` (one line each).
    SIGINT and SIGTERM end the sweep cleanly (:class:`SweepInterrupted`, workers ended, nothing
    half-written); a worker ends by itself when the sweep's process dies. ``backend``: where the
    episodes run (:mod:`harness.backends`; default the local process pool of ``workers``).
    """
    say = notice or (lambda _msg: None)
    if workers is not None and (not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers must be a whole number >= 0 (0: one per core), got {workers!r}")
    policies = _dedupe(list(policies), "policies", say)
    if not policies:
        raise ValueError("no policy given (e.g. --policy stack,blind)")
    for p in policies:
        make_policy(p)  # fail fast: an unknown name, tracker or model file is refused before any episode
    names = _same_files_once(_dedupe(resolve_scenarios(scenarios), "scenarios", say), say)
    if not names:
        raise ValueError("no scenario given (e.g. --scenario all, or names or files separated by commas)")
    seed_list = _dedupe(parse_seeds(seeds), "seeds", say)
    if trace not in ("none", "first", "all"):
        raise ValueError(f"trace must be 'none', 'first' or 'all', got {trace!r}")
    n_episodes = len(policies) * len(names) * len(seed_list)
    if n_episodes > MAX_EPISODES:
        raise ValueError(f"{len(policies)} policies x {len(names)} scenarios x {len(seed_list):,} seeds = "
                         f"{n_episodes:,} episodes; a sweep runs at most {MAX_EPISODES:,} (split it)")
    if not str(out).strip():
        raise ValueError("the output folder is an empty name: give --out a folder (an empty $OUT?)")
    out_dir = Path(out)
    _check_out(out_dir)
    previous, cut, damaged = read_records(out_dir)
    inputs = inputs_fingerprints(policies, names)
    current = [r for r in previous if r.get("inputs") == inputs.get((r["policy"], r["scenario"]))]
    done = {(r["policy"], r["scenario"], r["seed"]) for r in current if "error" not in r}
    jobs = [
        Job(p, s, seed, keep_trace=(trace == "all" or (trace == "first" and seed == seed_list[0])))
        for s in names
        for p in policies
        for seed in seed_list
    ]
    todo = [j for j in jobs if j.key not in done]
    tdir = out_dir / "traces"
    keys = {j.key for j in jobs}
    outside = len({(r["policy"], r["scenario"], r["seed"]) for r in previous} - keys)
    stale = len(({(r["policy"], r["scenario"], r["seed"]) for r in previous}
                 - {(r["policy"], r["scenario"], r["seed"]) for r in current}) & keys)
    _resume_notice(out_dir, tdir, previous, len(cut), done, len(jobs), len(todo), say, outside, stale, current,
                   len(damaged))
    _damaged_notice(out_dir / "records.jsonl", damaged, keys, {j.key for j in todo}, say)
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    bar = _progress(len(jobs), len(jobs) - len(todo), progress)
    rec_path = out_dir / "records.jsonl"
    _end_line(rec_path)
    by_key = {j.key: j for j in todo}
    recorded = 0
    with open(rec_path, "a") as f, _signals_raise() as caught:

        def write(rec: dict, tr: list[dict] | None) -> None:
            nonlocal recorded
            final = tmp = None
            if tr is not None:
                tdir.mkdir(exist_ok=True)
                final = tdir / f"{by_key[(rec['policy'], rec['scenario'], rec['seed'])].slug}.json"
                tmp = final.with_name(final.name + ".tmp")
                tmp.write_text(json.dumps(tr))
                rec = {**rec, "trace": str(final.relative_to(out_dir))}
            rec = {**rec, "inputs": inputs[(rec["policy"], rec["scenario"])]}
            f.write(json.dumps(rec) + "\n")
            f.flush()
            os.fsync(f.fileno())
            if tmp is not None:
                os.replace(tmp, final)  # the trace appears once its record is in
            recorded += 1
            bar.update(1)
            if on_record:
                on_record(rec)

        try:
            backend = backend or LocalBackend(workers)
            files = _shipped_files(policies, names) if todo else []
            with closing(backend.run(_worker, todo, _failed, files)) as results:
                for rec, tr in results:
                    write(rec, tr)
        except KeyboardInterrupt:
            bar.close()
            raise SweepInterrupted(caught.get("name", "SIGINT"), len(jobs) - len(todo) + recorded, len(jobs),
                                   out_dir) from None
    bar.close()
    now = [r for r in load_records(out_dir) if r.get("inputs") == inputs.get((r["policy"], r["scenario"]))]
    return _latest(now, [j.key for j in jobs])


#: what an episode's record depends on besides its (policy, scenario, seed): the code and data of
#: these packages (their Python, scenario files, recipes and shipped models)
_INPUT_PACKAGES = ("greenspray_env", "planners", "scenarios", "harness", "baselines")
_INPUT_SUFFIXES = (".py", ".toml", ".yaml", ".yml", ".json", ".zip")


def _hash_files(paths: Iterable[Path], h: Any) -> None:
    for f in paths:
        h.update(str(f).encode())
        h.update(f.read_bytes())


def code_fingerprint() -> str:
    """A hash of the code and data every episode runs on (:data:`_INPUT_PACKAGES`): a sweep resumed
    after any change there redoes its episodes instead of keeping records made by other code."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for pkg in _INPUT_PACKAGES:
        files = sorted(f for f in (root / pkg).rglob("*") if f.suffix in _INPUT_SUFFIXES and f.is_file()
                       and "__pycache__" not in f.parts)
        for f in files:
            h.update(str(f.relative_to(root)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:16]


def inputs_fingerprints(policies: Sequence[str], names: Sequence[str]) -> dict[tuple[str, str], str]:
    """Per (policy, scenario): a hash of the code (:func:`code_fingerprint`), the scenario's file
    (where it is not bundled) and the policy's model files (where it names some). A record keeps it
    (``inputs``); a sweep resumes only the records whose inputs are today's."""
    code = code_fingerprint()
    out = {}
    for p in policies:
        model = hashlib.sha256()
        _hash_files((Path(f) for f in _shipped_files([p], [])), model)
        for name in names:
            h = hashlib.sha256(code.encode())
            h.update(model.digest())
            _hash_files((Path(f) for f in _shipped_files([], [name])), h)
            out[(p, name)] = h.hexdigest()[:16]
    return out


def _end_line(rec_path: Path) -> None:
    """A line cut by a kill stays a line of its own: the next record starts on a new one."""
    if rec_path.exists() and rec_path.stat().st_size:
        with open(rec_path, "rb+") as f:
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                f.write(b"\n")


def _resume_notice(out_dir: Path, tdir: Path, previous: list[dict], cut: int, done: set, n_jobs: int, n_todo: int,
                   say: Callable[[str], None], outside: int = 0, redone: int = 0,
                   current: list[dict] | None = None, damaged: int = 0) -> None:
    """Finish the traces whose record a kill left written (it came between the record and the
    trace's rename), remove those without one, and say what a resumed sweep found (``outside``:
    recorded episodes this sweep does not select; they stay in the file, not in its tables;
    ``redone``: selected episodes recorded only with other inputs, redone; ``current``: the records
    with today's inputs; ``damaged``: lines that are no usable record, each named by
    :func:`_damaged_notice`)."""
    named = {r["trace"] for r in previous if r.get("trace")}
    stale, finished = [], 0
    for p in sorted(tdir.glob("*.tmp")) if tdir.is_dir() else []:
        final = p.with_name(p.name[: -len(".tmp")])
        if str(final.relative_to(out_dir)) in named:
            os.replace(p, final)
            finished += 1
        else:
            p.unlink()
            stale.append(p)
    if not (previous or cut or stale or redone or damaged):
        return
    errs = len({(r["policy"], r["scenario"], r["seed"]) for r in (previous if current is None else current)
                if "error" in r} - done)
    extra = [f"{redone} recorded with other code, scenario files or models (or before records kept their "
             "inputs): redone"] if redone else []
    extra += [f"{errs} errored episode(s) to redo"] if errs else []
    extra += [f"{cut} cut line(s) skipped"] if cut else []
    extra += [f"{damaged} damaged record line(s) skipped"] if damaged else []
    extra += [f"{len(stale)} unrecorded trace(s) removed"] if stale else []
    extra += [f"{finished} recorded trace(s) put in place"] if finished else []
    extra += [f"{outside} recorded episode(s) outside this selection kept in the file but not in this sweep's "
              "summary tables"] if outside else []
    say(
        f"resuming {out_dir / 'records.jsonl'}: {n_jobs - n_todo} of {n_jobs} episodes already recorded, "
        f"{n_todo} to run" + ("; " + ", ".join(extra) if extra else "")
    )


#: the most damaged lines a resumed sweep names one by one
_DAMAGED_NAMED = 5


def _damaged_notice(rec_path: Path, damaged: Sequence[Damaged], keys: set, todo: set,
                    say: Callable[[str], None]) -> None:
    """One line per damaged record (:func:`read_records`; the first :data:`_DAMAGED_NAMED`): the
    file, the line, what is wrong, and that it is skipped, with what becomes of its episode: run
    again where this sweep selects it and no usable line records it (as a cut line's is)."""
    for n, row, problems in damaged[:_DAMAGED_NAMED]:
        key = (row["policy"], row["scenario"], row["seed"])
        if all(_KINDS[kind][0](row[k]) for k, kind in _KEY_FIELDS):  # (else it names no episode)
            episode = f"{key[0]} on {key[1]} seed {key[2]}"
            fate = (f"{episode} is run again" if key in todo else f"{episode} has a usable record" if key in keys
                    else f"{episode} is not in this sweep")
        else:
            fate = "it names no episode (an episode of this sweep without a usable record is run again)"
        say(f"{rec_path} line {n}: {'; '.join(problems)}: not a usable record, skipped; {fate}")
    if len(damaged) > _DAMAGED_NAMED:
        rest = [str(n) for n, *_ in damaged[_DAMAGED_NAMED:]]
        lines = ", ".join(rest[:10]) + (", ..." if len(rest) > 10 else "")
        say(f"{rec_path}: {len(rest)} more damaged record line(s) skipped (line{'s' if len(rest) > 1 else ''} "
            f"{lines})")


def _end_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now: cancel what has not started, end the workers that run."""
    procs = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)
        if p.is_alive():  # pragma: no cover
            p.kill()


class _signals_raise:
    """While a sweep runs, SIGTERM is turned into KeyboardInterrupt (as SIGINT already is), so both
    end it through the same clean path; the handlers are restored after."""

    def __enter__(self) -> dict[str, str]:
        import signal
        import threading

        self.caught: dict[str, str] = {}
        self.old = {}
        if threading.current_thread() is not threading.main_thread():
            return self.caught

        def handler(signum, frame):
            self.caught["name"] = signal.Signals(signum).name
            raise KeyboardInterrupt

        for sig in (signal.SIGINT, signal.SIGTERM):
            self.old[sig] = signal.signal(sig, handler)
        return self.caught

    def __exit__(self, *exc) -> None:
        import signal

        for sig, h in self.old.items():
            signal.signal(sig, h)


def _latest(records: list[dict[str, Any]], keys: Sequence[tuple[str, str, int]]) -> list[dict[str, Any]]:
    """One record per wanted episode, in the order of ``keys``: the last completed one, else the last
    error (an episode that failed once and ran later is reported by its later run)."""
    best: dict[tuple[str, str, int], dict[str, Any]] = {}
    for r in records:
        k = (r["policy"], r["scenario"], r["seed"])
        if "error" not in r or k not in best or "error" in best[k]:
            best[k] = r
    return [best[k] for k in keys if k in best]


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, initial: int, enabled: bool):
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return _NoBar()
    return tqdm(total=total, initial=initial, unit="episode", desc="sweep")


def iter_jobs(policies: Iterable[str], names: Iterable[str], seeds: Iterable[int]) -> list[Job]:
    return [Job(p, s, k) for s in names for p in policies for k in seeds]
