"""Train a stable-baselines3 policy on a GreenSpray env or the scenario mix; the library side of ``train.py``.

One run lives in ``runs/{env}__{algo}__{seed}__{time}/``:

- ``tb/``: TensorBoard logs (``tensorboard --logdir runs``);
- ``monitor/``: the training episodes (reward, length, ``is_success``; on the mix also
  ``scenario_id``), one CSV per env (``{rank}.monitor.csv``), or on the native vector env one for all
  its envs (``native.monitor.csv``, its header naming ``n_envs`` and each row its ``env``);
  ``monitor/from_{steps}/`` per session;
- ``checkpoints/``: ``{algo}_{steps}_steps.zip`` every ``checkpoint_every`` steps and on Ctrl-C,
  with the VecNormalize statistics (and, off-policy, the replay buffer) of the same step;
- ``best_model.zip`` (+ ``best_model.obs_norm.json``): the best policy by the periodic evaluation
  on held-out episodes; ``eval/evaluations.npz``: every evaluation (SB3's format, with successes;
  both, as the checkpoints, written whole or not at all: a temporary file renamed into place;
  a session resumed from a checkpoint sets aside those past it, and a best model of theirs:
  :func:`trim_evaluations`);
- ``final_model.zip`` (+ ``.obs_norm.json``; and, beside each model, ``.env.json``: its env options
  and recipe, see :func:`save_policy_env`), ``config.json`` (arguments and hyperparameters) and
  ``train_record.json`` (command, steps, wall time, the best evaluation and the final model's: a run
  ends with one unless the last periodic evaluation fell on its last step; an interrupted run
  records its ``last`` instead, with its step).

Hyperparameters: the ``{algo}.yaml`` entry of the env id (or ``default``), rl-zoo style; keys other
than ``n_timesteps``, ``n_envs``, ``policy``, ``normalize`` and ``env_kwargs`` go to the algorithm.
``env_kwargs`` go to every training and evaluation env's constructor (``reward`` weights,
``sensors``, ..., and for the mix its scenario ``weights``); the env's own defaults stay as they are.

Seeds: training envs start from ``TRAIN_SEED_BASE + 1000 * seed + rank`` and evaluation episodes
use ``EVAL_SEED_BASE + k``; both lie far from the small seeds ``evaluate.py`` sweeps, so no
evaluation or comparison episode was seen in training. The two ranges stay apart because a run's
seed is refused before its folder is made where they would meet (:func:`seed_problem`: ``--seed``
0..799 with up to 1000 envs; a negative one, which numpy refuses, too). A session resumed from the checkpoint at
step S > 0 seeds its envs (``+ rank``), python, numpy, torch and the action space from
:func:`session_seed` ``(seed, S)``: a hash of the run's seed and S into ``[RESUME_SEED_LOW, 2**31)``,
above every first session's and evaluation seed, so it does not replay the first session's episodes,
and the same checkpoint resumed twice gives the same session (the seed is in the journal's
``env_seed``).

Resume (``--resume RUN_DIR``, or ``latest``): the run's settings come from its folder
(:data:`RUN_SETTINGS`: algo, env, seed, hyperparameter file and ``--set`` overrides, hence the
hyperparameters and ``env_kwargs``, n_envs, vec env kind, target steps, the evaluation and checkpoint
cadences): as its last session ran with them (``train_record.json``'s journal: ``config.json``'s,
with the overrides of the sessions since; ``config.json`` alone for a run journalled before
sessions kept their settings). A setting the command line gives
(:attr:`TrainArgs.given`) overrides the run's where it can (:data:`RESUME_OVERRIDES`, each said in one
``note:`` line) and is refused where it cannot (another algo, env, seed, number of evaluation
episodes, or hyperparameter: the checkpoint's model was built with them), before anything is
written. ``config.json`` is written by the session that starts the run (step 0) and stays; each
session's own settings (``args``, with its ``overrides`` of the run's and its ``env_seed``) go to its
entry of ``train_record.json``'s ``sessions``.
"""

from __future__ import annotations

import json
import os
import random
import re
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.hyperparameters import HYPERPARAMS_DIR, load_hyperparams, merge_overrides, model_problems, override_note
from baselines.hyperparameters import policy_kwargs as _policy_kwargs
from baselines.sessions import (
    early_checkpoint_callback,
    heartbeat_callback,
    input_problems,
    interrupt_signal,
    is_interrupt,
    open_session,
    read_json_object,
    trim_monitors,
    write_record,
)
from baselines.wrappers import MIX_NAME, EpisodeList, env_slug, eval_episodes, make_env

ALGOS = ("ppo", "sac", "td3")
OFF_POLICY = ("sac", "td3")
#: what ``train.py --algo`` offers: the algorithms with a hyperparameter file (``ALGOS`` all load)
TRAINABLE_ALGOS = tuple(a for a in ALGOS if (HYPERPARAMS_DIR / f"{a}.yaml").is_file())
TRAIN_SEED_BASE = 100_000
EVAL_SEED_BASE = 900_000
RESUME_SEED_LOW = 2**20  # a resumed session's seeds lie above every first session's (and EVAL_SEED_BASE's)
EARLY_CHECKPOINT_STEPS = 10_000  # the first checkpoint: at 10% of the session's steps or this, whichever first
_META_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "env_kwargs")
#: env_kwargs that shape the training episodes only; the held-out evaluation runs without them
TRAIN_ONLY_ENV_KWARGS = ("balance", "random_start")
#: env_kwargs a policy needs to see and act as in training (written beside every saved model)
POLICY_ENV_KWARGS = ("observation", "action_mode")
VEC_ENV_KINDS = ("auto", "dummy", "subproc", "native")


@dataclass
class TrainArgs:
    """Everything a run depends on (``train.py --help`` documents each field)."""

    algo: str = "ppo"
    env: str = "mix"
    seed: int = 0
    n_timesteps: int | None = None  # None: the hyperparameter file's
    n_envs: int | None = None  # None: the hyperparameter file's
    runs_dir: str = "runs"
    run_name: str | None = None  # None: {env}__{algo}__{seed}__{unix time}
    resume: str | None = None  # a run folder, or "latest" (newest run of this env, algo and seed)
    hyperparams: str | None = None  # None: baselines/hyperparams/{algo}.yaml
    eval_every: int = 20_000  # env steps between evaluations
    n_eval_episodes: int = 16
    checkpoint_every: int = 50_000  # env steps between checkpoints
    vec_env: str = "auto"  # auto (subproc where the cores allow, else native: see make_vec_env), dummy, subproc, native
    torch_threads: int = 1
    progress_bar: bool = True
    verbose: int = 1
    extra: dict[str, Any] = field(default_factory=dict)  # hyperparameter overrides (tests, sweeps)
    #: the fields given on the command line (train.py's parse_cli sets it): on --resume those override
    #: the run's settings, the rest come from its folder; None (a library call): the fields that
    #: differ from these defaults
    given: tuple[str, ...] | None = None

    def given_fields(self) -> set[str]:
        if self.given is not None:
            return set(self.given)
        d = TrainArgs()
        return {k for k in vars(d) if k != "given" and getattr(self, k) != getattr(d, k)}

    def settings(self) -> dict[str, Any]:
        """The fields as ``config.json`` and the journal store them (without ``given``)."""
        return {k: v for k, v in asdict(self).items() if k != "given"}


#: what a resumed run takes from its folder (config.json's ``args``) unless the command line gives it
RUN_SETTINGS = ("algo", "env", "seed", "hyperparams", "extra", "n_timesteps", "n_envs", "vec_env",
                "eval_every", "n_eval_episodes", "checkpoint_every")  # fmt: skip
