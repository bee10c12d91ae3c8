"""Train a stable-baselines3 policy on a GreenSpray scenario or on the scenario mix.

    python train.py --algo ppo --env GreenSpray/LateralCrossing-v0 --seed 0
    python train.py --algo sac --env mix --seed 1 --n-timesteps 100000
    python train.py --algo ppo --env mix --seed 0 --resume latest
    python train.py --algo ppo --env mix --set 'env_kwargs={"reward": {"harsh_accel": 0.005}}'
    python train.py --algo ppo --env mix --backend ray --seeds 0:5        # one run per seed, as Ray tasks
    python train.py --algo ppo --env mix --backend ray --tune 8 --n-timesteps 50000   # Ray Tune (ASHA)

Hyperparameters come from baselines/hyperparams/{algo}.yaml (rl-zoo style, keyed by env id); its
`env_kwargs` (e.g. reward weights, or the mix's scenario `weights`) go to every training and
evaluation env, without changing the env's defaults.

--backend ray runs on a local Ray instance (--workers CPUs, 127.0.0.1) or the cluster at
--address; each run's folder comes back to --runs-dir. --tune N searches the space in
baselines/hyperparams/{algo}_search.yaml and writes the best trial's best_hyperparams.yaml
(train from it with --hyperparams); see baselines/ray_training.py.

The run folder is runs/{env}__{algo}__{seed}__{time}/ (TensorBoard logs, checkpoints, the best
model by evaluation on held-out seeds, the final model, train_record.json); see
baselines/training.py. Ctrl-C or SIGTERM saves a checkpoint and the model, journals the session
`interrupted` and exits with 128 + the signal's number (130 for Ctrl-C, 143 for SIGTERM; a second
signal stops at once, without saving; either in start-up, before it learns, ends in one line with
nothing to save, the session journalled `interrupted`), so a scheduler sees the run did not finish:
continue it with --resume RUN_DIR, which takes the run's own settings from its folder (config.json:
algo, env, seed, hyperparameters, n_envs, --vec-env, the target and the cadences); an option given
with --resume overrides the run's and says so in one line, one that cannot apply to the checkpoint
(another --algo, --env, --seed, --n-eval-episodes or hyperparameter) is refused before anything is
written. config.json stays the run's; each session's own settings go into train_record.json's
sessions.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from dataclasses import replace

try:
    from baselines.sessions import interrupt_signal, is_interrupt, read_record, sigterm_as_interrupt

    if __name__ == "__main__":  # SIGTERM in start-up as Ctrl-C: one line, 143, the journal "interrupted"
        sigterm_as_interrupt()
    from baselines.ray_training import ClusterArgs
    from baselines.training import TRAINABLE_ALGOS, VEC_ENV_KINDS, TrainArgs, seed_problem, train
    from baselines.wrappers import MIX_NAME
    from harness.cli import HelpFormatter
except (KeyboardInterrupt, SystemError) as e:  # Ctrl-C (SIGTERM) in the imports: one line, as later
    if __name__ != "__main__" or not (isinstance(e, KeyboardInterrupt) or "exception set" in str(e)):
        raise
    name = interrupt_signal(e) if "interrupt_signal" in globals() else "SIGINT"
    print(f"train.py: interrupted ({name}) in start-up, before it learned: nothing to save", file=sys.stderr)
    sys.exit(128 + signal.Signals[name].value)


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    return parse_cli(argv)[0]


def parse_cli(argv: list[str] | None = None) -> tuple[TrainArgs, ClusterArgs]:
    """The run's arguments and the cluster flags (``--backend``, ``--seeds``, ``--tune``, ...)."""
    d = TrainArgs()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument(
        "--algo",
        choices=TRAINABLE_ALGOS,
        default=d.algo,
        help="the SB3 algorithm (those with a baselines/hyperparams file)",
    )
    ap.add_argument("--env", default=d.env, help=f"a registered GreenSpray id, or '{MIX_NAME}' for every scenario")
    ap.add_argument("--seed", type=int, default=d.seed, help="seeds python, numpy, torch and the training envs")
    ap.add_argument("--n-timesteps", type=int, default=None, help="total env steps (default: the hyperparameter file)")
    ap.add_argument("--n-envs", type=int, default=None, help="parallel envs (default: the hyperparameter file)")
    ap.add_argument("--runs-dir", default=d.runs_dir, help="where run folders go")
    ap.add_argument("--run-name", default=None, help="run folder name (default: {env}__{algo}__{seed}__{time})")
    ap.add_argument(
        "--resume",
        nargs="?",
        const="latest",
        default=None,
        metavar="RUN_DIR",
        help="continue a run from its last checkpoint, step counter carried on, with the run's own settings "
        "(its config.json: algo, env, seed, hyperparameters, n_envs, --vec-env, target, cadences); an option "
        "given with it overrides the run's (--n-timesteps: the total to reach; --n-envs, --vec-env, "
        "--eval-every, --checkpoint-every) and is noted, one that cannot apply (another --algo, --env, --seed, "
        "--n-eval-episodes or hyperparameter) is refused. No value: the newest run of this env, algo and seed",
    )
    ap.add_argument(
        "--hyperparams",
        default=None,
        help="a YAML file keyed by env id, or a folder of {algo}.yaml files (default: baselines/hyperparams)",
    )
    ap.add_argument("--eval-every", type=int, default=d.eval_every, help="env steps between held-out evaluations")
    ap.add_argument("--n-eval-episodes", type=int, default=d.n_eval_episodes, help="episodes per evaluation")
    ap.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help="env steps between checkpoints")
    ap.add_argument(
        "--vec-env",
        choices=VEC_ENV_KINDS,
        default=d.vec_env,
        help="auto: subproc where the machine has a core per env and one more for the learner "
        "(1 < n_envs < cores), else native; native: every env in this process, stepped together "
        "(greenspray_env.vector)",
    )
    ap.add_argument("--torch-threads", type=int, default=d.torch_threads, help="torch intra-op threads")
    ap.add_argument(
        "--progress-bar", action=argparse.BooleanOptionalAction, default=d.progress_bar, help="show a progress bar"
    )
    ap.add_argument("--verbose", type=int, default=d.verbose, help="0 quiet, 1 evaluations, 2 also SB3's log")
    ap.add_argument(
        "--set",
        dest="extra",
        action="append",
        default=[],
        metavar="KEY=JSON",
        help="override one hyperparameter, e.g. --set n_steps=256 --set learning_rate=1e-4 (not seed: that is --seed). "
        "A table merges into the file's table, key by key and nested tables too: --set 'env_kwargs={\"reward\": "
        "{\"harsh_accel\": 0.005}}' keeps the recipe's other env_kwargs and reward weights; a null removes its key "
        "(--set 'env_kwargs={\"reward\": null}': the env's default reward weights; --set policy_kwargs=null: SB3's "
        "defaults), so null what you would replace outright; any other value replaces. A note says what changed",
    )
    c = ClusterArgs()
    ap.add_argument("--backend", choices=("local", "ray"), default=c.backend, help="where the runs go: here, or Ray")
    ap.add_argument("--address", default=None, help="--backend ray: a running cluster's head host:port")
    ap.add_argument("--seeds", default=None, help="one run per seed, 'a:b' (b excluded) or '1,2' (instead of --seed)")
    ap.add_argument("--tune", type=int, default=0, metavar="N", help="--backend ray: a Ray Tune search of N trials")
    ap.add_argument("--search-space", default=None, help="default: baselines/hyperparams/{algo}_search.yaml")
    ap.add_argument("--workers", type=int, default=None, help="CPUs of a local Ray instance (default: every core)")
    ap.add_argument("--cpus-per-run", type=int, default=None, help="CPUs per Ray run or trial (default: n_envs)")
    ns = ap.parse_args(argv)
    given = _given_options(ap, argv)
    cluster = ClusterArgs(**{k: vars(ns).pop(k) for k in list(vars(ClusterArgs())) if k in vars(ns)})
    if cluster.backend != "ray" and (cluster.address or cluster.tune):
        ap.error("--address and --tune need --backend ray")
    extra = {}
    for item in ns.extra:
        key, sep, value = item.partition("=")
        if not sep:
            ap.error(f"--set takes KEY=VALUE, got {item!r}")
        try:
            extra[key] = json.loads(value)
        except json.JSONDecodeError:
            extra[key] = value
    ns.extra = extra
    fields = set(vars(TrainArgs()))
    return TrainArgs(**vars(ns), given=tuple(sorted(given & fields - {"given"}))), cluster


