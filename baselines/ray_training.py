"""Training on a Ray cluster: one run per seed as a Ray task, and a small Ray Tune search.

* :func:`train_seeds`: ``train.py --backend ray --seeds 0:5`` runs :func:`baselines.training.train`
  once per seed, each as a Ray task (``cpus_per_run`` CPUs, default the run's ``n_envs``). A run
  writes its folder on the worker's disk; the folder comes back to the driver as data (a tar
  archive) and is unpacked under ``runs_dir`` as ``train.py`` would have written it here. No shared
  disk is assumed.
* :func:`tune_search`: ``train.py --backend ray --tune N`` samples N configurations from the search
  space of ``{algo}_search.yaml`` (rl-zoo style: one entry per env id, or ``default``; see
  :func:`load_search_space`), trains each with the env's hyperparameters overridden by the sample,
  reports the held-out evaluation's mean reward to Ray Tune after each evaluation, and lets Ray
  Tune's ASHA scheduler stop the trials that trail. The best trial's hyperparameters are written
  to ``best_hyperparams.yaml`` (keyed by the env id, so ``train.py --hyperparams`` trains from it),
  every trial's to ``trials.csv``. The trials' run folders are written where the trial ran (the
  driver's disk on one machine); the metrics and the best configuration come back to the driver.

The project's packages travel to the workers in the ``runtime_env`` (:func:`harness.backends.runtime_env`).
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import tarfile
import tempfile
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from baselines.hyperparameters import merge_overrides
from baselines.training import HYPERPARAMS_DIR, TrainArgs, load_hyperparams, train
from baselines.wrappers import env_slug

#: distributions a search space may use: name -> number of arguments (Ray Tune's functions of that name)
DISTRIBUTIONS = {"loguniform": 2, "uniform": 2, "quniform": 3, "randint": 2, "choice": None}


@dataclass
class ClusterArgs:
    """``train.py``'s cluster flags (``--backend``, ``--address``, ``--seeds``, ``--tune``, ...)."""

    backend: str = "local"
    address: str | None = None
    seeds: str | None = None  # "a:b" or "1,2": one run per seed (instead of --seed)
    tune: int = 0  # > 0: a Ray Tune search of this many trials
    search_space: str | None = None  # None: baselines/hyperparams/{algo}_search.yaml
    workers: int | None = None  # CPUs of a local Ray instance (None: every core)
    cpus_per_run: int | None = None  # None: the run's n_envs


# ---------------------------------------------------------------------------------------- seeds
def _run_args(args: TrainArgs, seed: int, stamp: int) -> TrainArgs:
    name = f"{env_slug(args.env)}__{args.algo}__{seed}__{stamp}"
    return replace(args, seed=seed, run_name=name, resume=None)


def _n_envs(args: TrainArgs) -> int:
    return int(args.n_envs or load_hyperparams(args.algo, args.env, args.hyperparams)["n_envs"])


def _pack(folder: Path) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        tar.add(folder, arcname=folder.name)
    return buf.getvalue()


def _unpack(data: bytes, dest_parent: Path) -> None:
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(dest_parent, filter="data")