#: run settings a resumed session may change (noted): the rest cannot apply to the checkpoint (refused)
RESUME_OVERRIDES = ("n_timesteps", "n_envs", "vec_env", "eval_every", "checkpoint_every")
#: why a resumed run keeps each of the other settings
_KEPT_ON_RESUME = {
    "algo": "its checkpoint is a {} model",
    "env": "its model was trained on it",
    "seed": "it names the run and every session's seeds derive from it",
    "n_eval_episodes": "every evaluation of a run is on the same held-out episodes",
}


# ---------------------------------------------------------------------------------------- hyperparameters
def algo_class(algo: str):
    import stable_baselines3 as sb3

    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; valid: {', '.join(ALGOS)}")
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "td3": sb3.TD3}[algo]


# ---------------------------------------------------------------------------------------- seeding & envs
def seed_everything(seed: int, torch_threads: int = 1) -> None:
    """Python, numpy and torch, in one place (the envs get their own seeds at their first reset)."""
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(max(1, torch_threads))


def session_seed(seed: int, start_timesteps: int) -> int:
    """The seed of a session's training envs (``+ rank``; and python's, numpy's, torch's and the
    action space's when resumed): ``TRAIN_SEED_BASE + 1000 * seed`` for the session that starts the
    run; for one resumed from the checkpoint at ``start_timesteps`` a hash of (seed, start_timesteps)
    in ``[RESUME_SEED_LOW, 2**31 - 2048)``: not the first session's episodes again, the same for the
    same checkpoint."""
    if start_timesteps <= 0:
        return TRAIN_SEED_BASE + 1000 * seed
    h = int(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, int(start_timesteps)]).generate_state(1)[0])
    return RESUME_SEED_LOW + h % (2**31 - 2048 - RESUME_SEED_LOW)


def seed_problem(seed: int, n_envs: int) -> str | None:
    """Why ``seed`` cannot start a run of ``n_envs`` envs (None if it can): it must be >= 0 (numpy
    takes no negative seed), and its first session's env seeds, ``TRAIN_SEED_BASE + 1000 * seed +
    rank``, must stay below the held-out evaluation seeds (``EVAL_SEED_BASE + k``): from seed 800 they
    were the evaluation episodes themselves."""
    if isinstance(seed, bool) or not isinstance(seed, int):
        return f"--seed: must be a whole number, got {seed!r}"
    if seed < 0:
        return f"--seed {seed}: must be >= 0 (numpy, torch and the envs are seeded from it)"
    top = TRAIN_SEED_BASE + 1000 * seed + max(1, int(n_envs)) - 1
    if top >= EVAL_SEED_BASE:
        most = (EVAL_SEED_BASE - TRAIN_SEED_BASE - max(1, int(n_envs))) // 1000
        return (f"--seed {seed}: its training envs would start at seeds {TRAIN_SEED_BASE + 1000 * seed}..{top}, "
                f"which reach the held-out evaluation seeds ({EVAL_SEED_BASE}..); with {n_envs} envs --seed "
                f"must be 0..{most}")  # fmt: skip
    return None


def _env_fn(env_id: str, monitor_file: str | None, episodes=None, env_kwargs: dict[str, Any] | None = None):
    def init():
        from stable_baselines3.common.monitor import Monitor

        env = make_env(env_id, **dict(env_kwargs or {}))
        if episodes is not None:
            env = EpisodeList(env, episodes)
        keys = ("is_success", "scenario_id") if env_id == MIX_NAME else ("is_success",)
        return Monitor(env, filename=monitor_file, info_keywords=keys)

    return init


def make_vec_env(
    env_id: str,
    n_envs: int,
    kind: str = "auto",
    monitor_dir: Path | None = None,
    episodes=None,
    env_kwargs: dict[str, Any] | None = None,
):
    """``n_envs`` Monitor-wrapped envs, in subprocesses (``subproc``) or in this one (``dummy``), or
    the native vector env (``native``: every env in this process, stepped together by the compiled
    kernels of ``greenspray_env.vector``, behind one ``VecMonitor`` writing ``native.monitor.csv``: the
    episodes of all envs, its header naming ``n_envs`` and each row its ``env``).

    ``auto``: subprocesses only where the machine has a core for every env and one for the learner
    (``os.cpu_count() > n_envs``); else the native vector env. On 2 cores 8 envs in one process ran
    3.5x the env steps of 2 subprocesses (issue 16): the workers compete with the learner for the
    cores and every step's observation and info cross a pipe; the native env trains PPO 1.3x faster
    than DummyVecEnv over the same envs, with the same steps (issue 17).

    ``env_kwargs`` go to every env's constructor (rl-zoo's ``env_kwargs``), e.g. ``{"reward":
    {"harsh_accel": 0.005}}`` for other reward weights, or ``{"weights": [...]}`` for the mix.
    """
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    if kind not in VEC_ENV_KINDS:
        raise ValueError(f"vec_env must be one of {', '.join(VEC_ENV_KINDS)}, got {kind!r}")
    if monitor_dir is not None:
        monitor_dir.mkdir(parents=True, exist_ok=True)
    kind = vec_env_kind(kind, n_envs)
    if kind == "native":
        from baselines.native_vec_env import EnvIndexVecMonitor, NativeVecEnv

        def one() -> gym.Env:
            env = make_env(env_id, **dict(env_kwargs or {}))
            return EpisodeList(env, episodes) if episodes is not None else env

        keys = ("is_success", "scenario_id") if env_id == MIX_NAME else ("is_success",)
        filename = str(monitor_dir / "native") if monitor_dir else None
        return EnvIndexVecMonitor(NativeVecEnv(one, n_envs), filename=filename, info_keywords=keys)
    fns = [
        _env_fn(env_id, str(monitor_dir / str(i)) if monitor_dir else None, episodes, env_kwargs) for i in range(n_envs)
    ]
    return SubprocVecEnv([_ignoring_sigint(f) for f in fns]) if kind == "subproc" else DummyVecEnv(fns)


def _ignoring_sigint(env_fn):
    """``env_fn`` for a SubprocVecEnv worker, which then ignores SIGINT: Ctrl-C reaches the terminal's
    whole process group, and a worker that ended at it left the learner's next step a broken pipe; the
    learner stops at its next step and closes its workers (:func:`_interrupt_signals`)."""

    def init():
        import signal

        signal.signal(signal.SIGINT, signal.SIG_IGN)
        return env_fn()

    return init


def vec_env_kind(kind: str, n_envs: int, cores: int | None = None) -> str:
    """The vec env kind for ``kind``: ``auto`` is subprocesses with a core per env and one more,
    else the native vector env (every env in this process, the same steps as DummyVecEnv)."""
    if kind != "auto":
        return kind
    cores = cores if cores is not None else (os.cpu_count() or 1)
    return "subproc" if 1 < n_envs < cores else "native"


# ---------------------------------------------------------------------------------------- saving
def save_obs_norm(vec_normalize, path: str | Path) -> None:
    """The observation statistics of a VecNormalize as JSON (what :class:`SB3Policy` reads), written whole
    or not at all (:func:`write_atomically`)."""
    rms = vec_normalize.obs_rms
    text = (
        json.dumps(
            {
                "mean": np.asarray(rms.mean, float).tolist(),
                "var": np.asarray(rms.var, float).tolist(),
                "count": float(rms.count),
                "clip_obs": float(vec_normalize.clip_obs),
                "epsilon": float(vec_normalize.epsilon),
                "norm_obs": bool(vec_normalize.norm_obs),
            }
        )
    )
    write_atomically(Path(path), lambda tmp: tmp.write_text(text))


def save_with_stats(model, path_zip: Path, env_kwargs: dict[str, Any] | None = None) -> None:
    """``X.zip``, where the model's env normalises ``X.obs_norm.json`` beside it, and ``X.env.json``
    (its env options and recipe: what :class:`SB3Policy` reads)."""
    model.save(path_zip)
    vn = model.get_vec_normalize_env()
    if vn is not None:
        save_obs_norm(vn, path_zip.with_suffix(".obs_norm.json"))
    save_policy_env(env_kwargs, path_zip.with_suffix(".env.json"), norm_obs=vn is not None and bool(vn.norm_obs))


