"""Train a stable-baselines3 policy on a GreenSpray scenario or on the scenario mix.

    python train.py --algo ppo --env GreenSpray/LateralCrossing-v0 --seed 0
    python train.py --algo sac --env mix --seed 1 --n-timesteps 100000
    python train.py --algo ppo --env mix --seed 0 --resume latest
    python train.py --algo ppo --env mix --set 'env_kwargs={"reward": {"harsh_accel": 0.005}}'

Hyperparameters come from baselines/hyperparams/{algo}.yaml (rl-zoo style, keyed by env id); its
`env_kwargs` (e.g. reward weights, or the mix's scenario `weights`) go to every training and
evaluation env, without changing the env's defaults.

The run folder is runs/{env}__{algo}__{seed}__{time}/ (TensorBoard logs, checkpoints, the best
model by evaluation on held-out seeds, the final model, train_record.json); see
baselines/training.py. Ctrl-C saves a checkpoint and the model before exiting.
"""

from __future__ import annotations

import argparse
import json
import sys

from baselines.training import ALGOS, VEC_ENV_KINDS, TrainArgs, train
from baselines.wrappers import MIX_NAME


def parse_args(argv: list[str] | None = None) -> TrainArgs:
    d = TrainArgs()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--algo", choices=ALGOS, default=d.algo, help="the SB3 algorithm")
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
        help="continue a run from its last checkpoint, step counter carried on (no value: the newest run of "
        "this env, algo and seed); --n-timesteps is then the total to reach",
    )
    ap.add_argument("--hyperparams", default=None, help="a YAML file keyed by env id (default: baselines/hyperparams)")
    ap.add_argument("--eval-every", type=int, default=d.eval_every, help="env steps between held-out evaluations")
    ap.add_argument("--n-eval-episodes", type=int, default=d.n_eval_episodes, help="episodes per evaluation")
    ap.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every, help="env steps between checkpoints")
    ap.add_argument(
        "--vec-env",
        choices=VEC_ENV_KINDS,
        default=d.vec_env,
        help="auto: subproc when n_envs > 1; native: every env in this process, stepped together "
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
        help="override one hyperparameter, e.g. --set n_steps=256 --set learning_rate=1e-4",
    )
    ns = ap.parse_args(argv)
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
    return TrainArgs(**vars(ns))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        run_dir = train(args)
    except (ValueError, FileNotFoundError, FileExistsError) as e:  # bad input: one line, no traceback
        print(f"train.py: error: {e}", file=sys.stderr)
        return 2
    print(f"run folder: {run_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
