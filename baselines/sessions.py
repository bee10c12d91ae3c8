"""What makes a training run survive kills and bad input (issue 15): the checks of a run's inputs
before its folder is made, the session journal in ``train_record.json``, and the trimming of the
Monitor files of a session that was killed after its last checkpoint.

* **Inputs.** :func:`input_problems` checks every hyperparameter (a key the algorithm or the
  meta keys know; the type of its default; the range its meaning allows: ``gamma`` in (0, 1],
  ``batch_size`` >= 1, ...) and the run's counts, and returns one line per problem; the env id and
  ``env_kwargs`` are checked by building the env once. Nothing is written before they pass.
* **Journal.** Each session appends itself to ``train_record.json``'s ``sessions`` as ``running``
  when it starts and updates its step count every :data:`HEARTBEAT_STEPS` steps. A session that
  finds an earlier one still ``running`` knows it was killed (SIGKILL, a lost machine): it marks it
  ``killed`` with ``reached_timesteps`` (its last heartbeat) and ``steps_lost`` (those past the
  checkpoint this session resumes from, at least). A session that raises after its folder is made
  is marked ``failed``, with its ``error``. Each entry also holds the session's own settings
  (``args``: those it ran with, the run's unless its command line overrode them; ``target_timesteps``;
  ``env_seed``; ``overrides``: ``{name: {"run": ..., "session": ...}}`` where it changed the run's):
  the run's ``config.json`` stays as its first session wrote it.
* **Monitor files.** A session resumed from checkpoint C writes ``monitor/from_C/``. The episodes
  earlier sessions logged past C are moved out of ``monitor/from_*`` (into ``*.monitor.csv.lost``
  beside them, or a whole ``lost_from_*`` folder), so the monitor files of a run never overlap. The
  step an episode ended at is counted with the envs of the session that logged it, per file kind:
  one env's ``{rank}.monitor.csv``, or the native vector env's one ``native.monitor.csv`` of all its
  envs (:func:`episode_end_steps`).
"""

from __future__ import annotations

import csv
import inspect
import json
import math
import time
from pathlib import Path
from typing import Any

HEARTBEAT_STEPS = 500  # env steps between the journal's updates of a running session

#: (low, high, integer) of the hyperparameters whose meaning bounds them (None: no bound that side)
_RANGES: dict[str, tuple[float | None, float | None, bool]] = {
    "n_timesteps": (1, None, True),
    "n_envs": (1, 1024, True),
    "n_steps": (1, None, True),
    "batch_size": (1, None, True),
    "n_epochs": (1, None, True),
    "buffer_size": (1, None, True),
    "learning_starts": (0, None, True),
    "policy_delay": (1, None, True),
    "gamma": (1e-9, 1.0, False),
    "gae_lambda": (0.0, 1.0, False),
    "tau": (1e-9, 1.0, False),
    "learning_rate": (1e-12, 1.0, False),
    "clip_range": (1e-9, None, False),
    "vf_coef": (0.0, None, False),
    "max_grad_norm": (1e-12, None, False),
    "target_kl": (1e-12, None, False),
    "target_policy_noise": (0.0, None, False),
    "target_noise_clip": (0.0, None, False),
}
_META = {"n_timesteps": 1, "n_envs": 1, "policy": "MlpPolicy", "normalize": False, "env_kwargs": {}}


def is_interrupt(e: BaseException | None) -> bool:
    """Whether ``e`` is a KeyboardInterrupt, or the SystemError a numba dispatcher (or another C
    function) turns one raised inside it into ("... returned a result with an exception set")."""
    seen: set[int] = set()
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        if not isinstance(e, SystemError):
            return False
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


#: the signal :func:`sigterm_as_interrupt`'s handler turned into a KeyboardInterrupt (its name)
_START_UP_SIGNAL: dict[str, str] = {}


def sigterm_as_interrupt() -> None:
    """SIGTERM in a training's start-up (the imports, building the envs and the model) as Ctrl-C there: a
    KeyboardInterrupt, so the run ends in one line, exit 143, its journal ``interrupted`` (the default
    action ended the process at once and left the journal ``running``, marked ``killed`` by the next
    session). train.py installs it before its imports; while learning, ``training._interrupt_signals``'
    handlers stand in for it (and put it back after). :func:`interrupt_signal` names the signal."""
    import signal

    def handler(signum, frame):
        _START_UP_SIGNAL["signal"] = signal.Signals(signum).name
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def interrupt_signal(e: BaseException) -> str:
    """The name of the signal an interrupt ``e`` (:func:`is_interrupt`) came from: its own (a
    ``training.Interrupted``'s ``signal``), SIGTERM where :func:`sigterm_as_interrupt`'s handler raised
    it, else SIGINT (Ctrl-C)."""
    return getattr(e, "signal", None) or _START_UP_SIGNAL.get("signal", "SIGINT")