def norm_obs_of(norm: dict[str, Any] | bool | None) -> bool:
    """Whether a hyperparameter file's ``normalize`` entry normalises observations (as :func:`_normalize`)."""
    return bool(norm) and (not isinstance(norm, dict) or bool(norm.get("norm_obs", True)))


def save_policy_env(env_kwargs: dict[str, Any] | None, path: Path, norm_obs: bool) -> None:
    """``X.env.json``: the env options a policy was trained with that change what it sees or does
    (``observation``, ``action_mode``: the evaluation's adapter applies them), and under
    ``trained_with`` the rest of its recipe: whether its observations were normalised (so a model
    copied without ``X.obs_norm.json`` is refused, not run un-normalised) and its other env options
    (so an evaluation env that cannot apply them, e.g. another ``cart``, says so)."""
    kw = dict(env_kwargs or {})
    side = {k: v for k, v in kw.items() if k in POLICY_ENV_KWARGS}
    others = {k: v for k, v in kw.items() if k not in POLICY_ENV_KWARGS}
    side["trained_with"] = {"norm_obs": bool(norm_obs), "env_kwargs": others}
    Path(path).write_text(json.dumps(side, indent=2))


_CKPT = re.compile(r"^(?P<algo>[a-z0-9]+)_(?P<steps>\d+)_steps\.zip$")


def latest_checkpoint(run_dir: Path) -> tuple[Path, int] | None:
    best: tuple[Path, int] | None = None
    for p in (run_dir / "checkpoints").glob("*_steps.zip"):
        m = _CKPT.match(p.name)
        if m and (best is None or int(m["steps"]) > best[1]):
            best = (p, int(m["steps"]))
    return best


def _checkpoint_side(ckpt: Path, what: str, ext: str) -> Path:
    """SB3 CheckpointCallback naming: ``ppo_500_steps.zip`` -> ``ppo_vecnormalize_500_steps.pkl``."""
    m = _CKPT.match(ckpt.name)
    assert m is not None
    return ckpt.with_name(f"{m['algo']}_{what}_{m['steps']}_steps.{ext}")


#: the name in ``eval/`` SB3's EvalCallback writes the evaluations to, moved over ``evaluations.npz`` whole
EVALUATIONS_TMP = "evaluations.npz.tmp.npz"


def _place_evaluations(tmp: Path, npz: Path) -> None:
    """The evaluations SB3's EvalCallback has just written whole into ``tmp``, renamed over ``npz``."""
    if tmp.is_file():
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, npz)


