"""Run policies through scenarios: one episode, or a resumable sweep across worker processes.

Records go to ``<out>/records.jsonl`` as each episode finishes (one JSON object per line);
traces, where kept, to ``<out>/traces/<policy>__<scenario>__<seed>.json``. A sweep re-run with
the same ``out`` skips the (policy, scenario, seed) triples already recorded, so an interrupted
sweep loses nothing and resumes.
"""

from __future__ import annotations

import json
import math
import os
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.metrics import PolylineDistance, summarise
from harness.policy import make_policy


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
        safe = lambda s: "".join(c if c.isalnum() or c in "-_." else "_" for c in s)  # noqa: E731
        return f"{safe(self.policy)}__{safe(self.scenario)}__{self.seed}"


def scenario_names() -> list[str]:
    import scenarios

    return list(scenarios.available())


def resolve_scenarios(spec: str | Sequence[str]) -> list[str]:
    """``"all"``, a comma-separated list, or a list; bundled names or paths to scenario files."""
    from scenarios import load

    names = scenario_names()
    items = names if spec == "all" else ([s.strip() for s in spec.split(",")] if isinstance(spec, str) else list(spec))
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


def parse_seeds(spec: str | int | Sequence[int]) -> list[int]:
    """``"0:20"`` (range), ``"1,5,9"``, an int n (0..n-1) or a list."""
    if isinstance(spec, int):
        return list(range(spec))
    if not isinstance(spec, str):
        return [int(s) for s in spec]
    try:
        if ":" in spec:
            a, b = spec.split(":")
            seeds = list(range(int(a), int(b)))
        else:
            seeds = [int(s) for s in spec.split(",") if s.strip()]
    except ValueError:
        raise ValueError(f"seeds {spec!r}: expected a range 'a:b' (b excluded) or a list '1,2,3'") from None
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
    """Run one episode; returns its record and its per-step trace."""
    from gymnasium.wrappers import TimeLimit

    from scenarios import criteria, load

    scen = load(job.scenario)
    env = TimeLimit(make_env(job.scenario), max_episode_steps=max_steps or scen.max_steps)
    policy = make_policy(job.policy)
    t_wall = time.perf_counter()
    obs, info = env.reset(seed=job.seed)
    policy.reset(obs, info)
    u = env.unwrapped
    # the path the policy follows: its own plan where it says so (PaperStack.reference_xy), else the task's route
    own = getattr(policy, "reference_xy", None)
    tracking = PolylineDistance(u.route.xy if own is None else own)
    dt = u.sim_config.dt_control_s
    trace: list[dict[str, Any]] = []
    terminated = truncated = False
    while not (terminated or truncated):
        t0 = time.perf_counter()
        action = policy.act(obs, info)
        act_ms = (time.perf_counter() - t0) * 1e3
        obs, reward, terminated, truncated, info = env.step(action)
        c, r, s = info["cart"], info["route"], info["safety"]
        timing = getattr(policy, "last_timing", None) or {}
        trace.append(
            {
                "time_s": info["time_s"],
                "x_m": c["x_m"],
                "y_m": c["y_m"],
                "heading_rad": c["heading_rad"],
                "speed_mps": c["speed_mps"],
                "steer_rad": c["steer_rad"],
                "accel_mps2": c["accel_mps2"],
                "jerk_mps3": c["jerk_mps3"],
                "steer_rate_radps": c["steer_rate_radps"],
                "odometer_m": c["odometer_m"],
                "cross_track_m": r["cross_track_m"],
                "tracking_error_m": tracking(c["x_m"], c["y_m"]),
                "s_m": r["s_m"],
                "progress": r["progress"],
                **{
                    k: s[k]
                    for k in (
                        "gap_person_m",
                        "gap_agv_m",
                        "gap_crops_m",
                        "gap_static_m",
                        "long_gap_m",
                        "long_gap_person_m",
                        "long_gap_agv_m",
                    )
                },
                "cost": info["cost"],
                "contact": info["contact"],
                "is_success": info["is_success"],
                "reward": reward,
                "act_ms": act_ms,
                "plan_ms": timing.get("plan_ms"),
                "control_ms": timing.get("control_ms"),
                "speed_limit_mps": timing.get("speed_limit_mps"),
                "speed_reason": timing.get("speed_reason"),
            }
        )
        # a policy that has given up (PaperStack.failure: "stuck: ...", "not drivable: ...") ends
        # the episode once the cart stands; the record keeps its reason
        if getattr(policy, "failure", None) and abs(c["speed_mps"]) < 1e-3 and not (terminated or truncated):
            break
    record = {
        "policy": job.policy,
        "scenario": job.scenario,
        "seed": job.seed,
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        **summarise(trace, u.route.length_m, dt),
    }
    record["timeout"] = bool(truncated and not record["success"] and not record["collision"])
    verdict = criteria.judge(job.scenario, trace, record)
    failure = getattr(policy, "failure", None)
    record["policy_failure"] = failure
    record["passed"] = verdict.passed and not failure
    record["reasons"] = list(verdict.reasons) + ([f"policy gave up: {failure}"] if failure else [])
    record["wall_s"] = time.perf_counter() - t_wall
    env.close()
    return _clean(record), [_clean(row) for row in trace]