def read_json_object(path: Path) -> dict[str, Any]:
    """The JSON object in ``path``, or {} where the file is missing, unreadable or not an object."""
    try:
        d = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    return d if isinstance(d, dict) else {}


def _number_problem(key: str, v: Any, integer: bool) -> str | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return f"{key}: must be a {'whole number' if integer else 'number'}, got {type(v).__name__} {v!r:.60}"
    if integer and not isinstance(v, int):
        return f"{key}: must be a whole number, got {v!r}"
    if not math.isfinite(v):
        return f"{key}: must be finite, got {v!r}"
    lo, hi, _ = _RANGES.get(key, (None, None, integer))
    if lo is not None and v < lo:
        return f"{key}: must be >= {lo:g}, got {v!r}"
    if hi is not None and v > hi:
        return f"{key}: must be <= {hi:g}, got {v!r}"
    return None


def _value_problem(key: str, v: Any, default: Any) -> str | None:
    """``v`` against the meaning of ``key`` (its range) and the type of the algorithm's default."""
    if key == "ent_coef" and isinstance(v, str):
        return None if v == "auto" or v.startswith("auto_") else f"ent_coef: a number >= 0 or 'auto', got {v!r:.60}"
    if key == "train_freq" and isinstance(v, list):
        ok = len(v) == 2 and isinstance(v[0], int) and not isinstance(v[0], bool) and v[0] >= 1
        return None if ok and v[1] in ("step", "episode") else f"train_freq: N or [N, 'step'|'episode'], got {v!r}"
    if key == "gradient_steps" and v == -1:
        return None
    if key in _RANGES:
        if v is None and default is None:
            return None
        return _number_problem(key, v, _RANGES[key][2])
    if isinstance(default, bool):
        return None if isinstance(v, bool) else f"{key}: must be true or false, got {v!r:.60}"
    if isinstance(default, int | float) and not (v is None and default is None):
        problem = _number_problem(key, v, isinstance(default, int) and key != "ent_coef")
        if problem is None and v < 0 and key not in ("gradient_steps", "seed"):
            return f"{key}: must be >= 0, got {v!r}"
        return problem
    if isinstance(default, dict) and v is not None and not isinstance(v, dict):
        return f"{key}: must be a table of options, got {type(v).__name__} {v!r:.60}"
    if isinstance(default, str) and not isinstance(v, str):
        return f"{key}: must be a string, got {type(v).__name__} {v!r:.60}"
    return None


def input_problems(algo_cls, hp: dict[str, Any], counts: dict[str, Any]) -> list[str]:
    """One line per problem of the hyperparameters ``hp`` of ``algo_cls`` and the run's ``counts``
    (``n_timesteps``, ``eval_every``, ... as given on the command line)."""
    params = {
        n: p.default
        for n, p in inspect.signature(algo_cls.__init__).parameters.items()
        if n not in ("self", "policy", "env", "kwargs", "device", "tensorboard_log", "verbose", "_init_setup_model")
    }
    problems = []
    for key, v in hp.items():
        if key in _META:
            if key in ("n_timesteps", "n_envs"):
                p = _number_problem(key, v, True)
            elif key == "policy":
                p = None if isinstance(v, str) else f"policy: must be a policy name, got {v!r:.60}"
            elif key == "normalize":
                p = None if isinstance(v, bool | dict) else f"normalize: true, false or a table, got {v!r:.60}"
            else:
                p = None if isinstance(v, dict) else f"env_kwargs: must be a table of env options, got {v!r:.60}"
        elif key not in params:
            valid = ", ".join(sorted(k for k in [*params, *_META] if k != "seed"))  # (seed: --seed, refused here)
            p = f"{key}: unknown hyperparameter for {algo_cls.__name__} (valid: {valid})"
        else:
            default = params[key]
            p = _value_problem(key, v, None if default is inspect.Parameter.empty else default)
        if p:
            problems.append(p)
    for key, v in counts.items():
        if v is not None:
            p = _number_problem(key, v, True)
            if p is None and v < 1:
                p = f"{key}: must be >= 1, got {v!r}"
            if p:
                problems.append(p)
    return problems