def write_atomically(path: Path, write) -> None:
    """``write(tmp)`` into ``path``'s name + ``.tmp`` beside it, then renamed over ``path``: a kill or a
    full disk mid-write leaves the file as it was (or none), never cut off."""
    tmp = path.with_name(path.name + ".tmp")
    try:
        write(tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def save_checkpoint(model, run_dir: Path, algo: str) -> Path:
    """A checkpoint in CheckpointCallback's naming (so ``--resume`` finds it), at every checkpoint step
    and on Ctrl-C: each file written whole or not at all (:func:`write_atomically`), the VecNormalize
    statistics and the replay buffer before the model, so a model file's companions are there (a
    checkpoint cut off mid-write once made its run unresumable: EOFError)."""
    d = run_dir / "checkpoints"
    d.mkdir(parents=True, exist_ok=True)
    p = d / f"{algo}_{model.num_timesteps}_steps.zip"
    vn = model.get_vec_normalize_env()
    if vn is not None:
        write_atomically(_checkpoint_side(p, "vecnormalize", "pkl"), lambda tmp: vn.save(str(tmp)))
    if algo in OFF_POLICY:
        write_atomically(_checkpoint_side(p, "replay_buffer", "pkl"), model.save_replay_buffer)
    write_atomically(p, model.save)
    if algo in OFF_POLICY:
        prune_replay_buffers(d)
    return p


def _one_line(e: BaseException) -> str:
    return f"{type(e).__name__}: {' '.join(str(e).split())}"[:160]


def _checkpoint_problem(ckpt: Path, needs_stats: bool, off_policy: bool) -> tuple[str | None, bool]:
    """Why ``ckpt`` cannot be resumed from (None if it can), and whether that is only its replay
    buffer's absence: its model, its VecNormalize statistics (where the run normalises) and, off-policy,
    its replay buffer must each load."""
    import pickle

    from stable_baselines3.common.save_util import load_from_pkl, load_from_zip_file

    try:
        data, params, _ = load_from_zip_file(ckpt, device="cpu")
        if data is None or not params:  # (cut off, the zip module may find the zip of policy.pth inside it)
            raise ValueError("no model data or parameters in it")
    except Exception as e:  # (a zip cut off mid-write: "wasn't a zip-file")
        return f"{ckpt.name} does not load ({_one_line(e)})", False
    stats = _checkpoint_side(ckpt, "vecnormalize", "pkl")
    if needs_stats:
        if not stats.is_file():
            return f"{stats.name} is missing and the run normalises its observations", False
        try:
            with open(stats, "rb") as f:
                pickle.load(f)
        except Exception as e:
            return f"{stats.name} does not load ({_one_line(e)})", False
    if off_policy:
        buf = _checkpoint_side(ckpt, "replay_buffer", "pkl")
        if not buf.is_file():
            return f"{buf.name} is missing", True
        try:
            load_from_pkl(buf)
        except Exception as e:
            return f"{buf.name} does not load ({_one_line(e)})", False
    return None, False


def resumable_checkpoint(run_dir: Path, algo: str, needs_stats: bool) -> tuple[tuple[Path, int] | None, list[str]]:
    """The newest checkpoint of ``run_dir`` that loads whole (:func:`_checkpoint_problem`) and one line
    for each newer one passed over, naming its broken or missing file; None where the run has no
    checkpoint (killed before its first: it restarts in place). Off-policy, where no checkpoint has its
    replay buffer, the newest that is whole but for it, with a line saying its buffer starts empty.
    ``ValueError`` (one line) where checkpoints exist and none loads."""
    ckpts = sorted(((p, int(m["steps"])) for p in (run_dir / "checkpoints").glob("*_steps.zip")
                    if (m := _CKPT.match(p.name))), key=lambda c: -c[1])  # fmt: skip
    skipped: list[str] = []
    no_buffer: tuple[tuple[Path, int], int, str] | None = None
    for p, steps in ckpts:
        problem, buffer_only = _checkpoint_problem(p, needs_stats, algo in OFF_POLICY)
        if problem is None:
            return (p, steps), [f"{s}: resuming from {p.name} instead" for s in skipped]
        if buffer_only and no_buffer is None:
            no_buffer = ((p, steps), len(skipped), problem)
        skipped.append(f"checkpoints/{problem}")
    if no_buffer is not None:
        (p, steps), k, problem = no_buffer
        empty = f"checkpoints/{problem} (no checkpoint has one): {p.name} resumes with an empty replay buffer"
        return (p, steps), [f"{s}: resuming from {p.name} instead" for s in skipped[:k]] + [empty]
    if ckpts:
        raise ValueError(f"{run_dir}: no checkpoint loads whole (the newest: checkpoints/{skipped[0]}; "
                         f"{len(ckpts)} checked); restore its files, or start a new run")  # fmt: skip
    return None, []


def prune_replay_buffers(checkpoints: Path) -> list[Path]:
    """Delete every replay buffer of a checkpoint folder but the newest (a resume reads only that
    one). Each is the whole preallocated buffer, however few transitions it holds: SB3 allocates all
    ``buffer_size`` transitions up front and pickles them all, ``buffer_size * (2 * obs_dim +
    action_dim + 3) * 4`` bytes (float32: observations and next observations, actions, rewards, dones,
    timeouts), so every replay buffer of the SAC mix recipe (500k transitions of 145 observation
    values) is 590 MB, the first checkpoint's as the last's: a 500k run checkpointed every 50k kept
    6 GB. The models and statistics of every checkpoint stay (a budget sweep evaluates them).
    Returns the deleted files."""
    bufs = []
    for f in Path(checkpoints).glob("*_replay_buffer_*_steps.pkl"):
        m = re.match(r"^(?P<algo>[a-z0-9]+)_replay_buffer_(?P<steps>\d+)_steps\.pkl$", f.name)
        if m:
            bufs.append((int(m["steps"]), f))
    bufs.sort()
    gone = [f for _, f in bufs[:-1]]
    for f in gone:
        f.unlink(missing_ok=True)
    return gone


def not_a_run(folder: Path) -> None:
    """``FileNotFoundError`` in one line where ``folder`` is not a run folder: it has neither
    ``config.json`` nor ``train_record.json`` (a run's first session journals itself before anything
    else, so a run killed before its first checkpoint has one, and restarts in place)."""
    if (folder / "config.json").is_file() or (folder / "train_record.json").is_file():
        return
    runs = sorted(p.name for p in folder.iterdir() if p.is_dir() and (p / "train_record.json").is_file())
    inside = f"; it holds the runs {', '.join(runs[:3])}{', ...' if len(runs) > 3 else ''}: pass one" if runs else ""
    raise FileNotFoundError(f"not a run folder: {folder} has no config.json or train_record.json, so --resume has "
                            f"nothing to continue{inside}")  # fmt: skip


def trim_evaluations(run_dir: Path, resume_steps: int, algo: str, needs_stats: bool) -> list[str]:
    """Set aside the evaluations of ``eval/evaluations.npz`` past ``resume_steps`` (the checkpoint a
    session resumes from, 0 for a run restarted in place), as :func:`trim_monitors` does the episodes:
    into ``eval/evaluations_lost_from_{steps}_{time}.npz``. Where ``best_model.zip`` is the model of a
    set-aside evaluation (the first best of them all: EvalCallback saves a strictly better one), it is
    replaced by the checkpoint of the best evaluation kept, with that checkpoint's statistics as
    ``best_model.obs_norm.json``, where there is one at its step; else removed: the run has no best
    model until an evaluation beats the kept ones. Returns one line for each change of the best model."""
    import pickle

    npz = run_dir / "eval" / "evaluations.npz"
    if not npz.is_file():
        return []
    with np.load(npz) as f:
        d = {k: np.asarray(f[k]) for k in f.files}
    ts = d["timesteps"]
    keep = ts <= resume_steps
    if keep.all():
        return []
    means = d["results"].mean(axis=1)
    best_at = int(ts[int(np.argmax(means))])
    lost = npz.with_name(f"evaluations_lost_from_{resume_steps}_{int(time.time())}.npz")
    np.savez(lost, **{k: v[~keep] for k, v in d.items()})
    if keep.any():

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:  # (a file: np.savez would add .npz to the name)
                np.savez(f, **{k: v[keep] for k, v in d.items()})

        write_atomically(npz, write)
    else:
        npz.unlink()
    best = run_dir / "best_model.zip"
    if best_at <= resume_steps or not best.is_file():
        return []
    was = f"best_model.zip was the model evaluated at {best_at} steps, past the checkpoint at {resume_steps}"
    if keep.any():
        at = int(ts[keep][int(np.argmax(means[keep]))])
        ckpt = run_dir / "checkpoints" / f"{algo}_{at}_steps.zip"
        stats = _checkpoint_side(ckpt, "vecnormalize", "pkl")
        if ckpt.is_file() and (stats.is_file() or not needs_stats):
            write_atomically(best, lambda tmp: shutil.copyfile(ckpt, tmp))
            if stats.is_file():
                with open(stats, "rb") as f:
                    save_obs_norm(pickle.load(f), run_dir / "best_model.obs_norm.json")
            return [f"{was}: replaced by checkpoints/{ckpt.name}, of the best evaluation kept"]
        why = f"the best evaluation kept ({at} steps) has no checkpoint of its step"
    else:
        why = "no evaluation is kept"
    best.unlink()
    (run_dir / "best_model.obs_norm.json").unlink(missing_ok=True)
    return [f"{was}: removed ({why}); the run has no best model until an evaluation beats the kept ones"]


def find_run(runs_dir: Path, env_id: str, algo: str, seed: int) -> Path:
    """The newest run folder of this env, algo and seed."""
    prefix = f"{env_slug(env_id)}__{algo}__{seed}__"
    runs = sorted((p for p in runs_dir.glob(prefix + "*") if p.is_dir()), key=lambda p: p.stat().st_mtime)
    if not runs:
        raise FileNotFoundError(f"no run to resume: nothing matches {runs_dir / (prefix + '*')}")
    return runs[-1]


# ---------------------------------------------------------------------------------------- callbacks
def _checkpoint_callback(run_dir: Path, algo: str, save_freq: int):
    """Every ``save_freq`` calls, :func:`save_checkpoint` (CheckpointCallback's files, each written whole
    or not at all, the model last; only the newest replay buffer kept: :func:`prune_replay_buffers`)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Checkpoint(BaseCallback):
        def _on_step(self) -> bool:
            if self.n_calls % save_freq == 0:
                save_checkpoint(self.model, run_dir, algo)
            return True

    return Checkpoint()


class _EvalStopped(Exception):
    """A signal came during an evaluation: it stops there (not recorded) and learning with it."""


def _callbacks(args: TrainArgs, run_dir: Path, eval_env, n_envs: int, resuming: bool, caught: dict[str, str]):
    """The checkpoint and evaluation callbacks; ``caught``: :func:`_interrupt_signals`' (an evaluation
    a signal comes in stops at its next step, unrecorded)."""
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback


    npz = run_dir / "eval" / "evaluations.npz"
    npz_tmp = npz.with_name(EVALUATIONS_TMP)  # (SB3's np.savez writes here; ends in .npz: the name np.savez keeps)

    class SaveObsNorm(BaseCallback):
        """On a new best evaluation (where SB3 would save ``best_model.zip`` itself, in place): the
        evaluations first, then the model and the observation statistics beside it, each file whole or
        not at all (:func:`write_atomically`; SB3's own writes, cut off by a kill, left a broken best model
        or evaluations file in place of the last good one)."""

        def _on_step(self) -> bool:
            _place_evaluations(npz_tmp, npz)
            write_atomically(run_dir / "best_model.zip", self.model.save)
            vn = self.model.get_vec_normalize_env()
            if vn is not None:
                save_obs_norm(vn, run_dir / "best_model.obs_norm.json")
            return True

    class HeldOutEval(EvalCallback):
        """EvalCallback on the same held-out episodes every time; keeps earlier evaluations on resume."""

        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.log_path = str(npz_tmp)  # (_place_evaluations moves it over npz; SaveObsNorm saves the best model)
            if resuming and npz.exists():
                old = np.load(npz)
                self.evaluations_timesteps = list(old["timesteps"])
                self.evaluations_results = [list(r) for r in old["results"]]
                self.evaluations_length = [list(r) for r in old["ep_lengths"]]
                if "successes" in old:
                    self.evaluations_successes = [list(r) for r in old["successes"]]
                self.best_mean_reward = float(max(np.mean(r) for r in self.evaluations_results))

        def _on_step(self) -> bool:
            due = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
            if due:
                self.eval_env.env_method("rewind")
            try:
                go_on = super()._on_step()
            except _EvalStopped:
                return False
            if due:  # (not after an error: a file an interrupt cut off stays aside, never used)
                _place_evaluations(npz_tmp, npz)
            return go_on

        def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
            if "signal" in caught:  # (called at every step of an evaluation's episodes)
                raise _EvalStopped
            super()._log_success_callback(locals_, globals_)

        def evaluate_final(self) -> None:
            """An evaluation of the model as training left it, unless the last one was at its step."""
            if self.evaluations_timesteps and self.evaluations_timesteps[-1] == self.model.num_timesteps:
                return
            self.num_timesteps = self.model.num_timesteps
            freq, self.eval_freq = self.eval_freq, 1  # (n_calls % 1 == 0: the next _on_step evaluates)
            try:
                self._on_step()
            finally:
                self.eval_freq = freq

    every = lambda steps: max(1, steps // n_envs)  # noqa: E731  (callbacks count vectorised steps)
    ckpt = _checkpoint_callback(run_dir, args.algo, every(args.checkpoint_every))
    ev = HeldOutEval(
        eval_env,
        callback_on_new_best=SaveObsNorm(),
        n_eval_episodes=args.n_eval_episodes,
        eval_freq=every(args.eval_every),
        log_path=str(run_dir / "eval"),
        best_model_save_path=None,  # (SaveObsNorm writes it, atomically)
        deterministic=True,
        verbose=args.verbose,
    )
    return [ckpt, ev], ev


# ---------------------------------------------------------------------------------------- the run
def _normalize(venv, norm: dict[str, Any] | bool | None, gamma: float, training: bool):
    from stable_baselines3.common.vec_env import VecNormalize

    if not norm:
        return venv
    kw = {"norm_obs": True, "norm_reward": False, "clip_obs": 10.0} | (norm if isinstance(norm, dict) else {})
    if not training:
        kw["norm_reward"] = False
    return VecNormalize(venv, training=training, gamma=gamma, **kw)


def _eval_summary(ev, timesteps: int) -> dict[str, Any]:
    """The ``best`` evaluation and the last: ``final`` if it was of the model at ``timesteps``, else
    ``last`` (a run interrupted before its final evaluation), each with the step it was taken at."""
    if not ev.evaluations_timesteps:
        return {}

    def one(i: int) -> dict[str, Any]:
        r = {"timesteps": int(ev.evaluations_timesteps[i]), "mean_reward": float(np.mean(ev.evaluations_results[i]))}
        r["std_reward"] = float(np.std(ev.evaluations_results[i]))
        if ev.evaluations_successes:
            r["success_rate"] = float(np.mean(ev.evaluations_successes[i]))
        return r

    best = int(np.argmax([np.mean(r) for r in ev.evaluations_results]))
    n = len(ev.evaluations_timesteps)
    last = one(n - 1)
    return {"final" if last["timesteps"] == timesteps else "last": last, "best": one(best), "n_evaluations": n}


class Interrupted(KeyboardInterrupt):
    """A session a signal ended without an interrupt checkpoint: during its start-up (before it
    learned), or by a second signal (out at once); ``signal`` names it, ``message`` says so in one line."""

    def __init__(self, signal_name: str = "SIGINT", message: str = "") -> None:
        super().__init__(message)
        self.signal, self.message = signal_name, message


def _stop_on_signal(callbacks: list, caught: dict[str, str]):
    """The session's callbacks in one, which stops learning (``_on_step`` False: ``model.learn``
    returns) at the first step after a signal of :func:`_interrupt_signals`."""
    from stable_baselines3.common.callbacks import CallbackList

    class StopOnSignal(CallbackList):
        def _on_step(self) -> bool:
            if "signal" in caught:
                return False
            return super()._on_step() and "signal" not in caught

    return StopOnSignal(callbacks)


def _interrupt_signals(caught: dict[str, str]):
    """Ctrl-C (SIGINT) and SIGTERM during learning: the first sets ``caught["signal"]`` (its name, for the
    record and train.py's exit status), and learning stops at its next step (:func:`_stop_on_signal`;
    an evaluation at its next step, unrecorded), so the run saves its checkpoint. A second raises
    KeyboardInterrupt (``caught["forced"]``): out at once, without saving.

    The first signal raised KeyboardInterrupt once: inside a numba kernel of the native vector env it
    came out as a SystemError (about 1 in 4 signals), inside pymunk's cffi callbacks it was lost.

    A shell starts background jobs with SIGINT ignored (``python train.py ... &``), which would make
    ``kill -INT`` do nothing; this re-enables it. Returns the function that restores the old handlers.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def stop(signum, frame):
        name = signal.Signals(signum).name
        if "signal" in caught:
            caught["forced"] = name
            raise KeyboardInterrupt
        caught["signal"] = name
        try:  # (os.write: print() may be inside a write of its own stream here)
            os.write(2, f"\n{name}: stopping at the next env step to save a checkpoint ({name} again: stop at "
                        "once, without it)\n".encode())  # fmt: skip
        except OSError:
            pass

    old = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}

    def restore() -> None:
        for sig, handler in old.items():
            signal.signal(sig, handler)

    return restore


