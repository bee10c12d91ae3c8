"""Session 13's experiment: can PPO learn `route` and `coverage` when trained on them alone, with the
stall made a failure or a larger tracking bonus? (baselines/models/README.md, "Issue 16 at its budget").

PPO with the `mix` recipe's hyperparameters (baselines/hyperparams/ppo.yaml), 8 native envs, the mix
weighted to route and coverage only; then a deterministic evaluation on harness seeds 0-5 of each.

    PYTHONPATH=. python docs/experiments/rl_route_coverage.py --stall-penalty 20 --steps 400000 --seed 0 \
        --out /tmp/rc_P20 [--reward '{"tracking_per_m": 2.0, "tracking_scale_m": 0.25}']

``--stall-penalty P`` (> 0): an episode the criteria reward's stall clock ends costs P more and is
treated as terminal (not bootstrapped from the value of standing); 0: the recipe's truncation.
Prints the stalls seen in training and, per scenario, (goals, contacts, mean route progress).
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

import greenspray_env  # noqa: F401 - registers the ids
from baselines.hyperparameters import load_hyperparams
from baselines.hyperparameters import policy_kwargs as make_policy_kwargs
from baselines.training import _META_KEYS, TRAIN_ONLY_ENV_KWARGS, make_vec_env, seed_everything
from baselines.wrappers import registered_scenario_ids


class StallAsFailure(VecEnvWrapper):
    """A stalled episode (``info["stalled"]``) costs ``penalty`` more and ends as a terminal one."""

    def __init__(self, venv, penalty: float):
        super().__init__(venv)
        self.penalty = penalty
        self.stalls = 0

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, reward, done, infos = self.venv.step_wait()
        for i, info in enumerate(infos):
            if done[i] and info.get("stalled"):
                self.stalls += 1
                if self.penalty > 0:
                    reward[i] -= self.penalty
                    info["TimeLimit.truncated"] = False
        return obs, reward, done, infos


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stall-penalty", type=float, default=0.0)
    ap.add_argument("--steps", type=int, default=400_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reward", default="{}", help="criteria reward weights over the recipe's (JSON)")
    ap.add_argument("--episodes", type=int, default=6, help="evaluation episodes per scenario")
    ap.add_argument("--out", required=True, help="path prefix for the model, its statistics and results")
    args = ap.parse_args()

    hp = load_hyperparams("ppo", "mix")
    env_kwargs = dict(hp["env_kwargs"])
    env_kwargs["reward"] = {**env_kwargs.get("reward", {}), **json.loads(args.reward)}
    env_kwargs["weights"] = {i: float(i.endswith(("/Route-v0", "/Coverage-v0"))) for i in registered_scenario_ids()}
    seed_everything(args.seed, 1)
    venv = make_vec_env("mix", 8, "native", None, env_kwargs=env_kwargs)
    venv.seed(args.seed)
    stall = StallAsFailure(venv, args.stall_penalty)
    venv = VecNormalize(stall, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=hp["gamma"])
    kwargs = {k: v for k, v in hp.items() if k not in _META_KEYS}
    kwargs["policy_kwargs"] = make_policy_kwargs(kwargs.get("policy_kwargs"))
    model = PPO(hp["policy"], venv, device="cpu", seed=args.seed, **kwargs)
    t0 = time.time()
    model.learn(args.steps)
    print(f"trained {args.steps} steps in {time.time() - t0:.0f} s; stalls in training {stall.stalls}", flush=True)
    model.save(args.out + ".zip")
    venv.save(args.out + ".vecnorm.pkl")

    eval_kwargs = {k: v for k, v in env_kwargs.items() if k not in (*TRAIN_ONLY_ENV_KWARGS, "weights")}
    eval_kwargs["info_level"] = "full"
    results = {}
    for scen in ("Route-v0", "Coverage-v0"):
        goals = contacts = 0
        progress = []
        for seed in range(args.episodes):
            env = gym.make(f"GreenSpray/{scen}", **eval_kwargs)
            obs, info = env.reset(seed=seed)
            while True:
                action, _ = model.predict(venv.normalize_obs(obs[None])[0], deterministic=True)
                obs, _, term, trunc, info = env.step(action)
                if term or trunc:
                    break
            goals += bool(info.get("is_success"))
            contacts += bool(info.get("contact"))
            progress.append(info["route"]["progress"])
        results[scen] = {"goals": goals, "contacts": contacts, "progress": float(np.mean(progress))}
        print(scen, results[scen], flush=True)
    with open(args.out + ".json", "w") as f:
        json.dump({"args": vars(args), "results": results}, f, indent=2)


if __name__ == "__main__":
    main()