# ---------------------------------------------------------------------------------------- the journal
def read_record(run_dir: Path) -> dict[str, Any]:
    p = run_dir / "train_record.json"
    if not p.is_file():
        return {}
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:  # cut short by a kill while it was written
        return {}


def write_record(run_dir: Path, record: dict[str, Any]) -> None:
    """Write ``train_record.json`` whole or not at all (through a temporary file)."""
    tmp = run_dir / "train_record.json.tmp"
    tmp.write_text(json.dumps(record, indent=2))
    tmp.replace(run_dir / "train_record.json")


def open_session(run_dir: Path, command: str | None, start_timesteps: int, n_envs: int,
                 settings: dict[str, Any] | None = None) -> dict[str, Any]:  # fmt: skip
    """The record with the earlier sessions (a ``running`` one marked ``killed``) and this one appended
    (with ``settings``: the session's own arguments, target, env seed and overrides of the run's)."""
    record = read_record(run_dir)
    sessions = list(record.get("sessions") or ([] if not record else [_legacy_session(record)]))
    for s in sessions:
        if s.get("status") == "running":
            s["status"] = "killed"
            s["reached_timesteps"] = int(s.get("timesteps", s.get("start_timesteps", 0)))
            s["resumed_from_timesteps"] = start_timesteps
            s["steps_lost"] = max(0, s["reached_timesteps"] - start_timesteps)
    sessions.append(
        {
            "command": command,
            "status": "running",
            "start_timesteps": start_timesteps,
            "timesteps": start_timesteps,
            "n_envs": n_envs,
            "started_unix": round(time.time(), 1),
            "wall_s_this_session": 0.0,
        }
        | dict(settings or {})
    )
    record["sessions"] = sessions
    record["status"] = "running"
    write_record(run_dir, record)
    return record


def _legacy_session(old: dict[str, Any]) -> dict[str, Any]:
    """A record written before the journal existed, as its one finished session."""
    return {k: old[k] for k in ("command", "timesteps", "wall_s_this_session") if k in old} | {"status": "finished"}


def heartbeat_callback(run_dir: Path, record: dict[str, Any], t0: float):
    """An SB3 callback that keeps this session's step count in the journal up to date."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Heartbeat(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self._last = -HEARTBEAT_STEPS

        def _on_step(self) -> bool:
            if self.num_timesteps - self._last >= HEARTBEAT_STEPS:
                self._last = self.num_timesteps
                s = record["sessions"][-1]
                s["timesteps"] = int(self.num_timesteps)
                s["wall_s_this_session"] = round(time.perf_counter() - t0, 1)
                write_record(run_dir, record)
            return True

    return Heartbeat()


def early_checkpoint_callback(save, at_steps: int):
    """An SB3 callback that calls ``save(model)`` once, when the run reaches ``at_steps``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class EarlyCheckpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.done = False

        def _on_step(self) -> bool:
            if not self.done and self.num_timesteps >= at_steps:
                self.done = True
                save(self.model)
            return True

    return EarlyCheckpoint()


# ---------------------------------------------------------------------------------------- monitor files
NATIVE_MONITOR = "native.monitor.csv"  # the VecMonitor file of the native vector env (all its envs')


def _monitor_file(f: Path) -> tuple[dict[str, Any], list[str], list[str], list[list[str]]]:
    """A Monitor CSV as (its JSON header, the two header lines, the row lines, the rows' fields)."""
    lines = f.read_text().splitlines()
    head, rows = lines[:2], [r for r in lines[2:] if r.strip()]
    try:
        meta = json.loads(head[0][1:]) if head and head[0].startswith("#") else {}
    except json.JSONDecodeError:
        meta = {}
    return meta if isinstance(meta, dict) else {}, head, rows, list(csv.reader(rows))


def _session_n_envs(record: dict[str, Any], start: int, folder: Path, default: int) -> int:
    """The envs of the session that wrote ``monitor/from_{start}``: the journal's (the last session
    that started at ``start``: one restarted in place rewrote the folder), else one per per-env file."""
    for s in reversed(record.get("sessions") or []):
        if s.get("start_timesteps") == start and isinstance(s.get("n_envs"), int) and s["n_envs"] >= 1:
            return s["n_envs"]
    ranks = [int(p.name.split(".")[0]) for p in folder.glob("*.monitor.csv") if p.name.split(".")[0].isdigit()]
    return max(ranks) + 1 if ranks else default