def _given_options(ap: argparse.ArgumentParser, argv: list[str] | None) -> set[str]:
    """The destinations of the options ``argv`` names (not those left at their defaults): what a
    resumed run takes from the command line rather than from its folder. The parser is used up."""
    for action in ap._actions:
        action.default = argparse.SUPPRESS
    return set(vars(ap.parse_args(argv)))


def exit_status(run_dir) -> int:
    """0 for a run that finished; 128 + the signal's number for one a signal interrupted (130 for
    Ctrl-C, 143 for SIGTERM: it saved a checkpoint, but did not finish)."""
    record = read_record(run_dir)
    if record.get("status") != "interrupted":
        return 0
    return 128 + signal.Signals[record.get("signal") or "SIGINT"].value


def main(argv: list[str] | None = None) -> int:
    args, cluster = parse_cli(argv)
    try:
        if cluster.tune:
            from baselines.ray_training import tune_search

            print(f"best configuration: {tune_search(args, cluster.tune, cluster)}")
            return 0
        if cluster.seeds is None and cluster.backend == "local":
            run_dir = train(args)
            print(f"run folder: {run_dir}")
            return exit_status(run_dir)
        from harness.runner import parse_seeds

        seeds = parse_seeds(cluster.seeds if cluster.seeds is not None else [args.seed])
        if args.run_name and len(seeds) > 1:
            raise ValueError("--run-name names one run; with several --seeds leave it out")
        if args.resume and cluster.backend == "ray":
            raise ValueError("--resume continues a run here: leave out --backend ray")
        bad = [p for s in seeds if (p := seed_problem(s, args.n_envs or 1))] if not args.resume else []
        if bad:  # (every seed's run checks its own again with its envs; these before the first starts)
            raise ValueError("\n".join(bad[:5] + ([f"... and {len(bad) - 5} more"] if len(bad) > 5 else [])))
        if cluster.backend == "ray":
            from baselines.ray_training import train_seeds

            _, errors = train_seeds(args, seeds, cluster)
            for e in errors:
                print(f"train.py: error: {e}", file=sys.stderr)
            return 1 if errors else 0
        for s in seeds:
            run_dir = train(replace(args, seed=s))
            print(f"run folder: {run_dir}")
            if exit_status(run_dir):  # interrupted: the seeds after it are not started
                return exit_status(run_dir)
    except (ValueError, KeyError, FileNotFoundError, FileExistsError) as e:  # bad input: a line each, no traceback
        for line in str(e.args[0] if isinstance(e, KeyError) and e.args else e).splitlines():
            print(f"train.py: error: {line}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, SystemError) as e:  # Ctrl-C in start-up, or a second signal: one line, 130 / 143
        if not is_interrupt(e):
            raise
        name = interrupt_signal(e)
        print(f"train.py: {getattr(e, 'message', '') or f'interrupted ({name}) in start-up, before it learned'}",
              file=sys.stderr)  # fmt: skip
        return 128 + signal.Signals[name].value
    return 0


if __name__ == "__main__":
    sys.exit(main())