def _worker(job: Job, out_dir: str | None) -> dict[str, Any]:
    try:
        record, trace = run_episode(job)
    except Exception as e:  # one broken episode must not lose the sweep: it is recorded as an error
        return {
            "policy": job.policy,
            "scenario": job.scenario,
            "seed": job.seed,
            "error": f"{type(e).__name__}: {e}",
            "traceback": traceback.format_exc(limit=8),
        }
    if job.keep_trace and out_dir is not None:
        tdir = Path(out_dir) / "traces"
        tdir.mkdir(parents=True, exist_ok=True)
        (tdir / f"{job.slug}.json").write_text(json.dumps(trace))
    return record


def load_records(out: str | os.PathLike) -> list[dict[str, Any]]:
    p = Path(out) / "records.jsonl"
    if not p.exists():
        return []
    rows = []
    for line in p.read_text().splitlines():
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:  # a line cut by a kill: that episode is simply redone
                continue
    return rows


def run_sweep(
    policies: Sequence[str],
    scenarios: str | Sequence[str],
    seeds: str | int | Sequence[int],
    out: str | os.PathLike,
    workers: int | None = None,
    trace: str = "first",
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every (policy, scenario, seed) not yet in ``out/records.jsonl``; return all records.

    ``trace``: ``"none"``, ``"first"`` (the first seed of each policy x scenario: enough for the
    figures) or ``"all"``.
    """
    for p in policies:
        make_policy(p)  # fail fast: an unknown name, tracker or model file is refused before any episode
    names = resolve_scenarios(scenarios)
    seed_list = parse_seeds(seeds)
    if trace not in ("none", "first", "all"):
        raise ValueError(f"trace must be 'none', 'first' or 'all', got {trace!r}")
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    done = {(r["policy"], r["scenario"], r["seed"]) for r in load_records(out_dir) if "error" not in r}
    jobs = [
        Job(p, s, seed, keep_trace=(trace == "all" or (trace == "first" and seed == seed_list[0])))
        for s in names
        for p in policies
        for seed in seed_list
    ]
    todo = [j for j in jobs if j.key not in done]
    workers = max(1, min(workers or os.cpu_count() or 1, len(todo) or 1))
    bar = _progress(len(jobs), len(jobs) - len(todo), progress)
    rec_path = out_dir / "records.jsonl"
    if rec_path.exists() and rec_path.stat().st_size:
        with open(rec_path, "rb+") as f:  # a line cut by a kill stays a line of its own
            f.seek(-1, os.SEEK_END)
            if f.read(1) != b"\n":
                f.write(b"\n")
    with open(rec_path, "a") as f:

        def write(rec: dict) -> None:
            f.write(json.dumps(rec) + "\n")
            f.flush()
            os.fsync(f.fileno())
            bar.update(1)
            if on_record:
                on_record(rec)

        if workers == 1:
            for j in todo:
                write(_worker(j, str(out_dir)))
        else:
            with ProcessPoolExecutor(max_workers=workers) as pool:
                pending = {pool.submit(_worker, j, str(out_dir)) for j in todo}
                while pending:
                    finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        write(fut.result())
    bar.close()
    return _latest(load_records(out_dir), [j.key for j in jobs])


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
