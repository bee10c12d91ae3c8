"""Training throughput on this machine: vectorised env steps per second, and SB3 training steps per second.

Setting: the env train.py trains on (default: the scenario mix), random actions, no rendering.
For n envs in (1, 2): DummyVecEnv (all in this process) and SubprocVecEnv (one process per env);
then PPO (the mix's hyperparameters, n_envs 2, SubprocVecEnv and DummyVecEnv) and SAC (n_envs 1) learning for a
few thousand steps, which adds the policy's forward passes and the gradient updates. The numbers
depend on what else runs on the cores; the script prints the load average beside them.

    .venv/bin/python benchmarks/training_throughput.py [--env mix] [--steps 6000] [--learn-steps 8192]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def vec_env_rate(env_id: str, kind: str, n_envs: int, steps: int) -> float:
    from baselines.training import make_vec_env

    venv = make_vec_env(env_id, n_envs, kind)
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps // n_envs + 1, n_envs, 2)).astype(np.float32)
    for a in actions[:20]:  # warm-up (numba, first resets)
        venv.step(a)
    t0 = time.perf_counter()
    for a in actions[20:]:
        venv.step(a)
    dt = time.perf_counter() - t0
    venv.close()
    return (len(actions) - 20) * n_envs / dt


def learn_rate(env_id: str, algo: str, learn_steps: int, kind: str = "auto") -> tuple[float, int]:
    from baselines.training import _META_KEYS, _normalize, _policy_kwargs, algo_class, load_hyperparams, make_vec_env

    hp = load_hyperparams(algo, env_id)
    n_envs = int(hp["n_envs"])
    venv = make_vec_env(env_id, n_envs, kind, env_kwargs=hp.get("env_kwargs"))
    venv = _normalize(venv, hp.get("normalize"), hp.get("gamma", 0.99), True)
    kw = {k: v for k, v in hp.items() if k not in _META_KEYS}
    kw["policy_kwargs"] = _policy_kwargs(kw.get("policy_kwargs"))
    if algo != "ppo":
        kw["learning_starts"] = min(int(kw.get("learning_starts", 100)), learn_steps // 4)
    model = algo_class(algo)(hp.get("policy", "MlpPolicy"), venv, device="cpu", verbose=0, seed=0, **kw)
    t0 = time.perf_counter()
    model.learn(learn_steps)
    dt = time.perf_counter() - t0
    venv.close()
    return model.num_timesteps / dt, n_envs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="mix", help="env id or 'mix'")
    ap.add_argument("--steps", type=int, default=6000, help="env steps to time per vec-env setting")
    ap.add_argument("--learn-steps", type=int, default=8192, help="training steps to time per algorithm")
    ap.add_argument("--algos", default="ppo,sac", help="comma-separated algorithms to time learning ('' for none)")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (train.py's default: 1)")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(args.torch_threads)
    print(f"env {args.env}; {os.cpu_count()} cores; load average before: {os.getloadavg()[0]:.2f}")
    print("| vec env | n envs | env steps/s |")
    print("| --- | --- | --- |")
    for kind in ("dummy", "subproc"):
        for n in (1, 2):
            print(f"| {kind} | {n} | {vec_env_rate(args.env, kind, n, args.steps):,.0f} |", flush=True)
    algos = [a for a in args.algos.split(",") if a]
    if algos:
        print(f"\n| algo | n envs | vec env | training steps/s ({args.learn_steps} steps) |")
        print("| --- | --- | --- | --- |")
        for algo in algos:
            for kind in ("subproc", "dummy") if algo == "ppo" else ("dummy",):
                rate, n = learn_rate(args.env, algo, args.learn_steps, kind)
                print(f"| {algo} | {n} | {kind} | {rate:,.0f} |", flush=True)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
