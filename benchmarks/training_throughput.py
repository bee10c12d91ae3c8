"""Training throughput on this machine: the new training defaults against the old, vectorised env steps per
second, and SB3 training steps per second.

First (issue 16), in one run: PPO training env steps/s with the new defaults (baselines/hyperparams/ppo.yaml's
mix: 8 envs in one process (DummyVecEnv), minimal step info, the speed action, observation blocks and
criteria reward) against the old (baselines/hyperparams/legacy/ppo.yaml's mix, the shipped models' recipe:
2 SubprocVecEnv workers, full info), as a ratio. The two are timed in turn (new, old, new, old, ...) after
a warm-up update each, so a change of load on the machine falls on both; the ratio is of the medians.

Setting: the env train.py trains on (default: the scenario mix), random actions, no rendering.
For n envs in (1, 2): DummyVecEnv (all in this process) and SubprocVecEnv (one process per env);
then PPO (the mix's hyperparameters, n_envs 2, SubprocVecEnv and DummyVecEnv) and SAC (n_envs 1) learning for a
few thousand steps, which adds the policy's forward passes and the gradient updates. The numbers
depend on what else runs on the cores; the script prints the load average beside them.

Then (issue 17) PPO on the native vector env (``train.py --vec-env native``: every env in this
process, stepped together by ``greenspray_env.vector``) against 8 DummyVecEnv envs, the same
hyperparameters but ``n_envs``; target >= 2x the training steps/s. Each row is warmed by one untimed
rollout and update (the sub-envs' first resets build their worlds), then the rows are timed in turn,
``--repeats`` times, over whole rollouts (a multiple of ``n_steps x n_envs``), wall clock and this
process's CPU time; the ratios are of the medians. The last rows run the same PPO on a zero-cost vector
env of as many envs: the ceiling no env speed-up can pass.

    .venv/bin/python benchmarks/training_throughput.py [--env mix] [--steps 6000] [--learn-steps 8192]
    .venv/bin/python benchmarks/training_throughput.py --compare-only --learn-steps 8192 --repeats 3
    .venv/bin/python benchmarks/training_throughput.py --native-only [--native-envs 8,16] [--repeats 3]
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
    """Training steps/s (wall clock) and the envs used (the hyperparameter file's)."""
    wall, _, n = learn_rates(env_id, algo, learn_steps, kind)
    return wall, n


def learn_rates(
    env_id: str, algo: str, learn_steps: int, kind: str = "auto", n_envs: int | None = None
) -> tuple[float, float, int]:
    """Training steps/s by the wall clock and by this process's CPU time, and the envs used."""
    model = build_model(env_id, algo, kind, n_envs, learn_steps)
    wall, cpu = timed_rates(model, learn_steps)
    model.get_env().close()
    return wall, cpu, model.n_envs


def ppo_native_vs_dummy(env_id: str, learn_steps: int, native_envs: list[int], repeats: int = 3) -> None:
    """PPO training steps/s: DummyVecEnv with 8 envs against the native vector env, and the ceiling:
    PPO with the same hyperparameters on a vector env that costs nothing (``zero-cost``: the same
    spaces, zeros for observations and rewards, an episode end every 500 steps), with as many envs as
    each native row. No env of n sub-envs, however fast, trains faster than the zero-cost row of n:
    its ratio to DummyVecEnv is the most any env speed-up can give there (PPO's own per-step work, the
    policy's forward pass per vector step and the updates, stays).

    Every row is built and warmed first (one untimed rollout and update), then the rows are timed in
    turn, ``repeats`` times over, each time over whole rollouts (a multiple of ``n_steps x n_envs``):
    a change of load on the machine falls on all of them, and the ratios are of the medians."""
    from baselines.training import load_hyperparams

    n_steps = int(load_hyperparams("ppo", env_id).get("n_steps", 2048))
    _warm_native(env_id)
    rows = [("dummy", 8)] + [("native", k) for k in native_envs] + [("zero-cost", k) for k in sorted({8, *native_envs})]
    sessions = [learn_session(env_id, "ppo", kind, n) for kind, n in rows]
    wall: list[list[float]] = [[] for _ in rows]
    cpu: list[list[float]] = [[] for _ in rows]
    for _ in range(repeats):
        for j, ((_, n), model) in enumerate(zip(rows, sessions, strict=True)):
            rollout = n_steps * n
            w, c = timed_rates(model, max(1, -(-learn_steps // rollout)) * rollout)
            wall[j].append(w)
            cpu[j].append(c)
    for model in sessions:
        model.get_env().close()
    med_w = [float(np.median(v)) for v in wall]
    med_c = [float(np.median(v)) for v in cpu]
    print(f"\n| PPO ({env_id}), {repeats} runs in turn | n envs | training steps/s (median; each run) | "
          "CPU-time steps/s (median) | vs DummyVecEnv 8 (medians) |")
    print("| --- | --- | --- | --- | --- |")
    for j, (kind, n) in enumerate(rows):
        each = ", ".join(f"{r:,.0f}" for r in wall[j])
        print(f"| {kind} | {n} | {med_w[j]:,.0f} ({each}) | {med_c[j]:,.0f} | "
              f"{med_w[j] / med_w[0]:.2f}x (CPU time {med_c[j] / med_c[0]:.2f}x) |", flush=True)


def learn_session(env_id: str, algo: str, kind: str, n_envs: int):
    """:func:`build_model`, warmed up by one rollout and update (the first reset of each sub-env's
    scenario envs builds their worlds: paid once per env in a training run, but a large share of a
    short timed one)."""
    model = build_model(env_id, algo, kind, n_envs)
    model.learn(model.n_steps * n_envs)
    return model


def build_model(env_id: str, algo: str, kind: str, n_envs: int | None = None, learn_steps: int | None = None):
    """A model of ``algo`` with the recipe of ``env_id`` (``n_envs`` None: the recipe's) on envs of
    ``kind`` or the zero-cost vector env; off-policy learning starts within the first quarter of
    ``learn_steps`` where given."""
    from baselines.training import _META_KEYS, _normalize, _policy_kwargs, algo_class, load_hyperparams, make_vec_env

    hp = load_hyperparams(algo, env_id)
    n_envs = int(n_envs or hp["n_envs"])
    if kind == "zero-cost":
        like = make_vec_env(env_id, 1, "dummy", env_kwargs=hp.get("env_kwargs"))
        venv = zero_cost_vec_env(like, n_envs)
        like.close()
    else:
        venv = make_vec_env(env_id, n_envs, kind, env_kwargs=hp.get("env_kwargs"))
    venv = _normalize(venv, hp.get("normalize"), hp.get("gamma", 0.99), True)
    kw = {k: v for k, v in hp.items() if k not in _META_KEYS}
    kw["policy_kwargs"] = _policy_kwargs(kw.get("policy_kwargs"))
    if algo != "ppo" and learn_steps is not None:
        kw["learning_starts"] = min(int(kw.get("learning_starts", 100)), learn_steps // 4)
    return algo_class(algo)(hp.get("policy", "MlpPolicy"), venv, device="cpu", verbose=0, seed=0, **kw)


def timed_rates(model, steps: int) -> tuple[float, float]:
    """Training steps/s of ``steps`` more steps of ``model``, by the wall clock and by CPU time."""
    n0 = model.num_timesteps
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(steps, reset_num_timesteps=False)
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    return (model.num_timesteps - n0) / dt, (model.num_timesteps - n0) / cpu


def _warm_native(env_id: str) -> None:
    """Step the single env and the native vector env a few times, untimed: their kernels compile (or
    load from numba's cache) on first use, which a fresh checkout's first timed row of each would
    otherwise pay (the native 8 row read 0.41x instead of 1.59x)."""
    from baselines.training import load_hyperparams, make_vec_env

    for kind in ("dummy", "native"):
        venv = make_vec_env(env_id, 2, kind, env_kwargs=load_hyperparams("ppo", env_id).get("env_kwargs"))
        venv.seed(0)
        venv.reset()
        for _ in range(3):
            venv.step(np.zeros((2, 2), dtype=np.float32))
        venv.close()


def zero_cost_vec_env(like, n_envs: int, episode_steps: int = 500):
    """A VecEnv with the spaces of ``like`` whose step costs nothing: the timing instrument of the
    ceiling row (it is not an env of the project)."""
    from stable_baselines3.common.vec_env import VecEnv

    class ZeroCost(VecEnv):
        def __init__(self) -> None:
            super().__init__(n_envs, like.observation_space, like.action_space)
            self._obs = np.zeros((n_envs, *like.observation_space.shape), dtype=like.observation_space.dtype)
            self._t = 0

        def reset(self):
            self._t = 0
            return self._obs.copy()

        def step_async(self, actions) -> None:
            self._t += 1

        def step_wait(self):
            done = np.full(n_envs, self._t % episode_steps == 0)
            infos = [{"terminal_observation": self._obs[0]} if d else {} for d in done]
            return self._obs.copy(), np.zeros(n_envs, dtype=np.float32), done, infos

        def close(self) -> None:
            pass

        def get_attr(self, attr_name, indices=None):
            return [None] * n_envs

        def set_attr(self, attr_name, value, indices=None) -> None:
            pass

        def env_method(self, method_name, *args, indices=None, **kwargs):
            return [None] * n_envs

        def env_is_wrapped(self, wrapper_class, indices=None):
            return [False] * n_envs

    return ZeroCost()


def ppo_session(hyperparams: str | None, kind: str, env_id: str = "mix", **override):
    """A PPO model on the recipe of ``hyperparams`` (None: the current one; ``override``: hyperparameters,
    ``info_level`` into its env_kwargs), warmed up by one update."""
    from baselines.training import _META_KEYS, _normalize, _policy_kwargs, algo_class, load_hyperparams, make_vec_env

    hp = load_hyperparams("ppo", env_id, hyperparams)
    info_level = override.pop("info_level", None)
    hp |= override
    env_kwargs = dict(hp.get("env_kwargs") or {})
    if info_level is not None:
        env_kwargs["info_level"] = info_level
    n_envs = int(hp["n_envs"])
    venv = make_vec_env(env_id, n_envs, kind, env_kwargs=env_kwargs)
    venv.seed(0)
    venv = _normalize(venv, hp.get("normalize"), hp.get("gamma", 0.99), True)
    kw = {k: v for k, v in hp.items() if k not in _META_KEYS}
    kw["policy_kwargs"] = _policy_kwargs(kw.get("policy_kwargs"))
    model = algo_class("ppo")(hp.get("policy", "MlpPolicy"), venv, device="cpu", verbose=0, seed=0, **kw)
    model.learn(model.n_steps * n_envs)  # warm-up: compilation in every process, first resets
    inner = venv
    while hasattr(inner, "venv"):
        inner = inner.venv
    return model, venv, n_envs, type(inner).__name__, env_kwargs.get("info_level", "full")


def timed_learn(model, steps: int) -> float:
    t0 = time.perf_counter()
    n0 = model.num_timesteps
    model.learn(steps, reset_num_timesteps=False)
    return (model.num_timesteps - n0) / (time.perf_counter() - t0)


def compare_defaults(learn_steps: int, repeats: int) -> float:
    """Prints the new-against-old table; returns the ratio of the median rates (new / old recipe)."""
    from baselines.training import HYPERPARAMS_DIR

    legacy = str(HYPERPARAMS_DIR / "legacy" / "ppo.yaml")
    settings = {
        # auto: the native vector env on a machine without a core per env (train.py's default)
        "new defaults": ("hyperparams/ppo.yaml", ppo_session(None, "auto")),
        "new recipe, 8 DummyVecEnv": ("hyperparams/ppo.yaml", ppo_session(None, "dummy")),
        "old defaults": ("hyperparams/legacy/ppo.yaml", ppo_session(legacy, "subproc")),
        # the new recipe with the old vec env and info only (n_steps 1024: the same 2048 steps per update)
        "new recipe, old vec env": (
            "hyperparams/ppo.yaml, n_steps 1024",
            ppo_session(None, "subproc", n_envs=2, n_steps=1024, info_level="full"),
        ),
    }
    rates: dict[str, list[float]] = {k: [] for k in settings}
    for _ in range(repeats):
        for name, (_, sess) in settings.items():
            rates[name].append(timed_learn(sess[0], learn_steps))
    for _, sess in settings.values():
        sess[1].close()
    med = {k: float(np.median(v)) for k, v in rates.items()}
    print(
        f"PPO on the mix, {learn_steps} training steps x {repeats} per setting, in turn (load average "
        f"{os.getloadavg()[0]:.2f})"
    )
    print("| setting | recipe | vec env | n envs | step info | training env steps/s (median; each run) |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, (recipe, (_, _, n, kind, info)) in settings.items():
        each = ", ".join(f"{r:,.0f}" for r in rates[name])
        print(f"| {name} | {recipe} | {kind} | {n} | {info} | {med[name]:,.0f} ({each}) |")
    ratio = med["new defaults"] / med["old defaults"]
    dummy = med["new recipe, 8 DummyVecEnv"] / med["old defaults"]
    same = med["new defaults"] / med["new recipe, old vec env"]
    print(f"\nratio new / old defaults: {ratio:.2f}x (target >= 2x); with 8 DummyVecEnv instead of the native "
          f"vector env: {dummy:.2f}x; the vec env and info alone: {same:.2f}x\n")
    return ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="mix", help="env id or 'mix'")
    ap.add_argument("--steps", type=int, default=6000, help="env steps to time per vec-env setting")
    ap.add_argument("--learn-steps", type=int, default=8192, help="training steps to time per algorithm")
    ap.add_argument("--algos", default="ppo,sac", help="comma-separated algorithms to time learning ('' for none)")
    ap.add_argument("--torch-threads", type=int, default=1, help="torch intra-op threads (train.py's default: 1)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per setting, in turn (the new-against-old and native-vs-DummyVecEnv tables)")
    ap.add_argument("--compare-only", action="store_true", help="only the new-against-old comparison")
    ap.add_argument("--native-envs", default="8,16", help="n envs of the native vector env runs ('' for none)")
    ap.add_argument("--native-only", action="store_true", help="only the PPO native-vs-DummyVecEnv table")
    args = ap.parse_args()

    import torch

    torch.set_num_threads(args.torch_threads)
    print(f"env {args.env}; {os.cpu_count()} cores; load average before: {os.getloadavg()[0]:.2f}")
    native_envs = [int(k) for k in args.native_envs.split(",") if k]
    if args.native_only:
        ppo_native_vs_dummy(args.env, args.learn_steps, native_envs, args.repeats)
        print(f"\nload average after: {os.getloadavg()[0]:.2f}")
        return
    compare_defaults(args.learn_steps, args.repeats)
    if args.compare_only:
        return
    print("| vec env | n envs | env steps/s |")
    print("| --- | --- | --- |")
    for kind in ("dummy", "subproc", "native"):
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
    if native_envs:
        ppo_native_vs_dummy(args.env, args.learn_steps, native_envs, args.repeats)
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