def _check_inputs(args: TrainArgs, hp: dict[str, Any], first_session: bool = True) -> None:
    """``ValueError`` with one line per bad hyperparameter, count, env id or env option (nothing written yet):
    the env is built once, so an id that needs options (``GreenSpray/Procedural-v0``) says so here.
    ``first_session``: the session starts the run (step 0), so its seed seeds the envs (:func:`seed_problem`)."""
    counts = {k: getattr(args, k) for k in ("n_timesteps", "n_envs", "eval_every", "n_eval_episodes",
                                            "checkpoint_every", "torch_threads")}  # fmt: skip
    problems = input_problems(algo_class(args.algo), hp, counts)
    n_envs = args.n_envs or hp.get("n_envs")
    if first_session and isinstance(n_envs, int) and not isinstance(n_envs, bool) and 1 <= n_envs:
        problem = seed_problem(args.seed, n_envs)
        if problem:
            problems.insert(0, problem)
    if "seed" in hp:  # SB3 would take it while the run folder, the record and the envs used --seed
        where = f"--set seed={args.extra['seed']}" if "seed" in args.extra else "the hyperparameter file's seed"
        problems.append(f"{where}: the run's seed is --seed (it names the run folder and seeds python, numpy, "
                        f"torch, the envs and SB3 together): pass --seed instead")
    env_kwargs = hp.get("env_kwargs")
    spaces = None
    if args.env != MIX_NAME and not (args.env.startswith("GreenSpray/") and args.env in gym.registry):
        valid = sorted(i for i in gym.registry if i.startswith("GreenSpray/"))
        what = "is not a GreenSpray env" if args.env in gym.registry else "is not a registered env"
        problems.append(f"--env {args.env} {what}; valid: {MIX_NAME}, {', '.join(valid)}")
    elif env_kwargs is None or isinstance(env_kwargs, dict):
        try:  # a wrong env id or option fails here, in this process, not in a subprocess after the folder is made
            env = make_env(args.env, **(env_kwargs or {}))
            spaces = (env.observation_space, env.action_space)
            env.close()
        except (TypeError, ValueError) as e:  # (gymnasium appends "was raised from the environment creator ...")
            msg = " ".join(str(e).split()).split(" was raised from the environment creator")[0]
            problems.append(f"env_kwargs: {msg}" if env_kwargs else f"--env {args.env}: {msg}")
    if not problems and spaces is not None:  # the policy and the model SB3 builds (baselines/hyperparameters.py)
        problems += model_problems(algo_class(args.algo), hp, int(args.n_envs or hp["n_envs"]), *spaces)
    if problems:
        raise ValueError("\n".join(problems))


def steps_per_collection(model) -> int | None:
    """The env steps one call of SB3's collection adds: a PPO rollout (``n_steps`` x envs), an
    off-policy ``train_freq`` in steps x envs (None for a ``train_freq`` in episodes)."""
    from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

    if isinstance(model, OnPolicyAlgorithm):
        return int(model.n_steps * model.n_envs)
    tf = model.train_freq
    return int(tf.frequency * model.n_envs) if tf.unit.value == "step" else None