def _train_task(args_dict: dict[str, Any]) -> tuple[str, bytes]:
    """On a worker: one run in a folder of its own, returned as a tar archive."""
    tmp = Path(tempfile.mkdtemp(prefix="greenspray-run-"))
    try:
        run_dir = train(TrainArgs(**(args_dict | {"runs_dir": str(tmp)})))
        return run_dir.name, _pack(run_dir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def train_seeds(args: TrainArgs, seeds: list[int], cluster: ClusterArgs) -> tuple[list[Path], list[str]]:
    """One run per seed as a Ray task; returns the run folders written under ``args.runs_dir`` and
    the errors (one line per seed whose run failed)."""
    from harness.backends import init_ray

    stamp = int(time.time())
    runs = {s: _run_args(args, s, stamp) for s in seeds}
    runs_dir = Path(args.runs_dir)
    for r in runs.values():
        if (runs_dir / r.run_name).exists():
            raise FileExistsError(f"{runs_dir / r.run_name} exists")
    ray = init_ray(cluster.address, cluster.workers)
    try:
        cpus = cluster.cpus_per_run or _n_envs(args)
        cpus = max(1, min(cpus, int(ray.cluster_resources().get("CPU", 1))))
        task = ray.remote(_train_task).options(num_cpus=cpus, max_retries=1)
        pending = {task.remote(asdict(r)): s for s, r in runs.items()}
        done_dirs, errors = [], []
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            seed = pending.pop(ready[0])
            try:
                name, data = ray.get(ready[0])
            except Exception as e:  # one failed seed does not lose the others
                errors.append(f"seed {seed}: {type(e).__name__}: {str(e).strip().splitlines()[-1][:500]}")
                continue
            runs_dir.mkdir(parents=True, exist_ok=True)
            _unpack(data, runs_dir)
            done_dirs.append(runs_dir / name)
            print(f"run folder: {runs_dir / name}", flush=True)
        return sorted(done_dirs), errors
    finally:
        ray.shutdown()


# ---------------------------------------------------------------------------------------- search space
def search_space_path(algo: str, path: str | Path | None = None) -> Path:
    return Path(path) if path else HYPERPARAMS_DIR / f"{algo}_search.yaml"


def load_search_space(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, dict[str, list]]:
    """The search space of ``env_id`` (or ``default``) in ``{algo}_search.yaml``, checked.

    Each hyperparameter maps to one distribution: ``{loguniform: [low, high]}``, ``{uniform: [low,
    high]}``, ``{quniform: [low, high, q]}``, ``{randint: [low, high]}`` (high excluded) or
    ``{choice: [a, b, ...]}``."""
    import yaml

    p = search_space_path(algo, path)
    if not p.is_file():
        raise FileNotFoundError(f"no search space file {p}; write one keyed by env id (see baselines/hyperparams)")
    table = yaml.safe_load(p.read_text()) or {}
    key = env_id if env_id in table else "default"
    if key not in table:
        raise ValueError(f"{p} has no entry for {env_id!r} and no 'default'; keys: {sorted(table)}")
    space = table[key] or {}
    if not isinstance(space, dict) or not space:
        raise ValueError(f"{p}[{key}]: expected hyperparameter: {{distribution: [arguments]}} entries")
    for name, dist in space.items():
        where = f"{p}[{key}].{name}"
        if not isinstance(dist, dict) or len(dist) != 1:
            raise ValueError(f"{where}: expected one of {sorted(DISTRIBUTIONS)} with its arguments, got {dist!r}")
        ((kind, a),) = dist.items()
        if kind not in DISTRIBUTIONS:
            raise ValueError(f"{where}: unknown distribution {kind!r}; valid: {', '.join(sorted(DISTRIBUTIONS))}")
        n = DISTRIBUTIONS[kind]
        if not isinstance(a, list) or (n is not None and len(a) != n) or not a:
            raise ValueError(f"{where}: {kind} takes {n or 'a non-empty list of'} arguments, got {a!r}")
        if kind != "choice":
            if not all(isinstance(v, int | float) and math.isfinite(v) for v in a):
                raise ValueError(f"{where}: {kind} arguments must be finite numbers, got {a!r}")
            if a[0] >= a[1] or (kind == "loguniform" and a[0] <= 0):
                raise ValueError(f"{where}: {kind} needs 0 < low < high for loguniform, low < high otherwise: {a!r}")
    return space


def _tune_space(space: dict[str, dict[str, list]]) -> dict[str, Any]:
    from ray import tune

    out = {}
    for name, dist in space.items():
        ((kind, a),) = dist.items()
        out[name] = tune.choice(a) if kind == "choice" else getattr(tune, kind)(*a)
    return out


def _plain(v: Any) -> Any:
    """numpy scalars (what Ray Tune samples) as Python numbers, for YAML."""
    return v.item() if hasattr(v, "item") and not isinstance(v, list | dict) else v


# ---------------------------------------------------------------------------------------- tune
def _make_trainable(args: TrainArgs, trials_dir: str):
    """The function Ray Tune runs per trial: a training whose held-out evaluations are reported."""

    def trainable(config: dict[str, Any]) -> None:
        import numpy as np
        from ray import tune
        from stable_baselines3.common.callbacks import BaseCallback

        trial = tune.get_context().get_trial_id()
        n_envs = _n_envs(args)
        every = max(1, args.eval_every // n_envs)  # the EvalCallback's frequency, in vectorised steps
        run_dir = Path(trials_dir) / f"trial_{trial}"

        class Report(BaseCallback):
            """After each evaluation (the EvalCallback runs before it): its mean reward to Ray Tune."""

            def _on_step(self) -> bool:
                if self.n_calls % every == 0:
                    npz = run_dir / "eval" / "evaluations.npz"
                    if npz.exists():
                        ev = np.load(npz)
                        mean = float(np.mean(ev["results"][-1]))
                        tune.report({"mean_reward": mean, "timesteps": int(self.num_timesteps)})
                return True

        cfg = {k: _plain(v) for k, v in config.items()}
        run = replace(args, run_name=run_dir.name, runs_dir=trials_dir, resume=None, extra=dict(args.extra) | cfg)
        train(run, extra_callbacks=[Report()])

    return trainable


def tune_search(args: TrainArgs, n_trials: int, cluster: ClusterArgs) -> Path:
    """A Ray Tune search of ``n_trials`` samples with the ASHA scheduler; returns the best config's YAML."""
    import yaml

    if n_trials < 1:
        raise ValueError(f"--tune takes the number of trials (>= 1), got {n_trials}")
    hp = load_hyperparams(args.algo, args.env, args.hyperparams)
    space = load_search_space(args.algo, args.env, cluster.search_space)
    n_timesteps = int(args.n_timesteps or hp["n_timesteps"])
    if args.eval_every > n_timesteps:
        raise ValueError(
            f"--eval-every {args.eval_every} > --n-timesteps {n_timesteps}: no evaluation would report to Ray Tune"
        )
    from harness.backends import init_ray

    tune_dir = (Path(args.runs_dir) / f"tune__{env_slug(args.env)}__{args.algo}__{int(time.time())}").resolve()
    trials_dir = tune_dir / "trials"
    trials_dir.mkdir(parents=True, exist_ok=False)
    ray = init_ray(cluster.address, cluster.workers)  # first: it sets Ray's environment before the import
    try:
        from ray import tune
        from ray.tune.schedulers import ASHAScheduler

        cpus = max(1, min(cluster.cpus_per_run or _n_envs(args), int(ray.cluster_resources().get("CPU", 1))))
        base = replace(args, n_timesteps=n_timesteps, progress_bar=False)
        scheduler = ASHAScheduler(  # max_t past the budget: a trial that runs to its end finishes its run folder
            time_attr="timesteps",
            max_t=n_timesteps + 1,
            grace_period=min(n_timesteps, max(args.eval_every, n_timesteps // 4)),
            reduction_factor=2,
        )
        tuner = tune.Tuner(
            tune.with_resources(_make_trainable(base, str(trials_dir)), {"cpu": cpus}),
            param_space=_tune_space(space),
            tune_config=tune.TuneConfig(metric="mean_reward", mode="max", num_samples=n_trials, scheduler=scheduler),
            run_config=tune.RunConfig(name="tune", storage_path=str(tune_dir), verbose=1 if args.verbose else 0),
        )
        results = tuner.fit()
        rows = []
        for r in results:
            if r.metrics and "mean_reward" in r.metrics:
                rows.append(
                    {
                        "trial": r.metrics.get("trial_id"),
                        "mean_reward": r.metrics["mean_reward"],
                        "timesteps": r.metrics.get("timesteps"),
                    }
                    | {k: _plain(v) for k, v in r.config.items()}
                )
        if not rows:
            errs = [str(r.error).strip().splitlines()[-1] for r in results if r.error]
            raise RuntimeError(f"no trial reported an evaluation; errors: {errs[:3]}")
        best = results.get_best_result(metric="mean_reward", mode="max", scope="last")
    finally:
        ray.shutdown()
    with open(tune_dir / "trials.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(sorted(rows, key=lambda r: -r["mean_reward"]))
    best_cfg = {k: _plain(v) for k, v in best.config.items()}
    # what the search ran with besides the sample (n_steps is per env: the rollout depends on n_envs)
    entry = merge_overrides(dict(hp) | ({"n_envs": args.n_envs} if args.n_envs else {}), dict(args.extra))[0] | best_cfg
    out = tune_dir / "best_hyperparams.yaml"
    m = best.metrics
    header = (
        f"# Best of {n_trials} Ray Tune trials (ASHA) on {args.env}, {args.algo}: held-out mean reward "
        f"{m['mean_reward']:.3f} at {m['timesteps']} steps of {n_timesteps} (trial {m.get('trial_id')}).\n"
        f"# Searched: {json.dumps(space)}\n"
        f"# Train from it: python train.py --algo {args.algo} --env {args.env} --hyperparams {out}\n"
    )
    out.write_text(header + yaml.safe_dump({args.env: entry}, sort_keys=False))
    return out