def episode_end_steps(f: Path, start: int, n_envs: int) -> list[int]:
    """The run step at which each episode of the Monitor file ``f`` (of a session that started at
    run step ``start`` with ``n_envs`` envs, stepped together) ended.

    * A per-env ``Monitor`` file (``{rank}.monitor.csv``: one env's episodes, one after the other):
      after ``L`` steps of its env (the running sum of ``l``) the run is at ``start + n_envs * L``.
      Exact.
    * A ``VecMonitor`` file naming its ``n_envs`` in its header and each row's ``env``
      (:class:`baselines.native_vec_env.EnvIndexVecMonitor`): the same, with ``L`` the running sum
      over the rows of that row's env. Exact; ``n_envs`` is the file's.
    * A ``VecMonitor`` file without them (``native.monitor.csv`` written before they were recorded):
      the rows of all envs, in the order they ended. After ``k`` vector steps the run is at
      ``start + n_envs * k``, and the row's episode took ``l`` of those steps, the rows before it at
      most ``n_envs * k`` together (the episodes still running then are in no row): so ``k`` is at
      least the largest ``l`` so far and the running sum of ``l`` over ``n_envs``. A lower bound:
      an episode it puts past a step ended past it; one it puts before may have ended a little after.
    """
    meta, head, _, rows = _monitor_file(f)
    if len(head) < 2:
        return []
    cols = next(csv.reader([head[1]]))
    lengths = [int(float(r[cols.index("l")])) for r in rows]
    file_envs = meta.get("n_envs")
    if isinstance(file_envs, int) and not isinstance(file_envs, bool) and file_envs >= 1:
        n_envs = file_envs  # (a VecMonitor file that says how many envs' episodes it holds)
        if "env" in cols:
            done = [0] * file_envs
            ends = []
            for r, n in zip(rows, lengths, strict=True):
                i = int(r[cols.index("env")])
                done[i] += n
                ends.append(start + file_envs * done[i])
            return ends
    if f.name == NATIVE_MONITOR or file_envs is not None:
        ends, total, longest = [], 0, 0
        for n in lengths:
            total, longest = total + n, max(longest, n)
            ends.append(start + n_envs * max(longest, -(-total // n_envs)))
        return ends
    ends, done = [], 0
    for n in lengths:
        done += n
        ends.append(start + n_envs * done)
    return ends


def trim_monitors(run_dir: Path, resume_steps: int, n_envs: int) -> int:
    """Move out of ``monitor/from_*`` every episode logged past ``resume_steps``; returns how many.

    The episodes that ended at or before ``resume_steps`` (the checkpoint's step count) stay; the
    step each ended at is :func:`episode_end_steps`'s, for per-env Monitor files and the native vector
    env's one VecMonitor file alike, with the envs of the session that wrote the folder (the journal
    says; ``n_envs`` only where nothing does)."""
    moved = 0
    mon = run_dir / "monitor"
    record = read_record(run_dir)
    for session in sorted(mon.glob("from_*")) if mon.is_dir() else []:
        try:
            start = int(session.name.split("_", 1)[1])
        except ValueError:
            continue
        if start >= resume_steps:
            target = mon / f"lost_{session.name}_{int(time.time())}"
            moved += sum(len(_monitor_file(f)[2]) for f in session.glob("*.monitor.csv"))
            session.rename(target)
            continue
        n_session = _session_n_envs(record, start, session, n_envs)
        for f in session.glob("*.monitor.csv"):
            _, head, rows, _ = _monitor_file(f)
            if len(head) < 2:
                continue
            ends = episode_end_steps(f, start, n_session)
            keep = [r for r, end in zip(rows, ends, strict=True) if end <= resume_steps]
            lost = [r for r, end in zip(rows, ends, strict=True) if end > resume_steps]
            if lost:
                f.write_text("\n".join(head + keep) + "\n")
                with open(f.with_name(f.name + ".lost"), "a") as out:
                    out.write("\n".join((head if out.tell() == 0 else []) + lost) + "\n")
                moved += len(lost)
    return moved