def session_notices(algo: str, model, target: int, env_kwargs: dict[str, Any],
                    resuming: bool) -> tuple[list[str], list[str]]:  # fmt: skip
    """What a session will do that its arguments do not say, before it learns: notes (the steps
    rounded up to whole collections) and warnings (a resumed run already at its target, an
    off-policy run ending before its first gradient step, training on the test split)."""
    notes, warns = [], []
    start = int(model.num_timesteps)
    remaining = max(0, target - start)
    per = steps_per_collection(model)
    end = start + (-(-remaining // per) * per if per else remaining)
    if resuming and not remaining:
        warns.append(f"the run is at {start} steps, at or past its target of {target}: nothing to train "
                     f"(pass --n-timesteps above {start} to continue it)")
    elif per and end != target:
        what = (f"whole rollouts of {per} env steps (n_steps {model.n_steps} x {model.n_envs} envs)"
                if algo not in OFF_POLICY else
                f"{per} env steps between updates (train_freq {model.train_freq.frequency} x {model.n_envs} envs)")
        notes.append(f"--n-timesteps {target} runs {end} steps: {algo.upper()} collects {what}, "
                     "so the target is rounded up")
    if algo in OFF_POLICY and remaining and end <= model.learning_starts:
        warns.append(f"{algo.upper()} starts learning after learning_starts={model.learning_starts} steps and this "
                     f"run ends at {end}: no gradient step, the model stays its random initialisation "
                     f"(more --n-timesteps, or --set learning_starts=N below {end})")
    split = env_kwargs.get("procedural", env_kwargs.get("split"))
    if split == "test":
        warns.append("training on the test split (env_kwargs: 'test'): it holds the layouts kept for evaluation "
                     "(evaluate.py --layouts test:A:B); train on 'train'")
    return notes, warns


def _flag(name: str) -> str:
    return "--set" if name == "extra" else "--" + name.replace("_", "-")


def _stored_settings(run_dir: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """The run's settings (:data:`RUN_SETTINGS`, its resolved ``n_timesteps`` and ``n_envs``) as its
    last session (not ``failed``) ran with them (its journal entry's ``args``: the run's, with the
    overrides of that session and those before it), else its ``config.json``'s, else what its
    ``train_record.json`` holds; and the config itself."""
    config = read_json_object(run_dir / "config.json")
    stored = {k: v for k, v in (config.get("args") or {}).items() if k in RUN_SETTINGS} \
        if isinstance(config.get("args"), dict) else {}  # fmt: skip
    record = read_json_object(run_dir / "train_record.json")
    for k, rk in (("algo", "algo"), ("env", "env"), ("seed", "seed"), ("n_envs", "n_envs"),
                  ("n_timesteps", "target_timesteps")):  # fmt: skip
        if stored.get(k) is None and record.get(rk) is not None:
            stored[k] = record[rk]  # (a run without config.json: what its record says)
    for k in ("n_timesteps", "n_envs"):  # the run's resolved values (its command line's or its file's)
        if isinstance(config.get(k), int):
            stored[k] = config[k]
    for s in reversed(record.get("sessions") or []):  # (a session --n-timesteps extended: resumed as it ran)
        if isinstance(s, dict) and isinstance(s.get("args"), dict) and s.get("status") != "failed":
            stored |= {k: v for k, v in s["args"].items() if k in RUN_SETTINGS}
            stored |= {k: s[sk] for k, sk in (("n_timesteps", "target_timesteps"), ("n_envs", "n_envs"))
                       if isinstance(s.get(sk), int)}  # fmt: skip
            break
    return stored, config


def _resumed_hyperparams(args: TrainArgs, given: set[str], stored: dict[str, Any], config: dict[str, Any],
                         out: dict[str, Any]) -> tuple[dict[str, Any], list[str], dict[str, Any]]:  # fmt: skip
    """The resumed session's hyperparameters (the run's), the line refusing a ``--set`` or
    ``--hyperparams`` that changes them (if one does), and the ``n_timesteps`` / ``n_envs`` a
    ``--set`` gives (taken as ``--n-timesteps`` / ``--n-envs``). ``out``: the settings so far
    (its ``hyperparams`` and ``extra`` filled in where the run recorded no hyperparameters)."""
    hp_stored = config.get("hyperparams") if isinstance(config.get("hyperparams"), dict) else None
    algo, env = out.get("algo", args.algo), out.get("env", args.env)
    extra_given = "extra" in given and bool(args.extra)
    file_given = "hyperparams" in given and args.hyperparams != stored.get("hyperparams")
    if hp_stored is None:  # none recorded: from the file and --set the run recorded, else the command line's
        file = args.hyperparams if "hyperparams" in given or "hyperparams" not in stored else stored["hyperparams"]
        extra = dict(args.extra if extra_given or "extra" not in stored else stored["extra"])
        out["hyperparams"], out["extra"] = file, extra
        return merge_overrides(load_hyperparams(algo, env, file), extra)[0], [], {}
    if not (extra_given or file_given):
        return dict(hp_stored), [], {}
    base = merge_overrides(load_hyperparams(algo, env, args.hyperparams), dict(stored.get("extra") or {}))[0] \
        if file_given else dict(hp_stored)  # fmt: skip
    new = json.loads(json.dumps(merge_overrides(base, dict(args.extra if extra_given else {}))[0]))
    changed = [k for k in sorted(set(new) | set(hp_stored)) if k not in ("n_timesteps", "n_envs")
               and new.get(k, "(unset)") != hp_stored.get(k, "(unset)")]  # fmt: skip
    problems = []
    if changed:
        what = " and ".join(w for w, on in (("--hyperparams", file_given), ("--set", extra_given)) if on)
        diffs = "; ".join(f"{k} {hp_stored.get(k, '(unset)')!r:.40} -> {new.get(k, '(unset)')!r:.40}" for k in changed)
        problems.append(f"{what}: a resumed run keeps the hyperparameters its checkpoint's model was "
                        f"built with ({diffs}); leave {what} out, or start a new run")  # fmt: skip
    counts = {k: new[k] for k in ("n_timesteps", "n_envs")
              if k not in given and k in new and new[k] != hp_stored.get(k)}  # fmt: skip
    return dict(hp_stored), problems, counts


def resumed_args(args: TrainArgs, run_dir: Path) -> tuple[TrainArgs, dict[str, Any], dict[str, tuple[Any, Any]]]:
    """The arguments, hyperparameters and overrides (``{name: (the run's, this session's)}``, each said
    in one ``note:`` line on stderr by :func:`train`) of a session that resumes ``run_dir``: the run's
    settings (:data:`RUN_SETTINGS`, as :func:`_stored_settings` finds them: its last session's, else its
    ``config.json``'s, else the command line's), with those ``args`` gives (:meth:`TrainArgs.given_fields`)
    in their place where a resumed run can change them (:data:`RESUME_OVERRIDES`). ``ValueError`` with
    one line per given setting it cannot change (another algo, env, seed, n_eval_episodes, or
    hyperparameter: its checkpoint's model was built with them; another n_envs off-policy: its replay
    buffer holds the run's envs' transitions), before anything is written.
    The session-only options (``torch_threads``, ``progress_bar``, ``verbose``) are ``args``'."""
    stored, config = _stored_settings(run_dir)
    given = args.given_fields()
    problems: list[str] = []
    for k, why in _KEPT_ON_RESUME.items():
        if k in given and k in stored and getattr(args, k) != stored[k]:
            reason = why.format(str(stored.get("algo", "")).upper())
            problems.append(f"{_flag(k)} {getattr(args, k)}: {run_dir} was trained with {k} {stored[k]} and a "
                            f"resumed run keeps it ({reason}); leave {_flag(k)} out, or start a new run")  # fmt: skip
    out = {k: stored[k] for k in RUN_SETTINGS if k in stored}
    if problems:  # (another algo or env: its hyperparameters are not comparable)
        raise ValueError("\n".join(problems))
    hp, problems, counts = _resumed_hyperparams(args, given, stored, config, out)
    if problems:
        raise ValueError("\n".join(problems))
    args, given = replace(args, **counts), given | set(counts)  # (--set n_timesteps=N: as --n-timesteps N)
    overrides: dict[str, tuple[Any, Any]] = {}
    for k in RESUME_OVERRIDES:
        if k in given and getattr(args, k) is not None:
            if k in out and getattr(args, k) != out[k]:
                overrides[k] = (out[k], getattr(args, k))
            out[k] = getattr(args, k)
    if "n_envs" in overrides and out.get("algo", args.algo) in OFF_POLICY:
        was, now = overrides["n_envs"]
        raise ValueError(f"--n-envs {now}: {run_dir} is a {str(out.get('algo', args.algo)).upper()} run of {was} "
                         f"envs and its replay buffer holds {was} envs' transitions a step; leave --n-envs out, or "
                         "start a new run")  # fmt: skip
    return replace(args, **out, given=tuple(sorted(given))), hp, overrides


def _known_algo(algo: str) -> None:
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; valid: {', '.join(ALGOS)}")


def _remove_cut_off_files(run_dir: Path) -> None:
    """The temporary files of :func:`write_atomically` (checkpoints, the best model and its statistics)
    and of the evaluations (:data:`EVALUATIONS_TMP`) a kill left: cut off, never used."""
    for tmp in (*(run_dir / "checkpoints").glob("*_steps.*.tmp"), *run_dir.glob("best_model.*.tmp"),
                run_dir / "eval" / EVALUATIONS_TMP):  # fmt: skip
        tmp.unlink(missing_ok=True)


def train(args: TrainArgs, extra_callbacks: list | None = None) -> Path:
    """Run (or resume) one training; returns the run folder. Ctrl-C saves a checkpoint and the final model;
    a session that fails after its folder is made is journalled ``failed`` (with its error).

    A resume (``args.resume``) continues with the run's own settings, those ``args`` gives in their
    place where they can apply (:func:`resumed_args`); config.json stays as the run's first session
    wrote it."""
    runs_dir = Path(args.runs_dir)
    overrides: dict[str, tuple[Any, Any]] = {}
    if args.resume:
        run_dir = find_run(runs_dir, args.env, args.algo, args.seed) if args.resume == "latest" else Path(args.resume)
        if not run_dir.is_dir():
            raise FileNotFoundError(f"no checkpoint in {run_dir}: the run folder does not exist")
        not_a_run(run_dir)  # (a folder this would have started a new run in: an evaluate.py output, a runs root)
        args, hp, overrides = resumed_args(args, run_dir)  # (refuses what cannot apply, before any write)
        _known_algo(args.algo)
        # the newest checkpoint that loads whole (None: killed before its first checkpoint, restarted in place)
        found, skipped = resumable_checkpoint(run_dir, args.algo, needs_stats=bool(hp.get("normalize")))
        _check_inputs(args, hp, first_session=found is None)
    else:
        _known_algo(args.algo)
        hp, changed = merge_overrides(load_hyperparams(args.algo, args.env, args.hyperparams), dict(args.extra))
        _check_inputs(args, hp)  # every bad value in one line each, before anything is written
        if changed:  # (--set merges into the entry's tables: what it changed, in one line)
            print(f"note: {override_note(changed)}", file=sys.stderr)
        name = args.run_name or f"{env_slug(args.env)}__{args.algo}__{args.seed}__{int(time.time())}"
        run_dir = runs_dir / name
        if run_dir.exists() and latest_checkpoint(run_dir) is not None:
            raise FileExistsError(f"{run_dir} exists; pass --resume {run_dir} to continue it")
        found, skipped = None, []  # a new folder, or one with no checkpoint to lose: started (again) in place
    n_timesteps = int(args.n_timesteps or hp["n_timesteps"])
    n_envs = int(args.n_envs or hp["n_envs"])
    for k, (was, now) in overrides.items():  # (said whatever --verbose: the run's own settings change)
        print(f"note: {_flag(k)} {now} overrides the run's {was}", file=sys.stderr)
    for line in skipped:  # (a checkpoint cut off mid-write by an older version, or damaged since)
        print(f"note: {line}", file=sys.stderr)
    run_dir.mkdir(parents=True, exist_ok=True)
    _remove_cut_off_files(run_dir)
    command = " ".join(["python", "train.py", *sys.argv[1:]]) if sys.argv[0].endswith("train.py") else None
    start = found[1] if found else 0
    trim_monitors(run_dir, start, n_envs)  # no episode past the checkpoint stays logged
    for line in trim_evaluations(run_dir, start, args.algo, needs_stats=bool(hp.get("normalize"))):  # nor evaluation
        print(f"note: {line}", file=sys.stderr)
    own = {"args": args.settings(), "target_timesteps": n_timesteps, "env_seed": session_seed(args.seed, start)}
    if overrides:
        own["overrides"] = {k: {"run": was, "session": now} for k, (was, now) in overrides.items()}
    journal = open_session(run_dir, command, start, n_envs, own)
    try:
        return _run_session(args, hp, run_dir, found, journal, command, n_timesteps, n_envs, extra_callbacks)
    except BaseException as e:  # the journal must not say "running" of a session that ended here
        session = journal["sessions"][-1]
        interrupt = is_interrupt(e)  # (Ctrl-C in start-up; a KeyboardInterrupt out of a numba kernel: SystemError)
        if interrupt and not isinstance(e, Interrupted):  # (SIGTERM: train.py's sigterm_as_interrupt)
            name = interrupt_signal(e)
            e = Interrupted(name, f"interrupted ({name}) in start-up, before it learned: nothing to save; "
                                  f"--resume {run_dir} starts the session again")  # fmt: skip
        if session.get("status") == "running":
            if interrupt:
                session["status"] = journal["status"] = "interrupted"
                session["signal"] = journal["signal"] = e.signal
            else:
                session["status"] = journal["status"] = "failed"
                session["error"] = f"{type(e).__name__}: {' '.join(str(e).split())}"[:500]
            write_record(run_dir, journal)
        if interrupt:
            raise e from None
        raise


def _run_session(args: TrainArgs, hp: dict[str, Any], run_dir: Path, found: tuple[Path, int] | None,
                 journal: dict[str, Any], command: str | None, n_timesteps: int, n_envs: int,
                 extra_callbacks: list | None) -> Path:  # fmt: skip
    """The session :func:`train` opened in ``journal``: the envs, the model, learning, saving, the record."""
    from stable_baselines3.common.vec_env import VecNormalize

    start = found[1] if found else 0
    seed = session_seed(args.seed, start)  # (resumed: not the first session's episodes again; see its doc)
    seed_everything(args.seed if not start else seed, args.torch_threads)
    gamma = float(hp.get("gamma", 0.99))
    env_kwargs = dict(hp.get("env_kwargs") or {})
    venv = make_vec_env(
        args.env, n_envs, args.vec_env, run_dir / "monitor" / f"from_{found[1] if found else 0}", env_kwargs=env_kwargs
    )
    venv.seed(seed)
    venv.action_space.seed(args.seed if not start else seed)
    episodes = eval_episodes(args.env, args.n_eval_episodes, EVAL_SEED_BASE)
    # the evaluation uses the training env_kwargs too: the best model is picked by the reward it trained on
    eval_kwargs = {k: v for k, v in env_kwargs.items() if k not in TRAIN_ONLY_ENV_KWARGS}
    # the same kind of vec env as training's (dummy for subproc): EvalCallback syncs the normalisation
    # statistics by walking both wrapper chains in step, and the native env's VecMonitor is one more link
    eval_kind = "native" if vec_env_kind(args.vec_env, n_envs) == "native" else "dummy"
    eval_env = _normalize(
        make_vec_env(args.env, 1, eval_kind, None, episodes, eval_kwargs), hp.get("normalize"), gamma, False
    )
    cls = algo_class(args.algo)
    if found:
        ckpt, steps = found
        stats = _checkpoint_side(ckpt, "vecnormalize", "pkl")
        if stats.exists():
            venv = VecNormalize.load(str(stats), venv)
        model = cls.load(ckpt, env=venv, device="cpu", tensorboard_log=str(run_dir / "tb"))
        buf = _checkpoint_side(ckpt, "replay_buffer", "pkl")
        if args.algo in OFF_POLICY and buf.exists():
            model.load_replay_buffer(buf)
        if args.verbose:
            print(f"resuming {run_dir} from {ckpt.name} ({model.num_timesteps} steps) with its settings: "
                  f"{args.algo} on {args.env}, seed {args.seed}, {n_envs} envs ({vec_env_kind(args.vec_env, n_envs)}), "
                  f"target {n_timesteps} steps")
    else:
        venv = _normalize(venv, hp.get("normalize"), gamma, True)
        kwargs = {k: v for k, v in hp.items() if k not in _META_KEYS}
        kwargs["policy_kwargs"] = _policy_kwargs(kwargs.get("policy_kwargs"))
        model = cls(
            hp.get("policy", "MlpPolicy"),
            venv,
            tensorboard_log=str(run_dir / "tb"),
            device="cpu",
            verbose=max(0, args.verbose - 1),
            **kwargs,
        )
    if not found or not (run_dir / "config.json").is_file():  # the run's settings, from the session that starts
        # it (a resumed session's own are in its journal entry); the checkpoints read config.json
        (run_dir / "config.json").write_text(
            json.dumps({"args": args.settings(), "hyperparams": hp, "n_timesteps": n_timesteps, "n_envs": n_envs},
                       indent=2)  # fmt: skip
        )
    save_policy_env(env_kwargs, run_dir / "best_model.env.json", norm_obs_of(hp.get("normalize")))
    caught: dict[str, str] = {}  # (_interrupt_signals': the signal that stops learning)
    callbacks, ev = _callbacks(args, run_dir, eval_env, n_envs, resuming=found is not None, caught=caught)
    start_steps = model.num_timesteps
    remaining = max(0, n_timesteps - model.num_timesteps)
    notes, warns = session_notices(args.algo, model, n_timesteps, env_kwargs, resuming=found is not None)
    for msg in notes if args.verbose else []:
        print(f"note: {msg}", file=sys.stderr)
    for msg in warns:
        print(f"warning: {msg}", file=sys.stderr)
    t0 = time.perf_counter()
    # the first checkpoint comes early (10% of the run or 10k steps, whichever first), so a kill loses little
    early = start_steps + max(1, min(remaining // 10, EARLY_CHECKPOINT_STEPS))
    if early < start_steps + args.checkpoint_every:
        callbacks.append(early_checkpoint_callback(lambda m: save_checkpoint(m, run_dir, args.algo), early))
    callbacks.append(heartbeat_callback(run_dir, journal, t0))
    restore = _interrupt_signals(caught)
    try:
        return _learn_and_save(args, model, ev, run_dir, venv, eval_env, caught, journal, command,
                               callbacks + list(extra_callbacks or []), n_timesteps, n_envs, start_steps,
                               remaining, env_kwargs, warns, t0)  # fmt: skip
    except BaseException as e:
        if caught.get("forced") and is_interrupt(e):  # a second signal: out at once
            raise Interrupted(caught["forced"], f"{caught['forced']} again at {model.num_timesteps} steps: stopped at "
                              f"once, without saving; --resume {run_dir} continues from its last checkpoint") from None
        raise
    finally:
        restore()


def _learn_and_save(args: TrainArgs, model, ev, run_dir: Path, venv, eval_env, caught: dict[str, str],
                    journal: dict[str, Any], command: str | None, callbacks: list, n_timesteps: int, n_envs: int,
                    start_steps: int, remaining: int, env_kwargs: dict[str, Any], warns: list[str],
                    t0: float) -> Path:  # fmt: skip
    """Learning (until its target or a signal: :func:`_interrupt_signals`), the checkpoint, the final
    model and the record, of :func:`_run_session`."""
    try:
        model.learn(
            total_timesteps=remaining,
            callback=_stop_on_signal(callbacks, caught),
            tb_log_name=args.algo,
            reset_num_timesteps=False,
            progress_bar=args.progress_bar,
        )
        if "signal" not in caught:  # the final model's own evaluation (the periodic ones need not be at the end)
            ev.evaluate_final()
    except (KeyboardInterrupt, SystemError, EOFError, BrokenPipeError, ConnectionResetError) as e:
        broken_pipe = "signal" in caught and isinstance(e, EOFError | BrokenPipeError | ConnectionResetError)
        if caught.get("forced") or not (is_interrupt(e) or broken_pipe):
            raise  # (a second signal; an error of no signal's)
        # a KeyboardInterrupt of no signal of ours (raised by code) saves as a signal does; subprocess workers
        # a signal to the whole process group ended leave a broken pipe: the model is whole, it saves
        caught.setdefault("signal", "SIGINT")
    interrupted = "signal" in caught
    if interrupted:
        p = save_checkpoint(model, run_dir, args.algo)
        print(f"\ninterrupted at {model.num_timesteps} steps: saved {p}; continue with --resume {run_dir}")
    wall_s = time.perf_counter() - t0
    if not interrupted:  # (Ctrl-C saved one already) so that --resume with more steps continues a finished run
        save_checkpoint(model, run_dir, args.algo)
    save_with_stats(model, run_dir / "final_model.zip", env_kwargs)
    record = {
        "command": command,
        "algo": args.algo,
        "env": args.env,
        "seed": args.seed,
        "n_envs": n_envs,
        "target_timesteps": n_timesteps,
        "timesteps": int(model.num_timesteps),
        "timesteps_this_session": int(model.num_timesteps - start_steps),
        "wall_s_this_session": round(wall_s, 1),
        "steps_per_s": round((model.num_timesteps - start_steps) / max(wall_s, 1e-9), 1),
        "interrupted": interrupted,
        "eval": _eval_summary(ev, int(model.num_timesteps)),
        "eval_seeds": f"{EVAL_SEED_BASE}..{EVAL_SEED_BASE + args.n_eval_episodes - 1}",
    }
    if warns:  # (what the console said before learning, kept with the run)
        record["warnings"] = warns
    if record["eval"] and not (run_dir / "best_model.zip").is_file():  # (its model was past a kill's checkpoint)
        record["eval"]["best_model"] = None
    session = journal["sessions"][-1]  # this session in the journal (earlier ones, killed ones marked, before it)
    session.update(
        status="interrupted" if interrupted else "finished",
        timesteps=record["timesteps"],
        wall_s_this_session=record["wall_s_this_session"],
    )
    if interrupted:  # (a KeyboardInterrupt with no handler of ours: Ctrl-C)
        session["signal"] = record["signal"] = caught.get("signal", "SIGINT")
    record["sessions"] = journal["sessions"]
    record["status"] = session["status"]
    record["wall_s_total"] = round(sum(s.get("wall_s_this_session", 0.0) for s in record["sessions"]), 1)
    record["steps_lost_to_kills"] = sum(s.get("steps_lost", 0) for s in record["sessions"])
    write_record(run_dir, record)
    for e in (venv, eval_env):
        try:
            e.close()
        except (EOFError, BrokenPipeError, ConnectionResetError):  # workers already gone after Ctrl-C
            pass
    return run_dir
